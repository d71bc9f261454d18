"""Configuration of the cloth world: plain dataclasses that serialise to JSON.

Every physical constant of the world has exactly one home here, so a recording, a dataset or a
benchmark can store the configuration that produced it and rebuild the same world later.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _check_unit(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"{name} must lie in [0, 1], got {value!r}")


class _JsonMixin:
    """`to_dict` / `from_dict` for flat and nested dataclasses."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
        unknown = set(data) - set(known)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} keys {sorted(unknown)}; known: {sorted(known)}")
        kwargs = {}
        for name, value in data.items():
            sub = known[name].default_factory  # type: ignore[misc]
            if isinstance(value, dict) and callable(sub) and hasattr(sub, "from_dict"):
                value = sub.from_dict(value)
            elif isinstance(value, list):
                value = tuple(value)
            kwargs[name] = value
        return cls(**kwargs)


@dataclass(frozen=True)
class ClothConfig(_JsonMixin):
    """The fabric: a rectangular grid of particles joined by distance constraints.

    Sizes in metres. `resolution` is the number of particles along the width; the count along the
    length follows from the same spacing. `thickness` is both the rendered layer thickness and the
    minimum distance kept between particles of different layers (self-collision).
    """

    width: float = 0.22
    length: float = 0.22
    resolution: int = 25
    thickness: float = 0.008
    mass: float = 0.03
    stretch_stiffness: float = 1.0
    shear_stiffness: float = 0.9
    bend_stiffness: float = 0.05
    table_friction: float = 0.8
    self_friction: float = 0.5

    def __post_init__(self) -> None:
        _check_positive("width", self.width)
        _check_positive("length", self.length)
        _check_positive("thickness", self.thickness)
        _check_positive("mass", self.mass)
        if not isinstance(self.resolution, int) or not 4 <= self.resolution <= 80:
            raise ValueError(f"resolution must be an integer in [4, 80], got {self.resolution!r}")
        for name in ("stretch_stiffness", "shear_stiffness", "bend_stiffness"):
            _check_unit(name, getattr(self, name))
        for name in ("table_friction", "self_friction"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 <= value <= 3):
                raise ValueError(f"{name} must lie in [0, 3], got {value!r}")
        if self.thickness >= 1.5 * self.spacing:
            raise ValueError(
                f"thickness {self.thickness} m is too large for the particle spacing "
                f"{self.spacing:.4f} m (keep thickness < 1.5 x spacing)"
            )
        if max(self.width, self.length) > 0.38:
            raise ValueError(
                f"cloth {self.width} x {self.length} m does not fit on the table; keep each side <= 0.38 m"
            )
        if self.length / self.width > 4 or self.width / self.length > 4:
            raise ValueError(f"cloth aspect ratio {self.width}:{self.length} beyond 4:1 is not supported")

    @property
    def spacing(self) -> float:
        """Rest distance between neighbouring particles, metres."""
        return self.width / (self.resolution - 1)

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(particles along the length, particles along the width)."""
        ny = int(round(self.length / self.spacing)) + 1
        return ny, self.resolution

    @property
    def area(self) -> float:
        """Area of the flat cloth, square metres."""
        return self.width * self.length


@dataclass(frozen=True)
class SimConfig(_JsonMixin):
    """Position-based dynamics settings: time step, solver iterations, settling."""

    dt: float = 1.0 / 240.0
    iterations: int = 4
    gravity: float = 9.81
    air_damping: float = 2.0
    max_speed_factor: float = 0.4
    strain_limit: float = 0.03
    settle_speed: float = 0.01
    settle_max_steps: int = 240
    carry_speed: float = 0.5
    min_carry_steps: int = 40

    def __post_init__(self) -> None:
        _check_positive("dt", self.dt)
        if not isinstance(self.iterations, int) or not 1 <= self.iterations <= 50:
            raise ValueError(f"iterations must be an integer in [1, 50], got {self.iterations!r}")
        _check_positive("carry_speed", self.carry_speed)


@dataclass(frozen=True)
class TableConfig(_JsonMixin):
    """The square table (workspace) the cloth lies on, centred at the world origin."""

    size: float = 0.40

    def __post_init__(self) -> None:
        _check_positive("size", self.size)

    @property
    def half(self) -> float:
        return self.size / 2


@dataclass(frozen=True)
class CameraConfig(_JsonMixin):
    """An overhead RGB-D-IR camera modelled on a RealSense L515 looking straight down.

    Pinhole intrinsics in pixels; the optical centre sits `distance` metres above the point
    (`x`, `y`) of the table, and `yaw` (radians) turns the image about the vertical axis. Depth is
    the distance along the optical axis in metres; recordings store it as uint16 in units of
    `depth_scale` metres (0.25 mm, like the L515).
    """

    image_width: int = 640
    image_height: int = 480
    fx: float = 600.0
    fy: float = 600.0
    cx: float = 319.5
    cy: float = 239.5
    distance: float = 0.70
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    depth_scale: float = 0.00025
    depth_noise: float = 0.0004
    ir_noise: float = 4.0

    def __post_init__(self) -> None:
        for name in ("image_width", "image_height"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 16 <= value <= 4096:
                raise ValueError(f"{name} must be an integer in [16, 4096], got {value!r}")
        for name in ("fx", "fy", "distance", "depth_scale"):
            _check_positive(name, getattr(self, name))
        if self.depth_noise < 0 or self.ir_noise < 0:
            raise ValueError("depth_noise and ir_noise must be >= 0")


@dataclass(frozen=True)
class WorldConfig(_JsonMixin):
    """Everything that defines a cloth world, camera included."""

    cloth: ClothConfig = field(default_factory=ClothConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    table: TableConfig = field(default_factory=TableConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
