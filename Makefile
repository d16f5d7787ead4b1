# One entry point for people, pre-commit and CI.
#   make demo         - 3 laps of the point pusher on the built-in plant and on MuJoCo: plots, MCAP logs,
#                       metrics tables in out/ (under 2 minutes after the build)
#   make experiments  - the full set: 7 laps of both pushers on the square and of the point pusher on the
#                       disk, on both plants (`pushpy demo --full`)
#   make test         - Rust and Python test suites, the import layers, the wheel in a fresh venv
#   make node         - the controller node, target/release/pushpy-node (`pushpy serve`)
#   make lint / fmt / bench / bench-node
# Dependencies come from pyproject.toml only: `dependencies` and the extras
# (mujoco for the demo; mujoco, train, ref, node, test, dev for the tests and lint).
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

DEMO_EXTRAS := mujoco
TEST_EXTRAS := mujoco train ref node test dev
# The requirement lines of pyproject.toml's dependencies and of the extras given as arguments.
PYPROJECT_DEPS := $(PY) -c 'import sys, tomllib; p = tomllib.load(open("pyproject.toml", "rb"))["project"]; \
	print("\n".join(p["dependencies"] + [d for e in sys.argv[1:] for d in p["optional-dependencies"][e]]))'

.PHONY: demo experiments test test-rust test-python lint-imports lint fmt bench develop node node-debug bench-node clean

$(VENV)/.venv:
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip 'maturin>=1.5,<2'
	touch $@

$(VENV)/.demo-deps: pyproject.toml $(VENV)/.venv
	$(PYPROJECT_DEPS) $(DEMO_EXTRAS) > $(VENV)/demo-requirements.txt
	$(PIP) install -q -r $(VENV)/demo-requirements.txt
	touch $@

$(VENV)/.test-deps: pyproject.toml $(VENV)/.demo-deps
	$(PYPROJECT_DEPS) $(TEST_EXTRAS) > $(VENV)/test-requirements.txt
	$(PIP) install -q -r $(VENV)/test-requirements.txt
	touch $@

# The extension is always built in release mode: the tests call the solvers thousands of times.
$(VENV)/.native: $(VENV)/.demo-deps $(NATIVE_SRC)
	$(VENV)/bin/maturin develop --release --quiet
	touch $@

develop: $(VENV)/.native

# The controller node (`pushpy serve`, docs/node.md): target/release/pushpy-node.
node:
	cargo build --release -p pushnode

# The tests run the debug build that `cargo test` makes for the node's integration tests
# (target/debug/pushpy-node), with the same command: a plain `cargo build -p pushnode`
# resolves other features (no dev-dependencies) and rebuilt the network stack, 5 min on
# 2 cores. After `make test-rust` this is a no-op.
node-debug:
	cargo test -q --workspace --exclude pushpy --no-run

demo: $(VENV)/.native
	$(PY) -m pushpy.cli demo --out out

experiments: $(VENV)/.native
	$(PY) -m pushpy.cli demo --full --out out

test: test-rust test-python

test-rust:
	cargo test --workspace --exclude pushpy

# The Python import layers of pyproject.toml's [tool.importlinter] (one-way: no module imports
# one above it).
lint-imports: $(VENV)/.test-deps $(VENV)/.native
	$(VENV)/bin/lint-imports --no-cache

# On every core (pytest-xdist), then the tests that keep real-time deadlines alone.
test-python: lint-imports node-debug
	PUSHPY_NODE=$(abspath target/debug/pushpy-node) $(PY) -m pytest -q -n auto -m "not realtime"
	PUSHPY_NODE=$(abspath target/debug/pushpy-node) $(PY) -m pytest -q -p no:xdist -m realtime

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

# The node against robot-sim on loopback, side by side with Sim (docs/node.md; ~10 min).
bench-node: $(VENV)/.test-deps $(VENV)/.native node
	PUSHPY_NODE=$(abspath target/release/pushpy-node) $(PY) -m pushpy.node.bench --laps 2
	PUSHPY_NODE=$(abspath target/release/pushpy-node) $(PY) -m pushpy.node.bench --jitter

clean:
	rm -rf target $(VENV) out
