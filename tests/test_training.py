"""handfold.training: a tiny run on two shipped episodes runs, logs, checkpoints and resumes exactly."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from handfold.dataset import AugmentConfig, DatasetConfig, build_dataset, load_dataset
from handfold.models import CheckpointError, ModelConfig, build_model, load_checkpoint
from handfold.training import FOLD_LABEL_PX, TrainConfig, _batch_indices, averaged_decay, epoch_pool, fold_samples, lr_at, run_paths, train

EPISODES = Path(__file__).resolve().parents[1] / "data" / "episodes"
TINY = TrainConfig(model=ModelConfig(width=4, depth=2), steps=12, validate_every=6, validation_samples=2,
                   validation_stride=4, log_every=2, seed=3)


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "tiny"
    config = DatasetConfig(validation=1, augment=replace(AugmentConfig(), factor=2))
    build_dataset([EPISODES / "episode_000.json", EPISODES / "episode_001.json"], out, config, progress=False)
    return load_dataset(out)


def _log(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


def test_tiny_run_trains_logs_and_checkpoints(tiny_dataset, tmp_path):
    config = replace(TINY, steps=30, validate_every=15, lr=1e-3)
    summary = train(tiny_dataset, tmp_path / "p.pt", config, device="cpu", progress=False)
    paths = run_paths(tmp_path / "p.pt")
    assert summary["steps"] == 30 and all(p.exists() for p in paths.values())
    losses = [r["loss"] for r in _log(paths["log"]) if "loss" in r]
    assert losses[-1] < losses[0]
    vals = [r for r in _log(paths["log"]) if "val_error" in r]
    assert [r["step"] for r in vals] == [15, 30]
    model, data = load_checkpoint(paths["best"], architecture="picktoplace")
    assert data["val_error"] == pytest.approx(min(r["val_error"] for r in vals))
    assert json.loads(paths["config"].read_text())["steps"] == 30


def test_resumed_run_equals_uninterrupted(tiny_dataset, tmp_path):
    whole = train(tiny_dataset, tmp_path / "a.pt", TINY, device="cpu", progress=False)
    train(tiny_dataset, tmp_path / "b.pt", TINY, device="cpu", progress=False, stop_after=5)
    resumed = train(tiny_dataset, tmp_path / "b.pt", TINY, device="cpu", progress=False)
    assert resumed["final_loss"] == whole["final_loss"]
    a = torch.load(run_paths(tmp_path / "a.pt")["last"], weights_only=True)
    b = torch.load(run_paths(tmp_path / "b.pt")["last"], weights_only=True)
    assert a["step"] == b["step"] == TINY.steps
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    assert _log(run_paths(tmp_path / "a.pt")["log"]) == _log(run_paths(tmp_path / "b.pt")["log"])


def test_resume_refuses_another_runs_checkpoint(tiny_dataset, tmp_path):
    train(tiny_dataset, tmp_path / "c.pt", TINY, device="cpu", progress=False, stop_after=2)
    with pytest.raises(CheckpointError, match="another run"):
        train(tiny_dataset, tmp_path / "c.pt", replace(TINY, lr=1e-3), device="cpu", progress=False)


def test_bfloat16_training_learns_and_repeats(tiny_dataset, tmp_path):
    config = replace(TINY, steps=30, validate_every=30, lr=1e-3, precision="bfloat16")
    one = train(tiny_dataset, tmp_path / "a.pt", config, device="cpu", progress=False)
    two = train(tiny_dataset, tmp_path / "b.pt", config, device="cpu", progress=False)
    float32 = train(tiny_dataset, tmp_path / "c.pt", replace(config, precision="float32"), device="cpu", progress=False)
    losses = [r["loss"] for r in _log(run_paths(tmp_path / "a.pt")["log"]) if "loss" in r]
    assert losses[-1] < losses[0] and np.isfinite(losses).all()
    assert one["final_loss"] == two["final_loss"]  # deterministic with a seed
    assert one["final_loss"] != float32["final_loss"]  # the autocast did run
    model, _ = load_checkpoint(run_paths(tmp_path / "a.pt")["best"], architecture="picktoplace")
    assert all(p.dtype == torch.float32 for p in model.parameters())


def test_run_saved_before_precision_existed_resumes(tiny_dataset, tmp_path):
    train(tiny_dataset, tmp_path / "old.pt", TINY, device="cpu", progress=False, stop_after=3)
    last = run_paths(tmp_path / "old.pt")["last"]
    state = torch.load(last, weights_only=True)
    del state["train_config"]["precision"]  # as the shipped runs were saved
    torch.save(state, last)
    resumed = train(tiny_dataset, tmp_path / "old.pt", TINY, device="cpu", progress=False)
    assert resumed["steps"] == TINY.steps


def test_train_config_round_trips():
    assert TrainConfig.from_dict(json.loads(json.dumps(TINY.to_dict()))) == TINY
    with pytest.raises(ValueError, match="precision"):
        TrainConfig(precision="float16")
    with pytest.raises(ValueError, match="without negatives"):
        TrainConfig(model=ModelConfig(architecture="pickplace"))
    assert TrainConfig.for_model(ModelConfig(architecture="pickplace")).negative_ratio == 0.0
    assert TrainConfig.for_model(ModelConfig()).negative_ratio == 0.5
    with pytest.raises(ValueError, match="edge_negatives"):
        TrainConfig(edge_negatives=1.5)
    edge = replace(TINY, edge_negatives=0.5)
    assert TrainConfig.from_dict(json.loads(json.dumps(edge.to_dict()))) == edge
    assert TrainConfig.from_dict({k: v for k, v in TINY.to_dict().items() if k != "edge_negatives"}) == TINY


def test_edge_negatives_reach_the_training_batches(tiny_dataset, tmp_path, monkeypatch):
    """The config's share of edge negatives is the one the training batches are drawn with."""
    import handfold.training as training

    made = []

    class Recorded(training.PickPlaceDataset):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self.edge_negatives)

    monkeypatch.setattr(training, "PickPlaceDataset", Recorded)
    train(tiny_dataset, tmp_path / "edge.pt", replace(TINY, steps=2, edge_negatives=0.7), device="cpu", progress=False)
    assert made == [0.7]
    with pytest.raises(ValueError, match="edge_negatives"):
        TrainConfig.for_model(ModelConfig(architecture="pickplace"), edge_negatives=0.5)


