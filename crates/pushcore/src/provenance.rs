//! What a learned model's labels were made with, and whether a controller may use it.
//!
//! A network predicts the exact search's labels (model §6-7), and a label is a function of the
//! MPC settings and of the model (slider and pusher) it was computed with. A weights file
//! therefore records them ([`LabelSettings`], `format_version = "2"` of [`crate::mlp`]), and
//! a learned controller compares them with its own before it runs ([`check`]).
//!
//! # Policy
//!
//! Every field of the MPC settings, the slider and the pusher is **label-relevant** (a
//! difference is refused) except these, which cannot change a label:
//!
//! * `mpc.offset_free.*`: labels are made at a zero disturbance estimate and a zero
//!   integral state (the labeller never observes), so the observer's and the integral
//!   action's settings do not enter them (labels at a *given* disturbance,
//!   `HybridMpc.label_batch(disturbances=..)`, are a study outside `pushpy dataset`: the
//!   disturbance is then an input, like the state, not a setting);
//! * `mpc.family`: the label is the minimum over all `3^8` schedules (model §6), whatever
//!   incumbents the search is seeded with; the family only seeds the plain search and is
//!   the controller's fallback;
//! * `mpc.plan_switches`: the labeller samples states about the track's own nominal and
//!   labels them there (`trainer.dataset` turns planned switches off), so a label is the
//!   schedule for an error from the nominal, whichever nominal a controller then tracks.
//!
//! `tests/test_provenance.py` labels random states under both values of each ignored field
//! and requires identical labels, so that test fails if either starts to enter the labels.
//! Solver tolerances, `max_iter`, `time_limit` and `iterative_refinement` stay relevant:
//! they decide near-ties and which QPs fail, and so can change labels. The slider's shape
//! and size and the pusher's kind, `mu_p` and `line_width` are always relevant.
//!
//! A file without recorded settings (`format_version = "1"`) is refused as
//! [`MismatchError::Unrecorded`]. An explicit override accepts any mismatch; what it
//! accepted is returned so that the caller can report it.
//!
//! # Comparison
//!
//! Both sides are compared as their serde JSON documents, field by field (arrays element by
//! element), so a field added to [`SliderParams`], [`PusherParams`] or [`MpcSettings`] is
//! compared without changes here. A recorded document is read through the type (missing
//! fields take their serde defaults, as any partial settings document does), so a field
//! added later with a default equal to the old behaviour leaves older files matching.
//! Numbers are equal within `1e-12` relative (an `f64` survives a JSON round trip, but not
//! necessarily every tool's); everything else must be identical.

pub use crate::error::{Difference, MismatchError};
use crate::geometry::SliderParams;
use crate::model::{Model, PusherParams};
use crate::mpc::MpcSettings;
use serde_json::Value;

/// Field prefixes that cannot change a label, with the reason (module docs).
pub const IGNORED: [(&str, &str); 3] = [
    ("mpc.offset_free", "labels are made at a zero disturbance estimate and integral state"),
    ("mpc.family", "the label is the minimum over all schedules, whatever the search is seeded with"),
    ("mpc.plan_switches", "labels are made about the track's own nominal: the labeller plans no switch"),
];

/// Relative tolerance of number comparisons.
const REL_TOL: f64 = 1e-12;

/// The settings a model's labels were made with.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelSettings {
    /// The MPC settings of the exact search (model §5-6).
    pub mpc: MpcSettings,
    /// The slider.
    pub slider: SliderParams,
    /// The pusher.
    pub pusher: PusherParams,
}

impl LabelSettings {
    /// The settings of a controller built from `model` and `settings`.
    pub fn of(model: &Model, settings: &MpcSettings) -> Self {
        Self { mpc: settings.clone(), slider: *model.slider().params(), pusher: *model.pusher() }
    }

    /// `{"mpc": .., "slider": .., "pusher": ..}`, each the serde document of its type.
    pub fn to_json(&self) -> Value {
        serde_json::json!({
            "mpc": to_value(&self.mpc),
            "slider": to_value(&self.slider),
            "pusher": to_value(&self.pusher),
        })
    }
}

