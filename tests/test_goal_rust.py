"""The Rust goal planner (``pushcore::goal`` through ``pushpy._native.GoalPlanner``) against
the NumPy one of ``pushpy.goal``: the same plans up to near ties, the same closed-loop results."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from pushpy import InputError, SettingsError
from pushpy._native import GoalPlanner, PlanError
from pushpy.goal import GoalPusher, Plan, PushGeometry, RustGoalPusher, Settings, make_pusher
from pushpy.goal_bench import GoalBenchmark, run_episode

TEE = [(-60, 0), (60, 0), (60, 30), (15, 30), (15, 120), (-15, 120), (-15, 30), (-60, 30)]
BOX = (7.0, 7.0, 504.0, 504.0)
H = 0.045
SQUARE = [(-H, -H), (H, -H), (H, H), (-H, H)]

#: (name, geometry, the range of start and goal positions, the task's boxes)
SHAPES: list[tuple[str, PushGeometry, tuple[float, float], dict[str, Any]]] = [
    ("tee", PushGeometry(TEE, (0.0, 45.0), math.sqrt(3000.0), 15.0), (120.0, 390.0),
     {"workspace": BOX, "finger_box": (15.0, 15.0, 497.0, 497.0)}),
    ("square", PushGeometry(SQUARE, (0.0, 0.0), 0.0344, 0.0, mu=0.3), (-0.15, 0.15), {}),
]  # fmt: skip


def _cases(geom: PushGeometry, lo: float, hi: float, n: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    """Random start poses and goals; the finger on a sampled contact or anywhere outside the slider."""
    rng = np.random.default_rng(seed)
    out: list[tuple[np.ndarray, ...]] = []
    while len(out) < n:
        pose = np.array([*rng.uniform(lo, hi, 2), rng.uniform(-math.pi, math.pi)])
        goal = np.array([*rng.uniform(lo, hi, 2), rng.uniform(-math.pi, math.pi)])
        q = geom.to_centre(pose)
        if rng.random() < 0.5:
            i = int(rng.integers(len(geom.c_face)))
            finger = geom.world(q, geom.finger_point(int(geom.c_face[i]), float(geom.c_s[i])))
        else:
            finger = rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo), 2)
            if geom.clearance_of(geom.body(q, finger))[0] < 0:
                continue
        out.append((pose, finger, goal))
    return out


def _cost(p: GoalPusher, plan: Plan) -> float:
    return p._cost(plan)


@pytest.mark.parametrize(("name", "geom", "span", "boxes"), SHAPES, ids=[s[0] for s in SHAPES])
def test_the_rust_plan_costs_what_the_python_plan_costs(name: str, geom: PushGeometry, span: tuple[float, float],
                                                        boxes: dict[str, Any]) -> None:  # fmt: skip
    """A full search from a fresh planner on 50 cases: the plans' costs (judged by one formula)
    agree within 1 ms (the Python grid is single precision, so a near tie may pick another
    plan of the same cost), and the first step's phase is the same."""
    for pose, finger, goal in _cases(geom, *span, 50, seed=7):
        py, rs = GoalPusher(geom, goal, 0.1, **boxes), RustGoalPusher(geom, goal, 0.1, **boxes)
        assert rs.L == pytest.approx(py.L) and rs.tol == pytest.approx(py.tol)
        pp, pr = py.plan(pose, finger), rs.plan(pose, finger)
        assert _cost(py, pr) == pytest.approx(_cost(py, pp), abs=1e-3), (name, pose, finger, goal, pp, pr)
        a = GoalPusher(geom, goal, 0.1, **boxes).step(pose, finger)
        b = RustGoalPusher(geom, goal, 0.1, **boxes).step(pose, finger)
        assert a.phase == b.phase, (name, pose, finger, goal)
        assert np.all(np.isfinite(b.position)) and np.all(np.isfinite(b.velocity))


def test_the_push_model_is_the_same() -> None:
    """Twists of every sampled contact, with and without friction, and the contacts themselves."""
    for mu in (0.0, 0.3):
        g = PushGeometry(TEE, (0.0, 45.0), math.sqrt(3000.0), 15.0, mu=mu)
        r = GoalPlanner(g.vertices, g.centre, math.sqrt(g.c2), g.radius, (256.0, 256.0, 0.0), 0.1, mu=mu)
        assert np.allclose(np.asarray(r.contacts), np.column_stack([g.c_face, g.c_s]), atol=1e-9)
        for k, s in r.contacts:
            assert r.twist(k, s) == pytest.approx(tuple(g.twist(k, s)), abs=1e-12)


