# hybridwalk: the two quick-start commands, each doing its own set-up.
#   make report   the main job: COMAN derivations, certificate and report (certificates/coman/);
#                 make report MODEL=g1 (or a model file) for another robot; on an unchanged tree
#                 only certify runs (every other stage skipped by its stamp, see below; SKIP=no: all)
#   make test     install with the test extra, check the committed derivations, run the tests
#   make docs     install with the docs extra, build docs/ as HTML into docs/_build/html (-W)
#   make bench    install with the bench extra, run benchmarks/*.py; each writes its section of the
#                 benchmark page, benchmarks/results/<script>.md (docs/benchmarks.md shows them)
#   make tune-tube  gains that minimise the funnel's certified tracking bound, OUT/<model>/gains-tube.toml
#                 (minutes; not part of make report, see the target)
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: report test docs bench clean-venv tune-tube

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

# The model: a built-in name (coman, g1, romeo, ...) or a model file (hybridwalk import-urdf
# writes one); NAME is its name (the file's stem by default: give NAME= when the file's `name` differs).
# GAINS: a gain file (default: the gains shipped for the model); LIMITS: a drive-limits file
# (default: the shipped one, when the model has one); BOX: a parameter-box file or built-in name
# (default: the shipped one, when the model has one; none: the section over a box is left out).
MODEL  ?= coman
# OUT: the output folder (default certificates, the committed one; benchmarks/bench_report.py points it elsewhere).
OUT    ?= certificates
NAME   ?= $(basename $(notdir $(MODEL)))
GAINS  ?=
LIMITS ?= $(if $(wildcard hybridwalk/data/drives/$(NAME).toml),shipped,)
BOX    ?= $(if $(wildcard hybridwalk/data/uncertainty/$(NAME).toml),$(NAME),)
HW      = $(BIN)/hybridwalk
ON      = --model $(MODEL) $(if $(GAINS),--gains $(GAINS))
WALK    = $(HW) simulate $(ON) --out $(OUT) --no-timeseries $(if $(LIMITS),--drive-limits $(LIMITS))

# make report runs its stages two at a time (-j2, whole output lines, --output-sync=line), in this
# order: derive; then the switched tuning and certificate (the longest stage), the parameter box and
# the walks beside it; then the report, which reads them all. The stages write different files
# (certify and robust write into the same folder file by file, atomically and under a lock).
# The walks on the physical plants (MuJoCo, hybridwalk's rigid contact) run with both DS references;
# with the paper's (the legs' average) the robot falls, and the report shows where: the exit status 1
# of a walk that does not complete is expected there (the '-' lines).
#
# Skipped on an unchanged tree (issue 12): derive, the switched tuning, the parameter box, the
# funnel, the five walks and the report are deterministic functions of their inputs. Each runs through
# hybridwalk/stamps.py, which skips it (one 'skipped ...' line, the recorded exit status) only
# when its stamp OUT/.stamps/<model>-<stage>.json holds the digest of every input (the command
# line, the hybridwalk package's source and data, pyproject.toml, Python and the installed
# distributions, HYBRIDWALK_* variables, the model/gain/limits/box files, derivations/<model> and
# the files the stage reads from OUT) AND of every output as they are now: any changed input
# re-runs the stage, and a deleted or tampered output (a summary.json edited by hand) is
# regenerated, never trusted. certify is never skipped: it re-verifies every cached SDP answer
# (float and exact) on every run. SKIP=no runs every stage (stamps neither read nor written).
SKIP   ?= yes
STAMP_DIR = $(OUT)/.stamps
INPUTS  = $(wildcard $(MODEL) $(GAINS) $(LIMITS) $(BOX)) derivations/$(NAME)
# $(call stamped,stage,inputs,outputs[,a non-zero exit status that is a result]): the prefix of a stamped command.
stamped = $(if $(filter no,$(SKIP)),,$(BIN)/python hybridwalk/stamps.py --stamp $(STAMP_DIR)/$(NAME)-$(1).json \
          --inputs $(2) --outputs $(3) $(if $(4),--record-status $(4)) --)
# The walks' output folders (OUT/walk/<model>, OUT/walk-<plant>-<ds reference>/<model>).
walk_out = $(OUT)/walk$(if $(1),-$(1)-$(2))/$(NAME)
WALK_STAMPED = $(call stamped,walk$(if $(1),-$(1)-$(2)),$(INPUTS),$(call walk_out,$(1),$(2)),$(3)) $(WALK) \
               $(if $(1),--plant $(1) --ds-reference $(2))
# TUBE: the rigorous funnel along 20 ms of the walk's right support (hybridwalk tube, issue 14;
# default: on for coman, the model whose tube is documented; TUBE= turns it off). Its exit status 1
# (no funnel) is possible: tube.json then says why and the report shows it. Longer stretches
# (--duration, up to 1.2 s) are a command away; their tube.json grows by about 8.5 kB per window.
# With it, the same stretch's funnel for each gain set (hybridwalk tube --compare-gains: the shipped
# gains, the paper's Table II K1, and the gain files the switched tuning, robust and the tube
# synthesis write, when there), OUT/<model>/tube-gains.json: a stage of its own (after the stages that
# write those files), so that tube.json's stage does not wait for them; exit status 1 (a gain set's
# funnel not certified) is a result, shown by the report.
TUBE   ?= $(if $(filter coman,$(NAME)),yes,)
STAGES = stage-certify $(if $(BOX),stage-robust) $(if $(TUBE),stage-tube stage-tube-gains) stage-walk stage-walk-mujoco stage-walk-mujoco-average \
         stage-walk-rigid stage-walk-rigid-average
