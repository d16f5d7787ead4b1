//! Settings of the convex MPC (model §5-6 weights, horizon, solver tolerances).

use super::observer::{OffsetFree, OffsetFreeOverrides};
use super::schedule::{Schedule, N_SEGMENTS};
use crate::error::SettingsError;
use crate::estimator::EstimatorSettings;
use crate::geometry::Shape;
use crate::model::{Mode, PusherKind, NX};
use crate::sensing::SensingSettings;
use serde::{Deserialize, Serialize};

/// Settings of [`Mpc`](super::Mpc). `Default` and [`MpcSettings::paper`] give the paper's
/// values (model §5-6). A partial JSON/TOML document fills the missing fields from
/// `MpcSettings::paper(pusher)` of the document's `pusher` (point if absent), so a line
/// pusher document does not silently get the point pusher's weights; unknown keys are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MpcOverrides")]
pub struct MpcSettings {
    /// Which pusher the weights are for; must match the model. Fixed after construction.
    pub pusher: PusherKind,
    /// Horizon length `N` [steps]. Fixed after construction.
    pub horizon: usize,
    /// Discretisation step `h` [s].
    pub step: f64,
    /// Steps per segment; they must sum to `horizon`. Fixed after construction.
    pub segments: [usize; N_SEGMENTS],
    /// Diagonal of the stage state weight `Q` (on `[x, y, θ, p]` errors, SI units).
    pub q: [f64; NX],
    /// Diagonal of the terminal weight `Q_N`, added to `Q` on the last state.
    pub q_terminal: [f64; NX],
    /// Diagonal of the input weight `R`; length `nu` (3 point, 5 line), all `> 0`.
    pub r: Vec<f64>,
    /// Mode cost `W_m` of a non-sticking segment `m` (model §6), `>= 0`.
    pub mode_cost: [f64; N_SEGMENTS],
    /// The family-of-modes schedules, tried in order (no relaxed segments). The
    /// family-of-modes controller takes the best of them; every controller falls back to
    /// them when its own schedule fails. May be empty (then failures stop safely).
    pub family: Vec<Schedule>,
    /// Clarabel `tol_gap_abs` (absolute duality gap) [-].
    pub tol_gap_abs: f64,
    /// Clarabel `tol_gap_rel` (relative duality gap) [-].
    pub tol_gap_rel: f64,
    /// Clarabel `tol_feas` (relative primal/dual residual) [-].
    pub tol_feas: f64,
    /// Clarabel `tol_infeas_abs` (absolute infeasibility certificate) [-].
    pub tol_infeas_abs: f64,
    /// Clarabel `tol_infeas_rel` (relative infeasibility certificate) [-].
    pub tol_infeas_rel: f64,
    /// Clarabel's iterative refinement of every KKT solve. Off by default: on these small,
    /// well-scaled QPs it did not change any status or constraint violation measurably
    /// (violations stay below 1e-9, the fresh-solver objectives agree to 1e-7 relative),
    /// and turning it off makes each solve 2-2.5x faster.
    pub iterative_refinement: bool,
    /// Interior-point iteration limit per QP.
    pub max_iter: u32,
    /// Wall-clock limit per QP solve [s]; `None` = no limit.
    pub time_limit: Option<f64>,
    /// Offset-free tracking: a disturbance observer the MPC plans with
    /// ([`super::observer`]); off in [`MpcSettings::paper`].
    pub offset_free: OffsetFree,
    /// Planned lobe switches ([`crate::transition`], model §16): on an 8-track with the point
    /// pusher, where the nominal heading jumps and the contact can stay (the disk), the nominal
    /// crosses the switch on a planned sticking trajectory of the model instead. On in
    /// [`MpcSettings::default_for`], off in [`MpcSettings::paper`]; it changes nothing where
    /// no such switch exists (the square, polygon faces, the line pusher, other tracks).
    pub plan_switches: bool,
}

/// The family-of-modes default (after Hogan & Rodriguez, WAFR 2016): all sticking, and
/// sliding left / right in the first one or two segments with sticking after. Sliding early
/// is what recovers a tangential or angular error; the later segments stick so the slider
/// returns to the nominal sticking contact.
pub fn default_family() -> Vec<Schedule> {
    let (s, l, r) = (Mode::Stick, Mode::SlideLeft, Mode::SlideRight);
    let rest = [s; N_SEGMENTS];
    let mut one_l = rest;
    one_l[0] = l;
    let mut one_r = rest;
    one_r[0] = r;
    let mut two_l = one_l;
    two_l[1] = l;
    let mut two_r = one_r;
    two_r[1] = r;
    vec![
        Schedule::STICK,
        Schedule::from_modes(one_l),
        Schedule::from_modes(one_r),
        Schedule::from_modes(two_l),
        Schedule::from_modes(two_r),
    ]
}

