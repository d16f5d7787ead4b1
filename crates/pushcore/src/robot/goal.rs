//! A goal task behind the robot layer (module docs, "Goal"): the planner at its own rate,
//! the finger following its reference between calls.

use super::*;
use crate::controller::ControllerKind;
use crate::error::PlanError;
use crate::goal::{GoalPusher, Pressing, Reference};
use crate::mpc::{Mpc, MpcSettings};
use crate::task::{GoalTask, PushTracker, Task};
use crate::trajectory::PushArc;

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

/// The longest transit path a [`PlanReply`] carries (points past it are dropped: the path is
/// for display, the reference is what the finger follows).
pub const PLAN_PATH_MAX: usize = 32;

/// A planner call asked for by a robot whose planner runs beside its loop
/// ([`Robot::plan_beside`]): what to plan from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanRequest {
    /// The goal it is for ([`Robot::plan_beside`]'s number; a new goal makes older replies
    /// stale).
    pub goal: u64,
    /// The measured slider pose `(x, y, θ)`.
    pub pose: [f64; 3],
    /// The finger's position.
    pub finger: [f64; 2],
    /// The control time of that measurement [s].
    pub t: f64,
}

/// A planner's answer to a [`PlanRequest`] ([`PlanReply::compute`]).
#[derive(Debug, Clone, Copy)]
pub struct PlanReply {
    /// What was asked.
    pub request: PlanRequest,
    /// The reference, or why there is none.
    pub result: Result<Reference, PlanError>,
    /// The transit path's first `path_len` points (world frame).
    pub path: [[f64; 2]; PLAN_PATH_MAX],
    /// How many points of `path` hold.
    pub path_len: usize,
}

impl PlanReply {
    /// Runs `planner` (the copy [`Robot::plan_beside`] gave) on `request`.
    pub fn compute(planner: &mut GoalPusher, request: PlanRequest) -> PlanReply {
        let result = planner.step(request.pose, request.finger);
        let mut path = [[0.0; 2]; PLAN_PATH_MAX];
        let mut path_len = 0;
        for (dst, p) in path.iter_mut().zip(planner.path()) {
            *dst = p;
            path_len += 1;
        }
        PlanReply { request, result, path, path_len }
    }
}

/// Where the planner runs beside the loop: the request waiting to be taken, whether one is
/// out, the last reply's path, and whether a reply came since the last step.
#[derive(Debug, Default)]
struct Beside {
    goal: u64,
    request: Option<PlanRequest>,
    in_flight: bool,
    fresh: bool,
    path: [[f64; 2]; PLAN_PATH_MAX],
    path_len: usize,
}

/// The sticking MPC of one face the planner pushes (module docs, "Goal").
#[derive(Debug)]
struct FaceTracker {
    /// The MPC on the face's model, its track the push under way.
    controller: Controller,
    /// The face's model (the slider pushed on that face).
    model: Model,
}

/// The push the trackers follow: the planner's face and when its arc starts.
#[derive(Debug, Clone, Copy)]
struct Anchor {
    face: usize,
    t0: f64,
}

/// The goal task's state in a robot.
#[derive(Debug)]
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
    /// Per planner face, its MPC (`push_tracker = mpc` on a polygon; `None`: the reference
    /// drives that face's pushes).
    trackers: Vec<Option<FaceTracker>>,
    /// The push the MPC tracks now.
    anchor: Option<Anchor>,
    /// The planner runs beside the loop ([`Robot::plan_beside`]); `None`: in it.
    beside: Option<Beside>,
}

/// The controller a robot builds for `task`: the one asked for on a track; on a goal, which
/// the goal planner drives without it (its pushes have MPCs of their own, one per face), the
/// cheapest (`stick`, which needs no model file).
pub fn controller_for_task(task: Option<&Task>, asked: ControllerKind) -> ControllerKind {
    match task {
        Some(Task::Goal(_)) => ControllerKind::Stick,
        _ => asked,
    }
}

