# The two entry points of the README: `make run` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# `make run PORT=8123 HOST=0.0.0.0`
PORT   ?= 8000
HOST   ?= 127.0.0.1

.PHONY: run test lint install bench reproduce clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV) || { $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq python3-venv && $(PYTHON) -m venv $(VENV); }
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[service,client,dev]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/armopt run --host $(HOST) --port $(PORT)

# The browser tests drive Debian's Chromium; install it when missing (root or sudo).
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

test: $(STAMP)
	@command -v chromium >/dev/null 2>&1 || { $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq chromium >/dev/null; }
	$(BIN)/python -m pytest -q
	$(MAKE) --no-print-directory lint

# Lint, format check and types of the packages (configured in pyproject.toml); part of `make test`.
lint: $(STAMP)
	$(BIN)/ruff check solver service
	$(BIN)/ruff format --check solver service
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/pip install --quiet -e '.[bench]'
	$(BIN)/python bench/solver_bench.py

reproduce: $(STAMP)
	$(BIN)/armopt reproduce

clean:
	rm -rf $(VENV) var .armopt-cache
