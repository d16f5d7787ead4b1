//! The offset-free part of the QP (`observer.rs`, "Steady-state target"): the target of the
//! disturbed model per horizon step, and what the disturbance leaves on the right-hand side
//! of the dynamics rows. Computed once per `prepare`, never per solve.

use super::Assembly;
use crate::model::{Model, MAX_NU, NX};
use crate::mpc::settings::MpcSettings;

impl Assembly {
    /// The offset-free model's part of the problem (module docs). With `target`, moves the
    /// nominal of every step to the steady-state target of the disturbed model: the heading
    /// offset `δθ` and force offsets `δf` of least weighted norm `Q_θ δθ² + δfᵀ R δf` with
    /// `J_θ δθ + B_f δf + D(θ*) d = 0` on the slider's three rows (zero position error),
    /// from the step's Jacobians; `|δθ|` is scaled back to `target_max_angle`, and a singular
    /// step keeps its nominal. Then the right-hand side of every step's dynamics rows:
    /// `h (J_θ δθ_i + B δf_i + D(θ*_i) d) + δθ_i - δθ_{i+1}` (what the target leaves of
    /// `h D d`; the deviations are from the moved nominal).
    pub(super) fn prepare_disturbance(&mut self) {
        let m = self.model;
        let n = self.lay.n_steps;
        if self.target {
            for i in 0..n {
                self.target_step(i);
            }
            // The last state has no Jacobian of its own: it keeps the previous step's target.
            self.target_theta[n] = self.target_theta[n - 1];
            self.target_df[n] = self.target_df[n - 1];
            for i in 0..=n {
                self.xs[i][2] += self.target_theta[i];
                for j in 0..MAX_NU {
                    self.us[i][j] += self.target_df[i][j];
                }
            }
        }
        for i in 0..n {
            let th = self.target_theta[i];
            let dw = crate::mpc::observer::to_world(self.xs[i][2] - th, &self.disturbance);
            let (ja, jb) = (&self.ja[i], &self.jb[i]);
            for j in 0..NX {
                self.dyn_rhs[i][j] = self.h * dw[j];
                if self.target {
                    let mut lin = ja[(j, 2)] * th;
                    for q in forces(&m) {
                        lin += jb[(j, q)] * self.target_df[i][q];
                    }
                    self.dyn_rhs[i][j] += self.h * lin;
                }
            }
            if self.target {
                self.dyn_rhs[i][2] += th - self.target_theta[i + 1];
            }
        }
    }

    /// The steady-state target of step `i` (`prepare_disturbance`) into `target_theta[i]`,
    /// `target_df[i]`; zero where the step's system is singular.
    fn target_step(&mut self, i: usize) {
        let m = self.model;
        let (ja, jb) = (&self.ja[i], &self.jb[i]);
        let dw = crate::mpc::observer::to_world(self.xs[i][2], &self.disturbance);
        // Columns of M (3 x (1 + 2 contacts)): δθ, then f_n, f_t of each contact.
        let col = |j: usize| nalgebra::Vector3::new(jb[(0, j)], jb[(1, j)], jb[(2, j)]);
        let theta = nalgebra::Vector3::new(ja[(0, 2)], ja[(1, 2)], ja[(2, 2)]);
        // M W⁻¹ Mᵀ y = -D d, then (δθ, δf) = W⁻¹ Mᵀ y.
        let mut g = theta * theta.transpose() / self.target_w[0];
        for j in forces(&m) {
            g += col(j) * col(j).transpose() / self.target_w[1 + j];
        }
        let Some(y) = g.try_inverse().map(|gi| gi * nalgebra::Vector3::new(-dw[0], -dw[1], -dw[2])) else {
            return;
        };
        let mut sol = [0.0; 1 + MAX_NU];
        sol[0] = theta.dot(&y) / self.target_w[0];
        for j in forces(&m) {
            sol[1 + j] = col(j).dot(&y) / self.target_w[1 + j];
        }
        if sol.iter().any(|v| !v.is_finite()) {
            return;
        }
        let scale = if sol[0].abs() > self.target_max_angle { self.target_max_angle / sol[0].abs() } else { 1.0 };
        self.target_theta[i] = scale * sol[0];
        for j in 0..MAX_NU {
            self.target_df[i][j] = scale * sol[1 + j];
        }
    }
}

/// The force inputs (`f_n`, `f_t` of each contact, in that order): the steady-state
/// target's unknowns besides `δθ`.
pub(super) fn forces(m: &Model) -> impl Iterator<Item = usize> + '_ {
    (0..m.n_contacts()).flat_map(|c| [m.fn_index(c), m.ft_index(c)])
}

/// Weights of the steady-state target's minimum-norm solution: `Q_θ` (at least 1e-6), then
/// `R` per input (model §5's weights, so the target trades heading against force as the MPC
/// does).
pub(super) fn target_weights(s: &MpcSettings) -> [f64; 1 + MAX_NU] {
    let mut w = [1.0; 1 + MAX_NU];
    w[0] = s.q[2].max(1e-6);
    for (j, &r) in s.r.iter().enumerate().take(MAX_NU) {
        w[1 + j] = r.max(1e-9);
    }
    w
}
