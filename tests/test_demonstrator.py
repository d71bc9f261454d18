import numpy as np
import pytest

from handfold.world import ScriptedDemonstrator, episode_success, smooth


def test_demonstrator_folds_a_smooth_cloth_twice(world_factory):
    world = world_factory(1)
    world.set_state(smooth(world, 1))
    demo = ScriptedDemonstrator(world, seed=1)
    phases = []
    history = [world.measure()]
    while (action := demo.step()) is not None:
        phases.append(action.phase)
        history.append(world.measure())
    assert phases == ["fold1", "fold2"]
    best, success = episode_success(history)
    assert success and history[best].folded and not history[0].folded
    assert history[1].coverage == pytest.approx(0.5, abs=0.12)


def test_demonstrator_keeps_its_actions_on_the_table(world_factory):
    world = world_factory(2)
    # a flat cloth pushed against a table corner: ideal fold targets would lie off the table
    world.set_state(world.sim.flat_state((0.075, 0.075), 0.2))
    demo = ScriptedDemonstrator(world, seed=2, max_actions=3)
    half = world.config.table.half
    while (action := demo.step()) is not None:
        assert np.abs(action.place).max() <= half and np.abs(action.pick).max() <= half
    assert demo.actions_taken >= 2


def test_the_largest_flat_fit_recovers_the_square_under_a_folded_corner(world_factory):
    from handfold.world.demonstrator import flat_fits

    world = world_factory(3)
    flat = world.sim.flat_state((0.01, -0.02), 0.4, flip=True)
    topo = world.topology
    pos = flat.positions.copy()
    # fold the (-x, -y) corner region over onto the cloth, one layer up
    i, j = topo.grid_ij[:, 0], topo.grid_ij[:, 1]
    flap = i + j < 6
    corner = pos[topo.corners()[0], :2]
    centre = pos[:, :2].mean(axis=0)
    normal = (centre - corner) / np.linalg.norm(centre - corner)
    crease = corner + normal * 0.03
    side = (pos[flap, :2] - crease) @ normal
    pos[flap, :2] -= 2 * side[:, None] * normal
    pos[flap, 2] += world.config.cloth.thickness
    cfg = world.config
    fits = flat_fits(topo.rest_xy, topo.grid_shape, pos, world.faces,
                     world.sim.radius + 0.5 * cfg.cloth.thickness, cfg.table.half - 0.01)
    target = fits[0][1] if fits else None
    assert target is not None
    assert np.abs(target - flat.positions[:, :2]).max() < 1e-6


def test_demonstrator_smooths_and_folds_a_crumpled_cloth_without_touching_the_world(world_factory):
    from handfold.world import crumpled

    world = world_factory(4)
    world.set_state(crumpled(world, 4))
    demo = ScriptedDemonstrator(world, seed=4)
    history = [world.measure()]
    phases = []
    while not demo.done():
        before = world.state.positions.copy()
        action = demo.next_action()
        if action is None:
            break
        assert np.array_equal(world.state.positions, before)
        world.pick_and_place(action.pick, action.place, action.grasp_width)
        demo.advance(action)
        phases.append(action.phase)
        history.append(world.measure())
    assert phases[-2:] == ["fold1", "fold2"] and len(phases) <= 15
    assert max(m.coverage for m in history) >= 0.95
    assert episode_success(history)[1]


def test_preview_and_measure_take_a_cloth_other_than_the_worlds(world_factory):
    from handfold.world import WIDE_GRASP

    world = world_factory(5)
    flat = world.sim.flat_state((0.0, 0.0), 0.3)
    world.set_state(flat)
    a, _, c, _ = world.topology.corners()
    folded = world.preview(flat.positions[a, :2], flat.positions[c, :2], WIDE_GRASP)
    assert np.array_equal(world.state.positions, flat.positions)
    # two actions ahead: the second preview starts from the first one's cloth, not the world's
    again = world.preview(folded.positions[c, :2], flat.positions[a, :2], WIDE_GRASP, state=folded)
    assert not np.allclose(again.positions, folded.positions)
    assert np.array_equal(world.state.positions, flat.positions)
    seen = world.measure(state=folded)
    assert seen.coverage == pytest.approx(0.5, abs=0.12)
    world.set_state(folded)
    assert world.measure() == seen


