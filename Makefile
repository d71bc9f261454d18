# handfold: two entry points, both idempotent and self-installing.
#   make course   set up .venv and run every notebook headless on the shipped data (outputs/)
#   make test     set up .venv and run the test suite, notebooks included with small parameters
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.handfold-installed

.PHONY: setup course test benchmarks clean

$(STAMP): requirements.txt pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	$(PY) -m pip install -q --no-deps -e .
	$(PY) -m ipykernel install --sys-prefix --name python3 >/dev/null
	$(PY) -c "import cv2, mediapipe, torch, numba, mujoco, imageio_ffmpeg, handfold.world; print('environment ok: cv2', cv2.__version__, 'mediapipe', mediapipe.__version__, 'torch', torch.__version__)"
	touch $(STAMP)

setup: $(STAMP)

course: setup
	$(PY) -m handfold course --out outputs

test: setup
	$(PY) -m pytest -q

benchmarks: setup
	$(PY) benchmarks/cloth_world.py

clean:
	rm -rf outputs .pytest_cache
