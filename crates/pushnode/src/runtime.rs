//! One period of the node, without transport or clock: the newest measurement in, a command
//! out, with the measurement watchdog and the acquisition of the track's time origin. The
//! loop in `main.rs` paces it; tests drive it with made-up times.
//!
//! # Time
//!
//! The node runs on its clock (`now`); the nominal trajectory on track time
//! `t = now - origin`. On acquisition (the first measurement, or the first after the
//! measurements were stale for `reacquire_after`) the origin is set so that the measured
//! slider sits where the nominal path is nearest to it (position, plus 2 cm per radian of
//! heading so the 8-track's crossing is told apart), searched over the first lap: a fresh
//! node starts a run from where the slider is, a restarted node picks the run up where the
//! slider is, a restarted plant starts over. The measurement's stamp maps to track time the
//! same way, so the estimator compensates the latency (model §13).
//!
//! # Watchdog
//!
//! Measurements are stale when none arrived for `stale_after` (default 1.75 periods when
//! they come at the control rate; 2.5 mean inter-arrival times when they come slower, so a
//! lost frame does not trip it). Stale, the node ramps its last
//! command down to zero over `ramp_steps` periods (phase `stale`), then commands zero
//! (`stopped`) and says so; at the default that is zero within 3 periods of the last
//! measurement. Fresh measurements resume the controller (after a re-acquisition when the
//! gap was long). Past the end of the run it ramps down the same way and stops (`stopped`).
//!
//! Duplicated (same sequence number and stamp) and out-of-order (older stamp) measurements
//! are ignored and counted; a measurement with an invalid flag carries NaN poses, which the
//! robot layer holds and then ramps down (model §12). Nothing here allocates after `new`
//! but Clarabel, once per QP solve (`crates/pushcore/tests/alloc.rs` measures its share).
//!
//! # Goals
//!
//! A goal message ([`crate::wire::Goal`]) switches the robot layer to a goal task
//! ([`Node::apply_goal`]: the configured goal task with the message's pose and tolerances;
//! building its planner allocates, once per goal) and a clear goes back to the track, the
//! origin acquired again at the next measurement (the slider is wherever the goal left it).
//! A goal the task or its planner refuses changes nothing. The phases are then the robot
//! layer's transit, push and done (codes 7-9).

use crate::wire::{
    Command, Goal, Measurement, GOAL_CLEAR, GOAL_SET, NO_MODE, PUSHER_VALID, SCHEDULE_LEN, SLIDER_VALID,
};
use nalgebra::Vector3;
use pushcore::robot::{GoalOutput, Robot};
use pushcore::sensing::CameraFrame;
use pushcore::task::{GoalTask, Task};
use pushcore::trajectory::{nominal, Track};
use pushcore::Model;
use serde::{Deserialize, Serialize};

/// Phase codes beyond the robot layer's 0-3 (docs/node.md).
pub const PHASE_STALE: u32 = 4;
/// Commanding zero: stale measurements or the run's end.
pub const PHASE_STOPPED: u32 = 5;
/// No measurement yet.
pub const PHASE_WAITING: u32 = 6;

/// Names of the phase codes 0-9 (7-9: the robot layer's goal phases).
pub const PHASE_NAMES: [&str; 10] =
    ["contact", "approach", "bad_measurement", "stop", "stale", "stopped", "waiting", "transit", "push", "done"];

/// Watchdog settings (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WatchdogSettings {
    /// Measurements are stale after this long without one [s] (`None`: module docs).
    pub stale_after: Option<f64>,
    /// Periods over which a stale node ramps its command to zero.
    pub ramp_steps: u32,
    /// A gap this long re-acquires the track's time origin [s].
    pub reacquire_after: f64,
}

impl Default for WatchdogSettings {
    fn default() -> Self {
        Self { stale_after: None, ramp_steps: 1, reacquire_after: 0.25 }
    }
}

/// A measurement as the transport stored it: decoded, with the node-clock time it arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Incoming {
    /// The message.
    pub m: Measurement,
    /// Arrival on the node's clock [s].
    pub arrival: f64,
}

