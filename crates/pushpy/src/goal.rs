//! `GoalPlanner`: conversions around `pushcore::goal` (model §15).

use crate::convert::{settings_from_json, to_json, FloatArray};
use crate::error::{input_err, plan_err, settings_err, PushErr};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pushcore::error::PlanError;
use pushcore::goal::{GoalPusher, Plan, PushGeometry, Settings};
use pushcore::outline::Outline;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn fixed<const N: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; N]> {
    let v = FloatArray::new(obj, what)?.vector(what, N)?;
    Ok(std::array::from_fn(|i| v[i]))
}

fn points(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f64; 2]>> {
    let (flat, rows, batched) = FloatArray::new(obj, what)?.rows(what, 2)?;
    if !batched {
        return Err(settings_err(format!("{what} must be an (N >= 3, 2) array, got one point")));
    }
    Ok((0..rows).map(|i| [flat[2 * i], flat[2 * i + 1]]).collect())
}

fn core(e: pushcore::SettingsError) -> PyErr {
    PushErr::from(e).into()
}

fn map_plan_err(e: PlanError) -> PyErr {
    match e {
        PlanError::Input(i) => input_err(i.to_string()),
        PlanError::NoPush => plan_err(e.to_string()),
    }
}

pub(crate) fn plan_dict<'py>(py: Python<'py>, p: &Plan) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("face", (p.face[0], p.face[1]))?;
    d.set_item("s", (p.s[0], p.s[1]))?;
    d.set_item("u", (p.u[0], p.u[1]))?;
    d.set_item("time", p.time)?;
    d.set_item("error", p.error)?;
    Ok(d)
}

/// The goal-pose planner of model §15 (`pushcore::goal::GoalPusher`).
#[pyclass(name = "GoalPlanner", module = "pushpy")]
pub struct PyGoalPlanner {
    inner: GoalPusher,
}

#[pymethods]
impl PyGoalPlanner {
    /// `GoalPlanner(vertices, centre, c, radius, goal, dt, *, mu=0.0, settings=None,
    /// workspace=None, finger_box=None, tolerance=None, pieces=None)`.
    #[new]
    #[pyo3(signature = (vertices, centre, c, radius, goal, dt, *, mu = 0.0, settings = None, workspace = None,
                        finger_box = None, tolerance = None, pieces = None))]
    fn new(
        vertices: Option<&Bound<'_, PyAny>>,
        centre: &Bound<'_, PyAny>,
        c: f64,
        radius: f64,
        goal: &Bound<'_, PyAny>,
        dt: f64,
        mu: f64,
        settings: Option<&Bound<'_, PyAny>>,
        workspace: Option<&Bound<'_, PyAny>>,
        finger_box: Option<&Bound<'_, PyAny>>,
        tolerance: Option<f64>,
        pieces: Option<Vec<Bound<'_, PyAny>>>,
    ) -> PyResult<Self> {
        let verts = match (vertices, pieces) {
            (Some(v), None) => points(v, "vertices")?,
            (None, Some(p)) => {
                // The union's boundary, in the pieces' own frame.
                let p = p.iter().map(|x| points(x, "pieces")).collect::<PyResult<Vec<_>>>()?;
                Outline::union(&p, None).map_err(core)?.given_vertices()
            }
            _ => return Err(settings_err("goal: give either vertices or pieces")),
        };
        let settings: Settings = match settings {
            Some(s) => settings_from_json(to_json(s)?)?,
            None => Settings::default(),
        };
        let geom = PushGeometry::new(&verts, fixed::<2>(centre, "centre")?, c, radius, mu, settings).map_err(core)?;
        let boxed = |b: Option<&Bound<'_, PyAny>>, what| -> PyResult<Option<[f64; 4]>> {
            b.filter(|b| !b.is_none()).map(|b| fixed::<4>(b, what)).transpose()
        };
        let goal = fixed::<3>(goal, "goal").map_err(|e| settings_err(format!("goal: the goal pose: {e}")))?;
        let inner = GoalPusher::new(
            geom,
            goal,
            dt,
            boxed(workspace, "workspace")?,
            boxed(finger_box, "finger_box")?,
            tolerance,
        )
        .map_err(core)?;
        Ok(Self { inner })
    }

    /// Plans from the slider's `pose` and the finger's position (world frame) and returns
    /// the finger's reference at the next sample: `(position, velocity, phase, plan, path)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        pose: &Bound<'py, PyAny>,
        finger: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
        &'static str,
        Option<Bound<'py, PyDict>>,
        Bound<'py, PyArray2<f64>>,
    )> {
        let (pose, finger) = (fixed::<3>(pose, "pose")?, fixed::<2>(finger, "finger")?);
        let inner = &mut self.inner;
        let r = py.detach(|| inner.step(pose, finger)).map_err(map_plan_err)?;
        let path: Vec<f64> = self.inner.path().flatten().collect();
        let rows = path.len() / 2;
        Ok((
            PyArray1::from_slice(py, &r.position),
            PyArray1::from_slice(py, &r.velocity),
            r.phase.as_str(),
            r.plan.as_ref().map(|p| plan_dict(py, p)).transpose()?,
            PyArray1::from_vec(py, path).reshape([rows, 2])?,
        ))
    }

    /// The best two pushes from `pose` with the finger at `finger` (a dict: `face`, `s`, `u`,
    /// `time`, `error`).
    fn plan<'py>(
        &mut self,
        py: Python<'py>,
        pose: &Bound<'py, PyAny>,
        finger: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (pose, finger) = (fixed::<3>(pose, "pose")?, fixed::<2>(finger, "finger")?);
        let inner = &mut self.inner;
        let p = py.detach(|| inner.plan(pose, finger)).map_err(map_plan_err)?;
        plan_dict(py, &p)
    }

    /// The RMS distance of the slider's points from their goal positions.
    fn error(&self, pose: &Bound<'_, PyAny>) -> PyResult<f64> {
        Ok(self.inner.error(fixed::<3>(pose, "pose")?))
    }

    /// The stop tolerance (RMS point distance).
    #[getter]
    fn tolerance(&self) -> f64 {
        self.inner.tolerance()
    }

    /// The slider's size `L` (the largest distance of a vertex from the centre).
    #[getter]
    fn size(&self) -> f64 {
        self.inner.geometry().size()
    }

    /// The sampled contacts, `(face, arc length)` each.
    #[getter]
    fn contacts(&self) -> Vec<(usize, f64)> {
        self.inner.geometry().contacts().collect()
    }

    /// The slider's body twist per unit normal travel at contact `(face, s)`.
    fn twist(&self, face: usize, s: f64) -> PyResult<(f64, f64, f64)> {
        let g = self.inner.geometry();
        if face >= g.n_faces() || !s.is_finite() {
            return Err(input_err(format!("goal: no face {face} (the outline has {})", g.n_faces())));
        }
        let t = g.twist(face, s);
        Ok((t.x, t.y, t.z))
    }
}
