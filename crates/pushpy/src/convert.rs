//! Conversions between Python objects and `pushcore` types: keyword settings through serde
//! (so unknown keys are errors), and numpy arrays of checked shape. A settings value may be
//! a dict, any other mapping, or an object with a `to_dict()` method (the typed settings of
//! `pushpy.settings` are read-only dicts of the keys they set), so every one of them takes
//! the same path through serde.

use crate::error::{input_err, settings_err};
use numpy::ndarray::{ArrayViewD, IxDyn};
use numpy::{AllowTypeChange, PyArrayLikeDyn};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyMapping, PyMappingMethods, PyString, PyTuple};
use serde::de::DeserializeOwned;
use serde_json::Value;

/// Converts a Python value made of dicts (or other mappings, or objects with `to_dict()`),
/// lists, numbers, strings and bools to JSON.
pub fn to_json(obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    if obj.is_none() {
        Ok(Value::Null)
    } else if obj.is_instance_of::<PyBool>() {
        Ok(Value::Bool(obj.extract()?))
    } else if obj.is_instance_of::<PyInt>() {
        Ok(Value::from(obj.extract::<i64>()?))
    } else if obj.is_instance_of::<PyFloat>() {
        let v: f64 = obj.extract()?;
        // JSON has no NaN: keep it as a string so validation reports the field instead.
        Ok(serde_json::Number::from_f64(v).map(Value::Number).unwrap_or(Value::String(v.to_string())))
    } else if obj.is_instance_of::<PyString>() {
        Ok(Value::String(obj.extract()?))
    } else if let Ok(d) = obj.cast::<PyDict>() {
        let mut map = serde_json::Map::new();
        for (k, v) in d.iter() {
            map.insert(k.extract::<String>()?, to_json(&v)?);
        }
        Ok(Value::Object(map))
    } else if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        obj.try_iter()?.map(|x| to_json(&x?)).collect::<PyResult<Vec<_>>>().map(Value::Array)
    } else if let Ok(m) = obj.cast::<PyMapping>() {
        let mut map = serde_json::Map::new();
        for item in m.items()?.iter() {
            let (k, v): (Bound<'_, PyAny>, Bound<'_, PyAny>) = item.extract()?;
            let k =
                k.extract::<String>().map_err(|_| settings_err(format!("settings keys must be strings, got {k}")))?;
            map.insert(k, to_json(&v)?);
        }
        Ok(Value::Object(map))
    } else if obj.hasattr("tolist")? {
        to_json(&obj.call_method0("tolist")?)
    } else if obj.hasattr("to_dict")? {
        // After `tolist`, so arrays (and anything else with both) convert as before.
        to_json(&obj.call_method0("to_dict")?)
    } else if let Ok(v) = obj.extract::<f64>() {
        Ok(serde_json::Number::from_f64(v).map(Value::Number).unwrap_or(Value::String(v.to_string())))
    } else {
        Err(settings_err(format!("unsupported settings value {obj}")))
    }
}

/// Deserialises a settings struct from keyword arguments (`#[serde(deny_unknown_fields)]`
/// makes a misspelt key an error).
pub fn settings_from_kwargs<T: DeserializeOwned>(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<T> {
    let value = match kwargs {
        Some(d) => to_json(d.as_any())?,
        None => Value::Object(Default::default()),
    };
    settings_from_json(value)
}

/// Deserialises a settings struct from JSON, naming the key of any non-finite number.
pub fn settings_from_json<T: DeserializeOwned>(value: Value) -> PyResult<T> {
    check_finite_json(&value, "")?;
    serde_json::from_value(value).map_err(|e| settings_err(e.to_string()))
}

fn check_finite_json(v: &Value, path: &str) -> PyResult<()> {
    match v {
        Value::String(s) if matches!(s.as_str(), "NaN" | "inf" | "-inf") => {
            Err(settings_err(format!("invalid setting {path} = {s}: must be finite")))
        }
        Value::Object(m) => m.iter().try_for_each(|(k, x)| {
            let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
            check_finite_json(x, &p)
        }),
        Value::Array(a) => a.iter().enumerate().try_for_each(|(i, x)| check_finite_json(x, &format!("{path}[{i}]"))),
        _ => Ok(()),
    }
}

/// Converts a serialisable value to a Python object via JSON.
pub fn to_py<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let s = serde_json::to_string(v).map_err(|e| settings_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (s,))
}

/// A float array argument with its shape checked against `shapes` (dims; `None` = any).
pub struct FloatArray<'py> {
    arr: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
}

impl<'py> FloatArray<'py> {
    /// Extracts `obj` as a float array.
    pub fn new(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Self> {
        let arr = obj
            .extract::<PyArrayLikeDyn<'py, f64, AllowTypeChange>>()
            .map_err(|_| input_err(format!("{what} must be an array of numbers")))?;
        Ok(Self { arr })
    }

    /// The array view.
    pub fn view(&self) -> ArrayViewD<'_, f64> {
        self.arr.as_array()
    }

    /// Requires shape `(n,)` and finite values; returns the values.
    pub fn vector(&self, what: &str, n: usize) -> PyResult<Vec<f64>> {
        let v = self.view();
        if v.shape() != [n] {
            return Err(input_err(format!("{what} must have shape ({n},), got {:?}", v.shape())));
        }
        finite(what, v.iter().copied().collect())
    }

    /// Accepts `(n,)` or `(k, n)`; returns rows and whether the input was batched.
    pub fn rows(&self, what: &str, n: usize) -> PyResult<(Vec<f64>, usize, bool)> {
        let v = self.view();
        match v.shape() {
            [m] if *m == n => Ok((finite(what, v.iter().copied().collect())?, 1, false)),
            [k, m] if *m == n => {
                let flat: Vec<f64> =
                    v.to_shape(IxDyn(&[k * n])).map(|a| a.iter().copied().collect()).unwrap_or_default();
                Ok((finite(what, flat)?, *k, true))
            }
            s => Err(input_err(format!("{what} must have shape ({n},) or (k, {n}), got {s:?}"))),
        }
    }
}

fn finite(what: &str, v: Vec<f64>) -> PyResult<Vec<f64>> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(input_err(format!("{what} contains NaN or infinite values")))
    }
}

/// A time argument: a float or a 1-D array of floats; returns the times and whether batched.
pub fn times(obj: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, bool)> {
    if let Ok(t) = obj.extract::<f64>() {
        return Ok((finite("t", vec![t])?, false));
    }
    let a = FloatArray::new(obj, "t")?;
    let v = a.view();
    if v.ndim() != 1 {
        return Err(input_err(format!("t must be a float or a 1-D array, got shape {:?}", v.shape())));
    }
    Ok((finite("t", v.iter().copied().collect())?, true))
}
