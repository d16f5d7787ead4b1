//! Closed-loop simulation (SPEC §8-9): a controller at its rate, the plant at `<= 1 ms`
//! substeps, zero-order hold of the commanded pusher velocity, optional latency and noise
//! (the plant's), impulsive pushes at given times.
//!
//! Each control period: measure the plant (`Plant::measure`), run the controller, hold its
//! command for one period (`Plant::step`), record one row of the [`Trace`]. The trace is
//! allocated for the whole run up front, so the loop itself does not allocate in this
//! crate.

use crate::classifier::Classifier;
use crate::error::{Error, InputError, SettingsError};
use crate::hybrid::HybridMpc;
use crate::model::{Mode, Model, State, MAX_NU};
use crate::mpc::{Fallback, Mpc, Schedule, SolveStatus, StepResult, N_SEGMENTS};
use crate::plant::{ContactMode, Plant, PlantSettings};
use crate::trajectory::{nominal, Track};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Which controller (SPEC §9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// MPC (learned modes): classifier + convex MPC.
    Learned,
    /// MPC (MIQP): the exact search at every control step.
    Miqp,
    /// Family of modes: the best of a few fixed schedules.
    Fom,
    /// Sticking only.
    Stick,
}

impl ControllerKind {
    /// `"learned"`, `"miqp"`, `"fom"`, `"stick"`.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Learned => "learned",
            ControllerKind::Miqp => "miqp",
            ControllerKind::Fom => "fom",
            ControllerKind::Stick => "stick",
        }
    }

    /// Parses a name.
    pub fn parse(s: &str) -> Result<Self, SettingsError> {
        match s {
            "learned" => Ok(ControllerKind::Learned),
            "miqp" => Ok(ControllerKind::Miqp),
            "fom" => Ok(ControllerKind::Fom),
            "stick" => Ok(ControllerKind::Stick),
            _ => Err(SettingsError::Other { name: "controller", reason: "must be learned, miqp, fom or stick" }),
        }
    }
}

/// A controller on the convex MPC engine.
#[derive(Debug)]
pub enum Controller {
    /// Classifier + MPC.
    Learned {
        /// The MPC.
        mpc: Mpc,
        /// The schedule classifier.
        classifier: Classifier,
    },
    /// Exact search + MPC.
    Miqp(HybridMpc),
    /// Family of modes.
    Fom(Mpc),
    /// Sticking only.
    Stick(Mpc),
}

/// What one control step produced (a copy of the fields the trace keeps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Pusher velocity command `[vx, vy, ω]` (world).
    pub command: Vector3<f64>,
    /// Applied input `u_0` (padded).
    pub u0: [f64; MAX_NU],
    /// Schedule the command came from (`None` on a safe stop).
    pub schedule: Option<Schedule>,
    /// Objective of that schedule (QP + mode cost).
    pub objective: f64,
    /// QP status.
    pub status: SolveStatus,
    /// Fallback taken.
    pub fallback: Fallback,
    /// Interior-point iterations of the applied QP.
    pub iterations: u32,
    /// QPs solved in the step (search nodes for MIQP).
    pub qp_solves: u32,
    /// Wall time of the whole step (classifier or search included) [s].
    pub compute_time: f64,
}

fn output(r: &StepResult, qp_solves: u32, compute_time: f64) -> ControlOutput {
    ControlOutput {
        command: r.command,
        u0: r.u0,
        schedule: r.schedule_used,
        objective: r.objective,
        status: r.status,
        fallback: r.fallback,
        iterations: r.iterations,
        qp_solves,
        compute_time,
    }
}

impl Controller {
    /// Which controller this is.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Controller::Learned { .. } => ControllerKind::Learned,
            Controller::Miqp(_) => ControllerKind::Miqp,
            Controller::Fom(_) => ControllerKind::Fom,
            Controller::Stick(_) => ControllerKind::Stick,
        }
    }

    /// The controller's model.
    pub fn model(&mut self) -> Model {
        *self.mpc().model()
    }

    fn mpc(&mut self) -> &mut Mpc {
        match self {
            Controller::Learned { mpc, .. } | Controller::Fom(mpc) | Controller::Stick(mpc) => mpc,
            Controller::Miqp(h) => h.mpc(),
        }
    }

    /// One control step at measured state `x`.
    ///
    /// # Errors
    /// A non-finite state or time, or a pusher off the face.
    pub fn step(&mut self, t: f64, x: &State) -> Result<ControlOutput, InputError> {
        let start = Instant::now();
        match self {
            Controller::Learned { mpc, classifier } => {
                crate::error::check_finite("t", t)?;
                let modes = classifier.predict(mpc.model(), mpc.track(), t, x);
                let r = mpc.step(t, x, &Schedule::from_modes(modes))?;
                let q = r.qp_solves;
                Ok(output(r, q, start.elapsed().as_secs_f64()))
            }
            Controller::Miqp(h) => {
                let (r, sol) = h.step(t, x)?;
                let nodes = sol.search.nodes as u32 + r.qp_solves;
                Ok(output(r, nodes, start.elapsed().as_secs_f64()))
            }
            Controller::Fom(mpc) => {
                let r = mpc.step_family(t, x)?;
                let q = r.qp_solves;
                Ok(output(r, q, start.elapsed().as_secs_f64()))
            }
            Controller::Stick(mpc) => {
                let r = mpc.step_sticking(t, x)?;
                let q = r.qp_solves;
                Ok(output(r, q, start.elapsed().as_secs_f64()))
            }
        }
    }
}

