//! `Mpc`, `HybridMpc`, `LearnedMpc`: views of `pushcore::controller::Controller` (and of
//! the convex `pushcore::mpc::Mpc` for a schedule given with each call), every one built by
//! `ControllerSpec::build` ([`build_controller`], which `Sim` and `Robot` use too). This
//! module converts arguments and results; solves run with the GIL released.

use crate::convert::{times, to_json, FloatArray};
use crate::error::{input_err, settings_err, PushErr};
use crate::track::PyTrack;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pushcore::classifier::{features_on, mirror_features, mirrors_at};
use pushcore::clock::Monotonic;
use pushcore::controller::{ControlOutput, Controller, ControllerKind, ControllerSpec};
use pushcore::estimator::{EstimatorChoice, EstimatorSettings};
use pushcore::hybrid::{HybridMpc, HybridSolution, SearchSettings};
use pushcore::mpc::{
    Fallback, Mpc, MpcOverrides, MpcSettings, QpOutcome, Schedule, ScheduleSource, SolveStatus, StepResult,
};
use pushcore::provenance::LabelSettings;
use pushcore::{Model, State, Track};
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn status_name(s: SolveStatus) -> &'static str {
    match s {
        SolveStatus::Solved => "solved",
        SolveStatus::AlmostSolved => "almost_solved",
        SolveStatus::Infeasible => "infeasible",
        SolveStatus::MaxIterations => "max_iterations",
        SolveStatus::TimeLimit => "time_limit",
        SolveStatus::NumericalError => "numerical_error",
    }
}

fn fallback_name(f: Fallback) -> String {
    match f {
        Fallback::None => "none".into(),
        Fallback::FamilyOfModes(k) => format!("family_of_modes[{k}]"),
        Fallback::SafeStop => "safe_stop".into(),
    }
}

/// Parses a schedule: a string of 8 characters from "012*" or a sequence of 8 ints.
pub fn schedule_arg(obj: &Bound<'_, PyAny>) -> PyResult<Schedule> {
    if let Ok(s) = obj.extract::<String>() {
        return Schedule::parse(&s).map_err(|e| input_err(e.to_string()));
    }
    let v: Vec<i64> = obj.extract().map_err(|_| input_err("schedule must be a string like \"00120000\" or 8 ints"))?;
    let b: Vec<u8> = v
        .iter()
        .map(|&x| u8::try_from(x).map_err(|_| input_err(format!("schedule entries must be 0, 1 or 2, got {x}"))))
        .collect::<PyResult<_>>()?;
    Schedule::from_label_slice(&b).map_err(|e| input_err(e.to_string()))
}

/// The `estimator` keyword of a controller: `None` (`default`, the caller's project default:
/// `MpcSettings::default_estimator` for a controller, `MpcSettings::estimator_for_camera` for
/// a `Sim`), `False` (off: the observer of the offset-free MPC), `True` (the pusher's
/// defaults) or a dict over them (`pushcore::estimator::EstimatorSettings`).
pub(crate) fn estimator_arg(
    model: &Model,
    default: Option<EstimatorSettings>,
    v: Option<&Bound<'_, PyAny>>,
) -> PyResult<Option<EstimatorSettings>> {
    let value = match v {
        None => serde_json::Value::Null,
        Some(v) if v.is_none() => serde_json::Value::Null,
        Some(v) => match v.extract::<bool>() {
            Ok(b) => serde_json::Value::Bool(b),
            Err(_) => to_json(
                v.cast::<PyDict>()
                    .map_err(|_| settings_err("estimator must be None, True, False or a dict of settings"))?
                    .as_any(),
            )?,
        },
    };
    // One resolution for every entry point: the controller spec's (the node's too).
    estimator_choice(value)?.resolve(model.kind(), default).map_err(|e| PushErr::from(e).into())
}

/// `kwargs` without its `estimator` key, and that key's value.
pub(crate) fn split_estimator<'py>(
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<(Option<Bound<'py, PyDict>>, Option<Bound<'py, PyAny>>)> {
    let Some(k) = kwargs else { return Ok((None, None)) };
    let k = k.copy()?;
    let est = k.get_item("estimator")?;
    if est.is_some() {
        k.del_item("estimator")?;
    }
    Ok((Some(k), est))
}

