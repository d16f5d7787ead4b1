//! Convex MPC for a given contact-mode schedule (model §5), and the controllers built on it.
//!
//! Given time `t` and state `x`, with `x̄_0 = x - x*(t)` (angle wrapped) and the nominal
//! `(x*_i, u*_i) = (x*(t + i h), u*(t + i h))`:
//!
//! ```text
//! min   Σ_{i=0}^{N-1} ( x̄_{i+1}ᵀ Q x̄_{i+1} + ū_iᵀ R ū_i ) + x̄_Nᵀ Q_N x̄_N
//! s.t.  x̄_{i+1} = x̄_i + h (A_i x̄_i + B_i ū_i),      A_i, B_i = ∂f/∂(x, u) at (x*_i, u*_i)
//!       u_i = ū_i + u*_i:  f_nc >= 0, |f_tc| <= mu_p f_nc, and the mode of step i's segment
//!       |x̄_{i,p} + p*_i| <= p_max                    i = 1..N
//! ```
//!
//! A segment may also be relaxed (friction cone only, `ṗ` free; see [`Schedule`]). The
//! objective reported for a schedule is the QP optimum plus the mode cost
//! `Σ_m W_m [m_m ≠ stick]` (model §6). The applied input is `u_0 = ū_0 + u*(t)` and the
//! command is [`Model::pusher_velocity`] at the **measured** state `x` (the robot pushes
//! from where the pusher actually is; at the nominal the contact point would be wrong by
//! `p̄_0`).
//!
//! The QP is built once with a sparsity pattern shared by all modes (see [`qp`] for the
//! encoding) and updated in place every call, so after [`Mpc::new`] no call allocates in
//! this crate. (Clarabel 0.11.1 itself allocates and frees one small block per `solve()`:
//! its timer tree rebuilds one child map on every solve. See `tests/alloc.rs`.)
//!
//! Two calls, one vocabulary (the controllers of [`crate::controller`] use the same):
//! * [`Mpc::plan`] plans for one state and remembers nothing;
//! * [`Mpc::step`] (and [`Mpc::step_sampled`] for a late frame) is the stateful step: the
//!   offset-free MPC observes the measurement, plans, and remembers the applied input.
//!
//! Where the schedule comes from is an argument, a [`ScheduleSource`]:
//! * [`ScheduleSource::Given`]: a given schedule (learned modes, the exact search's label,
//!   or [`Schedule::STICK`] for sticking only);
//! * [`ScheduleSource::Family`]: the best of [`MpcSettings::family`] (Hogan & Rodriguez 2016).
//!
//! Failure handling, the same for all: if the controller's own schedule(s) give no usable
//! solution (infeasible, iteration or time limit, numerical failure), the best feasible
//! member of the family is used ([`Fallback::FamilyOfModes`]); if that fails too, the
//! command is a safe stop (zero pusher velocity, zero input, infinite objective,
//! [`Fallback::SafeStop`]). No call panics or returns NaN for any finite input.

pub mod observer;
pub mod qp;
pub mod schedule;
pub mod settings;

pub use observer::{ObserverEvent, OffsetFree, OffsetFreeOverrides};
pub use qp::{QpOutcome, SolveStatus};
pub use schedule::{Schedule, N_SCHEDULES, N_SEGMENTS};
pub use settings::{default_family, MpcOverrides, MpcSettings};

use crate::error::{Error, InputError, SettingsError};
use crate::estimator::{CameraFrame, Estimator, EstimatorSettings};
use crate::model::{wrap_angle, Input, Model, State, MAX_NU, NX};
use crate::trajectory::Track;
use crate::transition::{Nominal, Transitions};
use nalgebra::Vector3;
use observer::Observer;
use qp::Session;
use std::sync::Arc;
use std::time::Instant;

/// Which schedule produced the command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Fallback {
    /// The controller's own schedule (for the family controller: its best member).
    None,
    /// The controller's schedule failed; family member `k` (index into
    /// [`MpcSettings::family`]) was the best feasible replacement.
    FamilyOfModes(usize),
    /// Nothing was feasible: zero pusher velocity.
    SafeStop,
}