def test_demonstrator_folds_an_imperfect_cloth_with_its_last_two_actions(world_factory):
    """A flat cloth with one corner flap folded over (coverage under the smooth threshold) and only
    two actions: the demonstrator folds at once, and its two folds make the goal triangle."""
    world = world_factory(6)
    world.set_state(world.sim.flat_state((0.0, 0.0), 0.5))
    pos = world.state.positions
    corner = pos[world.topology.corners()[0], :2]
    towards = pos[:, :2].mean(axis=0) - corner
    world.pick_and_place(corner, corner + 0.1 * towards / np.linalg.norm(towards))
    demo = ScriptedDemonstrator(world, seed=6, max_actions=2)
    assert demo.coverage(world.state) < demo.smooth_coverage
    history = [world.measure()]
    phases = []
    while (action := demo.step()) is not None:
        phases.append(action.phase)
        history.append(world.measure())
    assert phases == ["fold1", "fold2"] and demo.done()
    assert not history[0].folded and history[-1].folded and history[-1].iou >= 0.8


def _tuck_under(world, depth: float):
    """A flat cloth with its (-x, -y) corner region folded under it, `depth` metres deep."""
    flat = world.sim.flat_state((0.0, 0.0), 0.3)
    topo = world.topology
    pos = flat.positions.copy()
    corner = pos[topo.corners()[0], :2]
    centre = pos[:, :2].mean(axis=0)
    normal = (centre - corner) / np.linalg.norm(centre - corner)
    crease = corner + normal * depth
    flap = (pos[:, :2] - crease) @ normal < 0
    side = (pos[flap, :2] - crease) @ normal
    pos[flap, :2] -= 2 * side[:, None] * normal
    # the flap lies on the table, the other side up; the cloth above it rests one layer higher
    over = ~flap & ((pos[:, :2] - crease) @ normal < depth + 0.005)
    pos[over, 2] += world.config.cloth.thickness
    return flat, pos, flap, crease, normal


def _tucked_world(world_factory):
    """A world whose cloth has a 6 cm corner tucked under it, settled."""
    world = world_factory(8)
    _, pos, _, _, _ = _tuck_under(world, 0.06)
    state = world.sim.flat_state((0.0, 0.0), 0.3)
    state.positions[:] = pos
    world.set_state(state)
    world.settle()
    return world


def test_flat_fits_finds_the_square_of_a_flap_lying_under_the_cloth(world_factory):
    from handfold.world.demonstrator import flat_fits

    world = world_factory(7)
    flat, pos, flap, crease, normal = _tuck_under(world, 0.05)
    topo, cfg = world.topology, world.config
    fits = flat_fits(topo.rest_xy, topo.grid_shape, pos, world.faces,
                     world.sim.radius + 0.5 * cfg.cloth.thickness, cfg.table.half - 0.01)
    assert len(fits) == 2 and fits[0][0] > fits[1][0] >= 12
    # the largest patch keeps the square where it lies; the flap's is the cloth laid back across
    # the crease (the other side up), shifted back onto the table
    assert np.abs(fits[0][1] - flat.positions[:, :2]).max() < 1e-6
    side = (flat.positions[:, :2] - crease) @ normal
    across = flat.positions[:, :2] - 2 * side[:, None] * normal
    assert np.ptp(fits[1][1] - across, axis=0).max() < 1e-6
    assert np.abs(across).max() > cfg.table.half >= np.abs(fits[1][1]).max()


def _act(world, demo):
    """The demonstrator's next action, executed on its world and counted."""
    action = demo.next_action()
    world.pick_and_place(action.pick, action.place, action.grasp_width)
    demo.advance(action)
    return action


def test_demonstrator_frees_a_tucked_corner_in_two_planned_moves(world_factory):
    """No single pull frees a tucked flap; the demonstrator first folds the covering layer back
    (losing coverage: no greedy smoother would), which brings the flap up on top, then pulls it out."""
    world = _tucked_world(world_factory)
    demo = ScriptedDemonstrator(world, seed=8)
    before = demo.coverage(world.state)
    assert _act(world, demo).phase == "smooth"
    between = demo.coverage(world.state)
    assert _act(world, demo).phase == "smooth"
    assert demo.coverage(world.state) >= 0.95 > before > between


def test_a_planned_second_move_is_not_replayed_on_another_cloth(world_factory):
    """Two demonstrators of one seed plan the same two moves on the same tucked cloth. Where the
    first move lands as planned, the second follows the plan (the test above: the pair frees the
    flap); where another move was made instead, the demonstrator looks afresh and moves elsewhere."""
    planned, other = _tucked_world(world_factory), _tucked_world(world_factory)
    demo, twin = ScriptedDemonstrator(planned, seed=8), ScriptedDemonstrator(other, seed=8)
    first = _act(planned, demo)
    also = twin.next_action()
    assert np.array_equal(also.pick, first.pick) and np.array_equal(also.place, first.place)
    other.pick_and_place(first.pick, first.place + 0.02, first.grasp_width)
    twin.advance(also)
    replayed, afresh = demo.next_action(), twin.next_action()
    assert not (np.allclose(afresh.pick, replayed.pick) and np.allclose(afresh.place, replayed.place))
