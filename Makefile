# vegbake developer targets. `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.vegbake-installed
NODEVAL := node_modules/gltf-validator/package.json

.PHONY: install demo test bench screenshots validator bpy clean
SHOTS := build/screenshots

$(BIN)/python:
	$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "vegbake needs Python >= 3.11"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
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
$(BPY_STAMP):
	$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), "bpy 4.2 needs Python 3.11"'
	$(PYTHON) -m venv $(BPY_VENV)
	$(BPY_VENV)/bin/python -m pip install -q bpy==4.2.0
	touch $(BPY_STAMP)

bpy: $(BPY_STAMP)

demo: $(STAMP)
	$(BIN)/vegbake example examples/tree.obj --preset demo
	$(BIN)/vegbake build examples/tree.obj -o out/tree.glb
	$(BIN)/vegbake inspect out/tree.glb

test: $(STAMP) $(NODEVAL) $(BPY_STAMP)
	VEGBAKE_BPY=$(BPY_VENV)/bin/python $(BIN)/python -m pytest -q

$(SHOTS)/paper.glb: $(STAMP)
	mkdir -p $(SHOTS)
	$(BIN)/vegbake example $(SHOTS)/paper.obj --preset paper -q
	$(BIN)/vegbake build $(SHOTS)/paper.obj -o $(SHOTS)/paper.glb --leaf-size 256 --ao-rays 16 -q

bench: $(STAMP) $(NODEVAL) $(SHOTS)/paper.glb
	$(BIN)/python bench/bench_build.py
	$(BIN)/python bench/bench_ao.py
	$(BIN)/python bench/bench_hl2.py
	$(BIN)/python bench/bench_batch.py
	$(BIN)/python bench/bench_render.py --glb $(SHOTS)/paper.glb
	$(BIN)/python bench/bench_lod.py
	$(BIN)/python bench/report.py

VIEW = $(BIN)/vegbake view $(SHOTS)/paper.glb --time 2
BACKLIT = --size 640x480 --sun-elevation 18 --sun-azimuth 200 --zoom 1.4 --camera-elevation 12

screenshots: $(SHOTS)/paper.glb   ## re-render docs/screenshots (about 1 min on llvmpipe)
	mkdir -p docs/screenshots
	$(VIEW) --screenshot docs/screenshots/tree.png  # the default camera, sun and size
	$(VIEW) --screenshot docs/screenshots/backlit.png $(BACKLIT)
	$(VIEW) --screenshot docs/screenshots/backlit_no_translucency.png $(BACKLIT) --no-translucency

clean:
	rm -rf out build .pytest_cache
