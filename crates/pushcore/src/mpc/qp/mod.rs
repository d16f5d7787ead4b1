//! QP assembly with a mode-independent sparsity pattern, and the Clarabel session.
//!
//! Clarabel solves `min ½ zᵀPz + qᵀz  s.t.  Az + s = b,  s ∈ K`. Here `q = 0`,
//! `K = {0}^{n_eq} × R_+^{n_in}` and
//!
//! ```text
//! z = [x̄_1 .. x̄_N | ū_0 .. ū_{N-1} | σ_{i,c} (i < N, c < C)]
//! P = 2 blockdiag(Q, .., Q, Q + Q_N, R, .., R, 1, .., 1)
//! ```
//!
//! The auxiliary `σ_{i,c}` let every contact mode use the same structural nonzeros: each
//! step has `C` "mode rows" in the zero cone, each with entries on `f_nc, f_tc, ṗ` (ṗ in row
//! 0 only) of step `i` and on its own `σ_{i,c}`. An auxiliary variable that no row pins has
//! only its `P` entry, so it is exactly 0 at the optimum and costs nothing.
//!
//! | mode | mode row `c` (`= b`) | cone rows | `ṗ`-sign row |
//! |---|---|---|---|
//! | stick | `c = 0`: `ṗ̄ = -ṗ*`; `c > 0`: `σ = 0` | `μ f_n ∓ f_t >= 0` | dummy |
//! | slide left | `f̄_t - μ f̄_n = μ f_n* - f_t*` | dummy | `ṗ >= 0` |
//! | slide right | `f̄_t + μ f̄_n = -(μ f_n* + f_t*)` | dummy | `ṗ <= 0` |
//! | relaxed | `σ = 0` | `μ f_n ∓ f_t >= 0` | dummy |
//!
//! A dummy row is `0ᵀz <= 1`: all coefficients zero, so its slack stays at 1 and the
//! interior-point method keeps a strict interior (in the sliding modes one of the two cone
//! rows would otherwise be tight by construction). Every step also has `f_nc >= 0` and the
//! two bounds `±(x̄_{i+1,p} + p*_{i+1}) <= p_max`. The dynamics rows, in the zero cone, are
//! `x̄_{i+1} - (I + h A_i) x̄_i - h B_i ū_i = 0` (the `x̄_0` term moves to `b` for `i = 0`).
//!
//! **Command rate rows.** A robot cannot change the pusher's velocity at once (model §12's
//! acceleration limit). When the caller sets a limit ([`Session::set_command_limit`]: the
//! previous command `v_prev` and the largest change `Δ` per control period), four rows
//! bound the first command `v_0 = G(x_0) u_0` (the pusher velocity of model §2 at the measured
//! state, exactly linear in `u_0`):
//! `±(G_k ū_0 + G_k u*_0 - v_prev,k) - s <= Δ` for the world axes `k = x, y`, with one
//! slack `s` weighted by [`RATE_SLACK_WEIGHT`] in `P` (soft, so no schedule becomes
//! infeasible because of it; its cost is part of the reported objective, so a schedule
//! whose first mode the robot cannot reach in one period ranks worse). Without a
//! limit the rows are `-s <= 1` and `s = 0`: the problem of model §5 exactly.
//!
//! **Offset-free model.** A disturbance estimate `d` (`observer.rs`) adds `h D(θ*_i) d` to
//! the right-hand side of every step's dynamics rows, and its steady-state target moves the
//! nominal (`Assembly::prepare_disturbance`, once per prepare, not per solve): only `b` and
//! the nominal change, never the pattern.
//!
//! All values are written in a fixed order into one buffer (`Assembly::emit_a`) and
//! scattered to the CSC order computed once, then passed to Clarabel's `update_A`/`update_b`.

use super::schedule::Schedule;
use super::settings::MpcSettings;
use crate::error::Error;
use crate::model::{wrap_angle, Input, JacU, JacX, Mode, Model, State, MAX_NU, NX};
use crate::trajectory::{nominal, Track};
use crate::transition::Nominal;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

mod session;
mod target;

pub(crate) use session::Session;
use target::target_weights;

/// Early stop on a cutoff: largest relative dual residual, and the relative margin by which
/// Clarabel's dual cost must exceed the cutoff (the stop is then proven by
/// [`Session::dual_bound`], or the QP is solved again without cutoff).
const CUTOFF_RES_DUAL: f64 = 1e-7;
const CUTOFF_SLACK: f64 = 1e-6;

