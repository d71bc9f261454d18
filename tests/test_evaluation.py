"""handfold.evaluation: episode records, determinism, success intervals, tables, bad inputs, the CLI."""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from handfold.evaluation import (FOLD_MOVE_PX, PAPER_METHODS, PAPER_RESULTS, EpisodeRecord, EpisodeSpec, Evaluation,  # noqa: E402
                                 StepRecord, ablations, action_phases, default_checkpoint, episode_seed,
                                 format_human_pick_rows, human_pick_rows, make_actor, episode_specs, evaluate, evaluate_protocol, format_smoothing,
                                 format_place_rows, format_table, initial_state, load_evaluation, load_policy,
                                 load_protocol, place_given_pick, place_rows, resolve_checkpoint, run_episode, run_episodes, save_evaluation, save_protocol,
                                 smoothing_rows, table_rows, wilson_interval)
from handfold.models import CheckpointError, ModelConfig, build_model, save_checkpoint  # noqa: E402
from handfold.world import ClothWorld  # noqa: E402


def _checkpoint(tmp_path, architecture):
    model = build_model(ModelConfig(architecture=architecture, width=2, depth=1), seed=0)
    return str(save_checkpoint(tmp_path / f"{architecture}.pt", model))


def _strip_timing(doc):
    return {k: v for k, v in doc.items() if k != "timing"}


# ----------------------------------------------------------------- episodes
def test_episode_record_structure():
    record = run_episode(EpisodeSpec("random", "smooth", 0, 0, steps=2, keep_images=True))
    assert [s.step for s in record.steps] == [0, 1, 2]
    assert record.steps[0].action is None and record.steps[0].coverage > 0.95  # a smooth start
    action = record.steps[1].action
    assert set(action) >= {"pick_xy", "place_xy", "grasp_width", "pick_px", "place_px", "score"}
    assert record.iou == max(s.iou for s in record.steps) and record.isc == max(s.coverage for s in record.steps)
    assert record.actions == 2 and record.stopped is None
    assert record.images["initial"].shape == (128, 128, 3) and "best" in record.images
    doc = record.to_dict()
    assert set(doc) >= {"method", "task", "configuration", "run", "seed", "success", "iou", "isc", "best_step",
                        "steps", "initial_iou"}
    json.dumps(doc)  # JSON-able
    back = EpisodeRecord.from_dict(doc)
    assert back.to_dict() == doc


def test_human_stops_when_done_and_every_method_starts_from_the_same_cloth(world_factory):
    human = run_episode(EpisodeSpec("human", "smooth", 0, 1, steps=2))
    rand = run_episode(EpisodeSpec("random", "smooth", 0, 1, steps=1))
    assert human.steps[0] == rand.steps[0] and human.seed == rand.seed
    assert [s.action["phase"] for s in human.steps[1:]] == ["fold1", "fold2"]
    assert episode_seed(0, "full", 1, 2) != episode_seed(0, "full", 2, 1) != episode_seed(1, "full", 1, 2)
    world = world_factory()
    a, b = initial_state(world, "full", 2, 0), initial_state(world, "full", 2, 1)
    np.testing.assert_array_equal(initial_state(world, "full", 2, 0).positions, a.positions)
    # each run is re-crumpled, not a rigid copy: after the best rigid alignment of the particles the
    # two heaps still differ by centimetres, and they remain one configuration's (far closer than
    # another configuration's heap)
    other = initial_state(world, "full", 0, 0)
    assert 0.005 < _rigid_residual(a.positions, b.positions) < 0.06
    assert _rigid_residual(a.positions, b.positions) < 0.6 * _rigid_residual(a.positions, other.positions)


def _rigid_residual(a: np.ndarray, b: np.ndarray) -> float:
    """RMS distance (m) between two particle sets after the best rotation and translation (Kabsch)."""
    a, b = a - a.mean(axis=0), b - b.mean(axis=0)
    u, _, vt = np.linalg.svd(b.T @ a)
    rotation = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return float(np.sqrt(np.mean(np.sum((a - b @ rotation) ** 2, axis=1))))


def test_held_out_runs_start_from_their_own_crumpled_seeds(world_factory):
    from handfold.evaluation import HELDOUT_SEED
    from handfold.world import crumpled

    world = world_factory()
    first = initial_state(world, "heldout", 0, 3)
    np.testing.assert_array_equal(first.positions, crumpled(world, HELDOUT_SEED + 3).positions)
    assert not np.allclose(first.positions, initial_state(world, "heldout", 0, 4).positions)
    assert HELDOUT_SEED > 20049  # past every seed the recordings, tuning and benchmarks use
    with pytest.raises(ValueError, match="single configuration 0"):
        evaluate("random", "heldout", configurations=[1])


def test_shipped_checkpoints_are_found_from_any_working_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert Path(resolve_checkpoint("picktoplace", None)).is_file()
    assert default_checkpoint("pickplace").is_file()


def test_learned_methods_run_from_a_checkpoint(tmp_path):
    for method in ("picktoplace", "pickplace"):
        ckpt = _checkpoint(tmp_path, method)
        record = run_episode(EpisodeSpec(method, "smooth", 0, 0, steps=1, checkpoint=ckpt))
        assert record.actions == 1 and len(record.steps[1].action["pick_px"]) == 2


