"""Initial cloth configurations: flat, crumpled, and the paper-style fixed evaluation set.

The paper evaluates from three initial crumpled configurations that a person re-creates
approximately before each run. Here those are three fixed crumpled states (fixed seeds), and each
run perturbs one slightly (a small shift and turn, then settling) as a human reset would.
"""

from __future__ import annotations

import math

import numpy as np

from .actions import NARROW_GRASP, WIDE_GRASP, arc_path
from .physics import ClothState
from .world import ClothWorld

#: Seeds of the three fixed crumpled evaluation configurations.
EVALUATION_SEEDS = (1001, 1002, 1003)
DROP_HEIGHT = 0.25


def smooth(world: ClothWorld, seed: int) -> ClothState:
    """A flat cloth at a random pose near the table's centre (either side up)."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-0.03, 0.03, size=2)
    state = world.sim.flat_state(tuple(centre), float(rng.uniform(0, 2 * math.pi)), bool(rng.integers(2)))
    world.sim.settle(state)
    return state


def crumpled(world: ClothWorld, seed: int) -> ClothState:
    """A crumpled cloth: random drags of a flat cloth, then lifted ~25 cm by one point and laid down.

    The world's own state is left as it was; the new state is returned.
    """
    rng = np.random.default_rng(seed)
    sim = world.sim
    previous = world.state
    world.set_state(smooth(world, int(rng.integers(2**31))))
    for _ in range(int(rng.integers(1, 3))):
        pick = world.state.positions[rng.integers(len(world.state.positions)), :2]
        place = np.clip(pick + rng.normal(0, 0.06, 2), -0.12, 0.12)
        world.pick_and_place(pick, place, float(rng.choice([NARROW_GRASP, WIDE_GRASP])))
    state = world.state
    world.state = previous
    # hold one random particle up high, then lay the cloth down sideways and let go
    held = np.array([rng.integers(len(state.positions))])
    heading = rng.uniform(0, 2 * math.pi)
    direction = np.array([math.cos(heading), math.sin(heading), 0.0])
    top = np.array([0.0, 0.0, DROP_HEIGHT]) - direction * 0.06
    path = arc_path(state.positions[held[0]], top, 0.0, 90)
    sim.run(state, 90, held, path[:, None, :])
    sim.run(state, 40, held, path[-1:, None, :])
    low = top + direction * rng.uniform(0.08, 0.14) + np.array([0.0, 0.0, rng.uniform(0.03, 0.08) - DROP_HEIGHT])
    lay = arc_path(top, low, 0.0, 50)
    sim.run(state, 50, held, lay[:, None, :])
    sim.run(state, sim.sim.settle_max_steps * 2, settle=True)
    world.keep_on_table(state)
    return state


def corner_flap(world: ClothWorld, seed: int, over: bool) -> ClothState:
    """A flat cloth (`smooth` with `seed`) with one corner folded back along a diagonal line, either
    lying over the cloth (`over=True`) or tucked under it: two states that look alike from above
    (the same outline, two layers in the same place) but need different moves. Settled."""
    flat = smooth(world, seed)
    ij = world.topology.grid_ij
    n = world.topology.grid_shape[0] - 1
    corner = (ij[:, 0] + ij[:, 1]) < n // 3
    line = np.flatnonzero((ij[:, 0] + ij[:, 1]) == n // 3)
    xy = flat.positions[:, :2]
    a, b = xy[line[0]], xy[line[-1]]
    direction = (b - a) / np.linalg.norm(b - a)
    normal = np.array([-direction[1], direction[0]])
    side = (xy - a) @ normal
    mirrored = xy - 2 * side[:, None] * normal
    state = flat.copy()
    state.positions[corner, :2] = mirrored[corner]
    lifted = world.sim.radius + world.config.cloth.thickness
    if over:
        state.positions[corner, 2] = lifted
    else:
        # the cloth lying over the tucked corner is lifted onto it
        gap = np.linalg.norm(xy[:, None, :] - mirrored[None, corner, :], axis=2).min(axis=1)
        state.positions[~corner & (gap < 0.75 * world.config.cloth.spacing), 2] = lifted
    state.velocities[:] = 0.0
    world.sim.settle(state)
    world.keep_on_table(state)
    return state


def evaluation_configuration(world: ClothWorld, index: int, run: int) -> ClothState:
    """Fixed crumpled configuration `index` (0-2), re-created approximately for run `run`."""
    if index not in range(len(EVALUATION_SEEDS)):
        raise ValueError(f"evaluation configuration index must be 0, 1 or 2, got {index!r}")
    base = crumpled(world, EVALUATION_SEEDS[index])
    rng = np.random.default_rng([EVALUATION_SEEDS[index], int(run)])
    angle = rng.normal(0.0, math.radians(6))
    shift = rng.normal(0.0, 0.008, 2)
    xy = base.positions[:, :2]
    centre = xy.mean(axis=0)
    c, s = math.cos(angle), math.sin(angle)
    base.positions[:, :2] = (xy - centre) @ np.array([[c, s], [-s, c]]) + centre + shift
    world.sim.settle(base)
    world.keep_on_table(base)
    return base
