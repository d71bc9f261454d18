"""Augmentation: one random similarity transform plus depth changes, applied to image, mask and actions.

Each augmented sample draws a rotation (0-360 degrees), horizontal and vertical flips, an image
scale (0.8-1.2, about the image centre), a depth scale (0.8-1.2: thicker or thinner cloth) and
Gaussian noise on the cloth's depth, as the paper describes. The paper's code passed its arguments
in the wrong order, so its scale and depth-scale augmentation never ran; here every transform is a
field of `Transform`, applied by one function, and the tests check each one changes what it should.

The geometric part is a single 2x3 affine matrix used for the images (OpenCV) and for the pick and
place points alike, so the labels stay on the same cloth point. A draw that would carry the pick or
the place out of the image (or the pick off the transformed cloth) is redrawn.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from ..geometry import OBSERVATION_SIZE


@dataclass(frozen=True)
class AugmentConfig:
    """How many samples per action and the ranges each transform draws from.

    `factor` samples per action, the first one the unaugmented original when `include_original`.
    `depth_noise` is the standard deviation in normalised height units (0.01 = 0.5 mm with
    HEIGHT_RANGE 5 cm, the paper's sigma 0.01 on its normalised depth). Set a range to (1, 1), a
    flip to False or the noise to 0 to turn that transform off.
    """

    factor: int = 20
    include_original: bool = True
    rotation_deg: tuple[float, float] = (0.0, 360.0)
    flip: bool = True
    scale: tuple[float, float] = (0.8, 1.2)
    depth_scale: tuple[float, float] = (0.8, 1.2)
    depth_noise: float = 0.01
    max_redraws: int = 100

    def __post_init__(self) -> None:
        if not (isinstance(self.factor, int) and self.factor >= 1):
            raise ValueError(f"augmentation factor must be an integer >= 1, got {self.factor!r}")
        for name in ("rotation_deg", "scale", "depth_scale"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"{name} must be a range (low, high) with low <= high, got {(lo, hi)}")
        if self.scale[0] <= 0 or self.depth_scale[0] <= 0:
            raise ValueError("scale and depth_scale ranges must be positive")
        if not (math.isfinite(self.depth_noise) and self.depth_noise >= 0):
            raise ValueError(f"depth_noise must be >= 0, got {self.depth_noise}")
        if self.max_redraws < 1:
            raise ValueError("max_redraws must be >= 1")
        object.__setattr__(self, "rotation_deg", tuple(float(v) for v in self.rotation_deg))
        object.__setattr__(self, "scale", tuple(float(v) for v in self.scale))
        object.__setattr__(self, "depth_scale", tuple(float(v) for v in self.depth_scale))

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @staticmethod
    def from_dict(data: dict) -> "AugmentConfig":
        return AugmentConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


@dataclass(frozen=True)
class Transform:
    """One augmentation draw. Identity: `Transform()`. Flips act before rotation and scale."""

    rotation_deg: float = 0.0
    flip_x: bool = False  # mirror left-right
    flip_y: bool = False  # mirror top-bottom
    scale: float = 1.0
    depth_scale: float = 1.0
    noise_sigma: float = 0.0
    noise_seed: int = 0

    def matrix(self, size: int = OBSERVATION_SIZE) -> np.ndarray:
        """The 2x3 affine matrix taking source pixels (x, y) to augmented pixels, about the centre."""
        c = np.array([(size - 1) / 2.0, (size - 1) / 2.0])
        t = math.radians(self.rotation_deg)
        rot = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
        flip = np.diag([-1.0 if self.flip_x else 1.0, -1.0 if self.flip_y else 1.0])
        a = self.scale * rot @ flip
        return np.hstack([a, (c - a @ c)[:, None]])

    def apply_points(self, points, size: int = OBSERVATION_SIZE) -> np.ndarray:
        """Pixels (..., 2) = (x, y) -> where the same cloth point lies after the transform."""
        p = np.asarray(points, dtype=np.float64)
        m = self.matrix(size)
        return p @ m[:, :2].T + m[:, 2]

    def apply(self, depth: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Transform a (size, size) observation: the mask by nearest neighbour, the height by linear
        interpolation over cloth pixels only, then depth scale and noise on the cloth; background 0."""
        size = depth.shape[0]
        m = self.matrix(size)
        flags = dict(borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        cloth = np.asarray(mask, dtype=bool)
        new_mask = cv2.warpAffine(cloth.astype(np.uint8), m, (size, size), flags=cv2.INTER_NEAREST, **flags) > 0
        weight = cv2.warpAffine(cloth.astype(np.float32), m, (size, size), flags=cv2.INTER_LINEAR, **flags)
        total = cv2.warpAffine((depth * cloth).astype(np.float32), m, (size, size), flags=cv2.INTER_LINEAR, **flags)
        value = np.divide(total, weight, out=np.zeros_like(total), where=weight > 1e-6) * np.float32(self.depth_scale)
        if self.noise_sigma > 0:
            noise = np.random.default_rng(self.noise_seed).normal(0.0, self.noise_sigma, value.shape)
            value = value + noise.astype(np.float32)
        value = np.where(new_mask, np.clip(value, 0.0, 1.0), 0.0).astype(np.float32)
        return value, new_mask

    def to_array(self) -> np.ndarray:
        """The draw as 7 float64 numbers (stored with each sample)."""
        return np.array([self.rotation_deg, self.flip_x, self.flip_y, self.scale, self.depth_scale,
                         self.noise_sigma, self.noise_seed], dtype=np.float64)

    @staticmethod
    def from_array(a) -> "Transform":
        a = np.asarray(a, dtype=np.float64)
        return Transform(float(a[0]), bool(a[1]), bool(a[2]), float(a[3]), float(a[4]), float(a[5]), int(a[6]))


#: Names of the columns of `Transform.to_array` (the dataset's "augmentation" array).
TRANSFORM_FIELDS = ("rotation_deg", "flip_x", "flip_y", "scale", "depth_scale", "noise_sigma", "noise_seed")


def random_transform(rng: np.random.Generator, config: AugmentConfig) -> Transform:
    """One draw from the ranges of `config`."""
    return Transform(
        rotation_deg=float(rng.uniform(*config.rotation_deg)),
        flip_x=bool(config.flip and rng.random() < 0.5),
        flip_y=bool(config.flip and rng.random() < 0.5),
        scale=float(rng.uniform(*config.scale)),
        depth_scale=float(rng.uniform(*config.depth_scale)),
        noise_sigma=float(config.depth_noise),
        noise_seed=int(rng.integers(2**31 - 1)),
    )


def _inside(p: np.ndarray, size: int) -> bool:
    return bool(np.all(p >= 0) and np.all(p <= size - 1))


@dataclass(frozen=True)
class AugmentedSample:
    depth: np.ndarray
    mask: np.ndarray
    pick: np.ndarray
    place: np.ndarray
    transform: Transform


def augment_action(depth: np.ndarray, mask: np.ndarray, pick, place, rng: np.random.Generator,
                   config: AugmentConfig) -> tuple[list[AugmentedSample], int, int]:
    """`config.factor` samples of one labelled observation.

    Returns the samples, how many draws were redrawn, and how many samples fell back to the
    identity after `max_redraws` failed draws (a cloth filling the image leaves little room).
    """
    size = depth.shape[0]
    pick = np.asarray(pick, dtype=np.float64)
    place = np.asarray(place, dtype=np.float64)
    samples: list[AugmentedSample] = []
    redraws = fallbacks = 0
    for k in range(config.factor):
        sample = None
        if not (k == 0 and config.include_original):
            for _ in range(config.max_redraws):
                sample = _try(draw := random_transform(rng, config), depth, mask, pick, place, size)
                if sample is not None:
                    break
                redraws += 1
            else:
                fallbacks += 1
        if sample is None:
            sample = AugmentedSample(depth.astype(np.float32), np.asarray(mask, bool), pick.astype(np.float32),
                                     place.astype(np.float32), Transform())
        samples.append(sample)
    return samples, redraws, fallbacks


def _try(draw: Transform, depth, mask, pick, place, size) -> AugmentedSample | None:
    """The augmented sample of one draw, or None when it carries an action out of the image or the
    pick off the transformed cloth."""
    p, q = draw.apply_points(np.stack([pick, place]), size)
    if not (_inside(p, size) and _inside(q, size)):
        return None
    new_depth, new_mask = draw.apply(depth, mask)
    x, y = np.rint(p).astype(int)
    if not new_mask[y, x]:
        return None
    return AugmentedSample(new_depth, new_mask, p.astype(np.float32), q.astype(np.float32), draw)