fn to_value<T: serde::Serialize>(v: &T) -> Value {
    // The settings types serialise plain structs of numbers, strings and arrays.
    serde_json::to_value(v).unwrap_or(Value::Null)
}

/// Whether a difference in `field` (a dotted path) can change a label (module docs).
pub fn label_relevant(field: &str) -> bool {
    !IGNORED.iter().any(|(prefix, _)| {
        field.strip_prefix(prefix).is_some_and(|rest| rest.is_empty() || rest.starts_with(['.', '[']))
    })
}

/// The outcome of comparing a model's record with a controller.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ModelCheck {
    /// The file records no settings.
    pub unrecorded: bool,
    /// Label-relevant differences.
    pub refused: Vec<Difference>,
    /// Differences in fields that cannot change a label ([`IGNORED`]).
    pub ignored: Vec<Difference>,
}

/// Compares the settings recorded in a model (`None`: none recorded) with a controller's.
pub fn check(recorded: Option<&LabelSettings>, model: &Model, settings: &MpcSettings) -> ModelCheck {
    let Some(rec) = recorded else {
        return ModelCheck { unrecorded: true, ..Default::default() };
    };
    let mut all = Vec::new();
    diff("", &rec.to_json(), &LabelSettings::of(model, settings).to_json(), &mut all);
    let (refused, ignored) = all.into_iter().partition(|d| label_relevant(&d.field));
    ModelCheck { unrecorded: false, refused, ignored }
}

impl ModelCheck {
    /// Whether the model may serve the controller without an override.
    pub fn is_match(&self) -> bool {
        !self.unrecorded && self.refused.is_empty()
    }

    /// Without `allow_mismatch`, `Ok` only for a match. With it, always `Ok`, holding one
    /// line per accepted mismatch (empty for a match), for the caller to report.
    ///
    /// # Errors
    /// [`MismatchError`] when the model does not match and no override is given.
    pub fn accept(&self, allow_mismatch: bool) -> Result<Vec<String>, MismatchError> {
        match (self.is_match(), allow_mismatch) {
            (true, _) => Ok(Vec::new()),
            (false, true) if self.unrecorded => Ok(vec![MismatchError::Unrecorded.to_string()]),
            (false, true) => Ok(self.refused.iter().map(Difference::to_string).collect()),
            (false, false) if self.unrecorded => Err(MismatchError::Unrecorded),
            (false, false) => Err(MismatchError::Differs(self.refused.clone())),
        }
    }
}

fn show(v: Option<&Value>) -> String {
    v.map_or_else(|| "(absent)".to_string(), Value::to_string)
}

fn same_number(a: &Value, b: &Value) -> Option<bool> {
    let (x, y) = (a.as_f64()?, b.as_f64()?);
    Some(x == y || (x - y).abs() <= REL_TOL * x.abs().max(y.abs()))
}

