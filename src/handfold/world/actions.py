"""Pick-and-place on the simulated cloth: grasp, carry along an arc, release, settle.

A grasp takes the particles under the fingers: a narrow pinch (the paper's 7 mm) takes only the
top layer, a wide grasp (3 cm) slides under and takes every layer within its reach. The grasped
particles then follow the gripper kinematically along an arc z = base + lift * sin(pi * s) (a
straight lift-move-lower drags the whole cloth), are released just above the cloth or table
under the place point, and the cloth settles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry import NARROW_GRASP, WIDE_GRASP
from .physics import ClothSim, ClothState

@dataclass
class ActionResult:
    """What one pick-and-place did, for logs, videos and the synthetic hand."""

    pick: np.ndarray  # (3,) world point where the fingers closed, metres
    place: np.ndarray  # (3,) world point where they opened, metres
    grasp_width: float
    grasped: np.ndarray  # particle indices taken (empty: the grasp missed)
    carry_steps: int
    settle_steps: int
    gripper_path: np.ndarray = field(repr=False)  # (carry_steps, 3)
    frames: list[np.ndarray] = field(default_factory=list, repr=False)  # particle positions
    frame_gripper: list[np.ndarray | None] = field(default_factory=list, repr=False)

    @property
    def missed(self) -> bool:
        return self.grasped.size == 0


def grasp_reach(width: float, spacing: float) -> float:
    """Radius (m) around the grasp point that fingers opened `width` metres apart take particles from.

    At least 0.75 x the particle spacing, so a pick anywhere on the cloth's surface catches one.
    """
    return max(width / 2, 0.75 * spacing)


def select_grasp(positions: np.ndarray, point_xy: np.ndarray, width: float, spacing: float,
                 thickness: float) -> np.ndarray:
    """Indices of the particles a grasp of `width` metres at table point `point_xy` takes.

    The fingers reach `grasp_reach(width, spacing)` around the point. A narrow pinch keeps only the
    top layer (particles within half a thickness of the highest one); a wide grasp keeps every layer.
    """
    reach = grasp_reach(width, spacing)
    d = np.linalg.norm(positions[:, :2] - np.asarray(point_xy)[None, :], axis=1)
    near = np.flatnonzero(d <= reach)
    if near.size == 0:
        return near
    if width < WIDE_GRASP * 0.75:
        top = positions[near, 2].max()
        near = near[positions[near, 2] >= top - 0.5 * thickness]
    return near


def surface_height(positions: np.ndarray, point_xy: np.ndarray, exclude: np.ndarray, radius: float) -> float:
    """Height (m) of the highest particle within `radius` of a table point, ignoring `exclude`."""
    keep = np.ones(len(positions), dtype=bool)
    keep[exclude] = False
    d = np.linalg.norm(positions[:, :2] - np.asarray(point_xy)[None, :], axis=1)
    near = keep & (d <= radius)
    return float(positions[near, 2].max()) if near.any() else 0.0


def min_jerk(t: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress 10t^3 - 15t^4 + 6t^5 at times `t` in [0, 1]: starts and stops at rest."""
    return 10 * t**3 - 15 * t**4 + 6 * t**5


def arc_path(start: np.ndarray, end: np.ndarray, lift: float, steps: int) -> np.ndarray:
    """Gripper waypoints from `start` to `end` (3-D, metres): straight in xy, an arc in z.

    Progress s follows a minimum-jerk profile (the hand starts and stops smoothly) and the height is
    base + lift * sin(pi * s), which lays a fold down instead of dragging the cloth.
    """
    s = min_jerk(np.linspace(0.0, 1.0, steps + 1)[1:])
    xy = start[None, :2] + s[:, None] * (end[None, :2] - start[None, :2])
    z = start[2] + s * (end[2] - start[2]) + lift * np.sin(math.pi * s)
    return np.concatenate([xy, z[:, None]], axis=1)


def lift_height(distance: float) -> float:
    """Arc height for a carry of `distance` metres: high enough to lay the cloth down, not drag it."""
    return float(np.clip(0.25 * distance, 0.02, 0.10))


def pick_and_place(
    sim: ClothSim,
    state: ClothState,
    pick_xy: np.ndarray,
    place_xy: np.ndarray,
    grasp_width: float = NARROW_GRASP,
    record_every: int | None = None,
) -> ActionResult:
    """Execute one pick-and-place on `state` in place and let the cloth settle.

    With `record_every`, the particle positions (and the gripper point) are kept every that many
    substeps, so a video of the action can be rendered afterwards.
    """
    cfg = sim.cloth
    pick_xy = np.asarray(pick_xy, dtype=np.float64)
    place_xy = np.asarray(place_xy, dtype=np.float64)
    grasped = select_grasp(state.positions, pick_xy, grasp_width, cfg.spacing, cfg.thickness)
    frames: list[np.ndarray] = []
    frame_gripper: list[np.ndarray | None] = []
    if grasped.size == 0:
        z0 = 0.0
        start = np.array([pick_xy[0], pick_xy[1], z0])
        end = np.array([place_xy[0], place_xy[1], z0])
        path = arc_path(start, end, lift_height(float(np.linalg.norm(place_xy - pick_xy))), sim.sim.min_carry_steps)
        if record_every:
            for g in path[::record_every]:
                frames.append(state.positions.copy())
                frame_gripper.append(g.copy())
        return ActionResult(start, end, grasp_width, grasped, 0, 0, path, frames, frame_gripper)

    held = state.positions[grasped].copy()
    z_top = float(state.positions[grasped, 2].max()) + sim.radius
    start = np.array([pick_xy[0], pick_xy[1], z_top])
    lowest = float(state.positions[grasped, 2].min())
    support = surface_height(state.positions, place_xy, grasped, max(grasp_width / 2, cfg.spacing))
    # lower the bundle until its lowest particle rests one thickness above what is below it
    drop = (support + cfg.thickness if support > 0 else sim.radius) + 0.002 - lowest
    end = np.array([place_xy[0], place_xy[1], z_top + drop])
    distance = float(np.linalg.norm(end[:2] - start[:2]))
    lift = lift_height(distance)
    arc_len = distance + 2 * lift
    steps = max(sim.sim.min_carry_steps, int(math.ceil(arc_len / sim.sim.carry_speed / sim.sim.dt)))
    path = arc_path(start, end, lift, steps)
    pin_path = held[None, :, :] + (path - start)[:, None, :]

    if record_every:
        for k in range(0, steps, record_every):
            sim.run(state, min(record_every, steps - k), grasped, pin_path[k : k + record_every])
            frames.append(state.positions.copy())
            frame_gripper.append(path[min(k + record_every, steps) - 1].copy())
    else:
        sim.run(state, steps, grasped, pin_path)
    state.velocities[grasped] = 0.0
    if record_every:
        settle_steps = 0
        while settle_steps < sim.sim.settle_max_steps:
            n = sim.run(state, record_every, settle=True)
            settle_steps += n
            frames.append(state.positions.copy())
            frame_gripper.append(None)
            if n < record_every:
                break
    else:
        settle_steps = sim.settle(state)
    return ActionResult(start, end, grasp_width, grasped, steps, settle_steps, path, frames, frame_gripper)
