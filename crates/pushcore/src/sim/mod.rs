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
//!
//! A goal task ([`Sim::with_goal`]) runs the same loop with the robot layer's goal
//! ([`crate::task::GoalTask`]): the slider starts at a given pose and the finger at a given
//! point or touching a face; the run ends when the goal is reached ([`Trace::goal_reached`])
//! or at `duration`. Its rows' `x_star` is the goal pose (`p` NaN), `phase` the planner's
//! (transit, push, done) and `contact` the plant's contact after each period, so a transit
//! that touches the slider shows.

use crate::error::{Error, InputError, SettingsError};
use crate::estimator::EstimatorSettings;
use crate::geometry::Shape;
use crate::model::{Mode, Model, State, MAX_NU};
use crate::mpc::{Fallback, SolveStatus, N_SEGMENTS};
use crate::plant::{ContactMode, Plant, PlantSettings};
use crate::robot::{contact_estimate, Robot, RobotOutput, RobotSettings};
use crate::sensing::{Camera, CameraFrame, SensingSettings};
use crate::task::{GoalTask, Task};
use crate::trajectory::{nominal, Track};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

mod backend;
mod settings;
mod trace;

pub use backend::{goal_start_poses, start_poses, PlantBackend};
pub use settings::{ComputeCharge, GoalStart, Push, SimSettings};
use trace::status_code;
pub use trace::{contact_code, Trace};

pub use crate::controller::{ControlOutput, Controller, ControllerKind};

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
    /// The goal pose of a goal task.
    goal: Option<[f64; 3]>,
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
        Self::assemble(controller, track, None, settings, plant)
    }

    /// A goal task on the built-in plant: the slider at `start.slider`, the finger at
    /// `start.pusher` or touching the middle of face `start.face` ([`goal_start_poses`]).
    /// The run ends when the goal is reached or at `settings.duration`.
    ///
    /// # Errors
    /// Invalid settings, a goal the planner refuses (outside the workspace, a line pusher,
    /// the disk), the rectangle (the built-in plant models contact on its pushed face only:
    /// give the square as a polygon), a finger that starts inside the slider.
    pub fn with_goal(
        controller: Controller,
        goal: GoalTask,
        start: GoalStart,
        settings: SimSettings,
    ) -> Result<Self, Error> {
        settings.validate()?;
        let mut controller = controller;
        let model = controller.model();
        if settings.plant.pusher.kind != model.kind() || settings.plant.slider.shape != model.slider().shape() {
            return Err(SettingsError::Other {
                name: "sim.plant",
                reason: "the plant's pusher and slider shape must be the controller's",
            }
            .into());
        }
        if model.slider().shape() == Shape::Rectangle {
            return Err(SettingsError::Other {
                name: "sim.plant.slider.shape",
                reason: "the built-in plant touches the rectangle on its pushed face only; give the square as a \
                         polygon for a goal task",
            }
            .into());
        }
        let (slider, pusher) = goal_start_poses(&model, settings.robot.tip_radius, &start)?;
        let plant = Plant::with_poses(settings.plant, &slider, &pusher)?;
        let track = controller.track().clone();
        Self::assemble(controller, track, Some(goal), settings, Box::new(plant))
    }

    /// A goal task on any plant (already placed at its start poses), as [`Sim::with_goal`].
    ///
    /// # Errors
    /// Invalid settings, a goal the planner refuses.
    pub fn with_plant_goal(
        controller: Controller,
        goal: GoalTask,
        settings: SimSettings,
        plant: Box<dyn PlantBackend>,
    ) -> Result<Self, Error> {
        let mut controller = controller;
        let track = controller.track().clone();
        Self::assemble(controller, track, Some(goal), settings, plant)
    }

    fn assemble(
        controller: Controller,
        track: Track,
        goal: Option<GoalTask>,
        settings: SimSettings,
        plant: Box<dyn PlantBackend>,
    ) -> Result<Self, Error> {
        settings.validate()?;
        let mut controller = controller;
        let model = controller.model();
        controller.set_estimator(settings.estimator)?;
        let robot = match &goal {
            None => Robot::new(controller, settings.robot_settings())?,
            Some(g) => Robot::with_task(controller, settings.robot_settings(), &Task::Goal(*g))?,
        };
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
            goal: goal.map(|g| g.goal),
        })
    }

    /// Whether the run is complete: its duration, or a goal task's goal reached.
    pub fn done(&self) -> bool {
        self.step >= self.settings.steps() || self.trace.goal_reached.is_some()
    }

    /// The robot layer (its task, its goal planner's path).
    pub fn robot(&self) -> &Robot {
        &self.robot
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
            let xs = match self.goal {
                Some(g) => State::new(g[0], g[1], g[2], f64::NAN),
                None => nominal(&self.model, &self.track, t).0,
            };
            if out.goal.is_some_and(|g| g.reached) {
                self.trace.goal_reached = Some(self.step);
            }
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
