//! The filter's models: the measurement `h(z)` with its Jacobian, the process `g(z, v)` with
//! its Jacobian, and the prediction over the commands in effect (module docs, "Model",
//! "Discretisation", "Measurement").

use super::*;

impl Estimator {
    /// `h(z)` and `H = ∂h/∂z` (module docs, "Measurement").
    pub(super) fn measure_model(&self, z: &ZVec) -> (YVec, SMatrix<f64, NY, NZ>) {
        let rt = self.settings.tip_radius;
        let fr = self.model.slider().frame(z[3]);
        let q = [fr.r[0] - rt * fr.n[0], fr.r[1] - rt * fr.n[1]];
        let dq = [fr.dr[0] - rt * fr.dn[0], fr.dr[1] - rt * fr.dn[1]];
        let (s, c) = z[2].sin_cos();
        let h = YVec::new(z[0], z[1], z[2], z[0] + c * q[0] - s * q[1], z[1] + s * q[0] + c * q[1]);
        let mut hm = SMatrix::<f64, NY, NZ>::zeros();
        hm[(0, 0)] = 1.0;
        hm[(1, 1)] = 1.0;
        hm[(2, 2)] = 1.0;
        hm[(3, 0)] = 1.0;
        hm[(4, 1)] = 1.0;
        hm[(3, 2)] = -s * q[0] - c * q[1];
        hm[(4, 2)] = c * q[0] - s * q[1];
        hm[(3, 3)] = c * dq[0] - s * dq[1];
        hm[(4, 3)] = s * dq[0] + c * dq[1];
        (h, hm)
    }

    /// `g(z, v)` in contact (module docs, "Model").
    pub(super) fn g(&self, z: &ZVec, v: &Vector3<f64>) -> ZVec {
        let pm = self.model.p_max();
        let x = State::new(z[0], z[1], z[2], z[3].clamp(-pm, pm));
        let (t, pdot) = match resolve_velocity(&self.model, &x, v) {
            Ok(r) => (r.twist, r.pdot),
            Err(_) => (Vector3::zeros(), 0.0),
        };
        let (s, c) = z[2].sin_cos();
        let (bx, by) = (t[0] + z[4], t[1] + z[5]);
        let mut g = ZVec::zeros();
        g[0] = c * bx - s * by;
        g[1] = s * bx + c * by;
        g[2] = t[2] + z[6];
        g[3] = pdot + z[7];
        g
    }

    /// `G = ∂g/∂z` (module docs, "Discretisation").
    pub(super) fn g_jacobian(&self, z: &ZVec, v: &Vector3<f64>) -> ZMat {
        let mut gm = ZMat::zeros();
        for j in [2, 3] {
            let (mut zp, mut zm) = (*z, *z);
            zp[j] += FD_STEP;
            zm[j] -= FD_STEP;
            let col = (self.g(&zp, v) - self.g(&zm, v)) / (2.0 * FD_STEP);
            gm.set_column(j, &col);
        }
        let (s, c) = z[2].sin_cos();
        gm[(0, 4)] = c;
        gm[(0, 5)] = -s;
        gm[(1, 4)] = s;
        gm[(1, 5)] = c;
        gm[(2, 6)] = 1.0;
        gm[(3, 7)] = 1.0;
        gm
    }

    /// Predicts `z` (and `P`, if given) from `t0` to `t1` with the recorded commands.
    pub(super) fn predict(&self, z: &mut ZVec, mut p: Option<&mut ZMat>, t0: f64, t1: f64) {
        let hmax = self.settings.max_substep;
        let mut tau = t0;
        while tau < t1 - TIME_EPS {
            let (cmd, t_next) = self.ring.at(tau);
            let end = t_next.min(t1);
            let len = end - tau;
            let n = ((len / hmax - 1e-9).ceil()).max(1.0) as usize;
            let h = len / n as f64;
            for _ in 0..n {
                if !cmd.contact {
                    if let Some(p) = p.as_deref_mut() {
                        *p += ZMat::from_diagonal(&(self.q_free * h));
                    }
                    continue;
                }
                let g0 = self.g(z, &cmd.v);
                let zm = *z + g0 * (0.5 * h);
                let g1 = self.g(&zm, &cmd.v);
                if let Some(p) = p.as_deref_mut() {
                    let j0 = self.g_jacobian(z, &cmd.v);
                    let j1 = self.g_jacobian(&zm, &cmd.v);
                    let f = ZMat::identity() + j1 * (ZMat::identity() + j0 * (0.5 * h)) * h;
                    let pn = f * *p * f.transpose() + ZMat::from_diagonal(&(self.q_contact * h));
                    *p = 0.5 * (pn + pn.transpose());
                }
                *z += g1 * h;
            }
            tau = end;
        }
    }
}
