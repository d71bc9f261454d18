"""python -m handfold.synthetic --episodes N --seed S --out DIR (same as `handfold synthesize`)."""

import sys

from ..cli import main

if __name__ == "__main__":
    raise SystemExit(main(["synthesize", *sys.argv[1:]]))
