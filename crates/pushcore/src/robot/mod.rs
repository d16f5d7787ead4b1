//! A controller a robot can run (model §12): measured poses in, a limited pusher velocity out,
//! and no finite measurement that raises.
//!
//! # Measurement to state
//!
//! A robot measures the slider pose `s = (x, y, θ)` and the pusher pose `P = (p_x, p_y, θ_p)`
//! of its reference point (the tip's centre for a round tip of radius `r_tip`, the bar's
//! centre for the line pusher). In the slider's body frame the contacts sit at
//! `q_c = R(θ)ᵀ (P + R(θ_p)(0, o_c) - s)` (`o = 0` point, `o = ∓d_w/2` line), with gap
//! `g_c = -a/2 - r_tip - q_c.x` (disk: `|q| - r - r_tip`, and `φ = atan2(q.y, -q.x)` for
//! `p`; geometry.rs `locate`). The pusher coordinate is `p = q.y` of the reference point
//! and the gap `g = min_c g_c` (the line pusher is in contact when one end touches and the
//! bar is nearly flush: the MPC's bar-alignment term then closes the other end). It is in
//! contact when `-release_gap <= g <= contact_gap` (1 mm; a deeper "penetration" is a
//! pusher inside or behind the slider), `|p| <= p_max + face_tolerance` and, for the
//! line pusher, the bar is within `max_misalignment` of the face; `p` is then clamped to
//! `[-p_max, p_max]` and `x = [x, y, θ, p]` goes to the MPC.
//!
//! Once in contact, the controller keeps the MPC for up to `release_steps` consecutive
//! measurements that say otherwise (pose noise of 1 mm makes a touching pusher look 1-2 mm
//! away every few steps), and hands back to the approach at once when the gap exceeds
//! `release_gap`.
//!
//! # Approach
//!
//! Separated, off the face or at the start, the pusher goes to the nominal contact point
//! `p_t = clamp(p*(t), ±0.8 p_max)` from outside the slider, in body-frame waypoints:
//! beside or behind the slider it first moves out sideways to `|q.y| = b/2 + clearance`,
//! then along the side to the stand-off line `x = x_c - standoff` (`x_c = -a/2 - r_tip`),
//! then along the face to `p_t`, then straight in at `approach_speed_final` until contact.
//! On the disk the waypoints are polar: radially out to the stand-off circle
//! `|q| = r + r_tip + standoff`, around it the short way to `φ_t`, then in along the normal.
//! `face_tolerance` is an arc length (an angle `face_tolerance / r` on the disk).
//! Transit moves are proportional (gain `approach_gain`) and capped at `approach_speed`. The
//! line pusher's bar turns to the face at the same time (gain `approach_gain`).
//!
//! # Limits
//!
//! Every command, the MPC's and the approach's, is limited in this order: speed
//! `|v| <= speed_limit`, acceleration `|v - v_prev| <= accel_limit * period` (a change
//! vector scaled down, so the direction of the change is kept), and for the line pusher
//! `|ω| <= turn_rate_limit`. Each active limit sets a bit of [`RobotOutput::limited`].
//! With `limit_in_mpc` (off by default) the MPC also knows the acceleration limit: its first
//! command is bounded to `v_prev ± accel_limit * period / √2` per axis (soft rows of the QP),
//! and the learned controller re-plans with a relaxed first segment when its predicted
//! first mode is out of reach. Measured at 2 m/s² (point, learned, built-in plant,
//! half a lap from the nominal start): clipping alone 3.8 mm, with the MPC rows 2.1 mm,
//! unlimited 0.6 mm; the paper's MPC asks for velocity steps the limit forbids either way.
//!
//! # Bad measurements
//!
//! A non-finite time or pose is not used: the previous command is held for up to
//! `hold_steps` steps, then the command ramps down to zero at the acceleration limit. A
//! controller error (which a finite, clamped state should never give) is a safe stop
//! (ramped the same way). Nothing here allocates after construction.
//!
//! # Goal
//!
//! A robot built with a goal task ([`crate::task::GoalTask`], [`Robot::with_task`]) does not
//! run its controller: every `round(rate / planner_rate)` steps it runs the goal planner
//! (model §15) on the latest slider pose and finger position `f_0` at `t_0`, whose reference
//! is the finger's position `p_ref` at the planner's next call, `Δ` later; every step it
//! follows that reference advanced to now along the line from `f_0`,
//! `v = (p_ref - f_0) / Δ + K (f_0 + (p_ref - f_0) min(1, (t - t_0) / Δ) - f)` (`K` the
//! task's `position_gain`, `f` the finger now), through the same limits and bad-measurement
//! handling. (The reference's own velocity is that of its path after the point; advancing
//! along it cuts a transit's corners into the slider.)
//! The phase is the planner's (transit, push, done); done commands zero, and the goal is
//! reached when the planner is done, the pose is within both tolerances and the command
//! sent is zero. A planner that finds no push (the workspace allows none) is a safe stop
//! until it finds one. With `push_tracker = mpc` ([`crate::task::PushTracker`]) a push the
//! MPC can track is driven by a sticking MPC on the pushed face's model instead (one per face,
//! built with the task; the output's `control` is its step), through the same limits.