.PHONY: report-stages stage-derive $(STAGES)

report: $(VENV)/.installed
	@$(MAKE) --no-print-directory -j2 --output-sync=line report-stages

# The report reads the certificate folder and the walks' folders, and writes into the first: its
# stamp's inputs hold that folder but its own report.md, report.html and PNGs; its outputs the whole
# folder (neither holds certify's timings.json side file, written anew by every certify).
report-stages: $(STAGES)
	$(call stamped,report,$(INPUTS) $(OUT)/$(NAME) $(foreach w,walk walk-mujoco-per_leg walk-mujoco-average \
	  walk-rigid-per_leg walk-rigid-average,$(OUT)/$(w)/$(NAME)),$(OUT)/$(NAME) --exclude timings.json \
	  --not-inputs report.md report.html '*.png') \
	  $(HW) report --model $(MODEL) --out $(OUT)

stage-derive:
	$(call stamped,derive,$(wildcard $(MODEL)),derivations/$(NAME)) $(HW) derive --model $(MODEL) --out derivations

stage-certify: stage-derive
	$(call stamped,tune,$(INPUTS),$(OUT)/$(NAME)/gains-switched.toml) \
	  $(HW) tune $(ON) --switched -o $(OUT)/$(NAME)/gains-switched.toml --cache $(OUT)/sdp-cache
	$(HW) certify $(ON) --out $(OUT) --switched --robust-dwell 4 --cache $(OUT)/sdp-cache \
		--compare-gains $(OUT)/$(NAME)/gains-switched.toml

stage-robust: stage-derive
	$(call stamped,robust,$(INPUTS),$(addprefix $(OUT)/$(NAME)/,robust.json gains-robust.toml)) \
	  $(HW) robust $(ON) --parameter-box $(BOX) --tune --out $(OUT)

stage-walk: stage-derive
	$(call WALK_STAMPED)

stage-tube: stage-derive
	-$(call stamped,tube,$(INPUTS),$(OUT)/$(NAME)/tube.json,1) $(HW) tube $(ON) --workers 2 --out $(OUT)

# make tune-tube: gains for the funnel (hybridwalk tube --synthesise, issue 14 item 7) into
# OUT/<model>/gains-tube.toml and gains-tube.json, and for the law with the rates feedforward into
# gains-tube-rates.toml and .json, stamped like the report's stages. Not part of
# make report: cold, it certifies two 20 ms funnels and up to 40 search funnels of 5 ms, each
# after its own walk simulation (minutes on 2 cores). Its exit status 1 (the gains kept are not
# certified over the stretch) is possible: gains-tube.json then says why.
tune-tube: $(VENV)/.installed stage-derive
	-$(call stamped,tube-tuning,$(INPUTS),$(addprefix $(OUT)/$(NAME)/,gains-tube.toml gains-tube.json),1) \
	  $(HW) tube $(ON) --synthesise --workers 2 --out $(OUT)
	-$(call stamped,tube-tuning-rates,$(INPUTS),$(addprefix $(OUT)/$(NAME)/,gains-tube-rates.toml gains-tube-rates.json),1) \
	  $(HW) tube $(ON) --synthesise --feedforward rates --workers 2 --out $(OUT)

stage-tube-gains: stage-certify $(if $(BOX),stage-robust)
	-$(call stamped,tube-gains,$(INPUTS) $(addprefix $(OUT)/$(NAME)/,gains-switched.toml gains-robust.toml gains-tube.toml gains-tube-rates.toml),$(OUT)/$(NAME)/tube-gains.json,1) \
	  $(HW) tube --model $(MODEL) --compare-gains --workers 2 --out $(OUT)

stage-walk-mujoco: stage-derive
	$(call WALK_STAMPED,mujoco,per_leg)

stage-walk-mujoco-average: stage-derive
	-$(call WALK_STAMPED,mujoco,average,1)

stage-walk-rigid: stage-derive
	$(call WALK_STAMPED,rigid,per_leg)

stage-walk-rigid-average: stage-derive
	-$(call WALK_STAMPED,rigid,average,1)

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
	$(BIN)/python benchmarks/bench_import.py
	$(BIN)/python benchmarks/bench_campaign.py
	$(BIN)/python benchmarks/bench_report.py
	$(BIN)/python benchmarks/bench_tube.py
	$(BIN)/python benchmarks/study_tube.py
	$(BIN)/python benchmarks/study_funnel.py --phase
	$(BIN)/python benchmarks/study_switch.py
	$(BIN)/python benchmarks/study_through.py
	$(BIN)/python benchmarks/study_jump.py
	$(BIN)/python benchmarks/study_feedforward.py

clean-venv:
	rm -rf $(VENV)
