//! The controllers a robot or the runner can step (model §9): learned modes, the exact
//! search, the family of modes and sticking only, behind one enum.
//!
//! Every kind takes the same calls, in the vocabulary of [`crate::mpc`]:
//! [`Controller::step`] is stateful (the offset-free MPC observes the measured state, the
//! controller plans, the MPC remembers the applied input), [`Controller::plan`] plans for one
//! state and remembers nothing. It sits below [`crate::robot`] and [`crate::sim`], which
//! wrap it, and below the Python classes, which are views of it; it knows nothing of plants
//! or measurements.

use crate::classifier::Classifier;
use crate::clock::Monotonic;
use crate::error::{InputError, SettingsError};
use crate::estimator::{Estimator, EstimatorChoice, EstimatorSettings};
use crate::hybrid::HybridMpc;
use crate::model::{Model, State, MAX_NU};
use crate::mpc::{Fallback, Mpc, MpcOverrides, MpcSettings, Schedule, ScheduleSource, SolveStatus, StepResult};
use crate::trajectory::Track;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Which controller (model §9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// MPC (learned modes): classifier + convex MPC.
    Learned,
    /// MPC (MIQP): the exact search at every control step.
    Miqp,
    /// Family of modes: the best of a few fixed schedules.
    Fom,
    /// Sticking only.
    Stick,
}

impl ControllerKind {
    /// `"learned"`, `"miqp"`, `"fom"`, `"stick"`.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Learned => "learned",
            ControllerKind::Miqp => "miqp",
            ControllerKind::Fom => "fom",
            ControllerKind::Stick => "stick",
        }
    }

    /// Parses a name.
    pub fn parse(s: &str) -> Result<Self, SettingsError> {
        match s {
            "learned" => Ok(ControllerKind::Learned),
            "miqp" => Ok(ControllerKind::Miqp),
            "fom" => Ok(ControllerKind::Fom),
            "stick" => Ok(ControllerKind::Stick),
            _ => Err(SettingsError::Other { name: "controller", reason: "must be learned, miqp, fom or stick" }),
        }
    }
}

/// A controller on the convex MPC engine.
#[derive(Debug)]
pub enum Controller {
    /// Classifier + MPC.
    Learned {
        /// The MPC.
        mpc: Mpc,
        /// The schedule classifier.
        classifier: Classifier,
    },
    /// Exact search + MPC.
    Miqp(HybridMpc),
    /// Family of modes.
    Fom(Mpc),
    /// Sticking only.
    Stick(Mpc),
}

/// What one control step produced (a copy of the fields the trace keeps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Pusher velocity command `[vx, vy, ω]` (world).
    pub command: Vector3<f64>,
    /// Applied input `u_0` (padded).
    pub u0: [f64; MAX_NU],
    /// Schedule the command came from (`None` on a safe stop).
    pub schedule: Option<Schedule>,
    /// Objective of that schedule (QP + mode cost).
    pub objective: f64,
    /// QP status.
    pub status: SolveStatus,
    /// Fallback taken.
    pub fallback: Fallback,
    /// Interior-point iterations of the applied QP.
    pub iterations: u32,
    /// QPs solved in the step (search nodes for MIQP).
    pub qp_solves: u32,
    /// Wall time of the whole step (classifier or search included) [s].
    pub compute_time: f64,
    /// The exact search's certificate: `Some(true)` when it proved its schedule optimal,
    /// `Some(false)` when it stopped early (budget, node limit); `None` for other kinds.
    pub certified: Option<bool>,
    /// The search's proven relative gap `(J - J_lower) / |J|` (0 when certified, NaN for
    /// other kinds).
    pub gap: f64,
}

fn output(r: &StepResult, qp_solves: u32, compute_time: f64) -> ControlOutput {
    ControlOutput {
        command: r.command,
        u0: r.u0,
        schedule: r.schedule_used,
        objective: r.objective,
        status: r.status,
        fallback: r.fallback,
        iterations: r.iterations,
        qp_solves,
        compute_time,
        certified: None,
        gap: f64::NAN,
    }
}

