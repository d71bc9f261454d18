"""Every course notebook runs headless with small parameters (papermill), as CI runs them."""

import json
import math
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("[0-9][0-9]_*.ipynb"))
#: Small values for CI, per notebook; the notebooks' own defaults give the full-quality run.
CI_PARAMETERS: dict[str, dict] = {
    "00_the_cloth_world.ipynb": {"seed": 3, "max_actions": 15},
    "01_hand_tracking.ipynb": {"max_frames": 240},
    "02_building_the_dataset.ipynb": {"max_episodes": 3, "validation": 1, "augment_factor": 2},
    "03_pick_conditioned_training.ipynb": {"max_episodes": 2, "validation": 1, "augment_factor": 2, "steps": 20,
                                           "width": 4, "depth": 2, "validate_every": 10, "validation_samples": 2},
    "04_baseline_comparison.ipynb": {"configurations": [0], "runs": 1, "smooth_runs": 1, "heldout_runs": 1, "steps": 3,
                                     "human_pick_runs": 1, "peak_score_runs": 1, "handover_runs": 1,
                                     "diagnostic_actions": 2},
    "05_robot_deployment.ipynb": {"steps": 2, "calibration_grid": 4, "compare_world": False},
}


def test_there_are_notebooks():
    assert NOTEBOOKS


def _cells(nb) -> list[tuple]:
    return [(c.cell_type, c.source, sorted(c.metadata.get("tags", []))) for c in nb.cells]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_each_notebook_is_the_same_as_its_text_source(path):
    """The jupytext py:percent file is the source; the .ipynb beside it must hold the same cells,
    without outputs. After editing either: `jupytext --sync notebooks/*.py`."""
    jupytext = pytest.importorskip("jupytext")
    nbformat = pytest.importorskip("nbformat")
    source = path.with_suffix(".py")
    assert source.is_file(), f"{path.name} has no paired {source.name}"
    text, notebook = jupytext.read(source), nbformat.read(path, as_version=4)
    assert _cells(text) == _cells(notebook), f"{path.name} and {source.name} differ: run jupytext --sync"
    assert notebook.metadata.get("jupytext", {}).get("formats") == "ipynb,py:percent"
    assert all(not c.get("outputs") and c.get("execution_count") is None
               for c in notebook.cells if c.cell_type == "code"), f"{path.name} keeps outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_has_a_parameters_cell(path):
    cells = json.loads(path.read_text())["cells"]
    assert any("parameters" in c.get("metadata", {}).get("tags", []) for c in cells)


@pytest.mark.notebooks
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_headless(path, tmp_path):
    papermill = pytest.importorskip("papermill")
    params = dict(CI_PARAMETERS.get(path.name, {}), output_dir=str(tmp_path))
    # a cell that never answers (seen twice: an idle kernel and a client still waiting, once in notebook
    # 01 with these parameters) fails after 15 minutes instead of holding CI for its whole limit
    papermill.execute_notebook(str(path), str(tmp_path / path.name), parameters=params,
                               kernel_name="python3", cwd=str(path.parent), progress_bar=False,
                               execution_timeout=900)
    name, check = OUTPUT_CHECKS[path.name]
    check(json.loads((tmp_path / name).read_text()), params, tmp_path)


# ------------------------------------------------- what each notebook's JSON promises
def _episode_metrics(doc: dict, steps: list[dict]) -> None:
    """An episode summary's ISC, best IoU and success are those of its per-step metrics."""
    from handfold.world import is_success

    assert doc["isc"] == max(s["coverage"] for s in steps)
    best = max(range(len(steps)), key=lambda k: (steps[k]["iou"], -k))
    assert doc["best_iou"] == steps[best]["iou"]
    assert doc["success"] == is_success(steps[best]["iou"], steps[best]["coverage"], steps[best]["folded"])