@pytest.mark.parametrize(("shape", "seed"), [("tee", 0), ("tee", 1), ("tee", 2), ("square", 1), ("square", 3)])
def test_closed_loop_on_the_builtin_plant_reaches_the_goal_like_python(shape: str, seed: int) -> None:
    """``pushpy goal``'s episode with either backend driven directly at the planner's rate: both
    succeed inside 2 mm and 2 degrees, with times to success within a second of each other."""
    recs = {b: run_episode(seed, GoalBenchmark(plant="builtin", shape=shape, backend=b, driver="planner"))
            for b in ("python", "rust")}  # fmt: skip
    for b, rec in recs.items():
        assert rec["success"], (b, rec["cause"])
        assert rec["final_position_error"] <= 0.002 and rec["final_angle_error"] <= math.radians(2)
    assert abs(recs["rust"]["time_to_success"] - recs["python"]["time_to_success"]) <= 1.0


@pytest.mark.parametrize("seed", range(5))
def test_push_t_with_the_rust_planner(seed: int) -> None:
    pytest.importorskip("gym_pusht")
    from pushpy.pusht_bench import run_episode as pusht_episode

    rec = pusht_episode(seed, None, "rust")
    assert rec["success"], (rec["cause"], rec["max_coverage"])


def test_bad_input_is_refused_by_the_rust_planner() -> None:
    g = PushGeometry(TEE, (0.0, 45.0), math.sqrt(3000.0), 15.0)
    with pytest.raises(SettingsError, match="outside the workspace"):
        RustGoalPusher(g, (600.0, 256.0, 0.0), 0.1, workspace=BOX)
    with pytest.raises(SettingsError, match="outside the workspace"):  # the T through the left wall
        RustGoalPusher(g, (30.0, 256.0, 0.0), 0.1, workspace=BOX)
    with pytest.raises(SettingsError, match="finite"):
        RustGoalPusher(g, (math.nan, 256.0, 0.0), 0.1)
    with pytest.raises(SettingsError, match="backend"):
        make_pusher(g, (256.0, 256.0, 0.0), 0.1, backend="fortran")
    p = RustGoalPusher(g, (256.0, 256.0, 0.0), 0.1, workspace=BOX)
    with pytest.raises(SettingsError, match="finite"):
        p.step((256.0, math.inf, 0.0), (100.0, 100.0))
    native = GoalPlanner(TEE, (0.0, 45.0), 50.0, 15.0, (256.0, 256.0, 0.0), 0.1)
    with pytest.raises(InputError, match="finite"):
        native.step((256.0, math.nan, 0.0), (100.0, 100.0))
    with pytest.raises(InputError, match="shape"):
        native.step((256.0, 256.0), (100.0, 100.0))
    with pytest.raises(SettingsError, match="unknown field"):
        GoalPlanner(TEE, (0.0, 45.0), 50.0, 15.0, (256.0, 256.0, 0.0), 0.1, settings={"push_sped": 1.0})
    with pytest.raises(SettingsError, match="gap"):
        GoalPlanner(TEE, (0.0, 45.0), 50.0, 15.0, (256.0, 256.0, 0.0), 0.1, settings={"gap": 0.01, "margin": 0.05})
    with pytest.raises(SettingsError, match="outside the outline"):
        GoalPlanner(TEE, (100.0, 45.0), 50.0, 15.0, (256.0, 256.0, 0.0), 0.1)
    # No reachable face: the finger's box far away.
    far = GoalPlanner(TEE, (0.0, 45.0), 50.0, 15.0, (256.0, 256.0, 0.0), 0.1, finger_box=(900, 900, 950, 950))
    with pytest.raises(PlanError, match="no push"):
        far.step((200.0, 200.0, 1.0), (920.0, 920.0))
    assert issubclass(PlanError, SettingsError)


def test_pieces_give_the_outline_of_their_union() -> None:
    """The T as its two rectangles: the same planner as from its outline."""
    bar = [(-60, 0), (60, 0), (60, 30), (-60, 30)]
    stem = [(-15, 30), (15, 30), (15, 120), (-15, 120)]
    a = GoalPlanner(None, (0.0, 45.0), 50.0, 15.0, (256.0, 256.0, 0.0), 0.1, pieces=[bar, stem])
    b = GoalPlanner(TEE, (0.0, 45.0), 50.0, 15.0, (256.0, 256.0, 0.0), 0.1)
    assert a.size == pytest.approx(b.size)
    # The same contacts (the union's boundary may start at another vertex: faces renumbered).
    assert np.allclose(sorted(s for _, s in a.contacts), sorted(s for _, s in b.contacts))
    pose, finger = (200.0, 250.0, 1.0), (100.0, 100.0)
    assert a.plan(pose, finger)["time"] == pytest.approx(b.plan(pose, finger)["time"])
    assert Settings().samples == 9
