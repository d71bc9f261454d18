"""handfold.models: shapes, configs that rebuild their network, weights-only checkpoints."""

import json

import pytest
import torch

from handfold.models import (CheckpointError, ModelConfig, PickPlace, PickToPlace, build_model, load_checkpoint,
                             save_checkpoint)


@pytest.mark.parametrize("skips", [False, True])
def test_picktoplace_maps_two_channels_to_place_logits(skips):
    model = PickToPlace(ModelConfig(width=4, depth=2, skips=skips))
    out = model(torch.rand(3, 1, 64, 64), torch.rand(3, 1, 64, 64))
    assert out.shape == (3, 1, 64, 64)


@pytest.mark.parametrize("skips", [False, True])
def test_pickplace_baseline_gives_pick_and_place_maps(skips):
    model = PickPlace(ModelConfig(architecture="pickplace", width=4, depth=2, skips=skips))
    assert model(torch.rand(2, 1, 64, 64)).shape == (2, 2, 64, 64)


def test_skips_change_the_network():
    a = build_model(ModelConfig(width=4, depth=2, skips=False), seed=0)
    b = build_model(ModelConfig(width=4, depth=2, skips=True), seed=0)
    assert sum(p.numel() for p in b.parameters()) > sum(p.numel() for p in a.parameters())


@pytest.mark.parametrize("context", [False, True])
def test_context_branch_lets_every_pixel_see_the_whole_view(context):
    """Without the whole-view branch a depth-1 U-Net's output at one corner cannot depend on the
    opposite corner (its receptive field is about 14 pixels); with it, it does."""
    model = build_model(ModelConfig(width=4, depth=1, skips=True, context=context), seed=0).eval()
    observation, pick = torch.rand(1, 1, 64, 64), torch.zeros(1, 1, 64, 64)
    changed = observation.clone()
    changed[..., :8, :8] += 5.0
    with torch.no_grad():
        far = (model(changed, pick) - model(observation, pick))[0, 0, 48:, 48:].abs().max().item()
    assert (far > 1e-6) == context


@pytest.mark.parametrize("architecture", ["picktoplace", "pickplace"])
def test_coverage_channel_is_the_observations_own_coverage_unless_given(architecture):
    """With `coverage`, a network reads one more channel; left out, it is the observation's own
    visible coverage, and a different coverage (training's unscaled one) changes the output."""
    from handfold.dataset import NOMINAL_CLOTH_PIXELS

    config = ModelConfig(architecture=architecture, width=4, depth=1, skips=True, context=True, coverage=True)
    assert config.in_channels == ModelConfig(architecture=architecture).in_channels + 1
    model = build_model(config, seed=0).eval()
    observation = torch.zeros(2, 1, 64, 64)
    observation[0, 0, 10:40, 10:40] = 0.2  # 900 cloth pixels
    observation[1, 0, 20:30, 20:30] = 0.2  # 100
    own = torch.tensor([900.0, 100.0]) / NOMINAL_CLOTH_PIXELS
    args = (observation,) if architecture == "pickplace" else (observation, torch.rand(2, 1, 64, 64))
    plane = model.inputs(*args)[:, -1]
    assert torch.allclose(plane, own[:, None, None].expand(2, 64, 64))
    with torch.no_grad():
        assert torch.equal(model(*args), model(*args, own))
        assert (model(*args, own + 0.3) - model(*args)).abs().max() > 1e-4
    with pytest.raises(ValueError, match="one value per observation"):
        model(*args, own[:1])
    plain = build_model(ModelConfig(architecture=architecture, width=4, depth=1), seed=0)
    with pytest.raises(ValueError, match="no coverage input"):
        plain(*args, own)


def test_configs_saved_before_the_context_branch_still_load():
    config = ModelConfig(width=4, depth=2, skips=True)
    legacy = {k: v for k, v in config.to_dict().items() if k not in ("context", "coverage")}
    assert ModelConfig.from_dict(legacy) == config and not config.context and not config.coverage


def test_wrong_input_shape_is_refused():
    with pytest.raises(ValueError, match="pick_map"):
        PickToPlace(ModelConfig(width=4, depth=2))(torch.rand(1, 1, 64, 64), torch.rand(1, 2, 64, 64))


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match="architecture"):
        ModelConfig(architecture="transporter")
    with pytest.raises(ValueError, match="divisible"):
        ModelConfig(image_size=60, depth=3)
    with pytest.raises(ValueError, match="unknown"):
        ModelConfig.from_dict({"width": 4, "colour": "red"})
    with pytest.raises(ValueError, match="needs architecture"):
        PickToPlace(ModelConfig(architecture="pickplace"))


def test_config_round_trips_through_json():
    config = ModelConfig(width=6, depth=2, skips=True, sigma=2.5, context=True, coverage=True)
    assert ModelConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config


def test_seeded_build_is_reproducible_and_leaves_global_rng_alone():
    state = torch.get_rng_state()
    a, b = (build_model(ModelConfig(width=4, depth=2), seed=7) for _ in range(2))
    assert torch.equal(torch.get_rng_state(), state)
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))


def test_checkpoint_rebuilds_itself_with_weights_only(tmp_path):
    model = build_model(ModelConfig(width=4, depth=2, skips=True), seed=1)
    path = save_checkpoint(tmp_path / "m.pt", model, {"step": 3, "note": "hi"})
    raw = torch.load(path, weights_only=True)
    assert json.loads(json.dumps(raw["config"])) == raw["config"]
    loaded, data = load_checkpoint(path, architecture="picktoplace")
    assert loaded.config == model.config and data["step"] == 3
    x = torch.rand(1, 1, 64, 64)
    with torch.no_grad():
        assert torch.equal(loaded(x, x), model.eval()(x, x))
    assert not list(tmp_path.glob("*.tmp"))


def test_wrong_architecture_missing_and_corrupt_checkpoints_are_clear_errors(tmp_path):
    path = save_checkpoint(tmp_path / "b.pt", PickPlace(ModelConfig(architecture="pickplace", width=4, depth=1)))
    with pytest.raises(CheckpointError, match="'pickplace' network, not 'picktoplace'"):
        load_checkpoint(path, architecture="picktoplace")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "none.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(bad)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    with pytest.raises(CheckpointError, match="lacks"):
        load_checkpoint(foreign)
