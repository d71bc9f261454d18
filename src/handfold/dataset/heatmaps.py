"""Gaussian heatmaps (the place targets and the pick channel) and negative picks.

`HEATMAP_SIGMA` is the one width used everywhere: training targets, the pick channel fed to the
network, and (imported from here) the policy at test time. The paper's code drew targets with
sigma 3 in training but pick channels with sigma 2 at test time, so the network saw at test time
an input it was never trained on. 2 pixels of 64 is 1.25 cm on the 40 cm table, about the hand
tracker's pick error (~4 px at 320x240, ~1.5 px here), so a target no sharper than the labels are.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..geometry import OBSERVATION_SIZE

#: Standard deviation (64x64 pixels) of every Gaussian heatmap: targets and pick channels alike.
HEATMAP_SIGMA = 2.0
#: Negative picks keep at least this far (64x64 pixels) from the demonstrated pick, so a negative
#: never contradicts its own positive (the paper's code drew them anywhere on the mask).
NEGATIVE_MIN_DISTANCE = 2 * HEATMAP_SIGMA
#: Width (64x64 pixels) of the band inside the cloth's outline that edge negatives are drawn from:
#: demonstrated picks lie on the edge, snapped 1-2 px inside it.
EDGE_BAND_PX = 2


def gaussian_heatmap(center, size: int = OBSERVATION_SIZE, sigma: float = HEATMAP_SIGMA) -> np.ndarray:
    """A (size, size) float32 image exp(-r^2 / 2 sigma^2) around `center` = (x, y); peak 1 at the centre."""
    return gaussian_heatmaps(np.asarray(center, dtype=np.float64)[None], size, sigma)[0]


def gaussian_heatmaps(centers, size: int = OBSERVATION_SIZE, sigma: float = HEATMAP_SIGMA) -> np.ndarray:
    """(N, size, size) float32 Gaussians around each of `centers` (N, 2) = (x, y) in pixels."""
    c = np.asarray(centers, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 2 or not np.all(np.isfinite(c)):
        raise ValueError(f"centers must be finite (N, 2) pixel coordinates (x, y), got shape {c.shape}")
    if not sigma > 0:
        raise ValueError(f"sigma must be positive, got {sigma}")
    grid = np.arange(size, dtype=np.float64)
    gx = np.exp(-((grid[None, :] - c[:, :1]) ** 2) / (2 * sigma**2))  # (N, size) along x
    gy = np.exp(-((grid[None, :] - c[:, 1:]) ** 2) / (2 * sigma**2))  # (N, size) along y
    return (gy[:, :, None] * gx[:, None, :]).astype(np.float32)


def edge_band(mask: np.ndarray, width: int = EDGE_BAND_PX) -> np.ndarray:
    """The cloth pixels of `mask` within `width` pixels of its outline (those an erosion by `width` removes)."""
    mask = np.asarray(mask, dtype=bool)
    kernel = np.ones((2 * width + 1, 2 * width + 1), np.uint8)
    inner = cv2.erode(mask.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    return mask & ~inner


def random_negative_pick(mask: np.ndarray, rng: np.random.Generator, avoid=None,
                         min_distance: float = NEGATIVE_MIN_DISTANCE, edge_share: float = 0.0) -> np.ndarray:
    """A random cloth pixel (x, y) of `mask`, at least `min_distance` from `avoid` when there is one.

    With probability `edge_share` it is drawn from the band along the outline (`edge_band`), where
    demonstrated picks lie, so the network learns which edge points are worth a move, not only that
    the cloth's inside is not. Falls back to any mask pixel when the cloth is too small to keep the
    distance. With `edge_share` 0 the generator is used exactly as before edge negatives existed.
    """
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        raise ValueError("cannot draw a negative pick from an empty mask")
    if edge_share > 0 and rng.random() < edge_share:
        mask = edge_band(mask)
    ys, xs = np.nonzero(mask)
    if avoid is not None:
        far = np.hypot(xs - avoid[0], ys - avoid[1]) >= min_distance
        if far.any():
            xs, ys = xs[far], ys[far]
    k = int(rng.integers(xs.size))
    return np.array([xs[k], ys[k]], dtype=np.float32)