impl Controller {
    /// Which controller this is.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Controller::Learned { .. } => ControllerKind::Learned,
            Controller::Miqp(_) => ControllerKind::Miqp,
            Controller::Fom(_) => ControllerKind::Fom,
            Controller::Stick(_) => ControllerKind::Stick,
        }
    }

    /// The controller's model.
    pub fn model(&mut self) -> Model {
        *self.mpc().model()
    }

    /// The controller's track.
    pub fn track(&mut self) -> &Track {
        self.mpc().track()
    }

    /// Sets the command-rate limit of the controller's MPC ([`Mpc::set_command_limit`]).
    pub fn set_command_limit(&mut self, limit: Option<([f64; 2], f64)>) {
        self.mpc().set_command_limit(limit);
    }

    fn mpc(&mut self) -> &mut Mpc {
        match self {
            Controller::Learned { mpc, .. } | Controller::Fom(mpc) | Controller::Stick(mpc) => mpc,
            Controller::Miqp(h) => h.mpc(),
        }
    }

    /// The controller's convex MPC (its settings, estimator, disturbance estimate).
    pub fn mpc_mut(&mut self) -> &mut Mpc {
        self.mpc()
    }

    /// The exact search of a `miqp` controller (`None` for other kinds).
    pub fn hybrid(&mut self) -> Option<&mut HybridMpc> {
        match self {
            Controller::Miqp(h) => Some(h),
            _ => None,
        }
    }

    /// The classifier of a `learned` controller (`None` for other kinds).
    pub fn classifier(&self) -> Option<&Classifier> {
        match self {
            Controller::Learned { classifier, .. } => Some(classifier),
            _ => None,
        }
    }

    /// The convex MPC of a learned, fom or stick controller (`None` for miqp, whose MPC
    /// belongs to its search).
    pub fn into_mpc(self) -> Option<Mpc> {
        match self {
            Controller::Learned { mpc, .. } | Controller::Fom(mpc) | Controller::Stick(mpc) => Some(mpc),
            Controller::Miqp(_) => None,
        }
    }

    /// The schedule the classifier of a `learned` controller predicts at `(t, x)` (`None`
    /// for other kinds).
    ///
    /// # Errors
    /// A non-finite time.
    pub fn predict(&self, t: f64, x: &State) -> Result<Option<Schedule>, InputError> {
        crate::error::check_finite("t", t)?;
        Ok(match self {
            Controller::Learned { mpc, classifier } => {
                Some(Schedule::from_modes(classifier.predict_on(mpc.model(), mpc.nominal(), t, x)))
            }
            _ => None,
        })
    }

    /// One control step at measured state `x`: observe, plan, remember.
    ///
    /// # Errors
    /// A non-finite state or time, or a pusher off the face.
    pub fn step(&mut self, t: f64, x: &State) -> Result<ControlOutput, InputError> {
        self.step_sampled(t, t, x)
    }

    /// [`Controller::step`] from a measurement sampled at `t_sample <= t` (a late camera
    /// frame): the state estimator, when set, predicts it forward to `t`.
    ///
    /// # Errors
    /// As [`Controller::step`].
    pub fn step_sampled(&mut self, t: f64, t_sample: f64, x: &State) -> Result<ControlOutput, InputError> {
        let start = Instant::now();
        Mpc::step_around(self, Controller::mpc, t, t_sample, x, |c| c.plan_inner(t, x, start), |o| o.u0)
    }

    /// [`Controller::step_sampled`] for a caller that applies the command as planned, with
    /// no robot layer between (the Python controllers' `step`): the estimator is told the
    /// command was sent, in contact, as [`crate::robot::Robot`] tells it what it sent.
    ///
    /// # Errors
    /// As [`Controller::step`].
    pub fn step_sent(&mut self, t: f64, t_sample: f64, x: &State) -> Result<ControlOutput, InputError> {
        let out = self.step_sampled(t, t_sample, x)?;
        if t.is_finite() && out.command.iter().all(|v| v.is_finite()) {
            self.record_sent(t, &out.command, true);
        }
        Ok(out)
    }

    /// The plan for state `x` at `t`, stateless: what [`Controller::step`] plans, without
    /// the observation and with nothing remembered (the exact search still keeps its warm
    /// start, which changes its work, never its label).
    ///
    /// # Errors
    /// As [`Controller::step`].
    pub fn plan(&mut self, t: f64, x: &State) -> Result<ControlOutput, InputError> {
        self.plan_inner(t, x, Instant::now())
    }

    /// The disturbance estimate of the offset-free MPC (zero when off).
    pub fn disturbance(&mut self) -> [f64; 4] {
        self.mpc().disturbance()
    }

    /// The integral action state of the offset-free MPC (zero when off).
    pub fn integral(&mut self) -> [f64; 2] {
        self.mpc().integral()
    }

    /// The next observation of the offset-free MPC is skipped (the command applied was
    /// not the controller's own).
    pub fn forget_step(&mut self) {
        self.mpc().forget_step();
    }

    /// Sets (or removes) the state estimator of the controller's MPC ([`Mpc::set_estimator`]).
    ///
    /// # Errors
    /// Invalid estimator settings.
    pub fn set_estimator(&mut self, settings: Option<EstimatorSettings>) -> Result<(), SettingsError> {
        self.mpc().set_estimator(settings)
    }

    /// The state estimator, when set.
    pub fn estimator(&mut self) -> Option<&Estimator> {
        self.mpc().estimator()
    }

    /// Records the command actually sent at `t` for the estimator ([`Mpc::record_sent`]).
    pub fn record_sent(&mut self, t: f64, v: &Vector3<f64>, in_contact: bool) {
        self.mpc().record_sent(t, v, in_contact);
    }

    /// Zeroes the offset-free MPC's disturbance estimate.
    pub fn reset_observer(&mut self) {
        self.mpc().reset_observer();
    }

    fn plan_inner(&mut self, t: f64, x: &State, start: Instant) -> Result<ControlOutput, InputError> {
        match self {
            Controller::Learned { mpc, classifier } => {
                crate::error::check_finite("t", t)?;
                // The state the QP plans from (the integral action's shift), so the schedule
                // is predicted for the problem that is solved.
                let xq = mpc.shifted(t, x);
                let modes = classifier.predict_on(mpc.model(), mpc.nominal(), t, &xq);
                let r = mpc.plan(t, x, ScheduleSource::Given(Schedule::from_modes(modes)))?;
                let mut best = output(r, r.qp_solves, 0.0);
                // Under a command-rate limit the predicted first mode may be out of reach in
                // one period (a velocity jump): plan from the mode the last command is in.
                if let Some((v_prev, dv)) = mpc.command_limit() {
                    let c = best.command;
                    let off = (c[0] - v_prev[0]).abs().max((c[1] - v_prev[1]).abs());
                    if off > 1.1 * dv {
                        // Relax the first segment to the friction cone: the command can then
                        // move continuously from the last one towards the predicted mode.
                        let relaxed = Schedule::from_modes(modes).with_segment(0, None);
                        let r2 = mpc.plan(t, x, ScheduleSource::Given(relaxed))?;
                        let second = output(r2, best.qp_solves + r2.qp_solves, 0.0);
                        let better =
                            second.status.is_ok() && (!best.status.is_ok() || second.objective < best.objective);
                        if better {
                            best = second;
                        } else {
                            best.qp_solves = second.qp_solves;
                        }
                    }
                }
                best.compute_time = start.elapsed().as_secs_f64();
                Ok(best)
            }
            Controller::Miqp(h) => {
                // The search's budget runs on the monotonic clock, read from here.
                let (r, sol) = h.plan_on(t, x, &Monotonic)?;
                // Every QP the step solved: the search's nodes, their re-solves, the MPC's own.
                let nodes = (sol.search.nodes + sol.resolves) as u32 + r.qp_solves;
                let mut out = output(r, nodes, start.elapsed().as_secs_f64());
                let s = &sol.search;
                out.certified = Some(s.certified);
                out.gap = if s.certified {
                    0.0
                } else if s.feasible && s.objective.is_finite() {
                    ((s.objective - s.lower_bound) / s.objective.abs().max(1e-12)).max(0.0)
                } else {
                    f64::INFINITY
                };
                Ok(out)
            }
            Controller::Fom(mpc) => {
                let r = mpc.plan(t, x, ScheduleSource::Family)?;
                let q = r.qp_solves;
                Ok(output(r, q, start.elapsed().as_secs_f64()))
            }
            Controller::Stick(mpc) => {
                let r = mpc.plan(t, x, ScheduleSource::STICKING)?;
                let q = r.qp_solves;
                Ok(output(r, q, start.elapsed().as_secs_f64()))
            }
        }
    }
}

