"""handfold: teach a robot to smooth and fold cloth by watching one-handed human videos."""

__version__ = "0.1.0"
