# hybridwalk: the two quick-start commands, each doing its own set-up.
#   make report   the main job: COMAN derivations, certificate and report (certificates/coman/)
#   make test     install with the test extra, check the committed derivations, run the tests
#   make docs     install with the docs extra, build docs/ as HTML into docs/_build/html (-W)
#   make bench    install with the bench extra, run benchmarks/*.py; each writes its section of the
#                 benchmark page, benchmarks/results/<script>.md (docs/benchmarks.md shows them)
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: report test docs bench clean-venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

# The walks on the physical plants (MuJoCo, hybridwalk's rigid contact) run with both DS references;
# with the paper's (the legs' average) the robot falls, and the report shows where: the exit status 1
# of a walk that does not complete is expected there (the '-' lines).
report: $(VENV)/.installed
	$(BIN)/hybridwalk derive --model coman --out derivations
	$(BIN)/hybridwalk tune --model coman --switched -o certificates/coman/gains-switched.toml --cache certificates/sdp-cache
	$(BIN)/hybridwalk certify --model coman --out certificates --switched --robust-dwell 4 --cache certificates/sdp-cache \
		--compare-gains certificates/coman/gains-switched.toml
	$(BIN)/hybridwalk simulate --model coman --out certificates --no-timeseries --drive-limits shipped
	$(BIN)/hybridwalk simulate --model coman --out certificates --no-timeseries --drive-limits shipped \
		--plant mujoco --ds-reference per_leg
	-$(BIN)/hybridwalk simulate --model coman --out certificates --no-timeseries --drive-limits shipped \
		--plant mujoco --ds-reference average
	$(BIN)/hybridwalk simulate --model coman --out certificates --no-timeseries --drive-limits shipped \
		--plant rigid --ds-reference per_leg
	-$(BIN)/hybridwalk simulate --model coman --out certificates --no-timeseries --drive-limits shipped \
		--plant rigid --ds-reference average
	$(BIN)/hybridwalk robust --model coman --parameter-box coman --tune --out certificates
	$(BIN)/hybridwalk report --model coman --out certificates

test: $(VENV)/.installed
	$(BIN)/hybridwalk derive --check
	$(BIN)/python -m pytest

$(VENV)/.installed-docs: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[test,docs]'
	touch $@

# Warnings are errors (-W); --keep-going lists them all before failing.
docs: $(VENV)/.installed-docs
	$(BIN)/python -m sphinx -W --keep-going -q -b html docs docs/_build/html

$(VENV)/.installed-bench: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	touch $@

bench: $(VENV)/.installed-bench
	$(BIN)/python benchmarks/bench_derive.py
	$(BIN)/python benchmarks/bench_codegen.py
	$(BIN)/python benchmarks/bench_sim.py
	$(BIN)/python benchmarks/bench_bound.py
	$(BIN)/python benchmarks/bench_switched.py
	$(BIN)/python benchmarks/bench_campaign.py

clean-venv:
	rm -rf $(VENV)
