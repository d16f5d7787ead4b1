"""Running a resolved config: the :class:`pushpy.Sim` (and MuJoCo plant) it describes, the
simulation in chunks with a progress bar, and :func:`run`: simulate, measure, write."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pushpy import Sim, Track
from pushpy.laps.config import LapsConfig, Resolved, pusher_model
from pushpy.laps.metrics import metrics
from pushpy.laps.outputs import write_outputs
from pushpy.laps.resolve import mujoco_overrides, resolve

CHUNK = 1.0  # simulated seconds per Sim.advance call (progress and Ctrl-C granularity)


def make_mujoco_plant(r: Resolved) -> Any:
    """The MuJoCo plant of a resolved config, at its start poses."""
    from pushpy.mujoco_plant import MujocoPlant, MujocoSettings, start_poses

    track = Track.eight()
    mu_p = r.plant_mu_p if r.plant_mu_p is not None else r.mu_p
    ms = MujocoSettings.from_mapping(mujoco_overrides(r.mujoco, mu_p, r.plant_c, r.pose_noise_std, r.latency, r.seed))
    model = pusher_model(r.pusher, r.slider, face=r.face)
    xs, _ = track.nominal(0.0, model)
    x0 = np.asarray(xs, dtype=float) + np.asarray(r.start_offset)
    slider_pose, pusher_pose = start_poses(
        r.pusher, x0, a=0.09, gap=r.pusher_start_gap, tip_radius=ms.tip_radius, slider=model.slider
    )
    period = float(track.period or r.duration)
    ts = np.linspace(0.0, period, 400)
    path = np.array([track.pose(float(t))[:2] for t in ts]) if r.video else None
    return MujocoPlant(r.pusher, slider_pose, pusher_pose, slider=model.slider, settings=ms, track_points=path)


def make_sim(r: Resolved) -> tuple[Sim, Any]:
    """The :class:`pushpy.Sim` of a resolved config and its external plant (``None`` for
    the built-in one)."""
    common: dict[str, Any] = dict(
        controller=r.controller, pusher=pusher_model(r.pusher, r.slider, r.mu_p, face=r.face), track=Track.eight(),
        model_path=r.model, duration=r.duration,
        rate=r.rate, start_offset=r.start_offset, pushes=list(r.pushes), mpc_settings=r.mpc,
        pusher_start_gap=r.pusher_start_gap, allow_model_mismatch=r.allow_model_mismatch, sensing=r.sensing,
        compute_charge=r.compute_charge, search_budget=r.search_budget, estimator=r.estimator,
    )  # fmt: skip
    if r.plant == "mujoco":
        engine = make_mujoco_plant(r)
        robot = {"tip_radius": engine.tip_radius, **(r.robot or {})}
        if r.video:
            engine.record(r.video)
        return Sim(**common, robot_settings=robot, engine=engine), engine
    plant = None
    if r.plant_mu_p is not None or r.plant_c is not None:
        mu = r.plant_mu_p if r.plant_mu_p is not None else r.mu_p
        plant = pusher_model(r.pusher, r.slider, mu, r.plant_c, face=r.face)
    sim = Sim(**common, plant=plant, pose_noise_std=r.pose_noise_std, latency=r.latency, seed=r.seed,
              robot_settings=r.robot)  # fmt: skip
    return sim, None


def simulate(r: Resolved, *, on_chunk: Callable[[float], None] | None = None) -> Sim:
    """Runs the sim to the end in ``CHUNK``-second pieces (a progress bar unless ``r.progress`` is false)."""
    sim, engine = make_sim(r)
    try:
        _advance(r, sim, on_chunk)
    except BaseException:
        if engine is not None:
            engine.abort_video()  # no half-written video
        raise
    if engine is not None and r.video:
        engine.close()
    return sim


def _advance(r: Resolved, sim: Sim, on_chunk: Callable[[float], None] | None) -> None:
    bar = None
    if r.progress:
        from tqdm import tqdm

        bar = tqdm(total=round(r.duration, 1), unit="s", desc=f"{r.pusher}/{r.controller}/{r.scenario}", leave=False)
    try:
        while not sim.done:
            before = sim.time
            sim.advance(before + CHUNK)
            if bar is not None:
                bar.update(round(sim.time - before, 3))
            if on_chunk is not None:
                on_chunk(sim.time)
    finally:
        if bar is not None:
            bar.close()


def run(cfg: LapsConfig | Resolved, *, write: bool = True) -> tuple[dict[str, Any], dict[str, Any], dict[str, Path]]:
    """Simulates ``cfg`` and writes its outputs; returns ``(trace, metrics, paths)``.

    The metrics hold ``model_mismatch``: what ``allow_model_mismatch`` accepted (empty if
    nothing)."""
    r = cfg if isinstance(cfg, Resolved) else resolve(cfg)
    sim = simulate(r)
    trace = dict(sim.trace())
    period = float(Track.eight().period or r.duration)
    m = metrics(trace, period)
    m["model_mismatch"] = list(sim.model_mismatch)
    paths = write_outputs(r, sim, trace, m) if write else {}
    return trace, m, paths
