"""Offset-free tracking (the disturbance observer of ``mpc/observer.rs``) against a constant
model error on the built-in plant, beside the paper's MPC; switching and bounds."""

from __future__ import annotations

import numpy as np
import pytest

import pushpy
from pushpy import laps


def _circle_run(paper: bool, *, duration: float = 20.0) -> dict:
    track = pushpy.Track.circle(radius=0.15, speed=0.05, ccw=True)
    # The plant's c is 10 % larger and its mu_p is 0.67 of the controller's.
    plant = pushpy.PointPusher(pushpy.Slider(pressure_scale=1.1), mu_p=0.2)
    sim = pushpy.Sim("fom", "point", track=track, duration=duration, rate=50.0, plant=plant,
                     start_offset=(0, 0.005, 0.0, 0), mpc_settings={"paper": paper})  # fmt: skip
    sim.advance(duration)
    return sim.trace()


def test_offset_free_removes_most_of_a_constant_model_error():
    steady = {}
    for paper in (True, False):
        tr = _circle_run(paper)
        pos, _ = laps.errors(tr)
        t = np.asarray(tr["t"])
        steady[paper] = float(pos[t > 15.0].mean())
        d = np.asarray(tr["disturbance"])
        if paper:
            assert np.all(d == 0.0), "the paper's MPC has no observer"
        else:
            assert np.any(d != 0.0)
    print(f"steady error on the circle: paper {1e3 * steady[True]:.3f} mm, offset-free {1e3 * steady[False]:.3f} mm")
    # Measured: 2.07 mm (paper) -> 0.13 mm (offset-free).
    assert steady[False] < 0.2e-3 < steady[True]


def test_observer_state_is_bounded_and_reset_by_pushes():
    sim = pushpy.Sim("fom", "point", duration=8.0, rate=50.0, pushes=[(4.0, 0.0, 0.015, 0.1)],
                     pose_noise_std=(0.001, 0.001, 0.02))  # fmt: skip
    sim.advance(8.0)
    tr = sim.trace()
    d = np.asarray(tr["disturbance"])
    assert np.all(np.abs(d[:, [0, 1, 3]]) <= 0.02 + 1e-12) and np.all(np.abs(d[:, 2]) <= 0.2 + 1e-12)
    row = tr["push_rows"][0]
    # The push is a jump, not a model error: at the end of its window (0.2 s) the estimate is
    # reset to zero, not learned.
    assert np.any(np.all(d[row : row + 15] == 0.0, axis=1))
    assert np.any(d[:row] != 0.0)


def test_offset_free_settings_are_checked():
    with pytest.raises(pushpy.SettingsError, match="time_constant"):
        pushpy.Mpc("point", offset_free={"enabled": True, "time_constant": 0.0})
    with pytest.raises(pushpy.SettingsError):
        pushpy.Mpc("point", offset_free={"enabeld": True})
    with pytest.raises(pushpy.SettingsError, match="paper"):
        pushpy.Mpc("point", paper="yes")
    assert pushpy.Mpc("point").settings["offset_free"]["enabled"] is True
    assert pushpy.Mpc("point", paper=True).settings["offset_free"]["enabled"] is False


def test_per_pusher_defaults_and_partial_overrides():
    """The line pusher's observer is faster (docs/offset-free.md); a partial
    ``offset_free`` keeps the pusher's other defaults; the target's bound is checked."""
    line = pushpy.Mpc("line").settings["offset_free"]
    point = pushpy.Mpc("point").settings["offset_free"]
    assert line["time_constant"] == 0.3 and point["time_constant"] == 1.0
    assert line["target"] is True and point["target"] is True
    partial = pushpy.Mpc("line", offset_free={"integral_gain": 0.0}).settings["offset_free"]
    assert partial["time_constant"] == 0.3 and partial["integral_gain"] == 0.0
    with pytest.raises(pushpy.SettingsError, match="target_max_angle"):
        pushpy.Mpc("point", offset_free={"target_max_angle": 0.0})
    with pytest.raises(pushpy.SettingsError, match="offset_free must be an object"):
        pushpy.Mpc("point", offset_free=3)
    with pytest.raises(pushpy.SettingsError, match="offset_free"):
        pushpy.Mpc("line", offset_free={"integral_gian": 0.5})
    # The same fill-in with paper settings and an explicit observer.
    paper_of = pushpy.Mpc("line", paper=True, offset_free={"enabled": True}).settings["offset_free"]
    assert paper_of["time_constant"] == 0.3 and paper_of["target"] is True


def test_label_batch_plans_with_the_given_disturbances():
    """``HybridMpc.label_batch(disturbances=...)`` labels each state for its own ``d``: the
    label's objective is the convex MPC's for that schedule and ``d`` (steady-state target
    included), zero rows give the plain labels, and a bad shape or value is refused."""
    track = pushpy.Track.eight()
    h = pushpy.HybridMpc("point", track)
    mpc = pushpy.Mpc("point", track)
    rng = np.random.default_rng(12)
    ts = np.array([2.0, 7.5, 25.0])
    xs = np.array([np.asarray(track.nominal(t, pushpy.PointPusher())[0]) for t in ts])
    xs[:, 1] += 0.003
    ds = rng.uniform(-0.5, 0.5, (3, 4)) * np.array([0.02, 0.02, 0.2, 0.02])
    got = h.label_batch(ts, xs, disturbances=ds)
    plain = h.label_batch(ts, xs)
    zero = h.label_batch(ts, xs, disturbances=np.zeros((3, 4)))
    assert np.array_equal(zero["labels"], plain["labels"]) and np.allclose(zero["objective"], plain["objective"])
    for i in range(3):
        label = "".join(str(v) for v in got["labels"][i])
        want = mpc.solve_qp(float(ts[i]), xs[i], label, disturbance=ds[i])["objective"]
        assert got["objective"][i] == pytest.approx(want, rel=1e-6)
    assert not np.allclose(got["objective"], plain["objective"])
    with pytest.raises(pushpy.InputError, match="one row per state"):
        h.label_batch(ts, xs, disturbances=np.zeros((2, 4)))
    with pytest.raises(pushpy.InputError, match="finite"):
        h.label_batch(ts, xs, disturbances=np.full((3, 4), np.nan))
