//! The sensing model's settings and the estimator's for a camera, from Python arguments.

use super::*;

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
pub(super) fn sensing_arg(obj: Option<&Bound<'_, PyAny>>, rate: f64) -> PyResult<SensingSettings> {
    let Some(obj) = obj else { return Ok(SensingSettings::ideal()) };
    if let Ok(name) = obj.extract::<String>() {
        return SensingSettings::named(&name).map_err(|e| settings_err(e.to_string()));
    }
    let dict = obj.cast::<PyDict>().map_err(|_| settings_err("sensing must be a case name or a dict of settings"))?;
    let value = crate::convert::to_json(dict.as_any())?;
    SensingSettings::from_json(&value.to_string(), rate).map_err(|e| settings_err(e.to_string()))
}
