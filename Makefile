# hybridwalk: the two quick-start commands, each doing its own set-up.
#   make report   the main job: COMAN derivations, certificate and report (certificates/coman/)
#   make test     install with the test extra, check the committed derivations, run the tests
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: report test bench clean-venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

report: $(VENV)/.installed
	$(BIN)/hybridwalk derive --model coman --out derivations
	$(BIN)/hybridwalk certify --model coman --out certificates --switched --robust-dwell 4
	$(BIN)/hybridwalk report --model coman --out certificates

test: $(VENV)/.installed
	$(BIN)/hybridwalk derive --check
	$(BIN)/python -m pytest

bench: $(VENV)/.installed
	$(BIN)/python benchmarks/bench_derive.py
	$(BIN)/python benchmarks/bench_codegen.py
	$(BIN)/python benchmarks/bench_switched.py

clean-venv:
	rm -rf $(VENV)
