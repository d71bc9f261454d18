"""handfold.policy: batched evaluation of every pick agrees with one-at-a-time evaluation."""

from pathlib import Path

import numpy as np
import pytest
import torch

from handfold.models import ModelConfig, PickPlace, build_model, load_checkpoint
from handfold.policy import (SCORE_WINDOW, CoarseToFineSearch, ExhaustiveSearch, NeighbourhoodSearch, PickPlacePolicy,
                             PickToPlacePolicy, candidate_picks, make_policy, naive_decide, neighbourhood_mean,
                             pick_score)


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
        fast = PickToPlacePolicy(model, ExhaustiveSearch(), batch_size=batch_size, channels_last=channels_last).decide(depth, mask)
        assert np.array_equal(fast.pick, naive.pick) and np.array_equal(fast.place, naive.place)
        np.testing.assert_allclose(fast.pick_scores, naive.pick_scores, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(fast.place_map, naive.place_map, rtol=1e-5, atol=1e-6)


def test_decision_covers_every_mask_pixel():
    model = _random_model(3)
    depth, mask = _cloth(3)
    d = PickToPlacePolicy(model, ExhaustiveSearch()).decide(depth, mask)
    assert np.array_equal(np.isfinite(d.pick_scores), mask)
    assert mask[d.pick[1], d.pick[0]]
    assert d.score == pytest.approx(float(np.nanmax(d.pick_scores)))
    assert d.place_map.shape == (64, 64) and _best_window_mean(d.place_map, SCORE_WINDOW) == pytest.approx(d.score)
    assert d.place_map[d.place[1], d.place[0]] == d.place_map.max()  # the place: the map's argmax
    peak = PickToPlacePolicy(model, ExhaustiveSearch(), score_window=1).decide(depth, mask)
    assert peak.place_map.max() == pytest.approx(peak.score)  # the paper's rule: the map's peak
    assert peak.place_map[peak.place[1], peak.place[0]] == peak.place_map.max()


def _window_means(probabilities: np.ndarray, window: int) -> np.ndarray:
    """Each pixel's mean over the window x window square centred on it, zero outside (plain numpy)."""
    r = window // 2
    padded = np.pad(np.asarray(probabilities, np.float64), r)
    h, w = probabilities.shape
    return np.array([[padded[y:y + window, x:x + window].mean() for x in range(w)] for y in range(h)])


def _best_window_mean(probabilities: np.ndarray, window: int) -> float:
    return float(_window_means(probabilities, window).max())


def test_a_pick_scores_the_probability_near_its_place_not_one_pixel():
    """A lone bright pixel beats a broad blob on the map's peak, and the blob wins on the window's
    mean: what the default score window is for. The window is zero-padded at the image's border."""
    yy, xx = np.mgrid[0:64, 0:64]
    blob = 0.6 * np.exp(-((xx - 30) ** 2 + (yy - 20) ** 2) / (2 * 2.0 ** 2))
    spike = np.full((64, 64), 1e-4)
    spike[40, 12] = 0.9
    corner = np.full((64, 64), 1e-4)
    corner[0:2, 0:2] = 0.5
    probabilities = torch.tensor(np.stack([blob, spike, corner]), dtype=torch.float32)
    logits = torch.logit(probabilities)
    peak = pick_score(logits, 1)
    assert torch.argmax(peak) == 1 and torch.allclose(peak, logits.flatten(1).amax(1))
    windowed = torch.sigmoid(pick_score(logits, 9))
    assert torch.argmax(windowed) == 0
    for k in range(3):
        assert float(windowed[k]) == pytest.approx(_best_window_mean(probabilities[k].numpy(), 9), rel=1e-5)
    assert float(windowed[2]) == pytest.approx((4 * 0.5 + 77 * 1e-4) / 81, rel=1e-4)  # padding counts as zero
    for bad in (0, 2, -3, True, 3.0):
        with pytest.raises(ValueError, match="odd integer"):
            pick_score(logits, bad)


def _box_problem(seed: int):
    """A random network, a 30x32 box of cloth with random depth, and the exhaustive decision on it."""
    model = _random_model(seed)
    rng = np.random.default_rng(seed)
    mask = np.zeros((64, 64), bool)
    mask[14:44, 18:50] = True
    depth = (rng.random((64, 64)) * 0.4 * mask).astype(np.float32)
    return model, depth, mask, PickToPlacePolicy(model, ExhaustiveSearch()).decide(depth, mask)


@pytest.mark.parametrize("seed", [0, 1, 4])
def test_coarse_to_fine_returns_an_exactly_scored_local_maximum(seed):
    model, depth, mask, exact = _box_problem(seed)
    fast = PickToPlacePolicy(model, CoarseToFineSearch(refine_top=4, screen="float32"), batch_size=16).decide(depth, mask)
    x, y = fast.pick
    scored = np.isfinite(fast.pick_scores)
    assert mask[y, x] and scored.sum() < 0.5 * mask.sum()  # far fewer evaluations than exhaustive
    np.testing.assert_allclose(fast.pick_scores[scored], exact.pick_scores[scored], rtol=1e-5, atol=1e-6)
    window = exact.pick_scores[y - 1:y + 2, x - 1:x + 2]
    assert fast.score >= np.nanmax(window) - 1e-6  # no neighbour at full resolution scores higher
    assert fast.score >= np.nanmax(exact.pick_scores[::2, ::2]) - 1e-6  # nor any pick of the coarse grid
    reference = naive_decide(model, depth, np.eye(1, 64 * 64, y * 64 + x, dtype=bool).reshape(64, 64))
    assert np.array_equal(fast.place, reference.place)
    np.testing.assert_allclose(fast.place_map, reference.place_map, rtol=1e-5, atol=1e-6)
    if np.array_equal(exact.pick, fast.pick):
        assert np.array_equal(exact.place, fast.place)


@pytest.mark.parametrize("seed", [0, 1])
def test_bfloat16_screening_returns_an_exact_float32_local_maximum(seed):
    """Screened in bfloat16, the search still returns a pick whose score, place and place map are
    float32-exact, and that no full-resolution neighbour beats in float32."""
    model, depth, mask, exact = _box_problem(seed)
    policy = PickToPlacePolicy(model, CoarseToFineSearch(refine_top=4, screen="bfloat16", verify_top=4), batch_size=16)
    fast = policy.decide(depth, mask)
    x, y = fast.pick
    assert mask[y, x]
    assert fast.score == pytest.approx(float(exact.pick_scores[y, x]), rel=1e-5, abs=1e-6)
    assert fast.score >= np.nanmax(exact.pick_scores[y - 1:y + 2, x - 1:x + 2]) - 1e-6
    reference = naive_decide(model, depth, np.eye(1, 64 * 64, y * 64 + x, dtype=bool).reshape(64, 64))
    assert np.array_equal(fast.place, reference.place)
    np.testing.assert_allclose(fast.place_map, reference.place_map, rtol=1e-5, atol=1e-6)
    scored = np.isfinite(fast.pick_scores)  # screened scores: bfloat16-close to the exact ones
    np.testing.assert_allclose(fast.pick_scores[scored], exact.pick_scores[scored], atol=0.05)


def test_screen_is_chosen_by_the_hardware(monkeypatch):
    """"auto" screens in bfloat16 where the CPU has native bfloat16 units and in float32 elsewhere
    (an explicit screen is kept); either way the default policy returns a float32-exact local maximum."""
    import handfold.policy as policy_module

    cpu = torch.device("cpu")
    model, depth, mask, exact = _box_problem(0)
    for fast, auto in ((True, "bfloat16"), (False, "float32")):
        monkeypatch.setattr(policy_module, "bfloat16_is_fast", lambda device, fast=fast: fast)
        assert CoarseToFineSearch().precision(cpu) == auto
        assert CoarseToFineSearch(screen="float32").precision(cpu) == "float32"
        d = PickToPlacePolicy(model).decide(depth, mask)
        x, y = d.pick
        assert d.score == pytest.approx(float(exact.pick_scores[y, x]), rel=1e-5, abs=1e-6)
        assert d.score >= np.nanmax(exact.pick_scores[y - 1:y + 2, x - 1:x + 2]) - 1e-6
    with pytest.raises(ValueError, match="screen"):
        CoarseToFineSearch(screen="float16")
    with pytest.raises(ValueError, match="edge_band"):
        CoarseToFineSearch(edge_band=0)


class _PickPeak(torch.nn.Module):
    """A stand-in network: its place logits are -1000 everywhere but pixel (10, 10), where they are
    `peak(cx, cy)` of the pick's centre (the centroid of the pick channel)."""

    def __init__(self):
        super().__init__()
        self.unused = torch.nn.Parameter(torch.zeros(1))

    def forward(self, x):
        grid = torch.arange(64.0)
        weight = x[:, 1].flatten(1)
        cx = (weight * grid.repeat(64)).sum(1) / weight.sum(1)
        cy = (weight * grid.repeat_interleave(64)).sum(1) / weight.sum(1)
        out = torch.full((x.shape[0], 1, 64, 64), -1e3)
        out[:, 0, 10, 10] = self.peak(cx, cy)
        return out


def test_coarse_to_fine_finds_the_peak_of_a_smooth_score():
    """A network whose score is a smooth bump over the pick: the search must find the exact peak."""
    model = build_model(ModelConfig(width=2, depth=1), seed=0).eval()

    class Bump(_PickPeak):  # place logits = -(distance of the pick from (37, 22))^2 / 50
        def peak(self, cx, cy):
            return -((cx - 37) ** 2 + (cy - 22) ** 2) / 50

    model.body = Bump()
    mask = np.zeros((64, 64), bool)
    mask[10:50, 12:52] = True
    for screen in ("float32", "bfloat16"):
        d = PickToPlacePolicy(model, CoarseToFineSearch(refine_top=1, screen=screen)).decide(mask.astype(np.float32), mask)
        assert tuple(d.pick) == (37, 22) and tuple(d.place) == (10, 10)
        assert np.isfinite(d.pick_scores).sum() < 0.45 * mask.sum()


class _SpikeAndPlateau(_PickPeak):
    """Place logits whose peak (at pixel (10, 10)) depends on the pick: 3 for the lone pick (20, 20),
    1 for picks within 3 px of (40, 30), -4 elsewhere."""

    def peak(self, cx, cy):
        cx, cy = torch.round(cx), torch.round(cy)
        peak = torch.full_like(cx, -4.0)
        peak[((cx - 40).abs() <= 3) & ((cy - 30).abs() <= 3)] = 1.0
        peak[(cx == 20) & (cy == 20)] = 3.0
        return peak


def test_neighbourhood_search_prefers_a_region_to_a_lone_spike():
    model = build_model(ModelConfig(width=2, depth=1), seed=0).eval()
    model.body = _SpikeAndPlateau()
    mask = np.zeros((64, 64), bool)
    mask[10:50, 12:52] = True
    depth = mask.astype(np.float32)
    assert tuple(PickToPlacePolicy(model, ExhaustiveSearch()).decide(depth, mask).pick) == (20, 20)
    exact = PickToPlacePolicy(model, NeighbourhoodSearch(2, exhaustive=True)).decide(depth, mask)
    assert tuple(exact.pick) == (39, 29) and tuple(exact.place) == (10, 10)  # first full window in the plateau
    fast = PickToPlacePolicy(model, NeighbourhoodSearch()).decide(depth, mask)  # scores under half the picks
    x, y = fast.pick
    assert 39 <= x <= 41 and 29 <= y <= 31 and tuple(fast.place) == (10, 10)
    window = mask[y - 2:y + 3, x - 2:x + 3]
    assert np.isfinite(fast.pick_scores[y - 2:y + 3, x - 2:x + 3][window]).all()  # its rank is exact
    assert np.isfinite(fast.pick_scores).sum() < 0.5 * mask.sum()


@pytest.mark.parametrize("seed", [0, 1])
def test_neighbourhood_search_of_radius_zero_is_the_exhaustive_search(seed):
    model, depth, mask, exact = _box_problem(seed)
    d = PickToPlacePolicy(model, NeighbourhoodSearch(0, exhaustive=True)).decide(depth, mask)
    assert np.array_equal(d.pick, exact.pick) and np.array_equal(d.place, exact.place)
    np.testing.assert_allclose(d.pick_scores, exact.pick_scores, rtol=1e-6)


def test_neighbourhood_mean_averages_the_scored_mask_pixels_of_each_window():
    mask = np.zeros((5, 5), bool)
    mask[1:4, 1:4] = True
    scores = np.full((5, 5), np.nan)
    scores[1:4, 1:4] = np.arange(9.0).reshape(3, 3)
    scores[3, 3] = np.nan  # on the mask but not scored: absent from every mean
    out = neighbourhood_mean(scores, mask, 1)
    assert out[2, 2] == pytest.approx(np.mean(np.arange(8.0)))
    assert out[1, 1] == pytest.approx(np.mean([0, 1, 3, 4]))
    assert out[3, 3] == pytest.approx(np.mean([4, 5, 7]))  # its own score missing, its neighbours' count
    assert np.isneginf(out[0, 0]) and np.isneginf(out[4, 2])  # off the mask
    np.testing.assert_array_equal(neighbourhood_mean(scores, mask, 0)[1:4, 1:4][:2], scores[1:3, 1:4])
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="radius"):
            neighbourhood_mean(scores, mask, bad)
    with pytest.raises(ValueError, match="radius"):
        NeighbourhoodSearch(-1)
    with pytest.raises(ValueError, match="refine_top"):
        NeighbourhoodSearch(refine_top=0)