impl MpcSettings {
    /// The paper's settings for `pusher` (model §5): `N = 35`, `h = 0.03`, segments
    /// `{1,5,5,5,5,5,5,4}`, the weights of model §5, `W = 0.1 (0,3,1,1,1,0,0,0)`, the
    /// [`default_family`], and solver tolerances of 1e-10 (gap, feasibility). The objective
    /// is flat in `u_0` (an error `δu` costs only `R δu²`), so a 1e-8 gap left `u_0` up to 7e-6
    /// off the exact optimum in 1-2 % of cases; 1e-10 brings it under 1e-7 for about 12 %
    /// more iterations. The exact search (model §6) resolves ties at `1e-6 |opt| + 1e-9`.
    pub fn paper(pusher: PusherKind) -> Self {
        let (q, q_terminal, r) = match pusher {
            PusherKind::Point => ([30.0, 30.0, 1.0, 0.0], [6000.0, 6000.0, 200.0, 0.0], vec![0.5, 0.5, 0.005]),
            PusherKind::Line => {
                ([10.0, 10.0, 10.0, 1.0], [2000.0, 2000.0, 2000.0, 200.0], vec![1.0, 1.0, 1.0, 1.0, 0.01])
            }
        };
        Self {
            pusher,
            horizon: 35,
            step: 0.03,
            segments: [1, 5, 5, 5, 5, 5, 5, 4],
            q,
            q_terminal,
            r,
            mode_cost: [0.0, 0.3, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0],
            family: default_family(),
            tol_gap_abs: 1e-10,
            tol_gap_rel: 1e-10,
            tol_feas: 1e-10,
            tol_infeas_abs: 1e-8,
            tol_infeas_rel: 1e-8,
            iterative_refinement: false,
            max_iter: 100,
            time_limit: None,
            offset_free: OffsetFree::off(),
            plan_switches: false,
        }
    }

    /// The project's default for `pusher`: the paper's settings with offset-free tracking
    /// on (the observer of [`super::observer`] at [`OffsetFree::default_for`]).
    pub fn default_for(pusher: PusherKind) -> Self {
        Self { offset_free: OffsetFree::default_for(pusher), plan_switches: true, ..Self::paper(pusher) }
    }

