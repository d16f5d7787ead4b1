//! What the robot is asked to do (model §15, "Task"): follow a track, or bring the slider to
//! a goal pose within tolerances.
//!
//! A [`Task`] sits between the robot layer and the MPC: a track is the nominal the MPC
//! tracks; a goal is handed to the goal planner ([`crate::goal`]), whose reference the robot
//! layer follows, or whose pushes it gives an MPC as nominals ("Pushes" below). The MPC never
//! learns what a goal is, and the planner never touches the QP.
//!
//! # A goal task
//!
//! A goal pose `(x_g, y_g, θ_g)` of the slider's body frame with tolerances `(e_pos, e_θ)`.
//! The planner runs at `planner_rate` from the latest measurement; the task is reached when
//! the planner is done, `|(x, y) - (x_g, y_g)| <= e_pos`, `|wrap(θ - θ_g)| <= e_θ` and the
//! pusher is stopped. The planner's own stop is an RMS point distance (model §15); unless
//! `stop_tolerance` sets it, it is half the smaller of `e_pos` and `ρ e_θ` (`ρ²` the slider's
//! polar second moment over its area), so that a pose the planner calls done is inside both
//! tolerances with room for the last push's overshoot.
//!
//! # Pushes
//!
//! While the finger presses in a push, `push_tracker` says what moves it: the planner's own
//! reference ([`PushTracker::Reference`]), or the sticking MPC of model §6 on the pushed face
//! ([`PushTracker::Mpc`]): at each planner call the push becomes the MPC's nominal, an arc
//! from the measured pose ([`crate::trajectory::PushArc`]), which the MPC tracks at the
//! control rate until the next call. The reference drives what the MPC cannot: transits, the
//! slide to a push's contact point, a push's last planner period, a push whose force lies on
//! the friction cone's edge, frictionless contact, a rectangle slider (its model has one
//! face).

use crate::error::SettingsError;
use crate::geometry::Shape;
use crate::goal::{GoalPusher, PushGeometry, Settings};
use crate::model::{Model, PusherKind};
use crate::trajectory::Track;
use serde::{Deserialize, Serialize};

/// A task: a track to follow, or a goal pose to reach.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Task {
    /// Follow a nominal trajectory (the MPC's; model §4).
    Track(Track),
    /// Bring the slider to a goal pose (model §15).
    Goal(GoalTask),
}

impl Task {
    /// Checks the task's parameters.
    ///
    /// # Errors
    /// An invalid track or goal.
    pub fn validate(&self) -> Result<(), SettingsError> {
        match self {
            Task::Track(t) => t.validate(),
            Task::Goal(g) => g.validate(),
        }
    }

    /// Parses a JSON document (`{"track": {...}}` or `{"goal": {...}}`) and validates it.
    ///
    /// # Errors
    /// A malformed document or invalid values.
    pub fn from_json(text: &str) -> Result<Self, SettingsError> {
        let t: Task = serde_json::from_str(text).map_err(|e| SettingsError::Parse(e.to_string()))?;
        let t = match t {
            Task::Track(track) => Task::Track(track.prepared()?),
            goal => goal,
        };
        t.validate()?;
        Ok(t)
    }
}

/// A goal pose with its tolerances, the planner's settings and rate, and where the slider
/// and the finger may go. Units: metres, radians, seconds (the planner's settings are in
/// units of the slider's size, [`Settings`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GoalTask {
    /// The goal pose `(x, y, θ)` of the slider's body frame [m, m, rad].
    pub goal: [f64; 3],
    /// `(e_pos [m], e_θ [rad])`: the pose is at the goal when within both.
    pub tolerance: [f64; 2],
    /// The goal planner's settings (model §15).
    pub planner: Settings,
    /// The planner's rate [Hz]; it runs every `round(rate / planner_rate)` control steps.
    pub planner_rate: f64,
    /// `(x_min, y_min, x_max, y_max)` the slider must stay within [m] (`None`: anywhere).
    pub workspace: Option<[f64; 4]>,
    /// The same for the finger's centre (what the robot reaches) [m].
    pub finger_box: Option<[f64; 4]>,
    /// Gain on the finger's position error from the planner's reference [1/s].
    pub position_gain: f64,
    /// The planner's stop, an RMS point distance [m] (`None`: from `tolerance`, module docs).
    pub stop_tolerance: Option<f64>,
    /// What moves the finger while it presses in a push (module docs, "Pushes").
    pub push_tracker: PushTracker,
}

