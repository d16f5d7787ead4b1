//! Planned lobe switches (model §16): where the 8-track's nominal heading would jump, a
//! short trajectory optimisation replaces the jump by a motion the model can make.
//!
//! Where the 8-track's lobes meet, the path's curvature changes sign. The sticking nominal of
//! model §4 answers with a step. On the disk the heading `θ* = ψ - β` jumps by `2β` (0.27 rad
//! on the paper's track); a controller handed that step turns and settles for seconds after
//! it. [`plan`] instead solves, once per switch,
//!
//! ```text
//! min  W_max s + Σ_k [ W_pos |r_k - r*_k|² + W_θ (θ_k - θ*_k)² + W_u |u_k - u*_k|²
//!                      + W_du |u_k - u_(k-1)|² ] / N
//! s.t. x_(k+1) = RK4(x_k, u_k)              (the model, h = 10 ms, linearised, below)
//!      ṗ_k = 0,  |f_t| <= mu_p f_n,  f_n >= 0           (sticking)
//!      |v_pusher(x_k, u_k)| <= 0.19 m/s                  (under the robot's speed limit)
//!      |r_k - r*_k| <= s,
//!      x_0 = x*(t_s - 1 s),   r_N = r*(t_s + 2 s), θ_N, p_N likewise
//! ```
//!
//! over the window `[t_s - 1 s, t_s + 2 s]` around the switch time `t_s`, where `r*_k` is the
//! track's position at the same time: the slider keeps to the path and to time, and the
//! heading turns over the window as the model can turn it. The dynamics are linearised about
//! the last iterate and re-solved (sequential convex programming, with a trust region on `θ`,
//! at most 10 iterations), each iterate rolled out through the model with a
//! Runge-Kutta step, so the plan is a trajectory of the model. On the paper's disk the plan
//! stays within 0.5 mm of the path.
//!
//! Only sticking plans are made. Where the nominal's contact point jumps across a face (the
//! point pusher on the square or a polygon face: `p*` moves 15.8 mm on the paper's square) a
//! plan must slide the contact. Such plans were made and measured (one to eight slides,
//! within 0.4-0.85 mm of the path) and made the closed loop worse over 7 laps on both plants:
//! the MPC's 150 ms segments cannot follow short planned slides, and the slide leaves `p`
//! a fraction of a millimetre off, which the classifier does not correct
//! (docs/limitations.md). There the nominal keeps its step.
//!
//! A plan that does not converge, or ends off the track's nominal, is dropped: the nominal
//! keeps its step there. [`Transitions::nominal`] gives the plan's `(x, u)` inside a window
//! and `None` outside. The track's own nominal ([`crate::trajectory::nominal`]) is unchanged:
//! tracking errors are measured against it.

use crate::model::{wrap_angle, Input, Model, PusherKind, State, MAX_NU};
use crate::trajectory::{nominal, Track};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use std::f64::consts::PI;
use std::sync::{Arc, Mutex};

/// Time step of a plan [s].
const H: f64 = 0.01;
/// Window before and after a switch [s].
const W_BEFORE: f64 = 1.0;
const W_AFTER: f64 = 2.0;
/// Pusher speed bound the plan keeps [m/s], under the robot layer's 0.2 m/s.
const V_MAX: f64 = 0.19;
/// Sequential convex iterations, and the change [m, rad] below which they stop.
const ITERATIONS: usize = 10;
const CONVERGED: f64 = 1e-6;
/// A plan whose last state is further than this from the track's nominal is dropped [m].
const END_TOLERANCE: f64 = 5e-4;

/// What a controller tracks: a track's nominal, with its planned lobe switches
/// (module docs) where it has them.
#[derive(Debug, Clone, Copy)]
pub struct Nominal<'a> {
    /// The track.
    pub track: &'a Track,
    /// Its planned switches for the controller's model.
    pub plan: Option<&'a Transitions>,
}

impl<'a> Nominal<'a> {
    /// The track's nominal alone.
    pub fn plain(track: &'a Track) -> Self {
        Self { track, plan: None }
    }

