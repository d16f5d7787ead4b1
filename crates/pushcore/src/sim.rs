//! Closed-loop simulation (model §8-9): a controller at its rate, the plant at `<= 1 ms`
//! substeps, zero-order hold of the commanded pusher velocity, optional latency and noise
//! (the plant's), impulsive pushes at given times.
//!
//! Each control period: measure the plant's poses ([`PlantBackend::measure`]: the slider
//! pose, with the plant's noise, and the pusher pose), run the controller behind the robot
//! layer of model §12 ([`crate::robot::Robot`]: poses to state, approach, limits), hold its
//! command for one period ([`PlantBackend::step`]), record one row of the [`Trace`]. The
//! plant is the built-in quasi-static [`Plant`] or any other engine behind
//! [`PlantBackend`] (the Python bindings put MuJoCo there). The trace is allocated for the
//! whole run up front, so the loop itself does not allocate in this crate.

use crate::error::{Error, InputError, SettingsError};
use crate::estimator::EstimatorSettings;
use crate::geometry::Shape;
use crate::model::{Mode, Model, State, MAX_NU};
use crate::mpc::{Fallback, SolveStatus, N_SEGMENTS};
use crate::plant::{ContactMode, Plant, PlantSettings};
use crate::robot::{contact_estimate, Robot, RobotOutput, RobotSettings};
use crate::sensing::{Camera, CameraFrame, SensingSettings};
use crate::trajectory::{nominal, Track};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

pub use crate::controller::{ControlOutput, Controller, ControllerKind};

/// An impulsive push: at `time` the slider pose jumps by `offset = [dx, dy, dθ]` (world).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// When [s].
    pub time: f64,
    /// `[dx [m], dy [m], dθ [rad]]`.
    pub offset: [f64; 3],
}

/// How the time a controller takes is charged (model §13, "Compute"): its command takes effect
/// only once computed, and the previous one holds until then.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ComputeCharge {
    /// Not charged: a command takes effect at the instant it was measured for (the paper's
    /// simulations, and the default).
    #[default]
    None,
    /// A fixed charge per step [s] (reproducible runs).
    Fixed(f64),
    /// The measured wall time of each step (what a robot would see on this machine).
    Measured,
}

/// Closed-loop settings. Defaults: the paper's nominal run (model §9) without its length.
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
    /// The robot layer (limits, contact detection, approach); its `period` is set from `rate`.
    pub robot: RobotSettings,
    /// Start with the pusher this far from the face, centred on `p` [m] (0: touching).
    pub pusher_start_gap: f64,
    /// What the controller is given to measure (model §13; default `ideal`: the plant's
    /// measurement at every control instant).
    pub sensing: SensingSettings,
    /// How compute time is charged (default: not at all).
    pub compute: ComputeCharge,
    /// The controller's state estimator (`crate::estimator`); `None` (the default): the
    /// measured state goes to the MPC, with the offset-free observer.
    pub estimator: Option<EstimatorSettings>,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            duration: 10.0,
            rate: 250.0,
            start_offset: [0.0, 0.02, 0.1, 0.0],
            pushes: vec![],
            plant: PlantSettings::default(),
            robot: RobotSettings::default(),
            pusher_start_gap: 0.0,
            sensing: SensingSettings::ideal(),
            compute: ComputeCharge::None,
            estimator: None,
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
        if !(self.pusher_start_gap.is_finite() && (0.0..=0.5).contains(&self.pusher_start_gap)) {
            return Err(SettingsError::Invalid {
                name: "sim.pusher_start_gap",
                value: self.pusher_start_gap,
                reason: "must be in [0, 0.5] m",
            });
        }
        self.robot_settings().validate()?;
        self.sensing.validate(self.rate)?;
        if let Some(e) = &self.estimator {
            e.validate()?;
        }
        if let ComputeCharge::Fixed(c) = self.compute {
            if !(c.is_finite() && (0.0..=1.0).contains(&c)) {
                return Err(SettingsError::Invalid {
                    name: "sim.compute.fixed",
                    value: c,
                    reason: "must be in [0, 1] s",
                });
            }
        }
        self.plant.validate()
    }

    /// The robot settings with the period of `rate`.
    pub fn robot_settings(&self) -> RobotSettings {
        RobotSettings { period: 1.0 / self.rate, ..self.robot }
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
    /// measurement, 3 stop.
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
}

