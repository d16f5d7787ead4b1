//! The exact hybrid MPC ("MPC (MIQP)", SPEC §6): the optimal contact-mode schedule by an
//! exact search over all `3^8` schedules, and the controller that applies it.
//!
//! [`search`] holds the branch and bound; [`HybridMpc`] runs it on the convex MPC of
//! [`crate::mpc`]: each node is one QP with the node's prefix fixed and the other segments
//! relaxed to the friction cone, on the same Clarabel workspace (only data updates).

pub mod search;

pub use search::{
    enumerate, Ask, Oracle, QpValue, Search, SearchResult, SearchSettings, WarmStart, MAX_SEGMENTS,
};

use crate::classifier::Classifier;
use crate::error::{Error, InputError, SettingsError};
use crate::model::{Mode, Model, State};
use crate::mpc::{Mpc, MpcSettings, Schedule, SolveStatus, StepResult, N_SEGMENTS};
use crate::trajectory::Track;
use std::time::Instant;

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
    /// Wall time of the search [s].
    pub seconds: f64,
}

/// The exact search on a convex MPC.
#[derive(Debug)]
pub struct HybridMpc {
    mpc: Mpc,
    search: Search,
    /// Time and label of the last solve with a schedule.
    previous: Option<(f64, Schedule)>,
    classifier: Option<Classifier>,
}

/// Tolerance of [`Mpc::satisfied_modes`] for inherited bounds: loose enough that a
/// relaxed optimum on a mode's boundary counts (interior-point solutions sit about the
/// solver tolerance inside), tight enough that the child's own QP would not raise the bound.
const SATISFIED_TOL: f64 = 1e-6;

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
}

impl NodeQps<'_> {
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
        let relaxed = sched.has_relaxed();
        let bound_tol = if relaxed && self.dual_bound { self.bound_tol } else { 0.0 };
        let Ok(o) = self.mpc.solve_qp_bounded(self.t, &self.x, &sched, ask.cutoff, ask.deadline, bound_tol) else {
            return QpValue::Failed;
        };
        if o.status != SolveStatus::TimeLimit {
            return self.value(relaxed, o.status, o.qp_objective);
        }
        if let Some(lb) = self.mpc.dual_bound() {
            if lb > ask.cutoff {
                return QpValue::Above(lb);
            }
            if bound_tol > 0.0 && !ask.deadline.is_some_and(|d| Instant::now() >= d) {
                // Stopped at the bound accuracy (or on a cutoff it could not prove).
                return QpValue::Optimal(lb);
            }
        }
        if ask.deadline.is_some_and(|d| Instant::now() >= d) {
            return QpValue::Failed;
        }
        // The solver stopped on its own dual cost but the proof fell short: solve it out.
        self.resolves += 1;
        match self.mpc.solve_qp_limited(self.t, &self.x, &sched, f64::INFINITY, ask.deadline) {
            Ok(o) => self.value(relaxed, o.status, o.qp_objective),
            Err(_) => QpValue::Failed,
        }
    }

    fn satisfied(&self, segment: usize) -> u8 {
        self.mpc.satisfied_modes(segment, SATISFIED_TOL)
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
        Ok(Self { mpc: Mpc::new(model, track, settings)?, search: Search::new(search), previous: None, classifier: None })
    }

    /// The underlying convex MPC.
    pub fn mpc(&mut self) -> &mut Mpc {
        &mut self.mpc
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
        self.classifier = classifier;
        Ok(())
    }

    /// Forgets the previous label, so the next solve's work (nodes) depends on `(t, x)` only.
    /// The label itself never depends on it; dataset generation calls this so that every
    /// column of a shard is a pure function of its samples.
    pub fn forget(&mut self) {
        self.previous = None;
    }

    /// The previous label shifted to time `t`: segment `k` of the new horizon takes the mode
    /// the previous schedule had at the time its first step now falls on (the last segment's
    /// mode past the old horizon). `None` if there is no previous label or `t` lies before it
    /// or beyond its horizon.
    pub fn shifted_previous(&self, t: f64) -> Option<Schedule> {
        let (t0, prev) = self.previous?;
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
        Some(Schedule::new(out))
    }

    /// Exact optimal schedule at `(t, x)`. Warm incumbents, as [`SearchSettings::warm`]
    /// says: the previous label shifted to `t`, the classifier's prediction, the family of
    /// modes. They change the work, never the label.
    ///
    /// # Errors
    /// NaN/inf state or time, a pusher off the face.
    pub fn solve(&mut self, t: f64, x: &State) -> Result<HybridSolution, InputError> {
        let start = Instant::now();
        // Validates once; the oracle below cannot fail on input any more.
        self.mpc.check_input(t, x)?;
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
        };
        if warm_cfg.previous {
            add(self.shifted_previous(t));
        }
        if warm_cfg.classifier {
            if let Some(c) = &self.classifier {
                add(Some(Schedule::from_modes(c.predict(self.mpc.model(), self.mpc.track(), t, x))));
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
        let mut oracle = NodeQps { mpc: &mut self.mpc, t, x: *x, dual_bound, bound_tol, resolves: 0 };
        let result = self.search.solve(&weights, &warm[..n_warm], &mut oracle);
        let resolves = oracle.resolves;
        let schedule = result.feasible.then(|| {
            let mut m = [Mode::Stick; N_SEGMENTS];
            m.copy_from_slice(&result.schedule[..N_SEGMENTS]);
            Schedule::from_modes(m)
        });
        if let Some(s) = schedule {
            self.previous = Some((t, s));
        }
        Ok(HybridSolution { schedule, search: result, resolves, seconds: start.elapsed().as_secs_f64() })
    }

    /// Brute-force enumeration of all schedules (the reference for tests).
    ///
    /// # Errors
    /// As [`HybridMpc::solve`].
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

    /// The "MPC (MIQP)" controller: the exact label, then the convex MPC with it (which
    /// falls back to the family of modes and a safe stop like every controller).
    ///
    /// # Errors
    /// As [`HybridMpc::solve`].
    pub fn step(&mut self, t: f64, x: &State) -> Result<(&StepResult, HybridSolution), InputError> {
        let sol = self.solve(t, x)?;
        let sched = sol.schedule.unwrap_or(Schedule::STICK);
        let res = self.mpc.step(t, x, &sched)?;
        Ok((res, sol))
    }
}
