"""The Push-T benchmark as the field runs it (``pushpy pusht``): gym-pusht's ``PushT-v0`` with
state observations, 300 steps of 0.1 s, one episode per seed, the environment's
``info["is_success"]`` the judge, :class:`pushpy.pusht.PushTPolicy` acting.

Writes into ``out``: ``pusht.json`` (the table and every episode), ``pusht.md`` (the table),
``coverage.png`` (coverage over time) and MP4s of a few episodes (the first successes and
every failure). Episodes run on a local process pool, or on Ray (``executor="ray"``).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pushpy._extras import MissingExtraError, ffmpeg_exe, require
from pushpy._files import write_atomic
from pushpy._host import machine, pool_map
from pushpy._native import SettingsError
from pushpy.goal import DEFAULT_BACKEND, face_changes

#: The environment's id and episode length (its registration's ``max_episode_steps``).
ENV_ID = "gym_pusht/PushT-v0"
MAX_STEPS = 300

#: What an unsuccessful episode ended by, in the table's order.
CAUSES = ("wall", "stuck at a corner", "planner gave up", "time out")

#: Published results on the same environment and protocol, for the table.
ANCHOR: dict[str, Any] = {"name": "Diffusion Policy (LeRobot diffusion_pusht, 200 demonstrations)", "success": 0.642,
          "max_reward": 0.957}  # fmt: skip


def make_env() -> Any:
    """gym-pusht's environment, unmodified (its ``render()`` gives 680 x 680 RGB frames)."""
    gym = require("gymnasium", "pusht", "the Push-T benchmark")
    require("gym_pusht", "pusht", "the Push-T benchmark")
    return gym.make(ENV_ID, obs_type="state", render_mode="rgb_array")


def run_episode(seed: int, settings: dict[str, Any] | None = None, backend: str = DEFAULT_BACKEND, *,
                frames: bool = False) -> dict[str, Any]:  # fmt: skip
    """One episode from ``env.reset(seed=seed)``; its record (with RGB ``frames`` if asked);
    ``backend`` the planner's implementation (``pushpy.goal.BACKENDS``)."""
    from pushpy.goal import PlanError
    from pushpy.pusht import PushTPolicy

    env = make_env()
    try:
        obs, info = env.reset(seed=seed)
        policy = PushTPolicy.from_env(env, settings, backend=backend)
        policy.reset(obs)
        coverage, compute, phases, walls, images = [], [], [], [], []
        cause = None
        success, steps = False, 0
        if frames:
            images.append(env.render())
        for k in range(MAX_STEPS):
            t0 = time.perf_counter()
            try:
                action = policy(obs)
            except PlanError:
                cause = "planner gave up"
                break
            compute.append(time.perf_counter() - t0)
            phases.append(policy.last.phase if policy.last is not None else "")
            obs, _, terminated, truncated, info = env.step(action)
            steps = k + 1
            coverage.append(float(info["coverage"]))
            walls.append(_wall_gap(policy, obs))
            if frames:
                images.append(env.render())
            if info["is_success"]:
                success = True
                break
            if terminated or truncated:
                break
        if not success and cause is None:
            cause = _cause(policy, obs, coverage, walls)
        return {
            "seed": int(seed),
            "success": success,
            "steps": steps,
            "time_to_success": steps * policy.agent.period if success else None,
            "max_coverage": max(coverage, default=0.0),
            "max_reward": min(1.0, max(coverage, default=0.0) / 0.95),
            "coverage": coverage,
            "compute_s": compute,
            "face_changes": face_changes(phases),
            "cause": cause,
            "final_error": policy._pusher.error(obs[2:5]) if policy._pusher is not None else math.nan,
            **({"frames": images} if frames else {}),
        }
    finally:
        env.close()


def _wall_gap(policy: Any, obs: np.ndarray) -> float:
    """The slider's smallest distance from the walls' inner faces."""
    g = policy.geometry
    pts = g.world(g.to_centre(obs[2:5]), g.vertices)
    x0, y0, x1, y1 = policy.workspace
    return float(min(pts[:, 0].min() - x0, pts[:, 1].min() - y0, x1 - pts[:, 0].max(), y1 - pts[:, 1].max()))


