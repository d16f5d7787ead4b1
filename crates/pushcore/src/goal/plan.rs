//! The two-push search of [`GoalPusher`] (model §15): every sampled contact and length as the
//! first push, scored against the poses one push before the goal; Gauss-Newton refinement of
//! the best few; the miss penalty, the fallback push, the hysteresis and the anytime warm
//! refinement between full searches.

use super::poly::{advance, Pose, V2};
use super::pusher::{GoalPusher, Plan, Touch};
use crate::error::PlanError;
use nalgebra::{SMatrix, SVector, Vector3};

impl GoalPusher {
    /// The best two pushes from `pose` (the outline frame's) with the finger at `finger`
    /// (world frame).
    pub fn plan(&mut self, pose: [f64; 3], finger: [f64; 2]) -> Result<Plan, PlanError> {
        crate::error::check_vec("goal.pose", &pose, 3)?;
        crate::error::check_vec("goal.finger", &finger, 2)?;
        let q = self.geom.to_centre(&Pose::from(pose));
        let f_body = self.geom.body(&q, V2::new(finger[0], finger[1]));
        self.plan_at(&q, f_body)
    }

    /// A plan's time, its residual error's weight and the penalty of missing the tolerance.
    pub(super) fn cost(&self, plan: &Plan) -> f64 {
        let st = &self.geom.settings;
        plan.time
            + st.error_weight / (0.01 * self.l) * plan.error
            + if plan.error > self.tol { st.miss_penalty } else { 0.0 }
    }