/// The controller's settings: the project's default for `model`'s pusher (the paper's,
/// model §5, with offset-free tracking on: `MpcSettings::default_for`), overridden by
/// `kwargs` (unknown keys and non-finite values are errors; a partial `offset_free` fills
/// in from the pusher's default). `{"paper": true}` starts from the paper's settings instead
/// (offset-free off).
pub(crate) fn settings_arg(model: &Model, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<MpcSettings> {
    // One resolution for every entry point: the controller spec's (the node's too).
    mpc_overrides(kwargs)?.resolve(model.kind()).map_err(|e| PushErr::from(e).into())
}

/// The controller's keyword settings as the spec's typed overrides (unknown keys and wrong
/// types are `SettingsError`s); the pusher is the controller's first argument, not a setting.
fn mpc_overrides(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<MpcOverrides> {
    let obj = match kwargs {
        Some(k) => to_json(k.as_any())?,
        None => serde_json::json!({}),
    };
    if obj.get("pusher").is_some() {
        return Err(settings_err("pusher is given as the first argument"));
    }
    parse_settings(obj)
}

/// The `estimator` value ([`estimator_value`]) as the spec's typed choice.
fn estimator_choice(v: serde_json::Value) -> PyResult<EstimatorChoice> {
    parse_settings(v)
}

/// A settings document read by serde, its errors as `pushcore`'s (`SettingsError::Parse`).
fn parse_settings<T: serde::de::DeserializeOwned>(v: serde_json::Value) -> PyResult<T> {
    serde_json::from_value(v).map_err(|e| PushErr::from(pushcore::SettingsError::Parse(e.to_string())).into())
}

/// The shipped weights for `model`'s pusher and slider (`pushpy.shipped.model_path`): the
/// default model of every learned controller (an explicit `model_path` wins).
pub(crate) fn shipped_model(py: Python<'_>, model: &Model) -> PyResult<std::path::PathBuf> {
    py.import("pushpy.shipped")?.call_method1("model_path", (model.kind().name(), slider_name(model)))?.extract()
}

/// The name a slider's shipped models go by (`SliderParams::model_name`).
pub(crate) fn slider_name(model: &Model) -> String {
    model.slider().params().model_name()
}

/// What every Python entry point (`LearnedMpc`, `HybridMpc`, `Sim`, `Robot`) builds a
/// controller from: the arguments of `pushcore::controller::ControllerSpec`, as Python gave
/// them.
pub(crate) struct ControllerArgs<'a, 'py> {
    pub kind: ControllerKind,
    pub model: Model,
    pub track: Track,
    pub model_path: Option<std::path::PathBuf>,
    pub mpc: Option<&'a Bound<'py, PyDict>>,
    /// The estimator as the spec takes it ([`estimator_value`]).
    pub estimator: EstimatorChoice,
    pub allow_model_mismatch: bool,
    pub search_budget: Option<f64>,
}

/// A controller built by `ControllerSpec::build`, the one builder of every entry point (the
/// node's too), with the mismatches `allow_model_mismatch` accepted and what the learned
/// model's labels were made with.
pub(crate) struct Built {
    pub ctrl: Controller,
    pub mismatch: Vec<String>,
    pub labelled_with: Option<LabelSettings>,
}

/// Builds the controller of `args`. A learned controller without `model_path` takes the
/// shipped model. A model mismatch is a `ModelMismatchError` naming the file and each
/// differing field, unless `allow_model_mismatch`; then a `ModelMismatchWarning` names them.
pub(crate) fn build_controller(py: Python<'_>, args: ControllerArgs<'_, '_>) -> PyResult<Built> {
    let spec = ControllerSpec {
        kind: args.kind,
        slider: *args.model.slider().params(),
        pusher: *args.model.pusher(),
        track: Some(args.track),
        model_path: args.model_path,
        default_model_path: Some(shipped_model(py, &args.model)?),
        allow_model_mismatch: args.allow_model_mismatch,
        mpc: mpc_overrides(args.mpc)?,
        estimator: args.estimator,
        search_budget: args.search_budget,
    };
    let shown = || spec.learned_model_path().map_or_else(String::new, |p| p.display().to_string());
    let (ctrl, mismatch) = py.detach(|| spec.build()).map_err(|e| match e {
        pushcore::Error::ModelMismatch(m) => crate::error::mismatch_err(format!(
            "{}: {m} (pass allow_model_mismatch=True, or --allow-model-mismatch on the command line, to use it anyway)",
            shown()
        )),
        e => PushErr(e).into(),
    })?;
    if !mismatch.is_empty() {
        let msg = format!(
            "{}: using a model that does not match the controller (allow_model_mismatch): {}",
            shown(),
            mismatch.join("; ")
        );
        let cmsg = std::ffi::CString::new(msg.replace('\0', " ")).map_err(|e| input_err(e.to_string()))?;
        PyErr::warn(py, &py.get_type::<crate::error::ModelMismatchWarning>(), &cmsg, 1)?;
    }
    let labelled_with = ctrl.classifier().and_then(|c| c.mlp().meta().labelled_with.as_deref().cloned());
    Ok(Built { ctrl, mismatch, labelled_with })
}

/// The `estimator` argument as the controller spec takes it: `None` (the project's default),
/// a bool (off, or the pusher's default), or a dict of overrides (unknown keys and wrong types
/// are `SettingsError`s).
pub(crate) fn estimator_value(v: Option<&Bound<'_, PyAny>>) -> PyResult<EstimatorChoice> {
    let doc = match v {
        None => serde_json::Value::Null,
        Some(v) if v.is_none() => serde_json::Value::Null,
        Some(v) if v.is_instance_of::<pyo3::types::PyBool>() || v.cast::<PyDict>().is_ok() => to_json(v)?,
        Some(_) => return Err(settings_err("estimator must be None, True, False or a dict of settings")),
    };
    estimator_choice(doc)
}

/// A deprecated name: a `DeprecationWarning` that says what replaces it.
fn deprecated(py: Python<'_>, old: &str, new: &str) -> PyResult<()> {
    let msg = std::ffi::CString::new(format!("{old} is deprecated (removed in 0.4): use {new}"))
        .map_err(|e| input_err(e.to_string()))?;
    PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyDeprecationWarning>(), &msg, 1)
}

fn label_settings_py<'py>(py: Python<'py>, s: &Option<LabelSettings>) -> PyResult<Bound<'py, PyAny>> {
    match s {
        Some(s) => crate::convert::to_py(py, &s.to_json()),
        None => Ok(py.None().into_bound(py)),
    }
}

