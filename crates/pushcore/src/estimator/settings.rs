//! The estimator's settings: noise levels, gates, resets, and what it is told of the camera.

use super::*;

/// Settings of the estimator (module docs). Defaults: [`EstimatorSettings::default_for`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorSettings {
    /// Filter; off, the newest frame's state is passed through with `d = 0`.
    pub enabled: bool,
    /// Standard deviation of the measured slider position, per axis, `σ_s` \[m\].
    pub sigma_slider_pos: f64,
    /// Standard deviation of the measured slider angle `σ_θ` \[rad\].
    pub sigma_slider_angle: f64,
    /// Standard deviation of the measured pusher reference point, per axis, `σ_p` \[m\].
    pub sigma_pusher_pos: f64,
    /// Nominal frame rate \[Hz\]: turns `time_constant` into the disturbance's process noise.
    pub rate: f64,
    /// Time constant of the disturbance estimate `τ` \[s\] (see
    /// [`EstimatorSettings::disturbance_noise`]).
    pub time_constant: f64,
    /// Process noise density on `x, y`, `q_s` \[m/√s\].
    pub position_noise: f64,
    /// Process noise density on the contact coordinate `p`, `q_p` \[m/√s\].
    pub contact_noise: f64,
    /// Process noise density on `θ`, `q_θ` \[rad/√s\].
    pub angle_noise: f64,
    /// Initial standard deviation of `d` (`d_x, d_y, d_ω, d_p`) \[m/s, m/s, rad/s, m/s\].
    pub initial_disturbance_std: [f64; NX],
    /// Bound on `|d_x|, |d_y|, |d_p|` \[m/s\].
    pub max_velocity: f64,
    /// Bound on `|d_ω|` \[rad/s\].
    pub max_rate: f64,
    /// Slider position innovation above which the filter resets \[m\].
    pub reset_jump: f64,
    /// Normalised innovation `NIS` above which a frame is rejected \[-\] (chi-square, 5
    /// degrees of freedom: 20.5 is the 0.1 % tail; the default leaves room for noise 2x the
    /// configured one).
    pub gate: f64,
    /// Consecutive rejected frames after which the filter resets.
    pub max_rejections: u32,
    /// Predict the estimate from the frame's sample time to the time asked for.
    pub latency_compensation: bool,
    /// Longest integration substep `h_max` \[s\], in `(0, 0.01]`.
    pub max_substep: f64,
    /// Radius of the pusher's round tip (the measured reference point is its centre) \[m\].
    pub tip_radius: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma_slider_pos: 5e-4,
            sigma_slider_angle: 0.01,
            sigma_pusher_pos: 2e-4,
            rate: 250.0,
            time_constant: 1.0,
            position_noise: 1e-2,
            contact_noise: 1e-4,
            angle_noise: 2e-3,
            initial_disturbance_std: [2e-3, 2e-3, 2e-2, 2e-3],
            max_velocity: 0.02,
            max_rate: 0.2,
            reset_jump: 0.01,
            gate: 100.0,
            max_rejections: 5,
            latency_compensation: true,
            max_substep: 4e-3,
            tip_radius: 0.0,
        }
    }
}

impl EstimatorSettings {
    /// The default for `pusher`: `time_constant` 1 s (point) or 0.3 s (line), as the
    /// observer's; the point pusher lets the slider's position follow its frames
    /// (`position_noise` 1e-2) and keeps the contact point on the model (`contact_noise`
    /// 1e-4), the line pusher the other way round (1e-4, 3e-3). Chosen by measurement on both
    /// plants and the three sensing cases of model §13 (docs/realtime.md, "Observer or
    /// estimator"): with the former `1e-4` everywhere the estimator lost the noisy point
    /// pusher (0.72 mm against the observer's 0.42, built-in) and the noiseless MuJoCo line
    /// pusher (0.63 against 0.46); a large `position_noise` on the line pusher, or a large
    /// `contact_noise` on the point pusher, cost more on MuJoCo than it gave on the built-in
    /// plant.
    pub fn default_for(pusher: PusherKind) -> Self {
        match pusher {
            PusherKind::Point => Self::default(),
            PusherKind::Line => {
                Self { time_constant: 0.3, position_noise: 1e-4, contact_noise: 3e-3, ..Self::default() }
            }
        }
    }

