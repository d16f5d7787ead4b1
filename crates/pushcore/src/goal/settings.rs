//! The planner's settings ([`Settings`]), in units of the slider's size `L` and seconds.

use crate::error::SettingsError;
use serde::{Deserialize, Serialize};

/// The goal planner's settings, in the caller's units (`L` per second for speeds).
///
/// Every length is a fraction of the slider's size `L` (the largest distance of a vertex from
/// the centre of the limit surface) unless it says otherwise, so one set serves a T in pixels
/// and a square in metres. The defaults are those of `pushpy.goal.Settings`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// The finger's normal speed while pushing [L/s].
    pub push_speed: f64,
    /// The normal speed of a one-push plan's final length [L/s].
    pub approach_speed: f64,
    /// The finger's speed around the slider [L/s].
    pub transit_speed: f64,
    /// The finger's speed along a face it touches [L/s].
    pub slide_speed: f64,
    /// The transit's clearance from the slider, beyond the finger's radius [L].
    pub margin: f64,
    /// The standoff of a transit's end from the face it will push [L].
    pub gap: f64,
    /// A contact's distance from the other faces (inner corners) [L].
    pub clearance: f64,
    /// A contact's distance from its face's ends [L].
    pub end_margin: f64,
    /// The time a face change costs beyond the transit's length [s].
    pub switch_time: f64,
    /// The plan's cost of a residual pose error [s per L/100].
    pub error_weight: f64,
    /// A new plan must save this much to replace the last one [s].
    pub hysteresis: f64,
    /// The cost of a plan that ends outside the tolerance [s].
    pub miss_penalty: f64,
    /// The pose error (area RMS distance) that ends the task [L].
    pub tolerance: f64,
    /// Contacts sampled per face.
    pub samples: usize,
    /// Control steps per full search (the others refine the last plan).
    pub search_every: usize,
    /// The best plans of a search refined continuously.
    pub candidates: usize,
    /// Push lengths sampled per contact (the first is 0).
    pub lengths: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            push_speed: 1.0,
            approach_speed: 0.25,
            transit_speed: 3.0,
            slide_speed: 1.0,
            margin: 0.06,
            gap: 0.09,
            clearance: 0.05,
            end_margin: 0.03,
            switch_time: 0.4,
            error_weight: 0.5,
            hysteresis: 0.15,
            miss_penalty: 10.0,
            tolerance: 0.004,
            samples: 9,
            search_every: 3,
            candidates: 2,
            lengths: 12,
        }
    }
}

impl Settings {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let positive = [
            ("goal.push_speed", self.push_speed),
            ("goal.approach_speed", self.approach_speed),
            ("goal.transit_speed", self.transit_speed),
            ("goal.slide_speed", self.slide_speed),
            ("goal.margin", self.margin),
            ("goal.gap", self.gap),
            ("goal.tolerance", self.tolerance),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(SettingsError::Invalid { name, value, reason: "must be a positive number" });
            }
        }
        let non_negative = [
            ("goal.clearance", self.clearance),
            ("goal.end_margin", self.end_margin),
            ("goal.switch_time", self.switch_time),
            ("goal.error_weight", self.error_weight),
            ("goal.hysteresis", self.hysteresis),
            ("goal.miss_penalty", self.miss_penalty),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SettingsError::Invalid { name, value, reason: "must be a number >= 0" });
            }
        }
        if self.gap <= self.margin {
            return Err(SettingsError::Other {
                name: "goal.gap",
                reason: "gap must exceed margin (a transit ends outside its clearance)",
            });
        }
        let counts = [
            ("goal.candidates", self.candidates, 1, 32, "must be an integer in [1, 32]"),
            ("goal.search_every", self.search_every, 1, 100, "must be an integer in [1, 100]"),
            ("goal.samples", self.samples, 2, 64, "must be an integer in [2, 64]"),
            ("goal.lengths", self.lengths, 2, 64, "must be an integer in [2, 64]"),
        ];
        for (name, value, lo, hi, reason) in counts {
            if !(lo..=hi).contains(&value) {
                return Err(SettingsError::Invalid { name, value: value as f64, reason });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_a_partial_document_loads() {
        Settings::default().validate().unwrap();
        let s: Settings = serde_json::from_str(r#"{"push_speed": 2.0, "samples": 5}"#).unwrap();
        assert_eq!((s.push_speed, s.samples, s.gap), (2.0, 5, 0.09));
    }

    #[test]
    fn bad_settings_are_refused() {
        assert!(serde_json::from_str::<Settings>(r#"{"push_sped": 1.0}"#).is_err());
        let bad = |f: fn(&mut Settings)| {
            let mut s = Settings::default();
            f(&mut s);
            s.validate().unwrap_err().to_string()
        };
        assert!(bad(|s| s.push_speed = -1.0).contains("push_speed"));
        assert!(bad(|s| s.hysteresis = f64::NAN).contains("hysteresis"));
        assert!(bad(|s| (s.gap, s.margin) = (0.01, 0.05)).contains("gap"));
        assert!(bad(|s| s.candidates = 0).contains("candidates"));
        assert!(bad(|s| s.lengths = 65).contains("lengths"));
    }
}