def test_pick_rules_name_their_searches():
    from handfold.policy import DEFAULT_PICK_RULE, PICK_RULES, pick_search

    assert [type(pick_search(r)) for r in PICK_RULES] == [CoarseToFineSearch, NeighbourhoodSearch, ExhaustiveSearch]
    model = _random_model(0)
    assert type(PickToPlacePolicy(model).search) is type(pick_search(DEFAULT_PICK_RULE)) is CoarseToFineSearch
    with pytest.raises(ValueError, match="pick rule must be one of"):
        pick_search("best")


def test_stride_subsamples_candidates():
    mask = np.ones((64, 64), bool)
    assert len(candidate_picks(mask, 2)) == 32 * 32
    lone = np.zeros((64, 64), bool)
    lone[3, 5] = True
    assert candidate_picks(lone, 2).tolist() == [[5, 3]]


def test_empty_mask_is_refused():
    with pytest.raises(ValueError, match="empty"):
        PickToPlacePolicy(_random_model(0)).decide(np.zeros((64, 64), np.float32), np.zeros((64, 64), bool))


def test_policy_needs_picktoplace():
    with pytest.raises(TypeError, match="PickToPlace"):
        PickToPlacePolicy(PickPlace(ModelConfig(architecture="pickplace", width=4, depth=1)))