/// Structural nonzeros of `∂f/∂x` besides the diagonal (model docs: `ẋ, ẏ` depend on `θ`,
/// `ω` on `p`). The assembly keeps the diagonal too, so `I + h A` fits.
const A_OFFDIAG: [(usize, usize); 3] = [(0, 2), (1, 2), (2, 3)];
/// The same on a curved slider (the disk), whose force direction turns with `s`: `ẋ, ẏ`
/// depend on `s` too.
const A_OFFDIAG_CURVED: [(usize, usize); 5] = [(0, 2), (1, 2), (2, 3), (0, 3), (1, 3)];

fn a_offdiag(m: &Model) -> &'static [(usize, usize)] {
    if m.slider().curved() {
        &A_OFFDIAG_CURVED
    } else {
        &A_OFFDIAG
    }
}

/// Weight of the command-rate slack `s` in the cost (per (m/s)²): 1 mm/s over the limit
/// costs as much as ~13 mm of terminal position error.
pub const RATE_SLACK_WEIGHT: f64 = 1e6;

/// Command-rate rows after the per-step rows.
const RATE_ROWS: usize = 4;

/// Outcome of one QP solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SolveStatus {
    /// Solved to the full tolerances.
    Solved,
    /// Solved to Clarabel's reduced tolerances only.
    AlmostSolved,
    /// The schedule is infeasible (a primal, or at reduced accuracy, infeasibility
    /// certificate). Dual infeasibility cannot occur for this bounded convex QP and is also
    /// reported here should the solver claim it.
    Infeasible,
    /// The iteration limit was reached.
    MaxIterations,
    /// The time limit was reached.
    TimeLimit,
    /// The solver failed numerically (or made insufficient progress, or returned
    /// non-finite values).
    NumericalError,
}

impl SolveStatus {
    /// Whether the solution is usable (`Solved` or `AlmostSolved`).
    pub fn is_ok(self) -> bool {
        matches!(self, SolveStatus::Solved | SolveStatus::AlmostSolved)
    }

    fn from_clarabel(s: SolverStatus) -> Self {
        match s {
            SolverStatus::Solved => SolveStatus::Solved,
            SolverStatus::AlmostSolved => SolveStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible
            | SolverStatus::AlmostPrimalInfeasible
            | SolverStatus::DualInfeasible
            | SolverStatus::AlmostDualInfeasible => SolveStatus::Infeasible,
            SolverStatus::MaxIterations => SolveStatus::MaxIterations,
            SolverStatus::MaxTime | SolverStatus::CallbackTerminated => SolveStatus::TimeLimit,
            SolverStatus::NumericalError | SolverStatus::InsufficientProgress | SolverStatus::Unsolved => {
                SolveStatus::NumericalError
            }
        }
    }
}

/// The result of one QP for a schedule: what the exact search needs, `Copy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpOutcome {
    /// Solver status.
    pub status: SolveStatus,
    /// QP optimum (the cost of model §5, not halved); `+∞` unless `status.is_ok()`.
    pub qp_objective: f64,
    /// `qp_objective` plus the schedule's mode cost (model §6); `+∞` unless `status.is_ok()`.
    pub objective: f64,
    /// First input `u_0 = ū_0 + u*(t)`, padded; zero unless `status.is_ok()`.
    pub u0: Input,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Dimensions and index maps of the QP.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Layout {
    pub n_steps: usize,
    pub nu: usize,
    pub nc: usize,
    /// Variables.
    pub n: usize,
    /// Zero-cone rows (dynamics, then mode rows).
    pub n_eq: usize,
    /// Nonnegative-cone rows.
    pub n_in: usize,
}

impl Layout {
    fn new(n_steps: usize, nu: usize, nc: usize) -> Self {
        Self {
            n_steps,
            nu,
            nc,
            n: n_steps * (NX + nu + nc) + 1,
            n_eq: n_steps * (NX + nc),
            n_in: n_steps * (3 * nc + 3) + RATE_ROWS,
        }
    }
    /// Column of the command-rate slack.
    #[inline]
    fn rate_col(&self) -> usize {
        self.n_steps * (NX + self.nu + self.nc)
    }
    /// First command-rate row.
    #[inline]
    fn rate_row(&self) -> usize {
        self.n_eq + self.n_steps * (3 * self.nc + 3)
    }
    fn m(&self) -> usize {
        self.n_eq + self.n_in
    }
    /// Column of `x̄_i[j]`, `i = 1..=N`.
    #[inline]
    pub fn xcol(&self, i: usize, j: usize) -> usize {
        (i - 1) * NX + j
    }
    /// Column of `ū_i[j]`, `i = 0..N`.
    #[inline]
    pub fn ucol(&self, i: usize, j: usize) -> usize {
        self.n_steps * NX + i * self.nu + j
    }
    #[inline]
    fn scol(&self, i: usize, c: usize) -> usize {
        self.n_steps * (NX + self.nu) + i * self.nc + c
    }
    #[inline]
    fn dyn_row(&self, i: usize, j: usize) -> usize {
        i * NX + j
    }
    #[inline]
    fn mode_row(&self, i: usize, c: usize) -> usize {
        self.n_steps * NX + i * self.nc + c
    }
    /// First nonnegative row of step `i`: `f_n` rows, `+` cone rows, `-` cone rows, ṗ sign,
    /// p upper, p lower.
    #[inline]
    fn ineq_base(&self, i: usize) -> usize {
        self.n_eq + i * (3 * self.nc + 3)
    }
}