use crate::controller::{ControlOutput, Controller};
use crate::error::{Error, SettingsError};
use crate::geometry::Shape;
use crate::model::{wrap_angle, Model, PusherKind, State};
use crate::sensing::CameraFrame;
use crate::trajectory::{nominal, Track};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

mod approach;
mod goal;
mod limits;
mod measure;
mod settings;

use crate::task::Task;
use goal::GoalRun;
pub use goal::{controller_for_task, GoalOutput, PlanReply, PlanRequest, PLAN_PATH_MAX};
pub use measure::{contact_estimate, ContactEstimate};
pub use settings::RobotSettings;

/// Bit of [`RobotOutput::limited`]: the speed limit was active.
pub const LIMIT_SPEED: u8 = 1;
/// Bit of [`RobotOutput::limited`]: the acceleration limit was active.
pub const LIMIT_ACCEL: u8 = 2;
/// Bit of [`RobotOutput::limited`]: the turn-rate limit was active.
pub const LIMIT_TURN: u8 = 4;

/// What the robot layer did in a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// In contact: the MPC's command.
    Contact,
    /// Not in contact: approaching the face.
    Approach,
    /// A non-finite measurement: holding or ramping down the previous command.
    BadMeasurement,
    /// The controller failed on a finite state (or the goal planner found no push): ramping
    /// down to zero.
    Stop,
    /// Goal task: the finger moving around the slider to the next push's face.
    Transit,
    /// Goal task: pushing (or sliding along the face to the push's contact point).
    Push,
    /// Goal task: at the goal, the command zero.
    Done,
}

impl Phase {
    /// Code used in traces: 0 contact, 1 approach, 2 bad measurement, 3 stop, 7 transit,
    /// 8 push, 9 done (4-6 are the node's own phases, docs/node.md).
    pub fn code(self) -> u8 {
        match self {
            Phase::Contact => 0,
            Phase::Approach => 1,
            Phase::BadMeasurement => 2,
            Phase::Stop => 3,
            Phase::Transit => 7,
            Phase::Push => 8,
            Phase::Done => 9,
        }
    }

    /// `"contact"`, `"approach"`, `"bad_measurement"`, `"stop"`, `"transit"`, `"push"`,
    /// `"done"`.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Contact => "contact",
            Phase::Approach => "approach",
            Phase::BadMeasurement => "bad_measurement",
            Phase::Stop => "stop",
            Phase::Transit => "transit",
            Phase::Push => "push",
            Phase::Done => "done",
        }
    }
}

/// One step's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotOutput {
    /// The command sent to the robot `[v_x, v_y, ω]` (world), after the limits.
    pub command: Vector3<f64>,
    /// The command before the limits.
    pub raw_command: Vector3<f64>,
    /// What was done.
    pub phase: Phase,
    /// Bits [`LIMIT_SPEED`], [`LIMIT_ACCEL`], [`LIMIT_TURN`] of the limits that acted.
    pub limited: u8,
    /// The state given to the MPC (contact) or estimated (otherwise; `p` unclamped).
    pub state: State,
    /// The measured geometry (`None` on a bad measurement).
    pub estimate: Option<ContactEstimate>,
    /// The MPC's output when it ran (phase `Contact`).
    pub control: Option<ControlOutput>,
    /// This step entered contact (approach handed over to the MPC).
    pub contact_made: bool,
    /// Wall time of the whole step [s].
    pub compute_time: f64,
    /// A goal task's step (`None` with a track, or on a bad measurement or a safe stop).
    pub goal: Option<GoalOutput>,
}