def _cause(policy: Any, obs: np.ndarray, coverage: Sequence[float], walls: Sequence[float]) -> str:
    if walls and min(walls[-20:]) < 1.0:
        return "wall"
    # Stuck: the last 10 s did not improve the coverage.
    tail = coverage[-100:]
    if len(coverage) >= 100 and max(tail) - tail[0] < 0.01:
        return "stuck at a corner"
    return "time out"


def _episodes(seeds: Sequence[int], settings: dict[str, Any] | None, executor: str, workers: int,
              address: str | None, backend: str = DEFAULT_BACKEND) -> Iterable[dict[str, Any]]:  # fmt: skip
    if executor == "serial" or workers == 1:
        for s in seeds:
            yield run_episode(s, settings, backend)
        return
    if executor == "ray":
        ray = require("ray", "train", "the Push-T benchmark on Ray")
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        started = not ray.is_initialized()
        if started:
            if address:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        try:
            task = ray.remote(num_cpus=1)(run_episode)
            refs = [task.remote(s, settings, backend) for s in seeds]
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        finally:
            if started:
                ray.shutdown()
        return
    if executor != "pool":
        raise SettingsError(f"pusht: unknown executor {executor!r}; known: pool, ray, serial")
    yield from pool_map(run_episode, [(s, settings, backend) for s in seeds], workers)


