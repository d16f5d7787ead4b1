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
use crate::estimator::{Estimator, EstimatorSettings};
use crate::hybrid::HybridMpc;
use crate::model::{Model, State, MAX_NU};
use crate::mpc::{Fallback, Mpc, Schedule, ScheduleSource, SolveStatus, StepResult};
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
                Some(Schedule::from_modes(classifier.predict(mpc.model(), mpc.track(), t, x)))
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
                let modes = classifier.predict(mpc.model(), mpc.track(), t, &xq);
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
/// starts from model §5's settings instead, offset-free off); `estimator` is `null` (the
/// project's default, [`crate::mpc::MpcSettings::default_estimator`]: on when the MPC is offset-free,
/// off with `paper`), `false` (off: the observer), `true` (the pusher's defaults) or an
/// object of overrides of [`EstimatorSettings::default_for`].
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
    /// MPC settings overrides.
    pub mpc: serde_json::Value,
    /// Estimator: `null`, a boolean or overrides.
    pub estimator: serde_json::Value,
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
            mpc: serde_json::json!({}),
            estimator: serde_json::Value::Null,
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

    /// The MPC settings: the overrides on the pusher's defaults.
    ///
    /// # Errors
    /// Unknown or invalid settings.
    pub fn mpc_settings(&self, model: &Model) -> Result<crate::mpc::MpcSettings, SettingsError> {
        let mut obj = match &self.mpc {
            serde_json::Value::Null => serde_json::json!({}),
            v => v.clone(),
        };
        let map =
            obj.as_object_mut().ok_or(SettingsError::Other { name: "mpc", reason: "must be an object of settings" })?;
        if map.contains_key("pusher") {
            return Err(SettingsError::Other { name: "mpc.pusher", reason: "the pusher is the spec's" });
        }
        let paper = match map.remove("paper") {
            None => false,
            Some(serde_json::Value::Bool(b)) => b,
            Some(_) => return Err(SettingsError::Other { name: "mpc.paper", reason: "must be true or false" }),
        };
        if !paper && !map.contains_key("offset_free") {
            let d = crate::mpc::MpcSettings::default_for(model.kind()).offset_free;
            map.insert("offset_free".into(), serde_json::to_value(d).map_err(|e| SettingsError::Parse(e.to_string()))?);
        }
        map.insert("pusher".into(), serde_json::Value::String(model.kind().name().into()));
        crate::mpc::MpcSettings::from_json(&obj.to_string())
    }

    /// The estimator settings (`None`: off).
    ///
    /// # Errors
    /// Unknown or invalid settings (the estimator's, or for `null` the MPC's), or a value
    /// that is neither null, a boolean nor an object.
    pub fn estimator_settings(&self, model: &Model) -> Result<Option<EstimatorSettings>, SettingsError> {
        let base = EstimatorSettings::default_for(model.kind());
        match &self.estimator {
            serde_json::Value::Null => Ok(self.mpc_settings(model)?.default_estimator()),
            serde_json::Value::Bool(false) => Ok(None),
            serde_json::Value::Bool(true) => Ok(Some(base)),
            serde_json::Value::Object(o) => {
                let mut b = serde_json::to_value(base).map_err(|e| SettingsError::Parse(e.to_string()))?;
                if let Some(m) = b.as_object_mut() {
                    for (k, v) in o {
                        m.insert(k.clone(), v.clone());
                    }
                }
                EstimatorSettings::from_json(&b.to_string()).map(Some)
            }
            _ => Err(SettingsError::Other { name: "estimator", reason: "must be null, a boolean or an object" }),
        }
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
