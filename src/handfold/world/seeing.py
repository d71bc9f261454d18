"""The seeing demonstrator: a "human" that smooths and folds from what the overhead camera shows.

A person folding a cloth sees its outline and how thick it lies, and knows its size. They do not
know which fibre is which, nor which side is up, and they cannot try a move and take it back. This
demonstrator is handed exactly that: a `View` (the depth image and the IR image of one camera
frame), the camera model and the cloth's nominal size. It never sees the world
or the particles, so every demonstration it makes is a function of the observation a learner gets.

It works on a top-down map of the table (`TopDown`: 2.5 mm cells, the cloth mask from the IR image,
the height above the table from depth) and remembers two things between moves, as a person keeps
the goal in mind: the square it means to lay the cloth out in, and the first fold's crease. Its
numbers are one `SeeingSettings`; its planning is two planners that `SeeingDemonstrator` composes:

- **Target square** (`SmoothingPlanner.fit_square`): a square of the cloth's size turned to the
  outline's straight edges (the 4-fold mean direction of the mask's gradient, +-6 degrees), shifted
  up to 6 cm along each of its axes from the cloth's mass centre (the height-weighted centroid:
  thicker means more cloth) where it covers most of the cloth while its sides run along most of the
  cloth's outline: a cloth folded in half lies in one half of its square with three sides on the
  square's, not in the middle. The square's centre is kept within `SeeingSettings.centre_range` of
  the table's centre in x and y and replaced only when a refit overlaps clearly better
  (`SeeingSettings.refit_margin`).
- **Smoothing** (`SmoothingPlanner`), until the visible coverage reaches
  `SeeingSettings.smooth_coverage`: the largest gap of the square not covered by cloth says where
  to pull, at the outline point nearest the gap's deepest point. With `SeeingSettings.pull`
  "normal" (the default, which made the shipped recordings) the pull carries that edge
  `SeeingSettings.pull_length` straight out along the outline's outward normal there, so where a
  pull ends follows from the pick and the outline beside it, which a learner sees; with "gap" it
  carries it across the gap to its deepest point and `SeeingSettings.overshoot` beyond, an end
  that depends on the square kept in mind and that a network learns far worse (docs/design.md,
  section 6). The pick sits just inside the outline, where the paper's rule grasps every layer.
- **Folding** (`FoldingPlanner`): the cloth's corners are the points of the mask reaching farthest
  out along the square's diagonals; the first fold lays a corner (drawn at random) on the opposite
  one. The second fold finds the triangle on the view (its smallest enclosing triangle), takes the
  vertices nearest the first crease's ends and lays one on the other.

The grasp width follows the paper's rule on the 64x64 observation (`paper_grasp_width`), as the
robot's does, so what is demonstrated is what a learned policy executes. The settings' defaults were
tuned on crumpled seeds 5000-5031 and flat seeds 300-323, which no recording, evaluation or
`benchmarks/demonstrator.py` run uses.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..checks import number
from ..geometry import ObservationGeometry
from .camera import IR_CLOTH_THRESHOLD, Camera, Frame
from .demonstrator import Action

#: Where a smoothing pull can end (`SeeingSettings.pull`).
PULLS = ("gap", "normal")
#: A planned move before its grasp width is decided: (pick, place) table points in metres.
Move = tuple[np.ndarray, np.ndarray]


def _plain(value: object) -> object:
    """A NumPy scalar as the Python number it holds; anything else as it is."""
    return value.item() if isinstance(value, np.generic) else value


@dataclass(frozen=True)
class SeeingSettings:
    """The seeing demonstrator's settings: its thresholds, insets and search ranges (lengths in
    metres, areas in square metres). The weights of the square fit's score stay with the fit.

    The defaults were tuned on crumpled seeds 5000-5031 and flat seeds 300-323; the shipped
    recordings were made with them. Invalid values raise `ValueError` on construction.
    """

    smooth_coverage: float = 0.96
    """Visible coverage (mask area over the nominal cloth area) at which smoothing stops and folding starts."""
    max_actions: int = 15
    """The episode's budget of actions: the demonstrator is done after this many, folded or not."""
    fold_reserve: int = 2
    """Actions kept for the two folds: with this many left, smoothing stops whatever the coverage."""
    cell: float = 0.0025
    """Side of one cell of the top-down map."""
    table_edge: float = 0.01
    """How far inside the table's edge every place (and the target square) stays, so nothing is laid off the table."""
    pick_inset: float = 0.003
    """How far inside the outline a pull picks: on the cloth for sure, and within the paper's edge
    distance, so the fingers take every layer there (a wide grasp)."""
    pull: str = "normal"
    """Where a smoothing pull ends: "gap" (across the gap to its deepest point and `overshoot` beyond)
    or "normal" (`pull_length` out along the outline's outward normal at the pick)."""
    overshoot: float = 0.02
    """("gap" pulls) How far past the gap's far side a pull carries the cloth edge: it drags back on release."""
    pull_length: float = 0.08
    """("normal" pulls) How far a pull carries the cloth edge along the outward normal: one length
    whatever the gap (a pulled edge drags back on release, and a gap left is pulled again)."""
    normal_blur: float = 0.01
    """("normal" pulls) Standard deviation of the blur of the mask whose gradient gives the outline's
    outward normal: the direction of the edge over a couple of centimetres, not of single cells."""
    min_gap: float = 0.0004
    """Gaps smaller than this area are not worth a move."""
    centre_range: float = 0.05
    """How far (in x and in y) the target square's centre may lie from the table's centre: a person
    lays the cloth out in the middle of the workspace, so pulls bring a drifting cloth back rather than off it."""
    refit_margin: float = 0.02
    """A refitted square replaces the remembered one only when it overlaps the mask this much better
    (intersection over union), so the goal does not wander from move to move."""
    fit_turns: tuple[float, ...] = (-6.0, -3.0, 0.0, 3.0, 6.0)
    """Turns (degrees) tried about the outline's dominant direction when fitting the target square:
    the straight edges give the direction within a few degrees."""
    fit_shift: float = 0.06
    """How far the fitted square's centre may be shifted along each of its axes from the cloth's
    mass centre: a cloth folded in half lies in one half of its square, a quarter of the side off."""
    fit_shift_step: float = 0.005
    """Step of the fitted square's shifts (from -`fit_shift` to `fit_shift`)."""
    edge_tolerance: float = 0.008
    """How near a side of the fitted square an outline cell must lie to count as running along it."""
    fold1_pick_inset: float = 0.004
    """How far inside its corner the first fold picks."""
    fold1_place_inset: float = 0.015
    """How far short of the opposite corner the first fold places (the carried cloth drapes as it is laid down)."""
    fold2_pick_inset: float = 0.015
    """How far inside its triangle vertex the second fold picks."""
    fold2_place_inset: float = -0.01
    """How far short of the target vertex the second fold places (negative: beyond it)."""
    fold2_lateral: float = -0.02
    """Sideways offset of the second fold's place (negative: away from the triangle's apex)."""

    def __post_init__(self) -> None:
        for name in ("smooth_coverage", "cell", "fit_shift_step", "edge_tolerance", "pull_length", "normal_blur"):
            self._check(name, above=0)
        for name in ("table_edge", "pick_inset", "overshoot", "min_gap", "centre_range", "refit_margin",
                     "fit_shift", "fold1_pick_inset", "fold2_pick_inset"):
            self._check(name, minimum=0)
        for name in ("fold1_place_inset", "fold2_place_inset", "fold2_lateral"):
            self._check(name)
        for name in ("max_actions", "fold_reserve"):
            self._check(name, integer=True, minimum=0)
        if self.pull not in PULLS:
            raise ValueError(f"SeeingSettings.pull must be one of {PULLS}, got {self.pull!r}")
        if not isinstance(self.fit_turns, tuple) or not self.fit_turns:
            raise ValueError(f"SeeingSettings.fit_turns must be a non-empty tuple of degrees, got {self.fit_turns!r}")
        turns = tuple(number(_plain(turn), f"SeeingSettings.fit_turns[{k}]") for k, turn in enumerate(self.fit_turns))
        object.__setattr__(self, "fit_turns", turns)

    def _check(self, name: str, **limits) -> None:
        """Check one field with `handfold.checks.number` and keep the plain Python number it gives
        (a NumPy integer from a caller's arithmetic is as good as an int)."""
        object.__setattr__(self, name, number(_plain(getattr(self, name)), f"SeeingSettings.{name}", **limits))

    def replace(self, **changes) -> "SeeingSettings":
        """These settings with some fields changed (validated again); an unknown name is a `ValueError`."""
        known = {field.name for field in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"unknown SeeingSettings field(s) {unknown}; known: {sorted(known)}")
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class View:
    """What the demonstrator is handed: one camera frame's depth (metres) and IR image, no more."""

    depth: np.ndarray
    ir: np.ndarray

    @staticmethod
    def of(frame: Frame) -> "View":
        """The depth and IR of a cloth-world `Frame` (its RGB and its per-pixel cloth side are dropped)."""
        return View(np.asarray(frame.depth), np.asarray(frame.ir))


