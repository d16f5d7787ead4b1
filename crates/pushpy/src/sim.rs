//! `Sim`: conversions around `pushcore::sim` (the closed loop), run with the GIL released.

use crate::convert::FloatArray;
use crate::error::{input_err, settings_err, PushErr};
use crate::model::model_arg;
use crate::track::PyTrack;
use numpy::{PyArray1, PyArrayMethods};
use pushcore::estimator::EstimatorSettings;
use pushcore::nalgebra::Vector3;
use pushcore::plant::PlantSettings;
use pushcore::robot::{Robot, RobotOutput, RobotSettings, LIMIT_ACCEL, LIMIT_SPEED, LIMIT_TURN};
use pushcore::sensing::SensingSettings;
use pushcore::sim::{ComputeCharge, ControllerKind, PlantBackend, Push, Sim, SimSettings, Trace};
use pushcore::Track;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A plant written in Python (e.g. `pushpy.mujoco_plant.MujocoPlant`) behind
/// [`PlantBackend`]. The object provides `measure() -> (slider_pose, pusher_pose)`,
/// `step(command, duration) -> contact code`, `push(dx, dy, dtheta)`,
/// `truth() -> (slider_pose, pusher_pose, gap)` and a `name` attribute. The truth is read
/// once after every step and push, so the trait's getters need no Python call.
#[derive(Debug)]
struct PyPlantBackend {
    obj: Py<PyAny>,
    slider: Vector3<f64>,
    pusher: Vector3<f64>,
    gap: f64,
    name: &'static str,
    timestep: f64,
}

fn plant_failure(e: PyErr) -> pushcore::Error {
    pushcore::Error::Io(format!("external plant failed: {e}"))
}