/// The robot layer around a [`Controller`] (module docs).
#[derive(Debug)]
pub struct Robot {
    controller: Controller,
    model: Model,
    track: Track,
    settings: RobotSettings,
    last_command: Vector3<f64>,
    in_contact: bool,
    out_count: u32,
    bad_count: u32,
    last_frame: Option<CameraFrame>,
    step_time: f64,
    /// The goal task (`None`: the controller's track).
    goal: Option<GoalRun>,
}

impl Robot {
    /// Wraps `controller` (its model and track are the robot's).
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(mut controller: Controller, settings: RobotSettings) -> Result<Self, Error> {
        settings.validate()?;
        let model = controller.model();
        let track = controller.track().clone();
        Ok(Self {
            controller,
            model,
            track,
            settings,
            last_command: Vector3::zeros(),
            in_contact: false,
            out_count: 0,
            bad_count: 0,
            last_frame: None,
            step_time: f64::NAN,
            goal: None,
        })
    }

    /// Wraps `controller` with a task: a track (the controller's own: it was built for it)
    /// or a goal pose (module docs, "Goal"; the controller is then not run).
    ///
    /// # Errors
    /// Invalid settings; a track other than the controller's; a goal the planner refuses
    /// (outside the workspace, a line pusher, the disk).
    pub fn with_task(controller: Controller, settings: RobotSettings, task: &Task) -> Result<Self, Error> {
        let mut robot = Self::new(controller, settings)?;
        robot.set_task(task)?;
        Ok(robot)
    }

    /// Switches the task (the node does on a goal message): a goal builds its planner; a
    /// track must be the controller's and goes back to tracking it. The contact state and
    /// last command are kept (the limits ramp from it).
    ///
    /// # Errors
    /// As [`Robot::with_task`]; nothing changes.
    pub fn set_task(&mut self, task: &Task) -> Result<(), SettingsError> {
        task.validate()?;
        match task {
            Task::Track(t) => {
                if t != &self.track {
                    return Err(SettingsError::Other {
                        name: "task.track",
                        reason: "a robot tracks its controller's track; build the controller with this one",
                    });
                }
                self.goal = None;
            }
            Task::Goal(g) => {
                let mpc = self.controller.mpc_mut().settings().clone();
                self.goal = Some(GoalRun::new(*g, &self.model, &self.settings, &mpc)?);
                self.in_contact = false;
            }
        }
        Ok(())
    }

    /// The task: the controller's track, or the goal.
    pub fn task(&self) -> Task {
        match &self.goal {
            Some(g) => Task::Goal(g.task),
            None => Task::Track(self.track.clone()),
        }
    }

    /// The settings.
    pub fn settings(&self) -> &RobotSettings {
        &self.settings
    }

    /// Replaces the settings (validated); the contact state and last command are kept.
    ///
    /// # Errors
    /// Invalid settings (nothing changes).
    pub fn set_settings(&mut self, settings: RobotSettings) -> Result<(), SettingsError> {
        settings.validate()?;
        let goal = match &self.goal {
            // The planner's period and finger follow the settings.
            Some(g) => {
                Some(GoalRun::new(g.task, &self.model, &settings, &self.controller.mpc_mut().settings().clone())?)
            }
            None => None,
        };
        self.settings = settings;
        self.goal = goal;
        Ok(())
    }

