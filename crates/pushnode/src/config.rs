//! The node's configuration: one JSON document (`pushpy serve` writes it from its flags;
//! `pushpy-node --print-config` prints the defaults). Unknown keys are errors.

use crate::runtime::WatchdogSettings;
use pushcore::controller::ControllerSpec;
use pushcore::robot::RobotSettings;
use pushcore::task::GoalTask;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Transport settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TransportSettings {
    /// Zenoh endpoints the node listens on.
    pub listen: Vec<String>,
    /// Zenoh endpoints the node connects to (a router, a remote robot).
    pub connect: Vec<String>,
    /// Key prefix: `<prefix>/measurement`, `<prefix>/command`, `<prefix>/status`.
    pub prefix: String,
}

impl Default for TransportSettings {
    fn default() -> Self {
        Self { listen: vec!["tcp/127.0.0.1:7447".into()], connect: Vec::new(), prefix: "pushpy".into() }
    }
}

/// Live view and log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViewSettings {
    /// Foxglove WebSocket server `host:port` (port 0: any free port; `None`: no server).
    pub foxglove: Option<String>,
    /// MCAP file of the same channels (`None`: none).
    pub mcap: Option<PathBuf>,
    /// Rate of the view's messages [Hz].
    pub rate: f64,
}

impl Default for ViewSettings {
    fn default() -> Self {
        Self { foxglove: Some("127.0.0.1:8765".into()), mcap: None, rate: 50.0 }
    }
}

/// The slider's workspace of a goal unless configured: a metre square about the origin
/// (the 8-track spans 0.3 m) [m].
pub const DEFAULT_WORKSPACE: [f64; 4] = [-0.5, -0.5, 0.5, 0.5];

/// Where a goal's planner runs (docs/node.md, "Goals").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlannerPlace {
    /// On a thread of its own beside the control loop.
    Thread,
    /// Inside the control step.
    Loop,
}

/// Everything the node needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NodeConfig {
    /// The controller.
    pub controller: ControllerSpec,
    /// The robot layer (its `period` is set from `rate`).
    pub robot: RobotSettings,
    /// The goal task a goal message starts: its tolerances (a message's non-zero ones
    /// replace them), planner, workspace and finger box; the message gives the pose.
    pub goal: GoalTask,
    /// Where a goal's planner runs: `"thread"` (beside the control loop, its replies followed
    /// when they come) or `"loop"` (inside the control step, as `Sim` runs it).
    pub goal_planner: PlannerPlace,
    /// Control rate [Hz].
    pub rate: f64,
    /// Track time at which the run ends and the node stops [s] (`None`: never).
    pub duration: Option<f64>,
    /// Exit after the run's end (the command has ramped to zero).
    pub exit_at_end: bool,
    /// `"monotonic"` (one host) or `"realtime"` (synchronised hosts).
    pub clock: String,
    /// The measurement watchdog.
    pub watchdog: WatchdogSettings,
    /// Zenoh.
    pub transport: TransportSettings,
    /// Foxglove live view and MCAP.
    pub view: ViewSettings,
    /// Where to write the run's summary (JSON) at exit.
    pub summary: Option<PathBuf>,
    /// Ask for `SCHED_FIFO` on the control thread (refused without the privilege: the
    /// status says so and the loop runs at normal priority).
    pub realtime: bool,
    /// Its priority.
    pub priority: i32,
    /// Spin this long before each deadline instead of sleeping [s].
    pub spin: f64,
}

impl Default for NodeConfig {
    fn default() -> Self {
        Self {
            controller: ControllerSpec::default(),
            robot: RobotSettings::default(),
            goal: GoalTask { workspace: Some(DEFAULT_WORKSPACE), ..GoalTask::default() },
            goal_planner: PlannerPlace::Thread,
            rate: 250.0,
            duration: None,
            exit_at_end: true,
            clock: "monotonic".into(),
            watchdog: WatchdogSettings::default(),
            transport: TransportSettings::default(),
            view: ViewSettings::default(),
            summary: None,
            realtime: true,
            priority: 50,
            spin: 2e-4,
        }
    }
}

impl NodeConfig {
    /// Parses and checks a configuration.
    ///
    /// # Errors
    /// Unknown keys, wrong types, values out of range (named).
    pub fn from_json(text: &str) -> Result<Self, String> {
        let c: Self = serde_json::from_str(text).map_err(|e| format!("invalid configuration: {e}"))?;
        c.check()?;
        Ok(c)
    }

    fn check(&self) -> Result<(), String> {
        if !(self.rate.is_finite() && (1.0..=2000.0).contains(&self.rate)) {
            return Err(format!("rate = {}: must be in [1, 2000] Hz", self.rate));
        }
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                return Err(format!("duration = {d}: must be > 0 s"));
            }
        }
        if self.clock != "monotonic" && self.clock != "realtime" {
            return Err(format!("clock = {:?}: must be \"monotonic\" or \"realtime\"", self.clock));
        }
        let w = &self.watchdog;
        if let Some(s) = w.stale_after {
            if !(s.is_finite() && s > 0.0) {
                return Err(format!("watchdog.stale_after = {s}: must be > 0 s"));
            }
        }
        if !(w.reacquire_after.is_finite() && w.reacquire_after > 0.0) {
            return Err(format!("watchdog.reacquire_after = {}: must be > 0 s", w.reacquire_after));
        }
        if w.ramp_steps > 10_000 {
            return Err("watchdog.ramp_steps: must be <= 10000".into());
        }
        if !(self.view.rate.is_finite() && self.view.rate > 0.0 && self.view.rate <= self.rate) {
            return Err(format!("view.rate = {}: must be in (0, rate]", self.view.rate));
        }
        if !(self.spin.is_finite() && (0.0..=0.01).contains(&self.spin)) {
            return Err(format!("spin = {}: must be in [0, 0.01] s", self.spin));
        }
        if self.transport.prefix.is_empty() || self.transport.prefix.contains(['*', '$', '?', '#']) {
            return Err(format!("transport.prefix = {:?}: must be a plain key", self.transport.prefix));
        }
        // The pose is the message's; the rest is checked here, at the start.
        if let Err(e) = self.goal.validate() {
            return Err(format!("goal: {e}"));
        }
        if self.realtime && !(1..=99).contains(&self.priority) {
            return Err(format!("priority = {}: must be in 1..=99", self.priority));
        }
        Ok(())
    }
}
