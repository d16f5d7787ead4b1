//! What a robot's sensors give (model §13): camera frames of the slider and pusher poses,
//! taken at the camera's rate, with noise, delivered late or not at all.
//!
//! A [`Camera`] takes frame `k` at `t_k = k / f_cam` (every control period when
//! `camera_rate` is 0): the true slider pose `(x, y, θ)` and pusher pose `(x, y, θ_p)`, each
//! with independent Gaussian noise (slider position `σ_s` per axis, slider angle `σ_θ`,
//! pusher position `σ_p` per axis, pusher angle `σ_p / 0.015` unless set). The frame is lost
//! with probability `p_drop`; otherwise it arrives at `t_k + latency`, carrying `t_k`. At a
//! control instant the controller gets the newest frame that has arrived ([`Camera::deliver`]).
//! Noise and losses come from one seeded generator, so a run repeats.
//!
//! Named cases: `ideal` (the paper's experiment and the default: a frame every control
//! period, no noise, no delay, no loss), `realistic` (0.5 mm / 0.01 rad slider, 0.2 mm
//! pusher, 120 Hz, 10 ms, 2 % lost), `noisy` (as `ideal` with 1 mm / 0.022 rad on the
//! slider). Allocation-free after construction.

use crate::error::SettingsError;
use crate::model::wrap_angle;
use crate::rng::Rng;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Frames that can be in flight at once (latency × camera rate, plus one).
pub const MAX_IN_FLIGHT: usize = 512;

/// Settings of the sensing model (module docs). `Default` is `ideal`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensingSettings {
    /// Camera rate `f_cam` [Hz]; 0 = a frame every control period.
    pub camera_rate: f64,
    /// Slider position noise `σ_s` per axis [m].
    pub slider_position_std: f64,
    /// Slider angle noise `σ_θ` [rad]; `None` = `σ_s / 0.045`.
    pub slider_angle_std: Option<f64>,
    /// Pusher position noise `σ_p` per axis [m].
    pub pusher_position_std: f64,
    /// Pusher angle noise [rad]; `None` = `σ_p / 0.015`.
    pub pusher_angle_std: Option<f64>,
    /// Delay from a frame's sample time to its arrival [s], in `[0, 1]`.
    pub latency: f64,
    /// Probability that a frame is lost, in `[0, 1)`.
    pub drop_rate: f64,
    /// Seed of the noise and losses.
    pub seed: u64,
}

impl Default for SensingSettings {
    fn default() -> Self {
        Self::ideal()
    }
}

impl SensingSettings {
    /// A frame every control period, no noise, no delay, no loss.
    pub fn ideal() -> Self {
        Self {
            camera_rate: 0.0,
            slider_position_std: 0.0,
            slider_angle_std: None,
            pusher_position_std: 0.0,
            pusher_angle_std: None,
            latency: 0.0,
            drop_rate: 0.0,
            seed: 7,
        }
    }

    /// Motion capture as a lab has it (model §13).
    pub fn realistic() -> Self {
        Self {
            camera_rate: 120.0,
            slider_position_std: 0.5e-3,
            slider_angle_std: Some(0.01),
            pusher_position_std: 0.2e-3,
            latency: 0.010,
            drop_rate: 0.02,
            ..Self::ideal()
        }
    }

    /// `ideal` with 1 mm / 0.022 rad of slider pose noise.
    pub fn noisy() -> Self {
        Self { slider_position_std: 1e-3, slider_angle_std: Some(0.022), ..Self::ideal() }
    }

    /// One of the named cases.
    ///
    /// # Errors
    /// An unknown name.
    pub fn named(name: &str) -> Result<Self, SettingsError> {
        match name {
            "ideal" => Ok(Self::ideal()),
            "realistic" => Ok(Self::realistic()),
            "noisy" => Ok(Self::noisy()),
            _ => Err(SettingsError::Other { name: "sensing", reason: "must be ideal, realistic or noisy" }),
        }
    }

    /// Whether frames are exactly what the plant measures at every control instant.
    pub fn is_ideal(&self) -> bool {
        self.camera_rate == 0.0
            && self.latency == 0.0
            && self.drop_rate == 0.0
            && self.slider_position_std == 0.0
            && self.slider_angle_std.unwrap_or(0.0) == 0.0
            && self.pusher_position_std == 0.0
            && self.pusher_angle_std.unwrap_or(0.0) == 0.0
    }

    /// This camera with a plant's own slider pose noise folded in (`pose_std`: x, y [m], θ
    /// [rad]; model §9's pose noise, which like this camera's noise perturbs the measured
    /// slider pose and leaves the pusher's exact): the two add in quadrature.
    pub fn with_plant_noise(&self, pose_std: [f64; 3]) -> Self {
        Self {
            slider_position_std: self.slider_position_std.hypot(pose_std[0].max(pose_std[1])),
            slider_angle_std: Some(self.slider_angle().hypot(pose_std[2])),
            ..*self
        }
    }

    /// The slider angle noise in effect [rad].
    pub fn slider_angle(&self) -> f64 {
        self.slider_angle_std.unwrap_or(self.slider_position_std / 0.045)
    }

