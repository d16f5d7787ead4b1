//! The limits on what the robot is asked for: speed, acceleration, turn rate (module docs,
//! "Limits").

use super::*;

impl Robot {
    /// Applies the limits (module docs) to `raw` given the last command.
    pub(super) fn limit(&self, raw: &Vector3<f64>) -> (Vector3<f64>, u8) {
        let st = &self.settings;
        let mut v = *raw;
        if !v.iter().all(|c| c.is_finite()) {
            v = Vector3::zeros();
        }
        let mut bits = 0;
        let speed = v[0].hypot(v[1]);
        if speed > st.speed_limit {
            let k = st.speed_limit / speed;
            v[0] *= k;
            v[1] *= k;
            bits |= LIMIT_SPEED;
        }
        let dv = [v[0] - self.last_command[0], v[1] - self.last_command[1]];
        let n = dv[0].hypot(dv[1]);
        let max_dv = st.accel_limit * st.period;
        if n > max_dv * (1.0 + 1e-12) {
            let k = max_dv / n;
            v[0] = self.last_command[0] + k * dv[0];
            v[1] = self.last_command[1] + k * dv[1];
            bits |= LIMIT_ACCEL;
        }
        if self.model.kind() == PusherKind::Line {
            if v[2].abs() > st.turn_rate_limit {
                v[2] = v[2].clamp(-st.turn_rate_limit, st.turn_rate_limit);
                bits |= LIMIT_TURN;
            }
        } else {
            v[2] = 0.0;
        }
        (v, bits)
    }
}