    /// `(x*(t), u*(t))`: the plan's inside a planned switch, the track's elsewhere.
    pub fn at(&self, model: &Model, t: f64) -> (State, Input) {
        match self.plan.and_then(|p| p.nominal(t)) {
            Some(xu) => xu,
            None => nominal(model, self.track, t),
        }
    }
}

/// One planned switch: states and inputs every [`H`] from `start` (relative to the switch).
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// Time of the first sample relative to the switch [s] (`-W_1`).
    pub start: f64,
    /// States `x_0 .. x_N`.
    pub x: Vec<State>,
    /// Inputs `u_0 .. u_(N-1)`, all sticking.
    pub u: Vec<Input>,
    /// Largest distance of the plan's position from the track's [m].
    pub max_deviation: f64,
}

impl Transition {
    fn end(&self) -> f64 {
        self.start + H * self.u.len() as f64
    }

    /// `(x, u)` at `tau` (relative to the switch), linear between samples.
    fn at(&self, tau: f64) -> Option<(State, Input)> {
        if !(tau >= self.start && tau < self.end()) {
            return None;
        }
        let s = (tau - self.start) / H;
        let k = (s.floor() as usize).min(self.u.len() - 1);
        let a = s - k as f64;
        let mut x = self.x[k] * (1.0 - a) + self.x[k + 1] * a;
        x[2] = wrap_angle(x[2]);
        let u1 = if k + 1 < self.u.len() { self.u[k + 1] } else { self.u[k] };
        let mut u = [0.0; MAX_NU];
        for j in 0..MAX_NU {
            u[j] = self.u[k][j] * (1.0 - a) + u1[j] * a;
        }
        Some((x, u))
    }
}

/// The planned switches of an 8-track for one model.
#[derive(Debug, Clone, PartialEq)]
pub struct Transitions {
    period: f64,
    /// Counter-clockwise to clockwise lobe (at `T/2 + kT`).
    to_cw: Option<Transition>,
    /// Clockwise to counter-clockwise (at `kT`, `k >= 1`).
    to_ccw: Option<Transition>,
}

impl Transitions {
    /// The plan's `(x*, u*)` at `t`, `None` outside a planned window.
    pub fn nominal(&self, t: f64) -> Option<(State, Input)> {
        if !t.is_finite() {
            return None;
        }
        let tau = t.rem_euclid(self.period);
        let lap = (t / self.period).floor();
        if let Some(p) = &self.to_cw {
            if let Some(v) = p.at(tau - 0.5 * self.period) {
                return Some(v);
            }
        }
        let p = self.to_ccw.as_ref()?;
        if tau >= 0.5 * self.period {
            p.at(tau - self.period)
        } else if lap >= 1.0 {
            p.at(tau)
        } else {
            None
        }
    }

    /// The two planned switches (to the clockwise lobe, to the counter-clockwise lobe).
    pub fn switches(&self) -> [Option<&Transition>; 2] {
        [self.to_cw.as_ref(), self.to_ccw.as_ref()]
    }
}

/// The planned switches of `track` for `model`: `Some` for an 8-track and a point pusher
/// whose nominal heading jumps there while its contact coordinate stays (the disk; computed
/// once per model and track in a process, then shared), `None` otherwise.
pub fn plan(model: &Model, track: &Track) -> Option<Arc<Transitions>> {
    let Track::Eight { radius, speed } = *track else { return None };
    if model.kind() != PusherKind::Point || model.frictionless() {
        return None;
    }
    let key = format!("{model:?}|{radius:e}|{speed:e}");
    static CACHE: Mutex<Vec<(String, Arc<Transitions>)>> = Mutex::new(Vec::new());
    if let Ok(cache) = CACHE.lock() {
        if let Some((_, t)) = cache.iter().find(|(k, _)| *k == key) {
            return Some(t.clone());
        }
    }
    let period = 4.0 * PI * radius / speed;
    let to_cw = plan_switch(model, track, 0.5 * period);
    let to_ccw = if model.slider().mirror_symmetric() {
        to_cw.as_ref().map(mirrored)
    } else {
        plan_switch(model, track, period)
    };
    if to_cw.is_none() && to_ccw.is_none() {
        return None;
    }
    let t = Arc::new(Transitions { period, to_cw, to_ccw });
    if let Ok(mut cache) = CACHE.lock() {
        if cache.len() >= 32 {
            cache.remove(0);
        }
        cache.push((key, t.clone()));
    }
    Some(t)
}