fn pose3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vector3<f64>> {
    let v: Vec<f64> = obj.extract().map_err(|_| input_err(format!("{what} must be 3 numbers")))?;
    if v.len() != 3 {
        return Err(input_err(format!("{what} must have 3 entries, got {}", v.len())));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

impl PyPlantBackend {
    fn new(obj: Bound<'_, PyAny>) -> PyResult<Self> {
        for m in ["measure", "step", "push", "truth"] {
            if !obj.hasattr(m)? {
                return Err(settings_err(format!("the plant object has no method {m}()")));
            }
        }
        let name = match obj.getattr("name").and_then(|n| n.extract::<String>()) {
            Ok(n) if n == "mujoco" => "mujoco",
            _ => "external",
        };
        // An engine that advances by whole steps says so (`timestep`, s); others take any
        // duration.
        let timestep = match obj.getattr("timestep").and_then(|t| t.extract::<f64>()) {
            Ok(dt) if dt.is_finite() && dt > 0.0 => dt,
            _ => 0.0,
        };
        let mut b =
            Self { obj: obj.unbind(), slider: Vector3::zeros(), pusher: Vector3::zeros(), gap: 0.0, name, timestep };
        Python::attach(|py| b.refresh(py))?;
        Ok(b)
    }

    fn refresh(&mut self, py: Python<'_>) -> PyResult<()> {
        let t = self.obj.bind(py).call_method0("truth")?;
        let (s, p, g): (Bound<'_, PyAny>, Bound<'_, PyAny>, f64) = t.extract()?;
        self.slider = pose3(&s, "truth()[0]")?;
        self.pusher = pose3(&p, "truth()[1]")?;
        self.gap = g;
        Ok(())
    }
}

impl PlantBackend for PyPlantBackend {
    fn measure(&mut self) -> Result<(Vector3<f64>, Vector3<f64>), pushcore::Error> {
        Python::attach(|py| -> PyResult<_> {
            let m = self.obj.bind(py).call_method0("measure")?;
            let (s, p): (Bound<'_, PyAny>, Bound<'_, PyAny>) = m.extract()?;
            // Non-finite measurements are allowed through: the robot layer handles them.
            Ok((pose3(&s, "measure()[0]")?, pose3(&p, "measure()[1]")?))
        })
        .map_err(plant_failure)
    }

    fn step(&mut self, cmd: &Vector3<f64>, duration: f64) -> Result<i8, pushcore::Error> {
        Python::attach(|py| -> PyResult<i8> {
            let c = self.obj.bind(py).call_method1("step", ((cmd[0], cmd[1], cmd[2]), duration))?;
            let code: i8 = c.extract()?;
            self.refresh(py)?;
            Ok(code)
        })
        .map_err(plant_failure)
    }

    fn push(&mut self, dx: f64, dy: f64, dtheta: f64) -> Result<(), pushcore::Error> {
        Python::attach(|py| -> PyResult<()> {
            self.obj.bind(py).call_method1("push", (dx, dy, dtheta))?;
            self.refresh(py)
        })
        .map_err(plant_failure)
    }

    fn slider_pose(&self) -> Vector3<f64> {
        self.slider
    }

    fn pusher_pose(&self) -> Vector3<f64> {
        self.pusher
    }

    fn gap(&self) -> f64 {
        self.gap
    }

    fn name(&self) -> &'static str {
        self.name
    }

    fn timestep(&self) -> f64 {
        self.timestep
    }
}

/// The compute charge: `None` or `"none"` (not charged), `"measured"`, or a fixed charge in
/// seconds.
fn compute_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<ComputeCharge> {
    let Some(obj) = obj else { return Ok(ComputeCharge::None) };
    if let Ok(name) = obj.extract::<String>() {
        return match name.as_str() {
            "none" => Ok(ComputeCharge::None),
            "measured" => Ok(ComputeCharge::Measured),
            _ => Err(settings_err(format!("compute_charge must be 'none', 'measured' or seconds, got {name:?}"))),
        };
    }
    match obj.extract::<f64>() {
        Ok(c) if c.is_finite() && (0.0..=1.0).contains(&c) => Ok(ComputeCharge::Fixed(c)),
        _ => Err(settings_err("compute_charge must be 'none', 'measured' or a number of seconds in [0, 1]")),
    }
}

/// The full sensing settings of `spec` (a case name or a dict, as `Sim(sensing=...)`) at
/// control rate `rate`, every default filled in: what a run's camera does.
#[pyfunction]
#[pyo3(signature = (spec = None, rate = 250.0))]
pub fn sensing_settings<'py>(
    py: Python<'py>,
    spec: Option<&Bound<'py, PyAny>>,
    rate: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let s = sensing_arg(spec, rate)?;
    let d = crate::convert::to_py(py, &s)?;
    d.set_item("slider_angle_std", s.slider_angle())?;
    d.set_item("pusher_angle_std", s.pusher_angle())?;
    Ok(d)
}

/// The estimator's measurement model for a run's camera (`spec` as `Sim(sensing=...)`, at
/// control rate `rate`, with a plant's own pose noise folded in:
/// `SensingSettings::with_plant_noise`): `EstimatorSettings::told_camera`'s noise and frame
/// rate, the keys
/// `sigma_slider_pos`, `sigma_slider_angle`, `sigma_pusher_pos` and `rate`.
#[pyfunction]
#[pyo3(signature = (spec = None, rate = 250.0, pose_noise_std = (0.0, 0.0, 0.0)))]
pub fn estimator_for_camera<'py>(
    py: Python<'py>,
    spec: Option<&Bound<'py, PyAny>>,
    rate: f64,
    pose_noise_std: (f64, f64, f64),
) -> PyResult<Bound<'py, PyAny>> {
    let n = [pose_noise_std.0, pose_noise_std.1, pose_noise_std.2];
    if !n.iter().all(|v| v.is_finite() && *v >= 0.0) {
        return Err(settings_err("pose_noise_std must be finite and >= 0"));
    }
    let cam = sensing_arg(spec, rate)?.with_plant_noise(n);
    let e = EstimatorSettings::default().told_camera(&cam, rate);
    let d = PyDict::new(py);
    d.set_item("sigma_slider_pos", e.sigma_slider_pos)?;
    d.set_item("sigma_slider_angle", e.sigma_slider_angle)?;
    d.set_item("sigma_pusher_pos", e.sigma_pusher_pos)?;
    d.set_item("rate", e.rate)?;
    Ok(d.into_any())
}