    /// Parses a JSON document (partial documents fill in from [`MpcSettings::paper`], a
    /// partial `offset_free` from [`OffsetFree::default_for`] the pusher) and validates it.
    pub fn from_json(s: &str) -> Result<Self, SettingsError> {
        let out: Self = serde_json::from_str(s).map_err(|e| SettingsError::Parse(e.to_string()))?;
        out.validate()?;
        Ok(out)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if self.horizon == 0 || self.horizon > 10_000 {
            return Err(SettingsError::Invalid {
                name: "mpc.horizon",
                value: self.horizon as f64,
                reason: "must be in 1..=10000",
            });
        }
        if !(self.step.is_finite() && self.step > 0.0) {
            return Err(SettingsError::Invalid {
                name: "mpc.step",
                value: self.step,
                reason: "must be finite and > 0",
            });
        }
        if self.segments.contains(&0) {
            return Err(SettingsError::Other { name: "mpc.segments", reason: "every segment needs at least one step" });
        }
        if self.segments.iter().sum::<usize>() != self.horizon {
            return Err(SettingsError::Other {
                name: "mpc.segments",
                reason: "segment lengths must sum to the horizon",
            });
        }
        for (name, w) in [("mpc.q", &self.q), ("mpc.q_terminal", &self.q_terminal)] {
            nonneg(name, w)?;
        }
        if self.r.len() != self.pusher.nu() {
            return Err(SettingsError::Other { name: "mpc.r", reason: "needs one weight per input (3 point, 5 line)" });
        }
        for &v in &self.r {
            if !(v.is_finite() && v > 0.0) {
                return Err(SettingsError::Invalid {
                    name: "mpc.r",
                    value: v,
                    reason: "input weights must be finite and > 0",
                });
            }
        }
        nonneg("mpc.mode_cost", &self.mode_cost)?;
        if self.family.iter().any(Schedule::has_relaxed) {
            return Err(SettingsError::Other {
                name: "mpc.family",
                reason: "family schedules cannot have relaxed segments",
            });
        }
        for (name, v) in [
            ("mpc.tol_gap_abs", self.tol_gap_abs),
            ("mpc.tol_gap_rel", self.tol_gap_rel),
            ("mpc.tol_feas", self.tol_feas),
            ("mpc.tol_infeas_abs", self.tol_infeas_abs),
            ("mpc.tol_infeas_rel", self.tol_infeas_rel),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return Err(SettingsError::Invalid { name, value: v, reason: "tolerances must lie in (0, 1)" });
            }
        }
        self.offset_free.validate()?;
        if self.max_iter == 0 {
            return Err(SettingsError::Invalid { name: "mpc.max_iter", value: 0.0, reason: "must be >= 1" });
        }
        if let Some(t) = self.time_limit {
            if !(t.is_finite() && t > 0.0) {
                return Err(SettingsError::Invalid {
                    name: "mpc.time_limit",
                    value: t,
                    reason: "must be finite and > 0 (or absent for no limit)",
                });
            }
        }
        Ok(())
    }

    /// Checks `self` as a replacement of `prev` in a running controller: valid, and the
    /// fields that fix the QP's structure (pusher, horizon, segments) unchanged.
    pub fn validate_as_update(&self, prev: &MpcSettings) -> Result<(), SettingsError> {
        self.validate()?;
        if self.pusher != prev.pusher {
            return Err(SettingsError::Fixed("mpc.pusher"));
        }
        if self.horizon != prev.horizon {
            return Err(SettingsError::Fixed("mpc.horizon"));
        }
        if self.segments != prev.segments {
            return Err(SettingsError::Fixed("mpc.segments"));
        }
        Ok(())
    }
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self::paper(PusherKind::Point)
    }
}

fn nonneg(name: &'static str, w: &[f64]) -> Result<(), SettingsError> {
    for &v in w {
        if !(v.is_finite() && v >= 0.0) {
            return Err(SettingsError::Invalid { name, value: v, reason: "weights must be finite and >= 0" });
        }
    }
    Ok(())
}

/// A partial [`MpcSettings`] document: the keys of [`MpcSettings`], each optional (unknown
/// keys are errors), and `paper`. Two documents take this form:
///
/// * a settings document (`MpcSettings`'s serde form): the missing fields are
///   [`MpcSettings::paper`]'s for the document's `pusher` (point if absent), and `paper` is
///   refused: such a document always starts from the paper's settings;
/// * a controller's overrides ([`MpcOverrides::resolve`], the controller spec's `mpc`):
///   the pusher is the controller model's (so `pusher` is refused) and the missing fields
///   are [`MpcSettings::default_for`] it, or [`MpcSettings::paper`]'s with `paper`.
///
/// In both, a partial `offset_free` fills in from the pusher's observer
/// ([`OffsetFree::default_for`]), with `paper` too.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcOverrides {
    /// [`MpcSettings::pusher`] of a settings document (refused by [`MpcOverrides::resolve`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pusher: Option<PusherKind>,
    /// [`MpcSettings::horizon`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub horizon: Option<usize>,
    /// [`MpcSettings::step`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step: Option<f64>,
    /// [`MpcSettings::segments`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub segments: Option<[usize; N_SEGMENTS]>,
    /// [`MpcSettings::q`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q: Option<[f64; NX]>,
    /// [`MpcSettings::q_terminal`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q_terminal: Option<[f64; NX]>,
    /// [`MpcSettings::r`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r: Option<Vec<f64>>,
    /// [`MpcSettings::mode_cost`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mode_cost: Option<[f64; N_SEGMENTS]>,
    /// [`MpcSettings::family`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub family: Option<Vec<Schedule>>,
    /// [`MpcSettings::tol_gap_abs`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tol_gap_abs: Option<f64>,
    /// [`MpcSettings::tol_gap_rel`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tol_gap_rel: Option<f64>,
    /// [`MpcSettings::tol_feas`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tol_feas: Option<f64>,
    /// [`MpcSettings::tol_infeas_abs`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tol_infeas_abs: Option<f64>,
    /// [`MpcSettings::tol_infeas_rel`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tol_infeas_rel: Option<f64>,
    /// [`MpcSettings::iterative_refinement`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterative_refinement: Option<bool>,
    /// [`MpcSettings::max_iter`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_iter: Option<u32>,
    /// [`MpcSettings::time_limit`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_limit: Option<f64>,
    /// [`MpcSettings::plan_switches`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan_switches: Option<bool>,
    /// [`MpcSettings::offset_free`]'s fields that are set (the others: the pusher's
    /// [`OffsetFree::default_for`]).
    #[serde(skip_serializing_if = "Option::is_none", deserialize_with = "offset_free_doc")]
    pub offset_free: Option<OffsetFreeOverrides>,
    /// A controller's base: `true` starts from [`MpcSettings::paper`] (offset-free off),
    /// `false` or absent from [`MpcSettings::default_for`].
    #[serde(skip_serializing_if = "Option::is_none", deserialize_with = "paper_doc")]
    pub paper: Option<bool>,
}