    /// The plan from the centre's pose `q` with the finger at `f_body` (outline frame).
    pub(super) fn plan_at(&mut self, q: &Pose, f_body: V2) -> Result<Plan, PlanError> {
        let (st, l) = (self.geom.settings, self.l);
        let (clear, f_face, f_s) = self.geom.clearance_of(f_body);
        let touch = Touch { touching: clear < 0.02 * l, face: f_face, s: f_s };
        self.allowance = self.violation(q) + 0.01 * l;
        self.update_allowed(q);
        let esc = self.geom.escape(f_body);
        self.start = esc.unwrap_or(f_body); // inside the clearance: leave it first
        self.escaping = esc.is_some();
        // Anytime: between full searches (every `search_every` calls) the last plan refined
        // from here, as long as it still reaches the goal as well as it promised.
        if let Some(last) = self.plan {
            if self.since_search + 1 < st.search_every {
                let warm = self.refine_from(q, &last, &touch);
                if warm.time.is_finite()
                    && warm.error <= (2.0 * last.error).max(0.5 * self.tol)
                    && warm.u[0] >= 1e-3 * l
                {
                    self.since_search += 1;
                    self.plan = Some(warm);
                    return Ok(warm);
                }
            }
        }
        self.since_search = 0;
        let g = &self.geom;
        let nc = g.c_face.len();
        let nu = st.lengths - 1;
        let m = nc * nu;
        // Getting to each first contact: a slide on the face the finger touches, else a transit.
        let allowed = self.w.has_box.then_some(&self.w.allowed[..]);
        g.transit_lengths(self.start, allowed, &mut self.w.transit, &mut self.w.t_reach);
        for c in 0..nc {
            let t = &mut self.w.t_reach[c];
            *t = *t / (st.transit_speed * l) + st.switch_time;
            if touch.touching && g.c_face[c] == f_face {
                *t = (g.c_s[c] - f_s).abs() / (st.slide_speed * l);
            }
        }
        for c in 0..nc {
            if !self.finger_fits(q, c) {
                self.w.t_reach[c] = f64::INFINITY;
            }
        }
        // First pushes: every contact and length.
        self.w.q1.clear();
        self.w.time1.clear();
        for c in 0..nc {
            for j in 0..nu {
                let u = self.u_grid[1 + j];
                let xi = &self.geom.c_twist[c];
                let q1 = advance(q, xi, u);
                let ok = self.w.t_reach[c].is_finite()
                    && self.slider_fits(&q1)
                    && self.slider_fits(&advance(q, xi, 0.5 * u));
                self.w.q1.push(q1);
                self.w.time1.push(if ok { self.w.t_reach[c] + u / (st.push_speed * l) } else { f64::INFINITY });
            }
        }
        let live = self.w.time1.iter().filter(|t| t.is_finite()).count();
        if live == 0 {
            return Err(PlanError::NoPush);
        }
        // Second pushes from the poses one arc before the goal: the mismatch of every pair.
        let g = &self.geom;
        let w = st.error_weight / (0.01 * l);
        let loose = 2.0 * self.tol;
        let rg2 = g.gyration2;
        let goal_c = g.world(&self.q_goal, g.centroid);
        let (gs, gc) = self.q_goal.z.sin_cos();
        let mismatch = |pa: V2, ca: f64, sa: f64, pb: [f64; 4]| {
            let (dx, dy) = (pa.x - pb[0], pa.y - pb[1]);
            (dx * dx + dy * dy + 2.0 * rg2 * (1.0 - (ca * pb[2] + sa * pb[3]))).max(0.0).sqrt()
        };
        self.w.row_best.clear();
        self.w.row_best.resize(m, f64::INFINITY);
        self.w.col.clear();
        self.w.col.resize(m, 0);
        for i in 0..m {
            let t1 = self.w.time1[i];
            if !t1.is_finite() {
                continue;
            }
            let c1 = i / nu;
            let qa = &self.w.q1[i];
            let pa = g.world(qa, g.centroid);
            let (sa, ca) = qa.z.sin_cos();
            let between = &self.between[c1 * nc..(c1 + 1) * nc];
            let (mut best, mut col) = (f64::INFINITY, 0);
            for (k, (feat, pre_t)) in self.pre_feat.iter().zip(&self.pre_time).enumerate() {
                // The times alone bound the score from below: most pairs need no mismatch.
                let times = t1 + pre_t + between[k / nu];
                if times >= best {
                    continue;
                }
                let e = mismatch(pa, ca, sa, *feat);
                let mut score = e * w;
                if e > loose {
                    score += st.miss_penalty;
                }
                score += t1;
                score += pre_t;
                score += between[k / nu];
                if score < best {
                    (best, col) = (score, k);
                }
            }
            // One push alone: the goal itself as the second push's start.
            let e = mismatch(pa, ca, sa, [goal_c.x, goal_c.y, gc, gs]);
            let alone = t1 + w * e + if e > loose { st.miss_penalty } else { 0.0 };
            if alone < best {
                (best, col) = (alone, m);
            }
            self.w.row_best[i] = best;
            self.w.col[i] = col;
        }
        // The best first pushes, refined.
        let k = st.candidates.min(live);
        self.w.rows.clear();
        for i in 0..m {
            let v = self.w.row_best[i];
            let rows = &mut self.w.rows;
            if rows.len() < k || v < self.w.row_best[rows[k - 1]] {
                let at = rows.partition_point(|&r| self.w.row_best[r] <= v);
                rows.insert(at, i);
                rows.truncate(k);
            }
        }
        let second = |j: usize, c1: usize| if j == m { (c1, 0.0) } else { (j / nu, self.u_grid[1 + j % nu]) };
        let mut best: Option<Plan> = None;
        for r in 0..self.w.rows.len() {
            let i = self.w.rows[r];
            if !self.w.row_best[i].is_finite() {
                continue;
            }
            let c1 = i / nu;
            let (c2, u2) = second(self.w.col[i], c1);
            let cand = self.refine(q, c1, self.u_grid[1 + i % nu], c2, u2, self.w.t_reach[c1], &touch, None);
            if best.is_none_or(|b| self.cost(&cand) < self.cost(&b)) {
                best = Some(cand);
            }
        }
        let mut best = match best {
            Some(b) if b.time.is_finite() => b,
            _ => {
                // The refined plans stop where they are (a local minimum short of the
                // tolerance): leave it by the grid's best plan whose first push is not short,
                // re-planned from where that push ends.
                let mut pick = None;
                for i in 0..m {
                    let far = self.u_grid[1 + i % nu] >= 0.05 * l;
                    if far
                        && self.w.row_best[i].is_finite()
                        && pick.is_none_or(|p: usize| self.w.row_best[i] < self.w.row_best[p])
                    {
                        pick = Some(i);
                    }
                }
                let i = pick.ok_or(PlanError::NoPush)?;
                let c1 = i / nu;
                let (c2, u2) = second(self.w.col[i], c1);
                let plan = Plan {
                    face: [g.c_face[c1], g.c_face[c2]],
                    s: [g.c_s[c1], g.c_s[c2]],
                    u: [self.u_grid[1 + i % nu], u2],
                    time: self.w.row_best[i],
                    error: f64::INFINITY,
                };
                self.plan = Some(plan);
                return Ok(plan);
            }
        };
        // Hysteresis: keep the last plan's first contact unless the new one saves enough.
        if let Some(last) = self.plan {
            let round = |s: f64| (s * 1e6).round();
            if (last.face[0], round(last.s[0])) != (best.face[0], round(best.s[0])) {
                let kept = self.refine_from(q, &last, &touch);
                if self.cost(&kept) <= self.cost(&best) + st.hysteresis {
                    best = kept;
                }
            }
        }
        if best.u[0] < 1e-3 * l && best.u[1] > 0.0 {
            // The first push is done: the second is the one to go for.
            best = Plan { face: [best.face[1]; 2], s: [best.s[1]; 2], u: [best.u[1], 0.0], ..best };
        }
        self.plan = Some(best);
        Ok(best)
    }