/// The sensing model (model §13): a case name (`"ideal"`, `"realistic"`, `"noisy"`) or a dict of
/// `SensingSettings` fields (`"case"` picks the case the others override).
fn sensing_arg(obj: Option<&Bound<'_, PyAny>>, rate: f64) -> PyResult<SensingSettings> {
    let Some(obj) = obj else { return Ok(SensingSettings::ideal()) };
    if let Ok(name) = obj.extract::<String>() {
        return SensingSettings::named(&name).map_err(|e| settings_err(e.to_string()));
    }
    let dict = obj.cast::<PyDict>().map_err(|_| settings_err("sensing must be a case name or a dict of settings"))?;
    let value = crate::convert::to_json(dict.as_any())?;
    SensingSettings::from_json(&value.to_string(), rate).map_err(|e| settings_err(e.to_string()))
}

fn arr2<'py, T: numpy::Element + Copy>(py: Python<'py>, v: &[T], cols: usize) -> PyResult<Bound<'py, PyAny>> {
    let rows = v.len().checked_div(cols).unwrap_or(0);
    Ok(PyArray1::from_slice(py, v).reshape([rows, cols])?.into_any())
}

/// Converts a trace to a dict of numpy arrays.
pub fn trace_dict<'py>(py: Python<'py>, tr: &Trace) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("t", PyArray1::from_slice(py, &tr.t))?;
    d.set_item("x", arr2(py, &tr.x, 4)?)?;
    d.set_item("x_meas", arr2(py, &tr.x_meas, 4)?)?;
    d.set_item("frame_time", PyArray1::from_slice(py, &tr.frame_time))?;
    d.set_item("deadline", PyArray1::from_slice(py, &tr.deadline))?;
    d.set_item("certified", PyArray1::from_slice(py, &tr.certified))?;
    d.set_item("estimate", arr2(py, &tr.estimate, 4)?)?;
    d.set_item("covariance", arr2(py, &tr.covariance, 8)?)?;
    d.set_item("nis", PyArray1::from_slice(py, &tr.nis))?;
    d.set_item("search_gap", PyArray1::from_slice(py, &tr.search_gap))?;
    d.set_item("x_star", arr2(py, &tr.x_star, 4)?)?;
    d.set_item("u0", arr2(py, &tr.u0, tr.nu)?)?;
    d.set_item("command", arr2(py, &tr.command, 3)?)?;
    d.set_item("pusher", arr2(py, &tr.pusher, 3)?)?;
    d.set_item("gap", PyArray1::from_slice(py, &tr.gap))?;
    d.set_item("contact", PyArray1::from_slice(py, &tr.contact))?;
    d.set_item("schedule", arr2(py, &tr.schedule, 8)?)?;
    d.set_item("objective", PyArray1::from_slice(py, &tr.objective))?;
    d.set_item("status", PyArray1::from_slice(py, &tr.status))?;
    d.set_item("fallback", PyArray1::from_slice(py, &tr.fallback))?;
    d.set_item("iterations", PyArray1::from_slice(py, &tr.iterations))?;
    d.set_item("qp_solves", PyArray1::from_slice(py, &tr.qp_solves))?;
    d.set_item("compute_time", PyArray1::from_slice(py, &tr.compute_time))?;
    d.set_item("phase", PyArray1::from_slice(py, &tr.phase))?;
    d.set_item("limited", PyArray1::from_slice(py, &tr.limited))?;
    d.set_item("disturbance", arr2(py, &tr.disturbance, 4)?)?;
    d.set_item("integral", arr2(py, &tr.integral, 2)?)?;
    d.set_item("push_rows", tr.push_rows.clone())?;
    Ok(d)
}

