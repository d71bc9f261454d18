"""The 64x64 observation: one function for recordings (training) and the cloth world (test time).

An observation is what the network sees: the workspace square cropped out of the camera image,
the cloth masked by an IR threshold (as the paper), the depth turned into **height above the
table** divided by a fixed `HEIGHT_RANGE`, background 0, resized to 64x64. A fixed range (rather
than the paper's per-image min-max) keeps thickness meaningful: one layer of fleece reads ~0.16
and a four-layer fold ~0.6 in every image, which is what depth-scale augmentation then varies.

`observe(depth, ir, geometry)` takes depth in metres, the IR image and an `ObservationGeometry`
(`handfold.geometry`: workspace crop, camera distance, IR threshold), so a 320x240 recording and
the 640x480 cloth world give equivalent observations.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import CameraModel, ObservationGeometry

#: Heights above the table (metres) map to [0, 1] over this range: 1.0 is 5 cm. A crumpled heap
#: or a four-layer fold of the 8 mm fleece stays below ~4 cm; anything higher is clipped to 1.
HEIGHT_RANGE = 0.05
#: A mask that covers more than this fraction of the workspace is not a cloth but a bad IR image
#: (saturated, or a threshold below the table's brightness).
MAX_MASK_FRACTION = 0.9
#: Fewest cloth pixels (of 64x64) an observation needs to be worth learning from.
MIN_MASK_PIXELS = 4
#: The nominal cloth's area in observation pixels: a 22 cm square seen in the 40 cm workspace
#: (0.625 cm per pixel). Visible coverage, the cue a person folds by, is the mask's area over it.
NOMINAL_CLOTH_PIXELS = (0.22 / 0.40 * 64) ** 2
#: Largest fraction of cloth pixels without a depth reading that is filled from their neighbours;
#: more than this is a hole in the depth image (glare, occlusion) and the frame is refused.
MAX_MISSING_DEPTH = 0.02


class ObservationError(ValueError):
    """A frame that cannot give a trustworthy observation (no cloth, full-frame mask, depth hole)."""


@dataclass(frozen=True)
class Observation:
    """One 64x64 observation: normalised height (0 background, 1 = HEIGHT_RANGE) and the cloth mask."""

    depth: np.ndarray  # (size, size) float32 in [0, 1]
    mask: np.ndarray  # (size, size) bool
    filled: int = 0  # cloth pixels (camera resolution) whose missing depth was filled

    @property
    def height_m(self) -> np.ndarray:
        """Height above the table in metres (what `depth` encodes)."""
        return self.depth * np.float32(HEIGHT_RANGE)


def visible_coverage(mask: np.ndarray, scale: np.ndarray | float = 1.0) -> np.ndarray:
    """The cloth's visible coverage: mask pixels over `NOMINAL_CLOTH_PIXELS`, over the last two axes.

    `scale` is an augmentation's image scale (`Transform.scale`): a sample scaled by s shows s**2
    times its state's area, so dividing by it gives the coverage of the state itself, which is what
    a network given the coverage must learn from.
    """
    area = np.asarray(mask, dtype=bool).sum(axis=(-2, -1)).astype(np.float64)
    return (area / np.square(np.asarray(scale, dtype=np.float64)) / NOMINAL_CLOTH_PIXELS).astype(np.float32)


def _fill_missing(height: np.ndarray, valid: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """Fill `missing` pixels with the mean of their valid 3x3 neighbours, growing inwards (sensor
    dropouts on the cloth are small; only cloth pixels with a reading contribute)."""
    value = np.where(valid, height, 0.0).astype(np.float32)
    known = valid.astype(np.float32)
    todo = missing.copy()
    while todo.any():
        total = cv2.boxFilter(value, -1, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
        count = cv2.boxFilter(known, -1, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
        reach = todo & (count > 0)
        if not reach.any():  # a missing region with no valid cloth next to it at all
            value[todo] = 0.0
            break
        value[reach] = total[reach] / count[reach]
        known[reach] = 1.0
        todo &= ~reach
    return value


def observe(depth: np.ndarray, ir: np.ndarray, geometry: ObservationGeometry) -> Observation:
    """Camera depth (metres, NaN or 0 = no reading) and IR (uint8) -> the 64x64 observation.

    Steps: crop the workspace; mask = IR > threshold; height = distance - depth on the mask, 0
    elsewhere; fill small depth dropouts on the cloth (refuse more than MAX_MISSING_DEPTH); height /
    HEIGHT_RANGE clipped to [0, 1]; the mask resized by nearest neighbour and the height by area
    averaging over cloth pixels only (so the cloth's edge is not darkened by the table's zeros).
    Raises ObservationError for an empty or full-frame mask or a depth hole on the cloth.
    """
    depth = np.asarray(depth)
    ir = np.asarray(ir)
    if depth.ndim != 2 or ir.ndim != 2 or depth.shape != ir.shape:
        raise ValueError(f"depth and ir must be 2-D images of one size, got {depth.shape} and {ir.shape}")
    u0, v0, size = geometry.crop
    h, w = depth.shape
    if u0 < 0 or v0 < 0 or u0 + size > w or v0 + size > h:
        raise ValueError(f"the workspace crop {geometry.crop} does not fit the {w}x{h} image")
    d = depth[v0:v0 + size, u0:u0 + size].astype(np.float32)
    cloth = ir[v0:v0 + size, u0:u0 + size] > geometry.ir_threshold
    n_cloth = int(cloth.sum())
    fraction = n_cloth / cloth.size
    if fraction > MAX_MASK_FRACTION:
        raise ObservationError(f"the IR mask covers {fraction:.0%} of the workspace (more than "
                               f"{MAX_MASK_FRACTION:.0%}): the IR image is saturated or the threshold "
                               f"{geometry.ir_threshold} is below the table's brightness")
    missing = cloth & ~(np.isfinite(d) & (d > 0))
    n_missing = int(missing.sum())
    if n_cloth and n_missing > MAX_MISSING_DEPTH * n_cloth:
        raise ObservationError(f"{n_missing} of the {n_cloth} cloth pixels ({n_missing / n_cloth:.0%}) have no "
                               f"depth reading (more than {MAX_MISSING_DEPTH:.0%}): a hole in the depth image")
    height = np.where(cloth, np.float32(geometry.distance) - np.nan_to_num(d, nan=0.0), 0.0).astype(np.float32)
    if n_missing:
        height = _fill_missing(height, cloth & ~missing, missing)
    norm = np.clip(height / np.float32(HEIGHT_RANGE), 0.0, 1.0).astype(np.float32)
    out = (geometry.size, geometry.size)
    mask = cv2.resize(cloth.astype(np.uint8), out, interpolation=cv2.INTER_NEAREST).astype(bool)
    weight = cv2.resize(cloth.astype(np.float32), out, interpolation=cv2.INTER_AREA)
    total = cv2.resize(norm * cloth, out, interpolation=cv2.INTER_AREA)
    value = np.divide(total, weight, out=np.zeros_like(total), where=weight > 1e-6)
    value = np.where(mask, value, 0.0).astype(np.float32)
    if int(mask.sum()) < MIN_MASK_PIXELS:
        raise ObservationError(f"the IR mask holds {int(mask.sum())} of {geometry.size}x{geometry.size} pixels "
                               f"(fewer than {MIN_MASK_PIXELS}): no cloth in view, or the IR threshold "
                               f"{geometry.ir_threshold} is too high")
    return Observation(depth=value, mask=mask, filled=n_missing)


def observe_frame(frame, camera: CameraModel) -> Observation:
    """The observation of a cloth-world `Frame` seen by `camera` (what the policy does at test time)."""
    return observe(frame.depth, frame.ir, ObservationGeometry.of(camera))


def observe_recording(recording, frame: int, within: tuple[int, int] | None = None) -> tuple[Observation, int]:
    """The observation at colour frame `frame` of a Recording: the depth frame nearest it (within
    the still interval `within` = [start, end) if given) and the IR frame taken with that depth.

    Returns the observation and the colour frame it was taken from. Raises ObservationError when
    the frame lies outside the recording, there is no depth frame in the interval, or no IR stream.
    """
    n = recording.n_frames
    if not (0 <= int(frame) < n):
        raise ObservationError(f"observation frame {frame} lies outside the recording's {n} frames")
    if recording.ir is None:
        raise ObservationError(f"{recording.path} has no IR stream (ir.mp4) to mask the cloth with")
    k = recording.depth_index_near(int(frame), within=None if within is None else tuple(within))
    if k is None:
        where = "in the recording" if within is None else f"within the still interval {list(within)}"
        raise ObservationError(f"no depth frame near frame {frame} {where}")
    colour = int(recording.depth_frame_index[k])
    obs = observe(recording.depth(k), recording.ir[colour], ObservationGeometry.of(recording.camera))
    return obs, colour
