"""The scripted demonstrator: the "human" of the cloth world.

With privileged access to the particles it does what the paper's demonstrator does with one hand:
smooth the crumpled cloth, then fold it in half twice (corner to opposite corner, then the new two
ends together) into the small triangle, within 15 actions.

- **Smoothing**: fit the flat square to the current cloth (best rotation, reflection and shift),
  then pull a visible particle that lies far from its place in that flat square to where it
  belongs, with a top-layer pinch. Like a person it looks a little ahead: it tries its few best
  candidates on a copy of the cloth and keeps the one that covers most.
- **Folding**: once the cloth is smooth (or only two actions remain), pick a corner and lay it on
  the opposite one, then the same with the two remaining ends, with a wide all-layer grasp. It
  tries a few place points near the ideal one on a copy of the cloth and keeps the fold closest to
  the ideal mirror image, as a person adjusts a fold by eye.

Which corner, which candidate and small grasp offsets are drawn from a seeded generator, so the
demonstrations vary like a human's but repeat exactly for a seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .actions import NARROW_GRASP, WIDE_GRASP
from .metrics import best_iou
from .physics import ClothState
from .world import ClothWorld

SMOOTH_COVERAGE = 0.96


@dataclass(frozen=True)
class Action:
    """One pick-and-place in table coordinates (metres), with its grasp width and purpose."""

    pick: np.ndarray
    place: np.ndarray
    grasp_width: float
    phase: str  # "smooth", "fold1" or "fold2"

    def to_dict(self) -> dict:
        return {"pick": self.pick.tolist(), "place": self.place.tolist(),
                "grasp_width": self.grasp_width, "phase": self.phase}


def fit_flat(rest_xy: np.ndarray, xy: np.ndarray, margin: float) -> np.ndarray:
    """Where each particle would lie in the flat cloth best matching `xy` (orthogonal Procrustes).

    Reflection is allowed (the cloth may lie either side up); the flat cloth is then shifted so
    that it lies within |x|, |y| <= `margin` metres (on the table).
    """
    p = rest_xy - rest_xy.mean(axis=0)
    centre = xy.mean(axis=0)
    q = xy - centre
    u, _, vt = np.linalg.svd(p.T @ q)
    rot = u @ vt
    target = p @ rot + centre
    lo, hi = target.min(axis=0), target.max(axis=0)
    shift = np.clip(0.0, -margin - lo, margin - hi)
    return target + shift


def top_down_mask(positions: np.ndarray, faces: np.ndarray, pixel: float = 0.0025, half: float = 0.2) -> np.ndarray:
    """The cloth's silhouette seen straight from above, pixels of `pixel` metres (privileged, cheap)."""
    n = int(round(2 * half / pixel))
    img = np.zeros((n, n), dtype=np.uint8)
    uv = ((positions[:, :2] + half) / pixel * 4).round().astype(np.int32)
    cv2.fillPoly(img, list(uv[faces]), 1, lineType=cv2.LINE_8, shift=2)
    return img.astype(bool)


def top_down_area(positions: np.ndarray, faces: np.ndarray) -> int:
    """Cloth area seen from above, in 2.5 mm pixels (a cheap, privileged coverage)."""
    return int(np.count_nonzero(top_down_mask(positions, faces)))


def visible(positions: np.ndarray, radius: float, tolerance: float) -> np.ndarray:
    """Particles not covered by another layer: none higher within `radius` horizontally."""
    xy, z = positions[:, :2], positions[:, 2]
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    higher = (d < radius) & (z[None, :] > z[:, None] + tolerance)
    return ~higher.any(axis=1)