/// A closed-loop run (model §9), advanced in chunks so a progress bar can follow it.
///
/// `Sim(controller="fom", pusher="point", track=Track.eight(), model_path=None,
/// duration=10.0, rate=250.0, start_offset=(0, 0.02, 0.1, 0), pushes=(), plant=None,
/// pose_noise_std=(0, 0, 0), latency=0.0, seed=0, mpc_settings=None, robot_settings=None,
/// pusher_start_gap=0.0, engine=None)`. `plant` is a PointPusher/LinePusher carrying the
/// built-in plant's own parameters (mismatch); default: the controller's. `engine` is
/// another plant (an object with the `measure/step/push/truth` protocol, e.g.
/// `pushpy.mujoco_plant.MujocoPlant`), already at its start poses; it carries its own
/// noise and latency, and `plant`, `pose_noise_std`, `latency` and `seed` must then be left
/// at their defaults. `allow_model_mismatch` as for `LearnedMpc`.
#[pyclass(name = "Sim", module = "pushpy")]
pub struct PySim {
    inner: Option<Sim>,
    mismatch: Vec<String>,
}

#[pymethods]
impl PySim {
    #[new]
    #[pyo3(signature = (controller = "fom", pusher = None, track = None, model_path = None, duration = 10.0, rate = 250.0,
                        start_offset = None, pushes = None, plant = None, pose_noise_std = None, latency = 0.0, seed = 0,
                        mpc_settings = None, robot_settings = None, pusher_start_gap = 0.0, engine = None,
                        allow_model_mismatch = false, sensing = None, compute_charge = None, search_budget = None,
                        estimator = None))]
    fn new(
        py: Python<'_>,
        controller: &str,
        pusher: Option<&Bound<'_, PyAny>>,
        track: Option<PyRef<'_, PyTrack>>,
        model_path: Option<std::path::PathBuf>,
        duration: f64,
        rate: f64,
        start_offset: Option<&Bound<'_, PyAny>>,
        pushes: Option<&Bound<'_, PyAny>>,
        plant: Option<&Bound<'_, PyAny>>,
        pose_noise_std: Option<&Bound<'_, PyAny>>,
        latency: f64,
        seed: u64,
        mpc_settings: Option<&Bound<'_, PyDict>>,
        robot_settings: Option<&Bound<'_, PyDict>>,
        pusher_start_gap: f64,
        engine: Option<Bound<'_, PyAny>>,
        allow_model_mismatch: bool,
        sensing: Option<&Bound<'_, PyAny>>,
        compute_charge: Option<&Bound<'_, PyAny>>,
        search_budget: Option<f64>,
        estimator: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let kind = ControllerKind::parse(controller).map_err(|e| settings_err(e.to_string()))?;
        let model = crate::model::model_or_point(pusher)?;
        let sensing = sensing_arg(sensing, rate)?;
        let plant_model = match plant {
            Some(p) => model_arg(p)?,
            None => model,
        };
        if plant_model.kind() != model.kind() {
            return Err(settings_err("the plant's pusher must be of the controller's kind"));
        }
        let track = track.map(|t| t.inner.clone()).unwrap_or_else(Track::paper);
        let mut s = SimSettings { duration, rate, ..Default::default() };
        if let Some(o) = start_offset {
            let v = FloatArray::new(o, "start_offset")?.vector("start_offset", 4)?;
            s.start_offset.copy_from_slice(&v);
        }
        if let Some(p) = pushes {
            for item in p.try_iter()? {
                let v = FloatArray::new(&item?, "push")?.vector("push (t, dx, dy, dtheta)", 4)?;
                s.pushes.push(Push { time: v[0], offset: [v[1], v[2], v[3]] });
            }
        }
        let mut ps = PlantSettings {
            slider: *plant_model.slider().params(),
            pusher: *plant_model.pusher(),
            latency,
            seed,
            ..Default::default()
        };
        if let Some(n) = pose_noise_std {
            let v = FloatArray::new(n, "pose_noise_std")?.vector("pose_noise_std", 3)?;
            ps.pose_noise_std.copy_from_slice(&v);
        }
        s.plant = ps;
        s.robot = crate::convert::settings_from_kwargs(robot_settings)?;
        s.pusher_start_gap = pusher_start_gap;
        s.sensing = sensing;
        s.compute = compute_arg(compute_charge)?;
        let settings = crate::mpc::settings_arg(&model, mpc_settings)?;
        // The Sim knows its camera, and the built-in plant's own pose noise is a camera's
        // noise (its latency, model §9's, delays commands, not frames): without an estimator
        // setting it takes the project's for that camera.
        let camera = s.sensing.with_plant_noise(s.plant.pose_noise_std);
        s.estimator = crate::mpc::estimator_arg(&model, settings.estimator_for_camera(&camera, s.rate), estimator)?;
        let est = match &s.estimator {
            Some(e) => serde_json::to_value(e).map_err(|e| settings_err(e.to_string()))?,
            None => serde_json::Value::Bool(false),
        };
        let args = crate::mpc::ControllerArgs {
            kind,
            model,
            track: track.clone(),
            model_path,
            mpc: mpc_settings,
            estimator: est,
            allow_model_mismatch,
            search_budget,
        };
        let crate::mpc::Built { ctrl, mismatch, .. } = crate::mpc::build_controller(py, args)?;
        let sim = match engine {
            None => Sim::new(ctrl, track, s).map_err(PushErr)?,
            Some(obj) => {
                if plant.is_some() || pose_noise_std.is_some() || latency != 0.0 || seed != 0 {
                    return Err(settings_err(
                        "plant, pose_noise_std, latency and seed configure the built-in plant; give them to the engine",
                    ));
                }
                let backend = PyPlantBackend::new(obj)?;
                Sim::with_plant(ctrl, track, s, Box::new(backend)).map_err(PushErr)?
            }
        };
        Ok(Self { inner: Some(sim), mismatch })
    }

    /// The model mismatches accepted by `allow_model_mismatch=True` (see
    /// `LearnedMpc.model_mismatch`); empty when the model matches or there is none.
    #[getter]
    fn model_mismatch(&self) -> Vec<String> {
        self.mismatch.clone()
    }

    /// The plant's name (`"builtin"`, `"mujoco"`, `"external"`).
    #[getter]
    fn plant_name(&self) -> &'static str {
        self.inner.as_ref().map_or("none", |s| s.plant().name())
    }

    /// Runs until simulated time `until` [s] (or the end).
    fn advance(&mut self, py: Python<'_>, until: f64) -> PyResult<()> {
        let sim = self.inner.as_mut().ok_or_else(|| input_err("simulation is gone"))?;
        py.detach(|| sim.advance(until)).map_err(|e| PushErr(e).into())
    }

    /// Whether the run is complete.
    #[getter]
    fn done(&self) -> bool {
        self.inner.as_ref().is_none_or(|s| s.done())
    }

    /// Simulated time reached [s].
    #[getter]
    fn time(&self) -> f64 {
        self.inner.as_ref().map_or(0.0, |s| s.time())
    }

    /// The trace so far as a dict of numpy arrays.
    fn trace<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let sim = self.inner.as_ref().ok_or_else(|| input_err("simulation is gone"))?;
        trace_dict(py, sim.trace())
    }
}

