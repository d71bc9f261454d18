"""Single plans run by the simulated arm on a copy of a cloth, to look at and to measure (notebook 05).

- `execute_on_copy`: run a `Plan` with a `SimulatedArm` on a copy of a world's cloth, keeping what a
  figure of it needs (the cloth before, the arm with its fingertip trace, the contact); the world
  itself is left as it was, so a closed loop can still start from it;
- `folded_in_half` and `grasp_layers`: the paper's grasp-width heuristic on a double layer of cloth
  (a narrow pinch should take the top layer only, a wide grasp both), as measured particle counts
  and displacements per layer.

No torch is needed here.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ..world import WIDE_GRASP, ClothWorld
from .arm import SimulatedArm, TablePose, default_workspace, execute_plan
from .primitive import Plan, plan_pick_and_place

#: Height (m above the table) a layer trial's carry clears: over a double layer, with margin.
LAYER_TRIAL_CLEARANCE = 0.02


def copy_world(world: ClothWorld) -> ClothWorld:
    """A new world with `world`'s configuration, cloth state and noise generator (copied, so
    neither world's use changes the other)."""
    other = ClothWorld(world.config)
    other.set_state(world.state)
    other.rng = copy.deepcopy(world.rng)
    return other


@dataclass(eq=False)
class PlanExecution:
    """A plan as the simulated arm ran it on a copy of a cloth.

    `arm` is the arm that ran it (its `world` is the copy, its `trace` the fingertip path, its
    `last_grasp` the particles it took); `before` the cloth's particles before the plan, robot frame
    (N, 3); `contact` where the guarded descent touched (None if it did not run).
    """

    plan: Plan
    arm: SimulatedArm
    before: np.ndarray
    contact: np.ndarray | None

    @property
    def world(self) -> ClothWorld:
        """The copy the plan ran on, as the plan left it."""
        return self.arm.world

    @property
    def after(self) -> np.ndarray:
        """The cloth's particles after the plan, robot frame (N, 3)."""
        return self.arm.pose.table_to_robot(self.world.state.positions)


def execute_on_copy(world: ClothWorld, plan: Plan, pose: TablePose | None = None) -> PlanExecution:
    """Run `plan` with a `SimulatedArm` (table at `pose`, default `TablePose()`) on a copy of `world`'s
    cloth, checked against the arm's workspace; `world` is left unchanged.

    Why: to show one plan in 3-D over the cloth it acts on (`figures.plot_plan_3d`) without moving
    the cloth a closed loop then starts from."""
    arm = SimulatedArm(copy_world(world), pose)
    before = arm.pose.table_to_robot(arm.world.state.positions)
    contact = execute_plan(plan, arm, arm.workspace)
    return PlanExecution(plan, arm, before, contact)


def folded_in_half(seed: int = 0) -> tuple[ClothWorld, dict[str, np.ndarray]]:
    """A flat cloth with its -x half folded over onto its +x half (the world's own pick-and-place, wide
    grasp), and which particles lie in each layer: ``{"top": ..., "bottom": ...}`` boolean masks
    (the particles within 5 mm of the crease belong to neither).

    Why: the simplest cloth with two layers, to see which of them a grasp takes."""
    world = ClothWorld(seed=seed)
    half = world.config.cloth.width / 2
    world.pick_and_place(np.array([-half, 0.0]), np.array([half, 0.0]), WIDE_GRASP)
    rest_x = world.topology.rest_xy[:, 0]
    return world, {"top": rest_x < -0.005, "bottom": rest_x > 0.005}


@dataclass(eq=False)
class LayerGrasp:
    """One grasp of a layered cloth: the finger opening, the particles it took from each layer, the mean
    displacement (mm, in the table plane) of each layer, and the world as the grasp left it."""

    width: float
    taken: dict[str, int]
    moved_mm: dict[str, float]
    world: ClothWorld

    def to_dict(self) -> dict:
        return {"width_mm": self.width * 1000, **{f"taken_{k}": v for k, v in self.taken.items()},
                **{f"moved_{k}_mm": v for k, v in self.moved_mm.items()}}


def grasp_layers(world: ClothWorld, layers: Mapping[str, np.ndarray], widths: Mapping[str, float], pick_xy,
                 place_xy, pose: TablePose | None = None, table_z: float | None = None) -> dict[str, LayerGrasp]:
    """For each named finger opening in `widths`, the paper's primitive from `pick_xy` to `place_xy`
    (table metres) run by the simulated arm on its own copy of `world`'s cloth; what it took from
    and did to each layer of `layers` (name -> boolean particle mask, e.g. `folded_in_half`'s).

    `table_z` is the table's height in the robot frame the plan assumes (default: the pose's, exact;
    a calibration's is what a robot would use). `world` is left unchanged.
    Why: the grasp width is the paper's way of choosing between moving the top layer (smoothing)
    and every layer (folding); this measures whether the fingers do."""
    pose = pose or TablePose()
    table_z = pose.z if table_z is None else float(table_z)
    pick, place = pose.table_to_robot(np.asarray(pick_xy, float)), pose.table_to_robot(np.asarray(place_xy, float))
    workspace = default_workspace(pose, world.config.table)  # the simulated arm's own
    start = world.state.positions[:, :2]
    out = {}
    for name, width in widths.items():
        plan = plan_pick_and_place(pick, place, float(width), table_z=table_z, clearance=LAYER_TRIAL_CLEARANCE,
                                   workspace=workspace)
        run = execute_on_copy(world, plan, pose)
        moved = np.linalg.norm(run.world.state.positions[:, :2] - start, axis=1)
        taken = run.arm.last_grasp
        out[name] = LayerGrasp(float(width), {k: int(np.asarray(m)[taken].sum()) for k, m in layers.items()},
                               {k: float(1000 * moved[np.asarray(m)].mean()) for k, m in layers.items()}, run.world)
    return out
