import numpy as np
import pytest

from handfold.world import WIDE_GRASP, best_iou, corners_met, coverage, goal_polygons, is_success
from handfold.world.metrics import SUCCESS_IOU, fold_polygons, rasterize

PIXEL = 0.0025
SHAPE = (160, 160)


def test_goal_is_the_small_triangle():
    pieces = goal_polygons(0.22, 0.22)
    mask = rasterize(pieces, SHAPE, PIXEL)
    assert mask.sum() * PIXEL**2 == pytest.approx(0.22**2 / 4, rel=0.06)


@pytest.mark.parametrize("angle", [0.0, 0.7, 2.0, 4.4])
def test_iou_of_a_rotated_shifted_goal_is_one(angle):
    goal = goal_polygons()
    mask = rasterize(goal, SHAPE, PIXEL, angle, offset=(0.031, -0.017))
    assert best_iou(mask, goal, PIXEL).iou >= 0.96  # pixel edges cost a few per cent


def test_iou_of_an_empty_mask_is_zero():
    assert best_iou(np.zeros(SHAPE, bool), goal_polygons(), PIXEL).iou == 0.0


def _defect(pieces, k, shift):
    moved = [p.copy() for p in pieces]
    moved[k] = moved[k] + np.asarray(shift)
    return moved


def test_success_threshold_allows_one_defect_but_not_two():
    goal = goal_polygons()
    ideal = rasterize(goal, SHAPE, PIXEL, 0.3)
    one = ideal | rasterize(_defect(goal, 1, (0.02, 0.0)), SHAPE, PIXEL, 0.3)
    two = one | rasterize(_defect(goal, 2, (-0.02, 0.02)), SHAPE, PIXEL, 0.3)
    assert best_iou(one, goal, PIXEL).iou >= SUCCESS_IOU
    assert best_iou(two, goal, PIXEL).iou < SUCCESS_IOU


def test_flat_cloth_covers_one_and_a_half_fold_fails(world_factory):
    world = world_factory()
    world.set_state(world.sim.flat_state((0.01, 0.0), 0.5))
    flat = world.measure()
    assert flat.coverage == pytest.approx(1.0, abs=0.02)
    a, _, c, _ = world.topology.corners()
    pos = world.state.positions
    world.pick_and_place(pos[a, :2], pos[c, :2], WIDE_GRASP)
    half = world.measure()
    assert 0.4 < half.coverage < 0.65
    assert half.iou < SUCCESS_IOU
    assert not half.folded  # only one pair of corners met
    assert not is_success(max(flat.iou, half.iou), half.coverage, True)


def test_coverage_rejects_bad_reference():
    with pytest.raises(ValueError):
        coverage(np.ones((4, 4), bool), 0)


def test_success_needs_a_small_folded_silhouette():
    assert is_success(0.9, 0.26, True)
    assert not is_success(0.9, 0.6, True)
    assert not is_success(0.79, 0.26, True)
    assert not is_success(0.9, 0.26, False)  # a crumpled heap with a triangle's outline
    assert is_success(SUCCESS_IOU, 0.26, True) and not is_success(np.nextafter(SUCCESS_IOU, 0.0), 0.26, True)


def test_no_single_fold_reaches_the_success_iou():
    """The ideal first fold (the big triangle) must fail on IoU alone, however well it is aligned:
    a threshold at or below its IoU would count a cloth folded once as a success."""
    w = 0.11
    square = np.array([[-w, -w], [w, -w], [w, w], [-w, w]])
    once = rasterize(fold_polygons([square], square[0], square[2]), SHAPE, PIXEL, 0.3)
    assert best_iou(once, goal_polygons(), PIXEL).iou < SUCCESS_IOU


def test_corners_met_needs_both_pairs():
    side = 0.22
    square = np.array([[0, 0, 0], [side, 0, 0], [side, side, 0], [0, side, 0]], float)
    corners = np.arange(4)
    assert not corners_met(square, corners, side)
    folded = square.copy()
    folded[0] = folded[2] + [0.01, 0, 0]  # A on C (first fold)
    assert not corners_met(folded, corners, side)
    folded[1] = folded[3] + [0, 0.02, 0]  # B on D (second fold)
    assert corners_met(folded, corners, side)
