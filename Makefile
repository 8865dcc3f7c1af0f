# auv_planner_ros — every target sets itself up: `make setup` creates .venv (Python 3.11)
# and installs what requirements.txt lists plus the package itself (editable).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
PYTHON ?= $(shell command -v python3.11 || command -v python3)
STAMP := $(VENV)/.stamp-setup
PYTEST_ARGS ?=

.PHONY: setup test demo bench bench-etopo evaluate contract colcon clean

setup: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@touch $(VENV)/COLCON_IGNORE
	$(PY) -m pip install -q --upgrade pip
	# torch first and alone: the pinned CPU wheel lies on this disk
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -r requirements.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	@touch $@

test: setup
	$(PY) -m pytest test $(PYTEST_ARGS)

demo: setup
	$(VENV)/bin/demo

# Both benchmarks measure afresh (a results folder of other sources would be refused anyway).
bench: setup
	rm -rf bench_out
	$(VENV)/bin/auv-planner bench --planners all,ablations --scenarios all --seeds 3 \
	    --out bench_out --docs docs --reference --readme README.md

# The same protocol on the shipped real bathymetry tile (NOAA ETOPO), tables only.
bench-etopo: setup
	rm -rf bench_out_etopo
	$(VENV)/bin/auv-planner bench --planners all,ablations --scenarios all --seeds 3 --terrain etopo \
	    --out bench_out_etopo --docs docs/etopo --no-figures

# The learned planners against their ablations on 50 held-out seabeds x 5 scenarios (paired
# bootstrap intervals): the model card's heldout section, docs/heldout.md and the README's block.
# Resumes from heldout_out/ when interrupted (refused after a source change: delete it then);
# WEIGHTS="a.pt b.pt c.pt" evaluates several, one per training seed; each file runs in the
# rows of its model (the hybrid's own hybrid_residual.pt in the hybrid's, a standalone
# st_transformer.pt in the standalone's) and CARD is the first file's card.
WEIGHTS ?= auv_planner_ros/data/st_transformer.pt
CARD ?= $(basename $(firstword $(WEIGHTS))).card.json
evaluate: setup
	$(VENV)/bin/auv-planner evaluate --weights $(WEIGHTS) --seabeds 50 --out heldout_out \
	    --card $(CARD) --docs docs/heldout.md --readme README.md

contract: setup
	$(PY) ../shared/checks/contract.py

clean:
	rm -rf build install log bench_out bench_out_etopo heldout_out .pytest_cache *.egg-info