class TopDown:
    """The table seen from above on a metric grid: which cells hold cloth and how high it lies.

    Cell (i, j) is centred on table point x = -half + (j + 0.5) * cell, y = -half + (i + 0.5) * cell
    (rows along +y). Built by sampling the camera images at each cell's table point.
    """

    def __init__(self, camera: Camera, half: float, cell: float) -> None:
        self.camera = camera
        self.half = half
        self.cell = cell
        self.n = int(round(2 * half / cell))
        centres = -half + (np.arange(self.n) + 0.5) * cell
        xx, yy = np.meshgrid(centres, centres)
        uv = camera.table_to_pixel(np.stack([xx, yy], axis=-1))
        self._map_u = uv[..., 0].astype(np.float32)
        self._map_v = uv[..., 1].astype(np.float32)

    def read(self, view: View) -> tuple[np.ndarray, np.ndarray]:
        """(mask, height in metres) of `view` on the grid; missing depth reads as the table."""
        ir = cv2.remap(np.asarray(view.ir, dtype=np.float32), self._map_u, self._map_v, cv2.INTER_LINEAR)
        depth = np.asarray(view.depth, dtype=np.float32)
        distance = np.float32(self.camera.config.distance)
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, distance)
        d = cv2.remap(depth, self._map_u, self._map_v, cv2.INTER_LINEAR)
        mask = ir > IR_CLOTH_THRESHOLD
        height = np.where(mask, np.maximum(distance - d, 0.0), 0.0).astype(np.float32)
        return mask, height

    def point(self, rc: np.ndarray) -> np.ndarray:
        """Grid cell(s) (row, col), possibly fractional -> table point(s) (x, y) in metres."""
        rc = np.asarray(rc, dtype=np.float64)
        return np.stack([-self.half + (rc[..., 1] + 0.5) * self.cell, -self.half + (rc[..., 0] + 0.5) * self.cell], -1)

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """Table point(s) -> nearest grid cell(s) (row, col), clipped to the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        rc = np.stack([(xy[..., 1] + self.half) / self.cell - 0.5, (xy[..., 0] + self.half) / self.cell - 0.5], -1)
        return np.clip(np.rint(rc), 0, self.n - 1).astype(int)

    def clip(self, xy: np.ndarray, edge: float) -> np.ndarray:
        """Table point(s) moved, where needed, to lie at least `edge` inside the table's edge."""
        margin = self.half - edge
        return np.clip(xy, -margin, margin)


