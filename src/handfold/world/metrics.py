"""The paper's metrics, computed from a top-down cloth mask as an experimenter would.

- **Coverage** (the paper's intermediate smoothing coverage, ISC, when maximised over an episode):
  the mask's area over the area of the same cloth lying flat.
- **IoU**: intersection over union of the mask with the goal mask (the cloth folded twice into the
  small triangle), after the translation and rotation that match them best.
- **Success**: the paper judged success by eye ("the triangle reached by folding the smoothed square
  twice, with at most one minor defect"); here it is the quantitative stand-in `is_success`,
  whose thresholds are justified in its docstring.

All functions take boolean masks on a square metric grid (`pixel_size` metres per pixel), so they
serve a rendered observation, a real camera's mask or a synthetic test shape alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

#: Best-alignment IoU with the goal that counts as "folded into the triangle" (see `is_success`).
SUCCESS_IOU = 0.80
#: Coverage above which the cloth cannot be folded twice (an ideal double fold covers 0.25).
SUCCESS_MAX_COVERAGE = 0.35
#: How close (as a fraction of the cloth's shorter side) each pair of opposite corners must lie for
#: the cloth to count as folded twice: 0.3 x 22 cm = 6.6 cm, between what real double folds leave
#: and what a heap with a triangle's outline shows (docs/design.md, section 9).
CORNER_TOLERANCE = 0.3


def _clip_halfplane(poly: np.ndarray, point: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of convex `poly` where (x - point) . normal >= 0."""
    out = []
    n = len(poly)
    for k in range(n):
        cur, nxt = poly[k], poly[(k + 1) % n]
        dc, dn = np.dot(cur - point, normal), np.dot(nxt - point, normal)
        if dc >= 0:
            out.append(cur)
        if (dc >= 0) != (dn >= 0):
            t = dc / (dc - dn)
            out.append(cur + t * (nxt - cur))
    return np.array(out) if len(out) >= 3 else np.zeros((0, 2))


def fold_polygons(polygons: list[np.ndarray], source: np.ndarray, target: np.ndarray) -> list[np.ndarray]:
    """Fold flat convex pieces so that point `source` lands on `target` (both (2,) metres).

    The fold line is the perpendicular bisector of source-target; the part on the source's side is
    mirrored across it, the rest stays.
    """
    source, target = np.asarray(source, float), np.asarray(target, float)
    mid = (source + target) / 2
    normal = target - mid
    normal /= np.linalg.norm(normal)
    out = []
    for poly in polygons:
        stay = _clip_halfplane(poly, mid, normal)
        moved = _clip_halfplane(poly, mid, -normal)
        if len(stay):
            out.append(stay)
        if len(moved):
            d = (moved - mid) @ normal
            out.append((moved - 2 * d[:, None] * normal)[::-1])
    return out


def goal_polygons(width: float = 0.22, length: float = 0.22) -> list[np.ndarray]:
    """The ideal twice-folded cloth: corner to opposite corner, then the new ends together.

    Returns convex pieces (metres) whose union is the goal silhouette, centred on its centroid. For
    the paper's square this is the right isosceles triangle with legs side/sqrt(2).
    """
    w, l = width / 2, length / 2
    a, b, c, d = np.array([-w, -l]), np.array([w, -l]), np.array([w, l]), np.array([-w, l])
    pieces = fold_polygons([np.array([a, b, c, d])], a, c)
    pieces = fold_polygons(pieces, b, d)
    mask_pts = np.concatenate(pieces)
    centre = mask_pts.mean(axis=0)
    return [p - centre for p in pieces]