/// Everything that builds a [`Controller`], as one serde document (the controller node's
/// configuration uses it): the kind, the model, the track, the learned model file and the
/// settings overrides. Missing keys take the project's defaults.
///
/// `mpc` holds overrides of [`MpcSettings::default_for`] the pusher (`{"paper": true}`
/// starts from model §5's settings instead, offset-free off: [`MpcOverrides`]); `estimator`
/// is `null` (the project's default, [`MpcSettings::default_estimator`]: on when the MPC is
/// offset-free, off with `paper`), `false` (off: the observer), `true` (the pusher's
/// defaults) or an object of overrides of [`EstimatorSettings::default_for`]
/// ([`EstimatorChoice`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerSpec {
    /// Which controller.
    pub kind: ControllerKind,
    /// The slider.
    pub slider: crate::geometry::SliderParams,
    /// The pusher.
    pub pusher: crate::model::PusherParams,
    /// The nominal trajectory (`None`: the paper's 8-track).
    pub track: Option<Track>,
    /// The classifier's weights (learned: this or `default_model_path`; miqp: optional warm
    /// hint).
    pub model_path: Option<std::path::PathBuf>,
    /// The weights a learned controller takes when `model_path` is `None` (the Python
    /// package's shipped model for the pusher and slider); never used by other kinds. Not
    /// part of the serde document: the caller that knows where the shipped files are sets it.
    #[serde(skip)]
    pub default_model_path: Option<std::path::PathBuf>,
    /// Accept a learned model labelled with other settings (the differences are returned).
    pub allow_model_mismatch: bool,
    /// MPC settings overrides (`null` in a document: none).
    #[serde(deserialize_with = "null_is_default")]
    pub mpc: MpcOverrides,
    /// The state estimator.
    pub estimator: EstimatorChoice,
    /// Budget of the exact search per step [s] (miqp; `None`: unbudgeted).
    pub search_budget: Option<f64>,
}

