"""The Rust estimator against the independent numpy reference (tests/reference_estimator.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pushpy._native import Estimator, resolve_velocity
from reference_estimator import ReferenceEstimator, Square

TRUE_D = np.array([-0.002, 0.001, 0.01, 0.0])
PERIOD = 0.004


def _recorded(seed: int = 1, steps: int = 600, delay: int = 3):
    """A recorded run: commands and frames (noisy, 12 ms late, some lost, duplicated, out of
    order, non-finite, a 2 cm push) of the model plus a body-frame disturbance."""
    sq = Square()
    rng = np.random.default_rng(seed)
    x = np.array([0.0, 0.0, 0.2, 0.004])

    def rate(x, v):
        t, pdot = sq.resolve(x, v)
        c, s = math.cos(x[2]), math.sin(x[2])
        bx, by = t[0] + TRUE_D[0], t[1] + TRUE_D[1]
        return np.array([c * bx - s * by, s * bx + c * by, t[2] + TRUE_D[2], pdot + TRUE_D[3]])

    events = []  # ("cmd", t, v) / ("frame", t_s, slider, pusher) in arrival order
    pending = []
    for k in range(steps):
        t = k * PERIOD
        if k == 300:
            x[1] += 0.02
        c, s = math.cos(x[2]), math.sin(x[2])
        slider = x[:3] + rng.normal(0, [5e-4, 5e-4, 0.01])
        pusher = np.array([x[0] - 0.045 * c - s * x[3], x[1] - 0.045 * s + c * x[3], x[2]]) + rng.normal(0, [2e-4, 2e-4, 0])
        if rng.uniform() > 0.05:
            pending.append((t, slider, pusher))
        if len(pending) > delay:
            f = pending.pop(0)
            events.append(("frame", *f))
            if k % 97 == 0:
                events.append(("frame", *f))  # duplicate
            if k % 89 == 0:
                events.append(("frame", f[0] - 0.02, f[1], f[2]))  # out of order
            if k % 83 == 0:
                events.append(("frame", f[0] + 1e-3, np.array([np.nan, 0, 0]), f[2]))
        vb = np.array([0.05, 0.01 * math.sin(2 * t)])
        v = np.array([c * vb[0] - s * vb[1], s * vb[0] + c * vb[1], 0.0])
        events.append(("estimate", t))
        events.append(("cmd", t, v))
        for _ in range(8):
            k1 = rate(x, v)
            x = x + 5e-4 * rate(x + 2.5e-4 * k1, v)
    return events


def test_point_resolution_matches_the_core():
    sq = Square()
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = np.array([0.0, 0.0, rng.uniform(-3, 3), rng.uniform(-0.04, 0.04)])
        v = np.array([*rng.normal(0, 0.05, 2), 0.0])
        t, pdot = sq.resolve(x, v)
        r = resolve_velocity("point", x, v)
        np.testing.assert_allclose(t, r["twist"], rtol=0, atol=1e-12)
        assert abs(pdot - r["pdot"]) < 1e-12


@pytest.mark.parametrize("latency_compensation", [True, False])
def test_rust_matches_numpy_reference(latency_compensation):
    est = Estimator("point", latency_compensation=latency_compensation)
    ref = ReferenceEstimator()
    ref.s.latency_compensation = latency_compensation
    statuses = []
    worst = 0.0
    for ev in _recorded():
        if ev[0] == "cmd":
            est.record_command(ev[1], ev[2], True)
            ref.record_command(ev[1], ev[2], True)
        elif ev[0] == "frame":
            a = est.update(ev[1], ev[2], ev[3])
            b = ref.update(ev[1], ev[2], ev[3])
            assert a == b
            statuses.append(a)
        else:
            ea, eb = est.estimate(ev[1]), ref.estimate(ev[1])
            assert (ea is None) == (eb is None)
            if ea is not None:
                worst = max(worst, float(np.max(np.abs(ea[0] - eb[0]))), float(np.max(np.abs(ea[1] - eb[1]))))
    assert worst < 1e-9, worst
    np.testing.assert_allclose(est.covariance(), ref.p, rtol=1e-6, atol=1e-15)
    for s in ("updated", "duplicate", "out_of_order", "non_finite", "reset_jump"):
        assert s in statuses, (s, set(statuses))
    snap = est.snapshot()
    assert snap["counters"]["resets_jump"] == 1
    assert snap["covariance_diagonal"].shape == (8,)
    nu, nis = est.innovation()
    assert nu.shape == (5,) and math.isfinite(nis)


def test_disturbance_is_estimated_under_noise():
    est = Estimator("point")
    for ev in _recorded(steps=290):
        if ev[0] == "cmd":
            est.record_command(ev[1], ev[2])
        elif ev[0] == "frame":
            est.update(ev[1], ev[2], ev[3])
    _, d = est.estimate(290 * PERIOD)
    assert d[2] > 0.3 * TRUE_D[2]


def test_settings():
    from pushpy import SettingsError

    assert Estimator("line").settings["time_constant"] == 0.3
    assert Estimator("line", {"sigma_slider_pos": 1e-3}).settings["sigma_slider_pos"] == 1e-3
    assert Estimator("point", '{"gate": 50}').settings["gate"] == 50
    with pytest.raises(SettingsError, match="sigma_slider_pos_typo"):
        Estimator("point", sigma_slider_pos_typo=1e-3)
    with pytest.raises(SettingsError):
        Estimator("point", rate=-1.0)
    est = Estimator("point")
    assert est.estimate(0.0) is None
    assert est.update(0.0, [0, 0, math.nan], [0, 0, 0]) == "non_finite"
