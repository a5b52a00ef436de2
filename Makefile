# simshear: every target works as the first command on a fresh clone (it builds .venv when needed).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out
PYTEST_ARGS ?=

.PHONY: install test test-all test-slow run lint bench clean

# The environment is rebuilt when pyproject.toml changes (the stamp is older than it).
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,dask]'
	touch $(STAMP)

install: $(STAMP)

# Fast suite (a few minutes on 2 cores); slow validation runs are marked `slow`.
test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow" -n 2 $(PYTEST_ARGS)

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow -n 2 $(PYTEST_ARGS)

test-all: $(STAMP)
	$(BIN)/python -m pytest -n 2 $(PYTEST_ARGS)

# The paper's dense test end to end: run, then analyse.
run: $(STAMP)
	mkdir -p $(OUT)
	$(BIN)/simshear run configs/oda_dense.yaml -o $(OUT)/oda_dense.h5
	$(BIN)/simshear analyze $(OUT)/oda_dense.h5 -o $(OUT)/oda_dense

lint: $(STAMP)
	$(BIN)/ruff check simshear tests scripts
	$(BIN)/ruff format --check simshear tests scripts

bench: $(STAMP)
	$(BIN)/python scripts/bench_core.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache build *.egg-info