def test_human_pick_takes_the_demonstrators_pick_and_the_networks_place(tmp_path):
    assert default_checkpoint("human_pick") == Path(__file__).resolve().parents[1] / "data/checkpoints/picktoplace.pt"
    assert "human_pick" not in PAPER_METHODS
    with pytest.raises(CheckpointError):  # it loads a PickToPlace network, not the baseline's
        resolve_checkpoint("human_pick", _checkpoint(tmp_path, "pickplace"))
    ckpt = _checkpoint(tmp_path, "picktoplace")
    record = run_episode(EpisodeSpec("human_pick", "smooth", 0, 0, steps=3, checkpoint=ckpt))
    human = run_episode(EpisodeSpec("human", "smooth", 0, 0, steps=3))
    actions = [s.action for s in record.steps[1:]]
    # the demonstrator folds a smooth cloth twice and then stops, whatever the places did
    assert [a["phase"] for a in actions] == ["fold1", "fold2"] and record.stopped is not None
    first, intended = actions[0], human.steps[1].action
    assert first["human_place_xy"] == intended["place_xy"]  # the same plan, on the same cloth
    assert np.linalg.norm(np.subtract(first["pick_xy"], intended["pick_xy"])) < 0.02  # seen through the camera
    assert first["pick_snap_px"] < 3.0
    rows = human_pick_rows(Evaluation("human_pick", "smooth", [record], 1, (0,), 3))
    assert [(r["phase"], r["actions"]) for r in rows] == [("fold1", 1), ("fold2", 1)]
    gap = np.linalg.norm(np.subtract(first["place_px"], first["human_place_px"]))
    assert rows[0]["place_gap_px"] == pytest.approx(gap) and rows[0]["within"] == float(gap <= 3.0)
    assert format_human_pick_rows(rows).count("\n") == 3
    with pytest.raises(ValueError, match="human_pick"):
        human_pick_rows(Evaluation("human", "smooth", [human], 1, (0,), 3))


def test_human_pick_executes_the_networks_place_for_the_demonstrators_pick(tmp_path):
    """What human_pick records and executes is the network's place for the demonstrator's pick, on
    the very frame the actor rendered, not the demonstrator's own place (which, for this untrained
    network, lies far from the network's)."""
    from handfold.dataset import observe_frame

    world = ClothWorld(seed=0)
    world.set_state(initial_state(world, "smooth", 0, 0))
    seen = CameraOnlyWorld(world)
    checkpoint = _checkpoint(tmp_path, "picktoplace")
    executed = make_actor("human_pick", seen, 0, 3, checkpoint).act(seen)
    assert len(seen.frames) == 1
    network = load_policy("human_pick", checkpoint).place_given(observe_frame(seen.frames[0], world.camera),
                                                                executed["pick_px"])
    assert executed["place_px"] == network.place.tolist() and executed["pick_px"] == network.pick.tolist()
    assert np.linalg.norm(np.subtract(executed["place_px"], executed["human_place_px"])) > 3
    assert seen.executed == [(executed["pick_xy"], executed["place_xy"], executed["grasp_width"])]


def _moves(record):
    return [(s.action["pick_xy"], s.action["place_xy"]) for s in record.steps[1:] if s.action is not None]


def test_human_smooth_is_the_demonstrators_pulls_then_the_networks_actions(tmp_path):
    """On a crumpled start the first actions are the demonstrator's own pulls, on the same frames;
    on a smooth start, where the demonstrator would fold at once, every action is PickToPlace's,
    the very actions of the picktoplace method, each decided on the one frame the step rendered."""
    ckpt = _checkpoint(tmp_path, "picktoplace")
    mixed = run_episode(EpisodeSpec("human_smooth", "heldout", 0, 0, steps=5, checkpoint=ckpt))
    human = run_episode(EpisodeSpec("human", "heldout", 0, 0, steps=5))
    pulls = sum(s.action["phase"] == "smooth" for s in human.steps[1:])  # the rest kept for the folds
    assert pulls >= 2
    assert [s.action["by"] for s in mixed.steps[1:]] == ["human"] * pulls + ["picktoplace"] * (5 - pulls)
    assert _moves(mixed)[:pulls] == _moves(human)[:pulls] and _moves(mixed)[pulls] != _moves(human)[pulls]
    flat = run_episode(EpisodeSpec("human_smooth", "smooth", 0, 0, steps=2, checkpoint=ckpt))
    learned = run_episode(EpisodeSpec("picktoplace", "smooth", 0, 0, steps=2, checkpoint=ckpt))
    assert [s.action["by"] for s in flat.steps[1:]] == ["picktoplace"] * 2
    assert _moves(flat) == _moves(learned)
    assert [s.action["place_px"] for s in flat.steps[1:]] == [s.action["place_px"] for s in learned.steps[1:]]
    world = ClothWorld(seed=0)
    world.set_state(initial_state(world, "smooth", 0, 0))
    seen = CameraOnlyWorld(world)
    actor = make_actor("human_smooth", seen, 0, 3, ckpt)
    for step in (1, 2):
        record = actor.act(seen)
        assert record["by"] == "picktoplace" and len(seen.frames) == step == len(seen.executed)


def test_human_pick_smooth_is_human_pick_for_the_pulls_and_the_demonstrators_own_folds(tmp_path):
    """While the demonstrator pulls, each action is human_pick's (its pick, the network's place, on
    the same frames); once it would fold it makes its own folds: from a smooth start the episode is
    the Human's, move for move."""
    ckpt = _checkpoint(tmp_path, "picktoplace")
    mixed = run_episode(EpisodeSpec("human_pick_smooth", "heldout", 0, 0, steps=4, checkpoint=ckpt))
    picked = run_episode(EpisodeSpec("human_pick", "heldout", 0, 0, steps=4, checkpoint=ckpt))
    actions = [dict(s.action) for s in mixed.steps[1:]]
    pulls = sum(a["phase"] == "smooth" for a in actions)
    assert pulls >= 2 and all(a.pop("by") == "picktoplace" for a in actions[:pulls])
    assert actions[:pulls] == [s.action for s in picked.steps[1:pulls + 1]]
    assert len(actions) > pulls  # the fold reserve: then the demonstrator's own folds
    assert all(a["by"] == "human" and a["phase"] != "smooth" and "place_px" not in a for a in actions[pulls:])
    assert np.linalg.norm(np.subtract(actions[0]["place_px"], actions[0]["human_place_px"])) > 3  # not its own place
    flat = run_episode(EpisodeSpec("human_pick_smooth", "smooth", 0, 0, steps=3, checkpoint=ckpt))
    human = run_episode(EpisodeSpec("human", "smooth", 0, 0, steps=3))
    assert [(s.action["by"], s.action["phase"]) for s in flat.steps[1:]] == [("human", "fold1"), ("human", "fold2")]
    assert _moves(flat) == _moves(human) and flat.stopped is not None
    assert [s.coverage for s in flat.steps] == [s.coverage for s in human.steps]