def mirror(xy: np.ndarray, source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ideal fold bringing `source` onto `target`: mirrored positions and which particles move."""
    mid = (source + target) / 2
    normal = (target - mid) / np.linalg.norm(target - mid)
    side = (xy - mid) @ normal
    moved = side < 0
    out = xy.copy()
    out[moved] = xy[moved] - 2 * side[moved, None] * normal
    return out, moved


class ScriptedDemonstrator:
    """Privileged expert that smooths and double-folds the cloth of a `ClothWorld`."""

    def __init__(self, world: ClothWorld, seed: int, max_actions: int = 15,
                 smooth_coverage: float = SMOOTH_COVERAGE, candidates: int = 4) -> None:
        self.world = world
        self.rng = np.random.default_rng(seed)
        self.max_actions = max_actions
        self.smooth_coverage = smooth_coverage
        self.candidates = candidates
        topo = world.topology
        self._flat_area = top_down_area(world.sim.flat_state().positions, world.faces)
        self._corners = topo.corners()
        self._boundary = topo.boundary()
        self.actions_taken = 0
        self.phase = "smooth"
        self._fold_pair: tuple[int, int] | None = None

    # ------------------------------------------------------------- helpers
    def coverage(self, state: ClothState) -> float:
        return top_down_area(state.positions, self.world.faces) / self._flat_area

    def _simulate(self, action: Action) -> ClothState:
        return self.world.preview(action.pick, action.place, action.grasp_width)

    def _jitter(self, xy: np.ndarray, sigma: float = 0.003) -> np.ndarray:
        half = self.world.config.table.half - 0.005
        return np.clip(xy + self.rng.normal(0.0, sigma, 2), -half, half)

    # ------------------------------------------------------------- policy
    def done(self) -> bool:
        return self.phase == "done" or self.actions_taken >= self.max_actions

    def next_action(self) -> Action | None:
        """The demonstrator's next action for the world's current cloth (None when finished)."""
        if self.done():
            return None
        state = self.world.state
        left = self.max_actions - self.actions_taken
        if self.phase == "smooth" and (self.coverage(state) >= self.smooth_coverage or left <= 2):
            self.phase = "fold1"
        if self.phase == "smooth":
            return self._smoothing_action(state)
        return self._fold_action(state)

    def step(self) -> Action | None:
        """Choose and execute the next action on the world; returns it (None when finished)."""
        action = self.next_action()
        if action is None:
            return None
        self.world.pick_and_place(action.pick, action.place, action.grasp_width)
        self.actions_taken += 1
        if action.phase == "fold1":
            self.phase = "fold2"
        elif action.phase == "fold2":
            self.phase = "done"
        return action

    def _smoothing_action(self, state: ClothState) -> Action:
        cfg = self.world.config
        pos = state.positions
        target = fit_flat(self.world.topology.rest_xy, pos[:, :2], cfg.table.half - 0.01)
        error = np.linalg.norm(pos[:, :2] - target, axis=1)
        seen = visible(pos, cfg.cloth.spacing * 0.9, cfg.cloth.thickness * 0.5)
        score = np.where(seen, error * np.where(self._boundary, 1.5, 1.0), -1.0)
        order = np.argsort(-score)[: self.candidates * 3]
        picks = [int(k) for k in order if score[k] > 0][: self.candidates]
        if not picks:
            picks = [int(np.argmax(score))]
        current = self.coverage(state)
        best, best_cov = None, -1.0
        for k in picks:
            for width in (NARROW_GRASP, WIDE_GRASP):
                action = Action(self._jitter(pos[k, :2]), self._jitter(target[k], 0.002), width, "smooth")
                cov = self.coverage(self._simulate(action))
                if cov > best_cov:
                    best, best_cov = action, cov
        if best_cov < current + 0.003 and current >= 0.9:
            # smoothing has stalled on a nearly flat cloth: fold rather than waste actions
            self.phase = "fold1"
            return self._fold_action(state)
        return best

    def _fold_action(self, state: ClothState) -> Action:
        pos = state.positions
        c = self._corners
        if self.phase == "fold1":
            start = int(self.rng.integers(4))
            source, target = c[start], c[(start + 2) % 4]
            self._fold_pair = (c[(start + 1) % 4], c[(start + 3) % 4])
        else:
            b, d = self._fold_pair
            source, target = (b, d) if self.rng.random() < 0.5 else (d, b)
        src, dst = pos[source, :2], pos[target, :2]
        ideal, _ = mirror(pos[:, :2], src, dst)
        direction = (src - dst) / np.linalg.norm(src - dst)
        lateral = np.array([-direction[1], direction[0]])
        half = self.world.config.table.half - 0.005
        best, best_err = None, math.inf
        for inset in (0.0, 0.01, 0.02, 0.03, 0.04):
            for side in (-0.01, 0.0, 0.01):
                place = np.clip(dst + inset * direction + side * lateral, -half, half)
                action = Action(src.copy(), place, WIDE_GRASP, self.phase)
                after = self._simulate(action)
                if self.phase == "fold1":
                    # closest to the ideal mirror image of the cloth
                    err = float(np.mean(np.linalg.norm(after.positions[:, :2] - ideal, axis=1)))
                else:
                    # the final fold is judged as the metric judges it: by its silhouette
                    mask = top_down_mask(after.positions, self.world.faces)
                    err = -best_iou(mask, self.world.goal, 0.0025).iou
                if err < best_err:
                    best, best_err = action, err
        return best
