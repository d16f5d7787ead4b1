//! `Robot`: conversions around `pushcore::robot` (model §12).

use super::*;

pub(super) fn limit_names(bits: u8) -> Vec<&'static str> {
    [(LIMIT_SPEED, "speed"), (LIMIT_ACCEL, "acceleration"), (LIMIT_TURN, "turn_rate")]
        .into_iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, n)| n)
        .collect()
}

pub(super) fn robot_output<'py>(
    py: Python<'py>,
    o: &RobotOutput,
    nu: usize,
    robot: &Robot,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("command", PyArray1::from_slice(py, o.command.as_slice()))?;
    d.set_item("raw_command", PyArray1::from_slice(py, o.raw_command.as_slice()))?;
    d.set_item("phase", o.phase.name())?;
    d.set_item("limited", limit_names(o.limited))?;
    d.set_item("state", PyArray1::from_slice(py, o.state.as_slice()))?;
    d.set_item("p", o.estimate.map(|e| e.p))?;
    d.set_item("gap", o.estimate.map(|e| e.gap))?;
    d.set_item("contact_made", o.contact_made)?;
    d.set_item("compute_time", o.compute_time)?;
    match &o.goal {
        Some(g) => d.set_item("goal", crate::task::goal_dict(py, g, robot)?)?,
        None => d.set_item("goal", py.None())?,
    }
    match &o.control {
        Some(c) => {
            d.set_item(
                "schedule",
                c.schedule.and_then(|s| s.labels()).map(|l| l.iter().map(|m| char::from(b'0' + m)).collect::<String>()),
            )?;
            d.set_item("objective", c.objective)?;
            d.set_item("certified", c.certified)?;
            d.set_item("search_gap", if c.gap.is_nan() { None } else { Some(c.gap) })?;
            d.set_item("u0", PyArray1::from_slice(py, &c.u0[..nu]))?;
            d.set_item(
                "fallback",
                match c.fallback {
                    pushcore::Fallback::None => "none",
                    pushcore::Fallback::FamilyOfModes(_) => "family_of_modes",
                    pushcore::Fallback::SafeStop => "safe_stop",
                },
            )?;
        }
        None => {
            d.set_item("schedule", py.None())?;
            d.set_item("objective", py.None())?;
            d.set_item("certified", py.None())?;
            d.set_item("search_gap", py.None())?;
            d.set_item("u0", py.None())?;
            d.set_item("fallback", py.None())?;
        }
    }
    Ok(d)
}

/// A controller a robot can run (model §12): any controller kind behind the robot layer.
///
/// `Robot(controller="learned", pusher=None, track=None, model_path=None, rate=250.0,
/// mpc_settings=None, robot_settings=None, allow_model_mismatch=False, search_budget=None)`
/// (`search_budget`: seconds per exact search, `miqp` only; `model_path` gives it the
/// classifier's hint). `step(t, slider_pose, pusher_pose)` takes what
/// a robot measures; `step_state(t, x)` a state. Neither raises for any measurement: off the
/// face, separated or far away it approaches, on NaN it holds then ramps down; the result
/// dict says which (`phase`) and which limits acted (`limited`).
///
/// `task` (default: `track`) may be a goal pose instead (model §15): a mapping such as
/// `{"goal": [x, y, θ], "tolerance": [e_pos, e_θ]}` or a `pushpy.GoalTask`. The robot then
/// runs the goal planner at its rate and follows its reference (`phase` `"transit"`, `"push"`
/// or `"done"`, and `goal` in the output); the controller is built as `"stick"` and not run.
#[pyclass(name = "Robot", module = "pushpy")]
pub struct PyRobot {
    inner: Robot,
    nu: usize,
    mismatch: Vec<String>,
}

