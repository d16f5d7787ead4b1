//! Typed results with a read-only mapping view: `out.command` and `out["command"]` alike
//! (the dicts earlier versions returned keep working), `keys()`, `items()`, `as_dict()`.

/// Declares a frozen result class over a dict built by the conversion code: one getter per
/// field, and the mapping protocol over the same keys.
macro_rules! dict_record {
    ($(#[$doc:meta])* $rust:ident, $py:literal, [$($field:ident),* $(,)?]) => {
        $(#[$doc])*
        #[pyo3::pyclass(name = $py, module = "pushpy", frozen, mapping)]
        pub struct $rust {
            d: pyo3::Py<pyo3::types::PyDict>,
        }

        impl $rust {
            /// The result over `d` (which must hold every field).
            pub fn new(d: pyo3::Bound<'_, pyo3::types::PyDict>) -> Self {
                Self { d: d.unbind() }
            }
        }

        #[pyo3::pymethods]
        impl $rust {
            $(
                #[getter]
                fn $field<'py>(&self, py: pyo3::Python<'py>) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::PyAny>> {
                    self.__getitem__(py, stringify!($field))
                }
            )*

            fn __getitem__<'py>(&self, py: pyo3::Python<'py>, key: &str) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::PyAny>> {
                use pyo3::types::PyDictMethods;
                self.d.bind(py).get_item(key)?.ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(key.to_string()))
            }

            fn __len__(&self, py: pyo3::Python<'_>) -> usize {
                use pyo3::types::PyDictMethods;
                self.d.bind(py).len()
            }

            fn __contains__(&self, py: pyo3::Python<'_>, key: &str) -> pyo3::PyResult<bool> {
                use pyo3::types::PyDictMethods;
                self.d.bind(py).contains(key)
            }

            fn __iter__<'py>(&self, py: pyo3::Python<'py>) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::types::PyIterator>> {
                use pyo3::types::{PyAnyMethods, PyDictMethods};
                self.d.bind(py).keys().as_any().try_iter()
            }

            /// The field names.
            fn keys<'py>(&self, py: pyo3::Python<'py>) -> pyo3::Bound<'py, pyo3::types::PyList> {
                use pyo3::types::PyDictMethods;
                self.d.bind(py).keys()
            }

            /// `(name, value)` pairs.
            fn items<'py>(&self, py: pyo3::Python<'py>) -> pyo3::Bound<'py, pyo3::types::PyList> {
                use pyo3::types::PyDictMethods;
                self.d.bind(py).items()
            }

            /// The values, in the order of `keys()`.
            fn values<'py>(&self, py: pyo3::Python<'py>) -> pyo3::Bound<'py, pyo3::types::PyList> {
                use pyo3::types::PyDictMethods;
                self.d.bind(py).values()
            }

            /// The value of `key`, or `default`.
            #[pyo3(signature = (key, default = None))]
            fn get<'py>(
                &self,
                py: pyo3::Python<'py>,
                key: &str,
                default: Option<pyo3::Bound<'py, pyo3::PyAny>>,
            ) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::PyAny>> {
                use pyo3::types::PyDictMethods;
                Ok(match self.d.bind(py).get_item(key)? {
                    Some(v) => v,
                    None => default.unwrap_or_else(|| py.None().into_bound(py)),
                })
            }

            /// A new dict of every field.
            fn as_dict<'py>(&self, py: pyo3::Python<'py>) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::types::PyDict>> {
                use pyo3::types::PyDictMethods;
                self.d.bind(py).copy()
            }

            fn __repr__(&self, py: pyo3::Python<'_>) -> pyo3::PyResult<String> {
                use pyo3::types::PyAnyMethods;
                Ok(format!("{}({})", $py, self.d.bind(py).repr()?))
            }
        }
    };
}

dict_record!(
    /// What one robot step produced (`Robot.step`, `Robot.step_state`).
    PyRobotOutput, "RobotOutput",
    [command, raw_command, phase, limited, state, p, gap, contact_made, compute_time, schedule, objective,
     certified, search_gap, u0, fallback, goal]
);

dict_record!(
    /// What one plant step did (`Plant.step`): the contact at its end and the integration's
    /// counters.
    PyPlantStep, "PlantStep",
    [contacts, in_contact, mode, mode_code, gap, twist, substeps, lcp_failures, lcp_retries, max_pivots,
     dropped_commands]
);