def _check_cloth_world(doc: dict, params: dict, out: Path) -> None:
    """00: the privileged demonstrator's episode and the seeing one's, from the crumpled `seed`."""
    assert doc["seed"] == params["seed"]
    assert 1 <= doc["actions"] <= params["max_actions"] and len(doc["episode_actions"]) == doc["actions"]
    assert len(doc["steps"]) == doc["actions"] + 1
    _episode_metrics(doc, doc["steps"])
    phases = [a["phase"] for a in doc["episode_actions"]]
    assert set(phases) <= {"smooth", "fold1", "fold2"} and (not doc["success"] or phases[-2:] == ["fold1", "fold2"])
    seeing = doc["seeing"]
    assert 1 <= seeing["actions"] <= params["max_actions"] and len(seeing["steps"]) == seeing["actions"] + 1
    _episode_metrics(seeing, seeing["steps"])


def _check_hand_tracking(doc: dict, params: dict, out: Path) -> None:
    """01: the tracked episode (written beside it) of the first `max_frames` frames, scored against
    the recording's ground truth."""
    from handfold.tracking import Episode

    assert doc["frames"] == params["max_frames"]
    assert doc["actions"] == len(Episode.load(out / "01_episode.json").steps) >= 1
    assert 1 <= doc["matched"] <= min(doc["actions"], doc["true_actions_in_frames"])
    assert 0 <= doc["pick_cm_median"] < 3 and 0 <= doc["place_cm_median"] < 3  # a tracked pinch lands near the true one
    _check_realsense_section(doc, params)


#: Camera pixels of one pixel of the 64 x 64 observations (the shipped recordings' 173 px workspace).
OBSERVATION_PIXEL_PX = 173 / 64


def _check_realsense_section(doc: dict, params: dict) -> None:
    """01, section 6: the same frames written out as an SDK file, imported and tracked again, give
    the same actions, each within a frame or two and picked and placed within one observation
    pixel (measured: 1.9 px and 1.6 px at most, grasps and releases at most a frame apart), the
    depth within half the file's unit; where pyrealsense2 cannot load, the section says so."""
    from handfold.realsense import RealSenseUnavailable, load_sdk

    section = doc["realsense"]
    try:
        load_sdk()
    except RealSenseUnavailable:
        assert section == {"available": False, "reason": section["reason"]}
        assert "pip install 'handfold[realsense]'" in section["reason"]
        return
    assert section["available"] and section["frames"] == params["max_frames"]
    # the shipped recording keeps depth every third frame: the file's depth stream runs at its own rate
    assert section["frames_in_file"] == {"color": params["max_frames"], "depth": math.ceil(params["max_frames"] / 3),
                                         "infrared": params["max_frames"]}
    assert section["original_actions"] == doc["actions"] == section["actions"] == section["matched"]
    assert section["pick_px_max"] < OBSERVATION_PIXEL_PX and section["place_px_max"] < OBSERVATION_PIXEL_PX
    assert len(section["frame_offsets"]) == doc["actions"]
    assert all(abs(offset) <= 2 for pair in section["frame_offsets"] for offset in pair)  # the debounce's 2 frames
    assert section["depth_error_mm_max"] <= section["depth_units_m"] * 1000 / 2 + 1e-9 and section["depth_holes_kept"]


def _check_building_the_dataset(doc: dict, params: dict, out: Path) -> None:
    """02: the dataset built from the first `max_episodes` episodes, split by episode, each action
    augmented `augment_factor` times; the summary is the stored dataset's."""
    from handfold.dataset import HEATMAP_SIGMA, load_dataset

    assert doc["episodes"] == params["max_episodes"]
    assert doc["validation"]["episodes"] == params["validation"]
    assert doc["train"]["episodes"] == params["max_episodes"] - params["validation"]
    data = load_dataset(doc["dataset"])
    assert data.manifest["content_sha256"] == doc["content_sha256"] and Path(doc["dataset"]) == out / "dataset"
    for split in ("train", "validation"):
        assert doc[split]["samples"] == doc[split]["actions"] * params["augment_factor"] == len(data[split]["pick"])
    assert doc["heatmap_sigma"] == HEATMAP_SIGMA