@dataclass(frozen=True)
class Square:
    """A pose for the flat cloth: centre (x, y) in metres and turn in radians (modulo 90 degrees)."""

    centre: np.ndarray
    angle: float

    def corners(self, width: float, length: float) -> np.ndarray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array([width / 2, length / 2])
        return local @ np.array([[c, s], [-s, c]]) + self.centre


def outline(mask: np.ndarray) -> np.ndarray:
    """The mask's cells that touch a cell outside it (8-neighbourhood)."""
    return mask & ~cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)


def outline_angle(mask: np.ndarray) -> float:
    """The dominant direction of a mask's outline modulo 90 degrees (radians).

    The cloth's straight edges dominate the gradient of its (blurred) mask; averaging each gradient's
    angle times four on the unit circle folds the four sides of a square onto one direction.
    """
    soft = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 1.5)
    gx = cv2.Sobel(soft, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(soft, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.hypot(gx, gy)
    total = float(mag.sum())
    if total <= 0:
        return 0.0
    phi = np.arctan2(gy, gx)
    z = complex(float((mag * np.cos(4 * phi)).sum()), float((mag * np.sin(4 * phi)).sum()))
    return (math.atan2(z.imag, z.real) / 4) % (math.pi / 2)


def _unit(vector: np.ndarray) -> np.ndarray:
    """`vector` scaled to length 1 (a zero vector stays near zero rather than dividing by zero)."""
    return vector / max(np.linalg.norm(vector), 1e-9)


def _mass_centre(pts: np.ndarray, height: np.ndarray) -> np.ndarray:
    """The height-weighted centroid of the cloth cells at table points `pts` (thicker means more
    cloth); the plain centroid where no height was read (missing depth reads as the table)."""
    w = height.astype(np.float64)
    return (pts * w[:, None]).sum(axis=0) / float(w.sum()) if w.sum() > 1e-6 else pts.mean(axis=0)


class SmoothingPlanner:
    """The target square (fitted to the view, remembered between moves) and the pulls that fill it.

    Takes the settings, the top-down map and the cloth's nominal size; `remember_square` keeps the
    square up to date on each view, `pulls` plans the moves that fill its uncovered gaps.
    """

    def __init__(self, settings: SeeingSettings, grid: TopDown, cloth_size: tuple[float, float]) -> None:
        self.settings = settings
        self.grid = grid
        self.width, self.length = cloth_size
        self.square: Square | None = None

    # ------------------------------------------------------------------ the target square
    def square_mask(self, square: Square) -> np.ndarray:
        """The grid cells inside `square` (the cloth's size at that pose)."""
        corners = square.corners(self.width, self.length)
        rc = self.grid.cell_of(corners)  # (row, col)
        out = np.zeros((self.grid.n, self.grid.n), np.uint8)
        cv2.fillPoly(out, [rc[:, ::-1].astype(np.int32)], 1)
        return out.astype(bool)

    def on_table(self, square: Square) -> Square:
        """`square` with its centre within `centre_range` of the table's centre and shifted so all of
        it lies `table_edge` inside the table: a person lays the cloth out in the workspace's middle."""
        reach = self.settings.centre_range
        square = Square(np.clip(square.centre, -reach, reach), square.angle)
        corners = square.corners(self.width, self.length)
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        margin = self.grid.half - self.settings.table_edge
        shift = np.clip(0.0, -margin - lo, margin - hi)
        return Square(square.centre + shift, square.angle)

    def overlap(self, square: Square, mask: np.ndarray) -> float:
        """Intersection over union of `square` and the cloth mask."""
        s = self.square_mask(square)
        return float((s & mask).sum()) / max(float((s | mask).sum()), 1.0)

    def fit_square(self, mask: np.ndarray, height: np.ndarray) -> Square:
        """The square the cloth belongs to, as a person lays it out in their mind.

        The pose (turned to the outline's straight edges, by one of `fit_turns`; centre shifted up
        to `fit_shift` along each of its axes from the cloth's mass centre) that covers most of the
        cloth while laying most of the cloth's outline along its own edges: a cloth folded in half
        lies in one half of its square, its three straight sides on the square's sides, not in the
        middle of it.
        """
        settings = self.settings
        pts = self.grid.point(np.argwhere(mask))
        centre = _mass_centre(pts, height[mask])
        edge = self.grid.point(np.argwhere(outline(mask)))
        body = pts[:: max(1, len(pts) // 2000)]
        angle = outline_angle(mask)
        half = np.array([self.width / 2, self.length / 2])
        step = settings.fit_shift_step
        offsets = np.arange(-settings.fit_shift, settings.fit_shift + step / 2, step)
        best = None
        for da in np.deg2rad(np.array(settings.fit_turns)):
            a = angle + da
            c, s = math.cos(a), math.sin(a)
            rot = np.array([[c, -s], [s, c]])  # row vectors: world @ rot -> the square's axes
            local_body = body @ rot
            local_line = edge @ rot
            local_centre = centre @ rot
            for ox in offsets:
                for oy in offsets:
                    lc = local_centre + np.array([ox, oy])
                    score = self._fit_score(local_body - lc, local_line - lc, half, ox, oy, da)
                    if best is None or score > best[0]:
                        best = (score, Square(lc @ rot.T, a))
        return self.on_table(best[1])

    def _fit_score(self, body: np.ndarray, line: np.ndarray, half: np.ndarray, ox: float, oy: float,
                   da: float) -> float:
        """How well a pose fits, from the cloth's cells (`body`) and outline cells (`line`) in the
        pose's frame: the share of the cloth covered plus half the share of the outline within
        `edge_tolerance` of a side, less small penalties for the shift (`ox`, `oy`) and the turn (`da`)."""
        ub = np.abs(body)
        covered = float(np.mean((ub[:, 0] <= half[0]) & (ub[:, 1] <= half[1])))
        ul = np.abs(line)
        gap = np.minimum(np.abs(ul[:, 0] - half[0]), np.abs(ul[:, 1] - half[1]))
        along = float(np.mean(gap <= self.settings.edge_tolerance))
        return covered + 0.5 * along - 0.5 * math.hypot(ox, oy) - 0.2 * abs(da)

    def remember_square(self, mask: np.ndarray, height: np.ndarray) -> Square:
        """Keep the remembered target square unless a refit overlaps the cloth clearly better
        (by `refit_margin`); the first view's fit is remembered as it is. Returns the square kept."""
        fit = self.fit_square(mask, height)
        margin = self.settings.refit_margin
        if self.square is None or self.overlap(fit, mask) > self.overlap(self.square, mask) + margin:
            self.square = fit
        return self.square

    # ------------------------------------------------------------------ the pulls
    def pulls(self, mask: np.ndarray) -> list[Move]:
        """Pulls that fill the remembered square's uncovered gaps, the largest gap first.

        For each gap of at least `min_gap`: its deepest point (farthest from the cloth), the outline
        point nearest it, and a pull of that edge (`_pull`), picked `pick_inset` inside the outline.
        """
        grid = self.grid
        gap = (self.square_mask(self.square) & ~mask).astype(np.uint8)
        gap = cv2.morphologyEx(gap, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(gap, connectivity=8)
        away = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)
        outline_rc = np.argwhere(outline(mask))
        if outline_rc.size == 0:
            return []
        normals = self.outward_normals(mask) if self.settings.pull == "normal" else None
        moves = []
        for k in range(1, n):
            area = stats[k, cv2.CC_STAT_AREA] * grid.cell ** 2
            if area < self.settings.min_gap:
                continue
            far = np.where(labels == k, away, -1.0)
            g_rc = np.array(np.unravel_index(int(np.argmax(far)), far.shape))
            e_rc = outline_rc[int(np.argmin(((outline_rc - g_rc) ** 2).sum(axis=1)))]
            normal = None if normals is None else normals[e_rc[0], e_rc[1]]
            move = self._pull(mask, grid.point(g_rc), grid.point(e_rc), normal)
            if move is not None:
                moves.append((area, *move))
        moves.sort(key=lambda m: -m[0])
        return [(p, q) for _, p, q in moves]

    def outward_normals(self, mask: np.ndarray) -> np.ndarray:
        """(n, n, 2) unit vectors (x, y) pointing out of the cloth: minus the gradient of the mask
        blurred by `normal_blur`; zero where the blurred mask is flat."""
        sigma = self.settings.normal_blur / self.grid.cell
        soft = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), sigma)
        grad = np.stack([cv2.Sobel(soft, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(soft, cv2.CV_32F, 0, 1, ksize=3)], -1)
        size = np.linalg.norm(grad, axis=-1, keepdims=True)
        return np.where(size > 1e-6, -grad / np.maximum(size, 1e-6), 0.0).astype(np.float64)

    def _pull(self, mask: np.ndarray, g: np.ndarray, e: np.ndarray, normal: np.ndarray | None = None) -> Move | None:
        """The pull of the outline point `e` for the gap whose deepest point is `g`: with an outward
        unit `normal` ("normal" pulls, a zero one meaning flat: towards `g` instead) `pull_length`
        along it, else across to `g` and `overshoot` beyond. Picked `pick_inset` inside the outline
        (at `e` itself where that is off the mask); None when `g` and `e` coincide."""
        settings = self.settings
        depth = float(np.linalg.norm(g - e))
        if depth < 1e-6:
            return None
        if normal is not None and np.any(normal):
            direction, length = normal, settings.pull_length
        else:
            direction = (g - e) / depth
            length = depth + settings.overshoot if normal is None else settings.pull_length
        pick = e - settings.pick_inset * direction
        rc = self.grid.cell_of(pick)
        if not mask[rc[0], rc[1]]:
            pick = e
        return pick, self.grid.clip(e + length * direction, settings.table_edge)


class FoldingPlanner:
    """The two folds: a corner onto the opposite one, then the triangle's crease ends onto each other.

    Takes the settings, the top-down map, the cloth's nominal size and the random generator that
    draws which corner and which end go first; remembers the first fold's crease for the second.
    """

    def __init__(self, settings: SeeingSettings, grid: TopDown, cloth_size: tuple[float, float],
                 rng: np.random.Generator) -> None:
        self.settings = settings
        self.grid = grid
        self.width, self.length = cloth_size
        self.rng = rng
        self.crease: np.ndarray | None = None  # the first fold's crease ends, seen before it

    def corners(self, mask: np.ndarray, square: Square) -> np.ndarray:
        """The cloth's four corners as seen: for each corner of the target square, the cloth point
        reaching farthest out along that corner's diagonal (the square may sit a few degrees off)."""
        ideal = square.corners(self.width, self.length)
        pts = self.grid.point(np.argwhere(mask))
        centre = pts.mean(axis=0)
        out = []
        for corner in ideal:
            diagonal = (corner - square.centre) / np.linalg.norm(corner - square.centre)
            out.append(pts[int(np.argmax((pts - centre) @ diagonal))])
        return np.array(out)

    def first_fold(self, mask: np.ndarray, square: Square) -> Move:
        """A corner drawn at random laid onto the opposite one; the other two corners are the crease,
        remembered for the second fold."""
        settings = self.settings
        corners = self.corners(mask, square)
        start = int(self.rng.integers(4))
        self.crease = np.array([corners[(start + 1) % 4], corners[(start + 3) % 4]])
        pick = corners[start]
        target = corners[(start + 2) % 4]
        inward = _unit(target - pick)
        pick = pick + inward * settings.fold1_pick_inset
        place = self.grid.clip(target - inward * settings.fold1_place_inset, settings.table_edge)
        return pick, place

    def second_fold(self, mask: np.ndarray) -> Move:
        """One end of the folded triangle's crease (drawn at random) laid onto the other, the place
        offset sideways by `fold2_lateral` from the apex."""
        settings = self.settings
        pts = self._triangle(mask)
        apex = self._apex(pts)
        ends = [pts[(apex + 1) % 3], pts[(apex + 2) % 3]]
        cells = self.grid.point(np.argwhere(mask))
        ends = [cells[int(np.argmin(((cells - e) ** 2).sum(axis=1)))] for e in ends]
        if self.rng.random() < 0.5:
            ends = ends[::-1]
        pick, target = ends
        inward = _unit(target - pick)
        side = np.array([-inward[1], inward[0]])
        if side @ (pts[apex] - (pick + target) / 2) < 0:
            side = -side
        pick = pick + inward * settings.fold2_pick_inset
        place = self.grid.clip(target - inward * settings.fold2_place_inset + side * settings.fold2_lateral,
                               settings.table_edge)
        return pick, place

    def _triangle(self, mask: np.ndarray) -> np.ndarray:
        """The vertices (table points) of the smallest triangle enclosing the mask's largest outline."""
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        contour = max(contours, key=cv2.contourArea)
        _, tri = cv2.minEnclosingTriangle(contour.astype(np.float32))
        tri = tri.reshape(3, 2)[:, ::-1]  # (row, col)
        return self.grid.point(tri)

    def _apex(self, pts: np.ndarray) -> int:
        """Which vertex of the triangle `pts` is its apex, the one away from the crease: the vertex
        not nearest either end of the remembered first crease (those ends stayed where they were),
        else the widest angle (a folded square's right angle)."""
        angles = []
        for k in range(3):
            a, b = pts[(k + 1) % 3] - pts[k], pts[(k + 2) % 3] - pts[k]
            angles.append(abs(math.acos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12), -1, 1))))
        apex = int(np.argmax(angles))
        if self.crease is not None:
            near = [int(np.argmin(np.linalg.norm(pts - end, axis=1))) for end in self.crease]
            if near[0] != near[1]:
                apex = 3 - near[0] - near[1]
        return apex