/// An impulsive push: at `time` the slider pose jumps by `offset = [dx, dy, dθ]` (world).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// When [s].
    pub time: f64,
    /// `[dx [m], dy [m], dθ [rad]]`.
    pub offset: [f64; 3],
}

/// Closed-loop settings. Defaults: the paper's nominal run (SPEC §9) without its length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSettings {
    /// Simulated time [s].
    pub duration: f64,
    /// Control rate [Hz].
    pub rate: f64,
    /// Initial error `(dx, dy, dθ, dp)` added to `x*(0)` (world frame).
    pub start_offset: [f64; 4],
    /// Impulsive pushes.
    pub pushes: Vec<Push>,
    /// The plant (its own parameters, noise, latency).
    pub plant: PlantSettings,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            duration: 10.0,
            rate: 250.0,
            start_offset: [0.0, 0.02, 0.1, 0.0],
            pushes: vec![],
            plant: PlantSettings::default(),
        }
    }
}

impl SimSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if !(self.duration.is_finite() && self.duration > 0.0 && self.duration <= 1e5) {
            return Err(SettingsError::Invalid {
                name: "sim.duration",
                value: self.duration,
                reason: "must be in (0, 1e5] s",
            });
        }
        if !(self.rate.is_finite() && self.rate >= 1.0 && self.rate <= 1e4) {
            return Err(SettingsError::Invalid {
                name: "sim.rate",
                value: self.rate,
                reason: "must be in [1, 1e4] Hz",
            });
        }
        if self.start_offset.iter().any(|v| !v.is_finite()) {
            return Err(SettingsError::Other { name: "sim.start_offset", reason: "must be finite" });
        }
        for p in &self.pushes {
            if !(p.time.is_finite() && p.offset.iter().all(|v| v.is_finite())) {
                return Err(SettingsError::Other { name: "sim.pushes", reason: "times and offsets must be finite" });
            }
        }
        self.plant.validate()
    }

    /// Number of control steps.
    pub fn steps(&self) -> usize {
        (self.duration * self.rate).round() as usize
    }
}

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
    /// Measured state (4 per row).
    pub x_meas: Vec<f64>,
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
    /// Compute time of the control step [s].
    pub compute_time: Vec<f64>,
    /// Index of the first row at or after each push.
    pub push_rows: Vec<usize>,
}

