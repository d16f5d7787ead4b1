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
//! **Command rate rows.** A robot cannot change the pusher's velocity at once (SPEC §12's
//! acceleration limit). When the caller sets a limit ([`Session::set_command_limit`]: the
//! previous command `v_prev` and the largest change `Δ` per control period), four rows
//! bound the first command `v_0 = G(x_0) u_0` (the pusher velocity of SPEC §2 at the measured
//! state, exactly linear in `u_0`):
//! `±(G_k ū_0 + G_k u*_0 - v_prev,k) - s <= Δ` for the world axes `k = x, y`, with one
//! slack `s` weighted by [`RATE_SLACK_WEIGHT`] in `P` (soft, so no schedule becomes
//! infeasible because of it; its cost is part of the reported objective, so a schedule
//! whose first mode the robot cannot reach in one period ranks worse). Without a
//! limit the rows are `-s <= 1` and `s = 0`: the problem of SPEC §5 exactly.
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
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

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
    /// QP optimum (the cost of SPEC §5, not halved); `+∞` unless `status.is_ok()`.
    pub qp_objective: f64,
    /// `qp_objective` plus the schedule's mode cost (SPEC §6); `+∞` unless `status.is_ok()`.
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
    fn prepare(&mut self, track: &Track, t: f64, x: &State) {
        for i in 0..=self.lay.n_steps {
            let (xs, us) = nominal(&self.model, track, t + i as f64 * self.h);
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

    /// The offset-free model's part of the problem (module docs). With `target`, moves the
    /// nominal of every step to the steady-state target of the disturbed model: the heading
    /// offset `δθ` and force offsets `δf` of least weighted norm `Q_θ δθ² + δfᵀ R δf` with
    /// `J_θ δθ + B_f δf + D(θ*) d = 0` on the slider's three rows (zero position error),
    /// from the step's Jacobians; `|δθ|` is scaled back to `target_max_angle`, and a singular
    /// step keeps its nominal. Then the right-hand side of every step's dynamics rows:
    /// `h (J_θ δθ_i + B δf_i + D(θ*_i) d) + δθ_i - δθ_{i+1}` (what the target leaves of
    /// `h D d`; the deviations are from the moved nominal).
    fn prepare_disturbance(&mut self) {
        let m = self.model;
        let n = self.lay.n_steps;
        if self.target {
            for i in 0..n {
                self.target_step(i);
            }
            // The last state has no Jacobian of its own: it keeps the previous step's target.
            self.target_theta[n] = self.target_theta[n - 1];
            self.target_df[n] = self.target_df[n - 1];
            for i in 0..=n {
                self.xs[i][2] += self.target_theta[i];
                for j in 0..MAX_NU {
                    self.us[i][j] += self.target_df[i][j];
                }
            }
        }
        for i in 0..n {
            let th = self.target_theta[i];
            let dw = super::observer::to_world(self.xs[i][2] - th, &self.disturbance);
            let (ja, jb) = (&self.ja[i], &self.jb[i]);
            for j in 0..NX {
                self.dyn_rhs[i][j] = self.h * dw[j];
                if self.target {
                    let mut lin = ja[(j, 2)] * th;
                    for q in forces(&m) {
                        lin += jb[(j, q)] * self.target_df[i][q];
                    }
                    self.dyn_rhs[i][j] += self.h * lin;
                }
            }
            if self.target {
                self.dyn_rhs[i][2] += th - self.target_theta[i + 1];
            }
        }
    }

    /// The steady-state target of step `i` (`prepare_disturbance`) into `target_theta[i]`,
    /// `target_df[i]`; zero where the step's system is singular.
    fn target_step(&mut self, i: usize) {
        let m = self.model;
        let (ja, jb) = (&self.ja[i], &self.jb[i]);
        let dw = super::observer::to_world(self.xs[i][2], &self.disturbance);
        // Columns of M (3 x (1 + 2 contacts)): δθ, then f_n, f_t of each contact.
        let col = |j: usize| nalgebra::Vector3::new(jb[(0, j)], jb[(1, j)], jb[(2, j)]);
        let theta = nalgebra::Vector3::new(ja[(0, 2)], ja[(1, 2)], ja[(2, 2)]);
        // M W⁻¹ Mᵀ y = -D d, then (δθ, δf) = W⁻¹ Mᵀ y.
        let mut g = theta * theta.transpose() / self.target_w[0];
        for j in forces(&m) {
            g += col(j) * col(j).transpose() / self.target_w[1 + j];
        }
        let Some(y) = g.try_inverse().map(|gi| gi * nalgebra::Vector3::new(-dw[0], -dw[1], -dw[2])) else {
            return;
        };
        let mut sol = [0.0; 1 + MAX_NU];
        sol[0] = theta.dot(&y) / self.target_w[0];
        for j in forces(&m) {
            sol[1 + j] = col(j).dot(&y) / self.target_w[1 + j];
        }
        if sol.iter().any(|v| !v.is_finite()) {
            return;
        }
        let scale = if sol[0].abs() > self.target_max_angle { self.target_max_angle / sol[0].abs() } else { 1.0 };
        self.target_theta[i] = scale * sol[0];
        for j in 0..MAX_NU {
            self.target_df[i][j] = scale * sol[1 + j];
        }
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

/// The Clarabel session: one solver object built at construction and updated in place.
pub(crate) struct Session {
    pub asm: Assembly,
    a_colptr: Vec<usize>,
    a_rowval: Vec<usize>,
    /// `A` values in CSC order.
    a_nz: Vec<f64>,
    /// CSC position of the `k`-th emitted entry.
    perm: Vec<usize>,
    b: Vec<f64>,
    p: CscMatrix<f64>,
    cones: [SupportedConeT<f64>; 2],
    /// `½ diag(P)` per variable (the weights of the cost).
    weights: Vec<f64>,
    mode_cost: [f64; 8],
    solver: DefaultSolver<f64>,
    clarabel: DefaultSettings<f64>,
    time_limit_ns: Option<u64>,
    deadline: Arc<AtomicU64>,
    /// Bits of the cutoff of the running solve (`+∞` = none), read by the termination
    /// callback.
    cutoff: Arc<AtomicU64>,
    /// Bits of the accuracy at which the running solve may stop with a usable dual bound
    /// (`0` = solve to the full tolerances), read by the termination callback.
    bound_tol: Arc<AtomicU64>,
    epoch: Instant,
    scratch_a: Vec<f64>,
    scratch_b: Vec<f64>,
}

fn clarabel_settings(s: &MpcSettings) -> Result<DefaultSettings<f64>, Error> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .equilibrate_enable(true)
        .direct_solve_method("qdldl".to_string())
        .max_iter(s.max_iter)
        .tol_gap_abs(s.tol_gap_abs)
        .tol_gap_rel(s.tol_gap_rel)
        .tol_feas(s.tol_feas)
        .tol_infeas_abs(s.tol_infeas_abs)
        .tol_infeas_rel(s.tol_infeas_rel)
        // Clarabel's own time limit counts setup and earlier post-processing, which grow
        // over a long-lived session; the limit is enforced by a termination callback.
        .time_limit(f64::INFINITY)
        .iterative_refinement_enable(s.iterative_refinement)
        .build()
        .map_err(|e| Error::Solver(e.to_string()))
}

/// The force inputs (`f_n`, `f_t` of each contact, in that order): the steady-state
/// target's unknowns besides `δθ`.
fn forces(m: &Model) -> impl Iterator<Item = usize> + '_ {
    (0..m.n_contacts()).flat_map(|c| [m.fn_index(c), m.ft_index(c)])
}

/// Weights of the steady-state target's minimum-norm solution: `Q_θ` (at least 1e-6), then
/// `R` per input (SPEC §5's weights, so the target trades heading against force as the MPC
/// does).
fn target_weights(s: &MpcSettings) -> [f64; 1 + MAX_NU] {
    let mut w = [1.0; 1 + MAX_NU];
    w[0] = s.q[2].max(1e-6);
    for (j, &r) in s.r.iter().enumerate().take(MAX_NU) {
        w[1 + j] = r.max(1e-9);
    }
    w
}

fn weights(lay: &Layout, s: &MpcSettings) -> Vec<f64> {
    let mut w = vec![1.0; lay.n];
    for i in 1..=lay.n_steps {
        for j in 0..NX {
            let term = if i == lay.n_steps { s.q_terminal[j] } else { 0.0 };
            w[lay.xcol(i, j)] = s.q[j] + term;
        }
    }
    for i in 0..lay.n_steps {
        for j in 0..lay.nu {
            w[lay.ucol(i, j)] = s.r[j];
        }
    }
    w[lay.rate_col()] = RATE_SLACK_WEIGHT;
    w
}

impl Session {
    /// Builds the pattern and the solver, equilibrated on the all-sticking problem at
    /// `t = 0` with zero error (every row then has its typical magnitude).
    pub fn new(model: Model, track: &Track, s: &MpcSettings) -> Result<Self, Error> {
        let mut asm = Assembly::new(model, s);
        let lay = asm.lay;
        let (x_nom, u_nom) = nominal(&model, track, 0.0);
        asm.prepare(track, 0.0, &x_nom);
        asm.set_schedule(&Schedule::STICK);
        // Equilibrate with the command-rate rows in their typical, active form.
        let v_nom = model.pusher_velocity(&x_nom, &u_nom);
        asm.rate_limit = Some(([v_nom[0], v_nom[1]], 0.008));

        let mut trip: Vec<(usize, usize)> = Vec::new();
        asm.emit_a(|r, c, _| trip.push((c, r)));
        let mut order: Vec<usize> = (0..trip.len()).collect();
        order.sort_by_key(|&k| trip[k]);
        let mut perm = vec![0; trip.len()];
        let mut a_colptr = vec![0usize; lay.n + 1];
        let mut a_rowval = Vec::with_capacity(trip.len());
        for (pos, &k) in order.iter().enumerate() {
            perm[k] = pos;
            let (c, r) = trip[k];
            assert!(r < lay.m() && c < lay.n, "entry outside the matrix");
            a_colptr[c + 1] += 1;
            a_rowval.push(r);
        }
        assert!(order.windows(2).all(|w| trip[w[0]] != trip[w[1]]), "duplicate structural entry in A");
        for c in 0..lay.n {
            a_colptr[c + 1] += a_colptr[c];
        }

        let w = weights(&lay, s);
        let p = CscMatrix::new(
            lay.n,
            lay.n,
            (0..=lay.n).collect(),
            (0..lay.n).collect(),
            w.iter().map(|v| 2.0 * v).collect(),
        );
        let cones = [SupportedConeT::ZeroConeT(lay.n_eq), SupportedConeT::NonnegativeConeT(lay.n_in)];
        let nnz = trip.len();
        let mut out_a = vec![0.0; nnz];
        {
            let mut k = 0;
            asm.emit_a(|_, _, v| {
                out_a[perm[k]] = v;
                k += 1;
            });
        }
        let mut b = vec![0.0; lay.m()];
        asm.fill_b(&mut b);
        asm.rate_limit = None;
        let clarabel = clarabel_settings(s)?;
        let a = CscMatrix::new(lay.m(), lay.n, a_colptr.clone(), a_rowval.clone(), out_a.clone());
        let mut solver = DefaultSolver::new(&p, &vec![0.0; lay.n], &a, &b, &cones, clarabel.clone())
            .map_err(|e| Error::Solver(e.to_string()))?;
        if !solver.is_data_update_allowed() {
            return Err(Error::Solver("clarabel modified the problem structure; data updates unavailable".into()));
        }
        let deadline = Arc::new(AtomicU64::new(u64::MAX));
        let cutoff = Arc::new(AtomicU64::new(f64::INFINITY.to_bits()));
        let bound_tol = Arc::new(AtomicU64::new(0f64.to_bits()));
        let epoch = Instant::now();
        {
            let deadline = Arc::clone(&deadline);
            let cutoff = Arc::clone(&cutoff);
            let bound_tol = Arc::clone(&bound_tol);
            solver.set_termination_callback(move |info| {
                let bt = f64::from_bits(bound_tol.load(Ordering::Relaxed));
                if bt > 0.0 && info.res_dual < bt && info.gap_rel < bt && info.res_primal < bt {
                    return true;
                }
                // Clarabel's dual cost is only a bound once the dual residual is negligible;
                // the caller proves it with `dual_bound` before using it.
                let c = f64::from_bits(cutoff.load(Ordering::Relaxed));
                if c.is_finite()
                    && info.res_dual < CUTOFF_RES_DUAL
                    && info.cost_dual > c + CUTOFF_SLACK * (1.0 + c.abs())
                {
                    return true;
                }
                let d = deadline.load(Ordering::Relaxed);
                d != u64::MAX && epoch.elapsed().as_nanos() as u64 > d
            });
        }
        Ok(Self {
            asm,
            a_colptr,
            a_rowval,
            a_nz: out_a,
            perm,
            b,
            p,
            cones,
            weights: w,
            mode_cost: s.mode_cost,
            solver,
            clarabel,
            time_limit_ns: s.time_limit.map(|t| (t * 1e9) as u64),
            deadline,
            cutoff,
            bound_tol,
            epoch,
            scratch_a: vec![0.0; nnz],
            scratch_b: vec![0.0; lay.m()],
        })
    }

    /// Applies changed (non-structural) settings: weights, step, tolerances, limits.
    pub fn update_settings(&mut self, s: &MpcSettings) -> Result<(), Error> {
        let clarabel = clarabel_settings(s)?;
        self.solver.update_settings(clarabel.clone()).map_err(|e| Error::Solver(e.to_string()))?;
        self.clarabel = clarabel;
        self.weights = weights(&self.asm.lay, s);
        for (pv, w) in self.p.nzval.iter_mut().zip(&self.weights) {
            *pv = 2.0 * w;
        }
        self.solver.update_P(&self.p.nzval).map_err(|e| Error::Solver(e.to_string()))?;
        self.mode_cost = s.mode_cost;
        self.asm.h = s.step;
        self.asm.target = s.offset_free.target;
        self.asm.target_max_angle = s.offset_free.target_max_angle;
        self.asm.target_w = target_weights(s);
        self.time_limit_ns = s.time_limit.map(|t| (t * 1e9) as u64);
        Ok(())
    }

    /// Sets (or clears) the command-rate limit of the next solves: the previous command
    /// `(v_x, v_y)` and the largest change `dv` [m/s] (module docs).
    pub fn set_command_limit(&mut self, limit: Option<([f64; 2], f64)>) {
        self.asm.rate_limit = limit;
    }

    /// The command-rate limit in force.
    pub fn command_limit(&self) -> Option<([f64; 2], f64)> {
        self.asm.rate_limit
    }

    /// Sets the disturbance the solves after the next [`Session::prepare`] plan with (it
    /// moves the nominal, so it takes effect there).
    pub fn set_disturbance(&mut self, d: [f64; NX]) {
        self.asm.disturbance = d;
    }

    /// Evaluates the nominal along the horizon and `x̄_0`.
    pub fn prepare(&mut self, track: &Track, t: f64, x: &State) {
        self.asm.prepare(track, t, x);
    }

    fn write_data(&mut self, schedule: &Schedule) {
        self.asm.set_schedule(schedule);
        let (a_nz, perm) = (&mut self.a_nz, &self.perm);
        let mut k = 0;
        self.asm.emit_a(|_, _, v| {
            a_nz[perm[k]] = v;
            k += 1;
        });
        self.asm.fill_b(&mut self.b);
    }

    /// Solves the prepared problem for `schedule` with the in-place update path.
    pub fn solve(&mut self, schedule: &Schedule) -> QpOutcome {
        self.solve_limited(schedule, f64::INFINITY, None)
    }

    /// As [`Session::solve`], but the solver may stop (status [`SolveStatus::TimeLimit`])
    /// once its dual cost exceeds `cutoff` with a negligible dual residual, or at
    /// `deadline`. After a stop, [`Session::dual_bound`] proves (or not) the cutoff.
    pub fn solve_limited(&mut self, schedule: &Schedule, cutoff: f64, deadline: Option<Instant>) -> QpOutcome {
        self.solve_bounded(schedule, cutoff, deadline, 0.0)
    }

    /// As [`Session::solve_limited`]; with `bound_tol > 0` the solver also stops (status
    /// [`SolveStatus::TimeLimit`]) once its relative gap and residuals are below
    /// `bound_tol`, for a bound by [`Session::dual_bound`] at that accuracy.
    pub fn solve_bounded(
        &mut self,
        schedule: &Schedule,
        cutoff: f64,
        deadline: Option<Instant>,
        bound_tol: f64,
    ) -> QpOutcome {
        self.bound_tol.store(if bound_tol > 0.0 { bound_tol } else { 0.0 }.to_bits(), Ordering::Relaxed);
        self.write_data(schedule);
        if self.solver.update_A(&self.a_nz).is_err() || self.solver.update_b(&self.b).is_err() {
            return failed(SolveStatus::NumericalError, 0);
        }
        let now = self.epoch.elapsed().as_nanos() as u64;
        let mut d = match self.time_limit_ns {
            Some(lim) => now.saturating_add(lim),
            None => u64::MAX,
        };
        if let Some(dl) = deadline {
            d = d.min(dl.saturating_duration_since(self.epoch).as_nanos() as u64);
        }
        self.deadline.store(d, Ordering::Relaxed);
        self.cutoff.store(if cutoff.is_nan() { f64::INFINITY } else { cutoff }.to_bits(), Ordering::Relaxed);
        self.solver.solve();
        let status = SolveStatus::from_clarabel(self.solver.solution.status);
        let iters = self.solver.solution.iterations;
        self.outcome(status, iters, schedule)
    }

    /// Solves the prepared problem for `schedule` with a freshly constructed solver (the
    /// reference path: same data, new equilibration). The session's solution is untouched.
    pub fn solve_fresh(&mut self, schedule: &Schedule) -> (QpOutcome, Vec<f64>) {
        self.write_data(schedule);
        let a = CscMatrix::new(
            self.asm.lay.m(),
            self.asm.lay.n,
            self.a_colptr.clone(),
            self.a_rowval.clone(),
            self.a_nz.clone(),
        );
        let q = vec![0.0; self.asm.lay.n];
        let Ok(mut solver) = DefaultSolver::new(&self.p, &q, &a, &self.b, &self.cones, self.clarabel.clone()) else {
            return (failed(SolveStatus::NumericalError, 0), vec![]);
        };
        solver.solve();
        let status = SolveStatus::from_clarabel(solver.solution.status);
        let z = std::mem::take(&mut solver.solution.x);
        let out = self.outcome_from(status, solver.solution.iterations, schedule, &z);
        (out, z)
    }

    fn outcome(&self, status: SolveStatus, iters: u32, schedule: &Schedule) -> QpOutcome {
        self.outcome_from(status, iters, schedule, &self.solver.solution.x)
    }

    fn outcome_from(&self, status: SolveStatus, iters: u32, schedule: &Schedule, z: &[f64]) -> QpOutcome {
        if !status.is_ok() {
            return failed(status, iters);
        }
        let lay = &self.asm.lay;
        let n_cost = lay.n_steps * (NX + lay.nu);
        // The command-rate slack is part of the optimum (zero when no limit is set).
        let slack = z[lay.rate_col()];
        let qp: f64 = z[..n_cost].iter().zip(&self.weights).map(|(v, w)| w * v * v).sum::<f64>()
            + RATE_SLACK_WEIGHT * slack * slack;
        let mut u0 = self.asm.us[0];
        for j in 0..lay.nu {
            u0[j] += z[lay.ucol(0, j)];
        }
        if !qp.is_finite() || u0.iter().any(|v| !v.is_finite()) {
            return failed(SolveStatus::NumericalError, iters);
        }
        QpOutcome {
            status,
            qp_objective: qp,
            objective: qp + schedule.mode_cost(&self.mode_cost),
            u0,
            iterations: iters,
        }
    }

    /// The primal solution of the last in-place solve.
    pub fn solution(&self) -> &[f64] {
        &self.solver.solution.x
    }

    /// A lower bound on the optimum of the last in-place QP (without mode cost) from its
    /// dual iterate `y`, whatever the solver's status, by weak duality: for `y` in the dual
    /// cone (`y_eq` free, `y_in >= 0`, negative entries clipped) and any box `D` containing
    /// the feasible set,
    ///
    /// ```text
    /// QP* >= g(y) = -bᵀy + Σ_j min_{z_j ∈ D_j} ( w_j z_j² + (Aᵀy)_j z_j ).
    /// ```
    ///
    /// `D_j = R` where `w_j > 0` (the minimum is `-(Aᵀy)_j² / 4 w_j`); a zero-weight `p`
    /// error uses its face bounds `|x̄_{i,p} + p*_i| <= p_max`. `None` if a zero-weight
    /// variable has no such box and a nonzero reduced cost (no finite bound), or if the
    /// iterate is not finite.
    pub fn dual_bound(&self) -> Option<f64> {
        self.lagrangian_bound(&self.a_nz, &self.b, &self.solver.solution.z)
    }

    /// The bound of [`Session::dual_bound`] for `schedule` on the prepared data, from any
    /// dual vector `y` (e.g. one stored from an earlier solve at another state: weak duality
    /// holds for every `y` in the dual cone). No QP is solved; the solver is untouched.
    pub fn dual_bound_for(&mut self, schedule: &Schedule, y: &[f64]) -> Option<f64> {
        if y.len() != self.b.len() {
            return None;
        }
        self.asm.set_schedule(schedule);
        let mut a = std::mem::take(&mut self.scratch_a);
        let mut b = std::mem::take(&mut self.scratch_b);
        a.resize(self.a_nz.len(), 0.0);
        b.resize(self.b.len(), 0.0);
        {
            let perm = &self.perm;
            let mut k = 0;
            self.asm.emit_a(|_, _, v| {
                a[perm[k]] = v;
                k += 1;
            });
        }
        self.asm.fill_b(&mut b);
        let out = self.lagrangian_bound(&a, &b, y);
        self.scratch_a = a;
        self.scratch_b = b;
        out
    }

    /// The dual iterate of the last in-place solve.
    pub fn dual_solution(&self) -> &[f64] {
        &self.solver.solution.z
    }

    fn lagrangian_bound(&self, a_nz: &[f64], b: &[f64], y: &[f64]) -> Option<f64> {
        let lay = &self.asm.lay;
        let yv = |r: usize| if r >= lay.n_eq { y[r].max(0.0) } else { y[r] };
        let mut g = 0.0;
        for (r, bv) in b.iter().enumerate() {
            g -= bv * yv(r);
        }
        let pmax = self.asm.model.p_max();
        for j in 0..lay.n {
            let mut c = 0.0;
            for k in self.a_colptr[j]..self.a_colptr[j + 1] {
                c += a_nz[k] * yv(self.a_rowval[k]);
            }
            let w = self.weights[j];
            if w > 0.0 {
                g -= c * c / (4.0 * w);
            } else if c != 0.0 {
                // Zero weight: only the p errors have a box (p_max around the nominal).
                if j >= lay.n_steps * NX || j % NX != 3 {
                    return None;
                }
                let p_star = self.asm.xs[j / NX + 1][3];
                g += (c * (-pmax - p_star)).min(c * (pmax - p_star));
            }
        }
        g.is_finite().then_some(g)
    }

    /// Which modes the last in-place solution satisfies on every step of `segment`, as a
    /// bit mask `1 << mode`: stick `|ṗ| <= tol`, slide left `f_tc - μ f_nc = 0` on every
    /// contact and `ṗ >= 0`, slide right `f_tc + μ f_nc = 0` and `ṗ <= 0` (each equality to
    /// `tol (1 + |f_nc|)`). A hint for the search only (see `hybrid::search`).
    pub fn satisfied_modes(&self, segment: usize, tol: f64) -> u8 {
        let lay = &self.asm.lay;
        let m = &self.asm.model;
        let mu = m.pusher().mu_p;
        let pd = m.pdot_index();
        let z = &self.solver.solution.x;
        let mut mask = 0b111u8;
        for (i, _) in self.asm.seg_of_step.iter().enumerate().filter(|(_, &k)| k == segment) {
            let u = |j: usize| self.asm.us[i][j] + z[lay.ucol(i, j)];
            let pdot = u(pd);
            if pdot.abs() > tol {
                mask &= !1;
            }
            if pdot < -tol {
                mask &= !2;
            }
            if pdot > tol {
                mask &= !4;
            }
            for c in 0..lay.nc {
                let (fnc, ftc) = (u(m.fn_index(c)), u(m.ft_index(c)));
                let lim = tol * (1.0 + fnc.abs());
                if (ftc - mu * fnc).abs() > lim {
                    mask &= !2;
                }
                if (ftc + mu * fnc).abs() > lim {
                    mask &= !4;
                }
            }
            if mask == 0 {
                break;
            }
        }
        mask
    }
}

fn failed(status: SolveStatus, iterations: u32) -> QpOutcome {
    QpOutcome { status, qp_objective: f64::INFINITY, objective: f64::INFINITY, u0: [0.0; MAX_NU], iterations }
}
