//! `Mpc`, `HybridMpc`, `LearnedMpc`: conversions around `pushcore::mpc`, `hybrid` and
//! `classifier`. Solves run with the GIL released.

use crate::convert::{times, to_json, FloatArray};
use crate::error::{input_err, settings_err, PushErr};
use crate::track::PyTrack;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pushcore::classifier::{features, mirror_features, mirrors_at, Classifier};
use pushcore::controller::ControllerSpec;
use pushcore::estimator::EstimatorSettings;
use pushcore::hybrid::{HybridMpc, HybridSolution, SearchSettings};
use pushcore::mlp::{Expect, Mlp};
use pushcore::mpc::{Fallback, Mpc, MpcSettings, QpOutcome, Schedule, SolveStatus, StepResult};
use pushcore::provenance::{check, LabelSettings};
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

/// The controller's settings: the project's default for `model`'s pusher (the paper's,
/// model §5, with offset-free tracking on: `MpcSettings::default_for`), overridden by
/// `kwargs` (unknown keys and non-finite values are errors; a partial `offset_free` fills
/// in from the pusher's default). `{"paper": true}` starts from the paper's settings instead
/// (offset-free off).
/// The `estimator` keyword of a controller: `None` (`default`, the caller's project default:
/// `MpcSettings::default_estimator` for a controller, `MpcSettings::estimator_for_camera` for
/// a `Sim`), `False` (off: the observer of the offset-free MPC), `True` (the pusher's
/// defaults) or a dict over them (`pushcore::estimator::EstimatorSettings`).
pub(crate) fn estimator_arg(
    model: &Model,
    default: Option<EstimatorSettings>,
    v: Option<&Bound<'_, PyAny>>,
) -> PyResult<Option<EstimatorSettings>> {
    let v = match v {
        Some(v) if !v.is_none() => v,
        _ => return Ok(default),
    };
    if let Ok(b) = v.extract::<bool>() {
        return Ok(b.then(|| EstimatorSettings::default_for(model.kind())));
    }
    let d =
        v.cast::<PyDict>().map_err(|_| settings_err("estimator must be None, True, False or a dict of settings"))?;
    // One parser for every entry point: the controller spec's (the node uses it too).
    let spec = ControllerSpec { estimator: to_json(d.as_any())?, ..ControllerSpec::default() };
    spec.estimator_settings(model).map_err(|e| settings_err(e.to_string()))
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

pub(crate) fn settings_arg(model: &Model, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<MpcSettings> {
    let obj = match kwargs {
        Some(k) => to_json(k.as_any())?,
        None => serde_json::json!({}),
    };
    if obj.get("pusher").is_some() {
        return Err(settings_err("pusher is given as the first argument"));
    }
    // One parser for every entry point: the controller spec's (the node uses it too).
    let spec = ControllerSpec { mpc: obj, ..ControllerSpec::default() };
    spec.mpc_settings(model).map_err(|e| settings_err(e.to_string()))
}

/// The shipped weights for `model`'s pusher and slider (`pushpy.shipped.model_path`): the
/// default model of every learned controller (an explicit `model_path` wins).
pub(crate) fn shipped_model(py: Python<'_>, model: &Model) -> PyResult<std::path::PathBuf> {
    let slider = if model.slider().curved() { "disk" } else { "square" };
    py.import("pushpy.shipped")?.call_method1("model_path", (model.kind().name(), slider))?.extract()
}

/// A learned model for a controller of `model` and `settings`: loaded, and checked against
/// the settings its labels were made with (`pushcore::provenance`). A mismatch is a
/// `ModelMismatchError` naming the file and each differing field, unless `allow_mismatch`;
/// then a `ModelMismatchWarning` names them, and they are returned for the caller to report.
pub(crate) fn learned_classifier(
    py: Python<'_>,
    path: &std::path::Path,
    model: &Model,
    settings: &MpcSettings,
    allow_mismatch: bool,
) -> PyResult<(Classifier, Vec<String>, Option<LabelSettings>)> {
    let mlp = Mlp::load(path, &Expect { pusher: model.kind(), segments: &settings.segments }).map_err(PushErr)?;
    let recorded = mlp.meta().labelled_with.as_deref().cloned();
    let accepted = check(recorded.as_ref(), model, settings).accept(allow_mismatch).map_err(|e| {
        let msg = format!(
            "{}: {e} (pass allow_model_mismatch=True, or --allow-model-mismatch on the command line, to use it anyway)",
            path.display()
        );
        crate::error::mismatch_err(msg)
    })?;
    if !accepted.is_empty() {
        let msg = format!(
            "{}: using a model that does not match the controller (allow_model_mismatch): {}",
            path.display(),
            accepted.join("; ")
        );
        let cmsg = std::ffi::CString::new(msg.replace('\0', " ")).map_err(|e| input_err(e.to_string()))?;
        PyErr::warn(py, &py.get_type::<crate::error::ModelMismatchWarning>(), &cmsg, 1)?;
    }
    Ok((Classifier::new(mlp), accepted, recorded))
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

/// The result of one control step.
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
    #[pyo3(get)]
    solve_time: f64,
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
            u0: r.u0[..nu].to_vec(),
            command: [r.command[0], r.command[1], r.command[2]],
            states: r.states().iter().map(|x| x.as_slice().to_vec()).collect(),
            inputs: r.inputs().iter().map(|u| u[..nu].to_vec()).collect(),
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
            "MpcResult(status={}, objective={:.6}, fallback={}, schedule={:?}, iterations={}, solve_time={:.2e})",
            self.status, self.objective, self.fallback, self.schedule_used, self.iterations, self.solve_time
        )
    }
}