/// How a measurement relates to the one before it (one rule for the transport's inbox,
/// between arrivals within a period, and for the step, against the one it used last).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// Newer by stamp, or any after a silence longer than `reacquire_after` (the sender may
    /// have restarted its clock).
    New,
    /// The same sequence number and stamp.
    Duplicate,
    /// Not newer by stamp, within `reacquire_after` of the previous arrival.
    Old,
}

impl Incoming {
    /// How `self` relates to `prev` (see [`Order`]).
    pub fn order_after(&self, prev: &Incoming, reacquire_after: f64) -> Order {
        if self.m.seq == prev.m.seq && self.m.stamp.to_bits() == prev.m.stamp.to_bits() {
            Order::Duplicate
        } else if self.m.stamp <= prev.m.stamp && self.arrival - prev.arrival <= reacquire_after {
            Order::Old
        } else {
            Order::New
        }
    }
}

/// Counters of the measurement stream and of what the node did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Counters {
    /// Measurements stepped with.
    pub used: u64,
    /// Same sequence number and stamp as the last one: ignored.
    pub duplicates: u64,
    /// Older stamp than the last one used: ignored.
    pub out_of_order: u64,
    /// Times the measurements went stale.
    pub stale_events: u64,
    /// Times the origin was (re-)acquired.
    pub acquisitions: u64,
    /// Periods in each phase code 0-9.
    pub phases: [u64; 10],
    /// Longest time from the last measurement's arrival to the first stale command [s].
    pub stale_reaction_max: f64,
    /// Longest time from the last measurement's arrival to the zero command [s].
    pub stop_reaction_max: f64,
}

/// What one period produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// The command to publish (`sent` is filled in by the publisher).
    pub command: Command,
    /// Track time [s] (NaN before acquisition).
    pub t: f64,
    /// Measured slider pose used (NaN when none).
    pub slider: [f64; 3],
    /// Measured pusher pose used.
    pub pusher: [f64; 3],
    /// Nominal slider pose at `t`.
    pub nominal: [f64; 3],
    /// Position error of the measured slider against the nominal [m] (NaN: none).
    pub error: f64,
    /// Arrival time of the measurement used (NaN: none new this period).
    pub arrival: f64,
    /// The run is over and the command is zero.
    pub finished: bool,
    /// QPs the controller solved (Clarabel allocates once per solve, nothing else does).
    pub qp_solves: u32,
    /// The exact search's certificate (`None`: no search this period).
    pub certified: Option<bool>,
    /// Its proven relative gap (NaN: no search).
    pub gap: f64,
    /// The goal task's step (`None`: tracking, or no goal step this period).
    pub goal: Option<GoalOutput>,
}

/// The goal task a goal message asks for: `template` (the node's configured goal task) with
/// the message's pose and its non-zero tolerances; `None` for a clear.
///
/// # Errors
/// An unknown action, a non-finite pose, a negative or non-finite tolerance, a goal the task
/// refuses (outside the workspace); the reason, for the log and the status.
pub fn goal_task(msg: &Goal, template: &GoalTask) -> Result<Option<GoalTask>, String> {
    match msg.action {
        GOAL_CLEAR => return Ok(None),
        GOAL_SET => {}
        a => return Err(format!("unknown action {a} (0 clear, 1 goal)")),
    }
    if msg.tolerance.iter().any(|t| !(t.is_finite() && *t >= 0.0)) {
        return Err(format!("tolerance {:?}: must be finite and >= 0 (0: the configured one)", msg.tolerance));
    }
    let mut task = GoalTask { goal: msg.goal, ..*template };
    for (dst, src) in task.tolerance.iter_mut().zip(msg.tolerance) {
        if src > 0.0 {
            *dst = src;
        }
    }
    task.validate().map_err(|e| e.to_string())?;
    Ok(Some(task))
}

/// The node's state between periods.
pub struct Node {
    robot: Robot,
    model: Model,
    track: Track,
    watchdog: WatchdogSettings,
    period: f64,
    duration: f64,
    /// Nominal slider positions over the first lap, every `path_dt` (for acquisition).
    path: Vec<[f64; 3]>,
    path_dt: f64,
    origin: f64,
    last: Option<Incoming>,
    last_arrival: f64,
    interval: f64,
    stale: bool,
    stale_start_cmd: Vector3<f64>,
    stale_steps: u32,
    sent: Vector3<f64>,
    seq: u32,
    misses: u32,
    /// Acquire the origin again at the next measurement (back from a goal).
    reacquire_next: bool,
    /// The counters.
    pub counters: Counters,
}