impl Trace {
    fn with_capacity(n: usize, nu: usize, pushes: usize) -> Self {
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

/// What a closed loop needs from a plant: the built-in [`Plant`], or an external engine.
///
/// Poses are `(x, y, θ)` in the world; the pusher pose is its reference point (the point
/// pusher's tip centre, the line pusher's bar centre) and the bar's angle.
pub trait PlantBackend: Send + Sync + std::fmt::Debug {
    /// What the robot measures now: `(slider pose, pusher pose)`, with the plant's noise.
    ///
    /// # Errors
    /// The engine failed.
    fn measure(&mut self) -> Result<(Vector3<f64>, Vector3<f64>), Error>;
    /// Holds the world pusher velocity `cmd = [v_x, v_y, ω]` for `duration` (after the plant's
    /// latency); returns the contact code after it (-1 separated, 0 stick, 1 slide left,
    /// 2 slide right).
    ///
    /// # Errors
    /// The engine failed or rejected the command.
    fn step(&mut self, cmd: &Vector3<f64>, duration: f64) -> Result<i8, Error>;
    /// An impulsive push: the slider's pose jumps by `(dx, dy, dθ)` (world).
    ///
    /// # Errors
    /// The engine failed.
    fn push(&mut self, dx: f64, dy: f64, dtheta: f64) -> Result<(), Error>;
    /// The true slider pose.
    fn slider_pose(&self) -> Vector3<f64>;
    /// The true pusher pose.
    fn pusher_pose(&self) -> Vector3<f64>;
    /// The true gap between pusher and face [m] (negative: penetrating).
    fn gap(&self) -> f64;
    /// A short name (`"builtin"`, `"mujoco"`).
    fn name(&self) -> &'static str;
    /// The engine's time step [s] if it only advances by whole steps (MuJoCo), `0` if it
    /// takes any duration. The runner puts the instants it splits a period at (camera
    /// frames) on this grid.
    fn timestep(&self) -> f64 {
        0.0
    }
}

impl PlantBackend for Plant {
    fn measure(&mut self) -> Result<(Vector3<f64>, Vector3<f64>), Error> {
        Ok((self.measure_pose(), Plant::pusher_pose(self)))
    }

    fn step(&mut self, cmd: &Vector3<f64>, duration: f64) -> Result<i8, Error> {
        let info = Plant::step(self, cmd, duration)?;
        Ok(match info.contact.mode() {
            None => -1,
            Some(m) => m as i8,
        })
    }

    fn push(&mut self, dx: f64, dy: f64, dtheta: f64) -> Result<(), Error> {
        Ok(Plant::push(self, dx, dy, dtheta)?)
    }

    fn slider_pose(&self) -> Vector3<f64> {
        Plant::slider_pose(self)
    }

    fn pusher_pose(&self) -> Vector3<f64> {
        Plant::pusher_pose(self)
    }

    fn gap(&self) -> f64 {
        Plant::gap(self)
    }

    fn name(&self) -> &'static str {
        "builtin"
    }
}

/// The start poses of a run: the slider at `x*(0) + start_offset`, the pusher on the face
/// at `p` and `pusher_start_gap` behind it (bar flush).
pub fn start_poses(model: &Model, track: &Track, settings: &SimSettings) -> (Vector3<f64>, Vector3<f64>) {
    let (xs, _) = nominal(model, track, 0.0);
    let o = settings.start_offset;
    let x0 = State::new(xs[0] + o[0], xs[1] + o[1], xs[2] + o[2], xs[3] + o[3]);
    // The boundary point at s, moved out along -n by the gap.
    let fr = model.slider().frame(x0[3]);
    let gap = settings.pusher_start_gap;
    let b = [fr.r[0] - fr.n[0] * gap, fr.r[1] - fr.n[1] * gap];
    let (s, c) = x0[2].sin_cos();
    let slider = Vector3::new(x0[0], x0[1], x0[2]);
    let heading = if model.slider().shape() == Shape::Polygon { x0[2] + model.slider().face_angle() } else { x0[2] };
    let pusher = Vector3::new(x0[0] + c * b[0] - s * b[1], x0[1] + s * b[0] + c * b[1], heading);
    (slider, pusher)
}

/// A closed-loop run that can be advanced in chunks (for progress reporting).
#[derive(Debug)]
pub struct Sim {
    robot: Robot,
    plant: Box<dyn PlantBackend>,
    track: Track,
    model: Model,
    settings: SimSettings,
    trace: Trace,
    step: usize,
    next_push: usize,
    pushes: Vec<Push>,
    camera: Camera,
    /// The command the plant is holding, and the next one with the time it is ready.
    applied: Vector3<f64>,
    pending: Option<(f64, Vector3<f64>)>,
    /// The controller is computing until then (compute charge).
    busy_until: f64,
    last_out: Option<RobotOutput>,
    deadline_misses: u64,
}

impl Sim {
    /// Builds the built-in plant at the start poses ([`start_poses`]; from
    /// `settings.plant`) and allocates the trace.
    ///
    /// # Errors
    /// Invalid settings, or a start that puts the pusher off the face.
    pub fn new(controller: Controller, track: Track, settings: SimSettings) -> Result<Self, Error> {
        settings.validate()?;
        let mut controller = controller;
        let model = controller.model();
        if settings.plant.pusher.kind != model.kind() {
            return Err(SettingsError::Other {
                name: "sim.plant.pusher.kind",
                reason: "must match the controller's pusher",
            }
            .into());
        }
        if settings.plant.slider.shape != model.slider().shape() {
            return Err(SettingsError::Other {
                name: "sim.plant.slider.shape",
                reason: "must match the controller's slider shape (its contact coordinate differs)",
            }
            .into());
        }
        let (xs, _) = nominal(&model, &track, 0.0);
        let p0 = xs[3] + settings.start_offset[3];
        if p0.abs() > model.p_max() {
            return Err(InputError::OffFace { p: p0, limit: model.p_max() }.into());
        }
        let (slider, pusher) = start_poses(&model, &track, &settings);
        let plant = Plant::with_poses(settings.plant, &slider, &pusher)?;
        Self::with_plant(controller, track, settings, Box::new(plant))
    }

