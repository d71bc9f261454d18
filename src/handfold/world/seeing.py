"""The seeing demonstrator: a "human" that smooths and folds from what the overhead camera shows.

A person folding a cloth sees its outline and how thick it lies, and knows its size. They do not
know which fibre is which, nor which side is up, and they cannot try a move and take it back. This
demonstrator is handed exactly that: a `View` (the depth image and the IR image of one camera
frame), the camera model and the cloth's nominal size. It never sees the world
or the particles, so every demonstration it makes is a function of the observation a learner gets.

It works on a top-down map of the table (`TopDown`: 2.5 mm cells, the cloth mask from the IR image,
the height above the table from depth) and remembers two things between moves, as a person keeps
the goal in mind: the square it means to lay the cloth out in, and the first fold's crease.

- **Target square** (`fit_square`): a square of the cloth's size turned to the outline's straight
  edges (the 4-fold mean direction of the mask's gradient, +-6 degrees), shifted up to 6 cm along
  each of its axes from the cloth's mass centre (the height-weighted centroid: thicker means more cloth) where it covers most
  of the cloth while its sides run along most of the cloth's outline: a cloth folded in half lies in
  one half of its square with three sides on the square's, not in the middle. The square's centre is
  kept within `CENTRE_RANGE` of the table's centre in x and y and replaced only when a refit overlaps clearly better.
- **Smoothing**, until the visible coverage reaches `SMOOTH_COVERAGE`: the largest gap of the square
  not covered by cloth is filled by pulling the outline point nearest its deepest point across it,
  to that point and `OVERSHOOT` beyond. The pick sits just inside the outline, where the paper's rule grasps
  every layer.
- **Folding**: the cloth's corners are the points of the mask reaching farthest out along the
  square's diagonals; the first fold lays a corner (drawn at random) on the opposite one. The
  second fold finds the triangle on the view (its smallest enclosing triangle), takes the vertices
  nearest the first crease's ends and lays one on the other.

The grasp width follows the paper's rule on the 64x64 observation (`paper_grasp_width`), as the
robot's does, so what is demonstrated is what a learned policy executes. The constants were tuned
on crumpled seeds 5000-5031 and flat seeds 300-323, which no recording, evaluation or
`benchmarks/demonstrator.py` run uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .actions import paper_grasp_width
from .camera import IR_CLOTH_THRESHOLD, Camera, Frame
from .demonstrator import Action

#: Visible coverage (mask area over the nominal cloth area) at which smoothing stops and folding starts.
SMOOTH_COVERAGE = 0.96
#: Side of one cell of the top-down map (metres).
CELL = 0.0025
#: How far inside the outline a pull picks (metres): on the cloth for sure, and within the paper's
#: edge distance, so the fingers take every layer there (a wide grasp).
PICK_INSET = 0.003
#: How far past the gap's far side a pull carries the cloth edge (metres): it drags back on release.
OVERSHOOT = 0.02
#: Gaps smaller than this (square metres) are not worth a move.
MIN_GAP = 0.0004
#: How far (metres, in x and in y) the target square's centre may lie from the table's centre: a person lays the
#: cloth out in the middle of the workspace, so pulls bring a drifting cloth back rather than off it.
CENTRE_RANGE = 0.05
#: A refitted square replaces the remembered one only when it overlaps the mask this much better.
REFIT_MARGIN = 0.02
#: Fold insets (metres): how far inside its corner a fold picks and how far short of the target
#: corner it places (negative: beyond it; the carried cloth drapes as it is laid down), and the
#: sideways offset of the second fold's place (negative: away from the triangle's apex).
FOLD1_PICK_INSET, FOLD1_PLACE_INSET = 0.004, 0.015
FOLD2_PICK_INSET, FOLD2_PLACE_INSET, FOLD2_LATERAL = 0.015, -0.01, -0.02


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

    def __init__(self, camera: Camera, half: float, cell: float = CELL) -> None:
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


class SeeingDemonstrator:
    """Smooths and double-folds a square cloth from camera frames alone (see the module docstring).

    `decide(view)` plans the next action from one `View`; `advance(action)` counts it as done; `step(world)`
    does both on a `ClothWorld`, seeing it only through a noise-free render of its camera.
    """

    def __init__(self, camera: Camera, table_half: float, cloth_size: tuple[float, float] = (0.22, 0.22),
                 seed: int = 0, max_actions: int = 15,
                 smooth_coverage: float = SMOOTH_COVERAGE) -> None:
        self.camera = camera
        self.grid = TopDown(camera, table_half)
        self.width, self.length = float(cloth_size[0]), float(cloth_size[1])
        self.rng = np.random.default_rng(seed)
        self.max_actions = max_actions
        self.smooth_coverage = smooth_coverage
        self.margin = table_half - 0.01
        self.actions_taken = 0
        self.phase = "smooth"
        self.square: Square | None = None
        self._crease: np.ndarray | None = None  # the first fold's crease ends, seen before it

    @classmethod
    def for_world(cls, world, seed: int = 0, max_actions: int = 15, **options) -> "SeeingDemonstrator":
        """A demonstrator for `world`'s camera, table and cloth size; it keeps no reference to the world."""
        cloth = world.config.cloth
        return cls(world.camera, world.config.table.half, (cloth.width, cloth.length),
                   seed=seed, max_actions=max_actions, **options)

    # ------------------------------------------------------------------ seeing
    def coverage(self, mask: np.ndarray, height: np.ndarray) -> float:
        """Visible coverage: the cloth's area seen from above over its nominal area. Each cell is
        shrunk by the perspective that makes a surface `height` nearer the camera look larger."""
        distance = float(self.camera.config.distance)
        scale = ((distance - height[mask]) / distance) ** 2
        return float(scale.sum()) * self.grid.cell ** 2 / (self.width * self.length)

    def _square_mask(self, square: Square) -> np.ndarray:
        corners = square.corners(self.width, self.length)
        rc = self.grid.cell_of(corners)  # (row, col)
        out = np.zeros((self.grid.n, self.grid.n), np.uint8)
        cv2.fillPoly(out, [rc[:, ::-1].astype(np.int32)], 1)
        return out.astype(bool)

    def _on_table(self, square: Square) -> Square:
        square = Square(np.clip(square.centre, -CENTRE_RANGE, CENTRE_RANGE), square.angle)
        corners = square.corners(self.width, self.length)
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        shift = np.clip(0.0, -self.margin - lo, self.margin - hi)
        return Square(square.centre + shift, square.angle)

    def _overlap(self, square: Square, mask: np.ndarray) -> float:
        s = self._square_mask(square)
        return float((s & mask).sum()) / max(float((s | mask).sum()), 1.0)

    def fit_square(self, mask: np.ndarray, height: np.ndarray) -> Square:
        """The square the cloth belongs to, as a person lays it out in their mind.

        The pose (turned to the outline's straight edges, within +-6 degrees; centre shifted up to
        6 cm along each of its axes from the cloth's mass centre) that covers most of the cloth while laying most of the cloth's
        outline along its own edges: a cloth folded in half lies in one half of its square, its
        three straight sides on the square's sides, not in the middle of it.
        """
        cells = np.argwhere(mask)
        pts = self.grid.point(cells)
        w = height[mask].astype(np.float64)
        # the mass centre; the mask's centroid where no height was read (missing depth reads as the table)
        centre = (pts * w[:, None]).sum(axis=0) / float(w.sum()) if w.sum() > 1e-6 else pts.mean(axis=0)
        edge = self.grid.point(np.argwhere(outline(mask)))
        body = pts[:: max(1, len(pts) // 2000)]
        angle = outline_angle(mask)
        half = np.array([self.width / 2, self.length / 2])
        offsets = np.arange(-0.06, 0.0601, 0.005)
        best = None
        for da in np.deg2rad([-6, -3, 0, 3, 6]):
            a = angle + da
            c, s = math.cos(a), math.sin(a)
            rot = np.array([[c, -s], [s, c]])  # row vectors: world @ rot -> the square's axes
            local_body = body @ rot
            local_line = edge @ rot
            local_centre = centre @ rot
            for ox in offsets:
                for oy in offsets:
                    lc = local_centre + np.array([ox, oy])
                    ub = np.abs(local_body - lc)
                    covered = float(np.mean((ub[:, 0] <= half[0]) & (ub[:, 1] <= half[1])))
                    ul = np.abs(local_line - lc)
                    gap = np.minimum(np.abs(ul[:, 0] - half[0]), np.abs(ul[:, 1] - half[1]))
                    along = float(np.mean(gap <= 0.008))
                    score = covered + 0.5 * along - 0.5 * math.hypot(ox, oy) - 0.2 * abs(da)
                    if best is None or score > best[0]:
                        best = (score, Square(lc @ rot.T, a))
        return self._on_table(best[1])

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
        """The next action for the cloth in `view` (None when finished)."""
        if self.done():
            return None
        mask, height = self.grid.read(view)
        if not mask.any():
            from ..dataset.observation import ObservationError

            raise ObservationError("the view shows no cloth (empty IR mask): nothing to smooth or fold")
        cover = self.coverage(mask, height)
        left = self.max_actions - self.actions_taken
        if self.phase == "smooth" and (cover >= self.smooth_coverage or left <= 2):
            self.phase = "fold1"
        if self.phase in ("smooth", "fold1"):
            self._remember_square(mask, height)
        if self.phase == "smooth":
            return self._smoothing_action(view, mask, height)
        return self._fold_action(view, mask)

    def grasp_width(self, view: View, pick: np.ndarray, place: np.ndarray) -> float:
        """The paper's grasp width for this pick and place, decided as the robot decides it: on the
        64x64 observation's mask, with the pick at the nearest mask pixel (a learned policy only
        picks mask pixels, and the dataset snaps a tracked pick onto the mask too)."""
        from ..dataset.labels import snap_to_mask
        from ..dataset.observation import ObservationGeometry, observe

        geometry = ObservationGeometry.of(self.camera)
        obs = observe(view.depth, view.ir, geometry)
        pick_px, _ = snap_to_mask(geometry.to_observation(self.camera.table_to_pixel(pick)), obs.mask, erosion=0)
        place_px = np.clip(np.rint(geometry.to_observation(self.camera.table_to_pixel(place))), 0, geometry.size - 1)
        pixel = geometry.crop[2] / geometry.size * self.camera.config.distance / self.camera.config.fx
        return float(paper_grasp_width(obs.mask, (int(pick_px[1]), int(pick_px[0])),
                                       (int(place_px[1]), int(place_px[0])), pixel))

    def _clip(self, xy: np.ndarray) -> np.ndarray:
        return np.clip(xy, -self.margin, self.margin)

    def _smoothing_action(self, view: View, mask: np.ndarray, height: np.ndarray) -> Action:
        moves = self._gap_pulls(mask)
        if not moves:
            self.phase = "fold1"
            return self._fold_action(view, mask)
        pick, place = moves[0]
        return Action(pick, place, self.grasp_width(view, pick, place), "smooth")

    def _remember_square(self, mask: np.ndarray, height: np.ndarray) -> None:
        """Keep the remembered target square unless a refit overlaps the cloth clearly better."""
        fit = self.fit_square(mask, height)
        if self.square is None or self._overlap(fit, mask) > self._overlap(self.square, mask) + REFIT_MARGIN:
            self.square = fit

    def _gap_pulls(self, mask: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Pulls that fill the target square's uncovered gaps, the largest gap first.

        For each gap: its deepest point (farthest from the cloth), the outline point nearest it, and
        a pull of that edge to the deepest point and `OVERSHOOT` beyond, picked `PICK_INSET` inside
        the outline.
        """
        grid = self.grid
        gap = (self._square_mask(self.square) & ~mask).astype(np.uint8)
        gap = cv2.morphologyEx(gap, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(gap, connectivity=8)
        away = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)
        outline_rc = np.argwhere(outline(mask))
        if outline_rc.size == 0:
            return []
        moves = []
        for k in range(1, n):
            area = stats[k, cv2.CC_STAT_AREA] * grid.cell ** 2
            if area < MIN_GAP:
                continue
            far = np.where(labels == k, away, -1.0)
            g_rc = np.array(np.unravel_index(int(np.argmax(far)), far.shape))
            e_rc = outline_rc[int(np.argmin(((outline_rc - g_rc) ** 2).sum(axis=1)))]
            g, e = grid.point(g_rc), grid.point(e_rc)
            depth = float(np.linalg.norm(g - e))
            if depth < 1e-6:
                continue
            normal = (g - e) / depth
            pick = e - PICK_INSET * normal
            rc = grid.cell_of(pick)
            if not mask[rc[0], rc[1]]:
                pick = e
            moves.append((area, pick, self._clip(e + (depth + OVERSHOOT) * normal)))
        moves.sort(key=lambda m: -m[0])
        return [(p, q) for _, p, q in moves]

    # ------------------------------------------------------------------ folding
    def _fold_action(self, view: View, mask: np.ndarray) -> Action:
        if self.phase == "fold1":
            return self._first_fold(view, mask)
        return self._second_fold(view, mask)

    def _cloth_corners(self, mask: np.ndarray) -> np.ndarray:
        """The cloth's four corners as seen: for each corner of the target square, the cloth point
        reaching farthest out along that corner's diagonal (the square may sit a few degrees off)."""
        ideal = self.square.corners(self.width, self.length)
        pts = self.grid.point(np.argwhere(mask))
        centre = pts.mean(axis=0)
        out = []
        for corner in ideal:
            diagonal = (corner - self.square.centre) / np.linalg.norm(corner - self.square.centre)
            out.append(pts[int(np.argmax((pts - centre) @ diagonal))])
        return np.array(out)

    def _first_fold(self, view: View, mask: np.ndarray) -> Action:
        corners = self._cloth_corners(mask)
        start = int(self.rng.integers(4))
        self._crease = np.array([corners[(start + 1) % 4], corners[(start + 3) % 4]])
        pick = corners[start]
        target = corners[(start + 2) % 4]
        inward = (target - pick) / max(np.linalg.norm(target - pick), 1e-9)
        pick = pick + inward * FOLD1_PICK_INSET
        place = self._clip(target - inward * FOLD1_PLACE_INSET)
        return Action(pick, place, self.grasp_width(view, pick, place), "fold1")

    def _second_fold(self, view: View, mask: np.ndarray) -> Action:
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        contour = max(contours, key=cv2.contourArea)
        _, tri = cv2.minEnclosingTriangle(contour.astype(np.float32))
        tri = tri.reshape(3, 2)[:, ::-1]  # (row, col)
        pts = self.grid.point(tri)
        # the apex is the right angle; the other two are the ends of the crease
        angles = []
        for k in range(3):
            a, b = pts[(k + 1) % 3] - pts[k], pts[(k + 2) % 3] - pts[k]
            angles.append(abs(math.acos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12), -1, 1))))
        apex = int(np.argmax(angles))
        if self._crease is not None:
            # the ends of the first fold's crease stayed where they were: the vertices nearest them
            near = [int(np.argmin(np.linalg.norm(pts - end, axis=1))) for end in self._crease]
            if near[0] != near[1]:
                apex = 3 - near[0] - near[1]
        ends = [pts[(apex + 1) % 3], pts[(apex + 2) % 3]]
        cells = self.grid.point(np.argwhere(mask))
        ends = [cells[int(np.argmin(((cells - e) ** 2).sum(axis=1)))] for e in ends]
        if self.rng.random() < 0.5:
            ends = ends[::-1]
        pick, target = ends
        inward = (target - pick) / max(np.linalg.norm(target - pick), 1e-9)
        side = np.array([-inward[1], inward[0]])
        if side @ (pts[apex] - (pick + target) / 2) < 0:
            side = -side
        pick = pick + inward * FOLD2_PICK_INSET
        place = self._clip(target - inward * FOLD2_PLACE_INSET + side * FOLD2_LATERAL)
        return Action(pick, place, self.grasp_width(view, pick, place), "fold2")
