import numpy as np
import pytest

from handfold.world import ClothConfig, ClothState, SimConfig, WIDE_GRASP, crumpled
from handfold.world.physics import STRETCH, ClothSim


def test_settled_flat_cloth_keeps_rest_lengths():
    sim = ClothSim(ClothConfig(), SimConfig())
    state = sim.flat_state((0.02, -0.01), 0.7)
    sim.run(state, 240)
    for kind in (0, 1, 2):
        assert np.abs(sim.edge_strain(state, kind)).max() < 1e-3
    assert np.allclose(state.positions[:, 2], sim.radius, atol=1e-4)


def test_same_seed_same_cloth(world_factory):
    a, b = world_factory(), world_factory()
    sa, sb = crumpled(a, 7), crumpled(b, 7)
    assert np.array_equal(sa.positions, sb.positions)
    assert not np.array_equal(sa.positions, crumpled(a, 8).positions)


def test_a_fold_stacks_two_layers(world_factory):
    world = world_factory()
    world.set_state(world.sim.flat_state())
    flat_top = world.state.positions[:, 2].max() + world.sim.radius
    a, _, c, _ = world.topology.corners()
    pos = world.state.positions
    world.pick_and_place(pos[a, :2], pos[c, :2], WIDE_GRASP)
    ij = world.topology.grid_ij
    folded_half = (ij[:, 0] + ij[:, 1]) < (world.topology.grid_shape[0] - 1) - 2
    top = np.median(world.state.positions[folded_half, 2]) + world.sim.radius
    assert top / flat_top >= 1.5


def test_random_actions_stay_finite_and_on_the_table(world_factory):
    world = world_factory(3)
    world.set_state(crumpled(world, 3))
    rng = np.random.default_rng(0)
    for _ in range(8):
        pick = world.state.positions[rng.integers(len(world.state.positions)), :2]
        place = rng.uniform(-0.15, 0.15, 2)
        world.pick_and_place(pick, place, float(rng.choice([0.007, 0.03])))
        assert np.all(np.isfinite(world.state.positions))
        assert np.abs(world.state.positions[:, :2]).max() <= world.config.table.half
    assert np.percentile(world.sim.edge_strain(world.state, STRETCH), 99) <= 0.10


@pytest.mark.parametrize(
    "kwargs",
    [{"width": -0.1}, {"width": 0.5}, {"resolution": 2}, {"thickness": float("nan")}, {"bend_stiffness": 1.5},
     {"width": 0.22, "length": 0.01}],
)
def test_impossible_cloth_is_refused(kwargs):
    with pytest.raises(ValueError):
        ClothConfig(**kwargs)


def test_rectangular_cloth_simulates():
    cfg = ClothConfig(width=0.16, length=0.24, resolution=17)
    sim = ClothSim(cfg, SimConfig())
    state = sim.flat_state()
    assert state.positions.shape[0] == cfg.grid_shape[0] * cfg.grid_shape[1]
    sim.run(state, 60)
    assert np.ptp(state.positions[:, 1]) == pytest.approx(0.24, abs=0.005)


def test_non_finite_state_is_refused(world_factory):
    world = world_factory()
    bad = world.state.copy()
    bad.positions[0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        world.set_state(bad)
    with pytest.raises(ValueError):
        world.set_state(ClothState(np.zeros((3, 3))))

