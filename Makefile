# handfold: two entry points, both idempotent and self-installing.
#   make course   set up .venv and run every notebook headless on the shipped data (outputs/)
#   make test     set up .venv and run the test suite, notebooks included with small parameters
# The interpreter: PYTHON if given, else python3.12 or python3.11 (tools/setup_venv.sh refuses others,
# and rebuilds .venv when it was made by another Python).
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: setup course test nbval benchmarks clean

setup:
	@VENV=$(VENV) $(if $(PYTHON),PYTHON=$(PYTHON)) bash tools/setup_venv.sh

course: setup
	$(PY) -m handfold course --out outputs

test: setup
	$(PY) -m pytest -q

# the notebooks whose defaults are quick (minutes), run as they stand with nbval (lax: cells must run,
# outputs are not compared); 03 (trains) and 04 (260 closed-loop episodes) run in `make test` with
# small parameters and in `make course` at their defaults
QUICK_NOTEBOOKS := notebooks/00_the_cloth_world.ipynb notebooks/01_hand_tracking.ipynb \
	notebooks/02_building_the_dataset.ipynb notebooks/05_robot_deployment.ipynb
nbval: setup
	$(PY) -m pytest -q -p no:cacheprovider --nbval-lax $(QUICK_NOTEBOOKS)

benchmarks: setup
	$(PY) benchmarks/cloth_world.py

clean:
	rm -rf outputs .pytest_cache
