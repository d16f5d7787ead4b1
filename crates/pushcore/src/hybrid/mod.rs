//! The exact hybrid MPC ("MPC (MIQP)", model §6): the optimal contact-mode schedule by an
//! exact search over all `3^8` schedules, and the controller that applies it.
//!
//! [`search`] holds the branch and bound; [`HybridMpc`] runs it on the convex MPC of
//! [`crate::mpc`]: each node is one QP with the node's prefix fixed and the other segments
//! relaxed to the friction cone, on the same Clarabel workspace (only data updates).
//!
//! A relaxation is bounded by weak duality from its dual iterate ([`Mpc::dual_bound`]),
//! which also proves early stops. In a sequence of solves (closed loop) [`HybridMpc`] warm
//! starts the next search from what the last one left: the label shifted by the elapsed
//! time and the classifier's prediction as incumbents, and every node's dual vector, which
//! on the new data is still a proven bound ([`Oracle::prior`]) and prunes most nodes again
//! without a QP. None of it changes a label; [`HybridMpc::forget`] drops it all.

pub mod search;

pub use search::{
    enumerate, Ask, Oracle, Prior, QpValue, Search, SearchResult, SearchSettings, WarmStart, MAX_SEGMENTS,
};

use crate::classifier::Classifier;
use crate::clock::{Clock, Monotonic, Stamp};
use crate::error::{Error, InputError, SettingsError};
use crate::model::{Mode, Model, State};
use crate::mpc::{Mpc, MpcSettings, QpOutcome, Schedule, ScheduleSource, SolveStatus, StepResult, N_SEGMENTS};
use crate::trajectory::Track;

/// An exact solve: the label and how it was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridSolution {
    /// The optimal schedule (lexicographically smallest among ties); `None` if no schedule
    /// is feasible. Without a certificate (budget, node limit): the best schedule found.
    pub schedule: Option<Schedule>,
    /// The search's details (objective, certificate, gap, nodes).
    pub search: SearchResult,
    /// QPs solved a second time because a cutoff stop could not be proven.
    pub resolves: usize,
    /// Time the search took [s], on the clock it was handed.
    pub seconds: f64,
}

/// The exact search on a convex MPC.
#[derive(Debug)]
pub struct HybridMpc {
    mpc: Mpc,
    search: Search,
    classifier: Option<Box<Classifier>>,
    /// What one search leaves the next (boxed: the controller enum stays small).
    memory: Box<Memory>,
}

/// What a search keeps for the next one.
#[derive(Debug, Default)]
struct Memory {
    /// Time and label of the last solve with a schedule.
    previous: Option<(f64, Schedule)>,
    /// The best leaf of the last search (schedule, outcome) and its solution, so the step
    /// can apply the label without solving its QP again.
    leaf: Option<(Schedule, QpOutcome)>,
    leaf_z: Vec<f64>,
    /// Dual vectors of the last search's QPs (for prior bounds) and of the running one.
    duals: Duals,
    duals_next: Duals,
}

/// Dual vectors by schedule, in a pool of buffers reused from search to search.
#[derive(Debug, Default)]
struct Duals {
    /// Buffer index and QP value (without mode cost) per schedule.
    index: std::collections::HashMap<Schedule, (usize, f64)>,
    pool: Vec<Vec<f64>>,
    used: usize,
    /// The objective the search that filled this ended with.
    best: f64,
}

impl Duals {
    fn clear(&mut self) {
        self.index.clear();
        self.used = 0;
        self.best = f64::INFINITY;
    }

    fn insert(&mut self, s: Schedule, value: f64, y: &[f64]) {
        let k = match self.index.get(&s) {
            Some(&(k, _)) => k,
            None => {
                if self.used == self.pool.len() {
                    self.pool.push(Vec::with_capacity(y.len()));
                }
                self.used += 1;
                self.used - 1
            }
        };
        self.index.insert(s, (k, value));
        self.pool[k].clear();
        self.pool[k].extend_from_slice(y);
    }

    /// Copies the entries of `older` this one does not hold.
    fn keep_missing(&mut self, older: &Duals) {
        for (s, &(k, v)) in &older.index {
            if !self.index.contains_key(s) {
                self.insert(*s, v, &older.pool[k]);
            }
        }
    }