fn state_arg(x: &Bound<'_, PyAny>) -> PyResult<State> {
    Ok(State::from_column_slice(&FloatArray::new(x, "x")?.vector("x", 4)?))
}

fn track_arg(track: Option<PyRef<'_, PyTrack>>) -> Track {
    track.map(|t| t.inner.clone()).unwrap_or_else(Track::paper)
}

fn outcome_dict<'py>(py: Python<'py>, o: &QpOutcome, nu: usize) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("objective", o.objective)?;
    d.set_item("qp_objective", o.qp_objective)?;
    d.set_item("status", status_name(o.status))?;
    d.set_item("u0", PyArray1::from_slice(py, &o.u0[..nu]))?;
    d.set_item("iterations", o.iterations)?;
    Ok(d)
}

/// The result of one control step or plan.
#[pyclass(name = "MpcResult", module = "pushpy", frozen)]
pub struct PyMpcResult {
    #[pyo3(get)]
    objective: f64,
    #[pyo3(get)]
    qp_objective: f64,
    #[pyo3(get)]
    status: &'static str,
    #[pyo3(get)]
    fallback: String,
    #[pyo3(get)]
    schedule_used: Option<String>,
    #[pyo3(get)]
    iterations: u32,
    #[pyo3(get)]
    qp_solves: u32,
    /// Wall time of the applied QP's solve [s].
    #[pyo3(get)]
    solve_time: f64,
    /// Wall time of the whole step (classifier or search included) [s].
    #[pyo3(get)]
    compute_time: f64,
    /// The exact search's certificate (`HybridMpc`; None for other controllers).
    #[pyo3(get)]
    certified: Option<bool>,
    /// The search's proven relative gap (0 when certified; NaN for other controllers).
    #[pyo3(get)]
    gap: f64,
    u0: Vec<f64>,
    command: [f64; 3],
    states: Vec<Vec<f64>>,
    inputs: Vec<Vec<f64>>,
}

impl PyMpcResult {
    fn from_result(r: &StepResult, nu: usize) -> Self {
        Self {
            objective: r.objective,
            qp_objective: r.qp_objective,
            status: status_name(r.status),
            fallback: fallback_name(r.fallback),
            schedule_used: r.schedule_used.map(|s| s.to_string()),
            iterations: r.iterations,
            qp_solves: r.qp_solves,
            solve_time: r.solve_time,
            compute_time: r.solve_time,
            certified: None,
            gap: f64::NAN,
            u0: r.u0[..nu].to_vec(),
            command: [r.command[0], r.command[1], r.command[2]],
            states: r.states().iter().map(|x| x.as_slice().to_vec()).collect(),
            inputs: r.inputs().iter().map(|u| u[..nu].to_vec()).collect(),
        }
    }

    /// A controller's output `o`, with the predicted trajectory of the MPC's plan `r`.
    fn from_output(o: &ControlOutput, r: &StepResult, nu: usize) -> Self {
        Self {
            objective: o.objective,
            status: status_name(o.status),
            fallback: fallback_name(o.fallback),
            schedule_used: o.schedule.map(|s| s.to_string()),
            iterations: o.iterations,
            qp_solves: o.qp_solves,
            compute_time: o.compute_time,
            certified: o.certified,
            gap: o.gap,
            u0: o.u0[..nu].to_vec(),
            command: [o.command[0], o.command[1], o.command[2]],
            ..Self::from_result(r, nu)
        }
    }
}

#[pymethods]
impl PyMpcResult {
    /// Applied input `u_0`.
    #[getter]
    fn u0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.u0)
    }
    /// World pusher velocity command `[vx, vy, ω]`.
    #[getter]
    fn command<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.command)
    }
    /// Predicted states `x_0..x_N` ((N+1) x 4).
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        PyArray2::from_vec2(py, &self.states).map_err(|e| input_err(e.to_string()))
    }
    /// Predicted inputs `u_0..u_{N-1}` (N x nu).
    #[getter]
    fn inputs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        PyArray2::from_vec2(py, &self.inputs).map_err(|e| input_err(e.to_string()))
    }
    fn __repr__(&self) -> String {
        format!(
            "MpcResult(status={}, objective={:.6}, fallback={}, schedule={:?}, iterations={}, compute_time={:.2e})",
            self.status, self.objective, self.fallback, self.schedule_used, self.iterations, self.compute_time
        )
    }
}

/// Where `Mpc.step` / `Mpc.plan` take the schedule from: `"family"` (the family of modes),
/// `"sticking"`, or a schedule (a string of 8 characters from "012*" or 8 ints).
fn source_arg(obj: &Bound<'_, PyAny>) -> PyResult<ScheduleSource> {
    match obj.extract::<String>().ok().as_deref() {
        Some("family") => Ok(ScheduleSource::Family),
        Some("sticking") => Ok(ScheduleSource::STICKING),
        _ => schedule_arg(obj).map(ScheduleSource::Given),
    }
}

