"""``pushpy serve``: the controller node's configuration from the command line, and the
``pushpy-node`` binary that runs it (docs/node.md).

The configuration is the node's one JSON document (``pushpy-node --print-config`` prints
its defaults); this module fills it in the way ``pushpy laps`` resolves a run: the shipped
model of the pusher and slider, the real-time search's budget and hint for ``miqp``, the
estimator's noise from the sensing it expects.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pushpy.laps.config import SEARCH_BUDGET_SHARE
from pushpy.shipped import model_path
from pushpy.sliders import make_pusher, slider_name

#: The slider's workspace of a goal unless configured (the node's ``DEFAULT_WORKSPACE``) [m].
DEFAULT_WORKSPACE = (-0.5, -0.5, 0.5, 0.5)
#: Environment variable naming the node binary (wins over every other place).
NODE_ENV = "PUSHPY_NODE"
BINARY = "pushpy-node"
_REPO = Path(__file__).resolve().parents[3]


class NodeNotFoundError(FileNotFoundError):
    """The ``pushpy-node`` binary is not built or not on the PATH."""


def find_node() -> Path:
    """The node binary: ``$PUSHPY_NODE``, ``pushpy-node`` on the PATH, or this source tree's
    ``target/release`` then ``target/debug`` build.

    Raises:
        NodeNotFoundError: none of them exists (the message says how to build it).
    """
    env = os.environ.get(NODE_ENV)
    if env:
        p = Path(env)
        if not p.is_file():
            raise NodeNotFoundError(f"${NODE_ENV} = {env}: no such file")
        return p
    on_path = shutil.which(BINARY)
    if on_path:
        return Path(on_path)
    for profile in ("release", "debug"):
        p = _REPO / "target" / profile / BINARY
        if p.is_file():
            return p
    raise NodeNotFoundError(
        f"{BINARY} not found: build it with `make node` (cargo build --release -p pushnode), "
        f"put it on the PATH (cargo install --path crates/pushnode) or set ${NODE_ENV}"
    )


def node_config(
    *,
    pusher: str = "point",
    slider: str = "square",
    controller: str = "learned",
    model: str | None = None,
    rate: float = 250.0,
    duration: float | None = None,
    listen: str = "tcp/127.0.0.1:7447",
    connect: str | None = None,
    prefix: str = "pushpy",
    foxglove: str | None = "127.0.0.1:8765",
    mcap: str | None = None,
    view_rate: float = 50.0,
    summary: str | None = None,
    estimator: bool | Mapping[str, Any] | None = None,
    mpc: Mapping[str, Any] | None = None,
    robot: Mapping[str, Any] | None = None,
    watchdog: Mapping[str, Any] | None = None,
    search_budget: float | None = None,
    allow_model_mismatch: bool = False,
    realtime: bool = True,
    clock: str = "monotonic",
    goal: Mapping[str, Any] | None = None,
    goal_planner: str = "thread",
) -> dict[str, Any]:
    """The node's configuration document (checked by the node itself when it starts).

    ``model=None`` takes the shipped model of the pusher and slider for ``learned`` and
    ``miqp`` (whose search takes the classifier's guess as a warm incumbent); ``"none"``
    gives ``miqp`` no hint. ``search_budget=None`` gives ``miqp`` the real-time budget of
    ``pushpy laps`` (``SEARCH_BUDGET_SHARE`` of a period). ``goal`` sets keys of the goal task
    a goal message starts (``pushpy.GoalTask``'s; the workspace stays the node's metre square
    unless given); ``goal_planner`` runs its planner on a ``"thread"`` beside the control loop
    or in the ``"loop"``.
    """
    if goal_planner not in ("thread", "loop"):
        raise ValueError(f"goal_planner = {goal_planner!r}: must be 'thread' or 'loop'")
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and 1.0 <= rate <= 2000.0):
        raise ValueError(f"rate = {rate!r}: must be in [1, 2000] Hz")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration = {duration!r}: must be > 0 s")
    if not (math.isfinite(view_rate) and view_rate > 0):
        raise ValueError(f"view_rate = {view_rate!r}: must be > 0")
    p = make_pusher(pusher, slider)
    path: str | None = None
    if model is None and controller in ("learned", "miqp"):
        path = str(model_path(pusher, slider_name(p.slider)))
    elif model not in (None, "none"):
        path = str(model)
    if controller == "learned" and path is None:
        raise ValueError("the learned controller needs a model (--model PATH)")
    if path is not None and not Path(path).is_file():
        raise FileNotFoundError(f"model file {path} not found")
    budget = search_budget
    if controller == "miqp" and budget is None:
        budget = SEARCH_BUDGET_SHARE / rate
    spec: dict[str, Any] = {
        "kind": controller,
        "slider": dict(p.slider.params),
        "pusher": dict(p.params),
        "model_path": path,
        "allow_model_mismatch": bool(allow_model_mismatch),
        "mpc": dict(mpc or {}),
        "estimator": estimator if isinstance(estimator, (bool, type(None))) else dict(estimator),
        "search_budget": budget if controller == "miqp" else None,
    }
    return {
        "controller": spec,
        "robot": dict(robot or {}),
        "rate": float(rate),
        "duration": duration,
        "clock": clock,
        "watchdog": dict(watchdog or {}),
        "transport": {"listen": [listen], "connect": [connect] if connect else [], "prefix": prefix},
        "view": {"foxglove": foxglove, "mcap": mcap, "rate": float(min(view_rate, rate))},
        "summary": summary,
        "realtime": bool(realtime),
        "goal": {"workspace": list(DEFAULT_WORKSPACE), **dict(goal or {})},
        "goal_planner": goal_planner,
    }


def node_argv(config: Mapping[str, Any]) -> list[str]:
    """The command line that runs the node with ``config``."""
    return [str(find_node()), "--config-json", json.dumps(config)]


#: The control rates :func:`pick_rate` chooses from [Hz], fastest first.
RATES = (250.0, 200.0, 160.0, 125.0, 100.0, 80.0, 50.0, 40.0, 25.0)
#: The share of a period the measured step's p99 may take at the rate :func:`pick_rate` picks:
#: the rest is the margin for the transport, the other processes on the machine and a step
#: slower than the ones measured.
STEP_SHARE = 0.4


def measure_step(config: Mapping[str, Any], seconds: float = 4.0, timeout: float = 120.0) -> dict[str, Any]:
    """The node's step time on this machine: ``pushpy-node --measure-step`` runs ``seconds``
    of track time of the configured controller against the built-in plant, one step a period
    at the loop's priority, without the transport, and reports ``p50_ms``, ``p90_ms``,
    ``p99_ms``, ``max_ms`` (10 µs bins).

    Raises:
        RuntimeError: the node refused the configuration or did not answer in ``timeout``.
    """
    import subprocess

    argv = [*node_argv(config), "--measure-step", repr(float(seconds))]
    try:
        r = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"pushpy-node --measure-step did not finish in {timeout} s") from None
    if r.returncode != 0:
        raise RuntimeError(f"pushpy-node --measure-step failed: {r.stderr.strip()}")
    doc: dict[str, Any] = json.loads(r.stdout.strip().splitlines()[-1])
    return doc


def pick_rate(
    config: Mapping[str, Any], rates: tuple[float, ...] = RATES, share: float = STEP_SHARE, seconds: float = 4.0
) -> tuple[float, dict[str, Any]]:
    """The fastest of ``rates`` at which the measured step's p99 takes at most ``share`` of a
    period, and the measurement (:func:`measure_step`, at the configuration's own rate).

    Raises:
        RuntimeError: not even the slowest rate leaves that margin (the message has the numbers).
    """
    m = measure_step(config, seconds)
    p99 = float(m["p99_ms"]) * 1e-3
    for rate in sorted(rates, reverse=True):
        if p99 <= share / rate:
            return rate, m
    raise RuntimeError(
        f"the step's p99 is {1e3 * p99:.2f} ms: above {share:.0%} of the period at every rate of {sorted(rates)} Hz"
    )