    fn get(&self, s: &Schedule) -> Option<(&[f64], f64)> {
        self.index.get(s).map(|&(k, v)| (self.pool[k].as_slice(), v))
    }
}

/// Tolerance of [`Mpc::satisfied_modes`] for inherited bounds: loose enough that a
/// relaxed optimum on a mode's boundary counts (interior-point solutions sit about the
/// solver tolerance inside), tight enough that the child's own QP would not raise the bound.
const SATISFIED_TOL: f64 = 1e-6;

/// A node whose relaxation was this much (relative) below the optimum at the previous step
/// is expanded without its QP (a work heuristic; see [`Prior::expand`]). Zero measured best
/// (closed loop, 600 states: 4.3 QPs a search at 0, 5.6 at 0.02): a node expanded by
/// mistake costs little, as its children have prior bounds of their own.
const EXPAND_MARGIN: f64 = 0.0;

/// How much (relative) of its old value a node's old dual may lose on the new data and the
/// node still be expanded without its QP. Measured: without this guard a search after an
/// unrelated state (a push, a jump in time) needed 39 QPs instead of 25 (point, random
/// states in sequence); with 0.25 it needs 26, and closed loop keeps its 1 QP median.
const PRIOR_DRIFT: f64 = 0.25;

fn to_qp_value(status: SolveStatus, qp_objective: f64) -> QpValue {
    match status {
        SolveStatus::Solved | SolveStatus::AlmostSolved if qp_objective.is_finite() => QpValue::Optimal(qp_objective),
        SolveStatus::Infeasible => QpValue::Infeasible,
        _ => QpValue::Failed,
    }
}

/// The search's oracle: one in-place QP on the convex MPC per node.
struct NodeQps<'a> {
    mpc: &'a mut Mpc,
    t: f64,
    x: State,
    dual_bound: bool,
    bound_tol: f64,
    resolves: usize,
    tie: (f64, f64),
    leaf: &'a mut Option<(Schedule, QpOutcome)>,
    leaf_z: &'a mut Vec<f64>,
    prior: &'a Duals,
    next: Option<&'a mut Duals>,
    /// The search's clock: whether a deadline has passed.
    clock: &'a dyn Clock,
}

impl NodeQps<'_> {
    fn solve_node(&mut self, sched: Schedule, ask: Ask) -> QpValue {
        let relaxed = sched.has_relaxed();
        let bound_tol = if relaxed && self.dual_bound { self.bound_tol } else { 0.0 };
        let deadline = ask.deadline.map(Stamp::instant);
        let Ok(o) = self.mpc.solve_qp_bounded(self.t, &self.x, &sched, ask.cutoff, deadline, bound_tol) else {
            return QpValue::Failed;
        };
        if o.status != SolveStatus::TimeLimit {
            if !relaxed && o.status.is_ok() && o.qp_objective.is_finite() {
                self.keep_leaf(sched, &o);
            }
            return self.value(relaxed, o.status, o.qp_objective);
        }
        if let Some(lb) = self.mpc.dual_bound() {
            if lb > ask.cutoff {
                return QpValue::Above(lb);
            }
            if bound_tol > 0.0 && ask.deadline.is_none_or(|d| self.clock.now() < d) {
                // Stopped at the bound accuracy (or on a cutoff it could not prove).
                return QpValue::Optimal(lb);
            }
        }
        if ask.deadline.is_some_and(|d| self.clock.now() >= d) {
            return QpValue::Failed;
        }
        // The solver stopped on its own dual cost but the proof fell short: solve it out.
        self.resolves += 1;
        match self.mpc.solve_qp_limited(self.t, &self.x, &sched, f64::INFINITY, deadline) {
            Ok(o) => {
                if !relaxed && o.status.is_ok() && o.qp_objective.is_finite() {
                    self.keep_leaf(sched, &o);
                }
                self.value(relaxed, o.status, o.qp_objective)
            }
            Err(_) => QpValue::Failed,
        }
    }

    /// Keeps the leaf the label will most likely be: the best value, the lexicographically
    /// smallest among ties (the search decides; this only saves a QP when it agrees).
    fn keep_leaf(&mut self, sched: Schedule, o: &QpOutcome) {
        let better = match self.leaf {
            None => true,
            Some((s0, o0)) => {
                let tol = self.tie.0 * o0.objective.abs() + self.tie.1;
                o.objective < o0.objective - tol || (o.objective <= o0.objective + tol && sched < *s0)
            }
        };
        if better {
            *self.leaf = Some((sched, *o));
            self.leaf_z.clear();
            self.leaf_z.extend_from_slice(self.mpc.last_solution());
        }
    }

    fn value(&self, relaxed: bool, status: SolveStatus, qp_objective: f64) -> QpValue {
        let v = to_qp_value(status, qp_objective);
        if relaxed && self.dual_bound && matches!(v, QpValue::Optimal(_)) {
            // A bound, not a value, is what a relaxation is for: use the proven one.
            if let Some(lb) = self.mpc.dual_bound() {
                return QpValue::Optimal(lb);
            }
        }
        v
    }
}

