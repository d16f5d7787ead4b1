//! `Estimator`: conversions around `pushcore::estimator`.

use crate::convert::{settings_from_json, to_json, to_py, FloatArray};
use crate::error::settings_err;
use crate::model::model_arg;
use numpy::{PyArray1, PyArray2};
use pushcore::estimator::{CameraFrame, Estimator, EstimatorSettings};
use pushcore::nalgebra::Vector3;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn vec3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vector3<f64>> {
    // Non-finite values are the estimator's to count, not an exception.
    let a = FloatArray::new(obj, what)?;
    let v = a.view();
    if v.shape() != [3] {
        return Err(crate::error::input_err(format!("{what} must have shape (3,), got {:?}", v.shape())));
    }
    Ok(Vector3::new(v[[0]], v[[1]], v[[2]]))
}

/// The offset-free state estimator (an EKF on `[x, y, θ, p, d]`).
#[pyclass(name = "Estimator", module = "pushpy")]
pub struct PyEstimator {
    inner: Estimator,
}

#[pymethods]
impl PyEstimator {
    /// `Estimator(pusher, settings=None, **kwargs)`: settings as a dict/JSON string or as
    /// keywords (unknown keys raise `SettingsError`); defaults per pusher kind.
    #[new]
    #[pyo3(signature = (pusher, settings = None, **kwargs))]
    fn new(
        pusher: &Bound<'_, PyAny>,
        settings: Option<&Bound<'_, PyAny>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let model = model_arg(pusher)?;
        let mut value = match settings {
            Some(s) if s.extract::<String>().is_ok() => {
                serde_json::from_str(&s.extract::<String>()?).map_err(|e| settings_err(e.to_string()))?
            }
            Some(s) => to_json(s)?,
            None => serde_json::Value::Object(Default::default()),
        };
        if let Some(k) = kwargs {
            let extra: serde_json::Value = to_json(k.as_any())?;
            if let (Some(m), serde_json::Value::Object(e)) = (value.as_object_mut(), extra) {
                m.extend(e);
            }
        }
        // Missing keys take the pusher's defaults (time_constant 1 s point, 0.3 s line).
        let mut base = serde_json::to_value(EstimatorSettings::default_for(model.kind()))
            .map_err(|e| settings_err(e.to_string()))?;
        let serde_json::Value::Object(user) = value else {
            return Err(settings_err("estimator settings must be a mapping"));
        };
        if user.keys().any(|k| base.get(k).is_none()) {
            // serde names the unknown key (deny_unknown_fields).
            settings_from_json::<EstimatorSettings>(serde_json::Value::Object(user))?;
            return Err(settings_err("unknown estimator setting"));
        }
        for (k, v) in user {
            base[&k] = v;
        }
        let s: EstimatorSettings = settings_from_json(base)?;
        let inner = Estimator::new(model, s).map_err(|e| crate::error::PushErr(e.into()))?;
        Ok(Self { inner })
    }

    /// The settings as a dict.
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, self.inner.settings())
    }

    /// Records the command sent at `t`: world pusher velocity `v = [vx, vy, ω]`, held until
    /// the next, and whether the pusher was in contact. Returns the status name.
    #[pyo3(signature = (t, v, in_contact = true))]
    fn record_command(&mut self, t: f64, v: &Bound<'_, PyAny>, in_contact: bool) -> PyResult<&'static str> {
        let v = vec3(v, "v")?;
        Ok(match self.inner.record_command(t, &v, in_contact) {
            pushcore::estimator::CommandStatus::Recorded => "recorded",
            pushcore::estimator::CommandStatus::Overwrote => "overwrote",
            pushcore::estimator::CommandStatus::Replaced => "replaced",
            pushcore::estimator::CommandStatus::OutOfOrder => "out_of_order",
            pushcore::estimator::CommandStatus::NonFinite => "non_finite",
        })
    }

    /// Uses a frame with sample time `t_s`, slider pose `(x, y, θ)` and pusher pose
    /// `(x, y, θ_p)`; returns what was done (`"updated"`, `"rejected"`, `"duplicate"`, ...).
    #[pyo3(signature = (t_s, slider_pose, pusher_pose, in_contact = true))]
    fn update(
        &mut self,
        t_s: f64,
        slider_pose: &Bound<'_, PyAny>,
        pusher_pose: &Bound<'_, PyAny>,
        in_contact: bool,
    ) -> PyResult<&'static str> {
        let f = CameraFrame {
            time: t_s,
            slider: vec3(slider_pose, "slider_pose")?,
            pusher: vec3(pusher_pose, "pusher_pose")?,
        };
        Ok(self.inner.update(&f, in_contact).name())
    }

    /// `(state [x, y, θ, p], d [d_x, d_y, d_ω, d_p])` at `t`, or `None` before the first
    /// frame.
    fn estimate<'py>(&self, py: Python<'py>, t: f64) -> Option<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
        self.inner
            .estimate(t)
            .map(|e| (PyArray1::from_slice(py, e.state.as_slice()), PyArray1::from_slice(py, &e.disturbance)))
    }

    /// Forgets the state; the next frame re-initialises the filter.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The filter's covariance `P` (8 x 8) at its time.
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let p = self.inner.snapshot().covariance;
        let rows: Vec<Vec<f64>> = (0..8).map(|i| (0..8).map(|j| p[(i, j)]).collect()).collect();
        PyArray2::from_vec2(py, &rows).expect("8 x 8")
    }

    /// `(innovation ν (5,), NIS)` of the last frame predicted to.
    fn innovation<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, f64) {
        let s = self.inner.snapshot();
        (PyArray1::from_slice(py, s.innovation.as_slice()), s.nis)
    }

    /// Everything for a trace: time, augmented state, covariance diagonal, innovation, NIS,
    /// last status and counters.
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.snapshot();
        let d = PyDict::new(py);
        let set = |k: &str, v: Bound<'py, PyAny>| d.set_item(k, v);
        set("t", s.t.into_pyobject(py)?.into_any())?;
        set("initialized", pyo3::types::PyBool::new(py, s.initialized).to_owned().into_any())?;
        set("z", PyArray1::from_slice(py, s.z.as_slice()).into_any())?;
        let diag: Vec<f64> = (0..8).map(|i| s.covariance[(i, i)]).collect();
        set("covariance_diagonal", PyArray1::from_vec(py, diag).into_any())?;
        set("innovation", PyArray1::from_slice(py, s.innovation.as_slice()).into_any())?;
        set("nis", s.nis.into_pyobject(py)?.into_any())?;
        d.set_item("status", s.status.map(|x| x.name()))?;
        set("counters", to_py(py, &s.counters)?)?;
        Ok(d)
    }
}
