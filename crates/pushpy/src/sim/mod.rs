//! `Sim`: conversions around `pushcore::sim` (the closed loop), run with the GIL released:
//! `mod.rs` the run and its trace, `backend.rs` a Python plant behind `PlantBackend`,
//! `sensing.rs` the camera's and the estimator's settings, `robot.rs` `Robot`.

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
use pushcore::sim::{ComputeCharge, ControllerKind, GoalStart, PlantBackend, Push, Sim, SimSettings, Trace};
use pushcore::task::Task;
use pushcore::Track;
use pyo3::prelude::*;
use pyo3::types::PyDict;

mod backend;
mod robot;
mod sensing;

use backend::PyPlantBackend;
pub use robot::PyRobot;
use sensing::sensing_arg;
pub use sensing::{estimator_for_camera, sensing_settings};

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
    d.set_item("goal_reached", tr.goal_reached)?;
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
///
/// `task` a goal pose instead of the track (as `Robot`'s): the slider starts at `start_pose`
/// `(x, y, θ)`, the finger at `pusher_start` `(x, y)` or touching the middle of face
/// `start_face`; the run ends when the goal is reached (`trace()["goal_reached"]`, the row)
/// or at `duration`. On the built-in plant the slider must be a polygon.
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
                        estimator = None, task = None, start_pose = None, pusher_start = None, start_face = 0))]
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
        task: Option<&Bound<'_, PyAny>>,
        start_pose: Option<&Bound<'_, PyAny>>,
        pusher_start: Option<&Bound<'_, PyAny>>,
        start_face: usize,
    ) -> PyResult<Self> {
        let task = crate::task::task_arg(task)?;
        let asked = ControllerKind::parse(controller).map_err(|e| settings_err(e.to_string()))?;
        let kind = pushcore::robot::controller_for_task(task.as_ref(), asked);
        let goal = match &task {
            Some(Task::Goal(g)) => {
                let pose = start_pose.ok_or_else(|| settings_err("a goal task's Sim needs start_pose (x, y, θ)"))?;
                let v = FloatArray::new(pose, "start_pose")?.vector("start_pose", 3)?;
                let pusher = match pusher_start {
                    Some(p) => {
                        let v = FloatArray::new(p, "pusher_start")?.vector("pusher_start", 2)?;
                        Some([v[0], v[1]])
                    }
                    None => None,
                };
                Some((*g, GoalStart { slider: [v[0], v[1], v[2]], pusher, face: start_face }))
            }
            _ => {
                if start_pose.is_some() || pusher_start.is_some() || start_face != 0 {
                    return Err(settings_err("start_pose, pusher_start and start_face start a goal task"));
                }
                None
            }
        };
        let model = crate::model::model_or_point(pusher)?;
        let sensing = sensing_arg(sensing, rate)?;
        let plant_model = match plant {
            Some(p) => model_arg(p)?,
            None => model,
        };
        if plant_model.kind() != model.kind() {
            return Err(settings_err("the plant's pusher must be of the controller's kind"));
        }
        let track = match (&task, track) {
            (Some(Task::Track(_)), Some(_)) => return Err(settings_err("give the track as track= or task=, not both")),
            (Some(Task::Track(t)), None) => t.clone(),
            (_, t) => t.map(|t| t.inner.clone()).unwrap_or_else(Track::paper),
        };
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
        s.estimator = crate::mpc::estimator_arg(
            &model,
            settings.estimator_for_camera(&camera, s.rate, model.slider().shape()),
            estimator,
        )?;
        let est = match s.estimator {
            Some(e) => pushcore::estimator::EstimatorChoice::On(e.into()),
            None => pushcore::estimator::EstimatorChoice::Off,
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
        let sim = match (engine, goal) {
            (None, None) => Sim::new(ctrl, track, s).map_err(PushErr)?,
            (None, Some((g, start))) => Sim::with_goal(ctrl, g, start, s).map_err(PushErr)?,
            (Some(obj), goal) => {
                if plant.is_some() || pose_noise_std.is_some() || latency != 0.0 || seed != 0 {
                    return Err(settings_err(
                        "plant, pose_noise_std, latency and seed configure the built-in plant; give them to the engine",
                    ));
                }
                let backend = Box::new(PyPlantBackend::new(obj)?);
                match goal {
                    // The engine is at its start poses already.
                    Some((g, _)) => Sim::with_plant_goal(ctrl, g, s, backend),
                    None => Sim::with_plant(ctrl, track, s, backend),
                }
                .map_err(PushErr)?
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
