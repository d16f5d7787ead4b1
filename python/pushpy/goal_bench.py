"""Goal poses on pushpy's own plants (``pushpy goal``): the T or the square at real scale, with
friction at the finger, from random start poses to a goal at the centre (model §15).

Each episode: the slider starts within a square of ``start_half`` about the goal, at any
heading, the finger touching the middle of face 0 (the built-in plant starts a contact there);
the :class:`pushpy.goal.GoalPusher` plans from the plant's pose measurements at ``rate`` and
its finger reference becomes the velocity command. Success: the pose within ``e_pos`` and
``e_theta`` of the goal and the finger stopped (the planner done), within ``time_limit``.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pushpy._extras import require
from pushpy._files import write_atomic
from pushpy._host import pool_map
from pushpy._native import Plant, PointPusher, SettingsError, Slider
from pushpy.goal import BACKENDS, DEFAULT_BACKEND, PlanError, PushGeometry, Settings, face_changes, make_pusher

PLANTS = ("builtin", "mujoco")
SHAPES = ("tee", "square")
PUSH_TRACKERS = ("reference", "mpc")


def slider_for(shape: str) -> Slider:
    """The T of Push-T at 1 px = 1 mm, or the paper's square as a polygon (every face)."""
    if shape == "tee":
        return Slider.tee(0)
    if shape == "square":
        h = 0.045
        return Slider.polygon([[-h, -h], [h, -h], [h, h], [-h, h]])
    raise SettingsError(f"goal: unknown shape {shape!r}; known: {', '.join(SHAPES)}")


