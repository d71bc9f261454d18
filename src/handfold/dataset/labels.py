"""Pick and place labels in 64x64 pixels, snapped onto the cloth as the paper's code did.

A tracked pick lands a little off the cloth now and then (the fingertips hide the point they hold);
the label is moved to the nearest pixel of the **eroded** mask of the observation before the action,
and the place to the nearest pixel of the eroded mask of the observation *after* it (where the held
point ended up). How far each moved is kept: a long snap means tracking went wrong, and such
actions are dropped with a reason rather than trained on.
"""

from __future__ import annotations

import cv2
import numpy as np

#: Erosion (pixels of 64x64, a 3x3 kernel per pixel) before snapping: a label on the cloth's very
#: edge is where mask and depth disagree most.
EROSION_PX = 1


def eroded(mask: np.ndarray, erosion: int = EROSION_PX) -> np.ndarray:
    """The mask eroded by `erosion` pixels; the mask itself when erosion would leave nothing."""
    mask = np.asarray(mask, dtype=bool)
    if erosion <= 0:
        return mask
    out = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=int(erosion),
                    borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    return out if out.any() else mask


def snap_to_mask(point, mask: np.ndarray, erosion: int = EROSION_PX) -> tuple[np.ndarray, float]:
    """The pixel (x, y) of the eroded `mask` nearest `point` (x, y), and the distance moved (pixels)."""
    target = eroded(mask, erosion)
    ys, xs = np.nonzero(target)
    if xs.size == 0:
        raise ValueError("cannot snap to an empty mask")
    p = np.asarray(point, dtype=np.float64)
    d2 = (xs - p[0]) ** 2 + (ys - p[1]) ** 2
    k = int(np.argmin(d2))
    return np.array([xs[k], ys[k]], dtype=np.float32), float(np.sqrt(d2[k]))
