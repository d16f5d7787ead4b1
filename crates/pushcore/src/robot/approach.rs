//! The approach: the command that brings the pusher onto the face when it is not in contact
//! (module docs, "Approach").

use super::*;

impl Robot {
    /// `face_tolerance` in units of the contact coordinate (an arc length on the disk).
    pub(super) fn face_tolerance_s(&self) -> f64 {
        let dr = self.model.slider().frame(0.0).dr;
        self.settings.face_tolerance / dr[0].hypot(dr[1])
    }

    /// The approach command (module docs), world frame.
    pub(super) fn approach(&self, t: f64, slider: &Vector3<f64>, est: &ContactEstimate) -> Vector3<f64> {
        match self.model.slider().shape() {
            Shape::Disk => return self.approach_disk(t, slider, est),
            Shape::Polygon => return self.approach_face(t, slider, est),
            Shape::Rectangle => {}
        }
        let st = &self.settings;
        let prm = self.slider_dims();
        let (ha, hb) = (0.5 * prm.0, 0.5 * prm.1);
        let (xs, _) = nominal(&self.model, &self.track, t);
        let p_t = xs[3].clamp(-0.8 * self.model.p_max(), 0.8 * self.model.p_max());
        let half_bar = match self.model.kind() {
            PusherKind::Point => 0.0,
            PusherKind::Line => 0.5 * self.model.pusher().line_width,
        };
        let x_c = -ha - st.tip_radius;
        let x_pre = x_c - st.standoff;
        let side = hb + st.tip_radius + half_bar + st.clearance;
        let q = est.q;
        let sy = if q[1] >= 0.0 { 1.0 } else { -1.0 };
        // Body-frame velocity.
        let transit = |goal: [f64; 2]| -> [f64; 2] {
            let d = [goal[0] - q[0], goal[1] - q[1]];
            let v = [st.approach_gain * d[0], st.approach_gain * d[1]];
            let n = v[0].hypot(v[1]);
            if n > st.approach_speed {
                [v[0] * st.approach_speed / n, v[1] * st.approach_speed / n]
            } else {
                v
            }
        };
        let in_front = q[0] <= x_c + 0.5 * st.contact_gap || (q[0] <= x_c + st.standoff && q[1].abs() <= hb);
        let vb = if in_front {
            let lateral_ok = (q[1] - p_t).abs() <= 2e-3;
            let aligned = est.misalignment.abs() <= 0.5 * st.max_misalignment;
            if lateral_ok && aligned && q[0] >= x_pre - 2e-3 {
                // Final approach: straight in, lateral error corrected.
                let vy = (st.approach_gain * (p_t - q[1])).clamp(-st.approach_speed_final, st.approach_speed_final);
                [st.approach_speed_final, vy]
            } else if lateral_ok && aligned {
                transit([x_pre, p_t])
            } else {
                // Back off to the stand-off line (never towards the face) and slide along it.
                transit([q[0].min(x_pre), p_t])
            }
        } else if q[1].abs() < side - 1e-3 {
            // Beside-behind the face line and within the slider's width: out sideways first.
            transit([q[0].max(x_pre), sy * side])
        } else {
            // Clear of the side: along it to the stand-off line.
            transit([x_pre, sy * side])
        };
        let (s, c) = slider[2].sin_cos();
        let omega = match self.model.kind() {
            PusherKind::Point => 0.0,
            PusherKind::Line => -st.approach_gain * est.misalignment,
        };
        Vector3::new(c * vb[0] - s * vb[1], s * vb[0] + c * vb[1], omega)
    }

    /// The disk's approach (module docs): out to the stand-off circle, around it to the
    /// target angle the short way, then straight in along the normal.
    pub(super) fn approach_disk(&self, t: f64, slider: &Vector3<f64>, est: &ContactEstimate) -> Vector3<f64> {
        let st = &self.settings;
        let (xs, _) = nominal(&self.model, &self.track, t);
        let pm = self.model.p_max();
        let phi_t = xs[3].clamp(-0.8 * pm, 0.8 * pm);
        let q = est.q;
        let rho = q[0].hypot(q[1]);
        let phi = est.p;
        let rho_c = self.model.slider().params().radius + st.tip_radius;
        let rho_pre = rho_c + st.standoff;
        let dphi = wrap_angle(phi_t - phi);
        let (sn, cs) = phi.sin_cos();
        let (n, d) = ([cs, -sn], [sn, cs]);
        let cap = |v: [f64; 2], vmax: f64| {
            let m = v[0].hypot(v[1]);
            if m > vmax {
                [v[0] * vmax / m, v[1] * vmax / m]
            } else {
                v
            }
        };
        let lateral = rho * dphi;
        let vb = if lateral.abs() <= 2e-3 && rho <= rho_pre + 2e-3 {
            // Final approach: in along n, the angle corrected along d.
            let vt = (st.approach_gain * lateral).clamp(-st.approach_speed_final, st.approach_speed_final);
            [st.approach_speed_final * n[0] + vt * d[0], st.approach_speed_final * n[1] + vt * d[1]]
        } else {
            // Radially to the stand-off circle (outward, -n) and around it (along d).
            let out = rho_pre - rho;
            let around = if out > 1e-3 && lateral.abs() > 2e-3 { 0.0 } else { lateral };
            let v =
                [st.approach_gain * (-out * n[0] + around * d[0]), st.approach_gain * (-out * n[1] + around * d[1])];
            cap(v, st.approach_speed)
        };
        let (s, c) = slider[2].sin_cos();
        Vector3::new(c * vb[0] - s * vb[1], s * vb[0] + c * vb[1], 0.0)
    }

