//! What happens to the plant besides the command: impulsive pushes, measurement noise and
//! the latency queue of commands in flight (model §8's disturbances).

use super::*;

/// A command and the time it takes effect.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Timed {
    pub(super) at: f64,
    pub(super) cmd: Vector3<f64>,
}

/// Ring buffer of commands in flight, allocated once.
#[derive(Debug, Clone)]
pub(super) struct CommandQueue {
    pub(super) buf: Vec<Timed>,
    pub(super) head: usize,
    pub(super) len: usize,
}

impl CommandQueue {
    pub(super) fn new() -> Self {
        Self { buf: vec![Timed::default(); COMMAND_BUFFER], head: 0, len: 0 }
    }

    pub(super) fn get(&self, i: usize) -> &Timed {
        &self.buf[(self.head + i) % COMMAND_BUFFER]
    }

    /// Appends a command; returns whether one had to be dropped to make room.
    pub(super) fn push(&mut self, at: f64, cmd: Vector3<f64>) -> bool {
        let mut dropped = false;
        if self.len == COMMAND_BUFFER {
            // Drop the oldest command that has not taken effect: the front (in effect) moves
            // into its slot.
            let front = *self.get(0);
            self.head = (self.head + 1) % COMMAND_BUFFER;
            self.buf[self.head] = front;
            self.len -= 1;
            dropped = true;
        }
        let tail = (self.head + self.len) % COMMAND_BUFFER;
        self.buf[tail] = Timed { at, cmd };
        self.len += 1;
        dropped
    }

    /// Forgets the commands superseded at time `t`; returns the command in effect at `t`
    /// (zero before the first one arrives) and the time of the next change.
    pub(super) fn at(&mut self, t: f64) -> (Vector3<f64>, f64) {
        while self.len >= 2 && self.get(1).at <= t + TIME_EPS {
            self.head = (self.head + 1) % COMMAND_BUFFER;
            self.len -= 1;
        }
        if self.len == 0 {
            return (Vector3::zeros(), f64::INFINITY);
        }
        let front = *self.get(0);
        if front.at > t + TIME_EPS {
            (Vector3::zeros(), front.at)
        } else if self.len >= 2 {
            (front.cmd, self.get(1).at)
        } else {
            (front.cmd, f64::INFINITY)
        }
    }
}

impl Plant {
    /// A measured state: the slider pose with Gaussian noise of
    /// [`PlantSettings::pose_noise_std`], and `p` computed from the (exactly known) pusher
    /// position in the noisy slider frame, as a robot with a pose tracker would.
    pub fn measure(&mut self) -> State {
        let pose = self.measure_pose();
        self.state_from(&pose)
    }

    /// A measured slider pose `(x, y, θ)`: the true one with Gaussian noise of
    /// [`PlantSettings::pose_noise_std`] (`θ` wrapped).
    pub fn measure_pose(&mut self) -> Vector3<f64> {
        let mut pose = self.slider;
        for (i, &sd) in self.settings.pose_noise_std.iter().enumerate() {
            if sd > 0.0 {
                pose[i] += sd * self.rng.normal();
            }
        }
        pose[2] = wrap_angle(pose[2]);
        pose
    }

    pub(super) fn state_from(&self, pose: &Vector3<f64>) -> State {
        let (s, c) = pose[2].sin_cos();
        let (dx, dy) = (self.pusher[0] - pose[0], self.pusher[1] - pose[1]);
        let loc = self.model.slider().locate([c * dx + s * dy, -s * dx + c * dy]);
        State::new(pose[0], pose[1], wrap_angle(pose[2]), loc.s)
    }

    /// An impulsive disturbance: the slider's pose jumps by `(dx, dy, dθ)` (world frame,
    /// rotation about its centre) while the pusher stays put, so the contact point and the
    /// gap change. If the jump would make the face penetrate the pusher, the slider is then
    /// shifted back along its body x (away from the pusher) just enough for the face to touch.
    ///
    /// # Errors
    /// A non-finite offset (the plant is unchanged).
    pub fn push(&mut self, dx: f64, dy: f64, dtheta: f64) -> Result<(), InputError> {
        check_finite("push", dx)?;
        check_finite("push", dy)?;
        check_finite("push", dtheta)?;
        self.slider += Vector3::new(dx, dy, dtheta);
        let (pen, n) = self.deepest_penetration();
        if pen > 0.0 {
            // Along the contact's inward normal: away from the pusher.
            let (s, c) = self.slider[2].sin_cos();
            self.slider[0] += (c * n[0] - s * n[1]) * pen;
            self.slider[1] += (s * n[0] + c * n[1]) * pen;
        }
        self.refresh_geometry();
        Ok(())
    }
}
