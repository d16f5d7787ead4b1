"""The Rust convex MPC (model §5) against the independent cvxpy + Clarabel reference.

* ``Mpc.solve_qp``: objective to 1e-6 relative and ``u0`` to 1e-6 absolute, or both
  infeasible, on random (t, error, schedule) cases of both pushers; also relaxed ("*")
  segments, which the exact search uses for its bounds.
* ``Mpc.step``: the predicted trajectory satisfies dynamics, friction cone, mode and
  ``p`` bounds to 1e-7, and agrees with ``solve_qp``.
* The hand-assembled Clarabel data of the benchmark agrees with cvxpy.
* Bad input raises ``InputError`` / ``SettingsError``.

The reference builds its QP about the track's own nominal (``Track.nominal``), so the Rust
MPCs here plan no lobe switch (``plan_switches=False``): a planned switch (model §16) is another
nominal for the same QP, checked by ``pushcore::transition``'s tests.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import pushpy
import reference as ref

KINDS = ("point", "line", "disk")
N_RANDOM = 50  # uniform t along the track
N_SWITCH = 12  # t within one horizon before a lobe switch (p* jumps: infeasible schedules)
OBJ_REL = 1e-6
OBJ_ABS = 1e-9
U0_ABS = 1e-6
CONSTRAINT_TOL = 1e-7


def random_schedule(rng: np.random.Generator, p_stick: float = 0.7, relaxed: float = 0.0) -> str:
    """Few sliding segments on average so that most schedules are feasible and cheap."""
    out = []
    for _ in range(ref.N_SEG):
        r = rng.random()
        if r < relaxed:
            out.append("*")
        elif r < relaxed + p_stick * (1 - relaxed):
            out.append("0")
        else:
            out.append(rng.choice(["1", "2"]))
    return "".join(out)


def make_cases(kind: str, seed: int, n_random: int = N_RANDOM, n_switch: int = N_SWITCH, relaxed: float = 0.0):
    rng = np.random.default_rng(seed)
    track = pushpy.Track.eight()
    period = track.period
    ts = list(rng.uniform(0.0, period, n_random))
    for k in range(n_switch):
        switch = period / 2 if k % 2 == 0 else period
        ts.append(switch - rng.uniform(0.0, ref.N * ref.H))
    cases = []
    for t in ts:
        x = ref.sample_state(rng, kind, float(t), track)
        cases.append((float(t), x, random_schedule(rng, relaxed=relaxed)))
    return cases


@pytest.fixture(scope="module", params=KINDS)
def kind(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def mpc(kind):
    # The cases are unrelated states: a state estimator would take them for one robot's
    # measurements and plan around the disturbance they imply; the reference has none.
    return pushpy.Mpc(pusher=ref.make_pusher(kind), track=pushpy.Track.eight(), plan_switches=False, estimator=False)


@pytest.fixture(scope="module")
def cases(kind):
    return make_cases(kind, seed={"point": 1001, "line": 2002, "disk": 5005}[kind])


def compare(mpc, kind, cases, disturbance=None, target=True):
    """Solves every case both ways; returns (rows, failures). ``disturbance``: a body-frame
    ``d`` per case for the offset-free model, around its steady-state target or (``target``
    False) only in the predicted motion."""
    rows, failures = [], []
    for k, (t, x, sched) in enumerate(cases):
        if disturbance is None:
            got = mpc.solve_qp(t, x, sched)
            want = ref.solve_schedule(ref.horizon(kind, t, x), sched)
        else:
            d = disturbance[k]
            got = mpc.solve_qp(t, x, sched, disturbance=d)
            hz = ref.horizon(kind, t, x, disturbance=d)
            if not target:
                hz.S, hz.V = None, None
            want = ref.solve_schedule(hz, sched)
        row = dict(t=t, x=x, schedule=sched, rust=got["status"], ref=want.status)
        if want.ok and got["status"] in ("solved", "almost_solved"):
            rel = abs(got["objective"] - want.objective) / max(abs(want.objective), 1e-300)
            du = float(np.max(np.abs(np.asarray(got["u0"]) - want.u0)))
            row.update(obj_rust=got["objective"], obj_ref=want.objective, rel=rel, du=du)
            obj_ok = abs(got["objective"] - want.objective) <= OBJ_REL * abs(want.objective) + OBJ_ABS
            if not (obj_ok and du <= U0_ABS):
                failures.append(row)
            # The reported QP objective excludes the mode cost.
            if abs(got["objective"] - got["qp_objective"] - ref.mode_cost(sched)) > 1e-12:
                failures.append({**row, "problem": "objective - qp_objective != mode cost"})
        elif want.status == "infeasible" and got["status"] == "infeasible":
            if math.isfinite(got["objective"]):
                failures.append({**row, "problem": "infeasible with a finite objective"})
        else:
            failures.append(row)
        rows.append(row)
    return rows, failures


def summary(rows) -> str:
    solved = [r for r in rows if "rel" in r]
    infeasible = sum(r["ref"] == "infeasible" for r in rows)
    if not solved:
        return f"{len(rows)} cases, {infeasible} infeasible"
    return (
        f"{len(rows)} cases: {len(solved)} solved, {infeasible} infeasible; "
        f"max rel objective diff {max(r['rel'] for r in solved):.2e}, "
        f"max |du0| {max(r['du'] for r in solved):.2e}"
    )


def test_solve_qp_matches_cvxpy(kind, mpc, cases):
    rows, failures = compare(mpc, kind, cases)
    print(f"\n[{kind}] solve_qp vs cvxpy: {summary(rows)}")
    assert len(rows) >= 50
    assert sum("rel" in r for r in rows) >= 40, "too few feasible cases to be a meaningful test"
    assert not failures, f"{len(failures)} of {len(rows)} disagree:\n" + "\n".join(map(str, failures[:10]))


TIGHT = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)


@pytest.mark.parametrize("target", [True, False], ids=["target", "dynamics-only"])
def test_offset_free_qp_matches_cvxpy(kind, cases, target):
    """The offset-free model (``mpc/observer.rs``): a disturbance estimate ``d`` in the
    predicted motion, and the cost around the steady-state target of the disturbed model
    (computed independently by ``reference.steady_target``) or, with ``target`` off, around
    the nominal. ``d`` is drawn up to the observer's bounds."""
    rng = np.random.default_rng({"point": 7007, "line": 8008, "disk": 9009}[kind])
    bound = np.array([0.02, 0.02, 0.2, 0.02])
    sub = cases[:30]
    d = rng.uniform(-0.5, 0.5, (len(sub), 4)) * bound
    mpc = pushpy.Mpc(pusher=ref.make_pusher(kind), track=pushpy.Track.eight(), plan_switches=False, offset_free={"target": target})
    rows, failures = compare(mpc, kind, sub, disturbance=d, target=target)
    print(f"\n[{kind}] offset-free solve_qp ({'target' if target else 'dynamics only'}) vs cvxpy: {summary(rows)}")
    assert sum("rel" in r for r in rows) >= 20, "too few feasible cases to be a meaningful test"
    assert not failures, f"{len(failures)} of {len(rows)} disagree:\n" + "\n".join(map(str, failures[:10]))
    # The target does move the optimum: the same cases without it differ.
    if target:
        plain = pushpy.Mpc(pusher=ref.make_pusher(kind), track=pushpy.Track.eight(), plan_switches=False, offset_free={"target": False})
        moved = [
            abs(mpc.solve_qp(t, x, s, disturbance=dk)["objective"] - plain.solve_qp(t, x, s, disturbance=dk)["objective"])
            for (t, x, s), dk in zip(sub, d, strict=False)
        ]
        assert max(m for m in moved if math.isfinite(m)) > 1e-3