/// `offset_free` must be an object; its errors name it (serde's do not say where they are).
fn offset_free_doc<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<OffsetFreeOverrides>, D::Error> {
    use serde::de::Error;
    match Option::<serde_json::Value>::deserialize(d)? {
        None => Ok(None),
        Some(v @ serde_json::Value::Object(_)) => {
            serde_json::from_value(v).map(Some).map_err(|e| D::Error::custom(format!("offset_free: {e}")))
        }
        Some(v) => Err(D::Error::custom(format!("offset_free must be an object, got {v}"))),
    }
}

/// `paper` is a boolean; its error names it.
fn paper_doc<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<bool>, D::Error> {
    use serde::de::Error;
    Option::<bool>::deserialize(d).map_err(|_| D::Error::custom("mpc.paper must be true or false"))
}

impl MpcOverrides {
    /// The settings of a controller of `pusher`: these overrides on
    /// [`MpcSettings::default_for`] the pusher, or on [`MpcSettings::paper`] with `paper`,
    /// validated.
    ///
    /// # Errors
    /// A `pusher` key (the controller model's is used), invalid settings.
    pub fn resolve(&self, pusher: PusherKind) -> Result<MpcSettings, SettingsError> {
        if self.pusher.is_some() {
            return Err(SettingsError::Other { name: "mpc.pusher", reason: "the pusher is the controller model's" });
        }
        let base = if self.paper == Some(true) { MpcSettings::paper(pusher) } else { MpcSettings::default_for(pusher) };
        let out = self.apply(base);
        out.validate()?;
        Ok(out)
    }

    /// `d` with the fields set here replaced (`pusher` and `paper` pick the base, they are
    /// not applied).
    fn apply(&self, d: MpcSettings) -> MpcSettings {
        MpcSettings {
            pusher: d.pusher,
            horizon: self.horizon.unwrap_or(d.horizon),
            step: self.step.unwrap_or(d.step),
            segments: self.segments.unwrap_or(d.segments),
            q: self.q.unwrap_or(d.q),
            q_terminal: self.q_terminal.unwrap_or(d.q_terminal),
            r: self.r.clone().unwrap_or(d.r),
            mode_cost: self.mode_cost.unwrap_or(d.mode_cost),
            family: self.family.clone().unwrap_or(d.family),
            tol_gap_abs: self.tol_gap_abs.unwrap_or(d.tol_gap_abs),
            tol_gap_rel: self.tol_gap_rel.unwrap_or(d.tol_gap_rel),
            tol_feas: self.tol_feas.unwrap_or(d.tol_feas),
            tol_infeas_abs: self.tol_infeas_abs.unwrap_or(d.tol_infeas_abs),
            tol_infeas_rel: self.tol_infeas_rel.unwrap_or(d.tol_infeas_rel),
            iterative_refinement: self.iterative_refinement.unwrap_or(d.iterative_refinement),
            max_iter: self.max_iter.unwrap_or(d.max_iter),
            time_limit: self.time_limit.or(d.time_limit),
            offset_free: self.offset_free.map_or(d.offset_free, |o| o.apply(OffsetFree::default_for(d.pusher))),
            plan_switches: self.plan_switches.unwrap_or(d.plan_switches),
        }
    }
}

impl TryFrom<MpcOverrides> for MpcSettings {
    type Error = String;

