"""Start poses and the measured facts of the MuJoCo scene (model §10, docs/mujoco.md): the
breakaway loads, the creep under a constant load, the servo's lag."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pushpy._native import Slider
from pushpy.mujoco_plant.plant import MujocoPlant
from pushpy.mujoco_plant.settings import MujocoSettings


def start_poses(
    pusher: str,
    x0: Sequence[float],
    *,
    a: float = 0.09,
    gap: float = 0.02,
    tip_radius: float = 0.005,
    slider: Slider | None = None,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Slider pose ``x0[:3]`` and the pusher's reference point ``gap`` outside the boundary
    point at contact coordinate ``x0[3]`` (bar flush): behind the face at ``p`` (a square of
    side ``a``), along the disk's normal at ``phi`` (``slider`` a disk), or along a polygon's
    pushed face's normal at ``s`` (``slider`` a polygon; the pusher's heading is then the
    slider's plus ``slider.face_angle``, so that a bar, the pusher frame's ``y``, lies along the
    face's tangent ``d`` as the robot layer expects)."""
    x, y, th, p = (float(v) for v in x0)
    th_p = th
    if slider is not None and slider.shape in ("disk", "polygon"):
        fr = slider.frame(p)
        off = tip_radius + gap
        bx, by = fr["r"][0] - fr["n"][0] * off, fr["r"][1] - fr["n"][1] * off
        if slider.shape == "polygon":
            th_p = th + slider.face_angle
    else:
        bx, by = -a / 2 - tip_radius - gap, p
    c, s = math.cos(th), math.sin(th)
    return (x, y, th), (x + c * bx - s * by, y + s * bx + c * by, th_p)


# ---------------------------------------------------------------------------------------
# Calibration: measurements of the scene (tests/test_mujoco.py compares them with model §1)


def _free_slider(settings: MujocoSettings | Mapping[str, Any] | None = None, slider: Slider | None = None) -> MujocoPlant:
    """A plant whose pusher is parked far from the slider (default: the square)."""
    return MujocoPlant("point", (0.0, 0.0, 0.0), (-0.5, 0.0, 0.0), slider=slider, settings=settings)


def breakaway(
    kind: str, *, direction: float = 0.0, settings: MujocoSettings | Mapping[str, Any] | None = None,
    ramp: float = 0.05, speed: float = 1e-3, slider: Slider | None = None,
) -> float:  # fmt: skip
    """The load at which the slider (default: the square) starts to slip, over ``f_max``
    (``kind="force"``, a horizontal force at the centre of mass at angle ``direction``) or over
    ``m_max`` (``"moment"``, a pure torque): a ramp from 0.8 of the nominal value rising by
    ``ramp`` of it per second, until the slider moves at ``speed`` [m/s] (the moment's speed
    at radius ``c``)."""
    pl = _free_slider(settings, slider)
    mj, d = pl._mj, pl.data
    bid = pl.model.body("slider").id
    full = pl.f_max if kind == "force" else pl.m_max
    t = 0.0
    while t < 10.0:
        val = (0.8 + ramp * t) * full
        d.xfrc_applied[bid][:] = 0.0
        if kind == "force":
            d.xfrc_applied[bid][0] = val * math.cos(direction)
            d.xfrc_applied[bid][1] = val * math.sin(direction)
        elif kind == "moment":
            d.xfrc_applied[bid][5] = val
        else:
            raise ValueError(f"unknown kind {kind!r} (force or moment)")
        mj.mj_step(pl.model, d)
        t += pl.settings.timestep
        v = pl.slider_velocity()
        moving = math.hypot(v[0], v[1]) if kind == "force" else abs(v[2]) * pl.c
        if moving > speed:
            return val / full
    return math.inf


def creep(
    fraction: float = 0.5, *, settings: MujocoSettings | Mapping[str, Any] | None = None, seconds: float = 1.0,
    slider: Slider | None = None,
) -> float:  # fmt: skip
    """Slider speed [m/s] under a constant force of ``fraction * f_max`` along x (after 0.5 s to
    settle); ``slider`` as for :func:`breakaway`."""
    pl = _free_slider(settings, slider)
    mj, d = pl._mj, pl.data
    bid = pl.model.body("slider").id
    d.xfrc_applied[bid][0] = fraction * pl.f_max
    for _ in range(int(0.5 / pl.settings.timestep)):
        mj.mj_step(pl.model, d)
    x0 = pl.slider_pose()[:2].copy()
    n = int(seconds / pl.settings.timestep)
    for _ in range(n):
        mj.mj_step(pl.model, d)
    return float(np.hypot(*(pl.slider_pose()[:2] - x0)) / (n * pl.settings.timestep))


def servo_lag(
    pusher: str = "point", *, speed: float = 0.05, seconds: float = 1.0, push: bool = True,
    settings: MujocoSettings | Mapping[str, Any] | None = None,
) -> dict[str, float]:  # fmt: skip
    """A straight push at ``speed`` along the slider's body x (``push=False``: in free space):
    the pusher's steady position lag behind the integral of its command [m], its velocity
    error [m/s], the mean pusher-slider normal force [N] and the tip penetration [m], over
    the second half of the run."""
    gap = 0.0 if push else 0.3
    ms = settings if isinstance(settings, MujocoSettings) else MujocoSettings.from_mapping(settings)
    s_pose, p_pose = start_poses(pusher, (0.0, 0.0, 0.0, 0.0), gap=gap, tip_radius=ms.tip_radius)
    pl = MujocoPlant(pusher, s_pose, p_pose, settings=ms)
    period = 0.004
    ref = np.array(p_pose[:2], dtype=float)
    lags, verr, forces, pens = [], [], [], []
    n = int(seconds / period)
    for k in range(n):
        pl.step((speed, 0.0, 0.0), period)
        ref[0] += speed * period
        if k >= n // 2:
            pos = pl.pusher_pose()[:2]
            lags.append(ref[0] - pos[0])
            vel = pl.data.qvel[pl._pusher_d[0]]
            verr.append(abs(vel - speed))
            forces.append(pl.contact_force())
            pens.append(max(0.0, -pl.geometry()[1]))
    return {
        "lag_m": float(np.mean(lags)),
        "velocity_error_mps": float(np.mean(verr)),
        "normal_force_n": float(np.mean(forces)),
        "penetration_m": float(np.max(pens)),
    }
