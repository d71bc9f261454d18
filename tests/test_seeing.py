"""handfold.world.seeing: a demonstrator handed camera frames only, never the particles."""

import numpy as np
import pytest

from handfold.world import (NARROW_GRASP, WIDE_GRASP, ClothState, FoldingPlanner, SeeingDemonstrator,
                            SeeingSettings, SmoothingPlanner, View, corner_flap, crumpled, episode_success, smooth)
from handfold.dataset import ObservationError
from handfold.world.camera import Frame


def _decide(world, seed=0, **options):
    return SeeingDemonstrator.for_world(world, seed=seed, **options).decide(View.of(world.render(noise=False)))


def _assert_same(a, b, tol=0.002):
    assert a.phase == b.phase and a.grasp_width == b.grasp_width
    np.testing.assert_allclose(a.pick, b.pick, atol=tol)
    np.testing.assert_allclose(a.place, b.place, atol=tol)


def _reachable(obj, seen=None):
    """Every object reachable from `obj` through attributes, containers and dataclass fields."""
    seen = {} if seen is None else seen
    if id(obj) in seen or isinstance(obj, (str, bytes, int, float, bool, type(None), np.ndarray, np.generic)):
        return seen
    seen[id(obj)] = obj
    children = []
    if isinstance(obj, dict):
        children = list(obj.keys()) + list(obj.values())
    elif isinstance(obj, (list, tuple, set, frozenset)):
        children = list(obj)
    elif hasattr(obj, "__dict__"):
        children = list(vars(obj).values())
    for child in children:
        _reachable(child, seen)
    return seen


def test_it_keeps_nothing_of_the_world(world_factory):
    world = world_factory(0)
    demo = SeeingDemonstrator.for_world(world, seed=0)
    demo.step(world)  # after acting too
    kinds = {type(o).__name__ for o in _reachable(demo).values()}
    assert kinds.isdisjoint({"ClothWorld", "ClothState", "ClothSim", "Topology"}), kinds
    # what it is handed each step carries the depth and IR only: the RGB and the renderer's per-pixel
    # cloth side (which side is up) are dropped
    assert set(vars(View.of(world.render(noise=False)))) == {"depth", "ir"}
    # and a view that shows no cloth is refused as an observation error (an evaluation stops there)
    frame = world.render(noise=False)
    empty = Frame(np.full_like(frame.depth, world.config.camera.distance), np.zeros_like(frame.ir), frame.rgb,
                  frame.side)
    with pytest.raises(ObservationError, match="no cloth"):
        SeeingDemonstrator.for_world(world).decide(View.of(empty))


def test_particle_identities_and_the_side_up_do_not_change_its_action(world_factory):
    world = world_factory(0)
    world.set_state(crumpled(world, 11))
    plain = _decide(world)
    # the same cloth with every particle renamed (the grid turned half round): the surface is unchanged
    world.set_state(ClothState(world.state.positions[::-1].copy()))
    _assert_same(plain, _decide(world))
    # a flat cloth the right side up, then the other side up, at one pose: the camera sees one square
    actions = []
    for flip in (False, True):
        world.set_state(world.sim.flat_state((0.01, -0.01), 0.3, flip))
        actions.append(_decide(world, seed=3))
    _assert_same(*actions)


def test_a_corner_folded_over_and_one_tucked_under_look_alike_and_get_one_action(world_factory):
    world = world_factory(0)
    actions = []
    for over in (True, False):
        world.set_state(corner_flap(world, 4, over))
        actions.append(_decide(world))
    assert actions[0].phase == "smooth"  # a corner is missing: not folding yet
    _assert_same(*actions, tol=0.0125)  # within 2 px of the 64x64 observation


def test_it_folds_a_smooth_cloth_twice_into_the_goal(world_factory):
    for seed in (0, 1):
        world = world_factory(seed)
        world.set_state(smooth(world, seed))
        demo = SeeingDemonstrator.for_world(world, seed=seed)
        history = [world.measure()]
        phases = []
        while (action := demo.step(world)) is not None:
            phases.append(action.phase)
            history.append(world.measure())
        assert phases == ["fold1", "fold2"]
        best, success = episode_success(history)
        assert success and history[best].iou >= 0.8 and best == 2