impl Default for ControllerSpec {
    fn default() -> Self {
        Self {
            kind: ControllerKind::Learned,
            slider: Default::default(),
            pusher: Default::default(),
            track: None,
            model_path: None,
            default_model_path: None,
            allow_model_mismatch: false,
            mpc: MpcOverrides::default(),
            estimator: EstimatorChoice::Default,
            search_budget: None,
        }
    }
}

impl ControllerSpec {
    /// The model of the spec.
    ///
    /// # Errors
    /// Invalid slider or pusher parameters.
    pub fn model(&self) -> Result<Model, SettingsError> {
        Model::new(self.slider, self.pusher)
    }

    /// The MPC settings: the overrides on the pusher's defaults ([`MpcOverrides::resolve`]).
    ///
    /// # Errors
    /// Invalid settings.
    pub fn mpc_settings(&self, model: &Model) -> Result<MpcSettings, SettingsError> {
        self.mpc.resolve(model.kind())
    }

    /// The estimator settings (`None`: off; [`EstimatorChoice::resolve`], the default being
    /// [`MpcSettings::default_estimator`]).
    ///
    /// # Errors
    /// Invalid settings (the estimator's, or for the default the MPC's).
    pub fn estimator_settings(&self, model: &Model) -> Result<Option<EstimatorSettings>, SettingsError> {
        let default = match self.estimator {
            EstimatorChoice::Default => self.mpc_settings(model)?.default_estimator(),
            _ => None,
        };
        self.estimator.resolve(model.kind(), default)
    }