def summarize(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The benchmark's table from its episodes."""
    n = len(episodes)
    wins = [e for e in episodes if e["success"]]
    tts = np.array([e["time_to_success"] for e in wins], dtype=float)
    comp = np.concatenate([np.asarray(e["compute_s"], dtype=float) for e in episodes]) if episodes else np.zeros(0)
    causes = {c: sum(1 for e in episodes if e["cause"] == c) for c in CAUSES}
    return {
        "episodes": n,
        "success_rate": len(wins) / n if n else math.nan,
        "mean_max_reward": float(np.mean([e["max_reward"] for e in episodes])) if n else math.nan,
        "mean_max_coverage": float(np.mean([e["max_coverage"] for e in episodes])) if n else math.nan,
        "time_to_success_median_s": float(np.median(tts)) if len(tts) else math.nan,
        "time_to_success_p90_s": float(np.percentile(tts, 90)) if len(tts) else math.nan,
        "compute_p50_ms": float(1e3 * np.percentile(comp, 50)) if len(comp) else math.nan,
        "compute_p99_ms": float(1e3 * np.percentile(comp, 99)) if len(comp) else math.nan,
        "compute_max_ms": float(1e3 * comp.max()) if len(comp) else math.nan,
        "face_changes_median": float(np.median([e["face_changes"] for e in wins])) if wins else math.nan,
        "failures": causes,
        "failed_seeds": sorted(e["seed"] for e in episodes if not e["success"]),
    }


def table(s: dict[str, Any], machine: str = "") -> str:
    """The summary as a Markdown table beside the published anchor."""
    f = s["failures"]
    rows = [
        ("episodes", f"{s['episodes']}", "500"),
        ("success rate", f"{100 * s['success_rate']:.1f} %", f"{100 * ANCHOR['success']:.1f} %"),
        ("mean max reward (coverage / 0.95, at most 1)", f"{s['mean_max_reward']:.3f}", f"{ANCHOR['max_reward']:.3f}"),
        ("mean max coverage", f"{s['mean_max_coverage']:.3f}", "-"),
        ("time to success, median / p90", f"{s['time_to_success_median_s']:.1f} s / {s['time_to_success_p90_s']:.1f} s",
         "-"),
        ("controller compute per env step, p50 / p99 / max",
         f"{s['compute_p50_ms']:.1f} / {s['compute_p99_ms']:.1f} / {s['compute_max_ms']:.1f} ms", "-"),
        ("face changes per success (median)", f"{s['face_changes_median']:.0f}", "-"),
        ("failures: " + ", ".join(CAUSES), " / ".join(str(f[c]) for c in CAUSES), "-"),
    ]  # fmt: skip
    lines = ["| Push-T (gym-pusht, state observations) | pushpy, no demonstrations | " + ANCHOR["name"] + " |",
             "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in rows]  # fmt: skip
    if machine:
        lines.append(f"\nCompute measured on {machine} (one core per episode).")
    return "\n".join(lines) + "\n"


def write_video(frames: Sequence[np.ndarray], path: Path, fps: int = 10) -> Path:
    """An H.264 MP4 of RGB frames, written whole or not at all."""
    exe = ffmpeg_exe()
    if exe is None:
        raise MissingExtraError(
            "Push-T videos need ffmpeg: pip install 'pushpy[mujoco]' (imageio-ffmpeg) or apt-get install ffmpeg"
        )
    h, w = frames[0].shape[:2]
    tmp = path.with_name("." + path.name + ".tmp.mp4")
    cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", str(fps),
           "-i", "-", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart", str(tmp)]  # fmt: skip
    try:
        proc = subprocess.run(cmd, input=b"".join(np.ascontiguousarray(f, dtype=np.uint8).tobytes() for f in frames),
                              capture_output=True, check=False)  # fmt: skip
        if proc.returncode != 0:
            raise OSError(f"ffmpeg failed: {proc.stderr.decode(errors='replace').strip()}")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def benchmark(episodes: int = 500, *, first_seed: int = 0, out: str | os.PathLike[str] | None = None,
              executor: str = "pool", workers: int | None = None, address: str | None = None, videos: int = 3,
              settings: dict[str, Any] | None = None, progress: bool = True,
              backend: str = DEFAULT_BACKEND) -> dict[str, Any]:  # fmt: skip
    """Runs seeds ``first_seed .. first_seed + episodes - 1``; returns (and writes) the report;
    ``backend`` the planner's implementation (``pushpy.goal.BACKENDS``)."""
    if not (isinstance(episodes, int) and episodes > 0):
        raise SettingsError(f"pusht: episodes must be a positive integer, got {episodes!r}")
    if settings is not None:
        from pushpy.goal import Settings

        Settings.from_dict(settings)  # an unknown key fails here, not in every worker
    from pushpy.goal import BACKENDS

    if backend not in BACKENDS:
        raise SettingsError(f"pusht: unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    make_env().close()  # a missing extra fails before the pool starts
    workers = workers or os.cpu_count() or 1
    seeds = list(range(first_seed, first_seed + episodes))
    eps: list[dict[str, Any]] = []
    from tqdm import tqdm

    bar = tqdm(total=len(seeds), desc="Push-T episodes", unit="ep", disable=not progress)
    t0 = time.perf_counter()
    for e in _episodes(seeds, settings, executor, workers, address, backend):
        eps.append(e)
        bar.update(1)
        bar.set_postfix(success=f"{sum(x['success'] for x in eps) / len(eps):.1%}")
    bar.close()
    eps.sort(key=lambda e: e["seed"])
    summary = summarize(eps)
    summary["wall_time_s"] = time.perf_counter() - t0
    summary["machine"] = machine()
    summary["executor"] = executor
    summary["workers"] = workers
    summary["backend"] = backend
    report: dict[str, Any] = {"summary": summary, "episodes": eps}
    if out is not None:
        out_p = Path(out)
        out_p.mkdir(parents=True, exist_ok=True)
        from pushpy.plots import coverage_over_time

        files = [coverage_over_time(out_p / "coverage.png", [e["coverage"] for e in eps], [e["success"] for e in eps],
                                    period=0.1, steps=MAX_STEPS, threshold=0.95,
                                    title=f"Push-T, {len(eps)} episodes (blue: success, red: failure)")]  # fmt: skip
        # Videos of the first successes and of every failure, re-run in this process (the
        # environment and the policy are deterministic).
        chosen = [e["seed"] for e in eps if e["success"]][:videos] + summary["failed_seeds"]
        for s in chosen:
            rec = run_episode(s, settings, backend, frames=True)
            tag = "success" if rec["success"] else "failure"
            files.append(write_video(rec["frames"], out_p / f"pusht_seed{s:03d}_{tag}.mp4"))
        report["files"] = [str(f) for f in files] + [str(out_p / "pusht.json"), str(out_p / "pusht.md")]
        write_atomic(out_p / "pusht.md", table(summary, summary["machine"]))
        write_atomic(out_p / "pusht.json", json.dumps(report, indent=1, default=_json_default))
    return report


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x).__name__)