/// The mirror image about the path's tangent at the switch (both switches are at the origin
/// heading `+x`): `y, θ, p, f_t, ṗ` change sign.
fn mirrored(p: &Transition) -> Transition {
    let x = p.x.iter().map(|x| State::new(x[0], -x[1], -x[2], -x[3])).collect();
    let u =
        p.u.iter()
            .map(|u| {
                let mut m = *u;
                m[1] = -m[1];
                m[2] = -m[2];
                m
            })
            .collect();
    Transition { start: p.start, x, u, max_deviation: p.max_deviation }
}

/// Plans the switch at `ts` (a lobe boundary of `track`): a sticking plan, where the
/// nominal's contact coordinate is the same on both sides (the disk's `φ* = 0`). Where it jumps
/// across a face (`p*` of a point pusher on a rectangle or polygon face) the contact must
/// slide; such plans were measured and not kept (module docs), so none is made.
fn plan_switch(model: &Model, track: &Track, ts: f64) -> Option<Transition> {
    let n = ((W_BEFORE + W_AFTER) / H).round() as usize;
    let times: Vec<f64> = (0..=n).map(|k| ts - W_BEFORE + H * k as f64).collect();
    let before = nominal(model, track, ts - 1e-6).0;
    let after = nominal(model, track, ts + 1e-6).0;
    if (after[3] - before[3]).abs() > 1e-9 {
        return None;
    }
    scp(model, track, &times)
}

/// Sequential convex programming.
fn scp(model: &Model, track: &Track, times: &[f64]) -> Option<Transition> {
    let n = times.len() - 1;
    let refs: Vec<(State, Input)> = times.iter().map(|&t| nominal(model, track, t)).collect();
    // Unwrap the reference heading along the window.
    let mut xs: Vec<State> = refs.iter().map(|r| r.0).collect();
    for k in 1..xs.len() {
        xs[k][2] = xs[k - 1][2] + wrap_angle(xs[k][2] - xs[k - 1][2]);
    }
    let us: Vec<Input> = refs.iter().take(n).map(|r| r.1).collect();
    let mut gx = xs.clone();
    let mut gu = us.clone();
    let mut last: Option<Transition> = None;
    for it in 0..ITERATIONS {
        let trust = if it == 0 { 4.0 } else { 1.0 };
        let zu = solve_linearised(model, &xs, &us, &gx, &gu, trust)?;
        // Roll the inputs out through the model.
        let mut x = vec![xs[0]; n + 1];
        for k in 0..n {
            x[k + 1] = rk4(model, &x[k], &zu[k]);
            if !x[k + 1].iter().all(|v| v.is_finite()) {
                return None;
            }
        }
        let change = x.iter().zip(&gx).map(|(a, b)| (a - b).amax()).fold(0.0, f64::max);
        let dev = |k: usize| (x[k][0] - xs[k][0]).hypot(x[k][1] - xs[k][1]);
        let max_deviation = (0..=n).map(dev).fold(0.0, f64::max);
        gx = x.clone();
        gu = zu.clone();
        last = Some(Transition { start: -W_BEFORE, x, u: zu, max_deviation });
        if change < CONVERGED && it > 0 {
            break;
        }
    }
    let p = last?;
    let end = (p.x[n][0] - xs[n][0]).hypot(p.x[n][1] - xs[n][1]);
    (end <= END_TOLERANCE).then_some(p)
}

/// One step of [`H`] through the model with `u` held (classical Runge-Kutta).
fn rk4(model: &Model, x: &State, u: &Input) -> State {
    let k1 = model.f(x, u);
    let k2 = model.f(&(x + k1 * (0.5 * H)), u);
    let k3 = model.f(&(x + k2 * (0.5 * H)), u);
    let k4 = model.f(&(x + k3 * H), u);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (H / 6.0)
}

