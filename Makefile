# Two commands for users: `make demo` and `make test`. Both create the venv on first use.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint venv bench clean

venv: $(STAMP)

$(STAMP): requirements.lock setup.py package.xml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@# pip first: the editable install needs a PEP 660 pip (an old pip runs `setup.py develop`,
	@# which puts the console scripts under lib/suspension_fatigue instead of .venv/bin).
	$(PY) -m pip install --quiet --disable-pip-version-check $$(grep '^pip==' requirements.lock)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/suspension-fatigue demo

test: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) -m pytest -q tests

# The pure core only (no DDS, no subprocesses, no build, no `slow`): a quick loop while editing.
# `make test` stays the whole suite (CI). Tiers: tests/conftest.py and docs/architecture.md.
test-fast: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) -m pytest -q \
		-m "not dds and not subprocess and not build and not slow and not linter" tests

# ament_flake8 and ament_pep257 as the ament_python template's tests run them (also in make test).
lint: $(STAMP)
	$(PY) -m pytest -q -m linter tests

# Runs every bench script side by side with its peer and regenerates docs/performance.md from
# their output (bench/report.py; meaningful on an idle machine only).
bench: $(STAMP)
	$(PY) bench/report.py

clean:
	rm -rf build install log .pytest_cache