def test_solve_qp_matches_cvxpy_at_tight_tolerances(kind, cases):
    """The same comparison with the Rust solver's tolerances at 1e-10 instead of the default
    1e-8: separates formulation differences (there are none) from solver accuracy."""
    mpc = pushpy.Mpc(pusher=ref.make_pusher(kind), track=pushpy.Track.eight(), plan_switches=False, **TIGHT)
    relaxed = make_cases(kind, seed={"point": 3003, "line": 4004, "disk": 6006}[kind], n_random=20, n_switch=4, relaxed=0.3)
    rows, failures = compare(mpc, kind, cases + relaxed)
    print(f"\n[{kind}] solve_qp (tol 1e-10) vs cvxpy: {summary(rows)}")
    assert not failures, f"{len(failures)} of {len(rows)} disagree:\n" + "\n".join(map(str, failures[:10]))


def test_schedule_as_int_sequence_is_the_same(kind, mpc, cases):
    t, x, sched = cases[0]
    a = mpc.solve_qp(t, x, sched)
    b = mpc.solve_qp(t, x, [int(c) for c in sched])
    assert a["status"] == b["status"]
    assert a["objective"] == pytest.approx(b["objective"], rel=1e-12, abs=1e-15)


def test_relaxed_segments_match_cvxpy(kind, mpc):
    cases = make_cases(kind, seed={"point": 3003, "line": 4004, "disk": 6006}[kind], n_random=20, n_switch=4, relaxed=0.3)
    assert any("*" in s for _, _, s in cases)
    rows, failures = compare(mpc, kind, cases)
    print(f"\n[{kind}] relaxed solve_qp vs cvxpy: {summary(rows)}")
    assert not failures, f"{len(failures)} of {len(rows)} disagree:\n" + "\n".join(map(str, failures[:10]))


