//! The exact hybrid MPC ("MPC (MIQP)", SPEC §6): the optimal contact-mode schedule by an
//! exact search over all `3^8` schedules, and the controller that applies it.
//!
//! [`search`] holds the branch and bound; [`HybridMpc`] runs it on the convex MPC of
//! [`crate::mpc`]: each node is one QP with the node's prefix fixed and the other segments
//! relaxed to the friction cone, on the same Clarabel workspace (only data updates).

pub mod search;

pub use search::{enumerate, QpValue, Search, SearchResult, SearchSettings, MAX_SEGMENTS};

use crate::error::{Error, InputError};
use crate::model::{Mode, Model, State};
use crate::mpc::{Mpc, MpcSettings, Schedule, SolveStatus, StepResult, N_SEGMENTS};
use crate::trajectory::Track;
use std::time::Instant;

/// An exact solve: the label and how it was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridSolution {
    /// The optimal schedule (lexicographically smallest among ties); `None` if no schedule
    /// is feasible.
    pub schedule: Option<Schedule>,
    /// The search's details (objective, certificate, nodes).
    pub search: SearchResult,
    /// Wall time of the search [s].
    pub seconds: f64,
}

/// The exact search on a convex MPC.
#[derive(Debug)]
pub struct HybridMpc {
    mpc: Mpc,
    search: Search,
    previous: Option<Schedule>,
}

fn to_qp_value(status: SolveStatus, qp_objective: f64) -> QpValue {
    match status {
        SolveStatus::Solved | SolveStatus::AlmostSolved if qp_objective.is_finite() => QpValue::Optimal(qp_objective),
        SolveStatus::Infeasible => QpValue::Infeasible,
        _ => QpValue::Failed,
    }
}

impl HybridMpc {
    /// Builds the MPC and the search.
    pub fn new(model: Model, track: Track, settings: MpcSettings, search: SearchSettings) -> Result<Self, Error> {
        Ok(Self { mpc: Mpc::new(model, track, settings)?, search: Search::new(search), previous: None })
    }

    /// The underlying convex MPC.
    pub fn mpc(&mut self) -> &mut Mpc {
        &mut self.mpc
    }

    /// Forgets the previous label, so the next solve's work (nodes) depends on `(t, x)` only.
    /// The label itself never depends on it; dataset generation calls this so that every
    /// column of a shard is a pure function of its samples.
    pub fn forget(&mut self) {
        self.previous = None;
    }

    /// Exact optimal schedule at `(t, x)` (the previous label is tried as a warm incumbent).
    ///
    /// # Errors
    /// NaN/inf state or time, a pusher off the face.
    pub fn solve(&mut self, t: f64, x: &State) -> Result<HybridSolution, InputError> {
        let start = Instant::now();
        // Validates once; the closure below cannot fail on input any more.
        self.mpc.solve_qp(t, x, &Schedule::RELAXED)?;
        let weights = self.mpc.settings().mode_cost;
        let family: [Option<Schedule>; 6] = {
            let f = &self.mpc.settings().family;
            let mut out = [None; 6];
            out[0] = self.previous;
            for (o, s) in out[1..].iter_mut().zip(f.iter()) {
                *o = Some(*s);
            }
            out
        };
        let mut warm_buf = [[Mode::Stick; N_SEGMENTS]; 6];
        let mut n_warm = 0;
        for s in family.iter().flatten() {
            if let Some(l) = s.labels() {
                for (d, v) in warm_buf[n_warm].iter_mut().zip(l) {
                    *d = Mode::from_index(v).unwrap_or(Mode::Stick);
                }
                n_warm += 1;
            }
        }
        let warm: [&[Mode]; 6] = [&warm_buf[0], &warm_buf[1], &warm_buf[2], &warm_buf[3], &warm_buf[4], &warm_buf[5]];
        let mpc = &mut self.mpc;
        let result = self.search.solve(&weights, &warm[..n_warm], |partial| {
            let mut modes = [None; N_SEGMENTS];
            modes.copy_from_slice(&partial[..N_SEGMENTS]);
            match mpc.solve_qp(t, x, &Schedule::new(modes)) {
                Ok(o) => to_qp_value(o.status, o.qp_objective),
                Err(_) => QpValue::Failed,
            }
        });
        let schedule = result.feasible.then(|| {
            let mut m = [Mode::Stick; N_SEGMENTS];
            m.copy_from_slice(&result.schedule[..N_SEGMENTS]);
            Schedule::from_modes(m)
        });
        if schedule.is_some() {
            self.previous = schedule;
        }
        Ok(HybridSolution { schedule, search: result, seconds: start.elapsed().as_secs_f64() })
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