/// A sample time argument: `None` is `t`; otherwise finite and `<= t`.
pub(crate) fn sample_time(t: f64, t_sample: Option<f64>) -> PyResult<f64> {
    match t_sample {
        None => Ok(t),
        Some(ts) if ts.is_finite() && (!t.is_finite() || ts <= t) => Ok(ts),
        Some(ts) => Err(input_err(format!("t_sample = {ts}: must be finite and <= t = {t}"))),
    }
}

/// The convex MPC of model §5 on a schedule given with each call:
/// `Mpc(pusher="point", track=Track.eight(), estimator=None, **settings)`.
#[pyclass(name = "Mpc", module = "pushpy")]
pub struct PyMpc {
    inner: Mpc,
}

impl PyMpc {
    fn plan_py(
        &mut self,
        py: Python<'_>,
        t: f64,
        x: &Bound<'_, PyAny>,
        source: ScheduleSource,
    ) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        let nu = self.inner.model().nu();
        let inner = &mut self.inner;
        py.detach(|| inner.plan(t, &x, source).map(|r| PyMpcResult::from_result(r, nu)))
            .map_err(|e| PushErr(e.into()).into())
    }

    fn step_py(
        &mut self,
        py: Python<'_>,
        t: f64,
        x: &Bound<'_, PyAny>,
        source: ScheduleSource,
        t_sample: Option<f64>,
    ) -> PyResult<PyMpcResult> {
        let (x, ts) = (state_arg(x)?, sample_time(t, t_sample)?);
        let nu = self.inner.model().nu();
        let inner = &mut self.inner;
        py.detach(|| inner.step_sent(t, ts, &x, source).map(|r| PyMpcResult::from_result(r, nu)))
            .map_err(|e| PushErr(e.into()).into())
    }
}

#[pymethods]
impl PyMpc {
    #[new]
    #[pyo3(signature = (pusher = None, track = None, **kwargs))]
    fn new(
        py: Python<'_>,
        pusher: Option<&Bound<'_, PyAny>>,
        track: Option<PyRef<'_, PyTrack>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let model = crate::model::model_or_point(pusher)?;
        let (kwargs, est) = split_estimator(kwargs)?;
        let args = ControllerArgs {
            kind: ControllerKind::Stick,
            model,
            track: track_arg(track),
            model_path: None,
            mpc: kwargs.as_ref(),
            estimator: estimator_value(est.as_ref())?,
            allow_model_mismatch: false,
            search_budget: None,
        };
        let built = build_controller(py, args)?;
        let inner = built.ctrl.into_mpc().ok_or_else(|| settings_err("the sticking-only controller has an MPC"))?;
        Ok(Self { inner })
    }

    /// One control step, as `Sim` and `Robot` step a controller: the offset-free MPC
    /// (observer or estimator) takes `x` as the measurement sampled at `t_sample` (default
    /// `t`), plans from `schedule` (a schedule, `"family"` or `"sticking"`; it falls back to
    /// the family of modes, then a safe stop) and remembers the command as applied.
    #[pyo3(signature = (t, x, schedule, t_sample = None))]
    fn step(
        &mut self,
        py: Python<'_>,
        t: f64,
        x: &Bound<'_, PyAny>,
        schedule: &Bound<'_, PyAny>,
        t_sample: Option<f64>,
    ) -> PyResult<PyMpcResult> {
        let source = source_arg(schedule)?;
        self.step_py(py, t, x, source, t_sample)
    }

    /// The plan for one state from `schedule` (as `step`), stateless: no observation,
    /// nothing remembered.
    fn plan(
        &mut self,
        py: Python<'_>,
        t: f64,
        x: &Bound<'_, PyAny>,
        schedule: &Bound<'_, PyAny>,
    ) -> PyResult<PyMpcResult> {
        let source = source_arg(schedule)?;
        self.plan_py(py, t, x, source)
    }

    /// Deprecated: `plan(t, x, schedule)`.
    fn solve(
        &mut self,
        py: Python<'_>,
        t: f64,
        x: &Bound<'_, PyAny>,
        schedule: &Bound<'_, PyAny>,
    ) -> PyResult<PyMpcResult> {
        deprecated(py, "Mpc.solve(t, x, schedule)", "Mpc.plan(t, x, schedule)")?;
        self.plan(py, t, x, schedule)
    }

    /// Deprecated: `step(t, x, "family")`.
    fn step_family(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        deprecated(py, "Mpc.step_family(t, x)", "Mpc.step(t, x, \"family\")")?;
        self.step_py(py, t, x, ScheduleSource::Family, None)
    }

    /// Deprecated: `plan(t, x, "family")`.
    fn solve_family(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        deprecated(py, "Mpc.solve_family(t, x)", "Mpc.plan(t, x, \"family\")")?;
        self.plan_py(py, t, x, ScheduleSource::Family)
    }

    /// Deprecated: `plan(t, x, "sticking")`.
    fn solve_sticking(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        deprecated(py, "Mpc.solve_sticking(t, x)", "Mpc.plan(t, x, \"sticking\")")?;
        self.plan_py(py, t, x, ScheduleSource::STICKING)
    }