def test_human_fold_hands_over_at_the_networks_first_long_move(tmp_path):
    """PickToPlace's moves up to the handover length are executed as its own (the picktoplace
    method's actions, on the same frames); its first longer one is not: on that frame the
    demonstrator makes its first fold, and it folds with the actions left."""
    from handfold.evaluation.methods import HANDOVER_MOVE_PX, HumanFoldActor

    ckpt = _checkpoint(tmp_path, "picktoplace")
    assert make_actor("human_fold", ClothWorld(seed=0), 0, 2, ckpt).handover_px == HANDOVER_MOVE_PX
    policy = load_policy("human_fold", ckpt)
    never, at_once = 1e9, -1.0
    world = ClothWorld(seed=0)
    world.set_state(initial_state(world, "heldout", 0, 0))
    learned = make_actor("picktoplace", world, 0, 2, ckpt)
    expected = [learned.act(world) for _ in range(2)]
    world = ClothWorld(seed=0)
    world.set_state(initial_state(world, "heldout", 0, 0))
    actor = HumanFoldActor(world, 0, 2, policy, handover_px=never)
    got = [actor.act(world) for _ in range(2)]
    assert [r.pop("by") for r in got] == ["picktoplace"] * 2 and got == expected
    assert actor.demonstrator.actions_taken == 2  # the demonstrator counts PickToPlace's actions
    world = ClothWorld(seed=0)
    world.set_state(initial_state(world, "smooth", 0, 0))
    seen = CameraOnlyWorld(world)
    actor = HumanFoldActor(seen, 0, 2, policy, handover_px=never)
    assert actor.act(seen)["by"] == "picktoplace"
    actor.handover_px = at_once
    second = actor.act(seen)
    assert (second["by"], second["phase"]) == ("human", "fold1")
    assert len(seen.frames) == len(seen.executed) == 2  # one frame a step; the long move not made
    assert seen.executed[1] == (second["pick_xy"], second["place_xy"], second["grasp_width"])
    assert actor.act(seen) is None  # two actions in all: no second fold
    world = ClothWorld(seed=0)
    world.set_state(initial_state(world, "smooth", 0, 0))
    actor = HumanFoldActor(world, 0, 4, policy, handover_px=at_once)
    folded = [actor.act(world) for _ in range(3)]
    assert [(r["by"], r["phase"]) for r in folded[:2]] == [("human", "fold1"), ("human", "fold2")]
    assert folded[2] is None


def test_same_seeds_give_the_same_json_serial_and_parallel(tmp_path):
    specs = episode_specs("random", "full", runs=1, configurations=[0, 2], steps=2, seed=7)
    specs += episode_specs("picktoplace", "smooth", runs=1, steps=1, seed=7,
                           checkpoint=_checkpoint(tmp_path, "picktoplace"))
    first = [r.to_dict() for r in run_episodes(specs, workers=1, progress=False)]
    again = [r.to_dict() for r in run_episodes(specs, workers=1, progress=False)]
    parallel = [r.to_dict() for r in run_episodes(specs, workers=2, progress=False)]
    assert first == again == parallel
    other = [r.to_dict() for r in run_episodes(episode_specs("random", "full", 1, [0, 2], 2, seed=8), 1, False)]
    assert other != first[:2]


def test_every_method_has_a_place_in_the_pools_order():
    """`run_episodes` starts the slowest methods first; a method missing from that order would stop
    every evaluation that runs it."""
    from handfold.evaluation.methods import METHODS
    from handfold.evaluation.protocol import SLOWEST_FIRST

    assert sorted(SLOWEST_FIRST) == sorted(METHODS)


def test_the_pick_rule_reaches_the_policy_and_the_json(tmp_path, capsys):
    """On the first smooth start the shipped network's best single pick and its best neighbourhood
    of picks differ (docs/design.md, section 8), and so do its best picks by the window's mean and
    by the map's peak (`--score-window 1`): a rule or window that did not reach the policy would
    give one pick twice. (A fact of the shipped checkpoint: a retrained one may need another start.)"""
    from handfold.cli import main
    from handfold.policy import PICK_RULES, SCORE_WINDOW

    picks = {}
    for rule, window in (("exhaustive", None), ("neighbourhood", None), ("exhaustive", 1)):
        out = tmp_path / f"{rule}_{window}.json"
        assert main(["evaluate", "--method", "picktoplace", "--task", "smooth", "--runs", "1", "--steps", "1",
                     "--workers", "1", "--pick-rule", rule, "--json", str(out)]
                    + ([] if window is None else ["--score-window", str(window)])) == 0
        doc = json.loads(out.read_text())
        assert doc["pick_rule"] == rule and load_evaluation(out).pick_rule == rule
        assert doc["score_window"] == load_evaluation(out).score_window == (SCORE_WINDOW if window is None else window)
        picks[rule, window] = tuple(doc["records"][0]["steps"][1]["action"]["pick_px"])
    assert picks["exhaustive", None] != picks["neighbourhood", None]
    assert picks["exhaustive", None] != picks["exhaustive", 1]
    default = evaluate("picktoplace", "smooth", runs=1, steps=1, workers=1, progress=False)
    assert default.pick_rule == "coarse-to-fine" and default.score_window == SCORE_WINDOW
    assert tuple(default.records[0].steps[1].action["pick_px"]) == picks["exhaustive", None]
    baseline = evaluate("random", "smooth", runs=1, steps=1, workers=1, progress=False)
    assert baseline.pick_rule is None and baseline.score_window is None
    from handfold.cli import build_parser

    for rule in PICK_RULES:  # the CLI offers every rule the policy knows
        assert build_parser().parse_args(["evaluate", "--method", "picktoplace", "--pick-rule", rule]).pick_rule == rule
    with pytest.raises(SystemExit):
        build_parser().parse_args(["evaluate", "--method", "picktoplace", "--pick-rule", "best"])
    capsys.readouterr()


