# Quick start: `make demo` and `make test`. Both create .venv when it is missing.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: setup test demo docs bench clean

setup: $(STAMP)

# torch first, pinned: 2.13.0 is a CPU build kept on this machine's disk; any other
# spec would download a multi-GB CUDA build.
$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: setup
	$(PY) -m pytest -q

# The main job on an embedded default: render a commissioning session for a demo train,
# calibrate it (intrinsics, pitch), show what the paper's approximation would cost, then
# range a rendered turnout sequence with the calibrated train and score it against truth.
# check-telephoto exits 3 on this rig: that is its finding, not a failure of the demo.
DEMO   := out/demo
TRAIN  := $(DEMO)/fleet/trains/DEMO-1.yaml
APRIL  := fleet_configs/targets/aprilgrid-6x6.yaml
demo: setup
	$(VENV)/bin/fleet validate
	$(VENV)/bin/fleet list
	rm -rf $(DEMO) && mkdir -p $(DEMO) && cp -r fleet_configs $(DEMO)/fleet
	$(VENV)/bin/fleet new DEMO-1 --stock mtr-m-train-twl --height-above-rail-m 3.5 --fleet $(DEMO)/fleet
	$(VENV)/bin/synth calib --target $(APRIL) --kind intrinsics --views 16 --bad-views 3 --seed 1 --out $(DEMO)/intrinsics
	$(VENV)/bin/synth calib --target $(APRIL) --kind plumb --views 8 --seed 2 --out $(DEMO)/plumb
	$(VENV)/bin/calib intrinsics $(DEMO)/intrinsics --target $(APRIL) --train-config $(TRAIN) --lens-mm 13.16 --pixel-um 4.46 --report $(DEMO)/report
	$(VENV)/bin/calib check-pitch $(DEMO)/plumb --target $(APRIL) --train-config $(TRAIN) --board plumb --write
	$(VENV)/bin/calib check-telephoto --train-config $(TRAIN) --plot $(DEMO)/telephoto.png || test $$? -eq 3
	$(VENV)/bin/synth scene --preset parallel --frames 10 --format jpg --train-config $(TRAIN) --out $(DEMO)/scene
	$(VENV)/bin/estimate run $(DEMO)/scene --train-config $(TRAIN) --out $(DEMO)/results.jsonl --annotate $(DEMO)/annotated
	$(VENV)/bin/estimate eval $(DEMO)/results.jsonl --truth $(DEMO)/scene/truth.jsonl
	$(VENV)/bin/fleet list --fleet $(DEMO)/fleet
	@echo "results: $(DEMO)/results.jsonl; annotated pictures: $(DEMO)/annotated/"

bench: setup
	$(PY) benchmarks/bench_camera.py
	$(PY) benchmarks/bench_render.py
	$(PY) benchmarks/bench_calib.py
	$(PY) benchmarks/bench_estimator.py

# Regenerate the docs that derive from code (checked by the test suite).
docs: setup
	$(VENV)/bin/fleet schema --markdown > docs/configuration-reference.md
	$(PY) -m sim.gallery docs/img

clean:
	rm -rf $(VENV) build *.egg-info
