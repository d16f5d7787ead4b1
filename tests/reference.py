"""Independent references for the optimisation problems of model §5 and §6.

Nothing here uses the Rust MPC: the only things taken from pushpy are the model (the nominal
``Track.nominal`` and the Jacobians ``pusher.jacobians``, which ``test_model.py`` checks
against closed forms and finite differences). Everything else -- horizon, segments, weights,
constraints, mode cost, angle wrapping, the MIQP -- is written out again from docs/model.md.

Three formulations of the same problem:

* :func:`solve_schedule` -- model §5 for a given schedule in cvxpy, solved by Clarabel
  (tight tolerances, so it is the more accurate side of every comparison).
* :func:`clarabel_data` -- the same QP assembled by hand with ``scipy.sparse`` for the
  clarabel Python API (used by the benchmark; cross-checked against cvxpy in the tests).
* :func:`solve_miqp` -- model §6 as a big-M MIQP (one binary per segment and mode) in cvxpy,
  solved by SCIP. Every big-M is derived from explicit variable bounds, see
  :func:`input_bounds` and :func:`_mode_constraints_bigm`.

Schedules are 8-character strings over ``"012*"`` (``'*'`` = relaxed: friction cone only,
``pdot`` free) or sequences of 8 ints.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

import pushpy

# --- model §5-6 constants -------------------------------------------------------------------
N = 35
H = 0.03
SEGMENTS = (1, 5, 5, 5, 5, 5, 5, 4)
N_SEG = len(SEGMENTS)
SEG_OF_STEP = np.repeat(np.arange(N_SEG), SEGMENTS)
MODE_COST = 0.1 * np.array([0.0, 3.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0])

WEIGHTS = {
    # (Q, Q_N, R) diagonals.
    "point": (
        10.0 * np.array([3.0, 3.0, 0.1, 0.0]),
        2000.0 * np.array([3.0, 3.0, 0.1, 0.0]),
        0.5 * np.array([1.0, 1.0, 0.01]),
    ),
    "line": (
        10.0 * np.array([1.0, 1.0, 1.0, 0.1]),
        2000.0 * np.array([1.0, 1.0, 1.0, 0.1]),
        np.array([1.0, 1.0, 1.0, 1.0, 0.01]),
    ),
}

# The disk takes the point pusher's weights (model §11).
WEIGHTS["disk"] = WEIGHTS["point"]

# Input layout (model §2): point u = [fn, ft, pdot]; line u = [fn1, fn2, ft1, ft2, pdot];
# the disk's point pusher u = [fn, ft, phidot].
LAYOUT = {"point": ((0,), (1,), 2), "line": ((0, 1), (2, 3), 4), "disk": ((0,), (1,), 2)}

# model §7 sampling of errors in the nominal body frame (§11: the disk's e_phi in rad).
ERROR_STD = np.array([0.03, 0.03, 0.4, 0.025])
ERROR_STD_OF = {"point": ERROR_STD, "line": ERROR_STD, "disk": np.array([0.03, 0.03, 0.4, 0.55])}

# Tight Clarabel tolerances for the reference (the Rust core uses 1e-10).
# u0 is weakly determined by the cost (an error du in u0 changes it only by ~R du^2), so a
# 1e-6 comparison of u0 needs the reference far below that: at 1e-11 one line-pusher case
# was still 8.7e-7 off the 1e-13 solution; at 1e-12 the reference stays within ~1e-8 of it.
CLARABEL_REF = dict(
    tol_gap_abs=1e-12,
    tol_gap_rel=1e-12,
    tol_feas=1e-12,
    tol_infeas_abs=1e-10,
    tol_infeas_rel=1e-10,
    tol_ktratio=1e-10,
    max_iter=500,
)


def wrap(a):
    """Angle(s) wrapped to (-pi, pi]."""
    return a - 2.0 * np.pi * np.ceil((a - np.pi) / (2.0 * np.pi))


def make_pusher(kind: str):
    """``"point"``, ``"line"`` (square) or ``"disk"`` (the point pusher on model §11's disk)."""
    if kind == "disk":
        return pushpy.PointPusher(slider=pushpy.Slider.disk())
    return pushpy.PointPusher() if kind == "point" else pushpy.LinePusher()


def parse_schedule(schedule) -> tuple:
    """Per-segment modes: 0, 1, 2 or None (relaxed)."""
    if isinstance(schedule, str):
        if len(schedule) != N_SEG or any(c not in "012*" for c in schedule):
            raise ValueError(f"bad schedule {schedule!r}")
        return tuple(None if c == "*" else int(c) for c in schedule)
    out = tuple(None if m is None else int(m) for m in schedule)
    if len(out) != N_SEG or any(m not in (0, 1, 2, None) for m in out):
        raise ValueError(f"bad schedule {schedule!r}")
    return out


def schedule_str(modes: Sequence) -> str:
    return "".join("*" if m is None else str(int(m)) for m in modes)


def mode_cost(schedule) -> float:
    """The mode cost of model §6; relaxed segments cost 0 (a lower bound over their completions)."""
    modes = parse_schedule(schedule)
    return float(sum(w for m, w in zip(modes, MODE_COST, strict=False) if m in (1, 2)))


# --- Problem data ---------------------------------------------------------------------------
@dataclass
class Horizon:
    """Everything model §5 needs at one (t, x): nominal, Jacobians, weights, bounds."""

    kind: str
    t: float
    x: np.ndarray
    xs: np.ndarray  # (N+1, 4) nominal states x*(t + i h)
    us: np.ndarray  # (N+1, nu) nominal inputs
    A: np.ndarray  # (N, 4, 4) df/dx at the nominal of step i
    B: np.ndarray  # (N, 4, nu)
    xbar0: np.ndarray
    mu: float
    p_max: float
    q: np.ndarray = field(repr=False)
    q_n: np.ndarray = field(repr=False)
    r: np.ndarray = field(repr=False)
    # Offset-free model (mpc/observer.rs): world-frame h D(theta*_i) d per step, and the
    # steady-state target the cost is taken around: S (N+1, 4) state, V (N+1, nu) input.
    dw: np.ndarray | None = field(default=None, repr=False)
    S: np.ndarray | None = field(default=None, repr=False)
    V: np.ndarray | None = field(default=None, repr=False)

    @property
    def nu(self) -> int:
        return self.us.shape[1]

    @property
    def fn_idx(self) -> tuple:
        return LAYOUT[self.kind][0]

    @property
    def ft_idx(self) -> tuple:
        return LAYOUT[self.kind][1]

    @property
    def pd_idx(self) -> int:
        return LAYOUT[self.kind][2]

    def state_weights(self) -> np.ndarray:
        """(N, 4) weight of xbar_1..xbar_N (Q, and Q + Q_N on the last)."""
        w = np.tile(self.q, (N, 1))
        w[-1] += self.q_n
        return w

    def input_weights(self) -> np.ndarray:
        return np.tile(self.r, (N, 1))


#: The Rust default of ``offset_free.target_max_angle`` [rad].
TARGET_MAX_ANGLE = 0.15


def steady_target(hz: Horizon, d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The offset-free MPC's steady-state target (``mpc/observer.rs``), independently: for
    each step the heading and force offsets of least ``Q_theta dtheta^2 + df' R df`` with
    ``A[:3, 2] dtheta + B[:3, f] df + D(theta*) d = 0``, from the KKT system (the Rust core
    uses the normal equations). Returns ``(dw, S, V)``: the world-frame offset rates, and the
    target's state and input offsets (step N repeats step N-1)."""
    d = np.asarray(d, dtype=float)
    forces = [j for pair in zip(hz.fn_idx, hz.ft_idx, strict=False) for j in pair]
    dw = np.zeros((N, 4))
    S = np.zeros((N + 1, 4))
    V = np.zeros((N + 1, hz.nu))
    w = np.array([max(hz.q[2], 1e-6)] + [max(hz.r[j], 1e-9) for j in forces])
    for i in range(N):
        c, s = math.cos(hz.xs[i, 2]), math.sin(hz.xs[i, 2])
        dw[i] = [c * d[0] - s * d[1], s * d[0] + c * d[1], d[2], d[3]]
        if not d.any():
            continue
        m = np.column_stack([hz.A[i][:3, 2]] + [hz.B[i][:3, j] for j in forces])
        k = len(w)
        kkt = np.block([[2 * np.diag(w), m.T], [m, np.zeros((3, 3))]])
        sol = np.linalg.solve(kkt, np.concatenate([np.zeros(k), -dw[i, :3]]))[:k]
        if abs(sol[0]) > TARGET_MAX_ANGLE:
            sol *= TARGET_MAX_ANGLE / abs(sol[0])
        S[i, 2] = sol[0]
        V[i, forces] = sol[1:]
    S[N], V[N] = S[N - 1], V[N - 1]
    return dw, S, V


def horizon(kind: str, t: float, x, track=None, disturbance=None) -> Horizon:
    pusher = make_pusher(kind)
    track = track if track is not None else pushpy.Track.eight()
    x = np.asarray(x, dtype=float)
    ts = t + H * np.arange(N + 1)
    xs, us = track.nominal(ts, pusher)
    xs, us = np.asarray(xs), np.asarray(us)
    a = np.zeros((N, 4, 4))
    b = np.zeros((N, 4, pusher.nu))
    for i in range(N):
        a[i], b[i] = pusher.jacobians(xs[i], us[i])
    xbar0 = x - xs[0]
    xbar0[2] = wrap(xbar0[2])
    q, q_n, r = WEIGHTS[kind]
    hz = Horizon(kind, t, x, xs, us, a, b, xbar0, pusher.mu_p, pusher.p_max, q, q_n, r)
    if disturbance is not None:
        hz.dw, hz.S, hz.V = steady_target(hz, disturbance)
    return hz


def _cost_offsets(hz: Horizon) -> tuple[np.ndarray | float, np.ndarray | float]:
    """What X (xbar_1..N) and U (ubar_0..N-1) are penalised around: the target, or 0."""
    if hz.S is None:
        return 0.0, 0.0
    return hz.S[1:], hz.V[:N]


def sample_state(rng: np.random.Generator, kind: str, t: float, track=None) -> np.ndarray:
    """x = nominal + e with e ~ N(0, diag(ERROR_STD)^2) in the nominal body frame (model §7),
    redrawn while the pusher would be off the face."""
    pusher = make_pusher(kind)
    track = track if track is not None else pushpy.Track.eight()
    xn, _ = track.nominal(t, pusher)
    xn = np.asarray(xn)
    while True:
        e = rng.normal(0.0, ERROR_STD_OF[kind])
        c, s = math.cos(xn[2]), math.sin(xn[2])
        x = xn + np.array([c * e[0] - s * e[1], s * e[0] + c * e[1], e[2], e[3]])
        if abs(x[3]) <= pusher.p_max:
            x[2] = wrap(x[2])
            return x


# --- cvxpy building blocks ------------------------------------------------------------------
def _common(hz: Horizon):
    """Variables, dynamics, friction cone, p bounds and the cost of model §5.

    X[i] = xbar_{i+1} (i = 0..N-1), U[i] = ubar_i. The absolute input is u_i = u*_i + ubar_i,
    the absolute p is p_{i+1} = p*_{i+1} + xbar_{i+1,p}.
    """
    X = cp.Variable((N, 4), name="xbar")
    U = cp.Variable((N, hz.nu), name="ubar")
    cons = []
    for i in range(N):
        prev = hz.xbar0 if i == 0 else X[i - 1]
        rhs = prev + H * (hz.A[i] @ prev + hz.B[i] @ U[i])
        cons.append(X[i] == (rhs if hz.dw is None else rhs + H * hz.dw[i]))
    u_abs = hz.us[:N] + U
    for fi, ti in zip(hz.fn_idx, hz.ft_idx, strict=False):
        fn, ft = u_abs[:, fi], u_abs[:, ti]
        cons += [fn >= 0, ft <= hz.mu * fn, -ft <= hz.mu * fn]
    p_abs = hz.xs[1:, 3] + X[:, 3]
    cons += [p_abs <= hz.p_max, -p_abs <= hz.p_max]
    s_off, v_off = _cost_offsets(hz)
    cost = cp.sum(cp.multiply(hz.state_weights(), cp.square(X - s_off))) + cp.sum(
        cp.multiply(hz.input_weights(), cp.square(U - v_off))
    )
    return X, U, u_abs, cons, cost


def _steps_of(seg: int) -> np.ndarray:
    return np.flatnonzero(SEG_OF_STEP == seg)


def _mode_constraints(hz: Horizon, u_abs, modes) -> list:
    """The table of model §3, on the absolute input of every step of each segment."""
    cons = []
    for seg, m in enumerate(modes):
        if m is None:
            continue  # relaxed: cone only, pdot free
        st = _steps_of(seg)
        pdot = u_abs[st, hz.pd_idx]
        if m == 0:
            cons.append(pdot == 0)
        else:
            sign = 1.0 if m == 1 else -1.0
            for fi, ti in zip(hz.fn_idx, hz.ft_idx, strict=False):
                cons.append(u_abs[st, ti] == sign * hz.mu * u_abs[st, fi])
            cons.append(sign * pdot >= 0)
    return cons


_STATUS = {
    cp.OPTIMAL: "solved",
    cp.OPTIMAL_INACCURATE: "almost_solved",
    cp.INFEASIBLE: "infeasible",
    cp.INFEASIBLE_INACCURATE: "infeasible",
    cp.UNBOUNDED: "infeasible",
    cp.UNBOUNDED_INACCURATE: "infeasible",
    cp.USER_LIMIT: "max_iterations",
}


@dataclass
class QpResult:
    status: str
    objective: float  # QP optimum + mode cost (inf unless solved)
    qp_objective: float
    u0: np.ndarray | None  # absolute u_0 = ubar_0 + u*(t)
    states: np.ndarray | None = None  # (N+1, 4) absolute predicted states (angle wrapped)
    inputs: np.ndarray | None = None  # (N, nu) absolute inputs
    solve_time: float = math.nan  # Clarabel's own time [s]
    wall_time: float = math.nan  # cvxpy total (canonicalisation + solve) [s]

    @property
    def ok(self) -> bool:
        return self.status in ("solved", "almost_solved")


def _predicted(hz: Horizon, xbar: np.ndarray, ubar: np.ndarray):
    states = np.vstack([hz.x, hz.xs[1:] + xbar])
    states[:, 2] = wrap(states[:, 2])
    return states, hz.us[:N] + ubar


def solve_schedule(hz: Horizon, schedule, **clarabel_opts) -> QpResult:
    """The QP of model §5 for ``schedule`` in cvxpy + Clarabel.

    With the default (reference) tolerances, a solve that ends ``almost_solved`` (Clarabel
    could not reach 1e-12) is repeated at 1e-11 and then 1e-10, and the first fully solved
    result is returned; explicit ``clarabel_opts`` are used as given.
    """
    modes = parse_schedule(schedule)
    X, U, u_abs, cons, cost = _common(hz)
    cons += _mode_constraints(hz, u_abs, modes)
    prob = cp.Problem(cp.Minimize(cost), cons)
    ladder = [{}] if clarabel_opts else [{}, _tols(1e-11), _tols(1e-10)]
    t0 = time.perf_counter()
    for extra in ladder:
        opts = {**CLARABEL_REF, **clarabel_opts, **extra}
        try:
            with warnings.catch_warnings():
                # Reported through the status instead.
                warnings.filterwarnings("ignore", "Solution may be inaccurate", UserWarning)
                prob.solve(solver=cp.CLARABEL, **opts)
            status = _STATUS.get(prob.status, "numerical_error")
        except cp.SolverError:
            status = "numerical_error"
        if status != "almost_solved":
            break
    wall = time.perf_counter() - t0
    st = prob.solver_stats.solve_time if prob.solver_stats is not None else math.nan
    if status not in ("solved", "almost_solved"):
        return QpResult(status, math.inf, math.inf, None, solve_time=st, wall_time=wall)
    # Re-evaluate the cost from the solution (not the solver's reported value).
    xbar, ubar = X.value, U.value
    s_off, v_off = _cost_offsets(hz)
    qp = float(np.sum(hz.state_weights() * (xbar - s_off) ** 2) + np.sum(hz.input_weights() * (ubar - v_off) ** 2))
    states, inputs = _predicted(hz, xbar, ubar)
    return QpResult(status, qp + mode_cost(modes), qp, inputs[0].copy(), states, inputs, st, wall)


def _tols(v: float) -> dict:
    return dict(tol_gap_abs=v, tol_gap_rel=v, tol_feas=v)


# --- The same QP for the clarabel Python API ------------------------------------------------
def clarabel_data(hz: Horizon, schedule):
    """``(P, q, A, b, cones)`` of model §5 in Clarabel's form ``min 1/2 z'Pz + q'z,
    Az + s = b, s in K``, assembled with scipy.sparse.

    z = [xbar_1 .. xbar_N | ubar_0 .. ubar_{N-1}] (row-major per step). Cost
    sum w_k z_k^2 = 1/2 z' (2 diag w) z. Zero cone: dynamics and the mode equalities.
    Nonnegative cone (A z <= b): f_n >= 0, cone, pdot sign, p bounds.
    """
    modes = parse_schedule(schedule)
    nu, mu = hz.nu, hz.mu
    nx_tot = 4 * N

    def xc(i, j):  # xbar_i, i = 1..N
        return 4 * (i - 1) + j

    def uc(i, j):
        return nx_tot + nu * i + j

    n = nx_tot + nu * N
    w = np.concatenate([hz.state_weights().ravel(), hz.input_weights().ravel()])
    P = sp.diags(2.0 * w, format="csc")
    q = np.zeros(n)

    eq_r, eq_c, eq_v, eq_b = [], [], [], []
    in_r, in_c, in_v, in_b = [], [], [], []

    def add(rows, cols, vals, rhs, lst_r, lst_c, lst_v, lst_b):
        r = len(lst_b)
        lst_r.extend([r] * len(cols))
        lst_c.extend(cols)
        lst_v.extend(vals)
        lst_b.append(rhs)

    def eq(cols, vals, rhs):
        add(None, cols, vals, rhs, eq_r, eq_c, eq_v, eq_b)

    def le(cols, vals, rhs):
        add(None, cols, vals, rhs, in_r, in_c, in_v, in_b)

    for i in range(N):
        a = np.eye(4) + H * hz.A[i]
        hb = H * hz.B[i]
        for j in range(4):
            cols, vals = [xc(i + 1, j)], [1.0]
            rhs = 0.0
            if i == 0:
                rhs = float(a[j] @ hz.xbar0)
            else:
                cols += [xc(i, k) for k in range(4)]
                vals += list(-a[j])
            cols += [uc(i, k) for k in range(nu)]
            vals += list(-hb[j])
            eq(cols, vals, rhs)
        us = hz.us[i]
        m = modes[SEG_OF_STEP[i]]
        pd = hz.pd_idx
        for fi, ti in zip(hz.fn_idx, hz.ft_idx, strict=False):
            le([uc(i, fi)], [-1.0], us[fi])  # fn >= 0
            le([uc(i, ti), uc(i, fi)], [1.0, -mu], mu * us[fi] - us[ti])  # ft <= mu fn
            le([uc(i, ti), uc(i, fi)], [-1.0, -mu], mu * us[fi] + us[ti])  # -ft <= mu fn
            if m in (1, 2):
                s = 1.0 if m == 1 else -1.0
                eq([uc(i, ti), uc(i, fi)], [1.0, -s * mu], s * mu * us[fi] - us[ti])
        if m == 0:
            eq([uc(i, pd)], [1.0], -us[pd])
        elif m in (1, 2):
            s = 1.0 if m == 1 else -1.0
            le([uc(i, pd)], [-s], s * us[pd])  # s pdot >= 0
        p_next = hz.xs[i + 1, 3]
        le([xc(i + 1, 3)], [1.0], hz.p_max - p_next)
        le([xc(i + 1, 3)], [-1.0], hz.p_max + p_next)

    n_eq, n_in = len(eq_b), len(in_b)
    A = sp.coo_matrix((eq_v + in_v, (eq_r + [r + n_eq for r in in_r], eq_c + in_c)), shape=(n_eq + n_in, n)).tocsc()
    b = np.array(eq_b + in_b)
    return P, q, A, b, (n_eq, n_in)


def clarabel_solver(hz: Horizon, schedule, **settings):
    """A clarabel.DefaultSolver for :func:`clarabel_data` (built, not yet solved), and a
    function mapping its solution to ``(objective, u0)``."""
    import clarabel

    P, q, A, b, (n_eq, n_in) = clarabel_data(hz, schedule)
    s = clarabel.DefaultSettings()
    s.verbose = False
    for k, v in {**CLARABEL_REF, **settings}.items():
        setattr(s, k, v)
    cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(n_in)]
    solver = clarabel.DefaultSolver(P, q, A, b, cones, s)
    w = 0.5 * P.diagonal()
    mc = mode_cost(schedule)

    def read(sol):
        z = np.asarray(sol.x)
        return float(np.sum(w * z * z)) + mc, hz.us[0] + z[4 * N : 4 * N + hz.nu]

    return solver, read


# --- Big-M MIQP (model §6) -------------------------------------------------------------------
FAMILY = ("00000000", "10000000", "20000000", "11000000", "22000000", "11111111", "22222222")


def feasible_upper_bound(hz: Horizon, candidates: Sequence[str] = FAMILY) -> tuple[float, str]:
    """``min`` of (QP optimum + mode cost) over a few schedules that are usually feasible:
    an upper bound J_feas on the MIQP optimum (any feasible schedule gives one)."""
    best, arg = math.inf, ""
    for s in candidates:
        r = solve_schedule(hz, s)
        if r.ok and r.objective < best:
            best, arg = r.objective, s
    if not math.isfinite(best):
        raise RuntimeError("no candidate schedule is feasible: no finite big-M can be derived")
    return best, arg


@dataclass
class Bounds:
    """Explicit input bounds |ubar_ij| <= ubar_max[j] and the big-M constants of every step."""

    j_bound: float
    ubar_max: np.ndarray  # (nu,)
    m_pdot: np.ndarray  # (N,) range bound of |pdot_i|
    m_cone: np.ndarray  # (N, n_contacts) range of mu fn_c -+ ft_c


def input_bounds(hz: Horizon, j_feasible: float) -> Bounds:
    """Bounds that provably keep every MIQP optimum feasible.

    Let (z*, ubar*) be an optimum of the MIQP and J_feas the objective (QP optimum + mode cost)
    of any feasible schedule. Then ``QP(ubar*) + modecost(z*) <= J_feas`` and the mode cost is
    >= 0, so ``sum_ij R_jj ubar*_ij^2 <= QP(ubar*) <= J_feas`` and every single term obeys
    ``R_jj ubar*_ij^2 <= J_feas``, i.e. ``|ubar*_ij| <= sqrt(J_feas / R_jj)``. J_feas is itself a
    numerical value (Clarabel, ~1e-11 accurate); the bound uses ``J = 1.01 J_feas + 1e-6``,
    which covers that error many times over and only makes M larger by <= 0.5%.

    Adding ``|ubar_ij| <= ubar_max_j`` as explicit constraints therefore cuts off no optimum,
    and on the bounded set:

    * ``pdot_i = pdot*_i + ubar_i,pd`` lies in ``[-M_p, M_p]`` with
      ``M_p,i = |pdot*_i| + ubar_max_pd``;
    * ``f_n,ic <= fn*_ic + ubar_max_fn_c``; with the (always enforced) cone
      ``|f_t| <= mu f_n`` the expressions ``mu f_n - f_t`` and ``mu f_n + f_t`` lie in
      ``[0, 2 mu f_n] subset [0, M_c,ic]`` with ``M_c,ic = 2 mu (fn*_ic + ubar_max_fn_c)``.
    """
    j = 1.01 * j_feasible + 1e-6
    ubar_max = np.sqrt(j / hz.r)
    m_pdot = np.abs(hz.us[:N, hz.pd_idx]) + ubar_max[hz.pd_idx]
    m_cone = np.stack(
        [2.0 * hz.mu * (hz.us[:N, fi] + ubar_max[fi]) for fi in hz.fn_idx],
        axis=1,
    )
    return Bounds(j, ubar_max, m_pdot, m_cone)


def _mode_constraints_bigm(hz: Horizon, u_abs, z, bd: Bounds) -> list:
    """Big-M form of the model §3 table; z[seg, mode] binary, sum_mode z = 1.

    Each mode constraint is ``expr == 0`` or ``expr >= 0`` (``<= 0``) on an expression whose
    range over the bounded set is known (see :func:`input_bounds`), relaxed by
    ``M (1 - z)`` with M = that range, so it is exact when z = 1 and void when z = 0:

    * stick   (z0): ``pdot = 0``        -> ``|pdot_i| <= M_p,i (1 - z0)``
    * left    (z1): ``ft_c - mu fn_c = 0`` -> since the cone gives ``mu fn_c - ft_c >= 0``,
      only ``mu fn_c - ft_c <= M_c,ic (1 - z1)`` is needed; ``pdot >= 0`` ->
      ``pdot_i >= -M_p,i (1 - z1)``
    * right   (z2): ``ft_c + mu fn_c = 0`` -> ``mu fn_c + ft_c <= M_c,ic (1 - z2)``;
      ``pdot <= 0`` -> ``pdot_i <= M_p,i (1 - z2)``
    """
    cons = []
    for seg in range(N_SEG):
        st = _steps_of(seg)
        pdot = u_abs[st, hz.pd_idx]
        mp = bd.m_pdot[st]
        cons += [pdot <= cp.multiply(mp, 1 - z[seg, 0]), -pdot <= cp.multiply(mp, 1 - z[seg, 0])]
        cons += [-pdot <= cp.multiply(mp, 1 - z[seg, 1]), pdot <= cp.multiply(mp, 1 - z[seg, 2])]
        for c, (fi, ti) in enumerate(zip(hz.fn_idx, hz.ft_idx, strict=False)):
            fn, ft = u_abs[st, fi], u_abs[st, ti]
            mc = bd.m_cone[st, c]
            cons += [hz.mu * fn - ft <= cp.multiply(mc, 1 - z[seg, 1])]
            cons += [hz.mu * fn + ft <= cp.multiply(mc, 1 - z[seg, 2])]
    return cons


@dataclass
class MiqpResult:
    status: str  # cvxpy status
    objective: float  # cost evaluated at SCIP's solution (QP part + mode cost)
    schedule: str
    bound: float  # SCIP's dual bound (may be nan if unavailable)
    polished: float  # the reference QP (Clarabel) re-solved for SCIP's schedule
    j_feasible: float
    j_feasible_schedule: str
    bounds: Bounds
    seconds: float  # SCIP solve time
    nodes: int


# SCIP accuracy. The quadratic cost reaches SCIP as second-order cones (cvxpy's conic
# interface), which SCIP separates by outer approximation: feastol 1e-8 puts the cost evaluated
# at its solution within ~5e-7 relative of the exact QP optimum of its schedule, enough for a
# 1e-5 comparison. Tighter settings (gap 1e-9, feastol 1e-9) ran into 120 s time limits without
# closing the gap, at 1e-7 / 1e-8 instances take 1-10 s.
SCIP_PARAMS = {
    "limits/gap": 1e-7,
    "numerics/feastol": 1e-8,
    "numerics/dualfeastol": 1e-8,
}


def solve_miqp(hz: Horizon, *, time_limit: float = 120.0, scip_params: dict | None = None) -> MiqpResult:
    j_feas, s_feas = feasible_upper_bound(hz)
    bd = input_bounds(hz, j_feas)
    X, U, u_abs, cons, cost = _common(hz)
    z = cp.Variable((N_SEG, 3), boolean=True, name="z")
    cons += [cp.sum(z, axis=1) == 1]
    cons += [U <= np.tile(bd.ubar_max, (N, 1)), -U <= np.tile(bd.ubar_max, (N, 1))]
    cons += _mode_constraints_bigm(hz, u_abs, z, bd)
    obj = cost + MODE_COST @ (z[:, 1] + z[:, 2])
    prob = cp.Problem(cp.Minimize(obj), cons)
    params = {**SCIP_PARAMS, "limits/time": time_limit, **(scip_params or {})}
    prob.solve(solver=cp.SCIP, scip_params=params)
    stats = prob.solver_stats
    model = stats.extra_stats.get("model") if isinstance(stats.extra_stats, dict) else None
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return MiqpResult(prob.status, math.inf, "", math.nan, math.inf, j_feas, s_feas, bd, stats.solve_time, 0)
    zv = np.rint(z.value).astype(int)
    sched = "".join(str(int(np.argmax(row))) for row in zv)
    xbar, ubar = X.value, U.value
    qp = float(np.sum(hz.state_weights() * xbar**2) + np.sum(hz.input_weights() * ubar**2))
    bound, nodes = math.nan, 0
    if model is not None:
        try:
            bound = float(model.getDualbound())
            nodes = int(model.getNNodes())
        except Exception:  # noqa: BLE001 - statistics are optional
            pass
    polished = solve_schedule(hz, sched).objective
    return MiqpResult(
        prob.status,
        qp + mode_cost(sched),
        sched,
        bound,
        polished,
        j_feas,
        s_feas,
        bd,
        stats.solve_time,
        nodes,
    )


def enumerate_reference(hz: Horizon, schedules: Sequence[str]) -> dict[str, float]:
    """Reference objectives of a list of schedules (inf where infeasible)."""
    return {s: solve_schedule(hz, s).objective for s in schedules}