    /// The pusher angle noise in effect [rad].
    pub fn pusher_angle(&self) -> f64 {
        self.pusher_angle_std.unwrap_or(self.pusher_position_std / 0.015)
    }

    /// Checks every field; `control_rate` bounds the frames in flight.
    pub fn validate(&self, control_rate: f64) -> Result<(), SettingsError> {
        let nonneg = |name: &'static str, v: f64, max: f64| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(SettingsError::Invalid { name, value: v, reason: "must be finite, >= 0 and not absurdly large" })
            }
        };
        nonneg("sensing.camera_rate", self.camera_rate, 1e4)?;
        if self.camera_rate > 0.0 && self.camera_rate < 1.0 {
            return Err(SettingsError::Invalid {
                name: "sensing.camera_rate",
                value: self.camera_rate,
                reason: "must be 0 (every control period) or at least 1 Hz",
            });
        }
        nonneg("sensing.slider_position_std", self.slider_position_std, 0.1)?;
        nonneg("sensing.slider_angle_std", self.slider_angle(), 1.0)?;
        nonneg("sensing.pusher_position_std", self.pusher_position_std, 0.1)?;
        nonneg("sensing.pusher_angle_std", self.pusher_angle(), 1.0)?;
        nonneg("sensing.latency", self.latency, 1.0)?;
        if !(self.drop_rate.is_finite() && (0.0..1.0).contains(&self.drop_rate)) {
            return Err(SettingsError::Invalid {
                name: "sensing.drop_rate",
                value: self.drop_rate,
                reason: "must be in [0, 1)",
            });
        }
        let rate = if self.camera_rate > 0.0 { self.camera_rate } else { control_rate };
        if self.latency * rate + 2.0 > MAX_IN_FLIGHT as f64 {
            return Err(SettingsError::Invalid {
                name: "sensing.latency",
                value: self.latency,
                reason: "latency x camera rate exceeds the frames that can be in flight (510)",
            });
        }
        Ok(())
    }

    /// Parses settings from JSON (missing keys take the `ideal` values; `{"case": NAME, ...}`
    /// starts from a named case instead) and validates them at `control_rate`.
    ///
    /// # Errors
    /// Malformed JSON, an unknown key or case, or an invalid value.
    pub fn from_json(text: &str, control_rate: f64) -> Result<Self, SettingsError> {
        let mut v: serde_json::Value = serde_json::from_str(text).map_err(|e| SettingsError::Parse(e.to_string()))?;
        let base = match v.as_object_mut().and_then(|o| o.remove("case")) {
            None => Self::ideal(),
            Some(serde_json::Value::String(name)) => Self::named(&name)?,
            Some(_) => return Err(SettingsError::Other { name: "sensing.case", reason: "must be a string" }),
        };
        let mut merged = serde_json::to_value(base).map_err(|e| SettingsError::Parse(e.to_string()))?;
        if let (Some(m), Some(o)) = (merged.as_object_mut(), v.as_object()) {
            for (k, val) in o {
                m.insert(k.clone(), val.clone());
            }
        } else {
            return Err(SettingsError::Parse("sensing settings must be a JSON object".into()));
        }
        let s: Self = serde_json::from_value(merged).map_err(|e| SettingsError::Parse(e.to_string()))?;
        s.validate(control_rate)?;
        Ok(s)
    }
}

/// One camera frame: sample time and the measured poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraFrame {
    /// Sample time `t_k` [s].
    pub time: f64,
    /// Slider pose `(x, y, θ)` (world).
    pub slider: Vector3<f64>,
    /// Pusher reference point and bar angle `(x, y, θ_p)` (world).
    pub pusher: Vector3<f64>,
}

#[derive(Debug, Clone, Copy)]
struct InFlight {
    arrival: f64,
    frame: CameraFrame,
}

/// The camera of a run (module docs).
#[derive(Debug, Clone)]
pub struct Camera {
    settings: SensingSettings,
    period: f64,
    rng: Rng,
    next: u64,
    queue: Vec<InFlight>,
    head: usize,
    len: usize,
    taken: u64,
    dropped: u64,
    delivered: u64,
}

