"""handfold.policy: batched evaluation of every pick agrees with one-at-a-time evaluation."""

from pathlib import Path

import numpy as np
import pytest
import torch

from handfold.models import ModelConfig, PickPlace, build_model, load_checkpoint
from handfold.policy import Policy, candidate_picks, naive_decide


def _random_model(seed, skips=False):
    model = build_model(ModelConfig(width=4, depth=2, skips=skips), seed=seed)
    with torch.no_grad():  # make the pick channel matter, so picks get distinct scores
        model.body.down[0][0].weight[:, 1] *= 20.0
    return model.eval()


def _cloth(seed, n=60):
    rng = np.random.default_rng(seed)
    mask = np.zeros((64, 64), bool)
    x0, y0 = rng.integers(10, 40, size=2)
    mask[y0:y0 + 8, x0:x0 + 8] = True
    mask[y0 + 3, x0 + 8:x0 + 14] = True
    depth = (rng.random((64, 64)) * 0.4 * mask).astype(np.float32)
    return depth, mask


@pytest.mark.parametrize("seed,skips", [(0, False), (1, True), (2, False)])
def test_batched_policy_matches_naive_evaluation(seed, skips):
    model = _random_model(seed, skips)
    depth, mask = _cloth(seed)
    naive = naive_decide(model, depth, mask)
    for batch_size, channels_last in ((7, False), (1024, True)):
        fast = Policy(model, batch_size=batch_size, channels_last=channels_last).decide(depth, mask)
        assert np.array_equal(fast.pick, naive.pick) and np.array_equal(fast.place, naive.place)
        np.testing.assert_allclose(fast.pick_scores, naive.pick_scores, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(fast.place_map, naive.place_map, rtol=1e-5, atol=1e-6)


def test_decision_covers_every_mask_pixel():
    model = _random_model(3)
    depth, mask = _cloth(3)
    d = Policy(model).decide(depth, mask)
    assert np.array_equal(np.isfinite(d.pick_scores), mask)
    assert mask[d.pick[1], d.pick[0]]
    assert d.score == pytest.approx(float(np.nanmax(d.pick_scores)))
    assert d.place_map.shape == (64, 64) and d.place_map.max() == pytest.approx(d.score)


def test_stride_subsamples_candidates():
    mask = np.ones((64, 64), bool)
    assert len(candidate_picks(mask, 2)) == 32 * 32
    lone = np.zeros((64, 64), bool)
    lone[3, 5] = True
    assert candidate_picks(lone, 2).tolist() == [[5, 3]]


def test_empty_mask_is_refused():
    with pytest.raises(ValueError, match="empty"):
        Policy(_random_model(0)).decide(np.zeros((64, 64), np.float32), np.zeros((64, 64), bool))


def test_policy_needs_picktoplace():
    with pytest.raises(TypeError, match="PickToPlace"):
        Policy(PickPlace(ModelConfig(architecture="pickplace", width=4, depth=1)))


def test_act_in_the_cloth_world_gives_table_points(world_factory):
    world = world_factory(0)
    policy = Policy(build_model(ModelConfig(width=2, depth=1), seed=0))
    action = policy.act(world.render(noise=False), world.camera)
    half = world.config.table.half
    assert action.pick_xy.shape == (2,) and np.all(np.abs(action.pick_xy) < half)
    assert np.all(np.abs(action.place_xy) < half) and action.grasp_width > 0
    assert action.observation.mask[action.decision.pick[1], action.decision.pick[0]]
    world.pick_and_place(action.pick_xy, action.place_xy, action.grasp_width)


SHIPPED = Path(__file__).resolve().parents[1] / "data" / "checkpoints" / "picktoplace.pt"


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped checkpoint")
def test_shipped_checkpoint_loads_and_picks_on_the_cloth(world_factory):
    model, data = load_checkpoint(SHIPPED, architecture="picktoplace")
    world = world_factory(0)
    action = Policy(model).act(world.render(noise=False), world.camera)
    assert action.observation.mask[action.decision.pick[1], action.decision.pick[0]]
    assert 0.0 <= action.decision.score <= 1.0 and data["config"]["architecture"] == "picktoplace"
