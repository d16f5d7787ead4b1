//! Helpers shared by the integration tests.
#![allow(dead_code)]

use pushcore::model::{wrap_angle, Mode};
use pushcore::mpc::{Mpc, Schedule, StepResult, N_SEGMENTS};
use pushcore::{nominal, State};

/// Standard deviations of the sampled error `(x, y, θ, p)` (model §7).
pub const ERROR_STD: [f64; 4] = [0.03, 0.03, 0.4, 0.025];

/// Standard normal from two uniforms in `(0, 1]` (Box-Muller).
pub fn normal(u1: f64, u2: f64) -> f64 {
    (-2.0 * u1.max(1e-300).ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The state `x*(t) + e` with `e ~ N(0, diag(ERROR_STD)²)` drawn from 8 uniforms, the
/// pusher clipped onto the face.
pub fn perturbed_state(mpc: &Mpc, t: f64, u: &[f64; 8]) -> State {
    let (xs, _) = nominal(mpc.model(), mpc.track(), t);
    let mut x = xs;
    for j in 0..4 {
        x[j] += ERROR_STD[j] * normal(u[2 * j], u[2 * j + 1]);
    }
    x[2] = wrap_angle(x[2]);
    let pm = mpc.model().p_max();
    x[3] = x[3].clamp(-pm, pm);
    x
}

/// Steps `0..N` mapped to the schedule's segment modes.
pub fn step_modes(mpc: &Mpc, s: &Schedule) -> Vec<Option<Mode>> {
    let mut out = Vec::new();
    for k in 0..N_SEGMENTS {
        for _ in 0..mpc.settings().segments[k] {
            out.push(s.segment(k));
        }
    }
    out
}

/// Largest violation of any constraint of model §5 by the predicted trajectory of `r`
/// (dynamics, friction cone, modes, face bounds, `x̄_0`), and the cost recomputed from it.
pub fn check_solution(mpc: &Mpc, t: f64, x: &State, r: &StepResult) -> (f64, f64) {
    let m = mpc.model();
    let s = mpc.settings();
    let h = s.step;
    let n = s.horizon;
    let nu = m.nu();
    let sched = r.schedule_used.expect("a solution");
    let modes = step_modes(mpc, &sched);
    let (xe, ue) = (r.state_errors(), r.input_errors());
    assert_eq!(xe.len(), n + 1);
    assert_eq!(ue.len(), n);
    let mut viol: f64 = 0.0;
    let (x0, _) = nominal(m, mpc.track(), t);
    let mut e0 = x - x0;
    e0[2] = wrap_angle(e0[2]);
    viol = viol.max((xe[0] - e0).amax());
    let mut cost = 0.0;
    for i in 0..n {
        let (xs, us) = nominal(m, mpc.track(), t + i as f64 * h);
        let (ja, jb) = m.jacobians(&xs, &us);
        let mut ub = nalgebra::SVector::<f64, 5>::zeros();
        for j in 0..nu {
            ub[j] = ue[i][j];
        }
        let pred = xe[i] + h * (ja * xe[i] + jb * ub);
        viol = viol.max((xe[i + 1] - pred).amax());
        let mut u = us;
        for j in 0..nu {
            u[j] += ue[i][j];
            viol = viol.max((u[j] - r.inputs()[i][j]).abs());
        }
        viol = viol.max(m.mode_violation(&u, modes[i]));
        let (xn, _) = nominal(m, mpc.track(), t + (i + 1) as f64 * h);
        viol = viol.max((xe[i + 1][3] + xn[3]).abs() - m.p_max());
        for j in 0..4 {
            let w = s.q[j] + if i + 1 == n { s.q_terminal[j] } else { 0.0 };
            cost += w * xe[i + 1][j] * xe[i + 1][j];
        }
        for j in 0..nu {
            cost += s.r[j] * ue[i][j] * ue[i][j];
        }
    }
    for j in 0..nu {
        viol = viol.max((r.u0[j] - r.inputs()[0][j]).abs());
    }
    (viol, cost)
}
