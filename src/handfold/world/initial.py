"""Initial cloth configurations: flat, crumpled, and the paper-style fixed evaluation set.

The paper evaluates from three initial crumpled configurations that a person re-creates
approximately before each run. Here those are three fixed crumpled seeds, and each run re-crumples
its seed's cloth with small variations (a person re-crumpling by hand), then shifts and turns it a
little: every run starts from its own heap, near its configuration's.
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
#: How far a re-crumple strays from its seed's crumple (standard deviations): the flat start's turn
#: and the lift's heading (radians), each drag's target and the lay-down distance (metres).
RECRUMPLE = {"turn": math.radians(5), "heading": math.radians(6), "drag": 0.006, "lay": 0.006}


def smooth(world: ClothWorld, seed: int) -> ClothState:
    """A flat cloth at a random pose near the table's centre (either side up)."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-0.03, 0.03, size=2)
    state = world.sim.flat_state(tuple(centre), float(rng.uniform(0, 2 * math.pi)), bool(rng.integers(2)))
    world.sim.settle(state)
    return state


def crumpled(world: ClothWorld, seed: int, recrumple: int | None = None) -> ClothState:
    """A crumpled cloth: random drags of a flat cloth, then lifted ~25 cm by one point and laid down.

    `recrumple` (None: the seed's own crumple) re-does the same crumple the way a person re-crumpling
    by hand would: the same flat start and the same particles dragged and lifted, but each drag's
    target, the flat start's turn, the lift's heading and the lay-down point drawn afresh around the
    seed's values (`RECRUMPLE`), from a generator seeded by (seed, recrumple). The heap comes out
    near the seed's, but not a rigid copy of it.

    The world's own state is left as it was; the new state is returned.
    """
    rng = np.random.default_rng(seed)
    jitter = None if recrumple is None else np.random.default_rng([int(seed), int(recrumple), 7])
    spread = RECRUMPLE

    def nudge(scale: float, size: int | None = None):
        if jitter is None:
            return 0.0 if size is None else np.zeros(size)
        return jitter.normal(0.0, scale, size)

    sim = world.sim
    previous = world.state
    start = smooth(world, int(rng.integers(2**31)))
    if jitter is not None:
        xy = start.positions[:, :2]
        centre = xy.mean(axis=0)
        angle = float(nudge(spread["turn"]))
        c, s = math.cos(angle), math.sin(angle)
        start.positions[:, :2] = (xy - centre) @ np.array([[c, s], [-s, c]]) + centre
    world.set_state(start)
    for _ in range(int(rng.integers(1, 3))):
        pick = world.state.positions[rng.integers(len(world.state.positions)), :2]
        place = np.clip(pick + rng.normal(0, 0.06, 2) + nudge(spread["drag"], 2), -0.12, 0.12)
        world.pick_and_place(pick, place, float(rng.choice([NARROW_GRASP, WIDE_GRASP])))
    state = world.state
    world.state = previous
    # hold one random particle up high, then lay the cloth down sideways and let go
    held = np.array([rng.integers(len(state.positions))])
    heading = rng.uniform(0, 2 * math.pi) + float(nudge(spread["heading"]))
    direction = np.array([math.cos(heading), math.sin(heading), 0.0])
    top = np.array([0.0, 0.0, DROP_HEIGHT]) - direction * 0.06
    path = arc_path(state.positions[held[0]], top, 0.0, 90)
    sim.run(state, 90, held, path[:, None, :])
    sim.run(state, 40, held, path[-1:, None, :])
    low = top + direction * (rng.uniform(0.08, 0.14) + float(nudge(spread["lay"]))) \
        + np.array([0.0, 0.0, rng.uniform(0.03, 0.08) - DROP_HEIGHT])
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
    """Fixed crumpled configuration `index` (0-2), re-crumpled afresh for run `run`.

    As a person re-creates a configuration before each run: the configuration's crumple re-done
    with its own small variations (`crumpled(..., recrumple=run)`), then laid with a small shift and
    turn. Each run is a different heap (not a rigid copy), near the configuration's.
    """
    if index not in range(len(EVALUATION_SEEDS)):
        raise ValueError(f"evaluation configuration index must be 0, 1 or 2, got {index!r}")
    base = crumpled(world, EVALUATION_SEEDS[index], recrumple=int(run))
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
