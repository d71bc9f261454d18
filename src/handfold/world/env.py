"""`ClothFoldEnv`: the cloth world as a Gymnasium environment (id ``handfold/ClothFold-v0``).

An action is a pick and a place pixel of the overhead camera, ``[pick_u, pick_v, place_u,
place_v]``; `action_space` is exactly the pixels that see the table (`legal_pixel_box`), so
`action_space.sample()` is always a legal action. The grasp width follows the paper's heuristic
by default (wide near the mask edge or when placing onto the cloth, a top-layer pinch otherwise).
Observations are the camera's depth (metres), IR and RGB images; `info` carries the paper's
metrics, per step and best-so-far.
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import initial
from ..geometry import NARROW_GRASP, WIDE_GRASP, paper_grasp_width
from .config import WorldConfig
from .metrics import is_success
from .world import METRIC_SIZE, ClothWorld

INITIAL_STATES = ("crumpled", "smooth", "evaluation")
GRASP_MODES = {"paper": None, "narrow": NARROW_GRASP, "wide": WIDE_GRASP}


def legal_pixel_box(world: ClothWorld, margin_px: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """The camera pixels (u, v) whose ray meets the table: ((u_min, v_min), (u_max, v_max)), float32.

    The world refuses a pick or place off the table, and a cloth above the table only moves a
    pixel's table point towards the camera's centre, so this box is exactly the legal pixels (less
    `margin_px` for rounding). That holds for a camera whose image axes run along the table's edges
    (yaw a multiple of 90 degrees) and whose centre lies over the table; for another camera the
    legal pixels are no box, and this warns and returns the box around the table's image, in which
    some actions are refused.
    """
    camera = world.camera
    half = world.config.table.half
    corners = camera.table_to_pixel(np.array([[-half, -half], [half, -half], [half, half], [-half, half]]))
    low, high = corners.min(axis=0), corners.max(axis=0)
    aligned = np.all(np.isclose(corners, low, atol=1e-6) | np.isclose(corners, high, atol=1e-6))
    centre = camera.pixel_to_table(np.array([camera.config.cx, camera.config.cy]))[:2]
    if not aligned or np.any(np.abs(centre) > half):
        warnings.warn("the camera's image axes do not run along the table's edges (or its centre is off the "
                      "table): the action space is the box around the table's image, and actions in its "
                      "corners are refused", stacklevel=3)
    h, w = camera.image_size
    low = np.maximum(low + margin_px, 0.0)
    high = np.minimum(high - margin_px, [w - 1, h - 1])
    return low.astype(np.float32), high.astype(np.float32)


class ClothFoldEnv(gym.Env):
    """Smooth and fold a square cloth with pick-and-place actions given in camera pixels."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, initial_state: str = "crumpled", max_steps: int = 15, grasp: str = "paper",
                 config: WorldConfig | None = None, render_mode: str | None = None) -> None:
        if initial_state not in INITIAL_STATES:
            raise ValueError(f"initial_state must be one of {INITIAL_STATES}, got {initial_state!r}")
        if grasp not in GRASP_MODES:
            raise ValueError(f"grasp must be one of {sorted(GRASP_MODES)}, got {grasp!r}")
        if not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.initial_state = initial_state
        self.max_steps = max_steps
        self.grasp = grasp
        self.render_mode = render_mode
        self.world = ClothWorld(config)
        h, w = self.world.camera.image_size
        self.observation_space = spaces.Dict(
            {
                "depth": spaces.Box(0.0, 10.0, (h, w), np.float32),
                "ir": spaces.Box(0, 255, (h, w), np.uint8),
                "rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
            }
        )
        low, high = legal_pixel_box(self.world)
        self.action_space = spaces.Box(low=np.tile(low, 2), high=np.tile(high, 2), dtype=np.float32)
        self._frame = None
        self._steps = 0
        self._best_iou = 0.0
        self._best_coverage = 0.0
        self._coverage_at_best_iou = 1.0
        self._folded_at_best_iou = False

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode. options: {"initial_state": ..., "configuration": 0-2, "run": int}."""
        super().reset(seed=seed)
        options = dict(options or {})
        kind = options.pop("initial_state", self.initial_state)
        configuration = options.pop("configuration", 0)
        run = options.pop("run", 0 if seed is None else seed)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; known: initial_state, configuration, run")
        episode_seed = int(self.np_random.integers(2**31))
        self.world.rng = np.random.default_rng(episode_seed)
        if kind == "crumpled":
            state = initial.crumpled(self.world, episode_seed)
        elif kind == "smooth":
            state = initial.smooth(self.world, episode_seed)
        elif kind == "evaluation":
            state = initial.evaluation_configuration(self.world, int(configuration), int(run))
        else:
            raise ValueError(f"initial_state must be one of {INITIAL_STATES}, got {kind!r}")
        self.world.set_state(state)
        self._steps = 0
        self._best_iou = 0.0
        self._best_coverage = 0.0
        self._coverage_at_best_iou = 1.0
        self._folded_at_best_iou = False
        self._frame = self.world.render()
        return self._observation(), self._info(grasp_width=None, missed=False)

    def step(self, action):
        if self._frame is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (4,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 4 finite numbers [pick_u, pick_v, place_u, place_v], got {a.tolist()}")
        if not self.action_space.contains(a.astype(np.float32)):
            raise ValueError(f"action {a.tolist()} has a pixel off the table: pick and place must lie in "
                             f"u [{self.action_space.low[0]:.2f}, {self.action_space.high[0]:.2f}], "
                             f"v [{self.action_space.low[1]:.2f}, {self.action_space.high[1]:.2f}] (action_space)")
        a = np.clip(a, self.action_space.low, self.action_space.high)  # float32 rounding at the bounds
        previous_iou = self._last_iou
        width = self._grasp_width(a[:2], a[2:])
        result = self.world.pick_and_place_pixels(a[:2], a[2:], width)
        self._steps += 1
        self._frame = self.world.render()
        info = self._info(grasp_width=width, missed=result.missed)
        reward = info["iou"] - previous_iou
        truncated = self._steps >= self.max_steps
        return self._observation(), float(reward), False, truncated, info

    def render(self):
        if self.render_mode == "rgb_array" and self._frame is not None:
            return self._frame.rgb.copy()
        return None

    # ------------------------------------------------------------ internals
    def _observation(self) -> dict[str, np.ndarray]:
        f = self._frame
        return {"depth": f.depth.copy(), "ir": f.ir.copy(), "rgb": f.rgb.copy()}

    def _info(self, grasp_width: float | None, missed: bool) -> dict[str, Any]:
        m = self.world.measure(self._frame)
        self._last_iou = m.iou
        self._best_coverage = max(self._best_coverage, m.coverage)
        if m.iou > self._best_iou:
            self._best_iou = m.iou
            self._coverage_at_best_iou = m.coverage
            self._folded_at_best_iou = m.folded
        return {
            "step": self._steps,
            "coverage": m.coverage,
            "iou": m.iou,
            "isc": self._best_coverage,
            "best_iou": self._best_iou,
            "success": is_success(self._best_iou, self._coverage_at_best_iou, self._folded_at_best_iou),
            "folded": m.folded,
            "grasp_width": grasp_width,
            "missed_grasp": missed,
        }

    def _grasp_width(self, pick_uv: np.ndarray, place_uv: np.ndarray) -> float:
        fixed = GRASP_MODES[self.grasp]
        if fixed is not None:
            return fixed
        mask = self.world.metric_mask(self._frame)
        u0, v0, size = self.world.camera.workspace_crop()

        def to_metric(uv: np.ndarray) -> tuple[int, int]:
            r = int(np.clip((uv[1] - v0) / size * METRIC_SIZE, 0, METRIC_SIZE - 1))
            c = int(np.clip((uv[0] - u0) / size * METRIC_SIZE, 0, METRIC_SIZE - 1))
            return r, c

        return paper_grasp_width(mask, to_metric(pick_uv), to_metric(place_uv), self.world.metric_pixel_size)
