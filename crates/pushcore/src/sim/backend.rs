//! The plant a closed loop runs: the [`PlantBackend`] an engine plugs into, the built-in
//! [`Plant`] behind it, and the start poses of a run.

use super::*;

/// What a closed loop needs from a plant: the built-in [`Plant`], or an external engine.
///
/// Poses are `(x, y, θ)` in the world; the pusher pose is its reference point (the point
/// pusher's tip centre, the line pusher's bar centre) and the bar's angle.
pub trait PlantBackend: Send + Sync + std::fmt::Debug {
    /// What the robot measures now: `(slider pose, pusher pose)`, with the plant's noise.
    ///
    /// # Errors
    /// The engine failed.
    fn measure(&mut self) -> Result<(Vector3<f64>, Vector3<f64>), Error>;
    /// Holds the world pusher velocity `cmd = [v_x, v_y, ω]` for `duration` (after the plant's
    /// latency); returns the contact code after it (-1 separated, 0 stick, 1 slide left,
    /// 2 slide right).
    ///
    /// # Errors
    /// The engine failed or rejected the command.
    fn step(&mut self, cmd: &Vector3<f64>, duration: f64) -> Result<i8, Error>;
    /// An impulsive push: the slider's pose jumps by `(dx, dy, dθ)` (world).
    ///
    /// # Errors
    /// The engine failed.
    fn push(&mut self, dx: f64, dy: f64, dtheta: f64) -> Result<(), Error>;
    /// The true slider pose.
    fn slider_pose(&self) -> Vector3<f64>;
    /// The true pusher pose.
    fn pusher_pose(&self) -> Vector3<f64>;
    /// The true gap between pusher and face [m] (negative: penetrating).
    fn gap(&self) -> f64;
    /// A short name (`"builtin"`, `"mujoco"`).
    fn name(&self) -> &'static str;
    /// The engine's time step [s] if it only advances by whole steps (MuJoCo), `0` if it
    /// takes any duration. The runner puts the instants it splits a period at (camera
    /// frames) on this grid.
    fn timestep(&self) -> f64 {
        0.0
    }
}

impl PlantBackend for Plant {
    fn measure(&mut self) -> Result<(Vector3<f64>, Vector3<f64>), Error> {
        Ok((self.measure_pose(), Plant::pusher_pose(self)))
    }

    fn step(&mut self, cmd: &Vector3<f64>, duration: f64) -> Result<i8, Error> {
        let info = Plant::step(self, cmd, duration)?;
        Ok(match info.contact.mode() {
            None => -1,
            Some(m) => m as i8,
        })
    }

    fn push(&mut self, dx: f64, dy: f64, dtheta: f64) -> Result<(), Error> {
        Ok(Plant::push(self, dx, dy, dtheta)?)
    }

    fn slider_pose(&self) -> Vector3<f64> {
        Plant::slider_pose(self)
    }

    fn pusher_pose(&self) -> Vector3<f64> {
        Plant::pusher_pose(self)
    }

    fn gap(&self) -> f64 {
        Plant::gap(self)
    }

    fn name(&self) -> &'static str {
        "builtin"
    }
}

/// The start poses of a run: the slider at `x*(0) + start_offset`, the pusher on the face
/// at `p` and `pusher_start_gap` behind it (bar flush).
pub fn start_poses(model: &Model, track: &Track, settings: &SimSettings) -> (Vector3<f64>, Vector3<f64>) {
    let (xs, _) = nominal(model, track, 0.0);
    let o = settings.start_offset;
    let x0 = State::new(xs[0] + o[0], xs[1] + o[1], xs[2] + o[2], xs[3] + o[3]);
    // The boundary point at s, moved out along -n by the gap.
    let fr = model.slider().frame(x0[3]);
    let gap = settings.pusher_start_gap;
    let b = [fr.r[0] - fr.n[0] * gap, fr.r[1] - fr.n[1] * gap];
    let (s, c) = x0[2].sin_cos();
    let slider = Vector3::new(x0[0], x0[1], x0[2]);
    let heading = if model.slider().shape() == Shape::Polygon { x0[2] + model.slider().face_angle() } else { x0[2] };
    let pusher = Vector3::new(x0[0] + c * b[0] - s * b[1], x0[1] + s * b[0] + c * b[1], heading);
    (slider, pusher)
}

/// The start poses of a goal run: the slider at `start.slider`, the finger's centre at
/// `start.pusher` or touching the middle of face `start.face` from outside (a tip of radius
/// `tip_radius`).
///
/// # Errors
/// Non-finite poses, a face the outline does not have, a finger inside the slider.
pub fn goal_start_poses(
    model: &Model,
    tip_radius: f64,
    start: &GoalStart,
) -> Result<(Vector3<f64>, Vector3<f64>), Error> {
    let s = start.slider;
    if s.iter().chain(start.pusher.iter().flatten()).any(|v| !v.is_finite()) {
        return Err(InputError::NonFinite("goal start").into());
    }
    let (sn, cs) = s[2].sin_cos();
    let world = |q: [f64; 2]| [s[0] + cs * q[0] - sn * q[1], s[1] + sn * q[0] + cs * q[1]];
    let finger = match start.pusher {
        Some(f) => f,
        None => {
            let v = model.slider().outline(0);
            if start.face >= v.len() {
                return Err(SettingsError::Invalid {
                    name: "sim.goal_start.face",
                    value: start.face as f64,
                    reason: "names no face of the outline (faces are numbered from 0)",
                }
                .into());
            }
            let (a, b) = (v[start.face], v[(start.face + 1) % v.len()]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = dx.hypot(dy);
            // Counter-clockwise: the outward normal is the edge turned clockwise.
            let n = [dy / l, -dx / l];
            world([0.5 * (a[0] + b[0]) + n[0] * tip_radius, 0.5 * (a[1] + b[1]) + n[1] * tip_radius])
        }
    };
    let (dx, dy) = (finger[0] - s[0], finger[1] - s[1]);
    let q = [cs * dx + sn * dy, -sn * dx + cs * dy];
    if model.slider().locate_inflated(q, tip_radius).gap < -1e-9 {
        return Err(InputError::Invalid("the finger starts inside the slider").into());
    }
    Ok((Vector3::new(s[0], s[1], s[2]), Vector3::new(finger[0], finger[1], s[2])))
}