    /// A polygon's approach (module docs): the rectangle's waypoints in the pushed face's
    /// coordinates `(X, Y) = ((q - m)·n, (q - m)·d)` (the face on `X = 0`, the slider at
    /// `X > 0`), with the stand-off line beyond everything of the outline in front of the
    /// face's line (an inner corner's neighbours stick out) and the sides beyond its extent
    /// along `d`.
    pub(super) fn approach_face(&self, t: f64, slider: &Vector3<f64>, est: &ContactEstimate) -> Vector3<f64> {
        let st = &self.settings;
        let sl = self.model.slider();
        let f0 = sl.frame(0.0);
        let (m, n, d) = (f0.r, f0.n, f0.d);
        let (xs, _) = nominal(&self.model, &self.track, t);
        let p_t = xs[3].clamp(-0.8 * self.model.p_max(), 0.8 * self.model.p_max());
        let half_bar = match self.model.kind() {
            PusherKind::Point => 0.0,
            PusherKind::Line => 0.5 * self.model.pusher().line_width,
        };
        let (mut x_min, mut y_lo, mut y_hi) = (0.0f64, f64::INFINITY, f64::NEG_INFINITY);
        for v in sl.params().vertices.as_slice() {
            let r = [v[0] - m[0], v[1] - m[1]];
            let (vx, vy) = (r[0] * n[0] + r[1] * n[1], r[0] * d[0] + r[1] * d[1]);
            x_min = x_min.min(vx);
            y_lo = y_lo.min(vy);
            y_hi = y_hi.max(vy);
        }
        let x_c = -st.tip_radius;
        let x_pre = (x_c - st.standoff).min(x_min - st.tip_radius - half_bar - st.clearance);
        let q = [est.q[0] - m[0], est.q[1] - m[1]];
        let (qx, qy) = (q[0] * n[0] + q[1] * n[1], q[0] * d[0] + q[1] * d[1]);
        let extra = st.tip_radius + half_bar + st.clearance;
        let (side_lo, side_hi) = (y_lo - extra, y_hi + extra);
        let to_hi = qy >= 0.5 * (y_lo + y_hi);
        let side = if to_hi { side_hi } else { side_lo };
        let transit = |goal: [f64; 2]| -> [f64; 2] {
            let v = [st.approach_gain * (goal[0] - qx), st.approach_gain * (goal[1] - qy)];
            let nv = v[0].hypot(v[1]);
            if nv > st.approach_speed {
                [v[0] * st.approach_speed / nv, v[1] * st.approach_speed / nv]
            } else {
                v
            }
        };
        let half = sl.s_max();
        let in_front = qx <= x_pre + 0.5 * st.contact_gap
            || (qx <= x_c + st.standoff && (qy - p_t).abs() <= half.min(2e-3 + 0.5 * half));
        let vf = if in_front {
            let lateral_ok = (qy - p_t).abs() <= 2e-3;
            let aligned = est.misalignment.abs() <= 0.5 * st.max_misalignment;
            if lateral_ok && aligned && qx >= x_pre - 2e-3 {
                let vy = (st.approach_gain * (p_t - qy)).clamp(-st.approach_speed_final, st.approach_speed_final);
                [st.approach_speed_final, vy]
            } else if lateral_ok && aligned {
                transit([x_pre, p_t])
            } else {
                transit([qx.min(x_pre), p_t])
            }
        } else if qy > side_lo + 1e-3 && qy < side_hi - 1e-3 {
            transit([qx.max(x_pre), side])
        } else {
            transit([x_pre, side])
        };
        // Face axes to body axes: v = vf.x n + vf.y d.
        let vb = [vf[0] * n[0] + vf[1] * d[0], vf[0] * n[1] + vf[1] * d[1]];
        let (s, c) = slider[2].sin_cos();
        let omega = match self.model.kind() {
            PusherKind::Point => 0.0,
            PusherKind::Line => -st.approach_gain * est.misalignment,
        };
        Vector3::new(c * vb[0] - s * vb[1], s * vb[0] + c * vb[1], omega)
    }

    pub(super) fn slider_dims(&self) -> (f64, f64) {
        let p = self.model.slider().params();
        (p.a, p.b)
    }
}