def test_all_relaxed_is_a_lower_bound(kind, mpc, cases):
    """The exact search relies on it: relaxing segments never increases the QP optimum."""
    for t, x, sched in cases[:15]:
        full = mpc.solve_qp(t, x, sched)
        relaxed = mpc.solve_qp(t, x, "********")
        assert relaxed["status"] == "solved"
        if full["status"] == "solved":
            assert relaxed["qp_objective"] <= full["qp_objective"] * (1 + 1e-7) + 1e-12


def constraint_violations(kind: str, t: float, x, schedule: str, res) -> dict[str, float]:
    """Largest violation of each model §5 constraint group by a step's predicted trajectory."""
    hz = ref.horizon(kind, t, x)
    states = np.asarray(res.states)
    inputs = np.asarray(res.inputs)
    assert states.shape == (ref.N + 1, 4) and inputs.shape == (ref.N, hz.nu)
    xbar = states - hz.xs
    xbar[:, 2] = ref.wrap(xbar[:, 2])
    ubar = inputs - hz.us[: ref.N]
    dyn = max(
        float(np.max(np.abs(xbar[i + 1] - xbar[i] - ref.H * (hz.A[i] @ xbar[i] + hz.B[i] @ ubar[i])))) for i in range(ref.N)
    )
    fn = inputs[:, list(hz.fn_idx)]
    ft = inputs[:, list(hz.ft_idx)]
    pdot = inputs[:, hz.pd_idx]
    cone = max(float(np.max(-fn)), float(np.max(np.abs(ft) - hz.mu * fn)))
    mode = 0.0
    modes = ref.parse_schedule(schedule)
    for i in range(ref.N):
        m = modes[ref.SEG_OF_STEP[i]]
        if m == 0:
            mode = max(mode, abs(pdot[i]))
        elif m in (1, 2):
            s = 1.0 if m == 1 else -1.0
            mode = max(mode, float(np.max(np.abs(ft[i] - s * hz.mu * fn[i]))), -s * pdot[i])
    pb = float(np.max(np.abs(states[1:, 3]) - hz.p_max))
    return {
        "initial": float(np.max(np.abs(states[0] - np.asarray(x)))),
        "dynamics": dyn,
        "cone": cone,
        "mode": mode,
        "p_bound": pb,
    }


def test_step_prediction_satisfies_constraints(kind, mpc, cases):
    pusher = ref.make_pusher(kind)
    worst = dict.fromkeys(("initial", "dynamics", "cone", "mode", "p_bound"), -math.inf)
    n_fallback, problems = 0, []
    for t, x, sched in cases:
        res = mpc.step(t, x, sched)
        qp = mpc.solve_qp(t, x, sched)
        if qp["status"] in ("solved", "almost_solved"):
            assert res.fallback == "none" and res.schedule_used == sched
            assert res.objective == pytest.approx(qp["objective"], rel=1e-9, abs=1e-12)
            np.testing.assert_allclose(res.u0, qp["u0"], atol=1e-9)
        else:
            n_fallback += 1
            assert res.fallback.startswith("family_of_modes") or res.fallback == "safe_stop", res.fallback
        if res.schedule_used is None:
            assert res.fallback == "safe_stop" and math.isinf(res.objective)
            np.testing.assert_array_equal(res.command, 0.0)
            continue
        np.testing.assert_allclose(res.inputs[0], res.u0, atol=0)
        np.testing.assert_allclose(res.command, pusher.pusher_velocity(x, res.u0), rtol=1e-12, atol=1e-15)
        v = constraint_violations(kind, t, x, res.schedule_used, res)
        for k, val in v.items():
            worst[k] = max(worst[k], val)
            if val > CONSTRAINT_TOL:
                problems.append((t, sched, res.schedule_used, k, val))
    print(f"\n[{kind}] step: {n_fallback} fallbacks; worst violations " + str({k: f"{v:.1e}" for k, v in worst.items()}))
    assert not problems, "\n".join(map(str, problems[:10]))


