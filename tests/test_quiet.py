"""Quiet output: library noise dropped at the source, everything else kept; sparse bars into logs;
notebook parameters papermill can read."""

import json
import logging
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: What a process writes to its standard error, byte for byte as the libraries write it: noise
#: (MediaPipe's absl lines, TensorFlow Lite, the Jupyter kernel) between the project's own lines and
#: a progress bar's carriage-return updates, some of them from a child process.
WRITER = r'''
import os, subprocess, sys
from handfold.quiet import library_noise_filtered
with library_noise_filtered():
    os.write(2, b"INFO: Created TensorFlow Lite XNNPACK delegate for CPU.\n")
    os.write(2, b"\rtracking:  10%|#         | 10/100")
    os.write(2, b"W0000 00:00:1797526661.478646   17617 inference_feedback_manager.cc:114] Feedback manager "
                b"requires a model with a single signature inference. Disabling support for feedback tensors.\n")
    os.write(2, b"\rtracking: 100%|##########| 100/100\n")
    print("warning: action 4 has no still frame after it", file=sys.stderr, flush=True)
    subprocess.run([sys.executable, "-c", "import os; os.write(2, b'[IPKernelApp] WARNING | Kernel is running over '"
                    "b'TCP without encryption. All communication is sent in plain text.\\n'); "
                    "os.write(2, b'E0000 00:00:17.5  12 gl_context.cc:40] from a child\\n'); "
                    "os.write(2, b'the child has something to say\\n')"], check=True)
    os.write(2, b"Traceback (most recent call last):\n  a real error\n")
print("stdout is untouched")
'''