    /// The time to reach face `face` at `s` from where the finger is: a slide on the face it
    /// touches, else the transit's length and a switch.
    fn reach_time(&mut self, face: usize, s: f64, touch: &Touch) -> f64 {
        let (g, st, l) = (&self.geom, &self.geom.settings, self.l);
        if touch.touching && face == touch.face {
            return (s - touch.s).abs() / (st.slide_speed * l);
        }
        let pre = g.finger_point(face, s) + st.gap * l * g.normal_out[face];
        let allowed = self.w.has_box.then_some(&self.w.allowed[..]);
        g.transit_path(self.start, pre, allowed, &mut self.w.transit, &mut self.w.route);
        let len: f64 = self.w.route.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
        len / (st.transit_speed * l) + st.switch_time
    }

    /// The last plan refined from the centre's pose `q`.
    fn refine_from(&mut self, q: &Pose, last: &Plan, touch: &Touch) -> Plan {
        let t = self.reach_time(last.face[0], last.s[0], touch);
        let g = &self.geom;
        let nearest = |face: usize, s: f64| {
            (0..g.c_face.len())
                .min_by(|&a, &b| {
                    let key = |c: usize| (g.c_face[c].abs_diff(face) as f64) * 1e9 + (g.c_s[c] - s).abs();
                    key(a).total_cmp(&key(b))
                })
                .unwrap_or(0)
        };
        let (c1, c2) = (nearest(last.face[0], last.s[0]), nearest(last.face[1], last.s[1]));
        self.refine(q, c1, last.u[0].max(1e-3 * self.l), c2, last.u[1], t, touch, Some(last.s))
    }

