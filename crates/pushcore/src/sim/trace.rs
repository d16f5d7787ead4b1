//! The per-step record of a run, column-wise, and the codes its columns use.

use super::*;

/// Per-step record of a closed-loop run, column-wise (row `k` is control step `k`, at
/// time `t[k]`, before its command is applied).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Input dimension of the rows of `u0`.
    pub nu: usize,
    /// Time [s].
    pub t: Vec<f64>,
    /// True state `[x, y, θ, p]` (4 per row).
    pub x: Vec<f64>,
    /// Measured state (4 per row): from the newest frame the controller had.
    pub x_meas: Vec<f64>,
    /// Sample time of that frame [s] (NaN before the first); `t - frame_time` is its age.
    pub frame_time: Vec<f64>,
    /// Nominal state (4 per row).
    pub x_star: Vec<f64>,
    /// Applied input (`nu` per row).
    pub u0: Vec<f64>,
    /// Command `[vx, vy, ω]` (3 per row).
    pub command: Vec<f64>,
    /// Pusher pose `[x, y, θ]` (3 per row).
    pub pusher: Vec<f64>,
    /// Gap between pusher and face [m].
    pub gap: Vec<f64>,
    /// Plant contact mode after the step: -1 separated, 0 stick, 1 slide left, 2 slide right.
    pub contact: Vec<i8>,
    /// Schedule applied (8 per row; 255 on a safe stop).
    pub schedule: Vec<u8>,
    /// Objective of the applied schedule.
    pub objective: Vec<f64>,
    /// QP status code (the order of [`SolveStatus`]).
    pub status: Vec<u8>,
    /// Fallback: 0 none, 1 family of modes, 2 safe stop.
    pub fallback: Vec<u8>,
    /// IPM iterations of the applied QP.
    pub iterations: Vec<u32>,
    /// QPs solved in the step.
    pub qp_solves: Vec<u32>,
    /// Compute time of the control step [s] (robot layer included).
    pub compute_time: Vec<f64>,
    /// Robot layer phase ([`crate::robot::Phase::code`]): 0 contact, 1 approach, 2 bad
    /// measurement, 3 stop; a goal task's 7 transit, 8 push, 9 done.
    pub phase: Vec<u8>,
    /// Limits active on the command (bits of [`crate::robot::LIMIT_SPEED`] etc.).
    pub limited: Vec<u8>,
    /// Disturbance estimate of the offset-free MPC after the step (4 per row; zero when off).
    pub disturbance: Vec<f64>,
    /// Integral action state `z` of the offset-free MPC after the step (2 per row, nominal
    /// body frame, lateral mirrored on clockwise stretches; zero when off).
    pub integral: Vec<f64>,
    /// The exact search's certificate per row: 1 proven optimal, 0 stopped early, 255 no
    /// search (other kinds, approach).
    pub certified: Vec<u8>,
    /// The search's proven relative gap per row (0 when certified, NaN without a search).
    pub search_gap: Vec<f64>,
    /// The estimator's state `[x, y, θ, p]` at its newest frame's sample time (4 per row;
    /// NaN without an estimator or before its first frame); the MPC plans from it
    /// predicted to the row's time.
    pub estimate: Vec<f64>,
    /// Its covariance's diagonal `diag P` over `[x, y, θ, p, d]` (8 per row).
    pub covariance: Vec<f64>,
    /// Its last normalised innovation `νᵀ S⁻¹ ν` (NaN without one).
    pub nis: Vec<f64>,
    /// Deadline per row: 0 the command was ready within its period, 1 the step overran
    /// its period (a deadline miss: the previous command held until it was ready), 2 the
    /// controller was still busy with an earlier step and did not run.
    pub deadline: Vec<u8>,
    /// Index of the first row at or after each push.
    pub push_rows: Vec<usize>,
    /// A goal task's row at which the goal was reached (the run's last; `None`: not
    /// reached, or a track).
    pub goal_reached: Option<usize>,
}

impl Trace {
    pub(super) fn with_capacity(n: usize, nu: usize, pushes: usize) -> Self {
        Self {
            nu,
            t: Vec::with_capacity(n),
            x: Vec::with_capacity(4 * n),
            x_meas: Vec::with_capacity(4 * n),
            frame_time: Vec::with_capacity(n),
            x_star: Vec::with_capacity(4 * n),
            u0: Vec::with_capacity(nu * n),
            command: Vec::with_capacity(3 * n),
            pusher: Vec::with_capacity(3 * n),
            gap: Vec::with_capacity(n),
            contact: Vec::with_capacity(n),
            schedule: Vec::with_capacity(N_SEGMENTS * n),
            objective: Vec::with_capacity(n),
            status: Vec::with_capacity(n),
            fallback: Vec::with_capacity(n),
            iterations: Vec::with_capacity(n),
            qp_solves: Vec::with_capacity(n),
            compute_time: Vec::with_capacity(n),
            phase: Vec::with_capacity(n),
            limited: Vec::with_capacity(n),
            disturbance: Vec::with_capacity(4 * n),
            integral: Vec::with_capacity(2 * n),
            estimate: Vec::with_capacity(4 * n),
            covariance: Vec::with_capacity(8 * n),
            nis: Vec::with_capacity(n),
            certified: Vec::with_capacity(n),
            search_gap: Vec::with_capacity(n),
            deadline: Vec::with_capacity(n),
            push_rows: Vec::with_capacity(pushes),
            goal_reached: None,
        }
    }

    /// Rows recorded.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

pub(super) fn status_code(s: SolveStatus) -> u8 {
    match s {
        SolveStatus::Solved => 0,
        SolveStatus::AlmostSolved => 1,
        SolveStatus::Infeasible => 2,
        SolveStatus::MaxIterations => 3,
        SolveStatus::TimeLimit => 4,
        SolveStatus::NumericalError => 5,
    }
}

/// The contact mode code used in [`Trace::contact`].
pub fn contact_code(m: ContactMode) -> i8 {
    match m.mode() {
        None => -1,
        Some(Mode::Stick) => 0,
        Some(Mode::SlideLeft) => 1,
        Some(Mode::SlideRight) => 2,
    }
}
