//! `task=` of `Robot` and `Sim`: conversions around `pushcore::task` (a track, or a goal pose
//! with its tolerances, model §15), and the goal part of a robot step's output.

use crate::convert::{settings_from_json, to_json};
use crate::error::PushErr;
use crate::track::PyTrack;
use numpy::PyArray1;
use pushcore::robot::{GoalOutput, Robot};
use pushcore::task::{GoalTask, Task};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The `task` argument: `None` (the track), a `Track`, or a goal (a mapping such as
/// `{"goal": [x, y, θ], "tolerance": [e_pos, e_θ]}`, or a `pushpy.GoalTask`), checked.
pub(crate) fn task_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Task>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else { return Ok(None) };
    if let Ok(t) = obj.cast::<PyTrack>() {
        return Ok(Some(Task::Track(t.borrow().inner.clone())));
    }
    let goal: GoalTask = settings_from_json(to_json(obj)?)?;
    goal.validate().map_err(PushErr::from)?;
    Ok(Some(Task::Goal(goal)))
}

/// The complete goal task of a goal document, every field filled with its default (the
/// parser of `pushpy.GoalTask`).
#[pyfunction]
pub fn goal_task<'py>(py: Python<'py>, doc: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let Some(Task::Goal(g)) = task_arg(Some(doc))? else {
        return Err(crate::error::settings_err("a goal task is a mapping with a \"goal\" pose"));
    };
    crate::convert::to_py(py, &g)
}

/// A goal step as a dict: the planner's phase, whether the goal is reached, the pose error,
/// the reference followed, its plan and the transit path.
pub(crate) fn goal_dict<'py>(py: Python<'py>, g: &GoalOutput, robot: &Robot) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("phase", g.phase.as_str())?;
    d.set_item("reached", g.reached)?;
    d.set_item("planned", g.planned)?;
    d.set_item("error", (g.error[0], g.error[1]))?;
    d.set_item("position", PyArray1::from_slice(py, &g.reference.position))?;
    d.set_item("velocity", PyArray1::from_slice(py, &g.reference.velocity))?;
    match &g.reference.plan {
        Some(p) => d.set_item("plan", crate::goal::plan_dict(py, p)?)?,
        None => d.set_item("plan", py.None())?,
    }
    d.set_item("path", robot.goal_path().map(|p| (p[0], p[1])).collect::<Vec<_>>())?;
    Ok(d)
}