    /// A run on any plant (already placed at its start poses; `settings.plant` is not used
    /// but for its pusher kind).
    ///
    /// # Errors
    /// Invalid settings.
    pub fn with_plant(
        controller: Controller,
        track: Track,
        settings: SimSettings,
        plant: Box<dyn PlantBackend>,
    ) -> Result<Self, Error> {
        settings.validate()?;
        let mut controller = controller;
        let model = controller.model();
        controller.set_estimator(settings.estimator)?;
        let robot = Robot::new(controller, settings.robot_settings())?;
        let mut pushes = settings.pushes.clone();
        pushes.sort_by(|a, b| a.time.total_cmp(&b.time));
        let trace = Trace::with_capacity(settings.steps(), model.nu(), pushes.len());
        let camera = Camera::new(settings.sensing, settings.rate)?;
        Ok(Self {
            robot,
            plant,
            track,
            model,
            settings,
            trace,
            step: 0,
            next_push: 0,
            pushes,
            camera,
            applied: Vector3::zeros(),
            pending: None,
            busy_until: f64::NEG_INFINITY,
            last_out: None,
            deadline_misses: 0,
        })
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
    pub fn controller_kind(&mut self) -> ControllerKind {
        self.robot.controller().kind()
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
    pub fn plant(&self) -> &dyn PlantBackend {
        self.plant.as_ref()
    }

    /// Runs control steps until simulated time `until` (or the end).
    ///
    /// # Errors
    /// Only when the plant fails (the controller answers every finite or non-finite
    /// measurement with a command).
    pub fn advance(&mut self, until: f64) -> Result<(), Error> {
        let period = 1.0 / self.settings.rate;
        let nu = self.model.nu();
        let tip = self.settings.robot.tip_radius;
        while !self.done() && self.time() < until - 1e-12 {
            let t = self.time();
            while self.next_push < self.pushes.len() && self.pushes[self.next_push].time <= t + 1e-12 {
                let p = self.pushes[self.next_push].offset;
                self.plant.push(p[0], p[1], p[2])?;
                self.trace.push_rows.push(self.step);
                self.next_push += 1;
            }
            let (slider_true, pusher_true) = (self.plant.slider_pose(), self.plant.pusher_pose());
            let p_true = contact_estimate(&self.model, tip, &slider_true, &pusher_true).p;
            let x_true = State::new(slider_true[0], slider_true[1], slider_true[2], p_true);
            let busy = self.busy_until > t + 1e-9;
            let (out, deadline) = match (busy, self.last_out) {
                (true, Some(last)) => (RobotOutput { compute_time: 0.0, ..last }, 2u8),
                _ => {
                    let frame = if self.settings.sensing.is_ideal() {
                        let (slider, pusher) = self.plant.measure()?;
                        Some(CameraFrame { time: t, slider, pusher })
                    } else {
                        self.take_frames(t + 1e-9)?;
                        self.camera.deliver(t)
                    };
                    let out = self.robot.step_frame(t, frame.as_ref());
                    let charge = match self.settings.compute {
                        ComputeCharge::None => 0.0,
                        ComputeCharge::Fixed(c) => c,
                        ComputeCharge::Measured => out.compute_time,
                    };
                    self.busy_until = t + charge;
                    self.pending = Some((t + charge, out.command));
                    self.last_out = Some(out);
                    let missed = charge > period + 1e-9;
                    self.deadline_misses += u64::from(missed);
                    (out, u8::from(missed))
                }
            };
            let (slider_meas, frame_time) = match self.robot.last_frame() {
                Some(f) => (f.slider, f.time),
                None => (Vector3::from_element(f64::NAN), f64::NAN),
            };
            let contact = self.hold(t, period)?;
            let (xs, _) = nominal(&self.model, &self.track, t);
            let x_meas = match out.estimate {
                Some(e) => State::new(slider_meas[0], slider_meas[1], slider_meas[2], e.p),
                None => out.state,
            };
            let tr = &mut self.trace;
            tr.t.push(t);
            tr.x.extend_from_slice(x_true.as_slice());
            tr.x_meas.extend_from_slice(x_meas.as_slice());
            tr.frame_time.push(frame_time);
            tr.deadline.push(deadline);
            tr.x_star.extend_from_slice(xs.as_slice());
            tr.command.extend_from_slice(out.command.as_slice());
            tr.pusher.extend_from_slice(self.plant.pusher_pose().as_slice());
            tr.gap.push(self.plant.gap());
            tr.contact.push(contact);
            match out.control {
                Some(c) => {
                    tr.u0.extend_from_slice(&c.u0[..nu]);
                    match c.schedule.and_then(|s| s.labels()) {
                        Some(l) => tr.schedule.extend_from_slice(&l),
                        None => tr.schedule.extend_from_slice(&[255; N_SEGMENTS]),
                    }
                    tr.objective.push(c.objective);
                    tr.status.push(status_code(c.status));
                    tr.fallback.push(match c.fallback {
                        Fallback::None => 0,
                        Fallback::FamilyOfModes(_) => 1,
                        Fallback::SafeStop => 2,
                    });
                    tr.iterations.push(c.iterations);
                    tr.qp_solves.push(c.qp_solves);
                    tr.certified.push(c.certified.map_or(255, u8::from));
                    tr.search_gap.push(c.gap);
                }
                None => {
                    tr.u0.extend_from_slice(&[0.0; MAX_NU][..nu]);
                    tr.schedule.extend_from_slice(&[255; N_SEGMENTS]);
                    tr.objective.push(f64::NAN);
                    tr.status.push(status_code(SolveStatus::Solved));
                    // A stop of the robot layer (controller error) counts as a safe stop.
                    tr.fallback.push(if out.phase == crate::robot::Phase::Stop { 2 } else { 0 });
                    tr.iterations.push(0);
                    tr.qp_solves.push(0);
                    tr.certified.push(255);
                    tr.search_gap.push(f64::NAN);
                }
            }
            tr.compute_time.push(out.compute_time);
            tr.phase.push(out.phase.code());
            tr.limited.push(out.limited);
            tr.disturbance.extend_from_slice(&self.robot.controller().disturbance());
            match self.robot.controller().estimator().map(|e| e.snapshot()) {
                Some(snap) if snap.initialized => {
                    tr.estimate.extend_from_slice(&snap.z.as_slice()[..4]);
                    for i in 0..8 {
                        tr.covariance.push(snap.covariance[(i, i)]);
                    }
                    tr.nis.push(snap.nis);
                }
                _ => {
                    tr.estimate.extend_from_slice(&[f64::NAN; 4]);
                    tr.covariance.extend_from_slice(&[f64::NAN; 8]);
                    tr.nis.push(f64::NAN);
                }
            }
            tr.integral.extend_from_slice(&self.robot.controller().integral());
            self.step += 1;
        }
        Ok(())
    }

    /// Takes the camera frames whose sample time is before `until` (on the plant's grid).
    fn take_frames(&mut self, until: f64) -> Result<(), Error> {
        while self.grid(self.camera.next_sample()) < until {
            let (slider, pusher) = self.plant.measure()?;
            self.camera.take(self.grid(self.camera.next_sample()), &slider, &pusher);
        }
        Ok(())
    }

    /// `t` on the plant's time grid ([`PlantBackend::timestep`]).
    fn grid(&self, t: f64) -> f64 {
        let dt = self.plant.timestep();
        if dt > 0.0 {
            (t / dt).round() * dt
        } else {
            t
        }
    }

    /// Runs the plant from `t` for `period`: it holds the applied command and switches to
    /// the pending one when that is ready (compute charge), stopping at camera frames to take
    /// them; returns the plant's contact code at the end.
    fn hold(&mut self, t: f64, period: f64) -> Result<i8, Error> {
        let ideal = self.settings.sensing.is_ideal();
        // Offsets from `t`, so that a period held whole is stepped for exactly `period`.
        let mut done = 0.0;
        let mut contact = -1;
        loop {
            if let Some((ready, cmd)) = self.pending {
                if self.grid(ready) - t <= done + 1e-9 {
                    self.applied = cmd;
                    self.pending = None;
                }
            }
            if !ideal {
                self.take_frames(t + done + 1e-9)?;
            }
            if period - done <= 1e-9 {
                break;
            }
            let mut next = period;
            if !ideal {
                next = next.min(self.grid(self.camera.next_sample()) - t);
            }
            if let Some((ready, _)) = self.pending {
                next = next.min(self.grid(ready) - t);
            }
            let cmd = self.applied;
            contact = self.plant.step(&cmd, next - done)?;
            done = next;
        }
        Ok(contact)
    }

    /// Control steps that overran their period so far (compute charge).
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Frames the camera took, lost and delivered so far.
    pub fn frame_counts(&self) -> (u64, u64, u64) {
        self.camera.counts()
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
    use crate::mpc::{Mpc, MpcSettings};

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