    /// Deprecated: `step(t, x, "sticking")`.
    fn step_sticking(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        deprecated(py, "Mpc.step_sticking(t, x)", "Mpc.step(t, x, \"sticking\")")?;
        self.step_py(py, t, x, ScheduleSource::STICKING, None)
    }

    /// The QP of a schedule ("*" segments relaxed): objective (incl. mode cost), status, u0;
    /// with `disturbance` (body frame `d_x, d_y, d_ω, d_p`), planned with that model error
    /// instead of the observer's estimate (for this solve only).
    #[pyo3(signature = (t, x, schedule, disturbance = None))]
    fn solve_qp<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        x: &Bound<'py, PyAny>,
        schedule: &Bound<'py, PyAny>,
        disturbance: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (x, s) = (state_arg(x)?, schedule_arg(schedule)?);
        let d = disturbance.map(|d| disturbance_arg(d)).transpose()?;
        let inner = &mut self.inner;
        let o = py.detach(|| with_disturbance(inner, |m| m, d, |m| m.solve_qp(t, &x, &s)));
        let o = o.map_err(|e| PushErr(e.into()))?;
        outcome_dict(py, &o, self.inner.model().nu())
    }

    /// The settings as a dict.
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::to_py(py, self.inner.settings())
    }

    /// The state estimator's settings as a dict, or None (the observer).
    #[getter]
    fn estimator_settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        estimator_settings_py(py, &self.inner)
    }
}

/// The estimator settings of `mpc` as a dict, or None.
fn estimator_settings_py<'py>(py: Python<'py>, mpc: &Mpc) -> PyResult<Bound<'py, PyAny>> {
    match mpc.estimator() {
        Some(e) => crate::convert::to_py(py, e.settings()),
        None => Ok(py.None().into_bound(py)),
    }
}

/// A 4-vector disturbance argument, finite.
fn disturbance_arg(d: &Bound<'_, PyAny>) -> PyResult<[f64; 4]> {
    let v = FloatArray::new(d, "disturbance")?.vector("disturbance", 4)?;
    if v.iter().any(|x| !x.is_finite()) {
        return Err(input_err("disturbance must be finite"));
    }
    Ok([v[0], v[1], v[2], v[3]])
}

/// Runs `f` on `owner` with its MPC (`mpc_of`) planning with `d` (if given), then restores
/// the observer's estimate.
fn with_disturbance<T, R>(
    owner: &mut T,
    mpc_of: impl Fn(&mut T) -> &mut Mpc,
    d: Option<[f64; 4]>,
    f: impl FnOnce(&mut T) -> R,
) -> R {
    let Some(d) = d else { return f(owner) };
    let keep = mpc_of(owner).disturbance();
    // Both are finite: `d` was checked, and the observer clamps its estimate.
    let _ = mpc_of(owner).set_disturbance(d);
    let out = f(owner);
    let _ = mpc_of(owner).set_disturbance(keep);
    out
}

fn solution_stats<'py>(py: Python<'py>, s: &HybridSolution) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("lower_bound", s.search.lower_bound)?;
    d.set_item("certified", s.search.certified)?;
    d.set_item("feasible", s.search.feasible)?;
    d.set_item("nodes", s.search.nodes)?;
    d.set_item("failures", s.search.failures)?;
    d.set_item("runner_up", s.search.runner_up)?;
    d.set_item("gap", s.search.gap())?;
    d.set_item("out_of_time", s.search.out_of_time)?;
    d.set_item("warm_nodes", s.search.warm_nodes)?;
    d.set_item("inherited", s.search.inherited)?;
    d.set_item("prior_pruned", s.search.prior_pruned)?;
    d.set_item("prior_expanded", s.search.prior_expanded)?;
    d.set_item("cut_off", s.search.cut_off)?;
    d.set_item("resolves", s.resolves)?;
    d.set_item("seconds", s.seconds)?;
    Ok(d)
}

/// `"default"` (every exact refinement) or `"plain"` (the search before them, for
/// comparisons), with an optional budget [s].
fn search_arg(search: Option<&str>, budget: Option<f64>) -> PyResult<SearchSettings> {
    let base = match search.unwrap_or("default") {
        "default" => SearchSettings::default(),
        "plain" => SearchSettings::plain(),
        _ => return Err(settings_err("search must be \"default\" or \"plain\"")),
    };
    let s = SearchSettings { budget, ..base };
    s.validate().map_err(|e| PushErr(e.into()))?;
    Ok(s)
}

/// The exact hybrid MPC (model §6), the "MPC (MIQP)" controller: `HybridMpc(pusher="point",
/// track=Track.eight(), budget=None, search="default", model_path=None, estimator=None,
/// **settings)`. `model_path` gives the search the classifier's guess as a warm start.
#[pyclass(name = "HybridMpc", module = "pushpy")]
pub struct PyHybridMpc {
    ctrl: Controller,
    model: Model,
}

impl PyHybridMpc {
    fn hybrid(&mut self) -> PyResult<&mut HybridMpc> {
        self.ctrl.hybrid().ok_or_else(|| settings_err("HybridMpc holds the miqp controller"))
    }
}

