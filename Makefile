# handfold: two entry points, both idempotent and self-installing.
#   make course   set up .venv and run every notebook headless on the shipped data (outputs/)
#   make test     set up .venv and run the test suite, notebooks included with small parameters
# The interpreter: PYTHON if given, else python3.12 or python3.11 (tools/setup_venv.sh refuses others,
# and rebuilds .venv when it was made by another Python).
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: setup course test benchmarks clean

setup:
	@VENV=$(VENV) $(if $(PYTHON),PYTHON=$(PYTHON)) bash tools/setup_venv.sh

course: setup
	$(PY) -m handfold course --out outputs

test: setup
	$(PY) -m pytest -q

benchmarks: setup
	$(PY) benchmarks/cloth_world.py

clean:
	rm -rf outputs .pytest_cache