    /// The weights file a learned controller of this spec loads (`model_path`, else
    /// `default_model_path`); `None` for other kinds.
    pub fn learned_model_path(&self) -> Option<&std::path::Path> {
        match self.kind {
            ControllerKind::Learned => self.model_path.as_deref().or(self.default_model_path.as_deref()),
            _ => None,
        }
    }

    /// Builds the controller; returns it with the model mismatches `allow_model_mismatch`
    /// accepted (empty otherwise).
    ///
    /// # Errors
    /// Invalid settings, a missing, corrupt or mismatched weights file, a solver that
    /// cannot be set up.
    pub fn build(&self) -> Result<(Controller, Vec<String>), crate::error::Error> {
        use crate::mlp::{Expect, Mlp};
        let model = self.model()?;
        let track = self.track.clone().unwrap_or_else(Track::paper).prepared()?;
        let settings = self.mpc_settings(&model)?;
        let expect = Expect { pusher: model.kind(), segments: &settings.segments };
        let mpc = || Mpc::new(model, track.clone(), settings.clone());
        let (mut ctrl, accepted) = match self.kind {
            // Frictionless contact has one mode (model §14): nothing to learn or search, every
            // schedule source plans it, so a learned controller needs no model.
            ControllerKind::Learned if model.frictionless() && self.model_path.is_none() => {
                (Controller::Fom(mpc()?), Vec::new())
            }
            ControllerKind::Learned => {
                let path = self
                    .model_path
                    .as_ref()
                    .or(self.default_model_path.as_ref())
                    .ok_or(SettingsError::Other { name: "model_path", reason: "the learned controller needs one" })?;
                let mlp = Mlp::load(path, &expect)?;
                mirror_allowed(&mlp, &model)?;
                let recorded = mlp.meta().labelled_with.as_deref().cloned();
                let accepted =
                    crate::provenance::check(recorded.as_ref(), &model, &settings).accept(self.allow_model_mismatch)?;
                (Controller::Learned { mpc: mpc()?, classifier: Classifier::new(mlp) }, accepted)
            }
            ControllerKind::Miqp => {
                if let Some(b) = self.search_budget {
                    if !(b.is_finite() && b > 0.0 && b <= 10.0) {
                        return Err(SettingsError::Invalid {
                            name: "search_budget",
                            value: b,
                            reason: "must be in (0, 10] s",
                        }
                        .into());
                    }
                }
                let search = crate::hybrid::SearchSettings { budget: self.search_budget, ..Default::default() };
                let mut h = HybridMpc::new(model, track.clone(), settings.clone(), search)?;
                if let Some(path) = &self.model_path {
                    // Only a warm incumbent: it changes the work, never the result.
                    let mlp = Mlp::load(path, &expect)?;
                    mirror_allowed(&mlp, &model)?;
                    h.set_classifier(Some(Classifier::new(mlp)))?;
                }
                (Controller::Miqp(h), Vec::new())
            }
            ControllerKind::Fom => (Controller::Fom(mpc()?), Vec::new()),
            ControllerKind::Stick => (Controller::Stick(mpc()?), Vec::new()),
        };
        ctrl.set_estimator(self.estimator_settings(&model)?)?;
        Ok((ctrl, accepted))
    }
}

