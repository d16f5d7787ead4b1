# One entry point for people, pre-commit and CI.
#   make demo   - 7 simulated laps with the shipped models: plots, MCAP log, metrics table in out/
#   make test   - Rust and Python test suites
#   make lint / fmt / bench
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
export VIRTUAL_ENV := $(abspath $(VENV))
export PATH := $(abspath $(VENV))/bin:$(PATH)
export CARGO_TERM_COLOR := never
# Ray must not phone home (the machines have no internet) nor start a dashboard.
export RAY_USAGE_STATS_ENABLED := 0

NATIVE_SRC := $(shell find crates -name '*.rs' -o -name Cargo.toml) Cargo.toml pyproject.toml

.PHONY: demo test test-rust test-python lint fmt bench develop clean venv-test

$(VENV)/.demo-deps: requirements/demo.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -r requirements/demo.txt
	touch $@

$(VENV)/.test-deps: requirements/test.txt requirements/demo.txt $(VENV)/.demo-deps
	$(PIP) install -q -r requirements/test.txt
	touch $@

# The extension is always built in release mode: the tests call the solvers thousands of times.
$(VENV)/.native: $(VENV)/.demo-deps $(NATIVE_SRC)
	$(VENV)/bin/maturin develop --release --quiet
	touch $@

develop: $(VENV)/.native

demo: $(VENV)/.native
	$(PY) -m pushpy.cli demo --out out

test: test-rust test-python

test-rust:
	cargo test --workspace --exclude pushpy

test-python: $(VENV)/.test-deps $(VENV)/.native
	$(PY) -m pytest -q

lint: $(VENV)/.test-deps
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -- -D warnings
	$(VENV)/bin/ruff check python tests
	$(VENV)/bin/ruff format --check python tests
	$(VENV)/bin/mypy

fmt: $(VENV)/.test-deps
	cargo fmt --all
	$(VENV)/bin/ruff format python tests
	$(VENV)/bin/ruff check --fix python tests

bench: $(VENV)/.test-deps $(VENV)/.native
	cargo bench -p pushcore
	cargo run --release -q -p pushcore --example hybrid_bench -- 200
	$(PY) python/pushpy/bench.py

clean:
	rm -rf target $(VENV) out