/// The result of one control step. Buffers are allocated once by [`Mpc::new`].
#[derive(Debug, Clone)]
pub struct StepResult {
    /// Applied input `u_0 = ū_0 + u*(t)`, padded to [`MAX_NU`] (zero on a safe stop).
    pub u0: Input,
    /// Commanded pusher velocity `[v_x, v_y, ω]` in the world frame [m/s, rad/s]:
    /// `model.pusher_velocity(x, u_0)` at the measured state (zero on a safe stop).
    pub command: Vector3<f64>,
    /// QP optimum plus mode cost of the schedule used (`+∞` on a safe stop).
    pub objective: f64,
    /// QP optimum of the schedule used (`+∞` on a safe stop).
    pub qp_objective: f64,
    /// Status of the controller's own QP (for the family controller: of its best member,
    /// or of the first member if all failed). A fallback's own status is always usable.
    pub status: SolveStatus,
    /// Which schedule produced the command.
    pub fallback: Fallback,
    /// The schedule whose solution is used; `None` on a safe stop.
    pub schedule_used: Option<Schedule>,
    /// Interior-point iterations over all QPs of this step.
    pub iterations: u32,
    /// Number of QPs solved in this step.
    pub qp_solves: u32,
    /// Wall-clock time of the whole step [s].
    pub solve_time: f64,
    states: Vec<State>,
    state_errors: Vec<State>,
    inputs: Vec<Input>,
    input_errors: Vec<Input>,
}

impl StepResult {
    fn new(n: usize) -> Self {
        Self {
            u0: [0.0; MAX_NU],
            command: Vector3::zeros(),
            objective: f64::INFINITY,
            qp_objective: f64::INFINITY,
            status: SolveStatus::NumericalError,
            fallback: Fallback::SafeStop,
            schedule_used: None,
            iterations: 0,
            qp_solves: 0,
            solve_time: 0.0,
            states: vec![State::zeros(); n + 1],
            state_errors: vec![State::zeros(); n + 1],
            inputs: vec![[0.0; MAX_NU]; n],
            input_errors: vec![[0.0; MAX_NU]; n],
        }
    }

    /// Predicted states `x_i = x*_i + x̄_i`, `i = 0..=N` (angle wrapped). On a safe stop:
    /// the measured state, held.
    pub fn states(&self) -> &[State] {
        &self.states
    }

    /// Predicted errors `x̄_i`, `i = 0..=N` (`x̄_0` is the measured error).
    pub fn state_errors(&self) -> &[State] {
        &self.state_errors
    }

    /// Predicted inputs `u_i = u*_i + ū_i`, `i = 0..N`, padded (zero on a safe stop).
    pub fn inputs(&self) -> &[Input] {
        &self.inputs
    }

    /// Predicted input errors `ū_i`, `i = 0..N`, padded.
    pub fn input_errors(&self) -> &[Input] {
        &self.input_errors
    }
}

/// Where a plan's schedule comes from: the schedules a step tries first, before the
/// fallbacks of the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScheduleSource {
    /// This schedule (sticking only is `Given(Schedule::STICK)`).
    Given(Schedule),
    /// The best objective among [`MpcSettings::family`] (the first on ties).
    Family,
}

impl ScheduleSource {
    /// Sticking in every segment.
    pub const STICKING: ScheduleSource = ScheduleSource::Given(Schedule::STICK);
}

/// The MPC controller: a model, a track, settings and one Clarabel session.
pub struct Mpc {
    model: Model,
    track: Track,
    /// The track's planned lobe switches for the model ([`crate::transition`]).
    plan: Option<Arc<Transitions>>,
    settings: MpcSettings,
    session: Session,
    /// `(t, x)` bit patterns of the prepared nominal, to skip re-evaluation.
    prepared: Option<(u64, [u64; NX])>,
    best_z: Vec<f64>,
    result: StepResult,
    observer: Observer,
    /// Integral state `z` (nominal body frame) and the time of its last update.
    integral: [f64; 2],
    integral_t: Option<f64>,
    /// The world-frame shift `R(θ*) z` at `integral_t`, computed once per observation for
    /// the solves and the classifier of that step.
    shift: [f64; 2],
    /// The state estimator (`crate::estimator`), when one is set: it replaces the observer,
    /// and the MPC plans from its estimate `(t, x̂)` of the step being observed.
    estimator: Option<Box<Estimator>>,
    estimated: Option<(f64, State)>,
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("model", &self.model)
            .field("track", &self.track)
            .field("settings", &self.settings)
            .finish_non_exhaustive()
    }
}