class SeeingDemonstrator:
    """Smooths and double-folds a square cloth from camera frames alone (see the module docstring).

    `decide(view)` plans the next action from one `View`; `advance(action)` counts it as done; `step(world)`
    does both on a `ClothWorld`, seeing it only through a noise-free render of its camera. The
    phases (smooth, fold1, fold2, done) are kept here; the moves come from a `SmoothingPlanner` and
    a `FoldingPlanner`, the grasp width from the paper's rule on the observation.
    """

    def __init__(self, camera: Camera, table_half: float, cloth_size: tuple[float, float] = (0.22, 0.22),
                 seed: int = 0, *, settings: SeeingSettings | None = None, **changes) -> None:
        self.settings = (settings or SeeingSettings()).replace(**changes)
        self.camera = camera
        self.grid = TopDown(camera, table_half, self.settings.cell)
        self.width, self.length = float(cloth_size[0]), float(cloth_size[1])
        size = (self.width, self.length)
        self.smoothing = SmoothingPlanner(self.settings, self.grid, size)
        self.folding = FoldingPlanner(self.settings, self.grid, size, np.random.default_rng(seed))
        self.actions_taken = 0
        self.phase = "smooth"

    @classmethod
    def for_world(cls, world, seed: int = 0, *, settings: SeeingSettings | None = None,
                  **changes) -> "SeeingDemonstrator":
        """A demonstrator for `world`'s camera, table and cloth size; it keeps no reference to the world.

        `changes` (e.g. ``max_actions=12``) replace fields of `settings` (by default `SeeingSettings()`).
        """
        cloth = world.config.cloth
        return cls(world.camera, world.config.table.half, (cloth.width, cloth.length),
                   seed=seed, settings=settings, **changes)

    @property
    def max_actions(self) -> int:
        """The episode's budget of actions (`SeeingSettings.max_actions`)."""
        return self.settings.max_actions

    @property
    def square(self) -> Square | None:
        """The remembered target square (None before the first view)."""
        return self.smoothing.square

    # ------------------------------------------------------------------ seeing
    def coverage(self, mask: np.ndarray, height: np.ndarray) -> float:
        """Visible coverage: the cloth's area seen from above over its nominal area. Each cell is
        shrunk by the perspective that makes a surface `height` nearer the camera look larger."""
        distance = float(self.camera.config.distance)
        scale = ((distance - height[mask]) / distance) ** 2
        return float(scale.sum()) * self.grid.cell ** 2 / (self.width * self.length)

    def fit_square(self, mask: np.ndarray, height: np.ndarray) -> Square:
        """The target square fitted to this mask and height (`SmoothingPlanner.fit_square`), not remembered."""
        return self.smoothing.fit_square(mask, height)

    # ------------------------------------------------------------------ acting
    def done(self) -> bool:
        return self.phase == "done" or self.actions_taken >= self.max_actions

    def advance(self, action: Action) -> None:
        """Count `action` as done: one fewer left, and after a fold the next phase."""
        self.actions_taken += 1
        if action.phase == "fold1":
            self.phase = "fold2"
        elif action.phase == "fold2":
            self.phase = "done"

    def take_over_second_fold(self) -> None:
        """Go on from a cloth someone else has folded once: the next action is the second fold, its
        apex judged on the view alone (no crease of a first fold of its own is remembered)."""
        self.phase = "fold2"
        self.folding.crease = None

    def step(self, world, noise: bool = False) -> Action | None:
        """See `world` through its camera (noise-free, as the recordings store it, unless `noise`),
        choose, execute and count the next action."""
        action = self.decide(View.of(world.render(noise=noise)))
        if action is None:
            return None
        world.pick_and_place(action.pick, action.place, action.grasp_width)
        self.advance(action)
        return action

    def decide(self, view: View) -> Action | None:
        """The next action for the cloth in `view` (None when finished).

        Smoothing gives way to folding once the visible coverage reaches `smooth_coverage`, when
        only `fold_reserve` actions are left, or when the square has no gap worth a pull.
        """
        if self.done():
            return None
        mask, height = self.grid.read(view)
        if not mask.any():
            from ..dataset.observation import ObservationError

            raise ObservationError("the view shows no cloth (empty IR mask): nothing to smooth or fold")
        self._enter_phase(mask, height)
        if self.phase in ("smooth", "fold1"):
            self.smoothing.remember_square(mask, height)
        if self.phase == "smooth":
            pulls = self.smoothing.pulls(mask)
            if pulls:
                return self._action(view, *pulls[0], "smooth")
            self.phase = "fold1"
        if self.phase == "fold1":
            return self._action(view, *self.folding.first_fold(mask, self.smoothing.square), "fold1")
        return self._action(view, *self.folding.second_fold(mask), "fold2")

    def _enter_phase(self, mask: np.ndarray, height: np.ndarray) -> None:
        """Stop smoothing when the cloth covers enough of its area or the folds need the actions left."""
        left = self.max_actions - self.actions_taken
        if self.phase == "smooth" and (self.coverage(mask, height) >= self.settings.smooth_coverage
                                       or left <= self.settings.fold_reserve):
            self.phase = "fold1"

    def _action(self, view: View, pick: np.ndarray, place: np.ndarray, phase: str) -> Action:
        """The planned move as an `Action`, with the grasp width the robot would use for it."""
        return Action(pick, place, self.grasp_width(view, pick, place), phase)

    def grasp_width(self, view: View, pick: np.ndarray, place: np.ndarray) -> float:
        """The paper's grasp width for this pick and place, decided as the robot decides it: on the
        64x64 observation's mask, with the pick at the nearest mask pixel (a learned policy only
        picks mask pixels, and the dataset snaps a tracked pick onto the mask too)."""
        from ..dataset.labels import snap_to_mask
        from ..dataset.observation import observe

        geometry = ObservationGeometry.of(self.camera)
        obs = observe(view.depth, view.ir, geometry)
        pick_px, _ = snap_to_mask(geometry.to_observation(self.camera.table_to_pixel(pick)), obs.mask, erosion=0)
        place_px = np.clip(np.rint(geometry.to_observation(self.camera.table_to_pixel(place))), 0, geometry.size - 1)
        return geometry.grasp_width(obs.mask, pick_px, place_px)
