//! A plant written in Python behind `pushcore::sim::PlantBackend`.

use super::*;

/// A plant written in Python (e.g. `pushpy.mujoco_plant.MujocoPlant`) behind
/// [`PlantBackend`]. The object provides `measure() -> (slider_pose, pusher_pose)`,
/// `step(command, duration) -> contact code`, `push(dx, dy, dtheta)`,
/// `truth() -> (slider_pose, pusher_pose, gap)` and a `name` attribute. The truth is read
/// once after every step and push, so the trait's getters need no Python call.
#[derive(Debug)]
pub(super) struct PyPlantBackend {
    obj: Py<PyAny>,
    slider: Vector3<f64>,
    pusher: Vector3<f64>,
    gap: f64,
    name: &'static str,
    timestep: f64,
}

pub(super) fn plant_failure(e: PyErr) -> pushcore::Error {
    pushcore::Error::Io(format!("external plant failed: {e}"))
}

pub(super) fn pose3(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vector3<f64>> {
    let v: Vec<f64> = obj.extract().map_err(|_| input_err(format!("{what} must be 3 numbers")))?;
    if v.len() != 3 {
        return Err(input_err(format!("{what} must have 3 entries, got {}", v.len())));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

impl PyPlantBackend {
    pub(super) fn new(obj: Bound<'_, PyAny>) -> PyResult<Self> {
        for m in ["measure", "step", "push", "truth"] {
            if !obj.hasattr(m)? {
                return Err(settings_err(format!("the plant object has no method {m}()")));
            }
        }
        let name = match obj.getattr("name").and_then(|n| n.extract::<String>()) {
            Ok(n) if n == "mujoco" => "mujoco",
            _ => "external",
        };
        // An engine that advances by whole steps says so (`timestep`, s); others take any
        // duration.
        let timestep = match obj.getattr("timestep").and_then(|t| t.extract::<f64>()) {
            Ok(dt) if dt.is_finite() && dt > 0.0 => dt,
            _ => 0.0,
        };
        let mut b =
            Self { obj: obj.unbind(), slider: Vector3::zeros(), pusher: Vector3::zeros(), gap: 0.0, name, timestep };
        Python::attach(|py| b.refresh(py))?;
        Ok(b)
    }

    fn refresh(&mut self, py: Python<'_>) -> PyResult<()> {
        let t = self.obj.bind(py).call_method0("truth")?;
        let (s, p, g): (Bound<'_, PyAny>, Bound<'_, PyAny>, f64) = t.extract()?;
        self.slider = pose3(&s, "truth()[0]")?;
        self.pusher = pose3(&p, "truth()[1]")?;
        self.gap = g;
        Ok(())
    }
}

impl PlantBackend for PyPlantBackend {
    fn measure(&mut self) -> Result<(Vector3<f64>, Vector3<f64>), pushcore::Error> {
        Python::attach(|py| -> PyResult<_> {
            let m = self.obj.bind(py).call_method0("measure")?;
            let (s, p): (Bound<'_, PyAny>, Bound<'_, PyAny>) = m.extract()?;
            // Non-finite measurements are allowed through: the robot layer handles them.
            Ok((pose3(&s, "measure()[0]")?, pose3(&p, "measure()[1]")?))
        })
        .map_err(plant_failure)
    }

    fn step(&mut self, cmd: &Vector3<f64>, duration: f64) -> Result<i8, pushcore::Error> {
        Python::attach(|py| -> PyResult<i8> {
            let c = self.obj.bind(py).call_method1("step", ((cmd[0], cmd[1], cmd[2]), duration))?;
            let code: i8 = c.extract()?;
            self.refresh(py)?;
            Ok(code)
        })
        .map_err(plant_failure)
    }

    fn push(&mut self, dx: f64, dy: f64, dtheta: f64) -> Result<(), pushcore::Error> {
        Python::attach(|py| -> PyResult<()> {
            self.obj.bind(py).call_method1("push", (dx, dy, dtheta))?;
            self.refresh(py)
        })
        .map_err(plant_failure)
    }

    fn slider_pose(&self) -> Vector3<f64> {
        self.slider
    }

    fn pusher_pose(&self) -> Vector3<f64> {
        self.pusher
    }

    fn gap(&self) -> f64 {
        self.gap
    }

    fn name(&self) -> &'static str {
        self.name
    }

    fn timestep(&self) -> f64 {
        self.timestep
    }
}