impl Mpc {
    /// Builds the QP pattern and the solver. `settings.pusher` must match the model.
    pub fn new(model: Model, track: Track, settings: MpcSettings) -> Result<Self, Error> {
        settings.validate()?;
        track.validate()?;
        if settings.pusher != model.kind() {
            return Err(SettingsError::Other { name: "mpc.pusher", reason: "does not match the model's pusher" }.into());
        }
        let session = Session::new(model, &track, &settings)?;
        let n = settings.horizon;
        let settings_offset_free = settings.offset_free;
        let plan = Self::plan_for(&model, &track, &settings);
        Ok(Self {
            model,
            plan,
            track,
            best_z: vec![0.0; session.asm.lay.n],
            session,
            settings,
            prepared: None,
            result: StepResult::new(n),
            observer: Observer::new(settings_offset_free),
            integral: [0.0; 2],
            integral_t: None,
            shift: [0.0; 2],
            estimator: None,
            estimated: None,
        })
    }

    /// Sets (or with `None` removes) the state estimator (`crate::estimator`). With one, each
    /// observation is a frame to it (the measured state as slider and pusher poses, at its
    /// sample time), the MPC plans from its estimate predicted to the step's time and
    /// around its disturbance, and the commands sent are recorded for its prediction; the
    /// observer is not used. The integral action stays.
    ///
    /// # Errors
    /// Invalid estimator settings.
    pub fn set_estimator(&mut self, settings: Option<EstimatorSettings>) -> Result<(), SettingsError> {
        self.estimator = match settings {
            Some(s) => Some(Box::new(Estimator::new(self.model, s)?)),
            None => None,
        };
        self.estimated = None;
        self.prepared = None;
        Ok(())
    }

    /// The state estimator, when set.
    pub fn estimator(&self) -> Option<&Estimator> {
        self.estimator.as_deref()
    }

    /// [`Mpc::observe`] of a measurement sampled at `t_sample <= t` (a late camera frame): the
    /// estimator predicts it forward to `t` with the commands sent since; without an
    /// estimator the sample time is not used.
    pub fn observe_sampled(&mut self, t: f64, t_sample: f64, x: &State) -> ObserverEvent {
        let Some(est) = self.estimator.as_deref_mut() else {
            return self.observe(t, x);
        };
        self.estimated = None;
        if t.is_finite() && t_sample.is_finite() && x.iter().all(|v| v.is_finite()) {
            let frame = frame_of(&self.model, est.settings().tip_radius, t_sample, x);
            est.update(&frame, true);
            if let Some(e) = est.estimate(t) {
                let pm = self.model.p_max();
                let mut xe = e.state;
                xe[3] = xe[3].clamp(-pm, pm);
                self.estimated = Some((t, xe));
                self.session.set_disturbance(e.disturbance);
            }
        }
        let xp = self.estimated.map_or(*x, |(_, xe)| xe);
        self.integrate(t, &xp);
        self.prepared = None;
        ObserverEvent::Updated
    }

    /// Records the pusher velocity actually sent at `t` (after a robot's limits, or an
    /// approach command with `in_contact` false) for the estimator's prediction; it replaces
    /// the MPC's own command of that instant. A no-op without an estimator.
    pub fn record_sent(&mut self, t: f64, v: &nalgebra::Vector3<f64>, in_contact: bool) {
        if let Some(est) = self.estimator.as_deref_mut() {
            est.record_command(t, v, in_contact);
        }
    }

