"""The exact search's warm starts and budget through the bindings.

Labels never depend on how the search is run: cold, warm (previous label and dual vectors
kept between calls), or as it was before its refinements (``search="plain"``). A budget makes
the search anytime, and the gap it reports bounds the true one.
"""

from __future__ import annotations

import numpy as np
import pytest

import pushpy


def _closed_loop_states(kind: str, n: int) -> list[tuple[float, np.ndarray]]:
    sim = pushpy.Sim(controller="fom", pusher=kind, duration=n / 100.0, rate=100.0)
    sim.advance(n / 100.0)
    tr = sim.trace()
    p_max = (pushpy.PointPusher() if kind == "point" else pushpy.LinePusher()).p_max
    xs = np.asarray(tr["x_meas"], dtype=float).copy()
    xs[:, 3] = np.clip(xs[:, 3], -p_max, p_max)
    return list(zip(np.asarray(tr["t"], dtype=float), xs, strict=False))


@pytest.mark.parametrize("kind", ["point", "line"])
def test_warm_cold_and_plain_search_agree_on_a_run(kind):
    warm = pushpy.HybridMpc(pusher=kind)
    cold = pushpy.HybridMpc(pusher=kind)
    plain = pushpy.HybridMpc(pusher=kind, search="plain")
    for t, x in _closed_loop_states(kind, 60):
        r = warm.search(t, x)
        lw, jw, sw = r.schedule, r.objective, r.stats
        cold.forget()
        r = cold.search(t, x)
        lc, jc, sc = r.schedule, r.objective, r.stats
        plain.forget()
        r = plain.search(t, x)
        lp, jp, _ = r.schedule, r.objective, r.stats
        assert sw["certified"] and sc["certified"]
        assert lw == lc == lp
        assert jw == pytest.approx(jc, rel=1e-9, abs=1e-12)
        assert jp == pytest.approx(jc, rel=1e-9, abs=1e-12)
        assert sw["gap"] <= 1e-6 * abs(jc) + 1e-9


def test_a_budget_reports_a_gap_that_bounds_the_true_gap():
    exact = pushpy.HybridMpc(pusher="point")
    tight = pushpy.HybridMpc(pusher="point", budget=1e-4)
    assert tight.budget == 1e-4
    rng = np.random.default_rng(3)
    track = pushpy.Track.eight()
    for _ in range(5):
        t = float(rng.uniform(0.0, track.period))
        xs, _ = track.nominal(np.array([t]), pushpy.PointPusher())
        x = xs[0] + np.array([0.01, -0.01, 0.1, 0.0]) * rng.normal(size=4)
        x[3] = np.clip(x[3], -0.04, 0.04)
        r = exact.search(t, x)
        opt, st = r.objective, r.stats
        assert st["certified"]
        r = tight.search(t, x)
        label, obj, s = r.schedule, r.objective, r.stats
        assert s["lower_bound"] <= opt + 1e-9 * (1 + abs(opt))
        if label is not None:
            assert obj - opt <= s["gap"] + 1e-9 * (1 + abs(opt))
        else:
            assert not s["certified"] and s["gap"] == float("inf")
    tight.budget = None
    assert tight.budget is None


def test_bad_search_settings_are_errors():
    with pytest.raises(ValueError):
        pushpy.HybridMpc(pusher="point", budget=-1.0)
    with pytest.raises(ValueError):
        pushpy.HybridMpc(pusher="point", search="fastest")
    h = pushpy.HybridMpc(pusher="point")
    with pytest.raises(ValueError):
        h.budget = float("nan")