    /// These settings with the measurement model of `camera`: its noise, with a floor (1e-4
    /// m, 2e-3 rad) so an ideal camera still gives a well-posed filter, and its frame rate
    /// (`control_rate` for a camera that gives a frame every control period).
    pub fn told_camera(self, camera: &crate::sensing::SensingSettings, control_rate: f64) -> Self {
        Self {
            sigma_slider_pos: camera.slider_position_std.max(1e-4),
            sigma_slider_angle: camera.slider_angle().max(2e-3),
            sigma_pusher_pos: camera.pusher_position_std.max(1e-4),
            rate: if camera.camera_rate > 0.0 { camera.camera_rate } else { control_rate },
            ..self
        }
    }

    /// Switched off, other fields at their defaults.
    pub fn off() -> Self {
        Self { enabled: false, ..Self::default() }
    }

    /// Parses a JSON document (missing keys take their defaults, unknown keys are errors)
    /// and validates it.
    pub fn from_json(text: &str) -> Result<Self, SettingsError> {
        let s: Self = serde_json::from_str(text).map_err(|e| SettingsError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SettingsError::Invalid { name, value: v, reason: "must be finite and > 0" })
            }
        };
        let nonneg = |name: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(SettingsError::Invalid { name, value: v, reason: "must be finite and >= 0" })
            }
        };
        pos("estimator.sigma_slider_pos", self.sigma_slider_pos)?;
        pos("estimator.sigma_slider_angle", self.sigma_slider_angle)?;
        pos("estimator.sigma_pusher_pos", self.sigma_pusher_pos)?;
        pos("estimator.rate", self.rate)?;
        pos("estimator.max_velocity", self.max_velocity)?;
        pos("estimator.max_rate", self.max_rate)?;
        pos("estimator.reset_jump", self.reset_jump)?;
        pos("estimator.gate", self.gate)?;
        nonneg("estimator.position_noise", self.position_noise)?;
        nonneg("estimator.contact_noise", self.contact_noise)?;
        nonneg("estimator.angle_noise", self.angle_noise)?;
        nonneg("estimator.tip_radius", self.tip_radius)?;
        for v in self.initial_disturbance_std {
            nonneg("estimator.initial_disturbance_std", v)?;
        }
        if !(self.time_constant.is_finite() && (0.01..=100.0).contains(&self.time_constant)) {
            return Err(SettingsError::Invalid {
                name: "estimator.time_constant",
                value: self.time_constant,
                reason: "must be in [0.01, 100] s",
            });
        }
        if !(self.max_substep.is_finite() && self.max_substep > 0.0 && self.max_substep <= 0.01) {
            return Err(SettingsError::Invalid {
                name: "estimator.max_substep",
                value: self.max_substep,
                reason: "must be in (0, 0.01] s",
            });
        }
        if self.tip_radius > 0.1 {
            return Err(SettingsError::Invalid {
                name: "estimator.tip_radius",
                value: self.tip_radius,
                reason: "must be at most 0.1 m",
            });
        }
        Ok(())
    }

    /// Process noise density of `d` `[q_dx, q_dy, q_dω, q_dp]` (per √s): for a measured
    /// coordinate with a velocity offset that is a random walk, position measured with
    /// noise density `r = σ²/rate`, the steady-state Kalman filter is a second-order system
    /// with `ω = (q_d²/r)^{1/4}` and damping `1/√2`; `q_d² = r (1.75/τ)⁴` makes its step
    /// response reach 63 % at `τ`. `σ` is `σ_s` for `d_x, d_y`, `σ_θ` for `d_ω` and `σ_c`
    /// (module docs) for `d_p`. The pose's own process noise makes the true response a
    /// little slower.
    pub fn disturbance_noise(&self, sigma_c: f64) -> [f64; NX] {
        let w2 = (OMEGA_TAU / self.time_constant).powi(2);
        let q = |sigma: f64| sigma * w2 / self.rate.sqrt();
        [q(self.sigma_slider_pos), q(self.sigma_slider_pos), q(self.sigma_slider_angle), q(sigma_c)]
    }
}