    /// The paper's controller for `kind` on the paper's 8-track.
    pub fn paper(kind: crate::model::PusherKind) -> Result<Self, Error> {
        Self::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind))
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The nominal track.
    pub fn track(&self) -> &Track {
        &self.track
    }

    /// The settings.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The result of the last step.
    pub fn result(&self) -> &StepResult {
        &self.result
    }

    /// Replaces the settings; pusher, horizon and segments must stay (they fix the QP's
    /// structure), everything else may change.
    pub fn update_settings(&mut self, settings: MpcSettings) -> Result<(), Error> {
        settings.validate_as_update(&self.settings)?;
        self.session.update_settings(&settings)?;
        self.observer.set_settings(settings.offset_free);
        self.session.set_disturbance(self.observer.estimate());
        if settings.plan_switches != self.settings.plan_switches {
            self.plan = Self::plan_for(&self.model, &self.track, &settings);
        }
        self.settings = settings;
        self.prepared = None;
        Ok(())
    }

    /// The nominal the MPC tracks: the track with its planned switches.
    pub fn nominal(&self) -> Nominal<'_> {
        Nominal { track: &self.track, plan: self.plan.as_deref() }
    }

    fn plan_for(model: &Model, track: &Track, settings: &MpcSettings) -> Option<Arc<Transitions>> {
        settings.plan_switches.then(|| crate::transition::plan(model, track)).flatten()
    }

    /// Replaces the nominal track.
    pub fn set_track(&mut self, track: Track) -> Result<(), Error> {
        track.validate()?;
        self.plan = Self::plan_for(&self.model, &track, &self.settings);
        self.track = track;
        self.prepared = None;
        Ok(())
    }

    /// Offset-free tracking: updates the disturbance estimate from the measurement `x` at
    /// `t` against the step remembered last ([`Mpc::remember`]) and makes the next solves
    /// plan with it (module `observer`). A no-op when `offset_free` is off.
    pub fn observe(&mut self, t: f64, x: &State) -> ObserverEvent {
        if self.estimator.is_some() {
            return self.observe_sampled(t, t, x);
        }
        let ev = self.observer.observe(&self.model, t, x);
        self.session.set_disturbance(self.observer.estimate());
        self.integrate(t, x);
        // The nominal moves with the estimate (the steady-state target) and the planned-from
        // state with the integral: the next solve prepares afresh.
        self.prepared = None;
        ev
    }

    /// The integral action's update (module `observer`, "Integral action").
    fn integrate(&mut self, t: f64, x: &State) {
        let of = &self.settings.offset_free;
        if !(of.enabled && of.integral_gain > 0.0 && t.is_finite()) || x.iter().any(|v| !v.is_finite()) {
            return;
        }
        let (xs, _) = self.nominal().at(&self.model, t);
        let (s, c) = xs[2].sin_cos();
        let (dx, dy) = (x[0] - xs[0], x[1] - xs[1]);
        let sigma = self.integral_sign(t);
        let e = [c * dx + s * dy, sigma * (-s * dx + c * dy)];
        if let Some(t0) = self.integral_t {
            let dt = t - t0;
            if dt > 0.0 && dt <= 0.1 && e[0].hypot(e[1]) <= of.integral_window {
                for (z, ei) in self.integral.iter_mut().zip(e) {
                    *z = (*z + of.integral_gain * dt * ei).clamp(-of.integral_limit, of.integral_limit);
                }
            }
        }
        self.integral_t = Some(t);
        // The nominal and the sign just evaluated serve the step's shift too.
        self.shift = self.shift_with(s, c, sigma);
    }

    /// `R(θ*(t)) (z_x, σ z_y)`, the world-frame shift of the integral action at `t`.
    fn shift_at(&self, t: f64) -> [f64; 2] {
        let (xs, _) = self.nominal().at(&self.model, t);
        let (s, c) = xs[2].sin_cos();
        self.shift_with(s, c, self.integral_sign(t))
    }

    /// `R(θ*) (z_x, σ z_y)` from `sin θ*, cos θ*` and the mirror sign `σ`.
    fn shift_with(&self, s: f64, c: f64, sigma: f64) -> [f64; 2] {
        let z = [self.integral[0], sigma * self.integral[1]];
        [c * z[0] - s * z[1], s * z[0] + c * z[1]]
    }

    /// The integral action's state `z` [m]: nominal body frame, the lateral component
    /// mirrored on clockwise stretches of the track (with `integral_mirror`).
    pub fn integral(&self) -> [f64; 2] {
        self.integral
    }

    /// `-1` on clockwise stretches when `integral_mirror` is on, else `+1`: the MPC's fixed
    /// point is mirrored with the path's turn (the symmetry the classifier uses, model §7), so
    /// the lateral integral carries over from one lobe of the 8-track to the next.
    fn integral_sign(&self, t: f64) -> f64 {
        if self.settings.offset_free.integral_mirror && self.track.point(t).curvature < 0.0 {
            -1.0
        } else {
            1.0
        }
    }

    /// The state the MPC plans from: `x` shifted by the integral action, `x + (R(θ*) z, 0, 0)`
    /// (module `observer`); `x` itself when `z = 0`.
    pub fn shifted(&self, t: f64, x: &State) -> State {
        // With an estimator, the estimate of this step's state is planned from instead.
        let x = match self.estimated {
            Some((te, ref xe)) if te == t => xe,
            _ => x,
        };
        if self.integral == [0.0; 2] {
            return *x;
        }
        // The step's own time reuses the shift computed by `observe`.
        let d = if self.integral_t == Some(t) { self.shift } else { self.shift_at(t) };
        let mut out = *x;
        out[0] += d[0];
        out[1] += d[1];
        out
    }

    /// Records the step just applied (time, measured state, input) for the next
    /// [`Mpc::observe`].
    pub fn remember(&mut self, t: f64, x: &State, u: &Input) {
        self.observer.remember(t, x, u);
        if let Some(est) = self.estimator.as_deref_mut() {
            let xp = match self.estimated {
                Some((te, xe)) if te == t => xe,
                _ => *x,
            };
            if xp.iter().all(|v| v.is_finite()) && u.iter().all(|v| v.is_finite()) {
                est.record_command(t, &self.model.pusher_velocity(&xp, u), true);
            }
        }
    }

    /// The next observation is skipped: the command applied was not the MPC's.
    pub fn forget_step(&mut self) {
        self.observer.forget();
        self.integral_t = None;
    }

    /// Zeroes the disturbance estimate and the integral action.
    pub fn reset_observer(&mut self) {
        self.observer.reset();
        if let Some(est) = self.estimator.as_deref_mut() {
            est.reset();
        }
        self.estimated = None;
        self.session.set_disturbance(self.observer.estimate());
        self.integral = [0.0; 2];
        self.integral_t = None;
        self.shift = [0.0; 2];
        self.prepared = None;
    }

    /// The disturbance estimate `d = (d_x, d_y, d_ω, d_p)` (body frame).
    pub fn disturbance(&self) -> [f64; NX] {
        match self.estimator.as_deref() {
            Some(est) => est.estimate(est.snapshot().t).map_or([0.0; NX], |e| e.disturbance),
            None => self.observer.estimate(),
        }
    }

    /// Plans the next solves with the disturbance `d` (body frame) instead of the observer's
    /// estimate, until the next [`Mpc::observe`] or [`Mpc::reset_observer`]: for labelling
    /// and evaluating states that the closed loop visited with an estimate. Works whether or
    /// not `offset_free` is on (the QP's structure has the term either way).
    ///
    /// # Errors
    /// A non-finite entry.
    pub fn set_disturbance(&mut self, d: [f64; NX]) -> Result<(), InputError> {
        crate::error::check_vec("disturbance", &d, NX)?;
        self.session.set_disturbance(d);
        self.prepared = None;
        Ok(())
    }

    /// Bounds the change of the first command from `v_prev = (v_x, v_y)` to at most `dv`
    /// [m/s] per axis (soft; the QP module's command-rate rows), for the next steps and
    /// solves until cleared with `None`. The robot layer sets it from its acceleration limit.
    pub fn set_command_limit(&mut self, limit: Option<([f64; 2], f64)>) {
        self.session.set_command_limit(limit);
    }

    /// The command-rate limit in force ([`Mpc::set_command_limit`]).
    pub fn command_limit(&self) -> Option<([f64; 2], f64)> {
        self.session.command_limit()
    }

    /// Checks a time and state as every solve does: finite, pusher on the face.
    ///
    /// # Errors
    /// NaN/inf time or state, a pusher off the face.
    pub fn check_input(&self, t: f64, x: &State) -> Result<(), InputError> {
        self.check(t, x)
    }

    fn check(&self, t: f64, x: &State) -> Result<(), InputError> {
        crate::error::check_finite("time", t)?;
        crate::error::check_vec("state", x.as_slice(), NX)?;
        let limit = self.model.p_max();
        if x[3].abs() > limit {
            return Err(InputError::OffFace { p: x[3], limit });
        }
        Ok(())
    }

    fn prepare(&mut self, t: f64, x: &State) {
        let key = (t.to_bits(), [0, 1, 2, 3].map(|j| x[j].to_bits()));
        if self.prepared != Some(key) {
            let xp = self.shifted(t, x);
            // `self.nominal()`, borrowed field by field beside the session.
            let nom = Nominal { track: &self.track, plan: self.plan.as_deref() };
            self.session.prepare(nom, t, &xp);
            self.prepared = Some(key);
        }
    }

    /// Solves the QP of `schedule` (which may have relaxed segments) at `(t, x)` and
    /// returns only the outcome. No fallback. Repeated calls at the same `(t, x)` reuse
    /// the nominal; this is the exact search's inner loop.
    pub fn solve_qp(&mut self, t: f64, x: &State, schedule: &Schedule) -> Result<QpOutcome, InputError> {
        self.check(t, x)?;
        self.prepare(t, x);
        Ok(self.session.solve(schedule))
    }

    /// As [`Mpc::solve_qp`], but the solver may stop early (status
    /// [`SolveStatus::TimeLimit`]) once its dual cost exceeds `cutoff` (`+∞` = never), or at
    /// `deadline`; after a stop on the cutoff, [`Mpc::dual_bound`] proves it. The exact
    /// search's node solve.
    pub fn solve_qp_limited(
        &mut self,
        t: f64,
        x: &State,
        schedule: &Schedule,
        cutoff: f64,
        deadline: Option<Instant>,
    ) -> Result<QpOutcome, InputError> {
        self.solve_qp_bounded(t, x, schedule, cutoff, deadline, 0.0)
    }

    /// As [`Mpc::solve_qp_limited`]; with `bound_tol > 0` the solver also stops (status
    /// [`SolveStatus::TimeLimit`]) once its relative gap and residuals are below
    /// `bound_tol`, which is all a relaxation needs for a bound by [`Mpc::dual_bound`].
    pub fn solve_qp_bounded(
        &mut self,
        t: f64,
        x: &State,
        schedule: &Schedule,
        cutoff: f64,
        deadline: Option<Instant>,
        bound_tol: f64,
    ) -> Result<QpOutcome, InputError> {
        self.check(t, x)?;
        self.prepare(t, x);
        Ok(self.session.solve_bounded(schedule, cutoff, deadline, bound_tol))
    }

    /// A proven lower bound (weak duality) on the optimum of the last QP solved in place,
    /// without mode cost, valid whatever its status; `None` if none is finite. See
    /// `qp::Session::dual_bound`.
    pub fn dual_bound(&self) -> Option<f64> {
        self.session.dual_bound()
    }

    /// A proven lower bound on the QP of `schedule` at `(t, x)` (without mode cost) from a
    /// dual vector `y` of any earlier solve ([`Mpc::dual_solution`]), without solving it:
    /// weak duality holds for every dual vector. `None` on bad input or no finite bound.
    pub fn dual_bound_for(&mut self, t: f64, x: &State, schedule: &Schedule, y: &[f64]) -> Option<f64> {
        self.check(t, x).ok()?;
        self.prepare(t, x);
        self.session.dual_bound_for(schedule, y)
    }

    /// The dual iterate of the last QP solved in place (one entry per constraint row).
    pub fn dual_solution(&self) -> &[f64] {
        self.session.dual_solution()
    }

    /// The modes (bit mask `1 << mode`) whose constraints the last in-place solution
    /// satisfies on every step of `segment`, to `tol`.
    ///
    /// An out-of-range segment has no steps and gives all modes.
    pub fn satisfied_modes(&self, segment: usize, tol: f64) -> u8 {
        self.session.satisfied_modes(segment, tol)
    }

    /// As [`Mpc::solve_qp`], but with a freshly constructed (and freshly equilibrated)
    /// Clarabel solver: the reference the in-place path is tested and benchmarked against.
    /// Allocates.
    pub fn solve_qp_fresh(&mut self, t: f64, x: &State, schedule: &Schedule) -> Result<QpOutcome, InputError> {
        self.check(t, x)?;
        self.prepare(t, x);
        Ok(self.session.solve_fresh(schedule).0)
    }

    /// The plan for state `x` at `t` from `source` (and the fallbacks of the module docs),
    /// stateless: no observation, nothing remembered.
    ///
    /// # Errors
    /// A non-finite state or time, or a pusher off the face.
    pub fn plan(&mut self, t: f64, x: &State, source: ScheduleSource) -> Result<&StepResult, InputError> {
        self.run(t, x, source)
    }

    /// One control step: the offset-free MPC (observer or estimator) takes `x` as the
    /// measurement at `t`, plans from `source` ([`Mpc::plan`]) and remembers the applied
    /// input for the next observation.
    ///
    /// # Errors
    /// As [`Mpc::plan`].
    pub fn step(&mut self, t: f64, x: &State, source: ScheduleSource) -> Result<&StepResult, InputError> {
        self.step_sampled(t, t, x, source)
    }

    /// [`Mpc::step`] from a measurement sampled at `t_sample <= t` (a late camera frame):
    /// the state estimator, when set, predicts it forward to `t`.
    ///
    /// # Errors
    /// As [`Mpc::plan`].
    pub fn step_sampled(
        &mut self,
        t: f64,
        t_sample: f64,
        x: &State,
        source: ScheduleSource,
    ) -> Result<&StepResult, InputError> {
        fn itself(m: &mut Mpc) -> &mut Mpc {
            m
        }
        Mpc::step_around(self, itself, t, t_sample, x, |m| m.run(t, x, source).map(|r| r.u0), |u0| *u0)?;
        Ok(&self.result)
    }

    /// The stateful step around any plan, the one body of [`Mpc::step_sampled`] and
    /// [`crate::controller::Controller::step_sampled`]: the offset-free MPC that `mpc` finds
    /// in `host` observes the measurement `x` sampled at `t_sample` (when it is finite),
    /// `plan` plans on `host`, and on success the MPC remembers the first input it planned
    /// (`u0` of the plan) for the next observation.
    pub(crate) fn step_around<H: ?Sized, R>(
        host: &mut H,
        mpc: fn(&mut H) -> &mut Mpc,
        t: f64,
        t_sample: f64,
        x: &State,
        plan: impl FnOnce(&mut H) -> Result<R, InputError>,
        u0: impl FnOnce(&R) -> Input,
    ) -> Result<R, InputError> {
        if t.is_finite() && x.iter().all(|v| v.is_finite()) {
            mpc(host).observe_sampled(t, t_sample, x);
        }
        let out = plan(host)?;
        let u = u0(&out);
        mpc(host).remember(t, x, &u);
        Ok(out)
    }

    /// [`Mpc::step_sampled`] for a caller that applies the command as planned, with no robot
    /// layer between (the Python controllers' `step`): the estimator is told it was sent, in
    /// contact, as a robot tells it what it sent.
    ///
    /// # Errors
    /// As [`Mpc::plan`].
    pub fn step_sent(
        &mut self,
        t: f64,
        t_sample: f64,
        x: &State,
        source: ScheduleSource,
    ) -> Result<&StepResult, InputError> {
        self.step_sampled(t, t_sample, x, source)?;
        let v = self.result.command;
        if t.is_finite() && v.iter().all(|c| c.is_finite()) {
            self.record_sent(t, &v, true);
        }
        Ok(&self.result)
    }

    /// The plan for `schedule` whose QP was already solved at `(t, x)` (outcome `o`, primal
    /// solution `z` of [`Mpc::last_solution`]): no QP, no fallback unless `o` is not usable
    /// (then as [`Mpc::plan`]). The exact search uses it to apply its label without solving
    /// the label's QP a second time.
    ///
    /// # Errors
    /// As [`Mpc::plan`].
    pub fn plan_solved(
        &mut self,
        t: f64,
        x: &State,
        schedule: &Schedule,
        o: &QpOutcome,
        z: &[f64],
    ) -> Result<&StepResult, InputError> {
        if !o.status.is_ok() || z.len() != self.best_z.len() || self.model.frictionless() {
            return self.plan(t, x, ScheduleSource::Given(*schedule));
        }
        let start = Instant::now();
        self.check(t, x)?;
        self.prepare(t, x);
        self.result.iterations = o.iterations;
        self.result.qp_solves = 0;
        self.best_z.copy_from_slice(z);
        self.finish(x, o.status, Some((*schedule, *o, Fallback::None)));
        self.result.solve_time = start.elapsed().as_secs_f64();
        Ok(&self.result)
    }

    /// The primal solution of the last QP solved in place (layout of `qp`).
    pub fn last_solution(&self) -> &[f64] {
        self.session.solution()
    }

    /// The sticking-only plan (stateless).
    #[deprecated(since = "0.3.0", note = "use `plan(t, x, ScheduleSource::STICKING)`")]
    pub fn step_sticking(&mut self, t: f64, x: &State) -> Result<&StepResult, InputError> {
        self.plan(t, x, ScheduleSource::STICKING)
    }

    /// The family-of-modes plan (stateless).
    #[deprecated(since = "0.3.0", note = "use `plan(t, x, ScheduleSource::Family)`")]
    pub fn step_family(&mut self, t: f64, x: &State) -> Result<&StepResult, InputError> {
        self.plan(t, x, ScheduleSource::Family)
    }

    fn run(&mut self, t: f64, x: &State, primary: ScheduleSource) -> Result<&StepResult, InputError> {
        let start = Instant::now();
        // Frictionless contact has one mode (model §14): every source plans it, and the
        // family's schedules are restrictions of it (no fallback but the safe stop).
        let frictionless = self.model.frictionless();
        let primary = if frictionless { ScheduleSource::Given(Schedule::RELAXED) } else { primary };
        self.check(t, x)?;
        self.prepare(t, x);
        let r = &mut self.result;
        r.iterations = 0;
        r.qp_solves = 0;

        let mut best: Option<(Schedule, QpOutcome, Fallback)> = None;
        let mut status = SolveStatus::NumericalError;
        if let ScheduleSource::Given(s) = primary {
            let o = self.session.solve(&s);
            self.result.iterations += o.iterations;
            self.result.qp_solves += 1;
            status = o.status;
            if o.status.is_ok() {
                self.best_z.copy_from_slice(self.session.solution());
                best = Some((s, o, Fallback::None));
            }
        }
        if best.is_none() && !frictionless {
            let is_primary = matches!(primary, ScheduleSource::Family);
            for k in 0..self.settings.family.len() {
                let s = self.settings.family[k];
                if matches!(primary, ScheduleSource::Given(g) if g == s) {
                    continue; // just failed
                }
                let o = self.session.solve(&s);
                self.result.iterations += o.iterations;
                self.result.qp_solves += 1;
                if is_primary && k == 0 {
                    status = o.status;
                }
                let better = match &best {
                    None => true,
                    Some((_, b, _)) => o.objective < b.objective,
                };
                if o.status.is_ok() && better {
                    self.best_z.copy_from_slice(self.session.solution());
                    let fb = if is_primary {
                        status = o.status;
                        Fallback::None
                    } else {
                        Fallback::FamilyOfModes(k)
                    };
                    best = Some((s, o, fb));
                }
            }
        }
        self.finish(x, status, best);
        self.result.solve_time = start.elapsed().as_secs_f64();
        Ok(&self.result)
    }

    fn finish(&mut self, x: &State, status: SolveStatus, best: Option<(Schedule, QpOutcome, Fallback)>) {
        let asm = &self.session.asm;
        let lay = asm.lay;
        let r = &mut self.result;
        r.status = status;
        r.state_errors[0] = asm.xbar0;
        r.states[0] = *x;
        match best {
            Some((s, o, fb)) => {
                let z = &self.best_z;
                r.u0 = o.u0;
                r.command = self.model.pusher_velocity(x, &o.u0);
                r.objective = o.objective;
                r.qp_objective = o.qp_objective;
                r.fallback = fb;
                r.schedule_used = Some(s);
                for i in 1..=lay.n_steps {
                    let e = State::from_fn(|j, _| z[lay.xcol(i, j)]);
                    let mut xi = asm.xs[i] + e;
                    xi[2] = wrap_angle(xi[2]);
                    r.state_errors[i] = e;
                    r.states[i] = xi;
                }
                for i in 0..lay.n_steps {
                    let mut ub = [0.0; MAX_NU];
                    let mut ui = [0.0; MAX_NU];
                    for j in 0..lay.nu {
                        ub[j] = z[lay.ucol(i, j)];
                        ui[j] = asm.us[i][j] + ub[j];
                    }
                    r.input_errors[i] = ub;
                    r.inputs[i] = ui;
                }
            }
            None => {
                r.u0 = [0.0; MAX_NU];
                r.command = Vector3::zeros();
                r.objective = f64::INFINITY;
                r.qp_objective = f64::INFINITY;
                r.fallback = Fallback::SafeStop;
                r.schedule_used = None;
                for i in 1..=lay.n_steps {
                    let mut e = x - asm.xs[i];
                    e[2] = wrap_angle(e[2]);
                    r.states[i] = *x;
                    r.state_errors[i] = e;
                }
                for i in 0..lay.n_steps {
                    r.inputs[i] = [0.0; MAX_NU];
                    r.input_errors[i] = [0.0; MAX_NU];
                    for j in 0..lay.nu {
                        r.input_errors[i][j] = -asm.us[i][j];
                    }
                }
            }
        }
    }
}

/// A camera frame of state `x` at `t`: the slider pose, and the pusher's reference point on
/// the face at `p` (the boundary point moved out by `tip_radius`), bar flush.
fn frame_of(model: &Model, tip_radius: f64, t: f64, x: &State) -> CameraFrame {
    let fr = model.slider().frame(x[3]);
    let b = [fr.r[0] - fr.n[0] * tip_radius, fr.r[1] - fr.n[1] * tip_radius];
    let (s, c) = x[2].sin_cos();
    CameraFrame {
        time: t,
        slider: nalgebra::Vector3::new(x[0], x[1], x[2]),
        pusher: nalgebra::Vector3::new(x[0] + c * b[0] - s * b[1], x[1] + s * b[0] + c * b[1], x[2]),
    }
}