def test_act_in_the_cloth_world_gives_table_points(world_factory):
    world = world_factory(0)
    policy = PickToPlacePolicy(build_model(ModelConfig(width=2, depth=1), seed=0))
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
    action = PickToPlacePolicy(model).act(world.render(noise=False), world.camera)
    assert action.observation.mask[action.decision.pick[1], action.decision.pick[0]]
    assert data["config"]["architecture"] == "picktoplace"
    from handfold.policy import mask_edge

    # trained weights fold a flat cloth: a pick on its outline laid across the cloth (an untrained
    # or wrongly loaded network does not), scored as the network itself scores that pick
    mask, d = action.observation.mask, action.decision
    assert mask_edge(mask, 3)[d.pick[1], d.pick[0]] and mask[d.place[1], d.place[0]]
    assert np.linalg.norm(d.place - d.pick) > 30
    single = np.zeros_like(mask)
    single[d.pick[1], d.pick[0]] = True
    exact = naive_decide(model, action.observation.depth, single)
    assert d.score == pytest.approx(exact.score, rel=1e-5) and np.array_equal(d.place, exact.place)


def test_pickplace_policy_moves_an_off_cloth_pick_to_the_nearest_mask_pixel():
    model = build_model(ModelConfig(architecture="pickplace", width=4, depth=2), seed=0).eval()
    mask = np.zeros((64, 64), bool)
    mask[20:30, 30:40] = True
    depth = mask.astype(np.float32) * 0.3

    class Fixed(torch.nn.Module):  # a pick map peaking at (x, y) = (5, 5), off the cloth; place at (50, 40)
        def __init__(self):
            super().__init__()
            self.unused = torch.nn.Parameter(torch.zeros(1))

        def forward(self, x):
            out = torch.zeros(x.shape[0], 2, 64, 64)
            out[:, 0, 5, 5] = 10.0
            out[:, 1, 40, 50] = 10.0
            return out

    model.body = Fixed()
    policy = make_policy(model)
    assert isinstance(policy, PickPlacePolicy)
    d = policy.decide(depth, mask)
    assert mask[d.pick[1], d.pick[0]] and tuple(d.pick) == (30, 20)  # the nearest cloth pixel to (5, 5)
    assert tuple(d.place) == (50, 40)
    with pytest.raises(ValueError, match="empty"):
        policy.decide(depth, np.zeros_like(mask))
    with pytest.raises(TypeError):
        PickPlacePolicy(_random_model(0))


