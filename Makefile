# Motion Workbench — set-up, data, database, notebooks and tests.
#   make lab     set up, fetch the data, build the database, open JupyterLab on notebooks/
#   make test    set up, lint (ruff + mypy) and run every test (unit, real data, notebooks, browser)
# Variables: PYTHON (interpreter to build the venv from), MOCAP (local mirror of the data),
# DATA (fetched data), DB (database folder), LAB=0 (stop after the build, e.g. in CI).

PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
MOCAP  ?= ../shared/mocap
DATA   ?= data
DB     ?= db
LAB    ?= 1
PORT   ?= 8888
PYTEST_ARGS ?=

.PHONY: lab setup browser data build lint test test-fast bench clean

lab: build
ifeq ($(LAB),1)
	$(BIN)/jupyter lab --notebook-dir=notebooks --port=$(PORT) --no-browser $(if $(filter 0,$(shell id -u)),--allow-root,)
else
	@echo "database ready in $(DB)/ (LAB=0: not starting JupyterLab)"
endif

$(BIN)/workbench: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,bench,scale]"
	touch $@

setup: $(BIN)/workbench

# Chromium for the browser tests (Debian package; playwright drives it, never downloads one).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	  else echo "chromium missing: run 'sudo apt-get install chromium' for the browser tests"; fi; }

data: setup
	@if [ -d "$(MOCAP)" ]; then $(BIN)/workbench data fetch --from "$(MOCAP)" --dest "$(DATA)"; \
	else $(BIN)/workbench data fetch --dest "$(DATA)"; fi

build: data
	$(BIN)/workbench build --data "$(DATA)" --db "$(DB)" --report "$(DB)/build_report.json"

# Static checks (config in pyproject.toml): ruff on code, tests, benchmarks and tools; mypy on workbench/.
lint: setup
	$(BIN)/ruff check workbench tests benchmarks tools
	$(BIN)/mypy

test: setup browser lint
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

test-fast: setup
	$(BIN)/python -m pytest -q -m "not browser and not notebook" $(PYTEST_ARGS)

bench: setup
	$(BIN)/python benchmarks/bench_io.py
	$(BIN)/python benchmarks/bench_retrieval.py
	$(BIN)/python benchmarks/bench_quality.py
	$(BIN)/python benchmarks/bench_build.py

clean:
	rm -rf $(DB) .pytest_cache