    fn try_from(o: MpcOverrides) -> Result<Self, String> {
        if o.paper.is_some() {
            return Err("unknown field `paper`: a settings document starts from the paper's settings".into());
        }
        Ok(o.apply(MpcSettings::paper(o.pusher.unwrap_or(PusherKind::Point))))
    }
}

impl MpcSettings {
    /// The project's state estimator for a controller planning with these settings, when it
    /// is not told its camera (`Robot`, the controller node, the controller objects): the
    /// pusher's default ([`EstimatorSettings::default_for`]) when the MPC is offset-free (the
    /// project's default), none (the raw measurement, model §5) when it is not, as with `paper`
    /// settings. Every entry point that is given no estimator setting uses this or
    /// [`MpcSettings::estimator_for_camera`].
    pub fn default_estimator(&self) -> Option<EstimatorSettings> {
        self.offset_free.enabled.then(|| EstimatorSettings::default_for(self.pusher))
    }

    /// The project's state estimator for a simulated run whose controller reads `camera` at
    /// `control_rate` and pushes a slider of `shape` (`Sim`, `pushpy laps`):
    /// [`MpcSettings::default_estimator`] told the camera ([`EstimatorSettings::told_camera`]),
    /// except with the ideal camera on the square and the disk, which keep none. With a
    /// measurement that is the plant's state at every control instant, the observer tracks the
    /// disk and two of the square's four plant-pusher pairs better over 7 laps; on a polygon
    /// (the T) the estimator tracks better on both plants (docs/realtime.md).
    pub fn estimator_for_camera(
        &self,
        camera: &SensingSettings,
        control_rate: f64,
        shape: Shape,
    ) -> Option<EstimatorSettings> {
        if camera.is_ideal() && shape != Shape::Polygon {
            return None;
        }
        self.default_estimator().map(|e| e.told_camera(camera, control_rate))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_offset_free_fills_in_from_the_pushers_default() {
        let line = MpcSettings::from_json(r#"{"pusher": "line", "offset_free": {"integral_gain": 0.0}}"#).unwrap();
        assert_eq!(line.offset_free, OffsetFree { integral_gain: 0.0, ..OffsetFree::default_for(PusherKind::Line) });
        assert_eq!(line.offset_free.time_constant, 0.3);
        let point = MpcSettings::from_json(r#"{"offset_free": {}}"#).unwrap();
        assert_eq!(point.offset_free, OffsetFree::default_for(PusherKind::Point));
        // Without the key, the paper's (off).
        assert!(!MpcSettings::from_json(r#"{"pusher": "line"}"#).unwrap().offset_free.enabled);
        for bad in [r#"{"offset_free": 3}"#, r#"{"offset_free": {"integral_gian": 1}}"#] {
            assert!(MpcSettings::from_json(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn paper_values_validate_and_round_trip() {
        for kind in [PusherKind::Point, PusherKind::Line] {
            let s = MpcSettings::paper(kind);
            s.validate().unwrap();
            let text = serde_json::to_string(&s).unwrap();
            assert_eq!(MpcSettings::from_json(&text).unwrap(), s);
        }
    }

    #[test]
    fn partial_documents_fill_from_the_pusher() {
        let s = MpcSettings::from_json(r#"{"pusher": "line", "max_iter": 30}"#).unwrap();
        assert_eq!(s.r.len(), 5);
        assert_eq!(s.max_iter, 30);
        assert!(MpcSettings::from_json(r#"{"max_itr": 30}"#).is_err());
        // `paper` picks a controller's base; a settings document always starts from the paper's.
        assert!(MpcSettings::from_json(r#"{"paper": true}"#).is_err());
        assert!(MpcSettings::from_json(r#"{"family": ["0000000*"]}"#).is_err());
        assert!(MpcSettings::from_json(r#"{"horizon": 30}"#).is_err());
    }

    #[test]
    fn fixed_fields_are_rejected_on_update() {
        let a = MpcSettings::paper(PusherKind::Point);
        let mut b = a.clone();
        b.q[0] = 1.0;
        b.max_iter = 20;
        assert!(b.validate_as_update(&a).is_ok());
        let mut c = a.clone();
        c.segments = [5, 1, 5, 5, 5, 5, 5, 4];
        assert_eq!(c.validate_as_update(&a), Err(SettingsError::Fixed("mpc.segments")));
        let line = MpcSettings::paper(PusherKind::Line);
        assert!(line.validate_as_update(&a).is_err());
    }
}