def test_first_run_starts_where_the_tables_do_not(tmp_path, capsys):
    """`--first-run 100` runs held-out starts 100 and 101, the same episodes `EpisodeSpec` gives for
    runs 100 and 101 and not the tables' runs 0 and 1; the file says where its runs start."""
    from handfold.cli import main

    out = tmp_path / "tuning.json"
    assert main(["evaluate", "--method", "random", "--task", "heldout", "--runs", "2", "--first-run", "100",
                 "--steps", "1", "--workers", "1", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert [r["run"] for r in doc["records"]] == [100, 101] and doc["first_run"] == 100
    assert load_evaluation(out).first_run == 100
    for record in doc["records"]:
        alone = run_episode(EpisodeSpec("random", "heldout", 0, record["run"], steps=1))
        assert alone.to_dict() == EpisodeRecord.from_dict(record).to_dict()
    tables = evaluate("random", "heldout", runs=2, steps=1, workers=1, progress=False)
    assert [r.run for r in tables.records] == [0, 1] and tables.first_run == 0
    assert {r.steps[0].coverage for r in tables.records}.isdisjoint(r["initial_coverage"] for r in doc["records"])
    specs = episode_specs("random", "full", runs=2, first_run=5)
    assert [(s.configuration, s.run) for s in specs] == [(c, r) for c in (0, 1, 2) for r in (5, 6)]
    for bad in (-1, True, 1.5):
        with pytest.raises(ValueError, match="first_run"):
            episode_specs("random", "smooth", runs=1, first_run=bad)
    with pytest.raises(ValueError, match="first_run"):
        evaluate("random", "smooth", runs=1, first_run=-2)
    capsys.readouterr()


# ------------------------------------------------------------ bad inputs
def test_bad_inputs_raise_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        evaluate("nope", "full", runs=1)
    with pytest.raises(ValueError, match="unknown task 'nope'"):
        evaluate("random", "nope", runs=1)
    with pytest.raises(CheckpointError, match="does not exist"):
        evaluate("picktoplace", "full", runs=1, checkpoint=tmp_path / "missing.pt")
    with pytest.raises(CheckpointError, match="not 'pickplace'"):
        resolve_checkpoint("pickplace", _checkpoint(tmp_path, "picktoplace"))
    with pytest.raises(ValueError, match="takes no checkpoint"):
        resolve_checkpoint("human", "x.pt")
    with pytest.raises(ValueError, match="configurations"):
        EpisodeSpec("random", "full", configuration=3)
    with pytest.raises(ValueError, match="single configuration 0"):
        evaluate("random", "smooth", configurations=[1])
    with pytest.raises(ValueError, match="runs"):
        episode_specs("random", "full", runs=0)
    with pytest.raises(ValueError, match="workers"):
        run_episodes([], workers=0)
    with pytest.raises(ValueError, match="pick rule must be one of"):
        EpisodeSpec("picktoplace", "smooth", pick_rule="best")
    with pytest.raises(ValueError, match="method 'random' has none"):
        EpisodeSpec("random", "smooth", pick_rule="neighbourhood")
    with pytest.raises(ValueError, match="method 'pickplace' has none"):
        evaluate("pickplace", "smooth", runs=1, pick_rule="neighbourhood")
    with pytest.raises(ValueError, match="pick rule must be one of"):
        evaluate_protocol(["random"], ["smooth"], runs=1, pick_rule="best")
    with pytest.raises(ValueError, match="odd integer"):
        EpisodeSpec("picktoplace", "smooth", score_window=4)
    with pytest.raises(ValueError, match="method 'random' has none"):
        EpisodeSpec("random", "smooth", score_window=9)
    with pytest.raises(ValueError, match="method 'pickplace' has none"):
        evaluate("pickplace", "smooth", runs=1, score_window=9)
    with pytest.raises(ValueError, match="odd integer"):
        evaluate_protocol(["random"], ["smooth"], runs=1, score_window=0)


# ------------------------------------------------ success counts, tables
def test_wilson_interval():
    assert wilson_interval(0, 5) == pytest.approx((0.0, 0.4345), abs=1e-4) and wilson_interval(0, 3)[0] == 0.0
    assert wilson_interval(5, 5) == pytest.approx((0.5655, 1.0), abs=1e-4)
    low, high = wilson_interval(13, 15)
    assert low < 13 / 15 < high and (low, high) == pytest.approx((0.6212, 0.9626), abs=1e-4)
    with pytest.raises(ValueError):
        wilson_interval(6, 5)
    with pytest.raises(ValueError):
        wilson_interval(0, 0)


def _record(method, configuration, run, success):
    start = StepRecord(0, 0.4, 0.5, False)
    end = StepRecord(1, 0.27, 0.85, True) if success else StepRecord(1, 0.5, 0.6, False)
    return EpisodeRecord(method, "full", configuration, run, 0, [start, end])


def _evaluation(method, successes_per_config):
    records = [_record(method, c, r, r < k) for c, k in enumerate(successes_per_config) for r in range(5)]
    return Evaluation(method, "full", records, runs=5, configurations=(0, 1, 2))


def test_the_learned_methods_are_compared_by_their_intervals():
    from handfold.evaluation import compare_learned

    apart = compare_learned({"picktoplace": _evaluation("picktoplace", [5, 5, 4]),
                             "pickplace": _evaluation("pickplace", [0, 1, 0])}, "Full task")
    assert apart.startswith("Full task: PickToPlace 14/15") and "above, with intervals that do not overlap" in apart
    close = compare_learned({"picktoplace": _evaluation("picktoplace", [2, 1, 1]),
                             "pickplace": _evaluation("pickplace", [1, 1, 0])})
    assert "PickToPlace 4/15" in close and "Pick+Place 2/15" in close and "not separable" in close
    below = compare_learned({"picktoplace": _evaluation("picktoplace", [0, 0, 0]),
                             "pickplace": _evaluation("pickplace", [5, 5, 5])})
    assert "below, with intervals that do not overlap" in below
    assert "needs both" in compare_learned({"picktoplace": _evaluation("picktoplace", [1, 1, 1])})


def test_success_counting_and_table_rows():
    ours = _evaluation("picktoplace", [5, 4, 4])
    base = _evaluation("pickplace", [2, 0, 0])
    assert ours.successes == 13 and ours.success_rate == pytest.approx(13 / 15)
    assert ours.per_configuration()[1]["successes"] == 4
    rows = table_rows({"picktoplace": ours, "pickplace": base}, "full")
    assert [(r["configuration"], r["method"]) for r in rows][:2] == [(0, "picktoplace"), (0, "pickplace")]
    mean = [r for r in rows if r["configuration"] == "mean" and r["method"] == "picktoplace"][0]
    assert mean["successes"] == pytest.approx(13 / 3) and mean["runs"] == 5 and mean["episodes"] == 15
    assert (mean["success_low"], mean["success_high"]) == pytest.approx(wilson_interval(13, 15))
    assert mean["paper_successes"] == PAPER_RESULTS["full"]["picktoplace"]["mean"][0]
    assert mean["iou"] == pytest.approx((13 * 0.85 + 2 * 0.6) / 15)
    text = format_table(rows)
    assert "| Mean | PickToPlace | 4.333/5 | 15 |" in text and "0.818" in text and text.count("\n") == len(rows) + 1
    assert mean["starts"] == 15 and rows[0]["starts"] == 5
    twice = Evaluation("picktoplace", "full", ours.records + ours.records[:1], runs=5, configurations=(0, 1, 2))
    assert [r for r in table_rows({"picktoplace": twice}, "full") if r["configuration"] == "mean"][0]["starts"] == 15
    with pytest.raises(ValueError, match="not of task"):
        table_rows({"picktoplace": ours}, "smooth")


def test_smoothing_rows_count_the_actions_before_the_cloth_is_smooth():
    def episode(run, coverages):
        return EpisodeRecord("picktoplace", "full", 0, run, 0,
                             [StepRecord(k, c, 0.5, False) for k, c in enumerate(coverages)])

    # reaches 0.9 after 2 actions (the fold after it does not count); never reaches it (a premature
    # fold at the second action counts as a loss)
    e = Evaluation("picktoplace", "full", [episode(0, [0.5, 0.7, 0.92, 0.5]), episode(1, [0.5, 0.8, 0.45, 0.6])],
                   runs=2, configurations=(0,))
    row, = smoothing_rows({"picktoplace": e})
    assert row["actions"] == 5 and row["reached"] == 1 and row["median_actions_to_reach"] == 2
    assert row["gain_per_action"] == pytest.approx((0.42 + 0.1) / 5)
    assert row["losing_share"] == pytest.approx(1 / 5)
    text = format_smoothing([row])
    assert "| PickToPlace | 0.104 | 0.20 | 1/2 | 2 |" in text


def test_protocol_json_round_trip_and_figures(tmp_path):
    results = evaluate_protocol(["human", "random"], ["smooth"], runs=1, steps=1, workers=1, progress=False,
                                keep_images=True)
    evaluation = results["smooth"]["random"]
    save_evaluation(tmp_path / "one.json", evaluation)
    assert _strip_timing(load_evaluation(tmp_path / "one.json").to_dict()) == _strip_timing(evaluation.to_dict())
    save_protocol(tmp_path / "all.json", results)
    back = load_protocol(tmp_path / "all.json")
    assert set(back["smooth"]) == {"human", "random"}
    doc = json.loads((tmp_path / "all.json").read_text())
    assert [r["method"] for r in doc["tables"]["smooth"]] == ["human", "random", "human", "random"]

    from handfold.evaluation import figures

    records = [_record("picktoplace", 0, 0, True), _record("picktoplace", 0, 1, False)]
    success, failure = figures.success_and_failure(records)
    assert success.success and not failure.success
    human = _record("human", 0, 0, True)
    assert figures.success_and_failure(records[1:], fallback=[human]) == (human, records[1])
    fig = figures.plot_episode_metrics([success, failure])
    for ax, e in zip(fig.axes, (success, failure), strict=True):  # one row per episode, its own curves
        curves = [list(line.get_ydata()) for line in ax.get_lines()]
        assert [s.coverage for s in e.steps] in curves and [s.iou for s in e.steps] in curves
        assert any(list(line.get_xdata()) == [e.best_step] * 2 for line in ax.get_lines())
        assert ("success" if e.success else "failure") in ax.get_title()
    fig = figures.plot_gallery(results)
    for row, method in enumerate(("human", "random")):  # each method's best episode: start, then best
        best = figures.best_episode(results["smooth"][method])
        start, end = fig.axes[2 * row:2 * row + 2]
        np.testing.assert_array_equal(_images(start)[0], best.images["initial"])
        np.testing.assert_array_equal(_images(end)[0], best.images["best"])
    fig = figures.plot_coverage_curves(results["smooth"])
    assert [len(ax.lines) for ax in fig.axes] == [2, 2]  # one episode and the 0.9 line per method
    with pytest.raises(ValueError, match="no evaluation"):
        figures.plot_coverage_curves({})
    world = ClothWorld(seed=0)
    held = world.state.positions.copy()
    policies = {m: load_policy(m, _checkpoint(tmp_path, m)) for m in ("pickplace", "picktoplace")}
    start = initial_state(world, "smooth", 0, 0)
    examples = figures.first_fold_examples(world, [start], policies)
    np.testing.assert_array_equal(world.state.positions, held)  # the world's own cloth is left alone
    ex = examples[0]
    world.set_state(start)
    for m in policies:  # each policy's fold IoU is that of its own action on this start
        action = ex[m]["action"]
        assert ex[m]["fold_iou"] == pytest.approx(figures.first_fold_iou(world, action.pick_xy, action.place_xy,
                                                                         action.grasp_width))
    b, o = ex["pickplace"]["action"].decision, ex["picktoplace"]["action"].decision
    fig = figures.plot_correspondence(ex["observation"], b, o, 0.5, 0.9)
    shown = [(ax, _images(ax)[1], _markers(ax)) for ax in fig.axes]  # each panel: the mask, then its map
    expected = [(b.pick_scores, [b.pick]), (b.place_map, [b.place]), (ex["observation"].depth, [b.pick, b.place]),
                (o.pick_scores, [o.pick]), (o.place_map, [o.pick, o.place]),
                (ex["observation"].depth, [o.pick, o.place])]
    for (ax, image, markers), (data, points) in zip(shown, expected, strict=True):
        np.testing.assert_array_equal(np.ma.getdata(image), data)
        assert markers == [tuple(float(v) for v in p) for p in points]
        np.testing.assert_array_equal(_images(ax)[0], np.where(ex["observation"].mask, 0.25, 0.0))
    assert "0.50" in fig.axes[2].get_title() and "0.90" in fig.axes[5].get_title()
    plt.close("all")


def _images(ax) -> list[np.ndarray]:
    """The arrays an axes shows with imshow, in drawing order."""
    return [im.get_array() for im in ax.get_images()]


def _markers(ax) -> list[tuple[float, float]]:
    """The single-point markers drawn on an axes, in drawing order."""
    return [(float(line.get_xdata()[0]), float(line.get_ydata()[0])) for line in ax.get_lines()
            if len(line.get_xdata()) == 1]


def test_first_fold_iou_ranks_the_ideal_first_fold_above_lesser_ones(world_factory):
    """A corner laid on the opposite corner makes the big triangle; onto a neighbouring corner, or
    half-way, it does not; the world's cloth is left as it was."""
    from handfold.evaluation.figures import first_fold_iou
    from handfold.world import WIDE_GRASP

    world = world_factory(0)
    world.set_state(initial_state(world, "smooth", 0, 0))
    before = world.state.positions.copy()
    a, b, c, _ = world.topology.corners()
    corner = before[[a, b, c], :2]
    ideal = first_fold_iou(world, corner[0], corner[2], WIDE_GRASP)
    beside = first_fold_iou(world, corner[0], corner[1], WIDE_GRASP)
    halfway = first_fold_iou(world, corner[0], (corner[0] + corner[2]) / 2, WIDE_GRASP)
    assert ideal > 0.9 > 0.8 > beside > halfway
    np.testing.assert_array_equal(world.state.positions, before)


def test_protocol_runs_per_task():
    results = evaluate_protocol(["random"], ["full", "smooth"], runs={"full": 1, "smooth": 2}, configurations=[0],
                                steps=1, workers=1, progress=False)
    assert [len(results[t]["random"].records) for t in ("full", "smooth")] == [1, 2]
    assert results["smooth"]["random"].runs == 2
    with pytest.raises(ValueError, match="each task"):
        evaluate_protocol(["random"], ["full", "smooth"], runs={"full": 1}, steps=1, workers=1, progress=False)
    with pytest.raises(ValueError, match="each task"):
        evaluate_protocol(["random"], ["smooth"], runs={"smooth": 1, "folded": 1}, steps=1, workers=1, progress=False)


# ------------------------------------------------------------------- CLI
def test_cli_writes_the_documented_json(tmp_path, capsys):
    from handfold.cli import main

    out = tmp_path / "eval.json"
    assert main(["evaluate", "--method", "random", "--task", "smooth", "--runs", "1", "--steps", "1",
                 "--workers", "1", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc) >= {"task", "method", "episodes", "success_rate", "iou_mean", "isc_mean", "records",
                        "success_interval_95", "per_configuration"}
    assert doc["task"] == "smooth" and doc["method"] == "random" and doc["episodes"] == len(doc["records"]) == 1
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"] == 1
    assert main(["evaluate", "--method", "picktoplace", "--checkpoint", str(tmp_path / "no.pt"), "--runs", "1"]) == 2
    assert "does not exist" in capsys.readouterr().err


# ------------------------------------------------------------- ablations
RECORDINGS = Path(__file__).resolve().parents[1] / "data" / "recordings"
EPISODES = Path(__file__).resolve().parents[1] / "data" / "episodes"


def test_ground_truth_episode_is_what_tracking_would_give():
    from handfold.recording import load_ground_truth
    from handfold.tracking import Episode

    gt = ablations.ground_truth_episode(RECORDINGS / "episode_000")
    truth = load_ground_truth(RECORDINGS / "episode_000")
    tracked = Episode.load(EPISODES / "episode_000.json")
    assert len(gt.steps) == len(truth["actions"]) and all(s.complete for s in gt.steps)
    assert gt.steps[0].pick == truth["actions"][0]["pick"]["pixel"] and gt.image_size == tracked.image_size
    for s in gt.steps:  # observations inside the true still intervals, around the action
        assert s.before_interval[0] <= s.observation_before < s.before_interval[1] <= s.grasp_frame
        assert s.release_frame <= s.after_interval[0] == s.observation_after
    assert Episode.from_dict(gt.to_dict()).to_dict() == gt.to_dict()


def test_variants_are_one_parameter_away(tmp_path):
    from handfold.training import TrainConfig

    base = TrainConfig(steps=100)
    assert ablations.variant_train_config(ablations.ABLATIONS["no_negatives"], base).negative_ratio == 0.0
    assert ablations.variant_train_config(ablations.ABLATIONS["no_augmentation"], base) == base
    assert ablations.variant_train_config(ablations.ABLATIONS["shipped"], base, steps=7).steps == 7
    files = ablations.variant_episodes(ablations.ABLATIONS["demonstrations_5"], EPISODES)
    assert [f.name for f in files] == [f"episode_{k:03d}.json" for k in (0, 1, 2, 3, 4, 10, 11, 12, 13, 14)]
    with pytest.raises(ValueError, match="needs 15 training"):
        ablations.variant_episodes(ablations.ABLATIONS["demonstrations_15"], EPISODES)
    with pytest.raises(ValueError, match="actions must be one of"):
        ablations.Variant("x", actions="guessed")
    variant = ablations.Variant("tiny", actions="ground_truth", demonstrations=1, validation=1, augment_factor=1)
    manifest = ablations.build_variant_dataset(variant, tmp_path / "tiny" / "dataset", EPISODES, RECORDINGS)
    assert [e["name"] for e in manifest["episodes"]] == ["episode_000", "episode_014"]
    assert manifest["config"]["augment"]["factor"] == 1
    assert manifest["counts"]["train"]["samples"] == manifest["counts"]["train"]["actions"] > 0


# ----------------------------------------------------------------- diagnostics
def test_phases_are_read_off_the_steps_of_a_demonstration():
    # episode of 5 steps with all kept, and one of 4 whose last step (fold2) was dropped
    assert action_phases([0, 3, 4, 0, 2], [5, 5, 5, 4, 4]) == ["smooth", "fold1", "fold2", "smooth", "fold1"]
    assert action_phases([], []) == []
    with pytest.raises(ValueError, match="outside"):
        action_phases([5], [5])
    with pytest.raises(ValueError, match="one episode length per action"):
        action_phases([0, 1], [3])


def test_place_given_pick_rows_and_their_summary(tmp_path):
    from handfold.dataset import AugmentConfig, DatasetConfig, build_dataset, load_dataset
    from handfold.evaluation import figures
    from handfold.models import load_checkpoint
    from handfold.policy import ExhaustiveSearch, PickToPlacePolicy

    files = sorted(EPISODES.glob("*.json"))[:3]
    build_dataset(files, tmp_path / "ds", DatasetConfig(validation=1, augment=AugmentConfig(factor=2)), progress=False)
    ckpt = _checkpoint(tmp_path, "picktoplace")
    with pytest.warns(UserWarning, match="content hash"):  # an untrained checkpoint knows no dataset
        rows = place_given_pick(ckpt, tmp_path / "ds", pickplace=_checkpoint(tmp_path, "pickplace"), progress=False)
    stored = load_dataset(tmp_path / "ds")
    assert len(rows) == stored.manifest["counts"]["train"]["actions"] + stored.manifest["counts"]["validation"]["actions"]
    policy = PickToPlacePolicy(load_checkpoint(ckpt, "picktoplace")[0], ExhaustiveSearch())
    lengths = {e["name"]: e["steps"] for e in stored.manifest["episodes"]}
    for r in rows:
        arrays = stored[r["split"]]
        i = r["sample"]
        np.testing.assert_array_equal(arrays["augmentation"][i][:6], [0, 0, 0, 1, 1, 0])  # the original sample
        place = policy.place_given(arrays["observation"][i].astype(np.float32), np.rint(arrays["pick"][i]),
                                   arrays["mask"][i]).place
        assert r["place_error_px"] == pytest.approx(float(np.linalg.norm(place - arrays["place"][i])))
        pick = np.rint(arrays["pick"][i])
        ratio = np.linalg.norm(place - pick) / np.linalg.norm(arrays["place"][i] - pick)
        assert r["length_ratio"] == pytest.approx(ratio)
        assert r["phase"] == {1: "fold2", 2: "fold1"}.get(lengths[r["episode"]] - r["step"], "smooth")
        own = policy.decide(arrays["observation"][i].astype(np.float32), arrays["mask"][i])
        assert r["choice_pick_error_px"] == pytest.approx(float(np.linalg.norm(own.pick - arrays["pick"][i])))
        assert r["choice_move_px"] == pytest.approx(float(np.linalg.norm(own.place - own.pick)))
        assert r["choice_other_kind"] == ((r["choice_move_px"] > FOLD_MOVE_PX) != (r["phase"] != "smooth"))
    assert {r["phase"] for r in rows} == {"smooth", "fold1", "fold2"}
    summary = place_rows(rows)
    assert sum(s["actions"] for s in summary) == len(rows)
    table = format_place_rows(summary)
    assert table.count("\n") == len(summary) + 1 and "Pick+Place" in table and "the other kind of move" in table
    with pytest.warns(UserWarning):
        assert len(place_given_pick(ckpt, tmp_path / "ds", limit=1, progress=False)) == 2
    fig = figures.plot_place_given_pick(ckpt, tmp_path / "ds", rows)
    assert len(fig.axes) == 2 * len({r["phase"] for r in rows if r["split"] == "validation"})
    plt.close(fig)
    with pytest.raises(CheckpointError):
        place_given_pick(_checkpoint(tmp_path, "pickplace"), tmp_path / "ds")
    with pytest.raises(ValueError, match="limit"):
        place_given_pick(ckpt, tmp_path / "ds", limit=0)


def test_move_agreement_tells_a_short_place_from_a_wrong_direction():
    from handfold.evaluation.diagnostics import move_agreement

    short = move_agreement([5.0, 0.0], [10.0, 0.0])
    assert short["length_ratio"] == pytest.approx(0.5) and short["direction_error_deg"] == pytest.approx(0.0)
    turned = move_agreement([0.0, -10.0], [10.0, 0.0])
    assert turned["length_ratio"] == pytest.approx(1.0) and turned["direction_error_deg"] == pytest.approx(90.0)
    assert move_agreement([-3.0, 0.0], [6.0, 0.0])["direction_error_deg"] == pytest.approx(180.0)
    assert np.isnan(move_agreement([0.0, 0.0], [6.0, 0.0])["direction_error_deg"])


def test_place_rows_take_medians_per_split_and_phase():
    rows = [{"split": "train", "phase": p, "move_px": m, "place_error_px": e, "within": e <= 3, "pick_score": 0.5,
             "share_above": s, "choice_pick_error_px": c, "choice_other_kind": o}
            for p, m, e, s, c, o in (("smooth", 4, 1, 0.0, 0.0, False), ("smooth", 8, 9, 0.5, 30.0, True),
                                     ("smooth", 6, 2, 0.1, 5.0, True), ("fold2", 40, 2, 0.0, 1.0, False))]
    summary = place_rows(rows)
    assert [(s["phase"], s["actions"]) for s in summary] == [("smooth", 3), ("fold2", 1)]
    assert summary[0]["place_error_px"] == 2 and summary[0]["within"] == pytest.approx(2 / 3)
    assert summary[0]["move_px"] == 6 and summary[0]["share_above"] == pytest.approx(0.1)
    assert summary[0]["choice_pick_error_px"] == 5 and summary[0]["choice_other_kind"] == pytest.approx(2 / 3)
    assert summary[1]["choice_other_kind"] == 0
    assert "| 5.0 | 0.67 |" in format_place_rows(summary)


def test_human_is_the_seeing_demonstrator_and_the_oracle_the_privileged_planner():
    from handfold.evaluation.methods import HumanActor, OracleActor
    from handfold.world import ScriptedDemonstrator, SeeingDemonstrator

    world = ClothWorld(seed=0)
    human, oracle = make_actor("human", world, 0, 4), make_actor("oracle", world, 0, 4)
    assert isinstance(human, HumanActor) and isinstance(human.demonstrator, SeeingDemonstrator)
    assert isinstance(oracle, OracleActor) and isinstance(oracle.demonstrator, ScriptedDemonstrator)
    assert "oracle" not in PAPER_METHODS and "human" in PAPER_METHODS
    for method in ("human", "oracle"):  # both fold a smooth start twice and stop
        record = run_episode(EpisodeSpec(method, "smooth", 0, 0, steps=4))
        assert [s.action["phase"] for s in record.steps[1:]] == ["fold1", "fold2"]
        assert record.stopped == "the method finished after 2 actions"
        assert record.success and record.iou >= 0.8


# ------------------------------------------------------- what a method may see
class CameraOnlyWorld:
    """A ClothWorld as a camera-based method may use it: rendered frames (kept in `frames`), the
    camera model, the configuration (table and cloth sizes) and pick-and-place (kept in `executed`).
    Reading anything else (the particles, the simulator, the privileged metrics) fails the test."""

    ALLOWED = ("camera", "config")

    def __init__(self, world: ClothWorld) -> None:
        self._world = world
        self.frames = []
        self.executed = []

    def render(self, noise: bool = True):
        frame = self._world.render(noise)
        self.frames.append(frame)
        return frame

    def pick_and_place(self, pick_xy, place_xy, grasp_width, *args, **kwargs):
        self.executed.append((np.asarray(pick_xy).tolist(), np.asarray(place_xy).tolist(), float(grasp_width)))
        return self._world.pick_and_place(pick_xy, place_xy, grasp_width, *args, **kwargs)

    def __getattr__(self, name):
        if name in self.ALLOWED:
            return getattr(self._world, name)
        raise AssertionError(f"a camera-based method read world.{name}")


@pytest.mark.parametrize("method", ["picktoplace", "pickplace", "human_pick", "human_pick_smooth", "human_fold",
                                    "human_smooth", "random", "human"])
def test_camera_based_methods_never_read_the_worlds_state(tmp_path, method):
    """The learned methods (and Random and Human) decide from a rendered frame and the camera only:
    made and run on a world that refuses every other read, they look, act, and execute what they
    report."""
    from handfold.evaluation.methods import LEARNED_METHODS

    world = ClothWorld(seed=0)
    world.set_state(initial_state(world, "smooth", 0, 0))
    seen = CameraOnlyWorld(world)
    checkpoint = _checkpoint(tmp_path, LEARNED_METHODS[method]) if method in LEARNED_METHODS else None
    record = make_actor(method, seen, 0, 2, checkpoint).act(seen)
    assert len(seen.frames) >= 1
    assert seen.executed == [(record["pick_xy"], record["place_xy"], record["grasp_width"])]


def test_the_guard_stops_a_method_that_reads_the_particles():
    """The privileged planner reads the cloth's particles: the guard above must refuse it."""
    world = ClothWorld(seed=0)
    with pytest.raises(AssertionError, match="read world"):
        make_actor("oracle", CameraOnlyWorld(world), 0, 2).act(CameraOnlyWorld(world))


def test_training_and_evaluation_seeds_are_disjoint(monkeypatch, world_factory):
    """No evaluation start (any configuration and run of the full task, any held-out run) is
    crumpled from the seed of a demonstration the shipped networks were trained on."""
    import handfold.evaluation.protocol as protocol
    import handfold.world.initial as initial

    trained = set()
    for path in sorted(EPISODES.glob("*.json")):  # the episodes the shipped checkpoints were built from
        recording = EPISODES.parent.parent / json.loads(path.read_text())["recording"]
        trained.add(json.loads((recording / "recording.json").read_text())["source"]["seed"])
    assert len(trained) == 15
    assert trained == {e["seed"] for e in json.loads((RECORDINGS / "index.json").read_text())["episodes"]}

    used = []
    world = world_factory(0)

    def seen_crumple(world, seed, recrumple=None):
        used.append(int(seed))
        return world.sim.flat_state()

    monkeypatch.setattr(initial, "crumpled", seen_crumple)
    monkeypatch.setattr(protocol, "crumpled", seen_crumple)
    for configuration in range(3):
        for run in range(10):
            initial_state(world, "full", configuration, run)
    for run in range(100):
        initial_state(world, "heldout", 0, run)
    assert len(used) == 3 * 10 + 100 and len(set(used)) == 3 + 100  # every start went through a crumple
    assert trained.isdisjoint(used), sorted(trained & set(used))
