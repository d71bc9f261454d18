"""Correction recordings: the demonstrator's moves, by hand, on the cloths a student leaves."""

import json
import subprocess
import sys

import numpy as np
import pytest

from handfold.dataset.build import label_episode
from handfold.io import shipped_data
from handfold.recording import load_ground_truth, open_recording
from handfold.synthetic.corrections import CorrectionSpec, record_corrections
from handfold.tracking import track_recording
from handfold.world import ClothWorld, SeeingDemonstrator, View, crumpled

STUDENT = shipped_data() / "checkpoints" / "picktoplace.pt"


@pytest.fixture(scope="module")
def corrected(tmp_path_factory):
    """Three turns of the shipped student from crumpled seed 7, every demonstrated pull undone and the
    student's move made instead (keep_demonstrated 0), then tracked."""
    folder = tmp_path_factory.mktemp("corr") / "correction_000"
    summary = record_corrections(CorrectionSpec(seed=7, checkpoint=str(STUDENT), visits=3, keep_demonstrated=0.0),
                                 folder)
    episode, _ = track_recording(folder)
    episode_file = episode.save(folder.parent / "correction_000.json")
    return folder, summary, episode, episode_file


@pytest.mark.slow
def test_the_student_moves_the_cloth_with_no_hand_in_view(corrected):
    folder, summary, _, _ = corrected
    gt = load_ground_truth(folder)
    assert summary["actions"] == len(gt["actions"]) == 3 and len(gt["robot_moves"]) == 3
    assert not any(a["stands"] for a in gt["actions"])
    for move in gt["robot_moves"]:
        jump = move["frame"]
        # the cloth changes between two hand-free frames: the frame before is still, the jump is not
        assert gt["hand_visibility"][jump - 3:jump + 3] == "000000"
        assert gt["still_frames"][jump - 1] == "1" and gt["still_frames"][jump] == "0"


@pytest.mark.slow
def test_each_demonstration_starts_from_the_cloth_the_student_left(corrected):
    """After a turn the person's next move is shown on the student's cloth, not on its own result."""
    folder, _, _, _ = corrected
    gt = load_ground_truth(folder)
    rec = open_recording(folder)
    for k, move in enumerate(gt["robot_moves"][:-1]):
        shown, following = gt["actions"][k], gt["actions"][k + 1]
        assert following["observation_before"][0] >= move["frame"] > shown["observation_after"][0]
        after_person = rec.depth(rec.depth_index_near(shown["observation_after"][1] - 1,
                                                      within=tuple(shown["observation_after"])))
        before_next = rec.depth(rec.depth_index_near(following["observation_before"][1] - 1,
                                                     within=tuple(following["observation_before"])))
        changed = np.abs(after_person.astype(np.float64) - before_next.astype(np.float64))  # metres
        assert np.mean(changed > 0.003) > 0.01  # the person's result was put back and the student's move made


@pytest.mark.slow
def test_the_students_moves_are_made_on_its_own_cloth(corrected):
    """With no demonstrated pull standing, the cloth is the student's moves alone: replaying them on
    the crumpled start gives each move's recorded cloth (a person's move left in place would not)."""
    from handfold.synthetic import RECORDING_CAMERA
    from handfold.world.config import WorldConfig

    folder, _, _, _ = corrected
    gt = load_ground_truth(folder)
    world = ClothWorld(WorldConfig(camera=RECORDING_CAMERA), seed=7)
    world.set_state(crumpled(world, 7))
    for move in gt["robot_moves"]:
        world.pick_and_place(np.array(move["pick_xy"]), np.array(move["place_xy"]), move["grasp_width"])
        assert world.measure().to_dict() == pytest.approx(move["metrics_after"], abs=1e-9)


