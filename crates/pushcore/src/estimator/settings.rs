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

/// A partial [`EstimatorSettings`], as a settings document gives it: the keys of
/// [`EstimatorSettings`], each optional (unknown keys are errors);
/// [`EstimatorOverrides::apply`] fills the others from a base, the pusher's default where
/// [`EstimatorChoice::resolve`] uses it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorOverrides {
    /// [`EstimatorSettings::enabled`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// [`EstimatorSettings::sigma_slider_pos`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma_slider_pos: Option<f64>,
    /// [`EstimatorSettings::sigma_slider_angle`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma_slider_angle: Option<f64>,
    /// [`EstimatorSettings::sigma_pusher_pos`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma_pusher_pos: Option<f64>,
    /// [`EstimatorSettings::rate`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
    /// [`EstimatorSettings::time_constant`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_constant: Option<f64>,
    /// [`EstimatorSettings::position_noise`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_noise: Option<f64>,
    /// [`EstimatorSettings::contact_noise`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact_noise: Option<f64>,
    /// [`EstimatorSettings::angle_noise`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub angle_noise: Option<f64>,
    /// [`EstimatorSettings::initial_disturbance_std`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_disturbance_std: Option<[f64; NX]>,
    /// [`EstimatorSettings::max_velocity`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_velocity: Option<f64>,
    /// [`EstimatorSettings::max_rate`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_rate: Option<f64>,
    /// [`EstimatorSettings::reset_jump`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reset_jump: Option<f64>,
    /// [`EstimatorSettings::gate`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gate: Option<f64>,
    /// [`EstimatorSettings::max_rejections`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_rejections: Option<u32>,
    /// [`EstimatorSettings::latency_compensation`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_compensation: Option<bool>,
    /// [`EstimatorSettings::max_substep`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_substep: Option<f64>,
    /// [`EstimatorSettings::tip_radius`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tip_radius: Option<f64>,
}

impl From<EstimatorSettings> for EstimatorOverrides {
    /// Every field set: applied to any base, it gives `s`.
    fn from(s: EstimatorSettings) -> Self {
        Self {
            enabled: Some(s.enabled),
            sigma_slider_pos: Some(s.sigma_slider_pos),
            sigma_slider_angle: Some(s.sigma_slider_angle),
            sigma_pusher_pos: Some(s.sigma_pusher_pos),
            rate: Some(s.rate),
            time_constant: Some(s.time_constant),
            position_noise: Some(s.position_noise),
            contact_noise: Some(s.contact_noise),
            angle_noise: Some(s.angle_noise),
            initial_disturbance_std: Some(s.initial_disturbance_std),
            max_velocity: Some(s.max_velocity),
            max_rate: Some(s.max_rate),
            reset_jump: Some(s.reset_jump),
            gate: Some(s.gate),
            max_rejections: Some(s.max_rejections),
            latency_compensation: Some(s.latency_compensation),
            max_substep: Some(s.max_substep),
            tip_radius: Some(s.tip_radius),
        }
    }
}

impl EstimatorOverrides {
    /// `base` with the fields set here replaced.
    pub fn apply(&self, base: EstimatorSettings) -> EstimatorSettings {
        EstimatorSettings {
            enabled: self.enabled.unwrap_or(base.enabled),
            sigma_slider_pos: self.sigma_slider_pos.unwrap_or(base.sigma_slider_pos),
            sigma_slider_angle: self.sigma_slider_angle.unwrap_or(base.sigma_slider_angle),
            sigma_pusher_pos: self.sigma_pusher_pos.unwrap_or(base.sigma_pusher_pos),
            rate: self.rate.unwrap_or(base.rate),
            time_constant: self.time_constant.unwrap_or(base.time_constant),
            position_noise: self.position_noise.unwrap_or(base.position_noise),
            contact_noise: self.contact_noise.unwrap_or(base.contact_noise),
            angle_noise: self.angle_noise.unwrap_or(base.angle_noise),
            initial_disturbance_std: self.initial_disturbance_std.unwrap_or(base.initial_disturbance_std),
            max_velocity: self.max_velocity.unwrap_or(base.max_velocity),
            max_rate: self.max_rate.unwrap_or(base.max_rate),
            reset_jump: self.reset_jump.unwrap_or(base.reset_jump),
            gate: self.gate.unwrap_or(base.gate),
            max_rejections: self.max_rejections.unwrap_or(base.max_rejections),
            latency_compensation: self.latency_compensation.unwrap_or(base.latency_compensation),
            max_substep: self.max_substep.unwrap_or(base.max_substep),
            tip_radius: self.tip_radius.unwrap_or(base.tip_radius),
        }
    }
}

/// Which state estimator a controller runs, as its settings document says: `null` or absent
/// (`Default`: the caller's project default, e.g.
/// [`crate::mpc::MpcSettings::default_estimator`]), `false` (`Off`: the measurement, or the
/// offset-free MPC's observer), `true` (`On` with no overrides: the pusher's
/// [`EstimatorSettings::default_for`]) or an object (`On` with those overrides of it).
// Read once, when a controller is built: its size does not matter, a box would only make
// every document's `On` harder to write.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub enum EstimatorChoice {
    /// The caller's default.
    #[default]
    Default,
    /// No estimator.
    Off,
    /// The pusher's default estimator with these fields replaced.
    On(EstimatorOverrides),
}

impl EstimatorChoice {
    /// The estimator settings of a controller of `pusher` (`None`: no estimator), `default`
    /// being the caller's for [`EstimatorChoice::Default`].
    ///
    /// # Errors
    /// Invalid overrides.
    pub fn resolve(
        &self,
        pusher: PusherKind,
        default: Option<EstimatorSettings>,
    ) -> Result<Option<EstimatorSettings>, SettingsError> {
        match self {
            EstimatorChoice::Default => Ok(default),
            EstimatorChoice::Off => Ok(None),
            EstimatorChoice::On(o) => {
                let s = o.apply(EstimatorSettings::default_for(pusher));
                s.validate()?;
                Ok(Some(s))
            }
        }
    }
}

impl Serialize for EstimatorChoice {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            EstimatorChoice::Default => s.serialize_none(),
            EstimatorChoice::Off => s.serialize_bool(false),
            EstimatorChoice::On(o) if *o == EstimatorOverrides::default() => s.serialize_bool(true),
            EstimatorChoice::On(o) => o.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for EstimatorChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Choice;
        impl<'de> serde::de::Visitor<'de> for Choice {
            type Value = EstimatorChoice;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("null, a boolean or an object of estimator settings")
            }
            fn visit_unit<E: serde::de::Error>(self) -> Result<Self::Value, E> {
                Ok(EstimatorChoice::Default)
            }
            fn visit_none<E: serde::de::Error>(self) -> Result<Self::Value, E> {
                Ok(EstimatorChoice::Default)
            }
            fn visit_some<D: serde::Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
                EstimatorChoice::deserialize(d)
            }
            fn visit_bool<E: serde::de::Error>(self, on: bool) -> Result<Self::Value, E> {
                Ok(if on { EstimatorChoice::On(EstimatorOverrides::default()) } else { EstimatorChoice::Off })
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
                EstimatorOverrides::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(EstimatorChoice::On)
            }
        }
        d.deserialize_any(Choice)
    }
}