impl Node {
    /// A node around `robot` stepping every `period` seconds; the run ends at track time
    /// `duration` (infinite: never).
    pub fn new(robot: Robot, track: Track, period: f64, duration: f64, watchdog: WatchdogSettings) -> Self {
        let model = *robot.model();
        let lap = track.period().unwrap_or_else(|| track.duration()).min(duration).max(period);
        let path_dt = 0.005;
        let n = (lap / path_dt).ceil() as usize + 1;
        let path = (0..n)
            .map(|k| {
                let (x, _) = nominal(&model, &track, k as f64 * path_dt);
                [x[0], x[1], x[2]]
            })
            .collect();
        Self {
            robot,
            model,
            track,
            watchdog,
            period,
            duration,
            path,
            path_dt,
            origin: f64::NAN,
            last: None,
            last_arrival: f64::NAN,
            interval: f64::NAN,
            stale: false,
            stale_start_cmd: Vector3::zeros(),
            stale_steps: 0,
            sent: Vector3::zeros(),
            seq: 0,
            misses: 0,
            reacquire_next: false,
            counters: Counters::default(),
        }
    }

    /// The nominal path sampled for acquisition (also drawn by the live view).
    pub fn path(&self) -> &[[f64; 3]] {
        &self.path
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Applies a goal message (module docs, "Goals"): a goal task from `template` with the
    /// message's pose and tolerances, or a clear back to the track. Returns the task now run.
    ///
    /// # Errors
    /// The reason the goal was refused ([`goal_task`], or its planner: a slider that would
    /// leave the workspace, a line pusher, the disk); the task is then unchanged.
    pub fn apply_goal(&mut self, msg: &Goal, template: &GoalTask) -> Result<Option<GoalTask>, String> {
        match goal_task(msg, template)? {
            Some(g) => {
                self.robot.set_task(&Task::Goal(g)).map_err(|e| e.to_string())?;
                Ok(Some(g))
            }
            None => {
                if self.robot.goal_task().is_some() {
                    self.robot.set_task(&Task::Track(self.track.clone())).map_err(|e| e.to_string())?;
                    self.reacquire_next = true;
                }
                Ok(None)
            }
        }
    }

    /// The goal task run now (`None`: the track).
    pub fn goal_task(&self) -> Option<&GoalTask> {
        self.robot.goal_task()
    }

    /// The goal planner's outline of the slider (counter-clockwise, body frame; its faces are
    /// the plans' `face` indices), empty without a goal task.
    pub fn goal_outline(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.robot.goal_planner().into_iter().flat_map(|p| p.geometry().vertices())
    }

    /// The robot layer (the node's goal planner thread hands it its replies).
    pub fn robot_mut(&mut self) -> &mut Robot {
        &mut self.robot
    }

    /// The last planner call's transit path (world; empty unless in transit).
    pub fn goal_path(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.robot.goal_path()
    }

    /// Records a deadline miss (it goes into the next commands).
    pub fn note_miss(&mut self) {
        self.misses = self.misses.saturating_add(1);
    }

    /// The stale threshold in use [s].
    pub fn stale_after(&self) -> f64 {
        self.watchdog.stale_after.unwrap_or_else(|| {
            // A camera at the control rate: stale after 1.75 periods (zero within 3). A slower
            // one: after 2.5 frame intervals, so one lost frame does not trip it.
            let base = 1.75 * self.period;
            if self.interval.is_finite() && self.interval > 1.2 * self.period {
                2.5 * self.interval
            } else {
                base
            }
        })
    }

    /// Track time of the nominal point nearest to `slider` over the first lap.
    fn project(&self, slider: &[f64; 3]) -> f64 {
        let mut best = (f64::INFINITY, 0.0);
        for (k, p) in self.path.iter().enumerate() {
            let dth = pushcore::model::wrap_angle(slider[2] - p[2]);
            let d = (slider[0] - p[0]).powi(2) + (slider[1] - p[1]).powi(2) + (0.02 * dth).powi(2);
            if d < best.0 {
                best = (d, k as f64 * self.path_dt);
            }
        }
        best.1
    }

    /// A new measurement, or why not (counted).
    fn accept(&mut self, newest: Option<Incoming>) -> Option<Incoming> {
        let inc = newest?;
        if let Some(prev) = self.last {
            match inc.order_after(&prev, self.watchdog.reacquire_after) {
                Order::New => {}
                Order::Duplicate => {
                    // The inbox holds its newest until a newer one comes: the same arrival
                    // read again next period is not a duplicate message.
                    if inc.arrival != prev.arrival {
                        self.counters.duplicates += 1;
                    }
                    return None;
                }
                Order::Old => {
                    self.counters.out_of_order += 1;
                    return None;
                }
            }
        }
        Some(inc)
    }

    /// One period at node time `now` with the newest stored measurement.
    pub fn step(&mut self, now: f64, newest: Option<Incoming>) -> StepRecord {
        let fresh = self.accept(newest);
        let mut reacquire = self.last.is_none() || self.reacquire_next;
        if let Some(inc) = fresh {
            if let Some(prev) = self.last {
                let dt = inc.arrival - prev.arrival;
                if dt > self.watchdog.reacquire_after {
                    reacquire = true;
                } else if dt > 0.0 && dt < self.stale_after() {
                    // Exponential average of the inter-arrival time, for the stale threshold.
                    self.interval = if self.interval.is_finite() { 0.95 * self.interval + 0.05 * dt } else { dt };
                }
            }
            self.last = Some(inc);
            self.last_arrival = inc.arrival;
            self.counters.used += 1;
        }
        let Some(cur) = self.last else {
            return self.record(Vector3::zeros(), PHASE_WAITING, 0, None, f64::NAN, f64::NAN);
        };
        if fresh.is_some() && reacquire {
            let slider = cur.m.slider;
            let t_meas = if slider.iter().all(|v| v.is_finite()) { self.project(&slider) } else { 0.0 };
            self.origin = cur.m.stamp - t_meas;
            self.robot.reset();
            self.robot.controller().reset_observer();
            self.counters.acquisitions += 1;
            self.stale = false;
            self.reacquire_next = false;
        }
        let t = now - self.origin;
        let age = now - self.last_arrival;
        let finished = t > self.duration;
        if age > self.stale_after() || finished || !t.is_finite() {
            if !self.stale {
                self.stale = true;
                self.stale_start_cmd = self.sent;
                self.stale_steps = 0;
                if !finished {
                    self.counters.stale_events += 1;
                    self.counters.stale_reaction_max = self.counters.stale_reaction_max.max(age);
                }
            }
            self.stale_steps += 1;
            let n = self.watchdog.ramp_steps;
            let k = self.stale_steps.min(n + 1);
            let cmd = self.stale_start_cmd * (1.0 - k as f64 / (n + 1) as f64);
            let phase = if k > n { PHASE_STOPPED } else { PHASE_STALE };
            if self.stale_steps == n + 1 && !finished {
                self.counters.stop_reaction_max = self.counters.stop_reaction_max.max(age);
            }
            let mut r = self.record(cmd, phase, 0, None, t, fresh.map_or(f64::NAN, |i| i.arrival));
            r.finished = finished && k > n;
            return r;
        }
        if self.stale {
            // Fresh again after a short gap: what the observer learnt during it is stale.
            self.stale = false;
            self.robot.controller().reset_observer();
        }
        let m = cur.m;
        let nan = [f64::NAN; 3];
        let slider = if m.flags & SLIDER_VALID != 0 { m.slider } else { nan };
        let pusher = if m.flags & PUSHER_VALID != 0 { m.pusher } else { nan };
        let frame = CameraFrame {
            time: m.stamp - self.origin,
            slider: Vector3::from_column_slice(&slider),
            pusher: Vector3::from_column_slice(&pusher),
        };
        let out = self.robot.step_frame(t, fresh.map(|_| &frame));
        let mut schedule = [NO_MODE; SCHEDULE_LEN];
        if let Some(s) = out.control.and_then(|c| c.schedule) {
            for (dst, src) in schedule.iter_mut().zip(s.modes().iter()) {
                *dst = src.map_or(NO_MODE, |md| md as u8);
            }
        }
        let mut r = self.record(
            out.command,
            u32::from(out.phase.code()),
            u32::from(out.limited),
            Some(&out),
            t,
            fresh.map_or(f64::NAN, |i| i.arrival),
        );
        r.command.schedule = schedule;
        r.slider = slider;
        r.pusher = pusher;
        r.goal = out.goal;
        r.error = if out.goal.is_some() {
            // The nominal is not what a goal task follows.
            f64::NAN
        } else {
            (slider[0] - r.nominal[0]).hypot(slider[1] - r.nominal[1])
        };
        r
    }

    fn record(
        &mut self,
        cmd: Vector3<f64>,
        phase: u32,
        limited: u32,
        out: Option<&pushcore::robot::RobotOutput>,
        t: f64,
        arrival: f64,
    ) -> StepRecord {
        self.sent = cmd;
        self.seq = self.seq.wrapping_add(1);
        self.counters.phases[(phase as usize).min(PHASE_NAMES.len() - 1)] += 1;
        let nominal = if t.is_finite() {
            let (x, _) = nominal(&self.model, &self.track, t.clamp(0.0, self.duration.min(1e9)));
            [x[0], x[1], x[2]]
        } else {
            [f64::NAN; 3]
        };
        StepRecord {
            command: Command {
                seq: self.seq,
                stamp: self.last.map_or(f64::NAN, |i| i.m.stamp),
                sent: f64::NAN,
                track_time: t,
                velocity: [cmd[0], cmd[1], cmd[2]],
                compute_time: out.map_or(0.0, |o| o.compute_time),
                phase,
                limited,
                misses: self.misses,
                schedule: [NO_MODE; SCHEDULE_LEN],
            },
            t,
            slider: [f64::NAN; 3],
            pusher: [f64::NAN; 3],
            nominal,
            error: f64::NAN,
            arrival,
            finished: false,
            qp_solves: out.and_then(|o| o.control).map_or(0, |c| c.qp_solves),
            certified: out.and_then(|o| o.control).and_then(|c| c.certified),
            gap: out.and_then(|o| o.control).map_or(f64::NAN, |c| c.gap),
            goal: None,
        }
    }

    /// Whether the robot layer is in contact.
    pub fn in_contact(&self) -> bool {
        self.robot.in_contact()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pushcore::controller::{ControllerKind, ControllerSpec};
    use pushcore::robot::RobotSettings;

    const P: f64 = 0.004;

    fn node(duration: f64) -> Node {
        let spec = ControllerSpec { kind: ControllerKind::Fom, ..Default::default() };
        let (ctrl, _) = spec.build().expect("fom builds");
        let robot = Robot::new(ctrl, RobotSettings { period: P, ..Default::default() }).expect("robot");
        Node::new(robot, Track::paper(), P, duration, WatchdogSettings::default())
    }

    /// A measurement of the slider at the nominal pose at track time `t`, stamped when it
    /// arrives, the pusher touching its face.
    fn at(n: &Node, seq: u32, t: f64, arrival: f64) -> Incoming {
        let (x, _) = nominal(n.model(), &Track::paper(), t);
        let (s, c) = x[2].sin_cos();
        let back = -0.045 - 0.0;
        let pusher = [x[0] + c * back - s * x[3], x[1] + s * back + c * x[3], x[2]];
        Incoming { m: Measurement { seq, stamp: arrival, slider: [x[0], x[1], x[2]], pusher, flags: 3 }, arrival }
    }

    #[test]
    fn waits_then_acquires_the_origin_where_the_slider_is() {
        let mut n = node(f64::INFINITY);
        let r = n.step(10.0, None);
        assert_eq!(r.command.phase, PHASE_WAITING);
        assert_eq!(r.command.velocity, [0.0; 3]);
        // The slider 3 s along the track: the origin puts track time there.
        let m = at(&n, 1, 3.0, 13.0);
        let r = n.step(13.0, Some(m));
        assert!((r.t - 3.0).abs() <= 0.006, "track time {}", r.t);
        assert!(r.command.phase <= 1, "phase {}", r.command.phase);
        assert_eq!(n.counters.acquisitions, 1);
    }

    #[test]
    fn stale_measurements_ramp_to_zero_within_three_periods() {
        let mut n = node(f64::INFINITY);
        let mut last = None;
        for k in 0..50 {
            let t = k as f64 * P;
            let m = at(&n, k + 1, t, 10.0 + t);
            last = Some(m);
            n.step(10.0 + t, Some(m));
        }
        let t_last = 10.0 + 49.0 * P;
        // The plant freezes: the slot keeps its last measurement.
        let mut stopped_at = None;
        for k in 1..10 {
            let r = n.step(t_last + k as f64 * P, last);
            if r.command.phase == PHASE_STOPPED && stopped_at.is_none() {
                assert_eq!(r.command.velocity, [0.0; 3]);
                stopped_at = Some(k);
            }
        }
        let k = stopped_at.expect("the node stops commanding");
        assert!(k <= 3, "stopped after {k} periods");
        assert_eq!(n.counters.stale_events, 1);
        // Fresh measurements resume the controller without a re-acquisition.
        let m = at(&n, 200, 50.0 * P + 9.0 * P, t_last + 10.0 * P);
        let r = n.step(t_last + 10.0 * P, Some(m));
        assert!(r.command.phase <= 1, "phase {}", r.command.phase);
        assert_eq!(n.counters.acquisitions, 1);
        // After a long silence (a restarted plant, back at the start) it re-acquires.
        let m = at(&n, 1, 0.0, t_last + 1.0);
        let r = n.step(t_last + 1.0, Some(m));
        assert_eq!(n.counters.acquisitions, 2);
        assert!(r.t.abs() <= 0.006, "track time {}", r.t);
    }

    #[test]
    fn duplicates_and_old_measurements_are_ignored_and_counted() {
        let mut n = node(f64::INFINITY);
        let m1 = at(&n, 1, 0.0, 10.0);
        n.step(10.0, Some(m1));
        // The same message again (another arrival): a duplicate.
        n.step(10.004, Some(Incoming { arrival: 10.003, ..m1 }));
        assert_eq!(n.counters.duplicates, 1);
        let m2 = at(&n, 2, 0.008, 10.008);
        n.step(10.008, Some(m2));
        let mut old = at(&n, 3, 0.004, 10.011);
        old.m.stamp = m1.m.stamp;
        n.step(10.012, Some(old));
        assert_eq!(n.counters.out_of_order, 1);
        assert_eq!(n.counters.used, 2);
    }

    #[test]
    fn invalid_or_non_finite_poses_are_held_then_ramped_never_a_panic() {
        let mut n = node(f64::INFINITY);
        let m = at(&n, 1, 0.0, 10.0);
        n.step(10.0, Some(m));
        for (k, bad) in [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300].into_iter().enumerate() {
            let mut b = at(&n, 2 + k as u32, 0.004 * (k + 1) as f64, 10.0 + 0.004 * (k + 1) as f64);
            b.m.slider[0] = bad;
            let r = n.step(b.arrival, Some(b));
            assert!(r.command.velocity.iter().all(|v| v.is_finite()), "{bad}: {:?}", r.command.velocity);
        }
        let mut f = at(&n, 10, 0.03, 10.03);
        f.m.flags = PUSHER_VALID;
        let r = n.step(10.03, Some(f));
        assert_eq!(r.command.phase, 2, "an invalid slider pose is a bad measurement");
    }

    #[test]
    fn the_run_ends_ramped_down_at_its_duration() {
        let mut n = node(0.1);
        let mut finished = None;
        for k in 0..40u32 {
            let t = f64::from(k) * P;
            let r = n.step(10.0 + t, Some(at(&n, k + 1, t.min(0.1), 10.0 + t)));
            if r.finished {
                assert_eq!(r.command.velocity, [0.0; 3]);
                finished = Some(t);
                break;
            }
        }
        let t = finished.expect("the run finishes");
        assert!((0.1..=0.1 + 3.0 * P).contains(&t), "finished at {t}");
        assert_eq!(n.counters.stale_events, 0, "the end is not a stale event");
    }
}
