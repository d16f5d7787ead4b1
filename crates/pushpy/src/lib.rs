//! Python bindings of `pushcore`. This crate only converts types, maps errors and releases
//! the GIL; every computation lives in `pushcore`. A citation "model §N" here (and in the
//! docstrings it gives Python) means section N of `docs/model.md`.

mod convert;
mod error;
mod estimator;
mod goal;
mod model;
mod mpc;
mod plant;
mod record;
mod sim;
mod task;
mod track;

use pyo3::prelude::*;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    error::register(m)?;
    m.add_class::<model::PySlider>()?;
    m.add_class::<model::PyPointPusher>()?;
    m.add_class::<model::PyLinePusher>()?;
    m.add_class::<track::PyTrack>()?;
    m.add_class::<plant::PyPlant>()?;
    m.add_class::<mpc::PyMpc>()?;
    m.add_class::<mpc::PyMpcResult>()?;
    m.add_class::<mpc::PyHybridMpc>()?;
    m.add_class::<mpc::PyLearnedMpc>()?;
    m.add_class::<mpc::PySearchResult>()?;
    m.add_class::<sim::PySim>()?;
    m.add_class::<sim::PyRobot>()?;
    m.add_class::<record::PyRobotOutput>()?;
    m.add_class::<record::PyPlantStep>()?;
    m.add_class::<estimator::PyEstimator>()?;
    m.add_class::<goal::PyGoalPlanner>()?;
    m.add_function(wrap_pyfunction!(sim::write_mcap, m)?)?;
    m.add_function(wrap_pyfunction!(sim::sensing_settings, m)?)?;
    m.add_function(wrap_pyfunction!(sim::estimator_for_camera, m)?)?;
    m.add_function(wrap_pyfunction!(plant::resolve_velocity, m)?)?;
    m.add_function(wrap_pyfunction!(task::goal_task, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