def test_fold_repeats_weight_each_epoch_towards_the_folds(tiny_dataset):
    """A fold (a move over FOLD_LABEL_PX: in a demonstration its last two steps) appears `fold_repeats`
    times per epoch, a pull once; with 1 the batches are the ones drawn before the option existed."""
    arrays = tiny_dataset["train"]
    folds = fold_samples(tiny_dataset)
    steps = {i: e["steps"] for i, e in enumerate(tiny_dataset.manifest["episodes"])}
    last_two = {(int(e), int(t)) for e, t in zip(arrays["action_episode"], arrays["action_step"]) if t >= steps[int(e)] - 2}
    fold_actions = {(int(arrays["action_episode"][a]), int(arrays["action_step"][a])) for a in arrays["action"][folds]}
    # episode_000 trains: its first fold is step 6; its second (step 7) the dataset drops (place unseen)
    assert fold_actions == last_two == {(0, 6)} and 0 < folds.sum() < len(folds)
    pool = epoch_pool(folds, 3)
    seen = np.concatenate([_batch_indices(pool, 1, 0, step)[1] for step in range(len(pool))])
    counts = np.bincount(seen, minlength=len(folds))
    assert np.all(counts[folds] == 3) and np.all(counts[~folds] == 1)
    assert np.array_equal(epoch_pool(folds, 1), np.arange(len(folds)))
    assert _batch_indices(np.arange(40), 16, 3, 3)[1].tolist() == [36, 25, 23, 38, 22, 31, 3, 0, 32, 10, 28, 4, 5,
                                                                    12, 2, 37]
    with pytest.raises(ValueError, match="fold_repeats"):
        TrainConfig(fold_repeats=0)
    with pytest.raises(ValueError, match="fold_repeats"):
        TrainConfig(fold_repeats=1.5)