def _check_training(doc: dict, params: dict, out: Path) -> None:
    """03: the network trained here (its checkpoint, its config, its steps) and the example decision
    and validation choices of the checkpoint shown."""
    from handfold.models import load_checkpoint

    assert doc["steps"] == params["steps"] and math.isfinite(doc["final_loss"]) and doc["final_loss"] > 0
    assert {k: doc["model"][k] for k in ("architecture", "width", "depth")} == \
        {"architecture": "picktoplace", "width": params["width"], "depth": params["depth"]}
    model, _ = load_checkpoint(doc["checkpoint"], architecture="picktoplace")
    assert model.config.width == params["width"] and model.config.depth == params["depth"]
    assert Path(doc["checkpoint"]).parent == out
    size = model.config.image_size
    assert all(0 <= v < size for v in doc["example"]["pick"] + doc["example"]["place"])
    errors = doc["validation_examples_squared_error"]
    assert len(errors) == 8 and all(e >= 0 for e in errors)


def _check_baseline_comparison(doc: dict, params: dict, out: Path) -> None:
    """04: every method on every task with the runs asked for, a table per task, the verdicts and
    the diagnostics the parameters asked for."""
    from handfold.evaluation import PAPER_METHODS, Evaluation

    assert doc["format"] == "handfold-evaluation-protocol"
    assert {k: doc["parameters"][k] for k in ("runs", "smooth_runs", "heldout_runs", "steps", "configurations")} == \
        {k: params[k] for k in ("runs", "smooth_runs", "heldout_runs", "steps", "configurations")}
    tasks = doc["parameters"]["tasks"]
    assert set(doc["tables"]) == set(doc["verdicts"]) == set(tasks) == {"full", "smooth", "heldout"}
    runs = {"full": params["runs"] * len(params["configurations"]), "smooth": params["smooth_runs"],
            "heldout": params["heldout_runs"]}
    evaluations = [Evaluation.from_dict(e) for e in doc["evaluations"]]
    assert sorted((e.task, e.method) for e in evaluations) == sorted((t, m) for t in tasks for m in PAPER_METHODS)
    for e in evaluations:
        assert len(e.records) == runs[e.task]
        assert all(len(r.steps) <= params["steps"] + 1 for r in e.records)
        assert all(row["episodes"] == runs[e.task] for row in doc["tables"][e.task]
                   if row["method"] == e.method and row["configuration"] == "mean")
    assert doc["human_pick"]["episodes"] == params["human_pick_runs"] * len(params["configurations"])
    from handfold.policy import PEAK_WINDOW, SCORE_WINDOW

    peak = doc["peak_score"]  # the same held-out starts with the paper's pick score
    assert (peak["task"], peak["episodes"], peak["score_window"]) == ("heldout", params["peak_score_runs"], PEAK_WINDOW)
    assert [e.score_window for e in evaluations if e.method == "picktoplace"] == [SCORE_WINDOW] * len(tasks)
    handed = doc["handover"]  # the first held-out starts, handed over at the fold each way, and the pulls split
    assert {m: (h["task"], h["episodes"]) for m, h in handed.items()} == \
        {m: ("heldout", params["handover_runs"]) for m in ("human_fold", "human_smooth", "human_pick_smooth")}
    assert set(doc["first_fold_iou"]) == {"picktoplace", "pickplace"}
    assert all(len(v) == max(params["runs"], 3) and all(0 < x <= 1 for x in v) for v in doc["first_fold_iou"].values())