impl GoalRun {
    pub(super) fn new(
        task: GoalTask,
        model: &Model,
        settings: &RobotSettings,
        mpc: &MpcSettings,
    ) -> Result<Self, SettingsError> {
        let every = task.planner_every(1.0 / settings.period);
        let planner = task.planner(model, settings.tip_radius, every as f64 * settings.period)?;
        let trackers = match task.push_tracker {
            PushTracker::Mpc => face_trackers(&planner, model, mpc)?,
            PushTracker::Reference => Vec::new(),
        };
        Ok(Self {
            task,
            planner,
            every,
            since: every,
            reference: None,
            failure: None,
            trackers,
            anchor: None,
            beside: None,
        })
    }

    pub(super) fn reset(&mut self) {
        self.since = self.every;
        self.reference = None;
        self.failure = None;
        self.anchor = None;
        if let Some(b) = &mut self.beside {
            // Replies to requests before the reset are stale.
            *b = Beside { goal: b.goal.wrapping_add(1), ..Default::default() };
        }
    }

    /// The planner at its rate, in the loop or beside it; whether a plan is new this step.
    fn plan(&mut self, t: f64, pose: [f64; 3], finger: [f64; 2]) -> bool {
        if let Some(b) = &mut self.beside {
            if self.since >= self.every && !b.in_flight {
                b.request = Some(PlanRequest { goal: b.goal, pose, finger, t });
                b.in_flight = true;
                self.since = 0;
            }
            self.since += 1;
            return std::mem::take(&mut b.fresh);
        }
        let planned = self.since >= self.every || self.reference.is_none();
        if planned {
            self.since = 0;
            match self.planner.step(pose, finger) {
                Ok(r) => {
                    self.reference = Some((r, finger, t));
                    self.failure = None;
                }
                Err(e) => {
                    self.reference = None;
                    self.failure = Some(e);
                }
            }
        }
        self.since += 1;
        planned
    }

    /// The MPC's command for this step of the push `press` (module docs, "Goal"), or `None`
    /// where the reference drives: no tracker for the face, a push that cannot stick, the
    /// push's last planner period, the finger off the face.
    fn track_push(
        &mut self,
        t: f64,
        press: Option<Pressing>,
        planned: bool,
        slider: &Vector3<f64>,
        pusher: &Vector3<f64>,
        settings: &RobotSettings,
    ) -> Option<(ControlOutput, State, ContactEstimate)> {
        let span = self.every as f64 * settings.period;
        let press = press.filter(|p| p.left > 1.5 * p.speed * span)?;
        let Some(tr) = self.trackers.get_mut(press.face).and_then(Option::as_mut) else {
            self.anchor = None;
            return None;
        };
        let est = contact_estimate(&tr.model, settings.tip_radius, slider, pusher);
        let pm = tr.model.p_max();
        if est.gap > settings.contact_gap || est.gap < -settings.release_gap || est.p.abs() > pm {
            self.anchor = None;
            return None;
        }
        let pose = [slider[0], slider[1], wrap_angle(slider[2])];
        // Each planner call starts the push's arc again from the measured pose (its plan is
        // from there); between calls the MPC tracks it at the control rate.
        let keep = !planned && matches!(&self.anchor, Some(a) if a.face == press.face);
        if !keep {
            let arc = PushArc::sticking(
                &tr.model,
                pose,
                (press.s - 0.5 * tr.model.slider().face_length()).clamp(-pm, pm),
                press.speed,
            )?;
            tr.controller.mpc_mut().set_track(Track::Push(arc)).ok()?;
            // What the observer learnt was about the last arc.
            tr.controller.reset_observer();
            self.anchor = Some(Anchor { face: press.face, t0: t });
        }
        let a = self.anchor?;
        let x = State::new(pose[0], pose[1], pose[2], est.p.clamp(-pm, pm));
        match tr.controller.step(t - a.t0, &x) {
            Ok(out) => Some((out, x, est)),
            Err(_) => {
                self.anchor = None;
                None
            }
        }
    }

