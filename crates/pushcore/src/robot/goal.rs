//! A goal task behind the robot layer (module docs, "Goal"): the planner at its own rate,
//! the finger following its reference between calls.

use super::*;
use crate::controller::ControllerKind;
use crate::error::PlanError;
use crate::goal::{GoalPusher, Reference};
use crate::task::{GoalTask, Task};

/// What a goal step did: the planner's phase and reference, whether the goal is reached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalOutput {
    /// The planner's phase (transit, push, done) of the reference followed.
    pub phase: crate::goal::Phase,
    /// The planner is done, the pose is within both tolerances and the command is zero.
    pub reached: bool,
    /// The reference followed (the finger's position and velocity at the planner's next
    /// call, and the plan; [`Robot::goal_path`] is its transit path).
    pub reference: Reference,
    /// The planner ran in this step (the others follow its last reference).
    pub planned: bool,
    /// `(|Δ(x, y)| [m], |wrap(Δθ)| [rad])` of the measured pose from the goal.
    pub error: [f64; 2],
}

/// The goal task's state in a robot.
#[derive(Debug, Clone)]
pub(super) struct GoalRun {
    pub(super) task: GoalTask,
    pub(super) planner: GoalPusher,
    /// Control steps per planner call.
    every: usize,
    /// Control steps since the planner last ran (`every` or more: it runs now).
    since: usize,
    /// The reference followed, the finger's position at the call that gave it and the
    /// time of that call.
    reference: Option<(Reference, [f64; 2], f64)>,
    /// Why the last planner call gave no reference.
    pub(super) failure: Option<PlanError>,
}

/// The controller a robot builds for `task`: the one asked for on a track; on a goal, which
/// the goal planner drives without it, the cheapest (`stick`, which needs no model file).
pub fn controller_for_task(task: Option<&Task>, asked: ControllerKind) -> ControllerKind {
    match task {
        Some(Task::Goal(_)) => ControllerKind::Stick,
        _ => asked,
    }
}

impl GoalRun {
    pub(super) fn new(task: GoalTask, model: &Model, settings: &RobotSettings) -> Result<Self, SettingsError> {
        let every = task.planner_every(1.0 / settings.period);
        let planner = task.planner(model, settings.tip_radius, every as f64 * settings.period)?;
        Ok(Self { task, planner, every, since: every, reference: None, failure: None })
    }

    pub(super) fn reset(&mut self) {
        self.since = self.every;
        self.reference = None;
        self.failure = None;
    }
}

impl Robot {
    /// One goal step from finite poses: the planner at its rate, then the reference
    /// followed (module docs, "Goal"; done: zero).
    pub(super) fn step_goal(
        &mut self,
        t: f64,
        slider: &Vector3<f64>,
        pusher: &Vector3<f64>,
        start: std::time::Instant,
    ) -> RobotOutput {
        let period = self.settings.period;
        let est = contact_estimate(&self.model, self.settings.tip_radius, slider, pusher);
        let x = State::new(slider[0], slider[1], wrap_angle(slider[2]), est.p);
        let run = self.goal.as_mut().expect("a goal step has a goal");
        let pose = [slider[0], slider[1], slider[2]];
        let finger = [pusher[0], pusher[1]];
        let planned = run.since >= run.every || run.reference.is_none();
        if planned {
            run.since = 0;
            match run.planner.step(pose, finger) {
                Ok(r) => {
                    run.reference = Some((r, finger, t));
                    run.failure = None;
                }
                Err(e) => {
                    run.reference = None;
                    run.failure = Some(e);
                }
            }
        }
        run.since += 1;
        let g = run.task.goal;
        let error = [(slider[0] - g[0]).hypot(slider[1] - g[1]), wrap_angle(slider[2] - g[2]).abs()];
        let within = error[0] <= run.task.tolerance[0] && error[1] <= run.task.tolerance[1];
        let Some((r, from, t_plan)) = run.reference else {
            // No push keeps the slider in the workspace: a safe stop, the planner tried again
            // at its next call.
            return self.finish(Vector3::zeros(), Phase::Stop, x, Some(est), None, false, start);
        };
        let (raw, phase) = match r.phase {
            crate::goal::Phase::Done => (Vector3::zeros(), Phase::Done),
            p => {
                // The reference advanced to now: along the line from the finger at the call
                // to the reference at the next call, at that line's velocity. (Advancing the
                // reference along its own velocity instead cuts a transit's corners into the
                // slider: the velocity is the path's after the corner.)
                let span = run.every as f64 * period;
                let s = ((t - t_plan) / span).clamp(0.0, 1.0);
                let k = run.task.position_gain;
                let mut v = [0.0; 2];
                for i in 0..2 {
                    let chord = r.position[i] - from[i];
                    v[i] = chord / span + k * (from[i] + s * chord - finger[i]);
                }
                let phase = if p == crate::goal::Phase::Push { Phase::Push } else { Phase::Transit };
                (Vector3::new(v[0], v[1], 0.0), phase)
            }
        };
        let mut out = self.finish(raw, phase, x, Some(est), None, false, start);
        let reached = phase == Phase::Done && within && out.command == Vector3::zeros();
        out.goal = Some(GoalOutput { phase: r.phase, reached, reference: r, planned, error });
        out
    }

    /// The goal task, if the robot has one.
    pub fn goal_task(&self) -> Option<&GoalTask> {
        self.goal.as_ref().map(|g| &g.task)
    }

    /// The goal planner, if the robot has a goal task.
    pub fn goal_planner(&self) -> Option<&GoalPusher> {
        self.goal.as_ref().map(|g| &g.planner)
    }

    /// The last planner call's transit path (world frame; empty unless in transit, or
    /// without a goal task).
    pub fn goal_path(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.goal.iter().flat_map(|g| g.planner.path())
    }

    /// Why the last planner call gave no reference (`None`: it gave one, or no goal task).
    pub fn goal_failure(&self) -> Option<PlanError> {
        self.goal.as_ref().and_then(|g| g.failure)
    }
}
