//! The closed loop's settings: length, rate, start offset, pushes, noise, sensing, compute
//! charge (model §9).

use super::*;

/// An impulsive push: at `time` the slider pose jumps by `offset = [dx, dy, dθ]` (world).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// When [s].
    pub time: f64,
    /// `[dx [m], dy [m], dθ [rad]]`.
    pub offset: [f64; 3],
}

/// Where a goal task's run starts ([`Sim::with_goal`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GoalStart {
    /// The slider's pose `(x, y, θ)` [m, m, rad].
    pub slider: [f64; 3],
    /// The finger's centre `(x, y)` [m] (`None`: touching the middle of face `face`).
    pub pusher: Option<[f64; 2]>,
    /// The face the finger touches when `pusher` is `None` (the outline's edge from vertex
    /// `face` to `face + 1`).
    pub face: usize,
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