/// Per-call data: the nominal along the horizon, its Jacobians, and the modes per step.
#[derive(Debug, Clone)]
pub(crate) struct Assembly {
    pub lay: Layout,
    pub model: Model,
    pub h: f64,
    /// `x*(t + i h)`, `i = 0..=N`.
    pub xs: Vec<State>,
    /// `u*(t + i h)`, `i = 0..=N` (the last one is unused).
    pub us: Vec<Input>,
    ja: Vec<JacX>,
    jb: Vec<JacU>,
    /// `x̄_0`.
    pub xbar0: State,
    /// Mode of each step (`None` = relaxed).
    modes: Vec<Option<Mode>>,
    /// Segment index of each step.
    seg_of_step: Vec<usize>,
    /// Command-rate limit: previous command `(v_x, v_y)` and largest change per period.
    pub rate_limit: Option<([f64; 2], f64)>,
    /// Disturbance estimate `d` of the offset-free model (body frame, `observer.rs`).
    pub disturbance: [f64; NX],
    /// Plan around the steady-state target of the disturbed model, its heading bound, and
    /// the weights of its minimum-norm solution (`Q_θ`, `R`).
    target: bool,
    target_max_angle: f64,
    target_w: [f64; 1 + MAX_NU],
    /// The target's heading offset `δθ_s` and force offsets `δf_s` of each step (0 when
    /// off or `d = 0`).
    target_theta: Vec<f64>,
    target_df: Vec<Input>,
    /// What the offset-free model adds to each step's dynamics rows, from `prepare` (all
    /// zero when `d = 0`): `h D(θ*_i) d`, less what the target cancels (module docs).
    dyn_rhs: Vec<[f64; NX]>,
}

impl Assembly {
    fn new(model: Model, s: &MpcSettings) -> Self {
        let lay = Layout::new(s.horizon, model.nu(), model.n_contacts());
        let mut seg_of_step = Vec::with_capacity(s.horizon);
        for (k, &len) in s.segments.iter().enumerate() {
            seg_of_step.resize(seg_of_step.len() + len, k);
        }
        Self {
            lay,
            model,
            h: s.step,
            xs: vec![State::zeros(); s.horizon + 1],
            us: vec![[0.0; MAX_NU]; s.horizon + 1],
            ja: vec![JacX::zeros(); s.horizon],
            jb: vec![JacU::zeros(); s.horizon],
            xbar0: State::zeros(),
            modes: vec![Some(Mode::Stick); s.horizon],
            seg_of_step,
            rate_limit: None,
            disturbance: [0.0; NX],
            target: s.offset_free.target,
            target_max_angle: s.offset_free.target_max_angle,
            target_w: target_weights(s),
            target_theta: vec![0.0; s.horizon + 1],
            target_df: vec![[0.0; MAX_NU]; s.horizon + 1],
            dyn_rhs: vec![[0.0; NX]; s.horizon],
        }
    }

    /// Evaluates the nominal and its Jacobians along the horizon from `t`, and `x̄_0`.
    fn prepare(&mut self, nom: Nominal<'_>, t: f64, x: &State) {
        for i in 0..=self.lay.n_steps {
            let (xs, us) = nom.at(&self.model, t + i as f64 * self.h);
            self.xs[i] = xs;
            self.us[i] = us;
            if i < self.lay.n_steps {
                let (ja, jb) = self.model.jacobians(&xs, &us);
                debug_assert!(pattern_holds(&ja, &jb, &self.model));
                self.ja[i] = ja;
                self.jb[i] = jb;
            }
        }
        self.target_theta.fill(0.0);
        self.target_df.fill([0.0; MAX_NU]);
        self.dyn_rhs.fill([0.0; NX]);
        if self.disturbance.iter().any(|&v| v != 0.0) {
            self.prepare_disturbance();
        }
        let mut e = x - self.xs[0];
        e[2] = wrap_angle(e[2]);
        self.xbar0 = e;
    }

