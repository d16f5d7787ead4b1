# One entry point for people, pre-commit and CI.
#   make demo         - 3 laps of the point pusher on the built-in plant and on MuJoCo: plots, MCAP logs,
#                       metrics tables in out/ (under 2 minutes after the build)
#   make experiments  - the full set: 7 laps of both pushers on the square and of the point pusher on the
#                       disk, on both plants (`pushpy demo --full`)
#   make test         - Rust and Python test suites, the import layers, the wheel in a fresh venv
#   make node         - the controller node, target/release/pushpy-node (`pushpy serve`)
#   make lint / fmt / bench / bench-node
# Dependencies come from pyproject.toml only: `dependencies` and the extras
# (mujoco for the demo; mujoco, train, ref, node, pusht, test, dev for the tests and lint). The node
# extra's pushpy-node is this tree's own build (target/release/pushpy-node), not installed.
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
TEST_EXTRAS := mujoco train ref node pusht test dev
# The requirement lines of pyproject.toml's dependencies and of the extras given as arguments
# (tomllib from Python 3.11, pip's own tomli before).
PYPROJECT_DEPS := $(PY) -c 'import sys; \
	exec("try: import tomllib\nexcept ImportError: from pip._vendor import tomli as tomllib"); \
	p = tomllib.load(open("pyproject.toml", "rb"))["project"]; \
	reqs = p["dependencies"] + [d for e in sys.argv[1:] for d in p["optional-dependencies"][e]]; \
	print("\n".join(r for r in reqs if not r.startswith("pushpy-node")))'
# The interpreter must satisfy pyproject.toml's requires-python (checked before the venv exists).
REQUIRES_PYTHON := $(shell sed -n 's/^requires-python = ">=\([0-9.]*\)"/\1/p' pyproject.toml)

.PHONY: demo experiments test test-rust test-python lint-imports stubtest lint fmt bench develop node node-test bench-node clean

$(VENV)/.venv:
	@$(PYTHON) -c 'import sys; need = tuple(map(int, "$(REQUIRES_PYTHON)".split("."))); \
		sys.exit(0 if sys.version_info[:2] >= need else \
		f"pushpy needs Python >= $(REQUIRES_PYTHON) (pyproject.toml), $(PYTHON) is {sys.version.split()[0]}: make PYTHON=python3.X")'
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

# The controller node (`pushpy serve`, docs/node.md): target/release/pushpy-node. The Python
# tests run this build too.
node:
	cargo build --release -p pushnode

demo: $(VENV)/.native
	$(PY) -m pushpy.cli demo --out out

experiments: $(VENV)/.native
	$(PY) -m pushpy.cli demo --full --out out

# The virtual environment's install (network and disk) runs beside the Rust suites (CPU).
test:
	$(MAKE) -j2 test-rust $(VENV)/.test-deps
	$(MAKE) test-python

# Every Rust suite in the release profile: one build of the dependencies (the network stack
# included) serves the core's tests, the node's tests and the node binary the Python tests run
# (target/release/pushpy-node, built by this command for the node's integration tests).
test-rust:
	cargo test --release --workspace --exclude pushpy

# The node as `make test-rust` builds it (a no-op after it): `cargo build -p pushnode` alone
# resolves the features without the core's dev-dependencies and would build the network
# stack a second time.
node-test:
	cargo test -q --release --workspace --exclude pushpy --no-run

# The Python import layers of pyproject.toml's [tool.importlinter] (one-way: no module imports
# one above it).
lint-imports: $(VENV)/.test-deps $(VENV)/.native
	$(VENV)/bin/lint-imports --no-cache

# The hand-written stubs of the extension (python/pushpy/_native.pyi) against the built module.
stubtest: $(VENV)/.test-deps $(VENV)/.native
	$(PY) -m mypy.stubtest pushpy._native

# On every core (pytest-xdist), then the tests that keep real-time deadlines alone, with the
# release node.
test-python: lint-imports stubtest node-test
	PUSHPY_NODE=$(abspath target/release/pushpy-node) $(PY) -m pytest -q -n auto --dist loadgroup -m "not realtime"
	PUSHPY_NODE=$(abspath target/release/pushpy-node) $(PY) -m pytest -q -p no:xdist -m realtime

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

# Each benchmark prints the machine it ran on (CPU model, cores) beside its numbers.
bench: $(VENV)/.test-deps $(VENV)/.native
	@echo "machine: $$(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1), $$(nproc) cores"
	cargo bench -p pushcore
	cargo run --release -q -p pushcore --example hybrid_bench -- 200
	$(PY) python/pushpy/bench.py

# The node against robot-sim on loopback, side by side with Sim (docs/node.md; ~10 min).
bench-node: $(VENV)/.test-deps $(VENV)/.native node
	@echo "machine: $$(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1), $$(nproc) cores"
	PUSHPY_NODE=$(abspath target/release/pushpy-node) $(PY) -m pushpy.node.bench --laps 2
	PUSHPY_NODE=$(abspath target/release/pushpy-node) $(PY) -m pushpy.node.bench --jitter

clean:
	rm -rf target $(VENV) out