def rasterize(polygons: list[np.ndarray], shape: tuple[int, int], pixel_size: float, angle: float = 0.0,
              offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Boolean mask of the union of `polygons` (metres), turned by `angle`, centred in the image.

    Image rows run along -y (as the overhead camera's), columns along +x.
    """
    h, w = shape
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    mask = np.zeros(shape, dtype=np.uint8)
    shift = 4
    for poly in polygons:
        xy = poly @ rot.T + np.asarray(offset)
        u = xy[:, 0] / pixel_size + (w - 1) / 2
        v = -xy[:, 1] / pixel_size + (h - 1) / 2
        pts = np.round(np.stack([u, v], 1) * (1 << shift)).astype(np.int32)
        cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=shift)
    return mask.astype(bool)


def coverage(mask: np.ndarray, flat_pixels: float) -> float:
    """Fraction of the flat cloth's area that the mask covers (1.0 = fully smoothed)."""
    if flat_pixels <= 0:
        raise ValueError(f"flat_pixels must be > 0, got {flat_pixels}")
    return float(np.count_nonzero(mask)) / float(flat_pixels)


def _correlate_iou(mask_f: np.ndarray, mask_area: float, template: np.ndarray) -> float:
    """Best IoU over all integer translations of `template` against a mask given by its FFT."""
    area_t = float(template.sum())
    if area_t == 0:
        return 0.0
    t_f = np.fft.rfft2(template.astype(np.float64), s=_padded(template.shape))
    inter = np.fft.irfft2(mask_f * np.conj(t_f), s=_padded(template.shape))
    best = float(inter.max())
    return best / (mask_area + area_t - best)


def _padded(shape: tuple[int, int]) -> tuple[int, int]:
    return 2 * shape[0], 2 * shape[1]


@dataclass(frozen=True)
class Alignment:
    """Result of the best rigid alignment between a mask and the goal shape."""

    iou: float
    angle: float  # radians, rotation of the goal that matched best


def best_iou(mask: np.ndarray, goal: list[np.ndarray], pixel_size: float,
             coarse_step_deg: float = 5.0, fine_step_deg: float = 1.0) -> Alignment:
    """IoU of `mask` with the goal polygons after the best translation and rotation.

    Rotation is searched over the full circle on a half-resolution grid every `coarse_step_deg`,
    then refined at full resolution every `fine_step_deg` around the best; translation is searched
    exhaustively (every pixel shift) by FFT cross-correlation for each rotation.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2 or mask.shape[0] != mask.shape[1]:
        raise ValueError(f"mask must be a square 2-D array, got shape {mask.shape}")
    area = float(mask.sum())
    if area == 0:
        return Alignment(0.0, 0.0)
    half = cv2.resize(mask.astype(np.float32), None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    half_f = np.fft.rfft2(half.astype(np.float64), s=_padded(half.shape))
    half_area = float(half.sum())
    coarse = np.deg2rad(np.arange(0.0, 360.0, coarse_step_deg))
    scores = [
        _correlate_iou(half_f, half_area, rasterize(goal, half.shape, pixel_size * 2, a).astype(np.float64))
        for a in coarse
    ]
    start = coarse[int(np.argmax(scores))]
    full_f = np.fft.rfft2(mask.astype(np.float64), s=_padded(mask.shape))
    fine = start + np.deg2rad(np.arange(-coarse_step_deg, coarse_step_deg + 1e-9, fine_step_deg))
    best = Alignment(0.0, 0.0)
    for a in fine:
        iou = _correlate_iou(full_f, area, rasterize(goal, mask.shape, pixel_size, a))
        if iou > best.iou:
            best = Alignment(iou, float(a % (2 * math.pi)))
    return best


def corners_met(positions: np.ndarray, corners: np.ndarray, side: float,
                tolerance: float = CORNER_TOLERANCE) -> bool:
    """True when both pairs of opposite corners lie together (within `tolerance` x `side`, in xy).

    Folding the square corner to corner puts A on C; folding the triangle in half puts B on D. A
    human judge sees this at a glance; a silhouette alone does not show it (a crumpled heap can have
    a triangle's outline).
    """
    p = np.asarray(positions)[np.asarray(corners)][:, :2]
    limit = tolerance * side
    return bool(np.linalg.norm(p[0] - p[2]) <= limit and np.linalg.norm(p[1] - p[3]) <= limit)


def is_success(best_iou_over_episode: float, coverage_at_best: float, folded_at_best: bool) -> bool:
    """Quantitative stand-in for the paper's "folded twice into the triangle, <= 1 minor defect".

    - IoU >= 0.80 after best alignment. An ideal first fold (the big triangle) scores at most 0.50
      against the small goal triangle, so a cloth folded once always fails; a double fold with one
      corner of one layer misplaced by 2 cm, or a 1.5 cm wide wrinkle along one edge, still scores
      above 0.80, while two such defects together fall below it (`tests/test_metrics.py`
      measures these shapes).
    - coverage <= 0.35 at that step: the silhouette must be small enough to be four layers thick
      (an ideal double fold covers 0.25).
    - the cloth is folded at that step (`corners_met`: each pair of opposite corners together). A
      compact crumpled heap can match the triangle's outline (docs/design.md, section 9), and a
      person would not call that folded. The corner tolerance (6.6 cm for the 22 cm cloth) admits
      the drag a real second fold gives the first pair.
    """
    return (best_iou_over_episode >= SUCCESS_IOU and coverage_at_best <= SUCCESS_MAX_COVERAGE
            and bool(folded_at_best))


def episode_success(history: list) -> tuple[int, bool]:
    """(index of the best-IoU step, success) over a list of per-step `Metrics`."""
    if not history:
        raise ValueError("an episode needs at least one measurement")
    best = int(np.argmax([m.iou for m in history]))
    m = history[best]
    return best, is_success(m.iou, m.coverage, m.folded)