def test_a_fold_is_told_by_its_move_wherever_it_comes_in_its_episode():
    """A correction recording's folds need not be its last steps: the rule reads each action's move on its
    unaugmented sample (an augmented copy, scaled or turned, has another), and an empty split has none."""

    class Stored:
        manifest = {"episodes": [{"steps": 5}]}

        def __init__(self, arrays):
            self.arrays = arrays

        def __getitem__(self, split):
            return self.arrays

    identity = [0, 0, 0, 1, 1, 0]
    arrays = {"action_episode": np.zeros(3, np.int64), "action_step": np.array([0, 1, 2]),
              "action": np.array([0, 0, 1, 1, 2, 2]),
              "augmentation": np.array([identity, [0.5, 0, 0, 1, 1, 0], identity, [0.5, 0, 0, 1, 1, 0], identity,
                                        [0, 0, 0, 0.5, 0.5, 0]], np.float32),
              "pick": np.array([[10, 10], [10, 10], [10, 10], [10, 10], [30, 30], [30, 30]], np.float32),
              "place": np.array([[50, 10], [20, 10], [20, 10], [60, 10], [30, 44], [30, 37]], np.float32)}
    # action 0 moves 40 px (a fold at step 0 of 5), action 1 10 px, action 2 14 px: a pull at the end
    assert fold_samples(Stored(arrays)).tolist() == [True, True, False, False, False, False]
    assert FOLD_LABEL_PX == 25.0
    empty = {k: v[:0] for k, v in arrays.items()}
    assert fold_samples(Stored(empty)).tolist() == []


def test_fold_repeats_reach_the_training_batches(tiny_dataset, tmp_path, monkeypatch):
    """train() draws its batches from the pool the config's fold_repeats makes."""
    import handfold.training as training

    pools = []
    original = training._batch_indices

    def recorded(pool, *args):
        pools.append(len(pool))
        return original(pool, *args)

    monkeypatch.setattr(training, "_batch_indices", recorded)
    train(tiny_dataset, tmp_path / "folds.pt", replace(TINY, steps=2, fold_repeats=3), device="cpu", progress=False)
    folds = fold_samples(tiny_dataset)
    assert pools == [len(folds) + 2 * int(folds.sum())] * 2


def test_cosine_schedule_anneals_the_updates_and_resumes_exactly(tiny_dataset, tmp_path, monkeypatch):
    """lr_at halves the rate at mid-run and nears 0 at the end; train() steps with those rates (not
    the constant one), and a cosine run stopped and resumed gives the uninterrupted run's weights."""
    cosine = replace(TINY, lr=1e-3, lr_schedule="cosine")
    assert lr_at(cosine, 0) == pytest.approx(1e-3)
    assert lr_at(cosine, 6) == pytest.approx(5e-4)
    assert 0 < lr_at(cosine, 11) < 2e-5
    assert [lr_at(TINY, s) for s in (0, 6, 11)] == [TINY.lr] * 3
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(lr_schedule="step")

    rates = []
    original = torch.optim.Adam.step

    def recorded(self, *args, **kwargs):
        rates.append(self.param_groups[0]["lr"])
        return original(self, *args, **kwargs)

    monkeypatch.setattr(torch.optim.Adam, "step", recorded)
    whole = train(tiny_dataset, tmp_path / "a.pt", cosine, device="cpu", progress=False)
    assert rates == pytest.approx([lr_at(cosine, s) for s in range(cosine.steps)])
    train(tiny_dataset, tmp_path / "b.pt", cosine, device="cpu", progress=False, stop_after=5)
    resumed = train(tiny_dataset, tmp_path / "b.pt", cosine, device="cpu", progress=False)
    assert resumed["final_loss"] == whole["final_loss"]
    constant = train(tiny_dataset, tmp_path / "c.pt", replace(cosine, lr_schedule="constant"), device="cpu",
                     progress=False)
    assert constant["final_loss"] != whole["final_loss"]


def test_weight_average_is_what_is_validated_kept_and_resumed(tiny_dataset, tmp_path):
    """With `average`, the kept checkpoint holds the moving average of the weights (recomputed here
    from every step's weights), not the last step's; a stopped and resumed run keeps the same average."""
    config = replace(TINY, lr=1e-3, average=0.9, validate_every=TINY.steps)
    assert averaged_decay(config, 1) == pytest.approx(2 / 11) and averaged_decay(config, 1000) == 0.9
    with pytest.raises(ValueError, match="average"):
        TrainConfig(average=1.0)
    steps = []
    for k in range(1, config.steps + 1):
        train(tiny_dataset, tmp_path / "s.pt", config, device="cpu", progress=False, stop_after=k)
        steps.append(torch.load(run_paths(tmp_path / "s.pt")["last"], weights_only=True)["state_dict"])
    expected = build_model(config.model, seed=config.seed).state_dict()  # the initial weights, as train() builds them
    for k, weights in enumerate(steps, start=1):
        d = averaged_decay(config, k)
        expected = {n: d * expected[n] + (1 - d) * weights[n] if weights[n].is_floating_point() else weights[n]
                    for n in weights}
    whole = train(tiny_dataset, tmp_path / "w.pt", config, device="cpu", progress=False)
    kept = torch.load(run_paths(tmp_path / "w.pt")["best"], weights_only=True)["state_dict"]
    last = torch.load(run_paths(tmp_path / "w.pt")["last"], weights_only=True)["state_dict"]
    assert all(torch.allclose(kept[n], expected[n], atol=1e-6) for n in kept)
    assert not all(torch.allclose(kept[n], last[n]) for n in kept)
    resumed = torch.load(run_paths(tmp_path / "s.pt")["best"], weights_only=True)["state_dict"]
    assert whole["steps"] == config.steps
    assert all(torch.equal(kept[n], resumed[n]) for n in kept)