def test_the_filter_drops_library_noise_and_keeps_everything_else():
    result = subprocess.run([sys.executable, "-c", WRITER], capture_output=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout == b"stdout is untouched\n"
    assert result.stderr == (b"\rtracking:  10%|#         | 10/100\rtracking: 100%|##########| 100/100\n"
                             b"warning: action 4 has no still frame after it\n"
                             b"E0000 00:00:17.5  12 gl_context.cc:40] from a child\n"
                             b"the child has something to say\n"
                             b"Traceback (most recent call last):\n  a real error\n")


SPLIT = r'''
import os, time
from handfold.quiet import library_noise_filtered
with library_noise_filtered():
    os.write(2, b"INFO: ")
    time.sleep(0.1)
    os.write(2, b"\rtracking:   0%|          | 0/170")
    time.sleep(0.1)
    os.write(2, b"Created TensorFlow Lite XNNPACK delegate for CPU.")
    os.write(2, b"\n")
    os.write(2, b"\rtracking: 100%|##########| 170/170\n")
    os.write(2, b"INFO: the user's own line\n")
'''


def test_a_bar_drawn_between_tensorflow_lites_prefix_and_message_leaves_no_noise():
    """As CI once printed it: TensorFlow Lite writes "INFO: " and its message apart, and the first
    bar update came between them. Neither half may show; a real line starting "INFO: " still does."""
    result = subprocess.run([sys.executable, "-c", SPLIT], capture_output=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stderr == (b"tracking:   0%|          | 0/170\rtracking: 100%|##########| 170/170\n"
                             b"INFO: the user's own line\n"), result.stderr


LINGERING = r'''
import os, subprocess, sys, time
from handfold.quiet import library_noise_filtered
started = time.time()
with library_noise_filtered():
    child = subprocess.Popen([sys.executable, "-c", "import os, time; time.sleep(2); "
                              "os.write(2, b'W0000 00:00:17.5  12 gl_context.cc:40] late noise\\n'); "
                              "os.write(2, b'a late line from the child\\n')"])
    os.write(2, b"the parent's line\n")
print(f"{time.time() - started:.2f}", flush=True)
child.wait()
'''


def test_the_filter_returns_at_once_while_a_child_holds_its_pipe():
    """A worker or multiprocessing's resource tracker may outlive the command: leaving the filter
    must not wait for it, and what the child writes later is still filtered and still shown."""
    result = subprocess.run([sys.executable, "-c", LINGERING], capture_output=True, timeout=60)
    assert float(result.stdout) < 1.0
    assert result.stderr == b"the parent's line\na late line from the child\n"


CRASH = r'''
import os
from handfold.quiet import library_noise_filtered
with library_noise_filtered():
    os.write(2, b"W0000 00:00:17.5  12 calculator.cc:10] noise\n")
    os.write(2, b"F0000 00:00:17.5  12 graph.cc:99] Check failed: the last words\n")
    os.write(2, b"a line without its newline")
    os.abort()
'''


def test_what_a_crashing_command_wrote_last_still_shows():
    result = subprocess.run([sys.executable, "-c", CRASH], capture_output=True, timeout=60)
    assert result.returncode != 0
    assert result.stderr.startswith(b"F0000 00:00:17.5  12 graph.cc:99] Check failed: the last words\n"
                                    b"a line without its newline"), result.stderr


def test_the_end_mark_is_found_after_a_line_without_newline():
    code = ("import os, time\nfrom handfold.quiet import library_noise_filtered\nt = time.time()\n"
            "with library_noise_filtered():\n    os.write(2, b'error: something went wrong')\n"
            "print(f'{time.time() - t:.2f}')")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert result.stderr == b"error: something went wrong" and float(result.stdout) < 1.0


def test_progress_bars_are_sparse_when_stderr_is_not_a_terminal():
    code = ("from handfold.quiet import restore_environment, sparse_progress_when_piped; import os; "
            "changed = sparse_progress_when_piped(); print(os.environ.get('TQDM_MININTERVAL')); "
            "restore_environment(changed); print(os.environ.get('TQDM_MININTERVAL'))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.stdout.split() == ["30.0", "None"]
    updates = subprocess.run(
        [sys.executable, "-c", "from handfold.quiet import sparse_progress_when_piped; sparse_progress_when_piped(); "
                               "import time; from tqdm import tqdm\nfor _ in tqdm(range(40)): time.sleep(0.05)"],
        capture_output=True, text=True, timeout=60).stderr.count("\r")
    assert updates <= 3  # the first and the last; tqdm's default would draw about 20 over those 2 s


@pytest.mark.parametrize("path", sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")), ids=lambda p: p.name)
def test_papermill_reads_every_line_of_each_parameters_cell(path, caplog):
    papermill = pytest.importorskip("papermill")
    from test_notebooks import CI_PARAMETERS

    with caplog.at_level(logging.WARNING):
        parameters = papermill.inspect_notebook(str(path))
    assert not [r for r in caplog.records if "Unable to parse" in r.getMessage()]
    assert "output_dir" in parameters and set(CI_PARAMETERS.get(path.name, {})) <= set(parameters)


def test_track_prints_its_own_lines_only(tmp_path):
    """The command line end to end, into a pipe (a log): no library noise, a bar drawn sparsely."""
    result = subprocess.run([sys.executable, "-m", "handfold", "track", str(ROOT / "data" / "recordings" / "episode_000"),
                             "--max-frames", "170", "--out", str(tmp_path / "episode.json")],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["steps"] >= 1
    for noise in ("W0000", "XNNPACK", "absl::InitializeLog", "NORM_RECT"):
        assert noise not in result.stderr, result.stderr
    assert 1 <= result.stderr.count("tracking:") <= 4


@pytest.mark.notebooks
def test_the_course_says_which_cell_runs_and_its_kernel_is_quiet(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    folder = tmp_path / "notebooks"
    folder.mkdir()
    nb = nbformat.v4.new_notebook(metadata={"kernelspec": {"name": "python3", "display_name": "Python 3",
                                                           "language": "python"}})
    nb.cells = [nbformat.v4.new_code_cell("output_dir = '.'", metadata={"tags": ["parameters"]}),
                nbformat.v4.new_code_cell("import os\nos.write(2, b'W0000 00:00:17.5  12 gl_context.cc:40] noise\\n')")]
    nbformat.write(nb, folder / "01_one.ipynb")
    result = subprocess.run([sys.executable, "-m", "handfold", "course", "--notebooks", str(folder),
                             "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "[course] 01_one.ipynb: cell 0/3, 00:00 so far\n" in result.stdout and "\r" not in result.stdout
    assert "without encryption" not in result.stderr and "W0000" not in result.stderr, result.stderr