/// The convex MPC of model §5: `Mpc(pusher="point", track=Track.eight(), **settings)`.
#[pyclass(name = "Mpc", module = "pushpy")]
pub struct PyMpc {
    inner: Mpc,
}

#[pymethods]
impl PyMpc {
    #[new]
    #[pyo3(signature = (pusher = None, track = None, **kwargs))]
    fn new(
        pusher: Option<&Bound<'_, PyAny>>,
        track: Option<PyRef<'_, PyTrack>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let model = crate::model::model_or_point(pusher)?;
        let (kwargs, est) = split_estimator(kwargs)?;
        let settings = settings_arg(&model, kwargs.as_ref())?;
        let est = estimator_arg(&model, settings.default_estimator(), est.as_ref())?;
        let mut inner = Mpc::new(model, track_arg(track), settings).map_err(PushErr)?;
        inner.set_estimator(est).map_err(|e| PushErr(e.into()))?;
        Ok(Self { inner })
    }

    /// One control step with a given schedule (falls back to the family of modes, then a
    /// safe stop), as `Sim` and `Robot` step a controller: the offset-free MPC (observer or
    /// estimator) takes `x` as the measurement at `t`, plans, and remembers the command.
    /// `solve` is the same plan for one state, remembering nothing.
    fn step(
        &mut self,
        py: Python<'_>,
        t: f64,
        x: &Bound<'_, PyAny>,
        schedule: &Bound<'_, PyAny>,
    ) -> PyResult<PyMpcResult> {
        let (x, s) = (state_arg(x)?, schedule_arg(schedule)?);
        let nu = self.inner.model().nu();
        let inner = &mut self.inner;
        py.detach(|| stateful(inner, t, &x, |m| m.step(t, &x, &s)).map(|r| PyMpcResult::from_result(&r, nu)))
            .map_err(|e| PushErr(e.into()).into())
    }

    /// The plan for one state with a given schedule, stateless (no observation, nothing
    /// remembered): what `step` plans, without the offset-free MPC's memory of earlier steps.
    fn solve(
        &mut self,
        py: Python<'_>,
        t: f64,
        x: &Bound<'_, PyAny>,
        schedule: &Bound<'_, PyAny>,
    ) -> PyResult<PyMpcResult> {
        let (x, s) = (state_arg(x)?, schedule_arg(schedule)?);
        let nu = self.inner.model().nu();
        let inner = &mut self.inner;
        py.detach(|| inner.step(t, &x, &s).map(|r| PyMpcResult::from_result(r, nu)))
            .map_err(|e| PushErr(e.into()).into())
    }