    /// `G(x_0)` (rows: world x, y) of the first command `v_0 = G u_0` (module docs).
    fn command_gain(&self) -> [[f64; MAX_NU]; 2] {
        let m = &self.model;
        let ls = m.ls();
        let x = self.xs[0] + self.xbar0;
        let p = x[3];
        let (sn, cs) = x[2].sin_cos();
        // v_b = A_11 F + t_ω perp(r) + ṡ dr/ds at the reference point r = r(s), with
        // t_ω = A_33 Σ_c r_c × F_c and perp(r) = (-r_y, r_x).
        let rf = m.slider().frame(p);
        let perp = [-rf.r[1], rf.r[0]];
        let mut gb = [[0.0; MAX_NU]; 2];
        for c in 0..m.n_contacts() {
            let fr = m.contact_frame(p, c);
            for (col, v) in [(m.fn_index(c), fr.n), (m.ft_index(c), fr.d)] {
                let tw = ls.a33 * (fr.r[0] * v[1] - fr.r[1] * v[0]);
                gb[0][col] = ls.a11 * v[0] + tw * perp[0];
                gb[1][col] = ls.a11 * v[1] + tw * perp[1];
            }
        }
        gb[0][m.pdot_index()] = rf.dr[0];
        gb[1][m.pdot_index()] = rf.dr[1];
        let mut g = [[0.0; MAX_NU]; 2];
        for j in 0..MAX_NU {
            g[0][j] = cs * gb[0][j] - sn * gb[1][j];
            g[1][j] = sn * gb[0][j] + cs * gb[1][j];
        }
        g
    }

    fn set_schedule(&mut self, schedule: &Schedule) {
        for (m, &k) in self.modes.iter_mut().zip(&self.seg_of_step) {
            *m = schedule.segment(k);
        }
    }