#[pymethods]
impl PyHybridMpc {
    #[new]
    #[pyo3(signature = (pusher = None, track = None, budget = None, search = None, model_path = None, **kwargs))]
    fn new(
        py: Python<'_>,
        pusher: Option<&Bound<'_, PyAny>>,
        track: Option<PyRef<'_, PyTrack>>,
        budget: Option<f64>,
        search: Option<&str>,
        model_path: Option<std::path::PathBuf>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let model = crate::model::model_or_point(pusher)?;
        let (kwargs, est) = split_estimator(kwargs)?;
        let track = track_arg(track);
        let search = search_arg(search, budget)?;
        let args = ControllerArgs {
            kind: ControllerKind::Miqp,
            model,
            track,
            model_path,
            mpc: kwargs.as_ref(),
            estimator: estimator_value(est.as_ref())?,
            allow_model_mismatch: false,
            search_budget: budget,
        };
        let mut this = Self { ctrl: build_controller(py, args)?.ctrl, model };
        this.hybrid()?.set_search_settings(search).map_err(|e| PushErr(e.into()))?;
        Ok(this)
    }

    /// One control step, as `Sim` and `Robot` step this controller: the offset-free MPC
    /// takes `x` as the measurement sampled at `t_sample` (default `t`), the exact search
    /// labels the state the QP plans from, the convex MPC plans with the label, and the
    /// command is remembered as applied.
    #[pyo3(signature = (t, x, t_sample = None))]
    fn step(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>, t_sample: Option<f64>) -> PyResult<PyMpcResult> {
        let (x, ts) = (state_arg(x)?, sample_time(t, t_sample)?);
        controller_step(py, &mut self.ctrl, t, ts, &x, self.model.nu(), true)
    }

    /// The plan for one state, stateless (the exact label, then the convex MPC; no
    /// observation, nothing remembered).
    fn plan(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        controller_step(py, &mut self.ctrl, t, t, &x, self.model.nu(), false)
    }

    /// The exact search for one state: `SearchResult` (schedule or None if nothing is
    /// feasible, objective, certificate, gap, node count; `stats` has every field).
    fn search(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PySearchResult> {
        let x = state_arg(x)?;
        let h = self.hybrid()?;
        let s = py.detach(|| h.solve_on(t, &x, &Monotonic)).map_err(|e| PushErr(e.into()))?;
        let stats = solution_stats(py, &s)?.unbind();
        Ok(PySearchResult {
            schedule: s.schedule.map(|s| s.to_string()),
            objective: s.search.objective,
            lower_bound: s.search.lower_bound,
            certified: s.search.certified,
            feasible: s.search.feasible,
            gap: s.search.gap(),
            nodes: s.search.nodes as u64,
            seconds: s.seconds,
            stats,
        })
    }

    /// Deprecated: `search(t, x)`, as a tuple `(schedule, objective, stats)`.
    fn solve<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<(Option<String>, f64, Bound<'py, PyDict>)> {
        deprecated(py, "HybridMpc.solve(t, x)", "HybridMpc.search(t, x)")?;
        let r = self.search(py, t, x)?;
        Ok((r.schedule, r.objective, r.stats.into_bound(py)))
    }

    /// The state estimator's settings as a dict, or None (the observer).
    #[getter]
    fn estimator_settings<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        estimator_settings_py(py, self.ctrl.mpc_mut())
    }