/// Writes a trace (from `Sim.trace()`'s run) to an MCAP file Foxglove opens directly.
#[pyfunction]
#[pyo3(signature = (path, sim, scenario = "nominal"))]
pub fn write_mcap<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
    sim: &mut PySim,
    scenario: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let s = sim.inner.as_mut().ok_or_else(|| input_err("simulation is gone"))?;
    let meta = pushcore::log::LogMeta {
        controller: s.controller_kind().name().into(),
        scenario: scenario.into(),
        rate: s.settings().rate,
        plant: s.plant().name().into(),
    };
    let (model, track) = (s.model(), s.track().clone());
    let summary = py.detach(|| pushcore::log::write_mcap(&path, s.trace(), &model, &track, &meta)).map_err(PushErr)?;
    let d = PyDict::new(py);
    d.set_item("messages", summary.messages)?;
    d.set_item("bytes", summary.bytes)?;
    d.set_item("channels", summary.channels)?;
    Ok(d)
}

fn limit_names(bits: u8) -> Vec<&'static str> {
    [(LIMIT_SPEED, "speed"), (LIMIT_ACCEL, "acceleration"), (LIMIT_TURN, "turn_rate")]
        .into_iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, n)| n)
        .collect()
}

fn robot_output<'py>(py: Python<'py>, o: &RobotOutput, nu: usize) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("command", PyArray1::from_slice(py, o.command.as_slice()))?;
    d.set_item("raw_command", PyArray1::from_slice(py, o.raw_command.as_slice()))?;
    d.set_item("phase", o.phase.name())?;
    d.set_item("limited", limit_names(o.limited))?;
    d.set_item("state", PyArray1::from_slice(py, o.state.as_slice()))?;
    d.set_item("p", o.estimate.map(|e| e.p))?;
    d.set_item("gap", o.estimate.map(|e| e.gap))?;
    d.set_item("contact_made", o.contact_made)?;
    d.set_item("compute_time", o.compute_time)?;
    match &o.control {
        Some(c) => {
            d.set_item(
                "schedule",
                c.schedule.and_then(|s| s.labels()).map(|l| l.iter().map(|m| char::from(b'0' + m)).collect::<String>()),
            )?;
            d.set_item("objective", c.objective)?;
            d.set_item("certified", c.certified)?;
            d.set_item("search_gap", if c.gap.is_nan() { None } else { Some(c.gap) })?;
            d.set_item("u0", PyArray1::from_slice(py, &c.u0[..nu]))?;
            d.set_item(
                "fallback",
                match c.fallback {
                    pushcore::Fallback::None => "none",
                    pushcore::Fallback::FamilyOfModes(_) => "family_of_modes",
                    pushcore::Fallback::SafeStop => "safe_stop",
                },
            )?;
        }
        None => {
            d.set_item("schedule", py.None())?;
            d.set_item("objective", py.None())?;
            d.set_item("certified", py.None())?;
            d.set_item("search_gap", py.None())?;
            d.set_item("u0", py.None())?;
            d.set_item("fallback", py.None())?;
        }
    }
    Ok(d)
}