@pytest.mark.slow
def test_a_correction_recording_tracks_and_labels_like_a_demonstration(corrected):
    """Every tracked step is one of the person's moves (never the student's, which no hand made);
    each step with a view before has it from after the student's last move, on the cloth the hand
    picked (a view from before the student's move is refused, `tracking.scene_cuts`); MediaPipe may
    miss a grasp (here at most one of three)."""
    folder, _, episode, episode_file = corrected
    gt = load_ground_truth(folder)
    matched = []
    for step in episode.steps:
        near = [k for k, truth in enumerate(gt["actions"])
                if np.linalg.norm(np.asarray(step.pick) - truth["pick"]["pixel"]) < 10
                and np.linalg.norm(np.asarray(step.place) - truth["place"]["pixel"]) < 10]
        assert len(near) == 1
        truth = gt["actions"][near[0]]
        matched.append(near[0])
        if step.observation_before is None:
            continue
        assert gt["still_frames"][step.observation_before] == "1"
        earlier = [m["frame"] for m in gt["robot_moves"] if m["visit"] < truth["visit"]]
        assert max(earlier, default=-1) < step.observation_before < truth["pinch_close_frame"]
        # and the view after is the person's result, before the student's move undoes it
        undone = [m["frame"] for m in gt["robot_moves"] if m["visit"] == truth["visit"]]
        if step.after_interval is not None and undone:
            assert step.after_interval[1] <= undone[0]
    assert matched == sorted(set(matched)) and len(matched) >= len(gt["actions"]) - 1
    for move in gt["robot_moves"]:  # no tracked grasp spans a student's move
        assert not any(s.grasp_frame <= move["frame"] <= s.release_frame for s in episode.steps)
    complete = [s for s in episode.steps if s.complete]
    labels = label_episode(episode_file)
    assert len(complete) >= 2 and len(labels.actions) == len(complete)
    assert [d["kind"] for d in labels.dropped] == ["no_observation"] * (len(episode.steps) - len(complete))


def test_taking_over_a_students_fold_forgets_the_crease():
    world = ClothWorld(seed=3)
    world.set_state(crumpled(world, 3))
    person = SeeingDemonstrator.for_world(world, seed=3)
    person.folding.crease = np.zeros((2, 2))
    person.take_over_second_fold()
    action = person.decide(View.of(world.render(noise=False)))
    assert action.phase == "fold2" and person.folding.crease is None


def test_correction_specs_and_the_command_refuse_bad_input(tmp_path):
    with pytest.raises(ValueError, match="keep_demonstrated"):
        CorrectionSpec(seed=0, checkpoint=str(STUDENT), keep_demonstrated=1.5)
    with pytest.raises(ValueError, match="handover_range"):
        CorrectionSpec(seed=0, checkpoint=str(STUDENT), handover_range=(0.7, 0.4))
    out = tmp_path / "corrections"
    done = subprocess.run([sys.executable, "-m", "handfold", "record-corrections", "--checkpoint",
                           str(shipped_data() / "checkpoints" / "pickplace.pt"), "--out", str(out), "--episodes", "1"],
                          capture_output=True, text=True)
    assert done.returncode == 2 and "not 'picktoplace'" in done.stderr and not out.exists()


@pytest.mark.slow
def test_the_index_marks_every_correction_for_training(tmp_path):
    from handfold.synthetic.corrections import record_correction_set

    summary = record_correction_set(tmp_path / "set", STUDENT, 1, seed=7, visits=1, keep_demonstrated=1.0,
                                    progress=False)
    index = json.loads((tmp_path / "set" / "index.json").read_text())
    assert [e["split"] for e in index["episodes"]] == ["train"] and index["kind"] == "corrections"
    gt = load_ground_truth(tmp_path / "set" / "correction_7")
    assert summary["summaries"][0]["actions"] == len(gt["actions"]) >= 1
    # a second run finds the recording complete for this student and keeps it
    again = record_correction_set(tmp_path / "set", STUDENT, 1, seed=7, visits=1, keep_demonstrated=1.0,
                                  progress=False)
    assert again["recorded"] == 0 and again["summaries"][0]["skipped"]
