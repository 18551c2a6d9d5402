# Two entry points: `make demo` (the main job) and `make test`.
# Each creates .venv when it is missing and installs the package into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
CKSUM := $(shell cat pyproject.toml | cksum | cut -d' ' -f1)
STAMP := $(VENV)/.installed-$(CKSUM)
# make demo needs no test tools: its own stamp, satisfied by a test install too
RUN_STAMP := $(VENV)/.installed-run-$(CKSUM)

# make test uses both cores: two pytest-xdist workers, each test file in one worker (a file's
# module fixtures run once; its tests mostly share compiled kernels), the costliest files
# first (tests/conftest.py, SLOW_FIRST; --no-loadscope-reorder keeps that order).
# PYTEST_WORKERS= runs serially.
PYTEST_WORKERS ?= -n 2 --dist loadfile --no-loadscope-reorder

.PHONY: demo test lint format bench clean clean-cache

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(RUN_STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e .
	@find $(VENV) -maxdepth 1 -name '.installed-*' ! -name '*-$(CKSUM)' -delete
	@touch $(RUN_STAMP)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[test]"
	@find $(VENV) -maxdepth 1 -name '.installed-*' ! -name '*-$(CKSUM)' -delete
	@touch $(STAMP) $(RUN_STAMP)

demo: $(RUN_STAMP)
	$(BIN)/quadafc study --out results

test: $(STAMP)
	$(BIN)/ruff check quadafc tests benchmarks docs/scripts examples
	$(BIN)/ruff format --check quadafc tests benchmarks docs/scripts examples
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q --durations=15 $(PYTEST_WORKERS)

lint: $(STAMP)
	$(BIN)/ruff check quadafc tests benchmarks

format: $(STAMP)
	$(BIN)/ruff format quadafc tests benchmarks docs/scripts examples
	$(BIN)/ruff check --fix quadafc tests benchmarks docs/scripts examples

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_engine.py
	$(BIN)/python benchmarks/bench_sweep.py
	$(BIN)/python benchmarks/bench_pipeline.py
	$(BIN)/python benchmarks/bench_tune.py
	$(BIN)/python benchmarks/bench_c_step.py

clean:
	rm -rf $(VENV) results build *.egg-info

# Compiled kernels live in generated modules whose names carry a hash of the sources they
# compose (quadafc/_jit.py), so edits never reuse stale code; this removes all of them.
clean-cache:
	rm -rf "$${QUADAFC_CACHE_DIR:-$${XDG_CACHE_HOME:-$$HOME/.cache}/quadafc}"
	find quadafc -name '*.nbi' -delete -o -name '*.nbc' -delete
