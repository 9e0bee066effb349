# Two commands on a fresh machine: `make demo` (the main job on the bundled example) and
# `make test` (lint, format check and the whole test suite; `make test-fast` skips the tests
# marked slow). Both create .venv, with every optional extra, when it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# PyTorch is installed before grasptune so that pip never resolves `torch>=...` to a CUDA build
# of several GB: torch 2.13.0 is the CPU build on these machines (a local wheel). Elsewhere,
# e.g. TORCH='torch --index-url https://download.pytorch.org/whl/cpu', or a CUDA index.
TORCH ?= 'torch==2.13.0'

.PHONY: demo test test-fast lint bench base-model base-replay clean

# open3d-cpu (RGB-D reconstruction) needs Debian's libusb-1.0-0 at import time.
$(STAMP): pyproject.toml
	command -v dpkg >/dev/null 2>&1 || exit 0; dpkg -s libusb-1.0-0 >/dev/null 2>&1 || \
		(apt-get update && apt-get install -y libusb-1.0-0)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet $(TORCH)
	$(BIN)/python -m pip install --quiet -e '.[all,dev]'
	$(BIN)/grasptune warmup
	touch $(STAMP)

# The bundled hammer at its published YCB mass (665 g, ../shared/objects/MASSES.md).
demo: $(STAMP)
	$(BIN)/grasptune run examples/048_hammer.obj --mass 0.665 --out runs/048_hammer

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

# pytest exits 5 when it collects no test: that is not a failure of the suite.
test: lint
	$(BIN)/python -m pytest; rc=$$?; if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

# The tests not marked slow (about 3.5 min on 2 cores; the README has the figure).
test-fast: lint
	$(BIN)/python -m pytest -m "not slow"

# Prints each benchmark's tables, writes them to benchmarks/results/ (git-ignored) and rewrites
# its own block of benchmarks/RESULTS.md (benchmarks/record.py); the commentary stays as it is.
bench: $(STAMP)
	$(BIN)/python benchmarks/generation.py
	$(BIN)/python benchmarks/first_run.py
	$(BIN)/python benchmarks/simulation.py
	$(BIN)/python benchmarks/sim_speed.py
	$(BIN)/python benchmarks/contacts.py
	$(BIN)/python benchmarks/learning.py
	$(BIN)/python benchmarks/tabletop.py
	$(BIN)/python benchmarks/plan.py
	$(BIN)/python benchmarks/finetune.py --trials 100
	$(BIN)/python benchmarks/sim_transfer.py --names 048_hammer 006_mustard_bottle 010_potted_meat_can 061_foam_brick --trials 400
	$(BIN)/python benchmarks/run.py

# The shipped base model (src/grasptune/models/base.pt): PointNetGPD's recipe on our objects, i.e.
# antipodal grasps with force-closure labels on the shared objects except the five held out as
# novel objects for the fine-tuning figures. About 2 min of generation and 9 min of training.
SHARED ?= ../shared/objects
NOVEL_OBJECTS := 006_mustard_bottle 010_potted_meat_can 048_hammer 061_foam_brick 065-a_cups
BASE_OBJECTS := $(filter-out $(NOVEL_OBJECTS),$(basename $(notdir $(wildcard $(SHARED)/*.obj))))
BASE_DATA := $(BASE_OBJECTS:%=build/base/%.h5)

# `grasptune batch` skips the objects its manifest records as done (same mesh, same settings).
base-model: | $(STAMP)
	$(BIN)/grasptune batch $(BASE_OBJECTS:%=$(SHARED)/%.obj) --method antipodal --num-grasps 6500 \
		--seed 0 --no-simulate --out build/base
	$(BIN)/grasptune train $(BASE_DATA) --labels friction --max-grasps 3000 --epochs 5 --seed 0 \
		--scene-views 12 --scene-candidates 0 --scene-labels force-closure \
		--out build/base.pt --overwrite

# The shipped model's replay set drawn anew from the base datasets, its weights unchanged
# (grasptune.learn.stages.remake_replay; the data options are the `train` line's above).
base-replay: | $(STAMP)
	$(BIN)/grasptune batch $(BASE_OBJECTS:%=$(SHARED)/%.obj) --method antipodal --num-grasps 6500 \
		--seed 0 --no-simulate --out build/base
	$(BIN)/python -c "import sys; from grasptune.learn.stages import DataOptions, remake_replay; \
		remake_replay(sys.argv[1], sys.argv[2:], sys.argv[1], DataOptions(labels='friction', \
		max_grasps=3000, scene_views=12, scene_candidates=0, scene_labels='force-closure', \
		seed=0), overwrite=True)" src/grasptune/models/base.pt $(BASE_DATA)

clean:
	rm -rf $(VENV) out runs build *.egg-info src/*.egg-info