    /// Gauss-Newton (Levenberg-Marquardt, bounded) on `(s1, u1, s2, u2)` for the faces of
    /// contacts `c1` and `c2`; `u2 == 0` refines one push.
    fn refine(
        &self,
        q: &Pose,
        c1: usize,
        u1: f64,
        c2: usize,
        u2: f64,
        t_reach: f64,
        touch: &Touch,
        s_init: Option<[f64; 2]>,
    ) -> Plan {
        let (g, st, l) = (&self.geom, &self.geom.settings, self.l);
        let (k1, k2) = (g.c_face[c1], g.c_face[c2]);
        let interval = |k: usize, s: f64| g.face_interval[k].unwrap_or((s, s));
        let [s1, s2] = s_init.unwrap_or([g.c_s[c1], g.c_s[c2]]);
        let ((lo1, hi1), (lo2, hi2)) = (interval(k1, s1), interval(k2, s2));
        let one = u2 == 0.0;
        let mut x = [s1, u1, s2, u2];
        let lo = [lo1, 0.0, lo2, 0.0];
        let hi = [hi1, 8.0 * l, hi2, 8.0 * l];
        let rg = g.gyration2.sqrt();
        let gp = g.world(&self.q_goal, g.centroid);
        let gth = self.q_goal.z;
        let dc = g.centroid - g.centre;
        let residual = |x: &[f64; 4]| {
            let qa = advance(q, &g.twist(k1, x[0]), x[1]);
            let qb = if one { qa } else { advance(&qa, &g.twist(k2, x[2]), x[3]) };
            let (sn, c) = qb.z.sin_cos();
            let dth = (qb.z - gth).sin().atan2((qb.z - gth).cos());
            Vector3::new(qb.x + c * dc.x - sn * dc.y - gp.x, qb.y + sn * dc.x + c * dc.y - gp.y, rg * dth)
        };
        let stop = (1e-3 * self.tol).powi(2);
        let r = if one {
            levenberg_marquardt::<2>(&mut x, &lo, &hi, l, stop, residual)
        } else {
            levenberg_marquardt::<4>(&mut x, &lo, &hi, l, stop, residual)
        };
        let qa = advance(q, &g.twist(k1, x[0]), x[1]);
        let mut fits = self.slider_fits(&qa);
        if !one {
            fits &= self.slider_fits(&advance(&qa, &g.twist(k2, x[2]), x[3]));
        }
        let t1 =
            if touch.touching && k1 == touch.face { (x[0] - touch.s).abs() / (st.slide_speed * l) } else { t_reach };
        let t2 = if one || x[3] <= 0.0 {
            0.0
        } else if k2 == k1 {
            (x[2] - x[0]).abs() / (st.slide_speed * l) + x[3] / (st.push_speed * l)
        } else {
            let nc = g.c_face.len();
            g.graph.contact_transit[c1 * nc + c2] / (st.transit_speed * l) + st.switch_time + x[3] / (st.push_speed * l)
        };
        let mut time = t1 + x[1] / (st.push_speed * l) + t2;
        if !fits || x[1] + if one { 0.0 } else { x[3] } < 1e-3 * l {
            time = f64::INFINITY; // outside the workspace, or no push at all
        }
        Plan { face: [k1, k2], s: [x[0], x[2]], u: [x[1], x[3]], time, error: r.norm() }
    }
}

/// Levenberg-Marquardt in scaled variables on the first `N` of `x`, clipped to `[lo, hi]`,
/// with forward differences; at most 8 iterations, each a step halved down to 0.1 until the
/// residual falls. Returns the residual at the final `x`.
fn levenberg_marquardt<const N: usize>(
    x: &mut [f64; 4],
    lo: &[f64; 4],
    hi: &[f64; 4],
    scale: f64,
    stop: f64,
    residual: impl Fn(&[f64; 4]) -> Vector3<f64>,
) -> Vector3<f64> {
    let mut r = residual(x);
    for _ in 0..8 {
        if r.norm_squared() < stop {
            break;
        }
        let mut jac = SMatrix::<f64, 3, N>::zeros();
        for k in 0..N {
            let h = 1e-5 * scale;
            let mut xp = *x;
            xp[k] = if x[k] + h <= hi[k] { x[k] + h } else { x[k] - h };
            jac.set_column(k, &((residual(&xp) - r) / (xp[k] - x[k])));
        }
        let js = jac * scale;
        let a = js.transpose() * js + SMatrix::<f64, N, N>::identity() * 1e-6;
        let Some(chol) = a.cholesky() else { break }; // A is symmetric positive definite
        let sol = chol.solve(&(js.transpose() * r));
        let dx: SVector<f64, N> = -sol * scale;
        let mut moved = false;
        for lam in [1.0, 0.5, 0.25, 0.1] {
            let mut xn = *x;
            for k in 0..N {
                xn[k] = (x[k] + lam * dx[k]).max(lo[k]).min(hi[k]);
            }
            let rn = residual(&xn);
            if rn.norm_squared() < r.norm_squared() {
                (*x, r) = (xn, rn);
                moved = true;
                break;
            }
        }
        if !moved {
            break;
        }
    }
    r
}