#[pymethods]
impl PyRobot {
    #[new]
    #[pyo3(signature = (controller = "learned", pusher = None, track = None, model_path = None, rate = 250.0,
                        mpc_settings = None, robot_settings = None, allow_model_mismatch = false, search_budget = None,
                        estimator = None, task = None))]
    fn new(
        py: Python<'_>,
        controller: &str,
        pusher: Option<&Bound<'_, PyAny>>,
        track: Option<PyRef<'_, PyTrack>>,
        model_path: Option<std::path::PathBuf>,
        rate: f64,
        mpc_settings: Option<&Bound<'_, PyDict>>,
        robot_settings: Option<&Bound<'_, PyDict>>,
        allow_model_mismatch: bool,
        search_budget: Option<f64>,
        estimator: Option<&Bound<'_, PyAny>>,
        task: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let task = crate::task::task_arg(task)?;
        let asked = ControllerKind::parse(controller).map_err(|e| settings_err(e.to_string()))?;
        let kind = pushcore::robot::controller_for_task(task.as_ref(), asked);
        if !(rate.is_finite() && (1.0..=1e4).contains(&rate)) {
            return Err(settings_err(format!("invalid setting rate = {rate}: must be in [1, 1e4] Hz")));
        }
        let model = crate::model::model_or_point(pusher)?;
        let track = match (&task, track) {
            (Some(Task::Track(_)), Some(_)) => return Err(settings_err("give the track as track= or task=, not both")),
            (Some(Task::Track(t)), None) => t.clone(),
            (_, t) => t.map(|t| t.inner.clone()).unwrap_or_else(Track::paper),
        };
        let args = crate::mpc::ControllerArgs {
            kind,
            model,
            track,
            model_path,
            mpc: mpc_settings,
            estimator: crate::mpc::estimator_value(estimator)?,
            allow_model_mismatch,
            search_budget,
        };
        let crate::mpc::Built { ctrl, mismatch, .. } = crate::mpc::build_controller(py, args)?;
        let rs: RobotSettings = crate::convert::settings_from_kwargs(robot_settings)?;
        let rs = RobotSettings { period: 1.0 / rate, ..rs };
        let inner = match &task {
            Some(task) => Robot::with_task(ctrl, rs, task),
            None => Robot::new(ctrl, rs),
        }
        .map_err(PushErr)?;
        Ok(Self { inner, nu: model.nu(), mismatch })
    }

    /// The model mismatches accepted by `allow_model_mismatch=True` (see
    /// `LearnedMpc.model_mismatch`).
    #[getter]
    fn model_mismatch(&self) -> Vec<String> {
        self.mismatch.clone()
    }

    /// One step from measured poses `(x, y, θ)` of the slider and the pusher, sampled at
    /// `t_sample <= t` (default `t`: the poses are of now). With the state estimator the
    /// controller predicts a late frame forward to `t` (`Robot::step_at`).
    #[pyo3(signature = (t, slider_pose, pusher_pose, t_sample = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        slider_pose: &Bound<'py, PyAny>,
        pusher_pose: &Bound<'py, PyAny>,
        t_sample: Option<f64>,
    ) -> PyResult<crate::record::PyRobotOutput> {
        let s = raw3(slider_pose, "slider_pose")?;
        let p = raw3(pusher_pose, "pusher_pose")?;
        let ts = crate::mpc::sample_time(t, t_sample)?;
        let r = &mut self.inner;
        let o = py.detach(|| r.step_at(t, ts, &s, &p));
        robot_output(py, &o, self.nu, &self.inner).map(crate::record::PyRobotOutput::new)
    }

    /// One step from a state `x = [x, y, θ, p]` (the pusher touching the face at `p`).
    fn step_state<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<crate::record::PyRobotOutput> {
        let v = FloatArray::new(x, "x")?;
        let view = v.view();
        if view.shape() != [4] {
            return Err(input_err(format!("x must have shape (4,), got {:?}", view.shape())));
        }
        let x = pushcore::State::new(view[[0]], view[[1]], view[[2]], view[[3]]);
        let r = &mut self.inner;
        let o = py.detach(|| r.step_state(t, &x));
        robot_output(py, &o, self.nu, &self.inner).map(crate::record::PyRobotOutput::new)
    }

    /// Forgets the contact state and the last command.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Whether the last step was in contact.
    #[getter]
    fn in_contact(&self) -> bool {
        self.inner.in_contact()
    }

    /// The task: `{"track": {...}}` or `{"goal": {...}}` (every field).
    #[getter]
    fn task<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::to_py(py, &self.inner.task())
    }

    /// The robot settings as a dict.
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::convert::to_py(py, self.inner.settings())
    }
}

/// Three numbers, NaN allowed (the robot layer handles non-finite measurements); a wrong
/// shape is still an error.
pub(super) fn raw3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vector3<f64>> {
    let a = FloatArray::new(obj, what)?;
    let v = a.view();
    if v.shape() != [3] {
        return Err(input_err(format!("{what} must have shape (3,), got {:?}", v.shape())));
    }
    Ok(Vector3::new(v[[0]], v[[1]], v[[2]]))
}