@dataclass(frozen=True)
class GoalBenchmark:
    """One goal benchmark's settings (SI units): the plant, the shape, the start poses, the
    tolerances and the planner (``pushpy.GoalTask`` is the goal a ``Robot`` or ``Sim`` takes)."""

    plant: str = "builtin"
    shape: str = "tee"
    goal: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m, m, rad]
    e_pos: float = 0.002  # [m]
    e_theta: float = math.radians(2.0)  # [rad]
    start_half: float = 0.15  # [m] half the side of the start square
    time_limit: float = 60.0  # [s]
    rate: float = 20.0  # [Hz] the planner's
    control_rate: float = 250.0  # [Hz] the robot layer's (the plant is stepped at it)
    mu_p: float = 0.3  # finger-slider friction (the plant's and the planner's)
    tip_radius: float = 0.005  # [m] the MuJoCo finger's (the built-in plant's finger is a point)
    noise: tuple[float, float] = (0.0, 0.0)  # [m, rad] std of the slider pose the planner is given
    planner: dict[str, Any] = field(default_factory=dict)  # goal.Settings fields
    backend: str = DEFAULT_BACKEND  # the planner's implementation (goal.BACKENDS)
    push_tracker: str | None = None  # the robot layer's: "mpc" or "reference" (None: GoalTask's, mpc)
    driver: str | None = None  # "robot" (pushpy.Robot) or "planner" (driven directly); None: by backend

    @property
    def loop(self) -> str:
        """What drives the episode: the robot layer (the Rust planner behind ``pushpy.Robot``)
        or the planner itself at its rate (either backend)."""
        return self.driver or ("robot" if self.backend == "rust" else "planner")

    def validate(self) -> None:
        if self.plant not in PLANTS:
            raise SettingsError(f"goal: unknown plant {self.plant!r}; known: {', '.join(PLANTS)}")
        slider_for(self.shape)
        for name in ("e_pos", "e_theta", "start_half", "time_limit", "rate", "control_rate", "tip_radius"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise SettingsError(f"goal: {name} must be a positive number, got {v!r}")
        if len(self.noise) != 2 or not all(math.isfinite(v) and v >= 0 for v in self.noise):
            raise SettingsError(f"goal: noise must be two numbers >= 0 (position [m], angle [rad]), got {self.noise!r}")
        if not (math.isfinite(self.mu_p) and self.mu_p >= 0):
            raise SettingsError(f"goal: mu_p must be >= 0, got {self.mu_p!r}")
        if len(self.goal) != 3 or not all(math.isfinite(v) for v in self.goal):
            raise SettingsError(f"goal: the goal pose must be 3 finite numbers, got {self.goal!r}")
        Settings.from_dict(self.planner)
        if self.push_tracker is not None and self.push_tracker not in PUSH_TRACKERS:
            raise SettingsError(f"goal: unknown push tracker {self.push_tracker!r}; known: {', '.join(PUSH_TRACKERS)}")
        if self.driver not in (None, "robot", "planner"):
            raise SettingsError(f"goal: unknown driver {self.driver!r}; known: robot, planner")
        if self.loop == "robot" and self.backend != "rust":
            raise SettingsError("goal: the robot layer runs the Rust planner: driver='robot' needs backend='rust'")
        if self.push_tracker is not None and self.loop != "robot":
            raise SettingsError("goal: the push tracker is the robot layer's: it needs backend='rust'")
        if self.backend not in BACKENDS:
            raise SettingsError(f"goal: unknown backend {self.backend!r}; known: {', '.join(BACKENDS)}")


def start_pose(seed: int, task: GoalBenchmark) -> np.ndarray:
    """The episode's start pose (from ``seed``)."""
    rng = np.random.default_rng([seed, 15])
    xy = np.asarray(task.goal[:2]) + rng.uniform(-task.start_half, task.start_half, 2)
    return np.array([xy[0], xy[1], rng.uniform(-math.pi, math.pi)])


class _BuiltinPlant:
    def __init__(self, slider: Slider, pose: np.ndarray, mu_p: float) -> None:
        self.pusher = PointPusher(slider=slider, mu_p=mu_p)
        self.plant = Plant([pose[0], pose[1], pose[2], 0.0], self.pusher)
        self.radius = 0.0

    def poses(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.plant.slider_pose), np.asarray(self.plant.pusher_pose)[:2]

    def step(self, v: np.ndarray, dt: float) -> bool:
        return bool(self.plant.step([float(v[0]), float(v[1]), 0.0], dt).in_contact)


class _MujocoPlant:
    def __init__(self, slider: Slider, pose: np.ndarray, mu_p: float, tip_radius: float) -> None:
        from pushpy.mujoco_plant import MujocoPlant

        fr = slider.frame(0.0)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        off = tip_radius + 0.002
        bx, by = fr["r"][0] - fr["n"][0] * off, fr["r"][1] - fr["n"][1] * off
        finger = (pose[0] + c * bx - s * by, pose[1] + s * bx + c * by, 0.0)
        self.plant = MujocoPlant("point", tuple(pose), finger, slider=slider,
                                 settings={"mu_p": mu_p, "tip_radius": tip_radius})  # fmt: skip
        self.radius = tip_radius

    def poses(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.plant.slider_pose()), np.asarray(self.plant.pusher_pose())[:2]

    def step(self, v: np.ndarray, dt: float) -> bool:
        return int(self.plant.step([float(v[0]), float(v[1]), 0.0], dt)) >= 0


def _goal_stop(task: GoalBenchmark, gyration2: float) -> float:
    """The planner's own stop: a point-distance RMS below what the task's tolerances allow, and
    above what the measurement noise alone makes of a slider at rest at the goal."""
    rg = math.sqrt(gyration2)
    noise_rms = math.sqrt(2.0 * task.noise[0] ** 2 + (rg * task.noise[1]) ** 2)
    return max(0.25 * min(task.e_pos, task.e_theta * rg), 1.5 * noise_rms)


def _errors(task: GoalBenchmark, pose: np.ndarray) -> tuple[float, float]:
    e_p = float(np.hypot(*(pose[:2] - np.asarray(task.goal[:2]))))
    return e_p, abs(math.remainder(float(pose[2]) - task.goal[2], 2 * math.pi))


def _robot_loop(task: GoalBenchmark, slider: Slider, plant: Any, measure: Any,
                trace: dict[str, list[Any]]) -> tuple[bool, str | None, float | None]:  # fmt: skip
    """The robot layer's loop (``pushpy.Robot(task=GoalTask)``, as ``Sim`` and the node run it):
    the planner at ``task.rate`` inside the robot's ``control_rate`` steps."""
    from pushpy import GoalTask, Robot

    stop = _goal_stop(task, PushGeometry(np.asarray(slider.vertices), (0.0, 0.0), slider.c, plant.radius).gyration2)
    goal = GoalTask(goal=task.goal, tolerance=(task.e_pos, task.e_theta), planner=dict(task.planner),
                    planner_rate=task.rate, stop_tolerance=stop,
                    **({"push_tracker": task.push_tracker} if task.push_tracker else {}))  # fmt: skip
    robot = Robot("stick", PointPusher(slider=slider, mu_p=task.mu_p), task=goal, rate=task.control_rate,
                  robot_settings={"tip_radius": plant.radius})  # fmt: skip
    dt = 1.0 / task.control_rate
    stopped = False  # the planner's last call found no push (the robot stops and retries)
    for k in range(int(round(task.time_limit * task.control_rate))):
        s_pose, finger = plant.poses()
        t0 = time.perf_counter()
        out = robot.step(k * dt, measure(s_pose), (finger[0], finger[1], 0.0))
        compute = time.perf_counter() - t0
        g = out.goal
        if g is None:  # a planner call found no push: a safe stop until the next call
            stopped = True
            g = {"phase": "stop", "planned": True}
        elif g["planned"]:
            stopped = False
        if g["planned"]:
            trace["compute_s"].append(compute)
        trace["slider"].append(s_pose.tolist())
        trace["finger"].append(finger.tolist())
        trace["phase"].append(g["phase"])
        trace["mpc"].append(out.u0 is not None)  # the MPC planned this step
        e_p, e_t = _errors(task, s_pose)
        if g["phase"] == "done" and not np.any(out.command) and e_p <= task.e_pos and e_t <= task.e_theta:
            trace["contact"].append(False)
            return True, None, k * dt
        trace["contact"].append(plant.step(np.asarray(out.command), dt))
    return False, "planner gave up" if stopped else "time out", None


def _planner_loop(task: GoalBenchmark, slider: Slider, plant: Any, measure: Any,
                  trace: dict[str, list[Any]]) -> tuple[bool, str | None, float | None]:  # fmt: skip
    """The NumPy reference planner (``backend="python"``), driven directly at ``task.rate``: its
    reference position becomes the finger's velocity command over one planner period."""
    geom = PushGeometry(np.asarray(slider.vertices), (0.0, 0.0), slider.c, plant.radius,
                        Settings.from_dict(task.planner), mu=task.mu_p)  # fmt: skip
    dt = 1.0 / task.rate
    pusher = make_pusher(geom, task.goal, dt, tolerance=_goal_stop(task, geom.gyration2), backend=task.backend)
    for k in range(int(round(task.time_limit * task.rate))):
        s_pose, finger = plant.poses()
        t0 = time.perf_counter()
        try:
            ref = pusher.step(measure(s_pose), finger)
        except PlanError:
            return False, "planner gave up", None
        trace["compute_s"].append(time.perf_counter() - t0)
        trace["slider"].append(s_pose.tolist())
        trace["finger"].append(finger.tolist())
        trace["phase"].append(ref.phase)
        e_p, e_t = _errors(task, s_pose)
        if ref.phase == "done" and e_p <= task.e_pos and e_t <= task.e_theta:
            trace["contact"].append(False)
            return True, None, k * dt
        trace["contact"].append(plant.step((np.asarray(ref.position) - finger) / dt, dt))
    return False, "time out", None


def run_episode(seed: int, task: GoalBenchmark | None = None) -> dict[str, Any]:
    """One episode; its record (``trace`` the poses at each control step, ``compute_s`` the
    steps that ran the planner)."""
    task = task or GoalBenchmark()
    task.validate()
    slider = slider_for(task.shape)
    pose0 = start_pose(seed, task)
    if task.plant == "mujoco":
        require("mujoco", "mujoco", "the MuJoCo plant")
        plant: Any = _MujocoPlant(slider, pose0, task.mu_p, task.tip_radius)
    else:
        plant = _BuiltinPlant(slider, pose0, task.mu_p)
    rng = np.random.default_rng([seed, 16])
    std = np.array([task.noise[0], task.noise[0], task.noise[1]])
    noisy = task.noise != (0.0, 0.0)

    def measure(pose: np.ndarray) -> np.ndarray:
        return pose + rng.standard_normal(3) * std if noisy else pose

    trace: dict[str, list[Any]] = {"slider": [], "finger": [], "phase": [], "contact": [], "compute_s": [], "mpc": []}
    loop = _robot_loop if task.loop == "robot" else _planner_loop
    success, cause, t_success = loop(task, slider, plant, measure, trace)
    s_pose, _ = plant.poses()
    e_p, e_t = _errors(task, s_pose)
    return {
        "seed": int(seed),
        "success": success,
        "time_to_success": t_success,
        "cause": cause,
        "final_position_error": e_p,
        "final_angle_error": e_t,
        "face_changes": face_changes(trace["phase"]),
        "trace": trace,
    }


def _episodes(seeds: Sequence[int], task: GoalBenchmark, workers: int) -> Iterable[dict[str, Any]]:
    if workers == 1:
        for s in seeds:
            yield run_episode(s, task)
        return
    yield from pool_map(run_episode, [(s, task) for s in seeds], workers)


def summarize(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    n = len(episodes)
    wins = [e for e in episodes if e["success"]]
    tts = np.array([e["time_to_success"] for e in wins], dtype=float)
    comp = np.concatenate([np.asarray(e["trace"]["compute_s"]) for e in episodes]) if n else np.zeros(0)
    return {
        "episodes": n,
        "success_rate": len(wins) / n if n else math.nan,
        "time_to_success_median_s": float(np.median(tts)) if len(tts) else math.nan,
        "time_to_success_p90_s": float(np.percentile(tts, 90)) if len(tts) else math.nan,
        "final_position_error_median_mm": 1e3 * float(np.median([e["final_position_error"] for e in episodes])),
        "final_angle_error_median_deg": math.degrees(float(np.median([e["final_angle_error"] for e in episodes]))),
        "compute_p50_ms": float(1e3 * np.percentile(comp, 50)) if len(comp) else math.nan,
        "compute_p99_ms": float(1e3 * np.percentile(comp, 99)) if len(comp) else math.nan,
        "face_changes_median": float(np.median([e["face_changes"] for e in wins])) if wins else math.nan,
        "failures": {c: sum(1 for e in episodes if e["cause"] == c) for c in ("planner gave up", "time out")},
        "failed_seeds": sorted(e["seed"] for e in episodes if not e["success"]),
    }


def table(rows: Sequence[tuple[GoalBenchmark, dict[str, Any]]]) -> str:
    out = [
        "| plant | shape | episodes | success | time to success, median / p90 | final error, median | "
        "compute p50 / p99 | face changes | failures (gave up / time out) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for task, s in rows:
        out.append(
            f"| {task.plant}{_noise_label(task)} | {task.shape} | {s['episodes']} | {100 * s['success_rate']:.1f} % | "
            f"{s['time_to_success_median_s']:.1f} s / {s['time_to_success_p90_s']:.1f} s | "
            f"{s['final_position_error_median_mm']:.2f} mm, {s['final_angle_error_median_deg']:.2f} deg | "
            f"{s['compute_p50_ms']:.1f} / {s['compute_p99_ms']:.1f} ms | {s['face_changes_median']:.0f} | "
            f"{s['failures']['planner gave up']} / {s['failures']['time out']} |"
        )
    return "\n".join(out) + "\n"


def _noise_label(task: GoalBenchmark) -> str:
    if task.noise == (0.0, 0.0):
        return ""
    return f", pose noise {1e3 * task.noise[0]:g} mm / {task.noise[1]:g} rad"


def benchmark(tasks: Sequence[GoalBenchmark], episodes: int = 200, *, first_seed: int = 0,
              out: str | os.PathLike[str] | None = None, workers: int | None = None,
              progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Runs every task on seeds ``first_seed ..``; returns (and writes) the report."""
    if not (isinstance(episodes, int) and episodes > 0):
        raise SettingsError(f"goal: episodes must be a positive integer, got {episodes!r}")
    for t in tasks:
        t.validate()
    from tqdm import tqdm

    workers = workers or os.cpu_count() or 1
    rows: list[tuple[GoalBenchmark, dict[str, Any]]] = []
    report: dict[str, Any] = {"tasks": []}
    for task in tasks:
        eps = []
        bar = tqdm(total=episodes, desc=f"goal {task.plant} {task.shape}", unit="ep", disable=not progress)
        for e in _episodes(list(range(first_seed, first_seed + episodes)), task, workers):
            eps.append(e)
            bar.update(1)
        bar.close()
        eps.sort(key=lambda e: e["seed"])
        s = summarize(eps)
        rows.append((task, s))
        for e in eps:
            e.pop("trace")
        report["tasks"].append({"task": asdict(task), "summary": s, "episodes": eps})
    report["table"] = table(rows)
    if out is not None:
        p = Path(out)
        p.mkdir(parents=True, exist_ok=True)
        write_atomic(p / "goal.md", report["table"])
        write_atomic(p / "goal.json", json.dumps(report, indent=1))
    return report