    /// The disturbance estimate `(d_x, d_y, d_ω, d_p)` the next step plans around.
    #[getter]
    fn disturbance<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.ctrl.disturbance())
    }

    /// The MPC settings as a dict (the full effective settings the search labels with).
    #[getter]
    fn settings<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::to_py(py, self.hybrid()?.settings())
    }

    /// Compute budget per search [s], or None (exact: run to the certificate).
    #[getter]
    fn budget(&mut self) -> PyResult<Option<f64>> {
        Ok(self.hybrid()?.search_settings().budget)
    }

    #[setter]
    fn set_budget(&mut self, budget: Option<f64>) -> PyResult<()> {
        let h = self.hybrid()?;
        let s = SearchSettings { budget, ..*h.search_settings() };
        h.set_search_settings(s).map_err(|e| PushErr(e.into()).into())
    }

    /// Forgets the previous label and the dual vectors kept for warm starts.
    fn forget(&mut self) -> PyResult<()> {
        self.hybrid()?.forget();
        Ok(())
    }

    /// Brute force over all 6561 schedules: `(label, objective, runner_up)` or None.
    fn enumerate(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<Option<(String, f64, f64)>> {
        let x = state_arg(x)?;
        let inner = self.hybrid()?;
        let r = py.detach(|| inner.enumerate(t, &x)).map_err(|e| PushErr(e.into()))?;
        Ok(r.map(|(s, j, ru)| (s.to_string(), j, ru)))
    }

    /// Labels many states (GIL released): dict of `labels` (n x 8 uint8, 255 where
    /// infeasible), `objective`, `nodes`, `certified`, `status` ("ok" / "infeasible" /
    /// "uncertified"). With `disturbances` (n x 4, body frame), each state is labelled with
    /// its model-error estimate in the MPC's dynamics (the offset-free model).
    #[pyo3(signature = (times_, states, disturbances = None))]
    fn label_batch<'py>(
        &mut self,
        py: Python<'py>,
        times_: &Bound<'py, PyAny>,
        states: &Bound<'py, PyAny>,
        disturbances: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (ts, _) = times(times_)?;
        let (xs, k, _) = FloatArray::new(states, "states")?.rows("states", 4)?;
        if k != ts.len() {
            return Err(input_err(format!("times and states must have the same length, got {} and {k}", ts.len())));
        }
        let ds = match disturbances {
            None => None,
            Some(d) => {
                let (v, kd, _) = FloatArray::new(d, "disturbances")?.rows("disturbances", 4)?;
                if kd != k {
                    return Err(input_err(format!("disturbances must have one row per state, got {kd} for {k}")));
                }
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(input_err("disturbances must be finite"));
                }
                Some(v)
            }
        };
        let inner = self.hybrid()?;
        let sols = py
            .detach(|| {
                ts.iter()
                    .enumerate()
                    .map(|(i, &t)| {
                        inner.forget();
                        let d = ds.as_ref().map(|ds| [ds[4 * i], ds[4 * i + 1], ds[4 * i + 2], ds[4 * i + 3]]);
                        let x = State::from_column_slice(&xs[4 * i..4 * i + 4]);
                        with_disturbance(inner, |h| h.mpc(), d, |h| h.solve_on(t, &x, &Monotonic))
                    })
                    .collect::<Result<Vec<_>, _>>()
            })
            .map_err(|e| PushErr(e.into()))?;
        let mut labels = Vec::with_capacity(8 * k);
        let (mut obj, mut nodes, mut cert, mut status) = (vec![], vec![], vec![], vec![]);
        for s in &sols {
            match s.schedule.and_then(|s| s.labels()) {
                Some(l) => labels.extend(l),
                None => labels.extend([255u8; 8]),
            }
            obj.push(s.search.objective);
            nodes.push(s.search.nodes as u64);
            cert.push(s.search.certified);
            status.push(if !s.search.feasible {
                "infeasible"
            } else if !s.search.certified {
                "uncertified"
            } else {
                "ok"
            });
        }
        let d = PyDict::new(py);
        d.set_item("labels", PyArray1::from_vec(py, labels).reshape([k, 8])?)?;
        d.set_item("objective", PyArray1::from_vec(py, obj))?;
        d.set_item("nodes", PyArray1::from_vec(py, nodes))?;
        d.set_item("certified", PyArray1::from_vec(py, cert))?;
        d.set_item("status", status)?;
        Ok(d)
    }

    /// Classifier inputs for states: `(features n x 4, mirrored n)`; with `symmetry`,
    /// features on counter-clockwise lobes are mirrored (model §7).
    #[pyo3(signature = (times_, states, symmetry = true))]
    fn features<'py>(
        &mut self,
        py: Python<'py>,
        times_: &Bound<'py, PyAny>,
        states: &Bound<'py, PyAny>,
        symmetry: bool,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyArray1<bool>>)> {
        let (ts, _) = times(times_)?;
        let (xs, k, _) = FloatArray::new(states, "states")?.rows("states", 4)?;
        if k != ts.len() {
            return Err(input_err("times and states must have the same length"));
        }
        let mut out = Vec::with_capacity(4 * k);
        let mut mir = Vec::with_capacity(k);
        // The error from the nominal the search plans about (with its planned switches).
        let model = self.model;
        let nom = self.hybrid()?.mpc().nominal();
        for (i, &t) in ts.iter().enumerate() {
            let mut e = features_on(&model, nom, t, &State::from_column_slice(&xs[4 * i..4 * i + 4]));
            let m = symmetry && mirrors_at(nom.track, t);
            if m {
                e = mirror_features(&e);
            }
            out.extend(e);
            mir.push(m);
        }
        Ok((PyArray1::from_vec(py, out).reshape([k, 4])?.into_any(), PyArray1::from_vec(py, mir)))
    }
}

/// One step (`stateful`: observe, plan, remember the command as applied) or one plan of a
/// controller, with the GIL released: `Controller::step_sent` / `Controller::plan`.
fn controller_step(
    py: Python<'_>,
    ctrl: &mut Controller,
    t: f64,
    t_sample: f64,
    x: &State,
    nu: usize,
    stateful: bool,
) -> PyResult<PyMpcResult> {
    py.detach(|| {
        let o = if stateful { ctrl.step_sent(t, t_sample, x)? } else { ctrl.plan(t, x)? };
        Ok::<_, pushcore::InputError>(PyMpcResult::from_output(&o, ctrl.mpc_mut().result(), nu))
    })
    .map_err(|e| PushErr(e.into()).into())
}

