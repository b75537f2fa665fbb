# sketchmotion developer tasks. `make install` then `make test`.
PYTHON ?= python3
VENV ?= .venv
# torch is pinned here: on our machines torch==2.13.0 is a CPU wheel on local disk; elsewhere it is the
# normal PyPI build. Override e.g. `make install TORCH="torch==2.13.0 --index-url https://download.pytorch.org/whl/cu124"`.
TORCH ?= torch==2.13.0
BIN := $(VENV)/bin
PYTEST_ARGS ?=
# pytest-xdist workers of `make test` (auto = one per core; each runs torch on one thread, see tests/conftest.py)
WORKERS ?= auto

.PHONY: install test test-slow test-browser bench lint clean

install:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q $(TORCH)
	$(BIN)/python -m pip install -q -e ".[dev,ray]"

test:
	$(BIN)/python -m pytest -q -n $(WORKERS) --dist loadgroup $(PYTEST_ARGS)

test-slow:
	$(BIN)/python -m pytest -q -m slow $(PYTEST_ARGS)

test-browser:
	$(BIN)/python -m pytest -q -m browser $(PYTEST_ARGS)

bench:
	$(BIN)/python bench/raster.py
	$(BIN)/python bench/losses.py
	$(BIN)/python bench/target.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
