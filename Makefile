# simshear: every target works as the first command on a fresh clone (it builds .venv when needed).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
CORE   := $(VENV)/.core
STAMP  := $(VENV)/.installed
OUT    ?= out
PYTEST_ARGS ?=

.PHONY: install install-core install-extras install-paraview install-chromium test test-all test-slow run lint bench docs docs-serve clean

# The environment is rebuilt when pyproject.toml changes (the stamps are older than it). Two stages:
# simshear and what it needs to run (make run, make bench: about 13 s of pip on a fresh clone), then the
# developer's tools and the optional executors and tables (make test, lint, docs: 18 s more).
#
# The packages' byte-code, on every core (pip's own byte-compile uses one): written even where
# PYTHONDONTWRITEBYTECODE is set (as on the development machine), without which every process would
# compile numpy, numba and matplotlib from source again (the fast suite took 388 s instead of 338).
# A file that does not compile (some packages ship Python 2 examples) is skipped, as pip skips it.
# $(call compileall,JOBS): JOBS 1 beside the kernel compile (which takes the other core), 0 every core.
compileall = $(BIN)/python -m compileall -q -j $(1) $(VENV)/lib >/dev/null 2>&1 || true

$(CORE): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --no-compile -e .
	@# compile the serial kernel once into numba's cache (simshear/core/__pycache__, about 8 s), so that
	@# the first `make run` or `simshear run` loads it (0.2 s) instead of compiling; meanwhile, on the
	@# other core, the packages' byte-code (what pip does on one core first, 5-9 s, unless --no-compile)
	($(call compileall,1)) & \
	  $(BIN)/python -c "from simshear.engine import warmup; print(f'numba kernels compiled in {warmup(1):.1f} s')" \
	  && wait
	touch $(CORE)

$(STAMP): $(CORE)
	$(BIN)/python -m pip install --quiet --no-compile -e '.[dev,dask,api,docs]'
	$(call compileall,0)
	touch $(STAMP)

install-core: $(CORE)

install: $(STAMP)

# Optional extras (movies, exports) and the readers that the tests open the exports with. Each step is
# skipped when already done, so CI and developers can run it every time.
EXTRAS := $(VENV)/.extras
$(EXTRAS): $(STAMP)
	$(BIN)/python -m pip install --quiet --no-compile -e '.[dev,dask,api,docs,render,export,readers]'
	$(call compileall,0)
	touch $(EXTRAS)

install-extras: $(EXTRAS)

# ParaView's pvpython (Debian), and Xvfb: Debian's pvpython renders through GLX only, so offscreen
# rendering still needs an X display. Needs root (CI runs as root); elsewhere it says what to run.
install-paraview:
	@if command -v pvpython >/dev/null && command -v Xvfb >/dev/null; then \
	  echo "pvpython and Xvfb present"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
	    paraview python3-paraview xvfb xauth; \
	else \
	  echo "install-paraview: not root; run: sudo apt-get install --no-install-recommends paraview python3-paraview xvfb xauth"; \
	fi

# Debian's Chromium, for the test that opens the built documentation in a headless browser
# (tests/test_docs_browser.py). Needs root (CI runs as root); elsewhere it says what to run.
install-chromium:
	@if command -v chromium >/dev/null; then \
	  echo "chromium present"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends chromium; \
	else \
	  echo "install-chromium: not root; run: sudo apt-get install --no-install-recommends chromium"; \
	fi

# The documentation site from docs/ into site/: warnings are errors (mkdocs --strict: broken links and
# anchors between pages, pages missing from the nav), then every link and image of the built HTML is
# checked (scripts/check_links.py; links to other sites are listed, not fetched: CI has no network).
SITE ?= site
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --clean --site-dir $(SITE)
	$(BIN)/python scripts/check_links.py $(SITE)

docs-serve: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

# Fast suite (a few minutes on 2 cores); slow validation runs are marked `slow`.
# The tests write byte-code even where PYTHONDONTWRITEBYTECODE is set (as on the development machine):
# without it, each test worker compiles simshear's modules and rewrites the asserts of every test module
# again (pytest keeps them in __pycache__; collection takes 7 s of CPU per worker instead of 2), and every
# `simshear` the tests start compiles the modules it imports (0.2 s of its 1.2 s of imports).
PYTEST := PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest

test: $(STAMP)
	$(PYTEST) -m "not slow" -n 2 --dist worksteal $(PYTEST_ARGS)

test-slow: $(STAMP)
	$(PYTEST) -m slow -n 2 --dist worksteal $(PYTEST_ARGS)

test-all: $(STAMP)
	$(PYTEST) -n 2 --dist worksteal $(PYTEST_ARGS)

# The paper's dense test end to end: run, then analyse (a rerun replaces out/oda_dense.h5, kept until
# the new run has written its first data).
run: $(CORE)
	mkdir -p $(OUT)
	$(BIN)/simshear run configs/oda_dense.yaml -o $(OUT)/oda_dense.h5 --overwrite
	$(BIN)/simshear analyze $(OUT)/oda_dense.h5 -o $(OUT)/oda_dense

lint: $(STAMP)
	$(BIN)/ruff check simshear tests scripts
	$(BIN)/ruff format --check simshear tests scripts

bench: $(CORE)
	$(BIN)/python scripts/bench_core.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache build *.egg-info site
