"""`ClothWorld`: the simulated fabric workspace the course runs in.

It joins the cloth simulation, the overhead camera and the pick-and-place action, keeps the current
cloth state, and measures the paper's metrics on what the camera sees. Everything random draws from
generators seeded by the caller, so a seed gives the same cloth, the same images and the same
metrics on every run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from . import metrics
from .actions import NARROW_GRASP, ActionResult, pick_and_place
from .camera import Camera, Frame, cloth_mask, grid_faces
from .config import WorldConfig
from .physics import ClothSim, ClothState

#: Side (pixels) of the square top-down mask that metrics are measured on (~2.5 mm per pixel).
METRIC_SIZE = 160


@dataclass(frozen=True)
class Metrics:
    """The paper's per-step measurements of one observation."""

    coverage: float
    iou: float
    folded: bool = False  # both pairs of opposite corners together (metrics.corners_met)

    def to_dict(self) -> dict:
        return {"coverage": self.coverage, "iou": self.iou, "folded": self.folded}


class ClothWorld:
    """A cloth on a table under an overhead camera, manipulated by pick-and-place actions."""

    def __init__(self, config: WorldConfig | None = None, seed: int | None = None) -> None:
        self.config = config or WorldConfig()
        self.sim = ClothSim(self.config.cloth, self.config.sim)
        self.camera = Camera(self.config.camera, self.config.table)
        self.faces = grid_faces(self.config.cloth.grid_shape)
        self.rng = np.random.default_rng(seed)
        self.state = self.sim.flat_state()
        self.goal = metrics.goal_polygons(self.config.cloth.width, self.config.cloth.length)
        _, _, crop = self.camera.workspace_crop()
        self.metric_pixel_size = crop * self.config.camera.distance / self.config.camera.fx / METRIC_SIZE
        self._flat_pixels = float(np.count_nonzero(self.metric_mask(self._render(self.sim.flat_state(), None))))

    # ----------------------------------------------------------------- state
    @property
    def topology(self):
        return self.sim.topology

    def set_state(self, state: ClothState) -> None:
        """Replace the cloth state (positions must be finite and above the table)."""
        pos = np.asarray(state.positions)
        if pos.shape != (self.topology.n_particles, 3) or not np.all(np.isfinite(pos)):
            raise ValueError(f"a cloth state needs finite positions of shape ({self.topology.n_particles}, 3)")
        self.state = state.copy()

    def settle(self) -> int:
        """Let the cloth come to rest; returns the substeps it took."""
        return self.sim.settle(self.state)

    # --------------------------------------------------------------- sensing
    def _render(self, state: ClothState, rng: np.random.Generator | None) -> Frame:
        return self.camera.render(state.positions, self.faces, rng, surface_offset=self.sim.radius)

    def render(self, noise: bool = True) -> Frame:
        """What the camera sees now (with sensor noise unless `noise=False`)."""
        return self._render(self.state, self.rng if noise else None)

    def metric_mask(self, frame: Frame) -> np.ndarray:
        """Top-down cloth mask of the workspace, METRIC_SIZE pixels square, from the IR image."""
        crop = self.camera.crop(cloth_mask(frame.ir)).astype(np.float32)
        return cv2.resize(crop, (METRIC_SIZE, METRIC_SIZE), interpolation=cv2.INTER_AREA) > 0.5

    def measure(self, frame: Frame | None = None, state: ClothState | None = None) -> Metrics:
        """Coverage and best-alignment IoU of the cloth mask seen in `frame` (default: a noise-free
        render now), and whether the cloth is folded (from its state, as a judge would see).

        With `state` (and no frame), a cloth other than the world's, such as a preview, is measured.
        """
        state = self.state if state is None else state
        mask = self.metric_mask(frame if frame is not None else self._render(state, None))
        cloth = self.config.cloth
        return Metrics(
            coverage=metrics.coverage(mask, self._flat_pixels),
            iou=metrics.best_iou(mask, self.goal, self.metric_pixel_size).iou,
            folded=metrics.corners_met(state.positions, self.topology.corners(), min(cloth.width, cloth.length)),
        )

    # --------------------------------------------------------------- acting
    def _check_table_point(self, name: str, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"{name} must be two finite table coordinates (x, y) in metres, got {xy.tolist()}")
        half = self.config.table.half
        if np.any(np.abs(xy) > half):
            raise ValueError(f"{name} {xy.round(4).tolist()} m lies off the table (|x|, |y| <= {half} m)")
        return xy

    def pixel_to_table_point(self, pixel: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        """Camera pixel (u, v) -> the table point (x, y) the camera ray meets on the cloth's surface.

        Uses `depth` (metres; default: a noise-free render of the current state) at that pixel, as a
        robot with a depth camera would.
        """
        uv = np.asarray(pixel, dtype=np.float64).reshape(-1)
        height, width = self.camera.image_size
        if uv.shape != (2,) or not np.all(np.isfinite(uv)):
            raise ValueError(f"a pixel must be two finite numbers (u, v), got {uv.tolist()}")
        if not (0 <= uv[0] <= width - 1 and 0 <= uv[1] <= height - 1):
            raise ValueError(f"pixel {uv.tolist()} lies outside the {width}x{height} image")
        if depth is None:
            depth = self.render(noise=False).depth
        d = float(depth[int(round(uv[1])), int(round(uv[0]))])
        h = self.camera.height_from_depth(d) if math.isfinite(d) else 0.0
        return self.camera.pixel_to_table(uv, max(float(h), 0.0))[:2]

    def _checked_action(self, pick_xy, place_xy, grasp_width: float) -> tuple[np.ndarray, np.ndarray]:
        pick = self._check_table_point("pick", pick_xy)
        place = self._check_table_point("place", place_xy)
        if not (isinstance(grasp_width, (int, float)) and math.isfinite(grasp_width) and 0 < grasp_width <= 0.1):
            raise ValueError(f"grasp_width must be in (0, 0.1] metres, got {grasp_width!r}")
        return pick, place

    def _simulate(self, pick_xy, place_xy, grasp_width: float, record_every: int | None,
                  state: ClothState | None = None) -> tuple[ClothState, ActionResult]:
        """Run one action on a copy of the cloth (or of `state`); the world itself is not touched."""
        pick, place = self._checked_action(pick_xy, place_xy, grasp_width)
        trial = (self.state if state is None else state).copy()
        result = pick_and_place(self.sim, trial, pick, place, grasp_width, record_every)
        self.keep_on_table(trial)
        return trial, result

    def pick_and_place(self, pick_xy, place_xy, grasp_width: float = NARROW_GRASP,
                       record_every: int | None = None) -> ActionResult:
        """Pick at table point `pick_xy`, place at `place_xy` (metres); the cloth settles after.

        Raises ValueError for points off the table or non-finite values, and SimulationError (with
        the cloth left as it was) if the simulation would go non-finite.
        """
        self.state, result = self._simulate(pick_xy, place_xy, grasp_width, record_every)
        return result

    def preview(self, pick_xy, place_xy, grasp_width: float = NARROW_GRASP,
                state: ClothState | None = None) -> ClothState:
        """The cloth state this pick-and-place would lead to, leaving the world unchanged.

        From the world's cloth, or from `state` to look two actions ahead.
        """
        return self._simulate(pick_xy, place_xy, grasp_width, None, state)[0]

    def pick_and_place_pixels(self, pick_uv, place_uv, grasp_width: float = NARROW_GRASP,
                              record_every: int | None = None) -> ActionResult:
        """Same as `pick_and_place`, with pick and place given as camera pixels (u, v)."""
        depth = self.render(noise=False).depth
        pick = self.pixel_to_table_point(pick_uv, depth)
        place = self.pixel_to_table_point(place_uv, depth)
        return self.pick_and_place(pick, place, grasp_width, record_every)

    def keep_on_table(self, state: ClothState) -> None:
        """Clamp particles of `state` that would leave the table back onto its edge (in place)."""
        half = self.config.table.half - self.sim.radius
        np.clip(state.positions[:, :2], -half, half, out=state.positions[:, :2])