impl Oracle for NodeQps<'_> {
    fn qp(&mut self, partial: &[Option<Mode>], ask: Ask) -> QpValue {
        let mut modes = [None; N_SEGMENTS];
        modes.copy_from_slice(&partial[..N_SEGMENTS]);
        let sched = Schedule::new(modes);
        let value = self.solve_node(sched, ask);
        if let Some(next) = self.next.as_deref_mut() {
            // Every dual vector gives a bound; the value says whether the node was far below
            // the optimum (an `Above` is only known to exceed the cutoff).
            match value {
                QpValue::Optimal(v) => next.insert(sched, v, self.mpc.dual_solution()),
                QpValue::Above(_) => next.insert(sched, f64::INFINITY, self.mpc.dual_solution()),
                QpValue::Infeasible | QpValue::Failed => {}
            }
        }
        value
    }

    fn satisfied(&self, segment: usize) -> u8 {
        self.mpc.satisfied_modes(segment, SATISFIED_TOL)
    }

    fn prior(&mut self, partial: &[Option<Mode>]) -> Option<Prior> {
        let mut modes = [None; N_SEGMENTS];
        modes.copy_from_slice(&partial[..N_SEGMENTS]);
        let sched = Schedule::new(modes);
        let (y, value) = self.prior.get(&sched)?;
        let bound = self.mpc.dual_bound_for(self.t, &self.x, &sched, y)?;
        // Kept for the next step too unless this search solves the node again.
        if let Some(next) = self.next.as_deref_mut() {
            next.insert(sched, value, y);
        }
        let fixed = sched.mode_cost(&self.mpc.settings().mode_cost);
        // Expanded blind only where the old dual still proves most of the old value, i.e.
        // where the data has barely changed for this node (a push, a jump in time: solve).
        let expand = value + fixed < self.prior.best - EXPAND_MARGIN * self.prior.best.abs()
            && bound >= value - PRIOR_DRIFT * value.abs();
        Some(Prior { bound, expand })
    }
}

fn to_modes(s: &Schedule) -> Option<[Mode; N_SEGMENTS]> {
    let mut out = [Mode::Stick; N_SEGMENTS];
    for (o, m) in out.iter_mut().zip(s.modes()) {
        *o = (*m)?;
    }
    Some(out)
}

impl HybridMpc {
    /// Builds the MPC and the search.
    ///
    /// # Errors
    /// Invalid MPC or search settings.
    pub fn new(model: Model, track: Track, settings: MpcSettings, search: SearchSettings) -> Result<Self, Error> {
        search.validate()?;
        let mpc = Mpc::new(model, track, settings)?;
        let leaf_z = Vec::with_capacity(mpc.last_solution().len());
        Ok(Self {
            mpc,
            search: Search::new(search),
            classifier: None,
            memory: Box::new(Memory { leaf_z, ..Memory::default() }),
        })
    }

    /// The underlying convex MPC.
    pub fn mpc(&mut self) -> &mut Mpc {
        &mut self.mpc
    }

    /// The MPC settings (those of every QP of the search).
    pub fn settings(&self) -> &MpcSettings {
        self.mpc.settings()
    }

    /// The search settings.
    pub fn search_settings(&self) -> &SearchSettings {
        self.search.settings()
    }

    /// Replaces the search settings (e.g. a compute budget for closed loop).
    ///
    /// # Errors
    /// As [`SearchSettings::validate`].
    pub fn set_search_settings(&mut self, settings: SearchSettings) -> Result<(), SettingsError> {
        self.search.set_settings(settings)
    }