impl Trace {
    fn with_capacity(n: usize, nu: usize, pushes: usize) -> Self {
        Self {
            nu,
            t: Vec::with_capacity(n),
            x: Vec::with_capacity(4 * n),
            x_meas: Vec::with_capacity(4 * n),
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
            push_rows: Vec::with_capacity(pushes),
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

fn status_code(s: SolveStatus) -> u8 {
    match s {
        SolveStatus::Solved => 0,
        SolveStatus::AlmostSolved => 1,
        SolveStatus::Infeasible => 2,
        SolveStatus::MaxIterations => 3,
        SolveStatus::TimeLimit => 4,
        SolveStatus::NumericalError => 5,
    }
}

/// A closed-loop run that can be advanced in chunks (for progress reporting).
#[derive(Debug)]
pub struct Sim {
    controller: Controller,
    plant: Plant,
    track: Track,
    model: Model,
    settings: SimSettings,
    trace: Trace,
    step: usize,
    next_push: usize,
    pushes: Vec<Push>,
}

impl Sim {
    /// Builds the plant at `x*(0) + start_offset` (the plant is constructed from
    /// `settings.plant`) and allocates the trace.
    ///
    /// # Errors
    /// Invalid settings, or a start that puts the pusher off the face.
    pub fn new(mut controller: Controller, track: Track, settings: SimSettings) -> Result<Self, Error> {
        settings.validate()?;
        let model = controller.model();
        if settings.plant.pusher.kind != model.kind() {
            return Err(SettingsError::Other {
                name: "sim.plant.pusher.kind",
                reason: "must match the controller's pusher",
            }
            .into());
        }
        let (xs, _) = nominal(&model, &track, 0.0);
        let o = settings.start_offset;
        let x0 = State::new(xs[0] + o[0], xs[1] + o[1], xs[2] + o[2], xs[3] + o[3]);
        let plant = Plant::new(settings.plant, &x0)?;
        let mut pushes = settings.pushes.clone();
        pushes.sort_by(|a, b| a.time.total_cmp(&b.time));
        let trace = Trace::with_capacity(settings.steps(), model.nu(), pushes.len());
        Ok(Self { controller, plant, track, model, settings, trace, step: 0, next_push: 0, pushes })
    }

    /// Whether the run is complete.
    pub fn done(&self) -> bool {
        self.step >= self.settings.steps()
    }

    /// Simulated time reached [s].
    pub fn time(&self) -> f64 {
        self.step as f64 / self.settings.rate
    }

    /// The settings.
    pub fn settings(&self) -> &SimSettings {
        &self.settings
    }

    /// The trace so far.
    pub fn trace(&self) -> &Trace {
        &self.trace
    }

    /// The controller's kind.
    pub fn controller_kind(&self) -> ControllerKind {
        self.controller.kind()
    }

    /// The controller's model.
    pub fn model(&self) -> Model {
        self.model
    }

    /// The track.
    pub fn track(&self) -> &Track {
        &self.track
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Runs control steps until simulated time `until` (or the end).
    ///
    /// # Errors
    /// Only on states the controller rejects (NaN, which the plant never produces).
    pub fn advance(&mut self, until: f64) -> Result<(), Error> {
        let period = 1.0 / self.settings.rate;
        let nu = self.model.nu();
        while !self.done() && self.time() < until - 1e-12 {
            let t = self.time();
            while self.next_push < self.pushes.len() && self.pushes[self.next_push].time <= t + 1e-12 {
                let p = self.pushes[self.next_push].offset;
                self.plant.push(p[0], p[1], p[2])?;
                self.trace.push_rows.push(self.step);
                self.next_push += 1;
            }
            let x_true = self.plant.state();
            let mut x_meas = self.plant.measure();
            // A measurement may put the contact just past the face; the controller needs a
            // state on it (the plant itself keeps the truth).
            let pm = self.model.p_max();
            x_meas[3] = x_meas[3].clamp(-pm, pm);
            let out = self.controller.step(t, &x_meas)?;
            let info = self.plant.step(&out.command, period)?;
            let (xs, _) = nominal(&self.model, &self.track, t);
            let tr = &mut self.trace;
            tr.t.push(t);
            tr.x.extend_from_slice(x_true.as_slice());
            tr.x_meas.extend_from_slice(x_meas.as_slice());
            tr.x_star.extend_from_slice(xs.as_slice());
            tr.u0.extend_from_slice(&out.u0[..nu]);
            tr.command.extend_from_slice(out.command.as_slice());
            tr.pusher.extend_from_slice(self.plant.pusher_pose().as_slice());
            tr.gap.push(self.plant.gap());
            tr.contact.push(match info.contact.mode() {
                None => -1,
                Some(m) => m as i8,
            });
            match out.schedule.and_then(|s| s.labels()) {
                Some(l) => tr.schedule.extend_from_slice(&l),
                None => tr.schedule.extend_from_slice(&[255; N_SEGMENTS]),
            }
            tr.objective.push(out.objective);
            tr.status.push(status_code(out.status));
            tr.fallback.push(match out.fallback {
                Fallback::None => 0,
                Fallback::FamilyOfModes(_) => 1,
                Fallback::SafeStop => 2,
            });
            tr.iterations.push(out.iterations);
            tr.qp_solves.push(out.qp_solves);
            tr.compute_time.push(out.compute_time);
            self.step += 1;
        }
        Ok(())
    }

    /// Runs to the end and returns the trace.
    ///
    /// # Errors
    /// As [`Sim::advance`].
    pub fn run(mut self) -> Result<Trace, Error> {
        self.advance(f64::INFINITY)?;
        Ok(self.trace)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PusherKind;
    use crate::mpc::MpcSettings;

    fn fom(kind: PusherKind) -> Controller {
        Controller::Fom(Mpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind)).unwrap())
    }

    #[test]
    fn family_of_modes_tracks_the_start_offset_out() {
        for kind in [PusherKind::Point, PusherKind::Line] {
            let mut plant = PlantSettings::default();
            plant.pusher.kind = kind;
            let s = SimSettings { duration: 6.0, rate: 50.0, plant, ..Default::default() };
            let trace = Sim::new(fom(kind), Track::paper(), s).unwrap().run().unwrap();
            assert_eq!(trace.len(), 300);
            let k = trace.len() - 1;
            let e = ((trace.x[4 * k] - trace.x_star[4 * k]).powi(2)
                + (trace.x[4 * k + 1] - trace.x_star[4 * k + 1]).powi(2))
            .sqrt();
            assert!(e < 0.005, "{kind:?}: final error {e}");
            assert!(trace.fallback.iter().all(|&f| f != 2));
        }
    }

    #[test]
    fn mismatched_plant_pusher_is_rejected() {
        let s = SimSettings::default();
        let mut plant = s.plant;
        plant.pusher.kind = PusherKind::Line;
        assert!(Sim::new(fom(PusherKind::Point), Track::paper(), SimSettings { plant, ..s }).is_err());
    }
}