    /// The tracker of the last step's push forgets what it planned (the limits changed it).
    fn forget_tracked_step(&mut self) {
        if let Some(a) = self.anchor {
            if let Some(Some(tr)) = self.trackers.get_mut(a.face) {
                tr.controller.forget_step();
            }
        }
    }
}

/// One sticking MPC per planner face that is a face of `model`'s polygon (the same two
/// vertices), on that face's model and the robot's MPC settings.
fn face_trackers(
    planner: &GoalPusher,
    model: &Model,
    mpc: &MpcSettings,
) -> Result<Vec<Option<FaceTracker>>, SettingsError> {
    let slider = model.slider();
    if slider.shape() != Shape::Polygon {
        return Ok(Vec::new());
    }
    let g = planner.geometry();
    let verts = slider.outline(0);
    let n = verts.len();
    let tol = 1e-9 * g.size();
    let same = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) <= tol;
    let mut out = Vec::with_capacity(g.n_faces());
    for k in 0..g.n_faces() {
        let (a, b) = g.face_vertices(k);
        let Some(j) = (0..n).find(|&j| same(verts[j], a) && same(verts[(j + 1) % n], b)) else {
            out.push(None);
            continue;
        };
        let mut sp = *slider.params();
        sp.face = j;
        let Ok(m) = Model::new(sp, *model.pusher()) else {
            out.push(None); // a face too short for the finger's reach
            continue;
        };
        let start = PushArc::sticking(&m, [0.0; 3], 0.0, 0.05).unwrap_or(PushArc {
            start: [0.0; 3],
            twist: [0.0; 3],
            p: 0.0,
            input: [0.0; 2],
        });
        let track = Track::Push(start);
        let x0 = crate::trajectory::nominal(&m, &track, 0.0).0;
        let mut controller = Controller::Stick(Mpc::new(m, track, mpc.clone()).map_err(|_| SettingsError::Other {
            name: "goal.push_tracker",
            reason: "the MPC cannot be built on a face",
        })?);
        // One solve now: the solver's first allocates what later ones reuse.
        let _ = controller.plan(0.0, &x0);
        out.push(Some(FaceTracker { controller, model: m }));
    }
    Ok(out)
}

