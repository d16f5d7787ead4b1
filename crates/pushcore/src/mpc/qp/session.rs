//! The Clarabel session: one solver built at construction and updated in place; solves with
//! a cutoff, a deadline or a bound tolerance, and the dual bounds the exact search prunes with.

use super::*;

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
        asm.prepare(Nominal::plain(track), 0.0, &x_nom);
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
    pub fn prepare(&mut self, nom: Nominal<'_>, t: f64, x: &State) {
        self.asm.prepare(nom, t, x);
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