    /// Calls `f(row, col, value)` for every structural nonzero of `A`, always in the same
    /// order and with the same `(row, col)` whatever the data: the construction records the
    /// pattern from one pass, and every update writes values from another.
    #[inline(always)]
    fn emit_a(&self, mut f: impl FnMut(usize, usize, f64)) {
        let l = &self.lay;
        let m = &self.model;
        let (h, mu, nc) = (self.h, m.pusher().mu_p, l.nc);
        let pd = m.pdot_index();
        for i in 0..l.n_steps {
            let (ja, jb) = (&self.ja[i], &self.jb[i]);
            // Dynamics.
            for j in 0..NX {
                f(l.dyn_row(i, j), l.xcol(i + 1, j), 1.0);
            }
            if i >= 1 {
                for j in 0..NX {
                    f(l.dyn_row(i, j), l.xcol(i, j), -(1.0 + h * ja[(j, j)]));
                }
                for &(r, c) in a_offdiag(m) {
                    f(l.dyn_row(i, r), l.xcol(i, c), -h * ja[(r, c)]);
                }
            }
            for c in 0..nc {
                for col in [m.fn_index(c), m.ft_index(c)] {
                    for r in 0..3 {
                        f(l.dyn_row(i, r), l.ucol(i, col), -h * jb[(r, col)]);
                    }
                }
            }
            f(l.dyn_row(i, 3), l.ucol(i, pd), -h * jb[(3, pd)]);

            // Mode rows and the mode-dependent inequalities.
            let mode = self.modes[i];
            let sliding = matches!(mode, Some(Mode::SlideLeft | Mode::SlideRight));
            let base = l.ineq_base(i);
            for c in 0..nc {
                let (cn, ct) = (l.ucol(i, m.fn_index(c)), l.ucol(i, m.ft_index(c)));
                let row = l.mode_row(i, c);
                let (vn, vt, vp, vs) = match mode {
                    Some(Mode::Stick) if c == 0 => (0.0, 0.0, 1.0, 0.0),
                    Some(Mode::SlideLeft) => (-mu, 1.0, 0.0, 0.0),
                    Some(Mode::SlideRight) => (mu, 1.0, 0.0, 0.0),
                    _ => (0.0, 0.0, 0.0, 1.0),
                };
                f(row, cn, vn);
                f(row, ct, vt);
                if c == 0 {
                    f(row, l.ucol(i, pd), vp);
                }
                f(row, l.scol(i, c), vs);

                f(base + c, cn, -1.0);
                let (wn, wt) = if sliding { (0.0, 0.0) } else { (-mu, 1.0) };
                f(base + nc + c, cn, wn);
                f(base + nc + c, ct, wt);
                f(base + 2 * nc + c, cn, wn);
                f(base + 2 * nc + c, ct, -wt);
            }
            let vsign = match mode {
                Some(Mode::SlideLeft) => -1.0,
                Some(Mode::SlideRight) => 1.0,
                _ => 0.0,
            };
            f(base + 3 * nc, l.ucol(i, pd), vsign);
            f(base + 3 * nc + 1, l.xcol(i + 1, 3), 1.0);
            f(base + 3 * nc + 2, l.xcol(i + 1, 3), -1.0);
        }
        let g = if self.rate_limit.is_some() { self.command_gain() } else { [[0.0; MAX_NU]; 2] };
        for (r, (k, sign)) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)].into_iter().enumerate() {
            for j in 0..l.nu {
                f(l.rate_row() + r, l.ucol(0, j), sign * g[k][j]);
            }
            f(l.rate_row() + r, l.rate_col(), -1.0);
        }
    }

    /// Writes `b` (length `m`).
    fn fill_b(&self, b: &mut [f64]) {
        let l = &self.lay;
        let m = &self.model;
        let (h, mu, nc) = (self.h, m.pusher().mu_p, l.nc);
        let pd = m.pdot_index();
        let pmax = m.p_max();
        b[..l.n_steps * NX].fill(0.0);
        // (I + h A_0) x̄_0
        let b0 = self.xbar0 + h * (self.ja[0] * self.xbar0);
        b[..NX].copy_from_slice(b0.as_slice());
        if self.disturbance.iter().any(|&v| v != 0.0) {
            // Offset-free model (`prepare_disturbance`).
            for (i, rhs) in self.dyn_rhs.iter().enumerate() {
                for j in 0..NX {
                    b[l.dyn_row(i, j)] += rhs[j];
                }
            }
        }
        for i in 0..l.n_steps {
            let us = &self.us[i];
            let mode = self.modes[i];
            let sliding = matches!(mode, Some(Mode::SlideLeft | Mode::SlideRight));
            let base = l.ineq_base(i);
            for c in 0..nc {
                let (fnc, ftc) = (us[m.fn_index(c)], us[m.ft_index(c)]);
                b[l.mode_row(i, c)] = match mode {
                    Some(Mode::Stick) if c == 0 => -us[pd],
                    Some(Mode::SlideLeft) => mu * fnc - ftc,
                    Some(Mode::SlideRight) => -(mu * fnc + ftc),
                    _ => 0.0,
                };
                b[base + c] = fnc;
                if sliding {
                    b[base + nc + c] = 1.0;
                    b[base + 2 * nc + c] = 1.0;
                } else {
                    b[base + nc + c] = mu * fnc - ftc;
                    b[base + 2 * nc + c] = mu * fnc + ftc;
                }
            }
            b[base + 3 * nc] = match mode {
                Some(Mode::SlideLeft) => us[pd],
                Some(Mode::SlideRight) => -us[pd],
                _ => 1.0,
            };
            let p_next = self.xs[i + 1][3];
            b[base + 3 * nc + 1] = pmax - p_next;
            b[base + 3 * nc + 2] = pmax + p_next;
        }
        let r0 = l.rate_row();
        match self.rate_limit {
            None => b[r0..r0 + RATE_ROWS].fill(1.0),
            Some((v_prev, dv)) => {
                let g = self.command_gain();
                for k in 0..2 {
                    let gu: f64 = (0..l.nu).map(|j| g[k][j] * self.us[0][j]).sum();
                    let off = gu - v_prev[k];
                    b[r0 + 2 * k] = dv - off;
                    b[r0 + 2 * k + 1] = dv + off;
                }
            }
        }
    }
}

fn pattern_holds(ja: &JacX, jb: &JacU, m: &Model) -> bool {
    let in_a = |r: usize, c: usize| r == c || a_offdiag(m).contains(&(r, c));
    let pd = m.pdot_index();
    let in_b = |r: usize, c: usize| if c == pd { r == 3 } else { r < 3 };
    (0..NX).all(|r| (0..NX).all(|c| in_a(r, c) || ja[(r, c)] == 0.0))
        && (0..NX).all(|r| (0..MAX_NU).all(|c| (c < m.nu() && in_b(r, c)) || jb[(r, c)] == 0.0))
}
