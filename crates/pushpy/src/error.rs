//! The Python exception hierarchy and the mapping of `pushcore` errors onto it.
//!
//! `PushError` is the root. `SettingsError` and `InputError` also subclass `ValueError`
//! (as pydantic-core's `ValidationError` does), so generic code catching `ValueError` keeps
//! working. Every `pushcore` error reaches Python through [`PushErr`], in this one place.

use pyo3::exceptions::{PyException, PyUserWarning, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

pyo3::create_exception!(pushpy, PushError, PyException, "Root of every error raised by pushpy.");
pyo3::create_exception!(pushpy, WeightsError, PushError, "A model weights file is invalid or does not match.");
pyo3::create_exception!(pushpy, SolverError, PushError, "The QP solver could not be set up or failed.");
pyo3::create_exception!(
    pushpy,
    ModelMismatchError,
    WeightsError,
    "A learned model was labelled with other settings, slider or pusher than the controller's (or records none)."
);
pyo3::create_exception!(
    pushpy,
    ModelMismatchWarning,
    PyUserWarning,
    "A learned model that does not match its controller is used because the mismatch was explicitly allowed."
);

static SETTINGS_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INPUT_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static PLAN_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

fn value_error_subclass(py: Python<'_>, name: &str, doc: &str) -> PyResult<Py<PyType>> {
    let bases = PyTuple::new(py, [py.get_type::<PushError>().into_any(), py.get_type::<PyValueError>().into_any()])?;
    let dict = PyDict::new(py);
    dict.set_item("__doc__", doc)?;
    dict.set_item("__module__", "pushpy")?;
    let ty = py.get_type::<PyType>().call1((name, bases, dict))?;
    Ok(ty.cast_into::<PyType>()?.unbind())
}

/// Creates the exception classes and adds them to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("PushError", py.get_type::<PushError>())?;
    m.add("WeightsError", py.get_type::<WeightsError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add("ModelMismatchError", py.get_type::<ModelMismatchError>())?;
    m.add("ModelMismatchWarning", py.get_type::<ModelMismatchWarning>())?;
    let s = SETTINGS_ERROR.get_or_try_init(py, || {
        value_error_subclass(py, "SettingsError", "A setting is unknown, out of range or not changeable.")
    })?;
    m.add("SettingsError", s.bind(py))?;
    let i = INPUT_ERROR.get_or_try_init(py, || {
        value_error_subclass(
            py,
            "InputError",
            "A state, input or array argument is invalid (NaN, wrong shape, off the face).",
        )
    })?;
    m.add("InputError", i.bind(py))?;
    let p = PLAN_ERROR.get_or_try_init(py, || -> PyResult<Py<PyType>> {
        let bases = PyTuple::new(py, [s.bind(py).clone().into_any()])?;
        let dict = PyDict::new(py);
        dict.set_item("__doc__", "No plan exists from this pose (every push takes the slider out of the workspace).")?;
        dict.set_item("__module__", "pushpy")?;
        Ok(py.get_type::<PyType>().call1(("PlanError", bases, dict))?.cast_into::<PyType>()?.unbind())
    })?;
    m.add("PlanError", p.bind(py))?;
    Ok(())
}

fn raise(cell: &PyOnceLock<Py<PyType>>, msg: String) -> PyErr {
    Python::attach(|py| match cell.get(py) {
        Some(ty) => PyErr::from_type(ty.bind(py).clone(), msg),
        None => PyValueError::new_err(msg),
    })
}

/// A `SettingsError` with `msg`.
pub fn settings_err(msg: impl Into<String>) -> PyErr {
    raise(&SETTINGS_ERROR, msg.into())
}

/// An `InputError` with `msg`.
pub fn input_err(msg: impl Into<String>) -> PyErr {
    raise(&INPUT_ERROR, msg.into())
}

/// A `PlanError` (a `SettingsError`) with `msg`.
pub fn plan_err(msg: impl Into<String>) -> PyErr {
    raise(&PLAN_ERROR, msg.into())
}

/// A `ModelMismatchError` with `msg`.
pub fn mismatch_err(msg: impl Into<String>) -> PyErr {
    ModelMismatchError::new_err(msg.into())
}

/// The bridge from `pushcore::Error` to `PyErr` (a local type, so `?` converts).
pub struct PushErr(pub pushcore::Error);

impl From<pushcore::Error> for PushErr {
    fn from(e: pushcore::Error) -> Self {
        PushErr(e)
    }
}

impl From<pushcore::SettingsError> for PushErr {
    fn from(e: pushcore::SettingsError) -> Self {
        PushErr(e.into())
    }
}

impl From<pushcore::InputError> for PushErr {
    fn from(e: pushcore::InputError) -> Self {
        PushErr(e.into())
    }
}

impl From<PushErr> for PyErr {
    fn from(e: PushErr) -> PyErr {
        use pushcore::Error as E;
        let msg = e.0.to_string();
        match e.0 {
            E::Settings(_) => settings_err(msg),
            E::Input(_) => input_err(msg),
            E::Solver(_) => SolverError::new_err(msg),
            E::Io(_) => PushError::new_err(msg),
            E::ModelMismatch(_) => ModelMismatchError::new_err(msg),
            #[allow(unreachable_patterns)]
            _ => WeightsError::new_err(msg),
        }
    }
}

/// Result type of binding functions that fail with a `pushcore` error.
pub type PushResult<T> = Result<T, PushErr>;