def test_it_smooths_a_crumpled_cloth_and_stays_on_the_table(world_factory):
    world = world_factory(5007)
    world.set_state(crumpled(world, 5007))
    demo = SeeingDemonstrator.for_world(world, seed=5007)
    start = world.measure().coverage
    coverage = []
    while (action := demo.step(world)) is not None and action.phase == "smooth":
        assert np.all(np.abs(action.pick) <= 0.2) and np.all(np.abs(action.place) <= 0.2)
        coverage.append(world.measure().coverage)
    assert start < 0.6 and max(coverage[:10]) >= 0.9  # the benchmark's smoothed: coverage 0.9 within 10 actions


def test_same_seed_same_views_same_actions(world_factory):
    world = world_factory(0)
    world.set_state(crumpled(world, 12))
    view = View.of(world.render(noise=False))
    a = SeeingDemonstrator.for_world(world, seed=5).decide(view)
    b = SeeingDemonstrator.for_world(world, seed=5).decide(view)
    _assert_same(a, b, tol=0.0)


def test_its_grasp_is_the_papers_rule_on_the_observation(world_factory):
    world = world_factory(0)
    world.set_state(world.sim.flat_state((0.0, 0.0), 0.0))
    demo = SeeingDemonstrator.for_world(world)
    view = View.of(world.render(noise=False))
    centre, off_cloth, edge = np.array([0.0, 0.0]), np.array([0.18, 0.0]), np.array([0.105, 0.0])
    assert demo.grasp_width(view, centre, off_cloth) == NARROW_GRASP  # top layer from inside, placed on the table
    assert demo.grasp_width(view, centre, np.array([0.05, 0.05])) == WIDE_GRASP  # placed onto the cloth
    assert demo.grasp_width(view, edge, off_cloth) == WIDE_GRASP  # at the edge: every layer


def test_its_settings_are_one_validated_dataclass(world_factory):
    world = world_factory(0)
    demo = SeeingDemonstrator.for_world(world, seed=0, max_actions=12, pull_length=0.06)
    assert demo.settings == SeeingSettings(max_actions=12, pull_length=0.06) and demo.max_actions == 12
    assert isinstance(demo.smoothing, SmoothingPlanner) and isinstance(demo.folding, FoldingPlanner)
    assert demo.smoothing.settings is demo.folding.settings is demo.settings
    assert demo.smoothing.grid is demo.folding.grid is demo.grid
    with pytest.raises(ValueError, match="unknown SeeingSettings field"):
        SeeingDemonstrator.for_world(world, max_action=12)
    for bad in ({"cell": 0.0}, {"pull_length": 0.0}, {"normal_blur": 0.0}, {"overshoot": -0.01}, {"pull": "towards"}, {"max_actions": 2.5}, {"smooth_coverage": float("nan")},
                {"fit_turns": ()}):
        with pytest.raises(ValueError, match=f"SeeingSettings.{next(iter(bad))}"):
            SeeingSettings(**bad)


@pytest.mark.parametrize("length", [0.04, 0.07])
def test_a_normal_pull_goes_its_length_out_along_the_outline_normal(world_factory, length):
    """With `pull="normal"` the pull's end follows from the pick and the outline beside it:
    `pull_length` along the outward normal, whatever the gap (a "gap" pull has another length)."""
    import cv2

    from handfold.geometry import ObservationGeometry
    from handfold.dataset import observe

    world = world_factory(3)
    world.set_state(corner_flap(world, 3, True))
    frame = world.render(noise=False)
    action = _decide(world, seed=3, pull="normal", pull_length=length)
    assert action.phase == "smooth"
    inset = SeeingSettings().pick_inset
    move = action.place - action.pick
    assert length - 1e-6 <= np.linalg.norm(move) <= length + inset + 1e-6
    geometry = ObservationGeometry.of(world.camera)
    mask = observe(frame.depth, frame.ir, geometry).mask
    soft = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 1.6)
    px = np.rint(geometry.to_observation(world.camera.table_to_pixel(action.pick))).astype(int)
    grad = np.array([cv2.Sobel(soft, cv2.CV_32F, 1, 0)[px[1], px[0]], cv2.Sobel(soft, cv2.CV_32F, 0, 1)[px[1], px[0]]])
    to_obs = lambda xy: geometry.to_observation(world.camera.table_to_pixel(xy))
    outward = to_obs(action.place) - to_obs(action.pick)
    cosine = float(-grad @ outward / (np.linalg.norm(grad) * np.linalg.norm(outward)))
    assert cosine > np.cos(np.radians(25))