    /// One step of the family-of-modes controller (best of `settings["family"]`), stateful
    /// as `step`.
    fn step_family(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        let nu = self.inner.model().nu();
        let inner = &mut self.inner;
        py.detach(|| stateful(inner, t, &x, |m| m.step_family(t, &x)).map(|r| PyMpcResult::from_result(&r, nu)))
            .map_err(|e| PushErr(e.into()).into())
    }

    /// The family of modes' plan for one state, stateless (as `solve`).
    fn solve_family(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        let nu = self.inner.model().nu();
        let inner = &mut self.inner;
        py.detach(|| inner.step_family(t, &x).map(|r| PyMpcResult::from_result(r, nu)))
            .map_err(|e| PushErr(e.into()).into())
    }

    /// The sticking-only plan for one state, stateless (as `solve`).
    fn solve_sticking(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        let nu = self.inner.model().nu();
        let inner = &mut self.inner;
        py.detach(|| inner.step_sticking(t, &x).map(|r| PyMpcResult::from_result(r, nu)))
            .map_err(|e| PushErr(e.into()).into())
    }

    /// One step of the sticking-only controller, stateful as `step`.
    fn step_sticking(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        let nu = self.inner.model().nu();
        let inner = &mut self.inner;
        py.detach(|| stateful(inner, t, &x, |m| m.step_sticking(t, &x)).map(|r| PyMpcResult::from_result(&r, nu)))
            .map_err(|e| PushErr(e.into()).into())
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
/// A controller step as `Sim` and `Robot` take it (`pushcore::controller::Controller::step`):
/// observe `x` at `t` (observer or estimator), plan with `plan`, remember the input applied.
fn stateful(
    mpc: &mut Mpc,
    t: f64,
    x: &State,
    plan: impl FnOnce(&mut Mpc) -> Result<&StepResult, pushcore::InputError>,
) -> Result<StepResult, pushcore::InputError> {
    if t.is_finite() && x.iter().all(|v| v.is_finite()) {
        mpc.observe(t, x);
    }
    let r = plan(mpc)?.clone();
    mpc.remember(t, x, &r.u0);
    // The estimator predicts with the command the user applies, as a robot's (Robot::finish).
    if t.is_finite() && r.command.iter().all(|v| v.is_finite()) {
        mpc.record_sent(t, &r.command, true);
    }
    Ok(r)
}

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

/// The exact hybrid MPC (model §6): `HybridMpc(pusher="point", track=Track.eight(),
/// budget=None, search="default", model_path=None, estimator=None, **settings)`.
#[pyclass(name = "HybridMpc", module = "pushpy")]
pub struct PyHybridMpc {
    inner: HybridMpc,
    model: Model,
    track: Track,
}

#[pymethods]
impl PyHybridMpc {
    #[new]
    #[pyo3(signature = (pusher = None, track = None, budget = None, search = None, model_path = None, **kwargs))]
    fn new(
        pusher: Option<&Bound<'_, PyAny>>,
        track: Option<PyRef<'_, PyTrack>>,
        budget: Option<f64>,
        search: Option<&str>,
        model_path: Option<std::path::PathBuf>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let model = crate::model::model_or_point(pusher)?;
        let (kwargs, est) = split_estimator(kwargs)?;
        let settings = settings_arg(&model, kwargs.as_ref())?;
        let est = estimator_arg(&model, settings.default_estimator(), est.as_ref())?;
        let track = track_arg(track);
        let search = search_arg(search, budget)?;
        let classifier = match model_path {
            Some(p) => Some(Classifier::new(
                Mlp::load(&p, &Expect { pusher: model.kind(), segments: &settings.segments }).map_err(PushErr)?,
            )),
            None => None,
        };
        let mut inner = HybridMpc::new(model, track.clone(), settings, search).map_err(PushErr)?;
        inner.set_classifier(classifier).map_err(|e| PushErr(e.into()))?;
        inner.mpc().set_estimator(est).map_err(|e| PushErr(e.into()))?;
        Ok(Self { inner, model, track })
    }

    /// The MPC settings as a dict (the full effective settings the search labels with).
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::to_py(py, self.inner.settings())
    }

    /// Compute budget per search [s], or None (exact: run to the certificate).
    #[getter]
    fn budget(&self) -> Option<f64> {
        self.inner.search_settings().budget
    }

    #[setter]
    fn set_budget(&mut self, budget: Option<f64>) -> PyResult<()> {
        let s = SearchSettings { budget, ..*self.inner.search_settings() };
        self.inner.set_search_settings(s).map_err(|e| PushErr(e.into()).into())
    }

    /// Forgets the previous label and the dual vectors kept for warm starts.
    fn forget(&mut self) {
        self.inner.forget();
    }

    /// Exact optimal schedule at `(t, x)`: `(schedule or None if nothing is feasible,
    /// objective, stats)`.
    fn solve<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<(Option<String>, f64, Bound<'py, PyDict>)> {
        let x = state_arg(x)?;
        let inner = &mut self.inner;
        let s = py.detach(|| inner.solve(t, &x)).map_err(|e| PushErr(e.into()))?;
        Ok((s.schedule.map(|s| s.to_string()), s.search.objective, solution_stats(py, &s)?))
    }

    /// Brute force over all 6561 schedules: `(label, objective, runner_up)` or None.
    fn enumerate(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<Option<(String, f64, f64)>> {
        let x = state_arg(x)?;
        let inner = &mut self.inner;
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
        let inner = &mut self.inner;
        let sols = py
            .detach(|| {
                ts.iter()
                    .enumerate()
                    .map(|(i, &t)| {
                        inner.forget();
                        let d = ds.as_ref().map(|ds| [ds[4 * i], ds[4 * i + 1], ds[4 * i + 2], ds[4 * i + 3]]);
                        let x = State::from_column_slice(&xs[4 * i..4 * i + 4]);
                        with_disturbance(inner, |h| h.mpc(), d, |h| h.solve(t, &x))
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
        &self,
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
        for (i, &t) in ts.iter().enumerate() {
            let mut e = features(&self.model, &self.track, t, &State::from_column_slice(&xs[4 * i..4 * i + 4]));
            let m = symmetry && mirrors_at(&self.track, t);
            if m {
                e = mirror_features(&e);
            }
            out.extend(e);
            mir.push(m);
        }
        Ok((PyArray1::from_vec(py, out).reshape([k, 4])?.into_any(), PyArray1::from_vec(py, mir)))
    }

    /// One step of the "MPC (MIQP)" controller: the exact label, then the convex MPC.
    ///
    /// Stateful as `Mpc.step`: the offset-free MPC takes `x` as the measurement at `t` and
    /// remembers the command (`solve` is the stateless search for one state).
    fn step(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        let nu = self.model.nu();
        let inner = &mut self.inner;
        py.detach(|| {
            if t.is_finite() && x.iter().all(|v| v.is_finite()) {
                inner.mpc().observe(t, &x);
            }
            let r = inner.step(t, &x).map(|(r, _)| r.clone())?;
            inner.mpc().remember(t, &x, &r.u0);
            Ok::<_, pushcore::InputError>(PyMpcResult::from_result(&r, nu))
        })
        .map_err(|e| PushErr(e.into()).into())
    }
}

/// "MPC (learned modes)": the classifier predicts the schedule, the convex MPC solves it.
/// `LearnedMpc(model_path=None, pusher="point", track=Track.eight(), allow_model_mismatch=False,
/// **settings)`. The model must have been labelled with this controller's settings, slider
/// and pusher (`pushcore::provenance`); `allow_model_mismatch=True` accepts any mismatch,
/// with a `ModelMismatchWarning`, and `model_mismatch` lists what was accepted.
#[pyclass(name = "LearnedMpc", module = "pushpy")]
pub struct PyLearnedMpc {
    mpc: Mpc,
    classifier: Classifier,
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
        let settings = settings_arg(&model, kwargs.as_ref())?;
        let est = estimator_arg(&model, settings.default_estimator(), est.as_ref())?;
        let mut mpc = Mpc::new(model, track_arg(track), settings).map_err(PushErr)?;
        mpc.set_estimator(est).map_err(|e| PushErr(e.into()))?;
        let model_path = match model_path {
            Some(p) => p,
            None => shipped_model(py, &model)?,
        };
        let (classifier, mismatch, labelled_with) =
            learned_classifier(py, &model_path, &model, mpc.settings(), allow_model_mismatch)?;
        Ok(Self { mpc, classifier, mismatch, labelled_with })
    }

    /// The mismatches accepted by `allow_model_mismatch=True`, one line each (`field: model
    /// labelled with A, controller has B`); empty when the model matches.
    #[getter]
    fn model_mismatch(&self) -> Vec<String> {
        self.mismatch.clone()
    }

    /// The state estimator's settings as a dict, or None (the observer).
    #[getter]
    fn estimator_settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        estimator_settings_py(py, &self.mpc)
    }

    /// What the model's labels were made with: `{"mpc": .., "slider": .., "pusher": ..}`,
    /// or None for a file that records nothing (format_version 1).
    #[getter]
    fn labelled_with<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        label_settings_py(py, &self.labelled_with)
    }

    /// The controller's MPC settings as a dict.
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::to_py(py, self.mpc.settings())
    }

    /// The predicted schedule at `(t, x)`.
    fn predict(&self, t: f64, x: &Bound<'_, PyAny>) -> PyResult<String> {
        let x = state_arg(x)?;
        pushcore::error::check_finite("t", t).map_err(|e| PushErr(e.into()))?;
        let m = self.classifier.predict(self.mpc.model(), self.mpc.track(), t, &x);
        Ok(Schedule::from_modes(m).to_string())
    }

    /// One control step as `Sim` and `Robot` take it: the offset-free MPC (observer or
    /// estimator) takes `x` as the measurement at `t`, the classifier predicts the schedule
    /// for the state the QP plans from, the QP is solved and its command remembered.
    fn step(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        pushcore::error::check_finite("t", t).map_err(|e| PushErr(e.into()))?;
        let nu = self.mpc.model().nu();
        let (mpc, cls) = (&mut self.mpc, &self.classifier);
        py.detach(|| {
            stateful(mpc, t, &x, |m| {
                let modes = cls.predict(m.model(), m.track(), t, &m.shifted(t, &x));
                m.step(t, &x, &Schedule::from_modes(modes))
            })
            .map(|r| PyMpcResult::from_result(&r, nu))
        })
        .map_err(|e| PushErr(e.into()).into())
    }

    /// The plan for one state, stateless: predict, then solve the QP of that schedule
    /// (no observation, nothing remembered).
    fn solve(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>) -> PyResult<PyMpcResult> {
        let x = state_arg(x)?;
        pushcore::error::check_finite("t", t).map_err(|e| PushErr(e.into()))?;
        let nu = self.mpc.model().nu();
        let (mpc, cls) = (&mut self.mpc, &self.classifier);
        py.detach(|| {
            let m = cls.predict(mpc.model(), mpc.track(), t, &x);
            mpc.step(t, &x, &Schedule::from_modes(m)).map(|r| PyMpcResult::from_result(r, nu))
        })
        .map_err(|e| PushErr(e.into()).into())
    }

    /// The disturbance estimate `(d_x, d_y, d_ω, d_p)` the next step plans around.
    #[getter]
    fn disturbance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.mpc.disturbance())
    }
}
