//! `Sim`: conversions around `pushcore::sim` (the closed loop), run with the GIL released.

use crate::convert::FloatArray;
use crate::error::{input_err, settings_err, PushErr};
use crate::model::model_arg;
use crate::track::PyTrack;
use numpy::{PyArray1, PyArrayMethods};
use pushcore::classifier::Classifier;
use pushcore::hybrid::{HybridMpc, SearchSettings};
use pushcore::mlp::{Expect, Mlp};
use pushcore::mpc::{Mpc, MpcSettings};
use pushcore::plant::PlantSettings;
use pushcore::sim::{Controller, ControllerKind, Push, Sim, SimSettings, Trace};
use pushcore::{Model, Track};
use pyo3::prelude::*;
use pyo3::types::PyDict;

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
    d.set_item("push_rows", tr.push_rows.clone())?;
    Ok(d)
}

/// A closed-loop run (SPEC §9), advanced in chunks so a progress bar can follow it.
///
/// `Sim(controller="fom", pusher="point", track=Track.eight(), model_path=None,
/// duration=10.0, rate=250.0, start_offset=(0, 0.02, 0.1, 0), pushes=(), plant=None,
/// pose_noise_std=(0, 0, 0), latency=0.0, seed=0)`. `plant` is a PointPusher/LinePusher
/// carrying the plant's own parameters (mismatch); default: the controller's.
#[pyclass(name = "Sim", module = "pushpy")]
pub struct PySim {
    inner: Option<Sim>,
}

fn make_controller(
    kind: ControllerKind,
    model: Model,
    track: &Track,
    model_path: Option<&str>,
    settings: MpcSettings,
) -> PyResult<Controller> {
    let mpc = || Mpc::new(model, track.clone(), settings.clone()).map_err(|e| PyErr::from(PushErr(e)));
    Ok(match kind {
        ControllerKind::Learned => {
            let path = model_path.ok_or_else(|| settings_err("controller 'learned' needs model_path"))?;
            let mlp =
                Mlp::load(path, &Expect { pusher: model.kind(), segments: &settings.segments }).map_err(PushErr)?;
            Controller::Learned { mpc: mpc()?, classifier: Classifier::new(mlp) }
        }
        ControllerKind::Miqp => Controller::Miqp(
            HybridMpc::new(model, track.clone(), settings.clone(), SearchSettings::default()).map_err(PushErr)?,
        ),
        ControllerKind::Fom => Controller::Fom(mpc()?),
        ControllerKind::Stick => Controller::Stick(mpc()?),
    })
}

#[pymethods]
impl PySim {
    #[new]
    #[pyo3(signature = (controller = "fom", pusher = None, track = None, model_path = None, duration = 10.0, rate = 250.0,
                        start_offset = None, pushes = None, plant = None, pose_noise_std = None, latency = 0.0, seed = 0,
                        mpc_settings = None))]
    fn new(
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
    ) -> PyResult<Self> {
        let kind = ControllerKind::parse(controller).map_err(|e| settings_err(e.to_string()))?;
        let model = crate::model::model_or_point(pusher)?;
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
        let path = model_path.as_ref().map(|p| p.to_string_lossy().into_owned());
        let settings = crate::mpc::settings_arg(&model, mpc_settings)?;
        let ctrl = make_controller(kind, model, &track, path.as_deref(), settings)?;
        Ok(Self { inner: Some(Sim::new(ctrl, track, s).map_err(PushErr)?) })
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
    };
    let (model, track) = (s.model(), s.track().clone());
    let summary = py.detach(|| pushcore::log::write_mcap(&path, s.trace(), &model, &track, &meta)).map_err(PushErr)?;
    let d = PyDict::new(py);
    d.set_item("messages", summary.messages)?;
    d.set_item("bytes", summary.bytes)?;
    d.set_item("channels", summary.channels)?;
    Ok(d)
}
