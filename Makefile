# vegbake developer targets. `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.vegbake-installed
NODEVAL := node_modules/gltf-validator/package.json

.PHONY: install demo test bench screenshots validator clean

$(BIN)/python:
	$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "vegbake needs Python >= 3.11"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[test,bench,viewer]'
	touch $(STAMP)

install: $(STAMP)

$(NODEVAL): package.json package-lock.json
	npm ci --no-audit --no-fund --silent
	touch $(NODEVAL)

validator: $(NODEVAL)

demo: $(STAMP)
	$(BIN)/vegbake example examples/tree.obj --preset demo
	$(BIN)/vegbake build examples/tree.obj -o out/tree.glb
	$(BIN)/vegbake inspect out/tree.glb

test: $(STAMP) $(NODEVAL)
	$(BIN)/python -m pytest -q

bench: $(STAMP) $(NODEVAL)
	$(BIN)/python bench/bench_build.py
	$(BIN)/python bench/bench_ao.py
	$(BIN)/python bench/bench_hl2.py
	$(BIN)/python bench/bench_render.py

clean:
	rm -rf out build .pytest_cache
