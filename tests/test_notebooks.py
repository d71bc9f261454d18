"""Every course notebook runs headless with small parameters (papermill), as CI runs them."""

import json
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
                                     "human_pick_runs": 1, "diagnostic_actions": 2},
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
    assert any(tmp_path.glob("*.json")), "the notebook should write its documented output file"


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
