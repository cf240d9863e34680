# vegbake developer targets. `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.vegbake-installed
NODEVAL := node_modules/gltf-validator/package.json

.PHONY: install demo test bench bench-peers screenshots validator bpy bpy-skip clean
SHOTS := build/screenshots

$(BIN)/python:
	$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "vegbake needs Python >= 3.11"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(STAMP): pyproject.toml setup.py vegbake/bake/ao/_embree3.c | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[test,bench,viewer,batch]'
	touch $(STAMP)

install: $(STAMP)

$(NODEVAL): package.json package-lock.json
	npm ci --no-audit --no-fund --silent
	touch $(NODEVAL)

validator: $(NODEVAL)

# Blender 4.2 as a Python module (PyPI bpy, ~520 MB) in a venv of its own, cached across runs
# and clones; tests/test_blender.py finds it through VEGBAKE_BPY.
BPY_VENV  ?= $(HOME)/.cache/vegbake/bpy-4.2
BPY_STAMP := $(BPY_VENV)/.vegbake-bpy-4.2.0
# bpy 4.2 wheels exist for CPython 3.11 only; BPY_PYTHON=python3.11 builds its venv when
# PYTHON is another version.
BPY_PYTHON ?= $(PYTHON)
BPY_PYVER := $(shell $(BPY_PYTHON) -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)
$(BPY_STAMP):
	$(BPY_PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), "bpy 4.2 needs Python 3.11"'
	$(BPY_PYTHON) -m venv $(BPY_VENV)
	$(BPY_VENV)/bin/python -m pip install -q bpy==4.2.0
	touch $(BPY_STAMP)

bpy: $(BPY_STAMP)

# What `make test` needs for the Blender tests: the bpy venv when it exists or can be made
# (Python 3.11); otherwise they are skipped with the reason printed (tests/consumers.py
# skips them too), unless CI requires them (VEGBAKE_REQUIRE_CONSUMERS=1, .ci/run).
ifneq ($(wildcard $(BPY_STAMP)),)
TEST_BPY := $(BPY_STAMP)
else ifeq ($(BPY_PYVER),3.11)
TEST_BPY := $(BPY_STAMP)
else
TEST_BPY := bpy-skip
endif

bpy-skip:
	@if [ "$$VEGBAKE_REQUIRE_CONSUMERS" = "1" ]; then \
		echo "make: bpy 4.2 needs Python 3.11, $(BPY_PYTHON) is $(or $(BPY_PYVER),missing), and VEGBAKE_REQUIRE_CONSUMERS=1 requires the Blender tests (pass BPY_PYTHON=python3.11)" >&2; \
		exit 1; fi
	@echo "make: skipping the Blender tests: bpy 4.2 needs Python 3.11 and $(BPY_PYTHON) is $(or $(BPY_PYVER),missing) (make test BPY_PYTHON=python3.11 runs them)"

demo: $(STAMP)
	$(BIN)/vegbake example examples/tree.obj --preset demo
	$(BIN)/vegbake build examples/tree.obj -o out/tree.glb
	$(BIN)/vegbake inspect out/tree.glb

test: $(STAMP) $(NODEVAL) $(TEST_BPY)
	VEGBAKE_BPY=$(BPY_VENV)/bin/python $(BIN)/python -m pytest -q

$(SHOTS)/paper.glb: $(STAMP)
	mkdir -p $(SHOTS)
	$(BIN)/vegbake example $(SHOTS)/paper.obj --preset paper -q
	$(BIN)/vegbake build $(SHOTS)/paper.obj -o $(SHOTS)/paper.glb --leaf-size 512 --ao-rays 16 -q

bench: $(STAMP) $(NODEVAL) $(SHOTS)/paper.glb
	$(BIN)/python bench/bench_build.py
	$(BIN)/python bench/bench_ao.py
	$(BIN)/python bench/bench_ao_speed.py
	$(BIN)/python bench/bench_ao_query.py --perf
	$(BIN)/python bench/bench_ao_levers.py
	$(BIN)/python bench/bench_ao_pilot.py --bake
	$(BIN)/python bench/bench_ao_cv.py
	$(BIN)/python bench/bench_ao_bounce.py
	$(BIN)/python bench/bench_ao_cards.py
	$(BIN)/python bench/bench_speed.py
	$(BIN)/python bench/bench_bigtree.py
	$(BIN)/python bench/bench_bigtree.py --no-conifer --lods 1 --json bench/bigtree_cpu.json
	$(BIN)/python bench/bench_cores.py --batch
	$(BIN)/python bench/bench_hl2.py
	$(BIN)/python bench/bench_batch.py
	$(BIN)/python bench/bench_cache.py
	$(BIN)/python bench/speed_charts.py
	$(BIN)/python bench/bench_render.py --glb $(SHOTS)/paper.glb
	$(BIN)/python bench/bench_look.py
	$(BIN)/python bench/bench_wind.py --glb $(SHOTS)/paper.glb
	$(BIN)/python bench/bench_wind_shape.py
	$(BIN)/python bench/bench_lod.py
	$(BIN)/python bench/bench_hierarchy.py
	$(BIN)/python bench/report.py

bench-peers: $(STAMP) $(NODEVAL)  ## AO peers only: plain embreex lattice loop + Blender Cycles (skipped if absent)
	$(BIN)/python bench/bench_ao.py --peers-only

PRESETS := small bush conifer demo paper

$(SHOTS)/presets/%.glb: $(STAMP)
	mkdir -p $(SHOTS)/presets
	$(BIN)/vegbake example $(SHOTS)/presets/$*.obj --preset $* -q
	$(BIN)/vegbake build $(SHOTS)/presets/$*.obj -o $@ --leaf-size 128 --ao-rays 8 -q

# re-render docs/screenshots: the tree, the translucency strip, one leaf against the sun, the
# wind strip, every preset (about 2 min on llvmpipe)
screenshots: $(SHOTS)/paper.glb $(PRESETS:%=$(SHOTS)/presets/%.glb)
	$(BIN)/python tools/screenshots.py $(SHOTS)/paper.glb --out docs/screenshots \
		--presets $(SHOTS)/presets

clean:
	rm -rf out build .pytest_cache