impl Camera {
    /// A camera for a run at `control_rate` [Hz].
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(settings: SensingSettings, control_rate: f64) -> Result<Self, SettingsError> {
        settings.validate(control_rate)?;
        let rate = if settings.camera_rate > 0.0 { settings.camera_rate } else { control_rate };
        let empty = CameraFrame { time: 0.0, slider: Vector3::zeros(), pusher: Vector3::zeros() };
        Ok(Self {
            settings,
            period: 1.0 / rate,
            rng: Rng::new(settings.seed),
            next: 0,
            queue: vec![InFlight { arrival: 0.0, frame: empty }; MAX_IN_FLIGHT],
            head: 0,
            len: 0,
            taken: 0,
            dropped: 0,
            delivered: 0,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &SensingSettings {
        &self.settings
    }

    /// Sample time of the next frame to take [s].
    pub fn next_sample(&self) -> f64 {
        self.next as f64 * self.period
    }

    /// Takes the next frame at `time` (its sample time [`Camera::next_sample`], or that
    /// instant on a plant's time grid) from the true poses then: adds noise, drops it or
    /// queues it for arrival after the latency.
    pub fn take(&mut self, time: f64, slider: &Vector3<f64>, pusher: &Vector3<f64>) {
        self.next += 1;
        self.taken += 1;
        let s = &self.settings;
        let (ss, st, sp, spa) = (s.slider_position_std, s.slider_angle(), s.pusher_position_std, s.pusher_angle());
        let mut noisy = |v: f64, sd: f64| if sd > 0.0 { v + sd * self.rng.normal() } else { v };
        let sl = Vector3::new(noisy(slider[0], ss), noisy(slider[1], ss), wrap_angle(noisy(slider[2], st)));
        let pu = Vector3::new(noisy(pusher[0], sp), noisy(pusher[1], sp), noisy(pusher[2], spa));
        // The loss is drawn for every frame (also when p_drop = 0), so a change of the loss
        // rate does not reshuffle the noise.
        let lost = self.rng.uniform() <= self.settings.drop_rate;
        if lost {
            self.dropped += 1;
            return;
        }
        if self.len == MAX_IN_FLIGHT {
            // Validation bounds the frames in flight; if time jumps past that, the oldest go.
            self.head = (self.head + 1) % MAX_IN_FLIGHT;
            self.len -= 1;
        }
        let tail = (self.head + self.len) % MAX_IN_FLIGHT;
        self.queue[tail] =
            InFlight { arrival: time + self.settings.latency, frame: CameraFrame { time, slider: sl, pusher: pu } };
        self.len += 1;
    }

    /// The newest frame that has arrived by `t` and was not delivered before (older arrived
    /// frames are skipped), `None` when nothing new has arrived.
    pub fn deliver(&mut self, t: f64) -> Option<CameraFrame> {
        let mut out = None;
        while self.len > 0 && self.queue[self.head].arrival <= t + 1e-12 {
            out = Some(self.queue[self.head].frame);
            self.head = (self.head + 1) % MAX_IN_FLIGHT;
            self.len -= 1;
        }
        if out.is_some() {
            self.delivered += 1;
        }
        out
    }

    /// Frames taken, lost, and delivered to the controller so far.
    pub fn counts(&self) -> (u64, u64, u64) {
        (self.taken, self.dropped, self.delivered)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_cases_and_json() {
        assert!(SensingSettings::ideal().is_ideal());
        assert!(!SensingSettings::realistic().is_ideal());
        let r = SensingSettings::from_json(r#"{"case": "realistic", "latency": 0.02}"#, 250.0).unwrap();
        assert_eq!(r.camera_rate, 120.0);
        assert_eq!(r.latency, 0.02);
        assert!(SensingSettings::from_json(r#"{"lattency": 0.02}"#, 250.0).is_err());
        assert!(SensingSettings::from_json(r#"{"case": "foggy"}"#, 250.0).is_err());
        assert!(SensingSettings::from_json(r#"{"drop_rate": 1.0}"#, 250.0).is_err());
        assert!(SensingSettings::from_json(r#"{"latency": -1}"#, 250.0).is_err());
        assert_eq!(SensingSettings::noisy().slider_angle(), 0.022);
        assert!(
            (SensingSettings { slider_position_std: 0.9e-3, ..SensingSettings::ideal() }.slider_angle() - 0.02).abs()
                < 1e-12
        );
    }

    #[test]
    fn frames_arrive_late_and_some_are_lost() {
        let s = SensingSettings { camera_rate: 100.0, latency: 0.025, drop_rate: 0.3, ..SensingSettings::ideal() };
        let mut cam = Camera::new(s, 250.0).unwrap();
        let z = Vector3::zeros();
        let mut got = Vec::new();
        let mut t = 0.0;
        for _ in 0..2500 {
            while cam.next_sample() <= t + 1e-12 {
                cam.take(cam.next_sample(), &z, &z);
            }
            if let Some(f) = cam.deliver(t) {
                assert!(t - f.time >= 0.025 - 1e-9, "a frame arrived before its latency");
                got.push(f.time);
            }
            t += 0.004;
        }
        let (taken, dropped, delivered) = cam.counts();
        let share = dropped as f64 / taken as f64;
        assert!((0.25..0.35).contains(&share), "lost share {share}");
        assert_eq!(delivered as usize, got.len());
        assert!(got.windows(2).all(|w| w[1] > w[0]), "frames are delivered in order");
    }

    #[test]
    fn noise_has_the_configured_spread_and_repeats() {
        let s = SensingSettings { slider_position_std: 1e-3, ..SensingSettings::ideal() };
        let run = || {
            let mut cam = Camera::new(s, 250.0).unwrap();
            let mut xs = Vec::new();
            for k in 0..4000 {
                cam.take(k as f64 * 0.004, &Vector3::zeros(), &Vector3::zeros());
                xs.push(cam.deliver(k as f64 * 0.004).unwrap().slider[0]);
            }
            xs
        };
        let xs = run();
        let sd = (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((sd - 1e-3).abs() < 5e-5, "std {sd}");
        assert_eq!(xs, run());
    }
}
