# Two commands for a fresh machine: `make demo` (main job) and `make test` (test suite).
# Both create .venv at the repo root if it is missing and install the pinned requirements.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# Nav2's NavigateToPose built into .venv (tools/build_nav2_msgs.py; written on success only:
# without a C compiler every make says so in one line and the NavigateToPose tests skip)
NAV2_STAMP := $(VENV)/.nav2_msgs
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

$(NAV2_STAMP): $(STAMP) requirements-nav2.txt tools/build_nav2_msgs.py $(wildcard tools/nav2_msgs/* tools/nav2_msgs/action/*)
	$(PY) -m pip install --quiet -r requirements-nav2.txt
	$(PY) tools/build_nav2_msgs.py --stamp $(NAV2_STAMP)

venv: $(STAMP) $(NAV2_STAMP)

synth: $(STAMP)
	$(PY) -m rsr_ros synth --domain service_robot --if-stale

demo: $(STAMP)
	$(PY) -m rsr_ros demo

# test workers: one per core (pytest-xdist); TEST_WORKERS=0 runs the suite in one process
TEST_WORKERS ?= auto
test: $(STAMP) $(NAV2_STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) test

bench: $(STAMP)
	$(PY) -m rsr_ros bench

clean:
	rm -rf build install log .pytest_cache