    /// Loads (or removes) a schedule classifier whose prediction is tried as a warm
    /// incumbent ([`WarmStart::classifier`]). It must be for this MPC's pusher and segments.
    ///
    /// # Errors
    /// A classifier for another pusher or other segment lengths.
    pub fn set_classifier(&mut self, classifier: Option<Classifier>) -> Result<(), SettingsError> {
        if let Some(c) = &classifier {
            let meta = c.mlp().meta();
            if meta.pusher != self.mpc.model().kind() || meta.segments[..] != self.mpc.settings().segments[..] {
                return Err(SettingsError::Other {
                    name: "hybrid.classifier",
                    reason: "was trained for another pusher or other segment lengths",
                });
            }
        }
        self.classifier = classifier.map(Box::new);
        Ok(())
    }

    /// Forgets the previous label, so the next solve's work (nodes) depends on `(t, x)` only.
    /// The label itself never depends on it; dataset generation calls this so that every
    /// column of a shard is a pure function of its samples.
    pub fn forget(&mut self) {
        self.memory.previous = None;
        self.memory.duals.clear();
    }

    /// The previous label shifted to time `t`: segment `k` of the new horizon takes the mode
    /// the previous schedule had at the time its first step now falls on (the last segment's
    /// mode past the old horizon). `None` if there is no previous label or `t` lies before it
    /// or beyond its horizon.
    pub fn shifted_previous(&self, t: f64) -> Option<Schedule> {
        self.shifted_previous_stamped(t).map(|(s, _)| s)
    }

    /// [`HybridMpc::shifted_previous`] with the time its first segment starts on the
    /// previous label's grid (its stamp plus the whole MPC steps shifted).
    fn shifted_previous_stamped(&self, t: f64) -> Option<(Schedule, f64)> {
        let (t0, prev) = self.memory.previous?;
        let s = self.mpc.settings();
        let dt = t - t0;
        let steps = (dt / s.step + 1e-9).floor();
        if !(steps >= 0.0 && steps < s.horizon as f64) {
            return None;
        }
        let shift = steps as usize;
        let mut seg_start = [0usize; N_SEGMENTS];
        let mut acc = 0;
        for (st, len) in seg_start.iter_mut().zip(&s.segments) {
            *st = acc;
            acc += len;
        }
        let seg_of = |step: usize| seg_start.iter().rposition(|&st| st <= step).unwrap_or(0);
        let mut out = [None; N_SEGMENTS];
        for (k, o) in out.iter_mut().enumerate() {
            let old = seg_start[k] + shift;
            *o = prev.segment(if old < s.horizon { seg_of(old) } else { N_SEGMENTS - 1 });
        }
        Some((Schedule::new(out), t0 + steps * s.step))
    }

    /// [`HybridMpc::solve_on`] on the machine's monotonic clock.
    ///
    /// # Errors
    /// As [`HybridMpc::solve_on`].
    #[deprecated(since = "0.3.0", note = "use `solve_on`, handing the search its clock")]
    pub fn solve(&mut self, t: f64, x: &State) -> Result<HybridSolution, InputError> {
        self.solve_on(t, x, &Monotonic)
    }

