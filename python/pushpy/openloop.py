"""Open-loop plant demo: the nominal pusher velocity, with no feedback, along the first lobe."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pushpy import LinePusher, Plant, PointPusher, Track, plots


def run(
    pusher_kind: str,
    out: Path,
    *,
    offset: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
    rate: float = 250.0,
) -> dict[str, float]:
    """Commands the velocity the model implies for the nominal input at the nominal state.

    Returns the final position error [m]: without feedback even a perfect model drifts from
    the start offset, which is the reason for the MPC.
    """
    pusher = PointPusher() if pusher_kind == "point" else LinePusher()
    track = Track.eight()
    period = track.period
    assert period is not None  # the 8-track is periodic
    lobe = period / 2
    x0, _ = track.nominal(0.0, pusher)
    plant = Plant(x0 + np.asarray(offset), pusher)
    dt = 1.0 / rate
    n = int(round(lobe / dt))
    ts = np.arange(n + 1) * dt
    xs = np.zeros((n + 1, 4))
    ps = np.zeros((n + 1, 3))
    xs[0], ps[0] = plant.state, plant.pusher_pose
    for k in range(n):
        xn, un = track.nominal(ts[k], pusher)
        plant.step(pusher.pusher_velocity(xn, un), dt)
        xs[k + 1], ps[k + 1] = plant.state, plant.pusher_pose
    desired, _ = track.nominal(ts, pusher)
    err = np.hypot(*(xs[:, :2] - desired[:, :2]).T)
    plots.track_overlay(
        out / f"openloop_{pusher_kind}.png",
        desired,
        xs,
        pusher=ps,
        title=f"Open loop, {pusher_kind} pusher, first lobe (start offset {offset[1] * 1e3:.0f} mm)",
    )
    return {"final_position_error_m": float(err[-1]), "max_position_error_m": float(err.max())}
