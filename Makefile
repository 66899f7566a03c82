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

demo: setup
	$(VENV)/bin/fleet validate
	$(VENV)/bin/fleet list
	$(VENV)/bin/synth scene --preset parallel --frames 3 --out out/demo/scene
	$(VENV)/bin/synth calib --target fleet_configs/targets/checkerboard-9x6.yaml --kind plumb --views 2 --out out/demo/plumb

bench: setup
	$(PY) benchmarks/bench_camera.py
	$(PY) benchmarks/bench_render.py

# Regenerate the docs that derive from code (checked by the test suite).
docs: setup
	$(VENV)/bin/fleet schema --markdown > docs/configuration-reference.md
	$(PY) -m sim.gallery docs/img

clean:
	rm -rf $(VENV) build *.egg-info