    /// Exact optimal schedule at `(t, x)`. Warm incumbents, as [`SearchSettings::warm`]
    /// says: the previous label shifted to `t`, the classifier's prediction, the family of
    /// modes. They change the work, never the label.
    ///
    /// `clock` is the only time the search reads: its budget ([`SearchSettings::budget`])
    /// and [`HybridSolution::seconds`] run on it ([`crate::clock`]). Without a budget it
    /// changes no label.
    ///
    /// # Errors
    /// NaN/inf state or time, a pusher off the face.
    pub fn solve_on(&mut self, t: f64, x: &State, clock: &dyn Clock) -> Result<HybridSolution, InputError> {
        let start = clock.now();
        // Validates once; the oracle below cannot fail on input any more.
        self.mpc.check_input(t, x)?;
        if self.mpc.model().frictionless() {
            return self.solve_frictionless(t, x, start, clock);
        }
        let warm_cfg = self.search.settings().warm;
        let mut warm_buf = [[Mode::Stick; N_SEGMENTS]; 8];
        let mut n_warm = 0;
        let mut add = |s: Option<Schedule>| {
            if let Some(m) = s.as_ref().and_then(to_modes) {
                if n_warm < warm_buf.len() && !warm_buf[..n_warm].contains(&m) {
                    warm_buf[n_warm] = m;
                    n_warm += 1;
                }
            }
            n_warm
        };
        // The previous label shifted first (at the control rate it is most often the label
        // again), then the classifier's guess, made from this state. Both are solved whatever
        // the budget (unless a prior bound rules the guess out), so a budgeted search applies
        // the learned controller's schedule or better, never a stale one. Measured before
        // with only the first warm start exempt (previous label first), point, 250 Hz,
        // budget 2.4 ms on 2 loaded cores: one QP per step, the first label kept, 127 mm off
        // the track; with the guess first, the guess was solved in vain on most steps.
        let shifted = if warm_cfg.previous { self.shifted_previous_stamped(t) } else { None };
        let mut exempt = add(shifted.map(|(s, _)| s));
        if warm_cfg.classifier {
            if let Some(c) = &self.classifier {
                exempt = add(Some(Schedule::from_modes(c.predict_on(self.mpc.model(), self.mpc.nominal(), t, x))));
            }
        }
        if warm_cfg.family {
            for s in self.mpc.settings().family.clone() {
                add(Some(s));
            }
        }
        let mut warm: [&[Mode]; 8] = [&[]; 8];
        for (w, b) in warm.iter_mut().zip(&warm_buf[..n_warm]) {
            *w = b;
        }
        let weights = self.mpc.settings().mode_cost;
        let dual_bound = self.search.settings().dual_bound;
        let bound_tol = self.search.settings().bound_tol;
        let tie = (self.search.settings().tie_rel, self.search.settings().tie_abs);
        let mem = &mut *self.memory;
        mem.leaf = None;
        let reuse = self.search.settings().prior;
        mem.duals_next.clear();
        let mut oracle = NodeQps {
            mpc: &mut self.mpc,
            t,
            x: *x,
            dual_bound,
            bound_tol,
            resolves: 0,
            tie,
            leaf: &mut mem.leaf,
            leaf_z: &mut mem.leaf_z,
            prior: &mem.duals,
            next: reuse.then_some(&mut mem.duals_next),
            clock,
        };
        let result = self.search.solve_on(&weights, &warm[..n_warm], exempt, &mut oracle, clock);
        let resolves = oracle.resolves;
        if reuse {
            mem.duals_next.best = result.objective;
            if !result.certified {
                // A search stopped early has not visited every node whose old dual it could
                // use: those duals go on (any dual vector is a valid bound on any data). Before,
                // one stopped search lost the duals of the tree it did not reach, so the next
                // one had no priors and stopped as well: measured at 250 Hz, line pusher,
                // 3.4 ms budget, 0 % certified after the first steps.
                mem.duals_next.keep_missing(&mem.duals);
            }
            std::mem::swap(&mut mem.duals, &mut mem.duals_next);
        }
        let schedule = result.feasible.then(|| {
            let mut m = [Mode::Stick; N_SEGMENTS];
            m.copy_from_slice(&result.schedule[..N_SEGMENTS]);
            Schedule::from_modes(m)
        });
        if let Some(s) = schedule {
            // A certified label is the optimum at `t`. An uncertified one that is the shifted
            // previous label keeps that label's time grid (its stamp advanced by the whole
            // MPC steps it was shifted), so it goes on shifting at the control rate instead
            // of being re-stamped at `t` and held for ever.
            let stamp = match shifted {
                Some((p, t_p)) if !result.certified && p == s => t_p,
                _ => t,
            };
            mem.previous = Some((stamp, s));
        }
        Ok(HybridSolution { schedule, search: result, resolves, seconds: clock.now().seconds_since(start) })
    }

    /// Frictionless contact has one mode (model §14): nothing to search. One QP of the relaxed
    /// schedule, certified, and [`Schedule::RELAXED`] is the schedule applied; the search
    /// result's label ("slide left" in every segment) only fills its place.
    fn solve_frictionless(
        &mut self,
        t: f64,
        x: &State,
        start: Stamp,
        clock: &dyn Clock,
    ) -> Result<HybridSolution, InputError> {
        self.memory.leaf = None;
        let o = self.mpc.solve_qp(t, x, &Schedule::RELAXED)?;
        let feasible = o.status.is_ok();
        let objective = if feasible { o.qp_objective } else { f64::INFINITY };
        let segments = self.mpc.settings().segments.len();
        let search = SearchResult {
            schedule: [Mode::SlideLeft; MAX_SEGMENTS],
            segments,
            objective,
            lower_bound: objective,
            certified: true,
            feasible,
            out_of_time: false,
            nodes: 1,
            warm_nodes: 0,
            inherited: 0,
            prior_pruned: 0,
            prior_expanded: 0,
            cut_off: 0,
            failures: usize::from(!feasible),
            runner_up: f64::INFINITY,
        };
        let schedule = feasible.then_some(Schedule::RELAXED);
        Ok(HybridSolution { schedule, search, resolves: 0, seconds: clock.now().seconds_since(start) })
    }