/// A field whose `null` in a document is its default.
fn null_is_default<'de, D: serde::Deserializer<'de>, T: Default + Deserialize<'de>>(d: D) -> Result<T, D::Error> {
    Option::<T>::deserialize(d).map(Option::unwrap_or_default)
}

/// A network trained with the mirror symmetry (model §7) only fits a slider and face that are
/// their own mirror image ([`crate::Slider::mirror_symmetric`]).
fn mirror_allowed(mlp: &crate::mlp::Mlp, model: &Model) -> Result<(), SettingsError> {
    if mlp.meta().symmetry && !model.slider().mirror_symmetric() {
        return Err(SettingsError::Other {
            name: "model_path",
            reason: "the model mirrors its inputs on counter-clockwise turns, but this slider and face are not mirror-symmetric (label and train without symmetry)",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PusherKind;
    use crate::mpc::OffsetFree;
    use serde_json::{json, Value};

    const PUSHERS: [PusherKind; 2] = [PusherKind::Point, PusherKind::Line];

    /// The settings a controller document resolves to, as a document's reader sees them: a
    /// parse error or a resolution error as text.
    fn resolved(
        kind: PusherKind,
        mpc: Value,
        estimator: Value,
    ) -> Result<(MpcSettings, Option<EstimatorSettings>), String> {
        let doc = json!({"pusher": {"kind": kind.name()}, "mpc": mpc, "estimator": estimator});
        let spec: ControllerSpec = serde_json::from_value(doc).map_err(|e| e.to_string())?;
        let model = spec.model().map_err(|e| e.to_string())?;
        let mpc = spec.mpc_settings(&model).map_err(|e| e.to_string())?;
        let est = spec.estimator_settings(&model).map_err(|e| e.to_string())?;
        Ok((mpc, est))
    }

    #[test]
    fn mpc_overrides_resolve_on_the_pushers_default_or_the_papers() {
        for kind in PUSHERS {
            let (s, e) = resolved(kind, json!({}), Value::Null).unwrap();
            assert_eq!(s, MpcSettings::default_for(kind));
            assert_eq!(e, Some(EstimatorSettings::default_for(kind)), "offset-free: the estimator is on");
            let (s, e) = resolved(kind, json!({"paper": true}), Value::Null).unwrap();
            assert_eq!(s, MpcSettings::paper(kind));
            assert_eq!(e, None, "paper: the raw measurement");
            assert_eq!(resolved(kind, json!({"paper": false}), Value::Null).unwrap().0, MpcSettings::default_for(kind));
            let (s, _) = resolved(kind, json!({"max_iter": 30, "q": [1.0, 2.0, 3.0, 4.0]}), Value::Null).unwrap();
            assert_eq!(s, MpcSettings { max_iter: 30, q: [1.0, 2.0, 3.0, 4.0], ..MpcSettings::default_for(kind) });
            let doc = json!({"paper": true, "time_limit": 0.01, "family": ["00000000", "10000000"]});
            let (s, _) = resolved(kind, doc, Value::Null).unwrap();
            let family = vec![Schedule::STICK, Schedule::parse("10000000").unwrap()];
            assert_eq!(s, MpcSettings { time_limit: Some(0.01), family, ..MpcSettings::paper(kind) });
            // A partial offset_free fills in from the pusher's observer, with paper too.
            let of = OffsetFree { integral_gain: 0.0, ..OffsetFree::default_for(kind) };
            let (s, _) = resolved(kind, json!({"offset_free": {"integral_gain": 0.0}}), Value::Null).unwrap();
            assert_eq!(s, MpcSettings { offset_free: of, ..MpcSettings::default_for(kind) });
            let (s, e) = resolved(kind, json!({"paper": true, "offset_free": {"enabled": true}}), Value::Null).unwrap();
            assert_eq!(s, MpcSettings { offset_free: OffsetFree::default_for(kind), ..MpcSettings::paper(kind) });
            assert_eq!(e, Some(EstimatorSettings::default_for(kind)));
        }
        let line_r = json!({"r": [1.0, 1.0, 1.0, 1.0, 2.0]});
        assert_eq!(resolved(PusherKind::Line, line_r, Value::Null).unwrap().0.r, vec![1.0, 1.0, 1.0, 1.0, 2.0]);
        assert!(resolved(PusherKind::Line, json!({"r": [1.0, 1.0, 1.0]}), Value::Null).is_err());
    }

    #[test]
    fn estimator_choices_resolve_as_documented() {
        for kind in PUSHERS {
            let base = EstimatorSettings::default_for(kind);
            assert_eq!(resolved(kind, json!({}), json!(false)).unwrap().1, None);
            assert_eq!(resolved(kind, json!({"paper": true}), json!(true)).unwrap().1, Some(base));
            assert_eq!(resolved(kind, json!({}), json!({})).unwrap().1, Some(base));
            let doc = json!({"gate": 50.0, "latency_compensation": false});
            let want = EstimatorSettings { gate: 50.0, latency_compensation: false, ..base };
            assert_eq!(resolved(kind, json!({"paper": true}), doc).unwrap().1, Some(want));
            let off = EstimatorSettings { enabled: false, ..base };
            assert_eq!(resolved(kind, json!({}), json!({"enabled": false})).unwrap().1, Some(off));
        }
    }

    #[test]
    fn unknown_keys_and_bad_values_are_rejected_by_name() {
        let p = PusherKind::Point;
        for (mpc, est, name) in [
            (json!({"max_itr": 1}), Value::Null, "max_itr"),
            (json!({"pusher": "line"}), Value::Null, "pusher"),
            (json!({"paper": "yes"}), Value::Null, "paper"),
            (json!({"offset_free": 3}), Value::Null, "offset_free must be an object"),
            (json!({"offset_free": {"integral_gian": 1}}), Value::Null, "offset_free"),
            (json!({"offset_free": {"integral_gian": 1}}), Value::Null, "integral_gian"),
            (json!({"offset_free": {"enabled": true, "time_constant": 0.0}}), json!(false), "time_constant"),
            (json!({"horizon": 0}), json!(false), "horizon"),
            (json!({"max_iter": "x"}), json!(false), "invalid type"),
            (json!({}), json!({"gaet": 1}), "gaet"),
            (json!({}), json!({"gate": -1.0}), "gate"),
            (json!({}), json!({"gate": "x"}), "invalid type"),
        ] {
            let err = resolved(p, mpc.clone(), est.clone()).unwrap_err();
            assert!(err.contains(name), "{mpc} {est}: {err}");
        }
        for est in [json!("on"), json!(3), json!([true])] {
            assert!(resolved(p, json!({}), est.clone()).is_err(), "{est}");
        }
    }

    #[test]
    fn the_default_spec_and_overrides_round_trip_as_documents() {
        let doc = serde_json::to_value(ControllerSpec::default()).unwrap();
        assert_eq!((&doc["mpc"], &doc["estimator"]), (&json!({}), &Value::Null));
        let given = json!({
            "pusher": {"kind": "line"},
            "mpc": {"paper": true, "max_iter": 40, "offset_free": {"enabled": true}},
            "estimator": {"gate": 30.0},
        });
        let spec: ControllerSpec = serde_json::from_value(given).unwrap();
        let again: ControllerSpec = serde_json::from_value(serde_json::to_value(&spec).unwrap()).unwrap();
        let model = spec.model().unwrap();
        assert_eq!(again.mpc_settings(&model).unwrap(), spec.mpc_settings(&model).unwrap());
        assert_eq!(again.estimator_settings(&model).unwrap(), spec.estimator_settings(&model).unwrap());
        for choice in [json!(false), json!(true)] {
            let spec: ControllerSpec = serde_json::from_value(json!({ "estimator": choice })).unwrap();
            assert_eq!(serde_json::to_value(&spec).unwrap()["estimator"], choice);
        }
    }
}
