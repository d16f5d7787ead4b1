//! `Plant` and `resolve_velocity`: conversions around `pushcore::plant`.

use crate::convert::{settings_from_kwargs, FloatArray};
use crate::error::{settings_err, PushResult};
use crate::model::model_arg;
use numpy::PyArray1;
use pushcore::model::{Mode, State};
use pushcore::plant::{resolve_velocity as core_resolve, ContactInfo, ContactMode, Plant, PlantSettings, StepInfo};
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn mode_name(m: ContactMode) -> &'static str {
    match m {
        ContactMode::Separated => "separated",
        ContactMode::Stick => "stick",
        ContactMode::SlideLeft => "slide_left",
        ContactMode::SlideRight => "slide_right",
    }
}

fn contact_dict<'py>(py: Python<'py>, c: &ContactInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let list = pyo3::types::PyList::empty(py);
    for k in c.active() {
        let e = PyDict::new(py);
        e.set_item("mode", mode_name(k.mode))?;
        e.set_item("normal_force", k.normal_force)?;
        e.set_item("tangential_force", k.tangential_force)?;
        e.set_item("gap", k.gap)?;
        e.set_item("position", k.position.to_vec())?;
        e.set_item("on_face", k.on_face)?;
        e.set_item("relative_velocity", k.relative_velocity.to_vec())?;
        list.append(e)?;
    }
    d.set_item("contacts", list)?;
    d.set_item("in_contact", c.in_contact())?;
    // One type whatever the contact: the name, as each contact's own `mode`, and the code of
    // `Sim`'s trace (`-1` separated, `0` stick, `1` slide left, `2` slide right).
    let (name, code) = match c.mode() {
        None => (mode_name(ContactMode::Separated), -1i8),
        Some(Mode::Stick) => (mode_name(ContactMode::Stick), 0),
        Some(Mode::SlideLeft) => (mode_name(ContactMode::SlideLeft), 1),
        Some(Mode::SlideRight) => (mode_name(ContactMode::SlideRight), 2),
    };
    d.set_item("mode", name)?;
    d.set_item("mode_code", code)?;
    d.set_item("gap", c.min_gap())?;
    d.set_item("twist", c.twist.as_slice().to_vec())?;
    Ok(d)
}

fn step_dict<'py>(py: Python<'py>, s: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = contact_dict(py, &s.contact)?;
    d.set_item("substeps", s.substeps)?;
    d.set_item("lcp_failures", s.lcp_failures)?;
    d.set_item("lcp_retries", s.lcp_retries)?;
    d.set_item("max_pivots", s.max_pivots)?;
    d.set_item("dropped_commands", s.dropped_commands)?;
    Ok(d)
}

/// The velocity-driven quasi-static plant: a simulated robot and slider.
#[pyclass(name = "Plant", module = "pushpy")]
pub struct PyPlant {
    inner: Plant,
}

#[pymethods]
impl PyPlant {
    /// `Plant(x0, pusher="point", dt=1e-3, pose_noise_std=(0,0,0), latency=0.0, seed=0)`.
    ///
    /// `pusher` (a PointPusher/LinePusher, or "point"/"line") carries the plant's own slider
    /// and friction, which may differ from the controller's. `x0 = [x, y, θ, p]` puts the
    /// pusher flush on the face at `p`.
    #[new]
    #[pyo3(signature = (x0, pusher = None, **kwargs))]
    fn new(
        x0: &Bound<'_, PyAny>,
        pusher: Option<&Bound<'_, PyAny>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let x = FloatArray::new(x0, "x0")?.vector("x0", 4)?;
        if let Some(k) = kwargs {
            for key in ["slider", "pusher"] {
                if k.contains(key)? {
                    return Err(settings_err(format!("pass the plant's {key} as a PointPusher/LinePusher object")));
                }
            }
        }
        let mut settings: PlantSettings = settings_from_kwargs(kwargs)?;
        let model = crate::model::model_or_point(pusher)?;
        settings.slider = *model.slider().params();
        settings.pusher = *model.pusher();
        let inner = Plant::new(settings, &State::from_column_slice(&x)).map_err(crate::error::PushErr)?;
        Ok(Self { inner })
    }

    /// Holds the world pusher velocity `cmd = [vx, vy, ω]` for `duration` seconds; returns
    /// what happened (contacts, substeps, LCP statistics).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        cmd: &Bound<'py, PyAny>,
        duration: f64,
    ) -> PyResult<crate::record::PyPlantStep> {
        let c = FloatArray::new(cmd, "cmd")?.vector("cmd", 3)?;
        let info = self
            .inner
            .step(&pushcore::nalgebra::Vector3::new(c[0], c[1], c[2]), duration)
            .map_err(|e| crate::error::PushErr(e.into()))?;
        step_dict(py, &info).map(crate::record::PyPlantStep::new)
    }

    /// The true state `[x, y, θ, p]` (`p`: the pusher's coordinate along the face).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.state().as_slice())
    }

    /// A noisy measurement of the state.
    fn measure<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.measure().as_slice())
    }

    /// Slider pose `[x, y, θ]`.
    #[getter]
    fn slider_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.slider_pose().as_slice())
    }

    /// Pusher pose `[x, y, θ_p]`.
    #[getter]
    fn pusher_pose<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.pusher_pose().as_slice())
    }

    /// Smallest gap between pusher and face [m] (0 in contact).
    #[getter]
    fn gap(&self) -> f64 {
        self.inner.gap()
    }

    /// Simulated time [s].
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }

    /// The contacts after the last step.
    #[getter]
    fn contact<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        contact_dict(py, self.inner.contact())
    }

    /// An impulsive push: the slider pose jumps by `(dx, dy, dθ)`, the pusher stays put.
    fn push(&mut self, dx: f64, dy: f64, dtheta: f64) -> PushResult<()> {
        Ok(self.inner.push(dx, dy, dtheta)?)
    }
}

/// Instantaneous contact resolution for a flush pusher at zero gap: the slider twist,
/// `ṗ`, the forces (input layout) and the mode per contact produced by pusher velocity `v`.
#[pyfunction]
pub fn resolve_velocity<'py>(
    py: Python<'py>,
    pusher: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    v: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let model = model_arg(pusher)?;
    let xs = FloatArray::new(x, "x")?.vector("x", 4)?;
    let vs = FloatArray::new(v, "v")?.vector("v", 3)?;
    let r =
        core_resolve(&model, &State::from_column_slice(&xs), &pushcore::nalgebra::Vector3::new(vs[0], vs[1], vs[2]))
            .map_err(|e| crate::error::PushErr(e.into()))?;
    let d = PyDict::new(py);
    d.set_item("twist", PyArray1::from_slice(py, r.twist.as_slice()))?;
    d.set_item("pdot", r.pdot)?;
    d.set_item("input", PyArray1::from_slice(py, &r.input[..model.nu()]))?;
    d.set_item("modes", r.modes[..model.n_contacts()].iter().map(|m| mode_name(*m)).collect::<Vec<_>>())?;
    d.set_item("solved", r.status == pushcore::plant::LcpStatus::Solved)?;
    Ok(d)
}