def test_zero_error_sticking_tracks_the_nominal(kind, mpc):
    track = pushpy.Track.eight()
    pusher = ref.make_pusher(kind)
    for t in (0.0, 3.0, 0.3 * track.period, 0.7 * track.period):
        x, u = track.nominal(t, pusher)
        got = mpc.solve_qp(t, x, "00000000")
        want = ref.solve_schedule(ref.horizon(kind, t, x), "00000000")
        assert got["status"] == "solved" and want.status == "solved"
        assert got["objective"] <= 1e-9 and want.objective <= 1e-12
        np.testing.assert_allclose(got["u0"], u, atol=1e-7)
        np.testing.assert_allclose(want.u0, u, atol=1e-9)


def test_hand_assembled_clarabel_matches_cvxpy(kind, cases):
    """The benchmark's direct clarabel formulation is the same problem."""
    for t, x, sched in cases[:8] + cases[-4:]:
        hz = ref.horizon(kind, t, x)
        want = ref.solve_schedule(hz, sched)
        solver, read = ref.clarabel_solver(hz, sched)
        sol = solver.solve()
        if want.status == "infeasible":
            assert "Infeasible" in str(sol.status)
            continue
        assert str(sol.status) == "Solved"
        obj, u0 = read(sol)
        assert obj == pytest.approx(want.objective, rel=1e-8, abs=1e-11)
        np.testing.assert_allclose(u0, want.u0, atol=1e-8)


# --- Bad input --------------------------------------------------------------------------------
def test_error_hierarchy():
    for e in (pushpy.InputError, pushpy.SettingsError):
        assert issubclass(e, ValueError) and issubclass(e, pushpy.PushError)


@pytest.mark.parametrize(
    "x",
    [
        [0.0, 0.0, float("nan"), 0.0],
        [0.0, float("inf"), 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.2],  # pusher off the face (also off the disk's 1 rad)
    ],
    ids=["nan", "inf", "short", "long", "off-face"],
)
def test_bad_state(kind, mpc, x):
    with pytest.raises(pushpy.InputError):
        mpc.solve_qp(1.0, x, "00000000")
    with pytest.raises(pushpy.InputError):
        mpc.step(1.0, x, "00000000")
    hyb = pushpy.HybridMpc(pusher=ref.make_pusher(kind), track=pushpy.Track.eight(), plan_switches=False)
    with pytest.raises(pushpy.InputError):
        hyb.search(1.0, x)


@pytest.mark.parametrize("t", [float("nan"), float("inf")])
def test_bad_time(mpc, t):
    with pytest.raises(pushpy.InputError):
        mpc.solve_qp(t, [0.0, 0.0, 0.0, 0.0], "00000000")


@pytest.mark.parametrize(
    "schedule",
    ["0123xxxx", "0000000", "000000000", "", "0000000a", [0, 0, 0, 0, 0, 0, 0], [0, 0, 3, 0, 0, 0, 0, 0], [-1] * 8],
    ids=["chars", "7", "9", "empty", "letter", "7ints", "int3", "neg"],
)
def test_bad_schedule(mpc, schedule):
    x = [0.0, 0.0, 0.0, 0.0]
    with pytest.raises(pushpy.InputError):
        mpc.solve_qp(1.0, x, schedule)
    with pytest.raises(pushpy.InputError):
        mpc.step(1.0, x, schedule)


@pytest.mark.parametrize("cls", [pushpy.Mpc, pushpy.HybridMpc])
def test_unknown_setting(kind, cls):
    with pytest.raises(pushpy.SettingsError):
        cls(pusher=ref.make_pusher(kind), track=pushpy.Track.eight(), plan_switches=False, max_itr=3)
    with pytest.raises(pushpy.SettingsError):
        cls(pusher=ref.make_pusher(kind), horizon=30)  # segments no longer sum to the horizon
    with pytest.raises(pushpy.SettingsError):
        cls(pusher=ref.make_pusher(kind), r=[1.0, 1.0])