/// One convex subproblem, linearised about `(gx, gu)`. Returns the inputs.
#[allow(clippy::too_many_arguments)]
fn solve_linearised(
    model: &Model,
    xs: &[State],
    us: &[Input],
    gx: &[State],
    gu: &[Input],
    trust: f64,
) -> Option<Vec<Input>> {
    let n = gu.len();
    let nu = model.nu();
    let (ifn, ift, ipd) = (model.fn_index(0), model.ft_index(0), model.pdot_index());
    let mu = model.pusher().mu_p;
    let xi = |k: usize, j: usize| 4 * k + j;
    let ui = |k: usize, j: usize| 4 * (n + 1) + nu * k + j;
    let si = 4 * (n + 1) + nu * n;
    let nv = si + 1;
    let inv_n = 1.0 / n as f64;
    // Cost (upper triangle of P, q).
    let (w_max, w_pos, w_th, w_u, w_du) = (1e3, 1e6, 250.0, 10.0, 1e3);
    let mut pi = vec![];
    let mut pj = vec![];
    let mut pv = vec![];
    let mut q = vec![0.0; nv];
    q[si] = w_max;
    let quad = |i: usize, j: usize, v: f64, pi: &mut Vec<usize>, pj: &mut Vec<usize>, pv: &mut Vec<f64>| {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        pi.push(a);
        pj.push(b);
        pv.push(v);
    };
    for k in 0..=n {
        for j in 0..2 {
            quad(xi(k, j), xi(k, j), 2.0 * w_pos * inv_n, &mut pi, &mut pj, &mut pv);
            q[xi(k, j)] -= 2.0 * w_pos * inv_n * xs[k][j];
        }
        quad(xi(k, 2), xi(k, 2), 2.0 * w_th * inv_n, &mut pi, &mut pj, &mut pv);
        q[xi(k, 2)] -= 2.0 * w_th * inv_n * xs[k][2];
    }
    for k in 0..n {
        for j in 0..nu {
            quad(ui(k, j), ui(k, j), 2.0 * w_u * inv_n, &mut pi, &mut pj, &mut pv);
            q[ui(k, j)] -= 2.0 * w_u * inv_n * us[k][j];
            if k > 0 {
                quad(ui(k, j), ui(k, j), 2.0 * w_du * inv_n, &mut pi, &mut pj, &mut pv);
                quad(ui(k - 1, j), ui(k - 1, j), 2.0 * w_du * inv_n, &mut pi, &mut pj, &mut pv);
                quad(ui(k - 1, j), ui(k, j), -2.0 * w_du * inv_n, &mut pi, &mut pj, &mut pv);
            }
        }
    }
    // Constraints A z + s = b, s in the cones, in order: zero, nonnegative, then SOCs.
    let mut ai = vec![];
    let mut aj = vec![];
    let mut av = vec![];
    let mut b = vec![];
    let mut row = 0usize;
    let put = |r: usize, c: usize, v: f64, ai: &mut Vec<usize>, aj: &mut Vec<usize>, av: &mut Vec<f64>| {
        ai.push(r);
        aj.push(c);
        av.push(v);
    };
    // Equalities: x_0, dynamics, x_N, mode equalities.
    for j in 0..4 {
        put(row, xi(0, j), 1.0, &mut ai, &mut aj, &mut av);
        b.push(xs[0][j]);
        row += 1;
    }
    for k in 0..n {
        let (ja, jb) = model.jacobians(&gx[k], &gu[k]);
        let f0 = model.f(&gx[k], &gu[k]);
        // x_(k+1) - (I + h A) x_k - h B u_k = h (f0 - A gx - B gu) + d, where the defect d of
        // the Euler step against the Runge-Kutta one at the iterate keeps the plan on the model.
        let defect = rk4(model, &gx[k], &gu[k]) - (gx[k] + f0 * H);
        let mut c = f0 - ja * gx[k] + defect / H;
        for j in 0..nu {
            for r in 0..4 {
                c[r] -= jb[(r, j)] * gu[k][j];
            }
        }
        for r in 0..4 {
            put(row, xi(k + 1, r), 1.0, &mut ai, &mut aj, &mut av);
            for j in 0..4 {
                let v = if r == j { 1.0 } else { 0.0 } + H * ja[(r, j)];
                if v != 0.0 {
                    put(row, xi(k, j), -v, &mut ai, &mut aj, &mut av);
                }
            }
            for j in 0..nu {
                if jb[(r, j)] != 0.0 {
                    put(row, ui(k, j), -H * jb[(r, j)], &mut ai, &mut aj, &mut av);
                }
            }
            b.push(H * c[r]);
            row += 1;
        }
    }
    for j in [0, 1, 3] {
        put(row, xi(n, j), 1.0, &mut ai, &mut aj, &mut av);
        b.push(xs[n][j]);
        row += 1;
    }
    put(row, xi(n, 2), 1.0, &mut ai, &mut aj, &mut av);
    b.push(xs[n][2]);
    row += 1;
    // Sticking: ṗ = 0.
    for k in 0..n {
        put(row, ui(k, ipd), 1.0, &mut ai, &mut aj, &mut av);
        b.push(0.0);
        row += 1;
    }
    let n_eq = row;
    // Inequalities (nonnegative cone: b - A z >= 0).
    for k in 0..n {
        // f_n >= 0
        put(row, ui(k, ifn), -1.0, &mut ai, &mut aj, &mut av);
        b.push(0.0);
        row += 1;
        // |f_t| <= mu f_n
        for sign in [1.0, -1.0] {
            put(row, ui(k, ift), sign, &mut ai, &mut aj, &mut av);
            put(row, ui(k, ifn), -mu, &mut ai, &mut aj, &mut av);
            b.push(0.0);
            row += 1;
        }
    }
    // Trust region on the heading (the contact coordinate does not move: ṗ = 0).
    for k in 0..=n {
        let r = 0.1 * trust;
        put(row, xi(k, 2), 1.0, &mut ai, &mut aj, &mut av);
        b.push(gx[k][2] + r);
        row += 1;
        put(row, xi(k, 2), -1.0, &mut ai, &mut aj, &mut av);
        b.push(r - gx[k][2]);
        row += 1;
    }
    let n_in = row - n_eq;
    // Second-order cones: the pusher speed (linear in u at the iterate's p) and the deviation.
    for k in 0..n {
        let xb = State::new(0.0, 0.0, 0.0, gx[k][3]);
        b.push(V_MAX);
        row += 1;
        for r in 0..2 {
            for j in 0..nu {
                let mut e = [0.0; MAX_NU];
                e[j] = 1.0;
                let v = model.pusher_velocity(&xb, &e)[r];
                if v != 0.0 {
                    put(row, ui(k, j), -v, &mut ai, &mut aj, &mut av);
                }
            }
            b.push(0.0);
            row += 1;
        }
    }
    for k in 0..=n {
        put(row, si, -1.0, &mut ai, &mut aj, &mut av);
        b.push(0.0);
        row += 1;
        for j in 0..2 {
            put(row, xi(k, j), -1.0, &mut ai, &mut aj, &mut av);
            b.push(-xs[k][j]);
            row += 1;
        }
    }
    let mut cones = vec![SupportedConeT::ZeroConeT(n_eq), SupportedConeT::NonnegativeConeT(n_in)];
    cones.extend(std::iter::repeat_n(SupportedConeT::SecondOrderConeT(3), n + n + 1));
    let p = CscMatrix::new_from_triplets(nv, nv, pi, pj, pv);
    let a = CscMatrix::new_from_triplets(row, nv, ai, aj, av);
    let settings = DefaultSettingsBuilder::default().verbose(false).max_iter(200).build().ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    if !matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return None;
    }
    let z = &solver.solution.x;
    let u = (0..n)
        .map(|k| {
            let mut u = [0.0; MAX_NU];
            for j in 0..nu {
                u[j] = z[ui(k, j)];
            }
            u
        })
        .collect();
    Some(u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Mode, PusherKind};

    /// The plan is a trajectory of the model: each step is the Runge-Kutta step of its input,
    /// every input sticks, the pusher keeps under the speed bound, and it starts and ends on
    /// the track's nominal.
    fn check(model: &Model, p: &Transition, ts: f64) {
        let track = Track::paper();
        let n = p.u.len();
        for k in 0..n {
            let next = rk4(model, &p.x[k], &p.u[k]);
            assert!((next - p.x[k + 1]).amax() < 1e-12, "step {k}");
            assert!(model.mode_violation(&p.u[k], Some(Mode::Stick)) < 1e-6, "step {k}: {:?}", p.u[k]);
            let xb = State::new(0.0, 0.0, 0.0, p.x[k][3]);
            let v = model.pusher_velocity(&xb, &p.u[k]);
            assert!(v[0].hypot(v[1]) <= V_MAX * (1.0 + 1e-6), "speed at step {k}");
        }
        let first = nominal(model, &track, ts + p.start).0;
        assert!((p.x[0] - first).amax() < 1e-9);
        let last = nominal(model, &track, ts + p.start + H * n as f64).0;
        assert!((p.x[n][0] - last[0]).hypot(p.x[n][1] - last[1]) <= END_TOLERANCE);
    }

    #[test]
    fn the_disk_switch_turns_the_heading_close_to_the_track() {
        let model = Model::disk();
        let track = Track::paper();
        let plan = plan(&model, &track).expect("a plan");
        let [a, b] = plan.switches();
        let (a, b) = (a.unwrap(), b.unwrap());
        let period = track.period().unwrap();
        check(&model, a, 0.5 * period);
        check(&model, b, period);
        assert!(a.max_deviation < 1e-3, "{}", a.max_deviation);
        assert_eq!(b.max_deviation, a.max_deviation, "the second switch is the first's mirror image");
        // The heading turns by 2β (0.27 rad) against the path across the window, where the
        // track's nominal steps it.
        let n = a.u.len();
        let rel = |k: usize| wrap_angle(a.x[k][2] - track.point(0.5 * period + a.start + H * k as f64).pose[2]);
        assert!((rel(n) - rel(0)).abs() > 0.25);
        let step = (1..=n).map(|k| (rel(k) - rel(k - 1)).abs()).fold(0.0, f64::max);
        assert!(step < 0.02, "the heading moves {step} rad in one step");
    }

    #[test]
    fn the_plan_replaces_the_nominal_inside_its_windows_only() {
        let model = Model::disk();
        let track = Track::paper();
        let plan = plan(&model, &track).unwrap();
        let period = track.period().unwrap();
        // No switch before the first lap's middle, nor at the start of the first lap.
        assert!(plan.nominal(0.5).is_none());
        assert!(plan.nominal(0.5 * period - W_BEFORE - 0.01).is_none());
        assert!(plan.nominal(0.5 * period + W_AFTER + 0.01).is_none());
        // Inside the window the plan's heading differs from the track's nominal on both sides.
        let (x, _) = plan.nominal(0.5 * period - 0.2).unwrap();
        let before = nominal(&model, &track, 0.5 * period - 0.2).0;
        let after = nominal(&model, &track, 0.5 * period + 0.2).0;
        assert!(wrap_angle(x[2] - before[2]).abs() > 0.02 && wrap_angle(x[2] - after[2]).abs() > 0.02);
        for lap in 1..3 {
            let t = lap as f64 * period;
            assert!(plan.nominal(t + 0.1).is_some() && plan.nominal(t - 0.1).is_some());
            assert!(plan.nominal(t + 0.5 * period).is_some());
        }
        assert!(plan.nominal(f64::NAN).is_none());
    }

    #[test]
    fn nothing_is_planned_where_the_contact_would_have_to_slide_or_nothing_jumps() {
        // The square's p* crosses the face at the switch: not planned (module docs).
        let point = Model::paper(PusherKind::Point);
        assert!(plan(&point, &Track::paper()).is_none());
        let line = Model::paper(PusherKind::Line);
        assert!(plan(&line, &Track::paper()).is_none());
        let disk = Model::disk();
        assert!(plan(&disk, &Track::Circle { radius: 0.15, speed: 0.05, ccw: true }).is_none());
        assert!(plan(&disk, &Track::Line { speed: 0.05, heading: 0.0 }).is_none());
    }
}
