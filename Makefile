# Two commands for a fresh machine: `make demo` (main job) and `make test` (test suite).
# Both create .venv at the repo root if it is missing and install the pinned requirements.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1
export MPLBACKEND := Agg

.PHONY: venv demo test bench synth lint clean

$(STAMP): requirements.txt
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found (Python 3.11 is required)"; exit 2; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade 'pip<26' 'setuptools<80'
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

synth: $(STAMP)
	$(PY) -m rsr_ros synth --domain service_robot --if-stale

demo: $(STAMP)
	$(PY) -m rsr_ros demo

test: $(STAMP)
	$(PY) -m pytest -q test

bench: $(STAMP)
	$(PY) -m rsr_ros bench

clean:
	rm -rf build install log .pytest_cache
