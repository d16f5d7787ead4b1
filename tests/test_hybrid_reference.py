"""The exact hybrid MPC (model §6) against an independent big-M MIQP solved by SCIP.

* ``HybridMpc.solve``: the optimum agrees with cvxpy + SCIP (big-M from derived bounds, see
  ``reference.input_bounds``) to 1e-5 relative; SCIP's dual bound does not exceed it; the
  returned label's objective, re-solved by the cvxpy + Clarabel reference, is the optimum.

  SCIP receives the quadratic cost as second-order cones and separates them by outer
  approximation, so the continuous part of its incumbent is only accurate to a few 1e-5 of
  the cost (measured: up to 3.7e-5 above the exact QP optimum of the same schedule, with
  SCIP's reported gap at 7e-5 despite ``limits/gap`` 1e-7). The 1e-5 comparison is therefore
  made against SCIP's schedule re-solved exactly by the reference QP ("polished"); SCIP's raw
  objective must not be below the Rust optimum (SCIP never finds a better schedule) and is
  checked to 1e-4 above it.
* ``HybridMpc.enumerate`` (brute force over 6561 schedules) on a few instances: same optimum,
  same label wherever the label is well defined (runner-up clear of the tie tolerance).

SCIP takes 4-8 s per instance on a fast 2-core machine and 20-50 s on a slow one (a few to
a few hundred branch-and-bound nodes: the time goes into the cone relaxations, not the
search), so it checks 3 instances per pusher (the last one before a lobe switch), at most one
of which may end unproven (SCIP's numerics on the cones; it must then still not beat the
label); its time limit only guards against a hang. The brute-force test below
and ``crates/pushcore/tests/hybrid.rs`` check the search exactly, schedule by schedule.

The reference builds its problems about the track's own nominal, so the Rust searches here
plan no lobe switch (``plan_switches=False``, model §16).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import pushpy
import reference as ref

N_SCIP = 3  # instances per pusher compared with SCIP (the last one before a lobe switch)
N_ENUM = 1  # instances per pusher compared with brute force (the Rust suite checks many more)
N_ENUM_OF = {"disk": 3}  # the disk (model §11), which the Rust brute force does not cover
SCIP_REL = 1e-5
SCIP_RAW_REL = 1e-4  # accuracy of SCIP's own incumbent (outer-approximated cones), see above
SCIP_TIME_LIMIT = 600.0  # a hang guard: no instance comes near it

# cvxpy warns when SCIP stops at its time limit (status optimal_inaccurate); the status is
# asserted explicitly below, so the warning itself is not an error.
pytestmark = pytest.mark.filterwarnings("ignore:Solution may be inaccurate:UserWarning")


def instances(kind: str, seed: int, n: int):
    rng = np.random.default_rng(seed)
    track = pushpy.Track.eight()
    out = []
    for k in range(n):
        if k == n - 1:  # one horizon before a lobe switch: p* jumps, some schedules infeasible
            t = track.period / 2 - rng.uniform(0.1, ref.N * ref.H)
        else:
            t = rng.uniform(0.0, track.period)
        out.append((float(t), ref.sample_state(rng, kind, float(t), track)))
    return out


def tie(v: float) -> float:
    return 1e-6 * abs(v) + 1e-9


@pytest.mark.parametrize("kind", ["point", "line", "disk"])
def test_exact_search_matches_scip(kind):
    hyb = pushpy.HybridMpc(pusher=ref.make_pusher(kind), track=pushpy.Track.eight(), plan_switches=False)
    rows, problems, unproven = [], [], []
    for t, x in instances(kind, {"point": 11, "line": 22, "disk": 55}[kind], N_SCIP):
        t0 = time.perf_counter()
        r = hyb.search(t, x)
        label, obj, stats = r.schedule, r.objective, r.stats
        t_rust = time.perf_counter() - t0
        assert label is not None and stats["certified"] and stats["feasible"]
        hz = ref.horizon(kind, t, x)
        t0 = time.perf_counter()
        mi = ref.solve_miqp(hz, time_limit=SCIP_TIME_LIMIT)
        t_scip = time.perf_counter() - t0
        check = ref.solve_schedule(hz, label)
        row = dict(
            t=round(t, 4),
            rust=label,
            obj=obj,
            scip=mi.schedule,
            scip_obj=mi.objective,
            scip_bound=mi.bound,
            rel_raw=(mi.objective - obj) / abs(obj),
            rel=abs(obj - mi.polished) / abs(mi.polished),
            nodes=stats["nodes"],
            scip_nodes=mi.nodes,
            t_rust=round(t_rust, 3),
            t_scip=round(t_scip, 2),
        )
        rows.append(row)
        if mi.status != "optimal":
            # SCIP stopped (time limit, or numerics on the disk's MIQP) without proving its
            # incumbent: it must still not beat the label, nor bound above it.
            unproven.append((row, mi.status))
            if math.isfinite(mi.polished) and obj > mi.polished + tie(mi.polished):
                problems.append(("SCIP's (unproven) schedule is better than the label", row, mi.polished))
            if not math.isnan(mi.bound) and mi.bound > obj + SCIP_REL * abs(obj):
                problems.append(("Rust objective below SCIP's dual bound", row))
            continue
        if abs(obj - mi.polished) > SCIP_REL * abs(mi.polished):
            problems.append(("objective differs from SCIP's schedule re-solved", row, mi.polished))
        if not (obj * (1 - SCIP_REL) <= mi.objective <= obj * (1 + SCIP_RAW_REL)):
            problems.append(("objective differs from SCIP's raw objective", row))
        if not math.isnan(mi.bound) and mi.bound > obj + SCIP_REL * abs(obj):
            problems.append(("Rust objective below SCIP's proven lower bound", row))
        if not (check.ok and abs(check.objective - obj) <= 1e-6 * abs(obj) + 1e-9):
            problems.append(("label's objective differs from the reference QP", row, check.objective))
        if obj > mi.polished + tie(mi.polished):
            problems.append(("SCIP's schedule is better than the label", row, mi.polished))
    print(f"\n[{kind}] exact search vs SCIP big-M:")
    for r in rows:
        print("   ", r)
    print(
        f"    max rel diff to polished SCIP {max(r['rel'] for r in rows):.2e}, "
        f"raw SCIP {max(r['rel_raw'] for r in rows):.2e}; "
        f"rust {sum(r['t_rust'] for r in rows):.2f} s, scip {sum(r['t_scip'] for r in rows):.1f} s total"
    )
    assert not problems, "\n".join(map(str, problems))
    # All but one proven (the brute-force test covers every schedule exactly).
    assert len(unproven) <= 1, f"SCIP proved too few instances: {unproven}"


@pytest.mark.parametrize("kind", ["point", "line", "disk"])
def test_exact_search_matches_enumeration(kind):
    hyb = pushpy.HybridMpc(pusher=ref.make_pusher(kind), track=pushpy.Track.eight(), plan_switches=False)
    for t, x in instances(kind, {"point": 33, "line": 44, "disk": 66}[kind], N_ENUM_OF.get(kind, N_ENUM)):
        r = hyb.search(t, x)
        label, obj, stats = r.schedule, r.objective, r.stats
        t0 = time.perf_counter()
        e_label, e_obj, runner_up = hyb.enumerate(t, x)
        t_enum = time.perf_counter() - t0
        print(
            f"\n[{kind}] t={t:.3f}: search {label} {obj:.9g} ({stats['nodes']} nodes, "
            f"{stats['seconds']:.3f} s); enumerate {e_label} {e_obj:.9g} runner-up {runner_up:.9g} "
            f"({t_enum:.2f} s)"
        )
        assert obj == pytest.approx(e_obj, rel=1e-9, abs=1e-12)
        if runner_up - e_obj > tie(e_obj):
            assert label == e_label
        # The brute-force label re-solved independently.
        hz = ref.horizon(kind, t, x)
        assert ref.solve_schedule(hz, e_label).objective == pytest.approx(e_obj, rel=1e-6, abs=1e-9)


def test_bounds_are_valid_on_a_known_optimum():
    """The derived big-M bounds contain the optimal trajectory of the exact search's label."""
    kind = "point"
    hyb = pushpy.HybridMpc(pusher=ref.make_pusher(kind), track=pushpy.Track.eight(), plan_switches=False)
    for t, x in instances(kind, 55, 4):
        label = hyb.search(t, x).schedule
        hz = ref.horizon(kind, t, x)
        j_feas, _ = ref.feasible_upper_bound(hz)
        bd = ref.input_bounds(hz, j_feas)
        sol = ref.solve_schedule(hz, label)
        ubar = sol.inputs - hz.us[: ref.N]
        assert np.all(np.abs(ubar) <= bd.ubar_max)
        assert np.all(np.abs(sol.inputs[:, hz.pd_idx]) <= bd.m_pdot)
        fn = sol.inputs[:, list(hz.fn_idx)]
        assert np.all(2 * hz.mu * fn <= bd.m_cone + 1e-12)