/// What the exact search found for one state (`HybridMpc.search`).
#[pyclass(name = "SearchResult", module = "pushpy", frozen)]
pub struct PySearchResult {
    /// The optimal schedule, or None when no schedule is feasible.
    #[pyo3(get)]
    schedule: Option<String>,
    /// Its objective (QP optimum + mode cost).
    #[pyo3(get)]
    objective: f64,
    /// The proven lower bound on the optimum.
    #[pyo3(get)]
    lower_bound: f64,
    /// Whether the schedule is proven optimal.
    #[pyo3(get)]
    certified: bool,
    /// Whether any schedule is feasible.
    #[pyo3(get)]
    feasible: bool,
    /// The proven relative gap (0 when certified).
    #[pyo3(get)]
    gap: f64,
    /// QPs the search solved.
    #[pyo3(get)]
    nodes: u64,
    /// Wall time of the search [s].
    #[pyo3(get)]
    seconds: f64,
    /// Every statistic of the search, as a dict.
    #[pyo3(get)]
    stats: Py<PyDict>,
}

#[pymethods]
impl PySearchResult {
    fn __repr__(&self) -> String {
        format!(
            "SearchResult(schedule={:?}, objective={:.6}, certified={}, gap={:.2e}, nodes={})",
            self.schedule, self.objective, self.certified, self.gap, self.nodes
        )
    }
}

/// "MPC (learned modes)": the classifier predicts the schedule, the convex MPC solves it.
/// `LearnedMpc(model_path=None, pusher="point", track=Track.eight(), allow_model_mismatch=False,
/// estimator=None, **settings)`; without `model_path`, the shipped model of the pusher and
/// slider. The model must have been labelled with this controller's settings, slider and
/// pusher (`pushcore::provenance`); `allow_model_mismatch=True` accepts any mismatch, with a
/// `ModelMismatchWarning`, and `model_mismatch` lists what was accepted.
#[pyclass(name = "LearnedMpc", module = "pushpy")]
pub struct PyLearnedMpc {
    ctrl: Controller,
    nu: usize,
    mismatch: Vec<String>,
    labelled_with: Option<LabelSettings>,
}

#[pymethods]
impl PyLearnedMpc {
    #[new]
    #[pyo3(signature = (model_path = None, pusher = None, track = None, allow_model_mismatch = false, **kwargs))]
    fn new(
        py: Python<'_>,
        model_path: Option<std::path::PathBuf>,
        pusher: Option<&Bound<'_, PyAny>>,
        track: Option<PyRef<'_, PyTrack>>,
        allow_model_mismatch: bool,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let model = crate::model::model_or_point(pusher)?;
        let (kwargs, est) = split_estimator(kwargs)?;
        let args = ControllerArgs {
            kind: ControllerKind::Learned,
            model,
            track: track_arg(track),
            model_path,
            mpc: kwargs.as_ref(),
            estimator: estimator_value(est.as_ref())?,
            allow_model_mismatch,
            search_budget: None,
        };
        let Built { ctrl, mismatch, labelled_with } = build_controller(py, args)?;
        Ok(Self { ctrl, nu: model.nu(), mismatch, labelled_with })
    }

    /// The mismatches accepted by `allow_model_mismatch=True`, one line each (`field: model
    /// labelled with A, controller has B`); empty when the model matches.
    #[getter]
    fn model_mismatch(&self) -> Vec<String> {
        self.mismatch.clone()
    }

    /// The state estimator's settings as a dict, or None (the observer).
    #[getter]
    fn estimator_settings<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        estimator_settings_py(py, self.ctrl.mpc_mut())
    }

    /// What the model's labels were made with: `{"mpc": .., "slider": .., "pusher": ..}`,
    /// or None for a file that records nothing (format_version 1).
    #[getter]
    fn labelled_with<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        label_settings_py(py, &self.labelled_with)
    }

    /// The controller's MPC settings as a dict.
    #[getter]
    fn settings<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::to_py(py, self.ctrl.mpc_mut().settings())
    }

    /// The schedule the classifier predicts at `(t, x)`.
    fn predict(&self, t: f64, x: &Bound<'_, PyAny>) -> PyResult<String> {
        let x = state_arg(x)?;
        let s = self.ctrl.predict(t, &x).map_err(|e| PushErr(e.into()))?;
        s.map(|s| s.to_string()).ok_or_else(|| settings_err("LearnedMpc holds the learned controller"))
    }

    /// One control step as `Sim` and `Robot` take it: the offset-free MPC (observer or
    /// estimator) takes `x` as the measurement sampled at `t_sample` (default `t`), the
    /// classifier predicts the schedule for the state the QP plans from, the QP is solved
    /// and its command remembered as applied.
    #[pyo3(signature = (t, x, t_sample = None))]
    fn step(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>, t_sample: Option<f64>) -> PyResult<PyMpcResult> {
        let (x, ts) = (state_arg(x)?, sample_time(t, t_sample)?);
        controller_step(py, &mut self.ctrl, t, ts, &x, self.nu, true)
    }

    /// The plan for one state, stateless: what `step` plans (predict, then the QP of that
    /// schedule), with no observation and nothing remembered.
    fn plan(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        controller_step(py, &mut self.ctrl, t, t, &x, self.nu, false)
    }

    /// Deprecated: `plan(t, x)`.
    fn solve(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        deprecated(py, "LearnedMpc.solve(t, x)", "LearnedMpc.plan(t, x)")?;
        self.plan(py, t, x)
    }

    /// The disturbance estimate `(d_x, d_y, d_ω, d_p)` the next step plans around.
    #[getter]
    fn disturbance<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.ctrl.disturbance())
    }
}