    /// Brute-force enumeration of all schedules (the reference for tests).
    ///
    /// # Errors
    /// As [`HybridMpc::solve_on`].
    pub fn enumerate(&mut self, t: f64, x: &State) -> Result<Option<(Schedule, f64, f64)>, InputError> {
        self.mpc.solve_qp(t, x, &Schedule::RELAXED)?;
        let weights = self.mpc.settings().mode_cost;
        let settings = *self.search.settings();
        let mpc = &mut self.mpc;
        let out = enumerate(&weights, &settings, |partial| {
            let mut modes = [None; N_SEGMENTS];
            modes.copy_from_slice(&partial[..N_SEGMENTS]);
            match mpc.solve_qp(t, x, &Schedule::new(modes)) {
                Ok(o) => to_qp_value(o.status, o.qp_objective),
                Err(_) => QpValue::Failed,
            }
        });
        Ok(out.map(|(label, j, r)| {
            let mut m = [Mode::Stick; N_SEGMENTS];
            m.copy_from_slice(&label);
            (Schedule::from_modes(m), j, r)
        }))
    }

    /// The plan of the "MPC (MIQP)" controller for one state, stateless: the exact label,
    /// then the convex MPC with it (which falls back to the family of modes and a safe stop
    /// like every controller). The search runs on `clock`, as in [`HybridMpc::solve_on`].
    ///
    /// # Errors
    /// As [`HybridMpc::solve_on`].
    ///
    /// With a budget ([`SearchSettings::budget`]) the search stops when it runs out and the
    /// best schedule found so far is applied; [`SearchResult::certified`] and
    /// [`SearchResult::gap`] say whether it is optimal and by how much it may not be.
    /// The label's QP is not solved again when the search's last solve of it is at hand,
    /// which it is after every search that solved a leaf: the label is a leaf the search
    /// solved, and it keeps the best one by the label's rule. So the whole budget goes to
    /// the search. (An earlier step held back 1.5 QPs of it for a solve after the search;
    /// measured: that solve was needed on 0 of 18 850 steps, MuJoCo line pusher,
    /// 250 Hz, 2 laps, and without the reserve the search certified 91.0 / 91.7 % of the
    /// steps against 59.6 / 74.1 % with it, alternating runs, MuJoCo line pusher.)
    pub fn plan_on(
        &mut self,
        t: f64,
        x: &State,
        clock: &dyn Clock,
    ) -> Result<(&StepResult, HybridSolution), InputError> {
        let sol = self.solve_on(t, x, clock)?;
        let sched = sol.schedule.unwrap_or(Schedule::STICK);
        let res = match self.memory.leaf {
            Some((s, o)) if s == sched => self.mpc.plan_solved(t, x, &sched, &o, &self.memory.leaf_z)?,
            _ => self.mpc.plan(t, x, ScheduleSource::Given(sched))?,
        };
        Ok((res, sol))
    }

    /// [`HybridMpc::plan_on`] on the machine's monotonic clock.
    ///
    /// # Errors
    /// As [`HybridMpc::solve_on`].
    #[deprecated(since = "0.3.0", note = "use `plan_on`, handing the search its clock")]
    pub fn plan(&mut self, t: f64, x: &State) -> Result<(&StepResult, HybridSolution), InputError> {
        self.plan_on(t, x, &Monotonic)
    }

    /// [`HybridMpc::plan_on`] under its old name (it never observed nor remembered: the
    /// stateful step is [`crate::controller::Controller::step`]).
    #[deprecated(since = "0.3.0", note = "use `plan_on`; the stateful step is `Controller::step`")]
    pub fn step(&mut self, t: f64, x: &State) -> Result<(&StepResult, HybridSolution), InputError> {
        self.plan_on(t, x, &Monotonic)
    }
}
