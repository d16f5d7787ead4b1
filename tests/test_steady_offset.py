"""The closed loop's steady offset is the MPC's, not the plant's.

With model §5's weights the convex MPC has a nonzero closed-loop fixed point whenever the
pusher sits off its nominal face coordinate (`p != p*`) and sticks: `p` cannot change
without sliding, and tracking exactly with `p` off needs a persistent input (and, for the
point pusher, a crabbing angle) that the cost weighs against a ~1 mm position error. The
same fixed point must appear whether the slider follows the controller's own `f(x, u)`
(RK4, force held over the period) or the velocity-driven plant; if the plant were biased,
the two would differ.
"""

from __future__ import annotations

import numpy as np
import pytest

import pushpy

RATE = 250.0
DURATION = 10.0
DP = 1e-3  # start offset of the pusher along the face [m]


def _rk4(f, x: np.ndarray, dt: float, n: int = 4) -> np.ndarray:
    h = dt / n
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _loop(kind: str, hold: str) -> float:
    """Mean position error over the last 2 s [m] of a sticking-only MPC on the circle."""
    pusher = pushpy.PointPusher() if kind == "point" else pushpy.LinePusher()
    track = pushpy.Track.circle()
    # model §5's MPC: its own fixed point, with no offset-free memory across steps.
    mpc = pushpy.Mpc(pusher, track, paper=True)
    x = track.nominal(0.0, pusher)[0] + np.array([0.0, 0.0, 0.0, DP])
    plant = pushpy.Plant(x, pusher) if hold == "plant" else None
    dt = 1.0 / RATE
    n = int(round(DURATION * RATE))
    errors = []
    for k in range(n):
        t = k * dt
        if plant is not None:
            x = plant.state
        r = mpc.step(t, x, "sticking")
        if plant is not None:
            plant.step(r.command, dt)
            x = plant.state
        elif hold == "force":
            u = np.asarray(r.u0)
            x = _rk4(lambda z, u=u: pusher.f(z, u), x, dt)
        else:
            v = np.asarray(r.command)
            x = _rk4(lambda z, v=v: pusher.f(z, pushpy.resolve_velocity(pusher, z, v)["input"]), x, dt)
        if t + dt > DURATION - 2.0:
            xs = track.nominal(t + dt, pusher)[0]
            errors.append(np.hypot(x[0] - xs[0], x[1] - xs[1]))
    return float(np.mean(errors))


@pytest.mark.parametrize("kind", ["point", "line"])
def test_plant_and_model_share_the_mpc_fixed_point(kind: str) -> None:
    force = _loop(kind, "force")
    velocity = _loop(kind, "velocity")
    plant = _loop(kind, "plant")
    # The fixed point exists on the controller's own model: a 1 mm slip of the pusher
    # leaves a steady offset of the same order, not a decaying transient.
    assert force > 0.2e-3, force
    # The hold moves it a little; the plant's mechanics reproduce the model's under the
    # same hold: the offset is the controller's, not the plant's.
    assert abs(velocity - force) <= 0.15 * force, (velocity, force)
    assert abs(plant - velocity) <= 0.005 * velocity, (plant, velocity)
