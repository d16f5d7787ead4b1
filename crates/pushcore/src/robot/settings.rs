//! The robot layer's settings: rate, limits, approach and contact tolerances (model §12).

use super::*;

/// Settings of the robot layer. Defaults: model §12. The acceleration limit is 25 m/s², not
/// 2 m/s²: 2 m/s² puts the paper's MPC into a limit cycle between
/// schedules (its sliding corrections are velocity steps of up to 0.1 m/s within one 4 ms
/// period), measured at 7 laps' start:
/// built-in plant 3.8 mm instead of 0.65 mm (point, learned), MuJoCo 4.3 mm instead of
/// 1.9 mm; 25 m/s² (0.1 m/s per period at 250 Hz) leaves both unchanged and still bounds
/// what the robot is asked for. `{"accel_limit": 2}` sets the stricter value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotSettings {
    /// Control period [s] (the acceleration limit acts per period).
    pub period: f64,
    /// Pusher speed limit [m/s].
    pub speed_limit: f64,
    /// Pusher acceleration limit [m/s²].
    pub accel_limit: f64,
    /// Line pusher turn-rate limit [rad/s].
    pub turn_rate_limit: f64,
    /// In contact when the gap is at most this [m].
    pub contact_gap: f64,
    /// Leave contact at once when the gap exceeds this [m].
    pub release_gap: f64,
    /// Leave contact after this many consecutive out-of-contact measurements.
    pub release_steps: u32,
    /// `|p|` up to `p_max` plus this counts as on the face (and is clamped) [m].
    pub face_tolerance: f64,
    /// Line pusher: largest bar angle to the face that counts as in contact [rad].
    pub max_misalignment: f64,
    /// Radius of the pusher's round tip: its reference point is the tip's centre [m].
    pub tip_radius: f64,
    /// Transit speed of the approach [m/s].
    pub approach_speed: f64,
    /// Speed of the final move onto the face [m/s].
    pub approach_speed_final: f64,
    /// Proportional gain of the approach's transit moves [1/s].
    pub approach_gain: f64,
    /// Distance from the face of the stand-off line [m].
    pub standoff: f64,
    /// Clearance beside the slider while going round it [m].
    pub clearance: f64,
    /// Steps the last command is held on a bad measurement before ramping down.
    pub hold_steps: u32,
    /// Give the acceleration limit to the MPC as well (its soft command-rate rows), so its
    /// plan starts from what the robot can do instead of being clipped afterwards.
    pub limit_in_mpc: bool,
}

impl Default for RobotSettings {
    fn default() -> Self {
        Self {
            period: 1.0 / 250.0,
            speed_limit: 0.2,
            accel_limit: 25.0,
            turn_rate_limit: 2.0,
            contact_gap: 1e-3,
            release_gap: 5e-3,
            release_steps: 5,
            face_tolerance: 3e-3,
            max_misalignment: 0.15,
            tip_radius: 0.0,
            approach_speed: 0.1,
            approach_speed_final: 0.05,
            approach_gain: 5.0,
            standoff: 0.01,
            clearance: 0.015,
            hold_steps: 5,
            limit_in_mpc: false,
        }
    }
}

fn require(name: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<(), SettingsError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(SettingsError::Invalid { name, value, reason })
    }
}

impl RobotSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let pos = |name, v: f64| require(name, v, v > 0.0, "must be > 0");
        pos("robot.period", self.period)?;
        pos("robot.speed_limit", self.speed_limit)?;
        pos("robot.accel_limit", self.accel_limit)?;
        pos("robot.turn_rate_limit", self.turn_rate_limit)?;
        pos("robot.contact_gap", self.contact_gap)?;
        require("robot.release_gap", self.release_gap, self.release_gap >= self.contact_gap, "must be >= contact_gap")?;
        require("robot.face_tolerance", self.face_tolerance, self.face_tolerance >= 0.0, "must be >= 0")?;
        require(
            "robot.max_misalignment",
            self.max_misalignment,
            self.max_misalignment > 0.0 && self.max_misalignment < 1.0,
            "must be in (0, 1) rad",
        )?;
        require("robot.tip_radius", self.tip_radius, (0.0..0.05).contains(&self.tip_radius), "must be in [0, 0.05) m")?;
        pos("robot.approach_speed", self.approach_speed)?;
        require(
            "robot.approach_speed_final",
            self.approach_speed_final,
            self.approach_speed_final > 0.0 && self.approach_speed_final <= self.approach_speed,
            "must be in (0, approach_speed]",
        )?;
        pos("robot.approach_gain", self.approach_gain)?;
        pos("robot.standoff", self.standoff)?;
        pos("robot.clearance", self.clearance)?;
        if self.speed_limit < self.approach_speed {
            return Err(SettingsError::Other { name: "robot.approach_speed", reason: "must not exceed speed_limit" });
        }
        Ok(())
    }
}