def _check_robot_deployment(doc: dict, params: dict, out: Path) -> None:
    """05: the calibration (and its file), the first plan, the two grasps' layers, and the closed-loop
    episode of at most `steps` steps with its metrics."""
    from handfold.robot import Calibration

    calibration = doc["calibration"]
    residuals = calibration["residuals_mm"]
    assert calibration["points"] == len(residuals) == params["calibration_grid"] ** 2
    assert calibration["rms_mm"] == pytest.approx(math.sqrt(sum(r * r for r in residuals) / len(residuals)))
    assert calibration["max_mm"] == pytest.approx(max(residuals))
    assert Calibration.load(calibration["file"]).residuals_mm.tolist() == pytest.approx(residuals)
    assert calibration["map_error_rms_mm"] < 2.0  # 1 px clicks give a map good to about a millimetre
    assert [w["name"] for w in doc["first_plan"]["waypoints"]][:3] == ["above pick", "turn wrist",
                                                                       "descend to contact"]
    narrow, wide = doc["grasps"]["narrow"], doc["grasps"]["wide"]
    assert narrow["taken_top"] > 0 == narrow["taken_bottom"] and wide["taken_top"] > 0 < wide["taken_bottom"]
    episode = doc["episode"]
    assert 1 <= episode["steps"] <= params["steps"] and len(episode["steps_detail"]) == episode["steps"]
    assert len(episode["history"]) == episode["steps"] + 1
    assert episode["isc"] == max(m["coverage"] for m in episode["history"])
    assert episode["iou"] == episode["history"][episode["best_step"]]["iou"]
    assert doc["world_execution"] is None  # not asked for (compare_world False)


#: Each notebook's output file and what it must hold.
OUTPUT_CHECKS = {
    "00_the_cloth_world.ipynb": ("00_cloth_world.json", _check_cloth_world),
    "01_hand_tracking.ipynb": ("01_hand_tracking.json", _check_hand_tracking),
    "02_building_the_dataset.ipynb": ("02_building_the_dataset.json", _check_building_the_dataset),
    "03_pick_conditioned_training.ipynb": ("03_pick_conditioned_training.json", _check_training),
    "04_baseline_comparison.ipynb": ("04_baseline_comparison.json", _check_baseline_comparison),
    "05_robot_deployment.ipynb": ("05_robot_deployment.json", _check_robot_deployment),
}


def test_every_notebook_has_its_output_checked():
    assert sorted(OUTPUT_CHECKS) == sorted(p.name for p in NOTEBOOKS) == sorted(CI_PARAMETERS)


def _one_cell_course(folder: Path, name: str, parameters: str, body: str) -> Path:
    """A notebooks folder holding one numbered notebook: a parameters cell and one code cell."""
    nbformat = pytest.importorskip("nbformat")
    folder.mkdir()
    nb = nbformat.v4.new_notebook(metadata={"kernelspec": {"name": "python3", "display_name": "Python 3",
                                                           "language": "python"}})
    nb.cells = [nbformat.v4.new_code_cell(parameters, metadata={"tags": ["parameters"]}),
                nbformat.v4.new_code_cell(body)]
    nbformat.write(nb, folder / name)
    return folder


@pytest.mark.notebooks
def test_course_stops_a_cell_that_runs_past_its_timeout(tmp_path):
    from handfold.cli import main

    folder = _one_cell_course(tmp_path / "notebooks", "01_slow.ipynb", "output_dir = '.'",
                              "import time\ntime.sleep(60)")
    with pytest.raises(Exception, match="(?i)timed out|timeout"):
        main(["course", "--notebooks", str(folder), "--out", str(tmp_path / "out"), "--cell-timeout", "3"])


@pytest.mark.notebooks
def test_course_writes_the_notebooks_files_into_its_out_folder(tmp_path, monkeypatch):
    from handfold.cli import main

    folder = _one_cell_course(tmp_path / "notebooks", "01_writes.ipynb", "output_dir = '../outputs'",
                              "from pathlib import Path\n(Path(output_dir) / 'made.json').write_text('{}')")
    monkeypatch.chdir(tmp_path)
    assert main(["course", "--notebooks", "notebooks", "--out", "results"]) == 0
    assert (tmp_path / "results" / "made.json").exists() and (tmp_path / "results" / "01_writes.ipynb").exists()
    assert not (folder / "results").exists()