def test_pickplace_baseline_trains_with_the_same_loop(tiny_dataset, tmp_path):
    config = TrainConfig.for_model(ModelConfig(architecture="pickplace", width=4, depth=2), steps=20,
                                   validate_every=10, validation_samples=2, validation_stride=4, log_every=2,
                                   lr=1e-3, seed=3)
    summary = train(tiny_dataset, tmp_path / "pp.pt", config, device="cpu", progress=False)
    losses = [r["loss"] for r in _log(run_paths(tmp_path / "pp.pt")["log"]) if "loss" in r]
    assert summary["steps"] == 20 and losses[-1] < losses[0]
    model, _ = load_checkpoint(tmp_path / "pp.pt", architecture="pickplace")
    with pytest.raises(CheckpointError, match="not 'picktoplace'"):
        load_checkpoint(tmp_path / "pp.pt", architecture="picktoplace")


def test_cli_train_runs_and_reports_bad_input(tiny_dataset, tmp_path, capsys):
    from handfold.cli import main

    assert main(["train", "--data", str(tmp_path / "missing"), "--steps", "2", "--out", str(tmp_path / "x.pt")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["train", "--model", "pickplace", "--negatives", "0.5", "--data", str(tiny_dataset.path),
                 "--out", str(tmp_path / "x.pt")]) == 2
    assert "without negatives" in capsys.readouterr().err
    args = ["train", "--data", str(tiny_dataset.path), "--steps", "3", "--width", "4", "--depth", "2",
            "--validate-every", "3", "--validation-samples", "1", "--device", "cpu", "--out", str(tmp_path / "p.pt"),
            "--context", "--coverage", "--fold-repeats", "2"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["steps"] == 3
    saved = TrainConfig.from_dict(load_checkpoint(tmp_path / "p.pt")[1]["train_config"])
    assert saved.model.context and saved.model.coverage and saved.fold_repeats == 2


def test_place_given_pick_selection_scores_every_validation_sample(tiny_dataset, tmp_path):
    from handfold.policy import ExhaustiveSearch, PickToPlacePolicy
    from handfold.training import place_given_pick_error

    config = replace(TINY, steps=30, validate_every=10, lr=1e-3, select_on="val_place_given_pick")
    train(tiny_dataset, tmp_path / "s.pt", config, device="cpu", progress=False)
    vals = [r for r in _log(run_paths(tmp_path / "s.pt")["log"]) if "val_error" in r]
    val = tiny_dataset["validation"]
    assert all(r["val_place_samples"] == len(val["pick"]) for r in vals)
    # the best checkpoint is the one of lowest place error given the pick, whatever val_error said
    model, data = load_checkpoint(run_paths(tmp_path / "s.pt")["best"], architecture="picktoplace")
    assert data["val_place_given_pick"] == min(r["val_place_given_pick"] for r in vals)
    figures = [r["val_place_given_pick"] for r in vals]
    assert [r["best"] for r in vals] == [i == 0 or f < min(figures[:i]) for i, f in enumerate(figures)]
    # the batched figure is the policy's own place for each demonstrated pick
    policy = PickToPlacePolicy(model, ExhaustiveSearch())
    errors = []
    for i in range(len(val["pick"])):
        place = policy.place_given(val["observation"][i].astype(np.float32), np.rint(val["pick"][i]), val["mask"][i]).place
        errors.append(float(np.sum((place - val["place"][i]) ** 2)))
    again = place_given_pick_error(model, tiny_dataset, batch_size=3)
    assert again["val_place_given_pick"] == pytest.approx(np.mean(errors))
    assert again["val_place_within"] == pytest.approx(np.mean(np.array(errors) <= 9.0))
    with pytest.raises(ValueError, match="select_on"):
        TrainConfig(select_on="loss")
    with pytest.raises(ValueError, match="no pick input"):
        TrainConfig.for_model(ModelConfig(architecture="pickplace"), select_on="val_place_given_pick")