impl Robot {
    /// One goal step of `run` (the robot's goal, taken out for the step) from finite poses:
    /// the planner at its rate, then the reference followed or the push tracked (module docs,
    /// "Goal"; done: zero).
    pub(super) fn step_goal(
        &mut self,
        run: &mut GoalRun,
        t: f64,
        slider: &Vector3<f64>,
        pusher: &Vector3<f64>,
        start: std::time::Instant,
    ) -> RobotOutput {
        let period = self.settings.period;
        let est = contact_estimate(&self.model, self.settings.tip_radius, slider, pusher);
        let x = State::new(slider[0], slider[1], wrap_angle(slider[2]), est.p);
        let pose = [slider[0], slider[1], slider[2]];
        let finger = [pusher[0], pusher[1]];
        let planned = run.plan(t, pose, finger);
        let g = run.task.goal;
        let error = [(slider[0] - g[0]).hypot(slider[1] - g[1]), wrap_angle(slider[2] - g[2]).abs()];
        let within = error[0] <= run.task.tolerance[0] && error[1] <= run.task.tolerance[1];
        let Some((r, from, t_plan)) = run.reference else {
            // No push keeps the slider in the workspace: a safe stop, the planner tried again
            // at its next call. (Beside the loop: also until its first reply.)
            return self.finish(Vector3::zeros(), Phase::Stop, x, Some(est), None, false, start);
        };
        if r.phase == crate::goal::Phase::Push {
            if let Some((ctl, x, est)) = run.track_push(t, r.push, planned, slider, pusher, &self.settings) {
                let mut out = self.finish(ctl.command, Phase::Push, x, Some(est), Some(ctl), false, start);
                if out.limited & (LIMIT_SPEED | LIMIT_ACCEL) != 0 {
                    run.forget_tracked_step();
                }
                out.goal = Some(GoalOutput { phase: r.phase, reached: false, reference: r, planned, error });
                return out;
            }
        } else {
            run.anchor = None;
        }
        let (raw, phase) = match r.phase {
            crate::goal::Phase::Done => (Vector3::zeros(), Phase::Done),
            p => {
                // The reference advanced to now: along the line from the finger at the call
                // to the reference at the next call, at that line's velocity. (Advancing the
                // reference along its own velocity instead cuts a transit's corners into the
                // slider: the velocity is the path's after the corner.)
                let span = run.every as f64 * period;
                let s = ((t - t_plan) / span).clamp(0.0, 1.0);
                // A reply later than its span (beside the loop) holds the reference's point.
                let ahead = if t - t_plan < span { 1.0 / span } else { 0.0 };
                let k = run.task.position_gain;
                let mut v = [0.0; 2];
                for i in 0..2 {
                    let chord = r.position[i] - from[i];
                    v[i] = chord * ahead + k * (from[i] + s * chord - finger[i]);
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
        self.goal.iter().flat_map(|g| {
            let beside = g.beside.as_ref().map(|b| &b.path[..b.path_len]).unwrap_or(&[]);
            let inline = if g.beside.is_some() { None } else { Some(g.planner.path()) };
            beside.iter().copied().chain(inline.into_iter().flatten())
        })
    }

    /// Runs the goal planner beside the loop from now on (module docs, "Goal"): returns a copy
    /// of the planner, for the thread that runs it, and the goal's number its requests carry.
    /// Every `round(rate / planner_rate)` steps, when no request is out, a step leaves a
    /// [`PlanRequest`] ([`Robot::take_plan_request`]); [`Robot::offer_plan`] hands the reply
    /// back, and the steps after it follow it. `None` without a goal task. A new goal
    /// ([`Robot::set_task`]) plans in the loop again.
    pub fn plan_beside(&mut self) -> Option<(GoalPusher, u64)> {
        let g = self.goal.as_mut()?;
        let goal = g.beside.as_ref().map_or(0, |b| b.goal.wrapping_add(1));
        g.beside = Some(Beside { goal, ..Default::default() });
        g.reference = None;
        g.failure = None;
        g.since = g.every;
        Some((g.planner.clone(), goal))
    }

    /// The planner call the last step asked for (beside the loop), once.
    pub fn take_plan_request(&mut self) -> Option<PlanRequest> {
        self.goal.as_mut()?.beside.as_mut()?.request.take()
    }

    /// Hands a planner's reply to the robot (beside the loop); `false` when it is stale (for
    /// another goal, or from before a reset) or the robot plans in its loop.
    pub fn offer_plan(&mut self, reply: &PlanReply) -> bool {
        let Some(g) = self.goal.as_mut() else { return false };
        let Some(b) = g.beside.as_mut() else { return false };
        if reply.request.goal != b.goal {
            return false;
        }
        b.in_flight = false;
        b.fresh = true;
        b.path = reply.path;
        b.path_len = reply.path_len.min(PLAN_PATH_MAX);
        match reply.result {
            Ok(r) => {
                g.reference = Some((r, reply.request.finger, reply.request.t));
                g.failure = None;
            }
            Err(e) => {
                g.reference = None;
                g.failure = Some(e);
            }
        }
        true
    }

    /// Why the last planner call gave no reference (`None`: it gave one, or no goal task).
    pub fn goal_failure(&self) -> Option<PlanError> {
        self.goal.as_ref().and_then(|g| g.failure)
    }
}
