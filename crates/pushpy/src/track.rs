//! `Track`: conversions around `pushcore::trajectory`.

use crate::convert::{times, to_py, FloatArray};
use crate::error::{settings_err, PushResult};
use numpy::{PyArray1, PyArrayMethods};
use pushcore::{nominal, PathTrack, Track};
use pyo3::prelude::*;

/// A nominal trajectory: the 8-track, a circle, a line or a smooth user path.
#[pyclass(name = "Track", module = "pushpy", frozen)]
#[derive(Clone)]
pub struct PyTrack {
    pub inner: Track,
}

fn stack<'py>(py: Python<'py>, data: Vec<f64>, k: usize, n: usize, batched: bool) -> PyResult<Bound<'py, PyAny>> {
    let a = PyArray1::from_vec(py, data);
    if batched {
        Ok(a.reshape([k, n])?.into_any())
    } else {
        Ok(a.into_any())
    }
}

#[pymethods]
impl PyTrack {
    /// The paper's 8-shaped track: two tangent circles of `radius` travelled at `speed`.
    #[staticmethod]
    #[pyo3(signature = (radius = 0.15, speed = 0.05))]
    fn eight(radius: f64, speed: f64) -> PushResult<Self> {
        Ok(Self { inner: Track::Eight { radius, speed }.prepared()? })
    }

    /// One circle from the origin heading +x (counter-clockwise about (0, R) if `ccw`).
    #[staticmethod]
    #[pyo3(signature = (radius = 0.15, speed = 0.05, ccw = true))]
    fn circle(radius: f64, speed: f64, ccw: bool) -> PushResult<Self> {
        Ok(Self { inner: Track::Circle { radius, speed, ccw }.prepared()? })
    }

    /// A straight line from the origin.
    #[staticmethod]
    #[pyo3(signature = (speed = 0.05, heading = 0.0))]
    fn line(speed: f64, heading: f64) -> PushResult<Self> {
        Ok(Self { inner: Track::Line { speed, heading }.prepared()? })
    }

    /// A smooth path through `waypoints` (k x 2) at `speed`, with `ramp` seconds of
    /// acceleration from rest and deceleration to rest.
    #[staticmethod]
    #[pyo3(signature = (waypoints, speed = 0.05, ramp = 0.0))]
    fn path(waypoints: &Bound<'_, PyAny>, speed: f64, ramp: f64) -> PyResult<Self> {
        let (flat, k, _) = FloatArray::new(waypoints, "waypoints")?.rows("waypoints", 2)?;
        let pts = (0..k).map(|i| [flat[2 * i], flat[2 * i + 1]]).collect();
        let inner = PathTrack::new(pts, speed, ramp).map_err(|e| settings_err(e.to_string()))?;
        Ok(Self { inner: Track::Path(inner) })
    }

    /// Builds a track from its JSON description (as in scenario files).
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let t: Track = serde_json::from_str(text).map_err(|e| settings_err(e.to_string()))?;
        Ok(Self { inner: t.prepared().map_err(|e| settings_err(e.to_string()))? })
    }

    /// The JSON description.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner).map_err(|e| settings_err(e.to_string()))
    }

    /// Lap time of a closed track, `None` for an open one.
    #[getter]
    fn period(&self) -> Option<f64> {
        self.inner.period()
    }

    /// Duration of one traversal [s] (`inf` for a line).
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration()
    }

    /// Nominal pose `[x, y, θ]` at `t` (float or 1-D array).
    fn pose<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (ts, batched) = times(t)?;
        let data: Vec<f64> = ts.iter().flat_map(|&t| <[f64; 3]>::from(self.inner.point(t).pose)).collect();
        stack(py, data, ts.len(), 3, batched)
    }

    /// Nominal body twist `[v, 0, ω]` at `t`.
    fn twist<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (ts, batched) = times(t)?;
        let data: Vec<f64> = ts.iter().flat_map(|&t| <[f64; 3]>::from(self.inner.point(t).twist())).collect();
        stack(py, data, ts.len(), 3, batched)
    }

    /// `(x*(t), u*(t))` for `pusher` (a PointPusher, LinePusher, "point" or "line"; default
    /// the paper's point pusher). `t` may be a float or a 1-D array (rows are then stacked).
    #[pyo3(signature = (t, pusher = None))]
    fn nominal<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        pusher: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let model = crate::model::model_or_point(pusher)?;
        let (ts, batched) = times(t)?;
        let nu = model.nu();
        let (mut xs, mut us) = (Vec::with_capacity(4 * ts.len()), Vec::with_capacity(nu * ts.len()));
        for &t in &ts {
            let (x, u) = nominal(&model, &self.inner, t);
            xs.extend(x.iter());
            us.extend(&u[..nu]);
        }
        Ok((stack(py, xs, ts.len(), 4, batched)?, stack(py, us, ts.len(), nu, batched)?))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        Ok(format!("Track({})", to_py(py, &self.inner)?))
    }
}