/// What drives the finger through a push (module docs, "Pushes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PushTracker {
    /// The planner's own reference, re-planned at the planner's rate.
    Reference,
    /// The sticking MPC of model §6 on the pushed face, tracking the push's arc at the control
    /// rate from where it started.
    Mpc,
}

impl PushTracker {
    /// `"reference"` or `"mpc"`.
    pub fn name(self) -> &'static str {
        match self {
            PushTracker::Reference => "reference",
            PushTracker::Mpc => "mpc",
        }
    }
}

impl Default for GoalTask {
    fn default() -> Self {
        Self {
            goal: [0.0; 3],
            tolerance: [0.002, 2f64.to_radians()],
            planner: Settings::default(),
            planner_rate: 20.0,
            workspace: None,
            finger_box: None,
            position_gain: 20.0,
            stop_tolerance: None,
            push_tracker: PushTracker::Mpc,
        }
    }
}

fn invalid(name: &'static str, value: f64, reason: &'static str) -> SettingsError {
    SettingsError::Invalid { name, value, reason }
}

impl GoalTask {
    /// A goal pose with the default tolerances and planner.
    pub fn new(goal: [f64; 3]) -> Self {
        Self { goal, ..Default::default() }
    }

    /// Checks every field. The slider's outline is checked against the workspace when the
    /// planner is built ([`GoalTask::planner`]); here, the goal's position must be inside it.
    ///
    /// # Errors
    /// A non-finite goal, non-positive tolerances, gain or rate, a malformed box, a goal
    /// outside the workspace, invalid planner settings.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if self.goal.iter().any(|v| !v.is_finite()) {
            return Err(SettingsError::Other { name: "goal.goal", reason: "the goal pose must be 3 finite numbers" });
        }
        let [e_pos, e_theta] = self.tolerance;
        if !(e_pos.is_finite() && e_pos > 0.0) {
            return Err(invalid("goal.tolerance", e_pos, "the position tolerance must be > 0 m"));
        }
        if !(e_theta.is_finite() && e_theta > 0.0) {
            return Err(invalid("goal.tolerance", e_theta, "the angle tolerance must be > 0 rad"));
        }
        if !(self.planner_rate.is_finite() && self.planner_rate > 0.0 && self.planner_rate <= 1e4) {
            return Err(invalid("goal.planner_rate", self.planner_rate, "must be in (0, 1e4] Hz"));
        }
        if !(self.position_gain.is_finite() && self.position_gain >= 0.0) {
            return Err(invalid("goal.position_gain", self.position_gain, "must be >= 0 1/s"));
        }
        if let Some(t) = self.stop_tolerance {
            if !(t.is_finite() && t > 0.0) {
                return Err(invalid("goal.stop_tolerance", t, "must be > 0 m"));
            }
        }
        for (name, b) in [("goal.workspace", self.workspace), ("goal.finger_box", self.finger_box)] {
            if let Some(b) = b {
                if b.iter().any(|x| !x.is_finite()) || !(b[0] < b[2] && b[1] < b[3]) {
                    return Err(SettingsError::Other {
                        name,
                        reason: "a box must be (x_min, y_min, x_max, y_max), finite, with min < max",
                    });
                }
            }
        }
        if let Some([x0, y0, x1, y1]) = self.workspace {
            let [x, y, _] = self.goal;
            if !(x0..=x1).contains(&x) || !(y0..=y1).contains(&y) {
                return Err(SettingsError::Other {
                    name: "goal.goal",
                    reason: "the goal pose is outside the workspace",
                });
            }
        }
        self.planner.validate()
    }

    /// Control steps per planner call at control rate `rate` [Hz] (at least 1).
    pub fn planner_every(&self, rate: f64) -> usize {
        ((rate / self.planner_rate).round() as usize).max(1)
    }

    /// The goal planner for `model`'s slider, pushed by a round finger of radius
    /// `finger_radius` with the model's friction `μ_p`, called every `period` seconds.
    ///
    /// # Errors
    /// Invalid settings, a line pusher or the disk (the planner pushes a polygon's faces
    /// with a finger), a goal that puts the slider outside the workspace.
    pub fn planner(&self, model: &Model, finger_radius: f64, period: f64) -> Result<GoalPusher, SettingsError> {
        self.validate()?;
        if model.kind() != PusherKind::Point {
            return Err(SettingsError::Other {
                name: "goal",
                reason: "a goal task needs the point pusher (the planner pushes with a round finger)",
            });
        }
        let slider = model.slider();
        if slider.shape() == Shape::Disk {
            return Err(SettingsError::Other {
                name: "goal",
                reason: "a goal task needs a slider with flat faces (a rectangle or a polygon), not the disk",
            });
        }
        let c = slider.limit_surface().c();
        let geom =
            PushGeometry::new(&slider.outline(0), [0.0, 0.0], c, finger_radius, model.pusher().mu_p, self.planner)?;
        let tol = match self.stop_tolerance {
            Some(t) => t,
            None => 0.5 * self.tolerance[0].min(geom.gyration2().sqrt() * self.tolerance[1]),
        };
        GoalPusher::new(geom, self.goal, period, self.workspace, self.finger_box, Some(tol))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::SliderParams;
    use crate::model::PusherParams;

    #[test]
    fn a_partial_document_loads_and_a_misspelt_key_is_refused() {
        let t = Task::from_json(r#"{"goal": {"goal": [0.1, 0.0, 1.0], "tolerance": [0.003, 0.05]}}"#).unwrap();
        let Task::Goal(g) = t else { panic!("{t:?}") };
        assert_eq!((g.goal, g.tolerance, g.planner_rate), ([0.1, 0.0, 1.0], [0.003, 0.05], 20.0));
        assert!(Task::from_json(r#"{"goal": {"gaol": [0, 0, 0]}}"#).is_err());
        assert!(Task::from_json(r#"{"track": {"kind": "eight", "radius": 0.15, "speed": 0.05}}"#).is_ok());
    }

    #[test]
    fn bad_goals_are_refused() {
        let err = |g: GoalTask| g.validate().unwrap_err().to_string();
        let ws = Some([-0.2, -0.2, 0.2, 0.2]);
        assert!(err(GoalTask { workspace: ws, ..GoalTask::new([0.5, 0.0, 0.0]) }).contains("outside the workspace"));
        assert!(err(GoalTask::new([f64::NAN, 0.0, 0.0])).contains("finite"));
        assert!(err(GoalTask { tolerance: [0.0, 0.1], ..Default::default() }).contains("tolerance"));
        assert!(err(GoalTask { planner_rate: 0.0, ..Default::default() }).contains("planner_rate"));
        // Inside by its centre, but the T's bar through the wall: refused by the planner.
        let tee = Model::new(SliderParams::tee(0), PusherParams::default()).unwrap();
        let g = GoalTask { workspace: ws, ..GoalTask::new([-0.18, 0.0, 0.0]) };
        let e = g.planner(&tee, 0.0, 0.05).unwrap_err().to_string();
        assert!(e.contains("outside the workspace"), "{e}");
        let disk = Model::new(SliderParams::disk(), PusherParams::default()).unwrap();
        assert!(GoalTask::default().planner(&disk, 0.0, 0.05).unwrap_err().to_string().contains("disk"));
        assert_eq!(GoalTask::default().planner_every(250.0), 13);
    }
}