def test_mask_edge_is_the_outline():
    from handfold.policy import mask_edge

    mask = np.zeros((64, 64), bool)
    mask[10:20, 30:40] = True
    mask[0:3, 0:3] = True  # touching the image border: its border pixels are outline too
    edge = mask_edge(mask)
    assert edge[10, 30:40].all() and edge[19, 30:40].all() and edge[10:20, 30].all() and edge[10:20, 39].all()
    assert not edge[11:19, 31:39].any() and edge.sum() == 36 + 8
    band = mask_edge(mask, 2)  # the outline and the ring inside it
    assert band[11, 31:39].all() and band[11:19, 31].all() and not band[12:18, 32:38].any()
    assert band.sum() == 36 + 28 + 9
    with pytest.raises(ValueError, match="width"):
        mask_edge(mask, 0)


def test_place_given_a_pick_is_that_picks_row_of_the_exhaustive_search():
    model = _random_model(4)
    depth, mask = _cloth(4)
    policy = PickToPlacePolicy(model, ExhaustiveSearch())
    full = policy.decide(depth, mask)
    given = policy.place_given(depth, full.pick, mask)
    assert np.array_equal(given.pick, full.pick) and np.array_equal(given.place, full.place)
    other = candidate_picks(mask)[0]
    elsewhere = policy.place_given(depth, other + 0.3, mask)  # continuous pixels are rounded
    assert np.array_equal(elsewhere.pick, other)
    assert elsewhere.score == pytest.approx(float(full.pick_scores[other[1], other[0]]), rel=1e-5)
    assert _best_window_mean(elsewhere.place_map, SCORE_WINDOW) == pytest.approx(elsewhere.score, rel=1e-5)
    off = np.argwhere(~mask)[0][::-1]
    with pytest.raises(ValueError, match="off the cloth"):
        policy.place_given(depth, off, mask)
    with pytest.raises(ValueError, match="inside the 64x64"):
        policy.place_given(depth, (70, 3), mask)