fn child(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

fn diff(path: &str, a: &Value, b: &Value, out: &mut Vec<Difference>) {
    match (a, b) {
        (Value::Object(ma), Value::Object(mb)) => {
            let keys = ma.keys().chain(mb.keys().filter(|k| !ma.contains_key(*k)));
            for k in keys {
                let p = child(path, k);
                match (ma.get(k), mb.get(k)) {
                    (Some(x), Some(y)) => diff(&p, x, y, out),
                    (x, y) => out.push(Difference { field: p, labelled: show(x), controller: show(y) }),
                }
            }
        }
        (Value::Array(xa), Value::Array(xb)) if xa.len() == xb.len() => {
            for (i, (x, y)) in xa.iter().zip(xb).enumerate() {
                diff(&format!("{path}[{i}]"), x, y, out);
            }
        }
        _ => {
            if !same_number(a, b).unwrap_or(a == b) {
                out.push(Difference { field: path.to_string(), labelled: a.to_string(), controller: b.to_string() });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PusherKind;

    fn paper(kind: PusherKind) -> (Model, MpcSettings) {
        (Model::paper(kind), MpcSettings::paper(kind))
    }

    #[test]
    fn the_same_settings_match() {
        for kind in [PusherKind::Point, PusherKind::Line] {
            let (m, s) = paper(kind);
            let c = check(Some(&LabelSettings::of(&m, &s)), &m, &s);
            assert!(c.is_match() && c.refused.is_empty() && c.ignored.is_empty(), "{c:?}");
            assert_eq!(c.accept(false), Ok(vec![]));
        }
    }

    #[test]
    fn every_relevant_difference_is_named_with_both_values() {
        let (m, s) = paper(PusherKind::Point);
        let rec = LabelSettings::of(&m, &s);
        let mut s2 = s.clone();
        s2.q[3] = 3000.0;
        s2.tol_feas = 1e-8;
        let slider = SliderParams { a: 0.1, ..*m.slider().params() };
        let m2 = Model::new(slider, PusherParams { mu_p: 0.25, ..*m.pusher() }).unwrap();
        let c = check(Some(&rec), &m2, &s2);
        let got: Vec<String> = c.refused.iter().map(Difference::to_string).collect();
        for want in [
            "mpc.q[3]: model labelled with 0.0, controller has 3000.0",
            "mpc.tol_feas: model labelled with 1e-10, controller has 1e-8",
            "slider.a: model labelled with 0.09, controller has 0.1",
            "pusher.mu_p: model labelled with 0.3, controller has 0.25",
        ] {
            assert!(got.iter().any(|g| g == want), "{want:?} not in {got:?}");
        }
        assert_eq!(got.len(), 4, "{got:?}");
        let e = c.accept(false).unwrap_err();
        assert!(e.to_string().contains("mpc.q[3]: model labelled with 0.0, controller has 3000.0"), "{e}");
        assert_eq!(c.accept(true).unwrap(), got);
    }

    #[test]
    fn observer_and_family_differences_are_ignored_and_kept() {
        let (m, s) = paper(PusherKind::Line);
        let rec = LabelSettings::of(&m, &s);
        let mut s2 = MpcSettings::default_for(PusherKind::Line);
        s2.offset_free.time_constant = 0.5;
        s2.family.clear();
        let c = check(Some(&rec), &m, &s2);
        assert!(c.is_match(), "{c:?}");
        assert!(c
            .ignored
            .iter()
            .any(|d| d.to_string() == "mpc.offset_free.enabled: model labelled with false, controller has true"));
        assert!(c.ignored.iter().any(|d| d.field == "mpc.offset_free.time_constant"));
        assert!(c.ignored.iter().any(|d| d.field == "mpc.family"));
    }

    #[test]
    fn relevance_matches_whole_path_components() {
        assert!(!label_relevant("mpc.offset_free"));
        assert!(!label_relevant("mpc.offset_free.enabled"));
        assert!(!label_relevant("mpc.family[2]"));
        assert!(label_relevant("mpc.offset_freedom"));
        assert!(label_relevant("mpc.q[0]"));
        assert!(label_relevant("slider.a"));
        assert!(label_relevant("pusher.line_width"));
    }

    #[test]
    fn a_file_without_settings_needs_the_override() {
        let (m, s) = paper(PusherKind::Point);
        let c = check(None, &m, &s);
        assert!(c.unrecorded && !c.is_match());
        assert_eq!(c.accept(false), Err(MismatchError::Unrecorded));
        let lines = c.accept(true).unwrap();
        assert_eq!(lines.len(), 1);
        assert!(lines[0].contains("records no label settings"));
    }

    #[test]
    fn numbers_compare_with_a_relative_tolerance() {
        let mut out = Vec::new();
        let x = 0.03f64;
        diff("v", &serde_json::json!(x), &serde_json::json!(f64::from_bits(x.to_bits() + 1)), &mut out);
        assert!(out.is_empty());
        diff("v", &serde_json::json!(x), &serde_json::json!(x * (1.0 + 1e-9)), &mut out);
        assert_eq!(out.len(), 1);
        out.clear();
        diff("v", &serde_json::json!(null), &serde_json::json!(0.0), &mut out);
        diff("w", &serde_json::json!({"a": 1}), &serde_json::json!({"b": 1}), &mut out);
        let got: Vec<String> = out.iter().map(Difference::to_string).collect();
        assert_eq!(
            got,
            [
                "v: model labelled with null, controller has 0.0",
                "w.a: model labelled with 1, controller has (absent)",
                "w.b: model labelled with (absent), controller has 1"
            ]
        );
    }
}