    /// The controller.
    pub fn controller(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// The controller's model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Whether the last step was in contact.
    pub fn in_contact(&self) -> bool {
        self.in_contact
    }

    /// The last command sent.
    pub fn last_command(&self) -> Vector3<f64> {
        self.last_command
    }

    /// Forgets the contact state and the last command (e.g. when a new run starts).
    pub fn reset(&mut self) {
        self.last_command = Vector3::zeros();
        self.in_contact = false;
        self.out_count = 0;
        self.bad_count = 0;
        self.last_frame = None;
        if let Some(g) = &mut self.goal {
            g.reset();
        }
    }

    /// One step from a state `x = [x, y, θ, p]`: the pusher is taken to touch the face at
    /// `p` (gap 0, bar flush). An off-face `p` gives an approach, a non-finite one a hold.
    pub fn step_state(&mut self, t: f64, x: &State) -> RobotOutput {
        let slider = Vector3::new(x[0], x[1], x[2]);
        let (s, c) = x[2].sin_cos();
        // The tip's centre: the boundary point moved out along -n by the tip radius.
        let fr = self.model.slider().frame(x[3]);
        let tip = self.settings.tip_radius;
        let b = [fr.r[0] - fr.n[0] * tip, fr.r[1] - fr.n[1] * tip];
        let sl = self.model.slider();
        let heading = if sl.shape() == Shape::Polygon { x[2] + sl.face_angle() } else { x[2] };
        let pusher = Vector3::new(x[0] + c * b[0] - s * b[1], x[1] + s * b[0] + c * b[1], heading);
        self.step(t, &slider, &pusher)
    }

    /// One step from what a camera delivered (model §13): a new frame, or `None` when none
    /// arrived since the last step, when the newest frame is used again (a controller that
    /// ignores a frame's sample time treats an old frame as new). Before the first frame
    /// the step is a bad measurement (hold, then ramp down). Never fails.
    pub fn step_frame(&mut self, t: f64, frame: Option<&CameraFrame>) -> RobotOutput {
        if let Some(f) = frame {
            self.last_frame = Some(*f);
        }
        match self.last_frame {
            Some(f) => self.step_at(t, f.time, &f.slider, &f.pusher),
            None => {
                let nan = Vector3::from_element(f64::NAN);
                self.step(t, &nan, &nan)
            }
        }
    }

    /// The newest frame [`Robot::step_frame`] was given.
    pub fn last_frame(&self) -> Option<&CameraFrame> {
        self.last_frame.as_ref()
    }

    /// One step from measured poses (module docs). Never fails.
    pub fn step(&mut self, t: f64, slider: &Vector3<f64>, pusher: &Vector3<f64>) -> RobotOutput {
        self.step_at(t, t, slider, pusher)
    }

    /// [`Robot::step`] from poses sampled at `t_sample <= t` (the controller's estimator, when
    /// set, predicts them forward to `t`). Never fails.
    pub fn step_at(&mut self, t: f64, t_sample: f64, slider: &Vector3<f64>, pusher: &Vector3<f64>) -> RobotOutput {
        let start = std::time::Instant::now();
        self.step_time = t;
        let finite = t.is_finite() && slider.iter().chain(pusher.iter()).all(|v| v.is_finite());
        if !finite {
            self.bad_count = self.bad_count.saturating_add(1);
            let target = if self.bad_count <= self.settings.hold_steps { self.last_command } else { Vector3::zeros() };
            let x = State::new(f64::NAN, f64::NAN, f64::NAN, f64::NAN);
            return self.finish(target, Phase::BadMeasurement, x, None, None, false, start);
        }
        self.bad_count = 0;
        if let Some(mut run) = self.goal.take() {
            let out = self.step_goal(&mut run, t, slider, pusher, start);
            self.goal = Some(run);
            return out;
        }
        let est = contact_estimate(&self.model, self.settings.tip_radius, slider, pusher);
        let pm = self.model.p_max();
        let on_face = est.p.abs() <= pm + self.face_tolerance_s();
        let aligned = est.misalignment.abs() <= self.settings.max_misalignment;
        // A gap below -release_gap is no contact but a pusher inside or behind the slider.
        let near = est.gap <= self.settings.contact_gap && est.gap >= -self.settings.release_gap;
        let touching = near && on_face && aligned;
        let was = self.in_contact;
        if touching {
            self.out_count = 0;
            self.in_contact = true;
        } else if self.in_contact {
            self.out_count += 1;
            let keep = self.out_count <= self.settings.release_steps
                && est.gap.abs() <= self.settings.release_gap
                && on_face
                && aligned;
            self.in_contact = keep;
            if !keep {
                // Contact lost (a push, a slip off the face): what the observer learnt about
                // the model in contact is stale.
                self.controller.reset_observer();
            }
        }
        let theta = wrap_angle(slider[2]);
        if self.in_contact {
            let x = State::new(slider[0], slider[1], theta, est.p.clamp(-pm, pm));
            let limit = if self.settings.limit_in_mpc {
                // Per axis, so the box's corners stay inside the (round) limit.
                let dv = self.settings.accel_limit * self.settings.period * std::f64::consts::FRAC_1_SQRT_2;
                Some(([self.last_command[0], self.last_command[1]], dv))
            } else {
                None
            };
            self.controller.set_command_limit(limit);
            let t_sample = if t_sample.is_finite() && t_sample <= t { t_sample } else { t };
            match self.controller.step_sampled(t, t_sample, &x) {
                Ok(out) => {
                    let mut cmd = out.command;
                    if self.model.kind() == PusherKind::Line {
                        // Keep the bar flush: the MPC assumes it, a servo drifts.
                        cmd[2] -= self.settings.approach_gain * est.misalignment;
                    }
                    return self.finish(cmd, Phase::Contact, x, Some(est), Some(out), !was, start);
                }
                Err(_) => {
                    self.in_contact = false;
                    return self.finish(Vector3::zeros(), Phase::Stop, x, Some(est), None, false, start);
                }
            }
        }
        let target = self.approach(t, slider, &est);
        let x = State::new(slider[0], slider[1], theta, est.p);
        self.finish(target, Phase::Approach, x, Some(est), None, false, start)
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &mut self,
        raw: Vector3<f64>,
        phase: Phase,
        state: State,
        estimate: Option<ContactEstimate>,
        control: Option<ControlOutput>,
        contact_made: bool,
        start: std::time::Instant,
    ) -> RobotOutput {
        let (command, limited) = self.limit(&raw);
        if phase != Phase::Contact || limited & (LIMIT_SPEED | LIMIT_ACCEL) != 0 {
            // The MPC's observer must not learn from a command that was not its own.
            self.controller.forget_step();
        }
        self.last_command = command;
        if self.step_time.is_finite() {
            // What the estimator predicts with: the command sent, not the MPC's; but the bar's
            // flush-keeping turn is the robot's, not a motion of the contact the model knows
            // (it assumes the bar flush), so the MPC's own turn rate stands for it.
            let mut sent = command;
            if let (Phase::Contact, Some(c)) = (phase, control) {
                if self.model.kind() == PusherKind::Line {
                    sent[2] = c.command[2];
                }
            }
            self.controller.record_sent(self.step_time, &sent, phase == Phase::Contact);
        }
        RobotOutput {
            command,
            raw_command: raw,
            phase,
            limited,
            state,
            estimate,
            control,
            contact_made,
            compute_time: start.elapsed().as_secs_f64(),
            goal: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpc::{Mpc, MpcSettings};

    fn robot(kind: PusherKind) -> Robot {
        let mpc = Mpc::new(Model::paper(kind), Track::paper(), MpcSettings::paper(kind)).unwrap();
        Robot::new(Controller::Fom(mpc), RobotSettings::default()).unwrap()
    }

    #[test]
    fn estimate_matches_the_geometry() {
        let m = Model::paper(PusherKind::Point);
        let slider = Vector3::new(0.1, -0.2, 0.7);
        let (s, c) = 0.7f64.sin_cos();
        // Body point (-0.045 - 0.002, 0.01): 2 mm gap, p = 0.01.
        let (bx, by) = (-0.047, 0.01);
        let pusher = Vector3::new(0.1 + c * bx - s * by, -0.2 + s * bx + c * by, 0.0);
        let e = contact_estimate(&m, 0.0, &slider, &pusher);
        assert!((e.p - 0.01).abs() < 1e-12 && (e.gap - 0.002).abs() < 1e-12, "{e:?}");
        let e = contact_estimate(&m, 0.002, &slider, &pusher);
        assert!(e.gap.abs() < 1e-12);
    }

    #[test]
    fn off_face_far_and_behind_give_approach_commands_within_limits() {
        for kind in [PusherKind::Point, PusherKind::Line] {
            let mut r = robot(kind);
            let slider = Vector3::new(0.0, 0.0, 0.0);
            for pusher in [
                Vector3::new(-0.046, 0.2, 0.0),  // off the face
                Vector3::new(0.08, 0.0, 0.0),    // behind the slider
                Vector3::new(-3.0, 5.0, 1.0),    // far away
                Vector3::new(-0.02, 0.01, 0.0),  // inside (a push moved the slider onto it)
                Vector3::new(-0.0455, 0.0, 2.0), // misaligned bar
            ] {
                r.reset();
                let out = r.step(1.0, &slider, &pusher);
                let expect =
                    if kind == PusherKind::Point && pusher[2] == 2.0 { Phase::Contact } else { Phase::Approach };
                assert_eq!(out.phase, expect, "{kind:?} {pusher:?}");
                assert!(out.command.iter().all(|v| v.is_finite()));
                assert!(out.command.xy().norm() <= 0.2 * 1.0000001);
            }
        }
    }

    #[test]
    fn non_finite_measurements_hold_then_ramp_down() {
        let mut r = robot(PusherKind::Point);
        let x = State::new(0.0, 0.0, 0.0, 0.0);
        for k in 0..50 {
            let _ = r.step_state(k as f64 * 0.004, &x);
        }
        let before = r.last_command();
        assert!(before.norm() > 0.01);
        let nan = Vector3::new(f64::NAN, 0.0, 0.0);
        let out = r.step(0.2, &nan, &nan);
        assert_eq!(out.phase, Phase::BadMeasurement);
        assert_eq!(out.command, before);
        let mut last = out;
        for _ in 0..200 {
            last = r.step(f64::NAN, &nan, &nan);
        }
        assert_eq!(last.command.norm(), 0.0);
    }

    #[test]
    fn limits_hold_on_a_jump() {
        let mut r = robot(PusherKind::Line);
        r.set_settings(RobotSettings { accel_limit: 2.0, ..Default::default() }).unwrap();
        let x = State::new(0.0, 0.05, 0.5, 0.0); // large start error
        let mut prev = Vector3::zeros();
        for k in 0..100 {
            let out = r.step_state(k as f64 * 0.004, &x);
            let dv = (out.command.xy() - prev.xy()).norm();
            assert!(dv <= 2.0 * 0.004 * (1.0 + 1e-9), "step {k}: dv {dv}");
            assert!(out.command.xy().norm() <= 0.2 + 1e-12 && out.command[2].abs() <= 2.0 + 1e-12);
            prev = out.command;
        }
    }

    #[test]
    fn settings_are_checked() {
        let bad = RobotSettings { speed_limit: -1.0, ..Default::default() };
        assert!(bad.validate().is_err());
        assert!(serde_json::from_str::<RobotSettings>(r#"{"speed_lmit": 0.1}"#).is_err());
        let ok: RobotSettings = serde_json::from_str(r#"{"speed_limit": 0.3}"#).unwrap();
        assert!(ok.validate().is_ok());
    }
}

#[cfg(test)]
mod rate_tests {
    use crate::model::{Model, PusherKind, State};
    use crate::mpc::{Mpc, MpcSettings, Schedule, ScheduleSource};
    use crate::trajectory::{nominal, Track};

    #[test]
    fn the_mpc_respects_its_command_rate_rows() {
        for kind in [PusherKind::Point, PusherKind::Line] {
            let model = Model::paper(kind);
            let track = Track::paper();
            let mut mpc = Mpc::new(model, track.clone(), MpcSettings::paper(kind)).unwrap();
            let (xs, _) = nominal(&model, &track, 8.0);
            let x = State::new(xs[0], xs[1] + 0.004, xs[2] + 0.02, xs[3] + 0.003);
            for sched in ["00000000", "10000000", "20000000", "11111111"] {
                let s = Schedule::parse(sched).unwrap();
                mpc.set_command_limit(None);
                let free = mpc.plan(8.0, &x, ScheduleSource::Given(s)).unwrap().command;
                let v_prev = [0.8 * free[0], 0.8 * free[1]];
                mpc.set_command_limit(Some((v_prev, 0.004)));
                let r = mpc.plan(8.0, &x, ScheduleSource::Given(s)).unwrap();
                let (c, ok) = (r.command, r.status.is_ok());
                if ok {
                    let dx = (c[0] - v_prev[0]).abs();
                    let dy = (c[1] - v_prev[1]).abs();
                    assert!(
                        dx < 0.0045 && dy < 0.0045,
                        "{kind:?} {sched}: free {free:?} limited {c:?} prev {v_prev:?}"
                    );
                }
            }
        }
    }
}
