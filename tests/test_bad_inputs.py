"""Bad input, as a hostile but fair user gives it: every case ends in a clear error that names the
option or the file and field, before any work, and destroys nothing.

The table below is what has been tried; each row runs the real command line (`handfold.cli.main`).
"""

import hashlib
import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from handfold.cli import main

ROOT = Path(__file__).resolve().parents[1]
RECORDING = ROOT / "data" / "recordings" / "episode_000"
EPISODES = ROOT / "data" / "episodes"


def _digest(path: Path) -> str:
    if path.is_dir():
        return hashlib.sha256(b"".join(_digest(p).encode() + p.name.encode() for p in sorted(path.iterdir()))).hexdigest()
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    from handfold.dataset import AugmentConfig, DatasetConfig, build_dataset

    out = tmp_path_factory.mktemp("bad") / "dataset"
    build_dataset([EPISODES / "episode_000.json", EPISODES / "episode_001.json"], out,
                  DatasetConfig(validation=1, augment=replace(AugmentConfig(), factor=2)))
    return out


def _refused(argv, capsys, *needles) -> str:
    """Run the command line; it must refuse (exit status 2) without a traceback, naming `needles`."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as stop:  # argparse refuses an option by exiting 2
        rc = stop.code
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


# ------------------------------------------------------------------ options: type, finiteness, range
OPTIONS = [
    (["track", RECORDING, "--grasp", "nan"], "--grasp"),
    (["track", RECORDING, "--release", "-0.5"], "--release"),
    (["track", RECORDING, "--max-frames", "0"], "--max-frames"),
    (["track", RECORDING, "--max-frames", "ten"], "--max-frames"),
    (["train", "--data", "d", "--out", "x.pt", "--steps", "0"], "--steps"),
    (["train", "--data", "d", "--out", "x.pt", "--lr", "inf"], "--lr"),
    (["train", "--data", "d", "--out", "x.pt", "--lr", "0"], "--lr"),
    (["train", "--data", "d", "--out", "x.pt", "--negatives", "1.5"], "--negatives"),
    (["train", "--data", "d", "--out", "x.pt", "--width", "2.5"], "--width"),
    (["train", "--data", "d", "--out", "x.pt", "--batch-size", "-4"], "--batch-size"),
    (["train", "--data", "d", "--out", "x.pt", "--seed", "-1"], "--seed"),
    (["train", "--data", "d", "--out", "x.pt", "--average", "-0.5"], "--average"),
    (["train", "--data", "d", "--out", "x.pt", "--lr-schedule", "step"], "--lr-schedule"),
    (["evaluate", "--method", "random", "--runs", "-3"], "--runs"),
    (["evaluate", "--method", "random", "--configurations", "7"], "--configurations"),
    (["evaluate", "--method", "random", "--workers", "0"], "--workers"),
    (["evaluate", "--method", "random", "--steps", "nan"], "--steps"),
    (["evaluate", "--method", "random", "--first-run", "-1"], "--first-run"),
    (["evaluate", "--method", "random", "--first-run", "2.5"], "--first-run"),
    (["demonstrate", "--seed", "-1"], "--seed"),
    (["demonstrate", "--max-actions", "0"], "--max-actions"),
    (["demonstrate", "--seed", "9" * 400], "--seed"),
    (["synthesize", "--episodes", "0"], "--episodes"),
    (["synthesize", "--workers", "-2"], "--workers"),
    (["record-corrections", "--checkpoint", "c.pt", "--out", "o", "--keep", "1.5"], "--keep"),
    (["record-corrections", "--checkpoint", "c.pt", "--out", "o", "--visits", "0"], "--visits"),
    (["build-dataset", "e.json", "--out", "o", "--augment", "0"], "--augment"),
    (["build-dataset", "e.json", "--out", "o", "--max-snap", "nan"], "--max-snap"),
    (["build-dataset", "e.json", "--out", "o", "--min-move", "-1"], "--min-move"),
    (["calibrate", "--out", "c.json", "--grid", "1"], "--grid"),
    (["calibrate", "--out", "c.json", "--noise", "-1"], "--noise"),
    (["plan", "--pick", "nan", "1", "--place", "1", "1"], "--pick"),
    (["plan", "--pick", "1", "1", "--place", "inf", "1"], "--place"),
    (["ablate", "shipped", "--runs", "0"], "--runs"),
    (["course", "--cell-timeout", "-5"], "--cell-timeout"),
]


@pytest.mark.parametrize("argv, option", OPTIONS,
                         ids=lambda v: " ".join(str(a)[:24] for a in v) if isinstance(v, list) else v)
def test_a_bad_number_option_is_refused_naming_it(argv, option, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written, but if it were, not into the repository
    _refused(argv, capsys, option)
    assert not any(tmp_path.iterdir()), "a refused command wrote something"


# ------------------------------------------------------------------ fields read from files
def _recording_with(tmp_path: Path, file: str, edit) -> Path:
    """A copy of a shipped recording whose `file` (JSON) went through `edit(dict) -> object`."""
    copy = tmp_path / "rec"
    shutil.copytree(RECORDING, copy)
    path = copy / file
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))
    return copy


CAMERA_EDITS = [
    ("fx null", lambda d: {**d, "fx": None}, "fx"),
    ("fx a string", lambda d: {**d, "fx": "600"}, "fx"),
    ("fx negative", lambda d: {**d, "fx": -600.0}, "fx"),
    ("width 2.5", lambda d: {**d, "width": 2.5}, "width"),
    ("width true", lambda d: {**d, "width": True}, "width"),
    ("fx of 400 digits", lambda d: {**d, "fx": 10 ** 400}, "fx"),
    ("depth_scale zero", lambda d: {**d, "depth_scale": 0}, "depth_scale"),
    ("workspace_crop of two", lambda d: {**d, "workspace_crop": [1, 2]}, "workspace_crop"),
    ("workspace_crop past the image", lambda d: {**d, "workspace_crop": [600, 0, 343]}, "workspace_crop"),
    ("ir_threshold 300", lambda d: {**d, "ir_threshold": 300}, "ir_threshold"),
    ("a list", lambda d: [d], "JSON object"),
]


@pytest.mark.parametrize("name, edit, fieldname", CAMERA_EDITS, ids=[c[0] for c in CAMERA_EDITS])
def test_a_bad_camera_json_is_refused_naming_the_file_and_field(name, edit, fieldname, tmp_path, capsys):
    copy = _recording_with(tmp_path, "camera.json", edit)
    _refused(["track", copy], capsys, "camera.json", fieldname)
    assert not (copy / "episode.json").exists()


RECORDING_EDITS = [
    ("frames a string", lambda d: {**d, "frames": "many"}, "frames"),
    ("frames zero", lambda d: {**d, "frames": 0}, "frames"),
    ("fps negative", lambda d: {**d, "fps": -30}, "fps"),
    ("a number", lambda d: 7, "JSON object"),
]


@pytest.mark.parametrize("name, edit, fieldname", RECORDING_EDITS, ids=[c[0] for c in RECORDING_EDITS])
def test_a_bad_recording_json_is_refused_naming_the_file_and_field(name, edit, fieldname, tmp_path, capsys):
    copy = _recording_with(tmp_path, "recording.json", edit)
    _refused(["track", copy], capsys, "recording.json", fieldname)


def test_a_timestamp_that_is_not_a_number_is_refused_naming_the_line(tmp_path, capsys):
    copy = tmp_path / "rec"
    shutil.copytree(RECORDING, copy)
    lines = (copy / "timestamps.csv").read_text().splitlines()
    lines[5] = lines[5].split(",")[0] + ",nan"
    (copy / "timestamps.csv").write_text("\n".join(lines) + "\n")
    episode = tmp_path / "episode_000.json"
    data = json.loads((EPISODES / "episode_000.json").read_text())
    episode.write_text(json.dumps({**data, "recording": str(copy)}))
    _refused(["build-dataset", episode, "--out", tmp_path / "ds"], capsys, "timestamps.csv", "line 6")


def _step_edit(key, value):
    def edit(d):
        d = dict(d)
        d["steps"] = [dict(d["steps"][0], **{key: value})] + d["steps"][1:]
        return d
    return edit


EPISODE_EDITS = [
    ("pick a string", _step_edit("pick", "here"), "steps[0]: pick"),
    ("pick of three", _step_edit("pick", [1.0, 2.0, 3.0]), "steps[0]: pick"),
    ("pick NaN", _step_edit("pick", [float("nan"), 2.0]), "steps[0]: pick"),
    ("frame negative", _step_edit("grasp_frame", -4), "grasp_frame"),
    ("frame 2.5", _step_edit("pick_frame", 2.5), "pick_frame"),
    ("confidence 3", _step_edit("confidence", 3), "confidence"),
    ("place_unseen negative", _step_edit("place_unseen", -1), "place_unseen"),
    ("place_unseen missing", lambda d: {**d, "steps": [{k: v for k, v in s.items() if k != "place_unseen"}
                                                       for s in d["steps"]]}, "place_unseen"),
    ("a newer version", lambda d: {**d, "version": 99}, "version 99"),
    ("interval backwards", _step_edit("before_interval", [9, 2]), "before_interval"),
    ("an unknown step field", _step_edit("colour", "red"), "colour"),
    ("steps not a list", lambda d: {**d, "steps": {"0": 1}}, "steps"),
    ("image_size of one", lambda d: {**d, "image_size": [480]}, "image_size"),
    ("a list", lambda d: [d], "JSON object"),
]


@pytest.mark.parametrize("name, edit, needle", EPISODE_EDITS, ids=[c[0] for c in EPISODE_EDITS])
def test_a_bad_episode_file_is_refused_naming_the_field(name, edit, needle, tmp_path, capsys):
    episode = tmp_path / "episode_000.json"
    episode.write_text(json.dumps(edit(json.loads((EPISODES / "episode_000.json").read_text()))))
    _refused(["build-dataset", episode, "--out", tmp_path / "ds"], capsys, "episode_000.json", needle)
    assert not (tmp_path / "ds").exists()


def test_a_truncated_episode_file_is_refused(tmp_path, capsys):
    episode = tmp_path / "episode_000.json"
    episode.write_text((EPISODES / "episode_000.json").read_text()[:300])
    _refused(["build-dataset", episode, "--out", tmp_path / "ds"], capsys, "not valid JSON")


MANIFEST_EDITS = [
    ("files missing", lambda d: {k: v for k, v in d.items() if k != "files"}, "files"),
    ("counts a list", lambda d: {**d, "counts": [1, 2]}, "counts"),
    ("samples a string", lambda d: {**d, "counts": {**d["counts"], "train": {"samples": "many"}}}, "samples"),
    ("observation_size 32", lambda d: {**d, "observation_size": 32}, "observation_size"),
    ("a list", lambda d: [d], "JSON object"),
]


@pytest.mark.parametrize("name, edit, needle", MANIFEST_EDITS, ids=[c[0] for c in MANIFEST_EDITS])
def test_a_bad_dataset_manifest_is_refused_naming_the_field(name, edit, needle, tiny_dataset, tmp_path, capsys):
    copy = tmp_path / "dataset"
    shutil.copytree(tiny_dataset, copy)
    manifest = copy / "manifest.json"
    manifest.write_text(json.dumps(edit(json.loads(manifest.read_text()))))
    _refused(["train", "--data", copy, "--out", tmp_path / "m.pt", "--steps", "1"], capsys, "manifest.json", needle)
    assert not (tmp_path / "m.pt").exists()


def test_train_refuses_a_device_torch_does_not_know(tiny_dataset, tmp_path, capsys):
    _refused(["train", "--data", tiny_dataset, "--out", tmp_path / "m.pt", "--device", "banana"], capsys, "banana")
    assert not any(tmp_path.iterdir())


def test_train_refuses_a_weight_average_that_never_forgets(tiny_dataset, tmp_path, capsys):
    _refused(["train", "--data", tiny_dataset, "--out", tmp_path / "m.pt", "--average", "1"], capsys, "average")
    assert not (tmp_path / "m.pt").exists()


def test_a_training_log_with_a_bad_line_names_it_and_a_torn_last_line_is_left_out(tmp_path):
    from handfold.training import read_training_log

    log = tmp_path / "run.log.jsonl"
    log.write_text('{"step": 10, "loss": 0.5}\n{"step": "twenty", "loss": 0.4}\n{"step": 30, "loss": 0.3}\n')
    with pytest.raises(ValueError, match="line 2.*step"):
        read_training_log(log)
    log.write_text('{"step": 10, "loss": 0.5}\n{"step": 20, "loss": "low"}\n')
    with pytest.raises(ValueError, match="line 2.*loss"):
        read_training_log(log)
    log.write_text('{"step": 10, "loss": 0.5}\n{"step": 20, "loss": NaN}\n{"step": 30, "lo')
    with pytest.warns(UserWarning, match="incomplete"):
        records = read_training_log(log)
    assert [r["step"] for r in records] == [10, 20]  # a diverged (NaN) loss is kept: it is what happened


CALIBRATION_EDITS = [
    ("a list", lambda d: [d], "JSON object"),
    ("matrix with null", lambda d: {**d, "matrix": [[None, 0, 0], [0, 1, 0]]}, "matrix"),
    ("matrix 3x3", lambda d: {**d, "matrix": d["matrix"] + [[0, 0, 1]]}, "matrix"),
    ("table_z NaN", lambda d: {**d, "table_z": float("nan")}, "table_z"),
    ("table_z a string", lambda d: {**d, "table_z": "low"}, "table_z"),
    ("pixels ragged", lambda d: {**d, "pixels": [[1, 2], [3]]}, "pixels"),
    ("robot_points of pairs", lambda d: {**d, "robot_points": [p[:2] for p in d["robot_points"]]}, "robot_points"),
]


@pytest.fixture(scope="module")
def calibration_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cal") / "calibration.json"
    assert main(["calibrate", "--out", str(path)]) == 0
    return path


@pytest.mark.parametrize("name, edit, needle", CALIBRATION_EDITS, ids=[c[0] for c in CALIBRATION_EDITS])
def test_a_bad_calibration_file_is_refused_naming_the_field(name, edit, needle, calibration_file, tmp_path, capsys):
    bad = tmp_path / "calibration.json"
    bad.write_text(json.dumps(edit(json.loads(calibration_file.read_text()))))
    capsys.readouterr()
    _refused(["plan", "--pick", "300", "240", "--place", "320", "240", "--dry-run", "--calibration", bad], capsys,
             needle)


# ------------------------------------------------------------------ nothing destroyed
def test_build_dataset_overwrite_refuses_a_folder_that_merely_holds_a_manifest_json(tmp_path, capsys):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "manifest.json").write_text('{"shopping": ["milk"]}')
    (notes / "thesis.tex").write_text("chapter one")
    before = _digest(notes)
    _refused(["build-dataset", EPISODES / "episode_000.json", EPISODES / "episode_001.json", "--out", notes,
              "--validation", "1", "--augment", "2", "--overwrite"], capsys, "not a handfold dataset")
    assert _digest(notes) == before


def test_build_dataset_overwrite_refuses_a_dataset_folder_holding_other_files(tiny_dataset, tmp_path, capsys):
    copy = tmp_path / "dataset"
    shutil.copytree(tiny_dataset, copy)
    (copy / "my_notes.txt").write_text("keep me")
    before = _digest(copy)
    _refused(["build-dataset", EPISODES / "episode_000.json", EPISODES / "episode_001.json", "--out", copy,
              "--validation", "1", "--augment", "2", "--overwrite"], capsys, "my_notes.txt")
    assert _digest(copy) == before


def test_build_dataset_refuses_to_write_over_its_own_episodes(tmp_path, capsys):
    folder = tmp_path / "episodes"
    folder.mkdir()
    for name in ("episode_000.json", "episode_001.json"):
        shutil.copy(EPISODES / name, folder / name)
    before = _digest(folder)
    # the episodes name their recordings relative to the repository: run where those resolve
    _refused(["build-dataset", folder / "episode_000.json", folder / "episode_001.json", "--out", folder,
              "--overwrite"], capsys, "inside the output folder")
    assert _digest(folder) == before


def test_train_refuses_an_out_whose_summary_would_replace_the_checkpoint(tiny_dataset, tmp_path, capsys):
    model = tmp_path / "model.json"
    model.write_text("a model I made earlier")
    _refused(["train", "--data", tiny_dataset, "--out", model, "--steps", "1"], capsys, "model.json")
    assert model.read_text() == "a model I made earlier"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.json"]


def test_train_refuses_an_out_whose_summary_would_replace_the_dataset_manifest(tiny_dataset, tmp_path, capsys):
    copy = tmp_path / "dataset"
    shutil.copytree(tiny_dataset, copy)
    before = _digest(copy)
    _refused(["train", "--data", copy, "--out", copy / "manifest.pt", "--steps", "1"], capsys, "input", "manifest.json")
    assert _digest(copy) == before


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "clip.mp4"
    shutil.copy(RECORDING / "rgb.mp4", path)
    return path


def test_track_refuses_to_write_its_episode_over_its_input_video(video, capsys):
    before = _digest(video)
    _refused(["track", video, "--out", video], capsys, "input")
    assert _digest(video) == before


@pytest.mark.parametrize("name", ["camera.json", "rgb.mp4", "depth.npz", "ground_truth.json"])
def test_track_refuses_to_write_over_a_file_of_the_recording(name, tmp_path, capsys):
    copy = tmp_path / "rec"
    shutil.copytree(RECORDING, copy)
    before = _digest(copy)
    _refused(["track", copy, "--out", copy / name], capsys, "input")
    assert _digest(copy) == before


def test_track_refuses_to_overwrite_a_file_that_is_not_an_episode(video, tmp_path, capsys):
    notes = tmp_path / "notes.json"
    notes.write_text('{"todo": "everything"}')
    _refused(["track", video, "--out", notes], capsys, "not a handfold episode")
    assert notes.read_text() == '{"todo": "everything"}'


def test_evaluate_refuses_to_write_its_json_over_the_checkpoint(tmp_path, capsys):
    checkpoint = tmp_path / "mine.pt"
    shutil.copy(ROOT / "data" / "checkpoints" / "picktoplace.pt", checkpoint)
    before = _digest(checkpoint)
    _refused(["evaluate", "--method", "picktoplace", "--checkpoint", checkpoint, "--json", checkpoint], capsys, "input")
    _refused(["evaluate", "--method", "random", "--json", ROOT / "data" / "checkpoints" / "pickplace.pt"], capsys,
             "input")
    assert _digest(checkpoint) == before


def test_calibrate_refuses_to_overwrite_a_file_that_is_not_a_calibration(tmp_path, capsys):
    notes = tmp_path / "notes.json"
    notes.write_text('{"todo": "everything"}')
    _refused(["calibrate", "--out", notes], capsys, "not a handfold calibration")
    assert notes.read_text() == '{"todo": "everything"}'


# ------------------------------------------------------------------ outputs checked before the work
@pytest.mark.parametrize("argv", [
    ["evaluate", "--method", "random", "--task", "smooth", "--runs", "1", "--steps", "1", "--json", "{folder}"],
    ["demonstrate", "--max-actions", "1", "--json", "{folder}"],
    ["calibrate", "--out", "{folder}"],
    ["track", RECORDING, "--max-frames", "10", "--out", "{folder}"],
    ["evaluate", "--method", "random", "--task", "smooth", "--runs", "1", "--steps", "1", "--json", "{file}/x.json"],
    ["ablate", "shipped", "--out", "{file}/ablations"],
], ids=["evaluate onto a folder", "demonstrate onto a folder", "calibrate onto a folder", "track onto a folder",
        "evaluate under a file", "ablate under a file"])
def test_an_output_that_cannot_be_written_is_refused_before_the_work(argv, tmp_path, capsys, monkeypatch):
    import handfold.evaluation
    import handfold.tracking
    import handfold.world

    def no_work(*args, **kwargs):
        raise AssertionError("the work started before the output was checked")

    monkeypatch.setattr(handfold.evaluation, "evaluate", no_work)
    monkeypatch.setattr(handfold.tracking, "track_recording", no_work)
    monkeypatch.setattr(handfold.world, "ClothWorld", no_work)
    (tmp_path / "a_folder").mkdir()
    (tmp_path / "a_file").write_text("x")
    argv = [str(a).format(folder=tmp_path / "a_folder", file=tmp_path / "a_file") for a in argv]
    _refused(argv, capsys, str(tmp_path))


def test_outputs_into_a_missing_folder_are_made(tmp_path, capsys):
    deep = tmp_path / "not" / "yet"
    assert main(["calibrate", "--out", str(deep / "calibration.json")]) == 0
    assert main(["evaluate", "--method", "random", "--task", "smooth", "--runs", "1", "--steps", "1",
                 "--workers", "1", "--json", str(deep / "eval.json")]) == 0
    assert json.loads((deep / "eval.json").read_text())["method"] == "random"
    assert main(["demonstrate", "--max-actions", "1", "--json", str(deep / "demo" / "demo.json")]) == 0
    assert json.loads((deep / "demo" / "demo.json").read_text())["actions"] == 1
    assert main(["track", str(RECORDING), "--max-frames", "170", "--out", str(deep / "ep" / "episode.json")]) == 0
    assert json.loads((deep / "ep" / "episode.json").read_text())["format"] == "handfold-episode"


def test_a_failure_while_saving_keeps_the_result(tmp_path, capsys, monkeypatch):
    import tempfile

    import handfold.evaluation

    def disk_full(path, evaluation):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(handfold.evaluation, "save_evaluation", disk_full)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    rc = main(["evaluate", "--method", "random", "--task", "smooth", "--runs", "1", "--steps", "1", "--workers", "1",
               "--json", str(tmp_path / "eval.json")])
    err = capsys.readouterr().err
    assert rc == 1 and "No space left" in err
    kept = list(tmp_path.glob("handfold-evaluate-*.json"))
    assert len(kept) == 1 and kept[0].name in err
    record = json.loads(kept[0].read_text())
    assert record["method"] == "random" and record["episodes"] == 1 and len(record["records"]) == 1


# ------------------------------------------------------------------ a video cut short
@pytest.fixture(scope="module")
def cut_video(tmp_path_factory):
    """The shipped colour video with its index at the front (as phones and cameras write it), cut in half."""
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    folder = tmp_path_factory.mktemp("cut")
    fast = folder / "whole.mp4"
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-i", str(RECORDING / "rgb.mp4"),
                    "-c", "copy", "-movflags", "+faststart", str(fast)], check=True)
    cut = folder / "cut.mp4"
    data = fast.read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    return cut


def test_a_video_cut_short_is_refused_unless_asked_for(cut_video, tmp_path, capsys, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    out = tmp_path / "episode.json"
    err = _refused(["track", cut_video, "--out", out], capsys, "cut short", "--allow-truncated", "kept in")
    assert not out.exists()
    kept = list(tmp_path.glob("handfold-track-*.json"))
    assert len(kept) == 1 and kept[0].name in err  # the tracking done is not lost
    assert json.loads(kept[0].read_text())["format"] == "handfold-episode"
    assert main(["track", str(cut_video), "--out", str(out), "--allow-truncated"]) == 0
    episode = json.loads(out.read_text())
    declared = json.loads((RECORDING / "recording.json").read_text())["frames"]
    assert episode["n_frames"] < declared * 0.6
    assert any(f"of the {declared} frames" in w for w in episode["warnings"])


# ------------------------------------------------------------------ the set-up's interpreter
def _fake_python(folder: Path, version: str) -> Path:
    """A stand-in interpreter that reports `version` ("cpython 3.13") and can do nothing else."""
    path = folder / f"python-{version.replace(' ', '-')}"
    path.write_text(f"#!/bin/sh\necho '{version}'\n")
    path.chmod(0o755)
    return path


def _setup(env: dict, tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(ROOT / "tools" / "setup_venv.sh")], capture_output=True, text=True,
                          env={"PATH": "/usr/bin:/bin", "VENV": str(tmp_path / "venv"), **env}, timeout=60)


def test_setup_refuses_an_unsupported_python_before_installing(tmp_path):
    result = _setup({"PYTHON": str(_fake_python(tmp_path, "cpython 3.13"))}, tmp_path)
    assert result.returncode == 1
    assert "3.13" in result.stderr and "CPython 3.11 or 3.12" in result.stderr
    assert not (tmp_path / "venv").exists()


def test_setup_refuses_linux_aarch64(tmp_path):
    bin_ = tmp_path / "bin"
    bin_.mkdir()
    (bin_ / "uname").write_text('#!/bin/sh\n[ "$1" = -s ] && echo Linux || echo aarch64\n')
    (bin_ / "uname").chmod(0o755)
    result = subprocess.run(["bash", str(ROOT / "tools" / "setup_venv.sh")], capture_output=True, text=True,
                            env={"PATH": f"{bin_}:/usr/bin:/bin", "VENV": str(tmp_path / "venv")}, timeout=60)
    assert result.returncode == 1 and "aarch64" in result.stderr and "mediapipe" in result.stderr


def test_setup_rebuilds_an_environment_made_by_another_python(tmp_path):
    old = tmp_path / "venv" / "bin"
    old.mkdir(parents=True)
    shutil.copy(_fake_python(tmp_path, "cpython 3.13"), old / "python")
    (tmp_path / "venv" / "marker").write_text("from the 3.13 attempt")
    result = _setup({"PYTHON": str(_fake_python(tmp_path, "cpython 3.12"))}, tmp_path)
    assert "made by cpython 3.13" in result.stdout and "rebuilding" in result.stdout
    assert not (tmp_path / "venv" / "marker").exists()


def test_setup_keeps_a_supported_environment_when_no_python_is_named(tmp_path):
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    shutil.copy(_fake_python(tmp_path, "cpython 3.11"), venv / "bin" / "python")
    # the stand-in answers every question with its version, so that is the stamp's hash as well
    (venv / ".handfold-installed").write_text("cpython 3.11 cpython 3.11\n")
    (venv / "marker").write_text("installed earlier")
    result = _setup({}, tmp_path)
    assert result.returncode == 0, result.stderr
    assert (venv / "marker").exists() and "rebuilding" not in result.stdout and "installing" not in result.stdout


def test_pyproject_says_which_pythons_the_pins_install_on():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["requires-python"] == ">=3.11,<3.13"
