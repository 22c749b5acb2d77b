# The two entry points of the README: `make run` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# `make run PORT=8123 HOST=0.0.0.0`
PORT   ?= 8000
HOST   ?= 127.0.0.1

.PHONY: run test test-fast lint docs install bench reproduce clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV) || { $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq python3-venv && $(PYTHON) -m venv $(VENV); }
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[service,client,dev,docs]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/armopt run --host $(HOST) --port $(PORT)

# The browser tests drive Debian's Chromium; install it when missing (root or sudo).
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

# The whole suite on every core (pytest-xdist; one kernel cache shared by the workers), then the
# documentation build and the lint: all of it gates CI.
JOBS ?= $(shell nproc)
test: $(STAMP)
	@command -v chromium >/dev/null 2>&1 || { $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq chromium >/dev/null; }
	$(BIN)/python -m pytest -q -n $(JOBS) --durations=15
	$(MAKE) --no-print-directory docs lint

# The quick loop: everything but the tests marked slow.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -n $(JOBS) -m "not slow"

# The documentation site, offline, into var/site/ (strict: a broken reference fails).
docs: $(STAMP)
	$(BIN)/mkdocs build --quiet

# Lint and format check of the whole tree, strict types of the packages (configured in
# pyproject.toml); part of `make test`.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/pip install --quiet -e '.[bench]'
	$(BIN)/python bench/solver_bench.py

reproduce: $(STAMP)
	$(BIN)/armopt reproduce

clean:
	rm -rf $(VENV) var .armopt-cache