/// A controller a robot can run (model §12): any controller kind behind the robot layer.
///
/// `Robot(controller="learned", pusher=None, track=None, model_path=None, rate=250.0,
/// mpc_settings=None, robot_settings=None, allow_model_mismatch=False, search_budget=None)`
/// (`search_budget`: seconds per exact search, `miqp` only; `model_path` gives it the
/// classifier's hint). `step(t, slider_pose, pusher_pose)` takes what
/// a robot measures; `step_state(t, x)` a state. Neither raises for any measurement: off the
/// face, separated or far away it approaches, on NaN it holds then ramps down; the result
/// dict says which (`phase`) and which limits acted (`limited`).
#[pyclass(name = "Robot", module = "pushpy")]
pub struct PyRobot {
    inner: Robot,
    nu: usize,
    mismatch: Vec<String>,
}

#[pymethods]
impl PyRobot {
    #[new]
    #[pyo3(signature = (controller = "learned", pusher = None, track = None, model_path = None, rate = 250.0,
                        mpc_settings = None, robot_settings = None, allow_model_mismatch = false, search_budget = None,
                        estimator = None))]
    fn new(
        py: Python<'_>,
        controller: &str,
        pusher: Option<&Bound<'_, PyAny>>,
        track: Option<PyRef<'_, PyTrack>>,
        model_path: Option<std::path::PathBuf>,
        rate: f64,
        mpc_settings: Option<&Bound<'_, PyDict>>,
        robot_settings: Option<&Bound<'_, PyDict>>,
        allow_model_mismatch: bool,
        search_budget: Option<f64>,
        estimator: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let kind = ControllerKind::parse(controller).map_err(|e| settings_err(e.to_string()))?;
        if !(rate.is_finite() && (1.0..=1e4).contains(&rate)) {
            return Err(settings_err(format!("invalid setting rate = {rate}: must be in [1, 1e4] Hz")));
        }
        let model = crate::model::model_or_point(pusher)?;
        let track = track.map(|t| t.inner.clone()).unwrap_or_else(Track::paper);
        let args = crate::mpc::ControllerArgs {
            kind,
            model,
            track,
            model_path,
            mpc: mpc_settings,
            estimator: crate::mpc::estimator_value(estimator)?,
            allow_model_mismatch,
            search_budget,
        };
        let crate::mpc::Built { ctrl, mismatch, .. } = crate::mpc::build_controller(py, args)?;
        let rs: RobotSettings = crate::convert::settings_from_kwargs(robot_settings)?;
        let rs = RobotSettings { period: 1.0 / rate, ..rs };
        Ok(Self { inner: Robot::new(ctrl, rs).map_err(PushErr)?, nu: model.nu(), mismatch })
    }

    /// The model mismatches accepted by `allow_model_mismatch=True` (see
    /// `LearnedMpc.model_mismatch`).
    #[getter]
    fn model_mismatch(&self) -> Vec<String> {
        self.mismatch.clone()
    }

    /// One step from measured poses `(x, y, θ)` of the slider and the pusher, sampled at
    /// `t_sample <= t` (default `t`: the poses are of now). With the state estimator the
    /// controller predicts a late frame forward to `t` (`Robot::step_at`).
    #[pyo3(signature = (t, slider_pose, pusher_pose, t_sample = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        slider_pose: &Bound<'py, PyAny>,
        pusher_pose: &Bound<'py, PyAny>,
        t_sample: Option<f64>,
    ) -> PyResult<crate::record::PyRobotOutput> {
        let s = raw3(slider_pose, "slider_pose")?;
        let p = raw3(pusher_pose, "pusher_pose")?;
        let ts = crate::mpc::sample_time(t, t_sample)?;
        let r = &mut self.inner;
        let o = py.detach(|| r.step_at(t, ts, &s, &p));
        robot_output(py, &o, self.nu).map(crate::record::PyRobotOutput::new)
    }

    /// One step from a state `x = [x, y, θ, p]` (the pusher touching the face at `p`).
    fn step_state<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<crate::record::PyRobotOutput> {
        let v = FloatArray::new(x, "x")?;
        let view = v.view();
        if view.shape() != [4] {
            return Err(input_err(format!("x must have shape (4,), got {:?}", view.shape())));
        }
        let x = pushcore::State::new(view[[0]], view[[1]], view[[2]], view[[3]]);
        let r = &mut self.inner;
        let o = py.detach(|| r.step_state(t, &x));
        robot_output(py, &o, self.nu).map(crate::record::PyRobotOutput::new)
    }

    /// Forgets the contact state and the last command.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Whether the last step was in contact.
    #[getter]
    fn in_contact(&self) -> bool {
        self.inner.in_contact()
    }

    /// The robot settings as a dict.
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::to_py(py, self.inner.settings())
    }
}

/// Three numbers, NaN allowed (the robot layer handles non-finite measurements); a wrong
/// shape is still an error.
fn raw3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vector3<f64>> {
    let a = FloatArray::new(obj, what)?;
    let v = a.view();
    if v.shape() != [3] {
        return Err(input_err(format!("{what} must have shape (3,), got {:?}", v.shape())));
    }
    Ok(Vector3::new(v[[0]], v[[1]], v[[2]]))
}
