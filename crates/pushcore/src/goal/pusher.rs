//! [`GoalPusher`]: the task (a goal pose, the workspace, the finger's box), its plans and the
//! finger's reference at the next sample.

use super::geometry::PushGeometry;
use super::poly::{advance, Pose, V2};
use super::transit::Scratch;
use crate::error::{check_vec, PlanError, SettingsError};

/// Two pushes: `face`, `s` (the arc length on it) and `u` (the finger's normal travel) each,
/// and what the plan costs: `time` [s] and `error`, the residual RMS point distance. A plan
/// with `u[1] == 0` is one push.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// The faces of the two pushes.
    pub face: [usize; 2],
    /// The contacts' arc lengths on their faces (from the face's first vertex).
    pub s: [f64; 2],
    /// The finger's normal travel of each push.
    pub u: [f64; 2],
    /// The plan's time [s] (infinite: a fallback push, re-planned from where it ends).
    pub time: f64,
    /// The residual pose error (RMS point distance) at the plan's end.
    pub error: f64,
}

/// What the finger is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Moving around the slider to the next push's face.
    Transit,
    /// Pushing (or sliding along the face to the push's contact point).
    Push,
    /// At the goal, within the tolerance: the finger keeps off the slider.
    Done,
}

impl Phase {
    /// `"transit"`, `"push"` or `"done"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Transit => "transit",
            Phase::Push => "push",
            Phase::Done => "done",
        }
    }
}

/// The finger's reference at the next sample (world frame), and the plan it follows; the
/// transit's path is [`GoalPusher::path`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// The finger's position at the next sample.
    pub position: [f64; 2],
    /// The finger's velocity there.
    pub velocity: [f64; 2],
    /// What the finger is doing.
    pub phase: Phase,
    /// The plan (none when done).
    pub plan: Option<Plan>,
    /// The push the finger presses in now (`None` in transit, when done, while it slides to
    /// the push's contact point, and over a push's last sample).
    pub push: Option<Pressing>,
}

/// A push under way: its face, the contact's arc length on it, the finger's normal speed and
/// the normal travel left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pressing {
    /// The face pushed (the planner's numbering, [`PushGeometry::face_vertices`]).
    pub face: usize,
    /// The contact's arc length on the face, from its first vertex.
    pub s: f64,
    /// The finger's speed along the face's inward normal.
    pub speed: f64,
    /// The normal travel left in this push.
    pub left: f64,
}

/// Where the finger is relative to the slider, for the plan's first reach.
#[derive(Debug, Clone, Copy)]
pub(super) struct Touch {
    pub(super) touching: bool,
    pub(super) face: usize,
    pub(super) s: f64,
}

/// Pushes a slider to a goal pose: plans at every call (model §15) and gives the finger's
/// reference at the next sample. Its scratch is allocated at construction: a step allocates
/// nothing.
#[derive(Debug, Clone)]
pub struct GoalPusher {
    pub(super) geom: PushGeometry,
    pub(super) dt: f64,
    /// `L`, the slider's size.
    pub(super) l: f64,
    /// The stop tolerance (RMS point distance).
    pub(super) tol: f64,
    pub(super) workspace: Option<[f64; 4]>,
    pub(super) finger_box: Option<[f64; 4]>,
    /// The goal pose of the limit surface's centre.
    pub(super) q_goal: Pose,
    /// How far beyond the workspace the slider may be (no deeper out than at the plan's start).
    pub(super) allowance: f64,
    /// Push lengths: 0, then geometric from `0.002 L` to `4 L`.
    pub(super) u_grid: Vec<f64>,
    /// Per (contact, length) backwards from the goal: the centroid's world position, cos θ,
    /// sin θ of the pose one push before the goal.
    pub(super) pre_feat: Vec<[f64; 4]>,
    /// The second push's time (infinite: that pose leaves the workspace or the finger's box).
    pub(super) pre_time: Vec<f64>,
    /// `nc × nc`: between a first push on contact a and a second on contact b.
    pub(super) between: Vec<f64>,
    pub(super) plan: Option<Plan>,
    pub(super) since_search: usize,
    pub(super) done: bool,
    /// Where the transit starts (outline frame) and whether the finger leaves a face first.
    pub(super) start: V2,
    pub(super) escaping: bool,
    pub(super) w: Work,
    /// The last transit's path, world frame.
    pub(super) path: Vec<V2>,
}

/// The preallocated scratch of a plan.
#[derive(Debug, Clone)]
pub(super) struct Work {
    pub(super) transit: Scratch,
    pub(super) route: Vec<V2>,
    pub(super) allowed: Vec<bool>,
    pub(super) has_box: bool,
    pub(super) t_reach: Vec<f64>,
    pub(super) q1: Vec<Pose>,
    pub(super) time1: Vec<f64>,
    pub(super) row_best: Vec<f64>,
    pub(super) col: Vec<usize>,
    pub(super) rows: Vec<usize>,
}

impl Work {
    /// Scratch for `n` transit nodes, `nc` contacts, `m` first pushes and `k` candidates.
    fn new(n: usize, nc: usize, m: usize, k: usize) -> Self {
        Self {
            transit: Scratch::with_nodes(n),
            route: Vec::with_capacity(n + 2),
            allowed: Vec::with_capacity(n),
            has_box: false,
            t_reach: Vec::with_capacity(nc),
            q1: Vec::with_capacity(m),
            time1: Vec::with_capacity(m),
            row_best: Vec::with_capacity(m),
            col: Vec::with_capacity(m),
            rows: Vec::with_capacity(k + 1),
        }
    }
}

fn bad(name: &'static str, reason: &'static str) -> SettingsError {
    SettingsError::Other { name, reason }
}

impl GoalPusher {
    /// The task: `goal` the outline frame's pose `(x, y, θ)`, `dt` the control period [s],
    /// `workspace` `(x_min, y_min, x_max, y_max)` the slider must stay within (walls),
    /// `finger_box` the same for the finger's centre (what the robot reaches), `tolerance`
    /// the pose error that ends the task (default: the settings' `tolerance` times `L`).
    ///
    /// A goal that puts the slider outside the workspace is refused.
    pub fn new(
        geometry: PushGeometry,
        goal: [f64; 3],
        dt: f64,
        workspace: Option<[f64; 4]>,
        finger_box: Option<[f64; 4]>,
        tolerance: Option<f64>,
    ) -> Result<Self, SettingsError> {
        if goal.iter().any(|x| !x.is_finite()) {
            return Err(bad("goal.goal", "the goal pose must be 3 finite numbers"));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SettingsError::Invalid { name: "goal.dt", value: dt, reason: "must be > 0" });
        }
        for (name, b) in [("goal.workspace", workspace), ("goal.finger_box", finger_box)] {
            if let Some(b) = b {
                if b.iter().any(|x| x.is_nan()) || !(b[0] < b[2] && b[1] < b[3]) {
                    return Err(bad(name, "a box must be (x_min, y_min, x_max, y_max) with min < max"));
                }
            }
        }
        if let Some(t) = tolerance {
            if !(t.is_finite() && t > 0.0) {
                return Err(SettingsError::Invalid { name: "goal.tolerance", value: t, reason: "must be > 0" });
            }
        }
        let st = geometry.settings;
        let l = geometry.size;
        let q_goal = geometry.to_centre(&Pose::from(goal));
        let nc = geometry.c_face.len();
        let nu = st.lengths - 1;
        let n_nodes = geometry.graph.nodes.len();
        let (a, b) = (0.002 * l, 4.0 * l);
        let u_grid: Vec<f64> = std::iter::once(0.0)
            .chain((0..nu).map(|i| {
                if i == 0 {
                    a
                } else if i + 1 == nu {
                    b
                } else {
                    a * (b / a).powf(i as f64 / (nu - 1).max(1) as f64)
                }
            }))
            .collect();
        let mut me = Self {
            tol: tolerance.unwrap_or(st.tolerance * l),
            geom: geometry,
            dt,
            l,
            workspace,
            finger_box,
            q_goal,
            allowance: 0.0,
            u_grid,
            pre_feat: Vec::with_capacity(nc * nu),
            pre_time: Vec::with_capacity(nc * nu),
            between: Vec::with_capacity(nc * nc),
            plan: None,
            since_search: 0,
            done: false,
            start: V2::zeros(),
            escaping: false,
            w: Work::new(n_nodes, nc, nc * nu, st.candidates),
            path: Vec::with_capacity(n_nodes + 3),
        };
        if me.workspace.is_some() && !me.slider_fits(&q_goal) {
            return Err(bad("goal.goal", "the goal pose puts the slider outside the workspace"));
        }
        // Poses one push away from the goal (its backward arcs).
        let g = &me.geom;
        for c in 0..nc {
            for j in 0..nu {
                let u = me.u_grid[1 + j];
                let p = advance(&q_goal, &(-g.c_twist[c]), u);
                let cen = g.world(&p, g.centroid);
                me.pre_feat.push([cen.x, cen.y, p.z.cos(), p.z.sin()]);
                let ok = me.slider_fits(&p) && me.finger_fits(&p, c);
                me.pre_time.push(if ok { u / (st.push_speed * l) } else { f64::INFINITY });
            }
        }
        // A slide on one face, or a transit (and its switch time) between two.
        for a in 0..nc {
            for b in 0..nc {
                me.between.push(if g.c_face[a] == g.c_face[b] {
                    (g.c_s[a] - g.c_s[b]).abs() / (st.slide_speed * l)
                } else {
                    g.graph.contact_transit[a * nc + b] / (st.transit_speed * l) + st.switch_time
                });
            }
        }
        Ok(me)
    }

    /// The slider as the planner sees it.
    pub fn geometry(&self) -> &PushGeometry {
        &self.geom
    }

    /// The stop tolerance (RMS point distance, the caller's units).
    pub fn tolerance(&self) -> f64 {
        self.tol
    }

    /// The last plan, if any.
    pub fn last_plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }

    /// The last step's transit path (world frame; empty unless it was a transit).
    pub fn path(&self) -> impl ExactSizeIterator<Item = [f64; 2]> + '_ {
        self.path.iter().map(|p| [p.x, p.y])
    }

    /// The RMS distance of the slider's points from their goal positions, the slider at the
    /// outline frame's pose `pose`.
    pub fn error(&self, pose: [f64; 3]) -> f64 {
        let q = self.geom.to_centre(&Pose::from(pose));
        self.geom.error2(&q, &self.q_goal).max(0.0).sqrt()
    }

    // -- feasibility in the workspace

    /// How far the slider at centre pose `q` reaches beyond the workspace (0 inside).
    pub(super) fn violation(&self, q: &Pose) -> f64 {
        let Some([x0, y0, x1, y1]) = self.workspace else { return 0.0 };
        let g = &self.geom;
        g.vertices.iter().fold(0.0f64, |m, v| {
            let p = g.world(q, *v);
            m.max(x0 - p.x).max(y0 - p.y).max(p.x - x1).max(p.y - y1)
        })
    }

    /// Inside the workspace, or (a slider that starts against a wall) no deeper out than now.
    pub(super) fn slider_fits(&self, q: &Pose) -> bool {
        self.violation(q) <= self.allowance
    }

    /// Whether contact `c`'s pre-contact point is in the finger's box, the slider at `q`.
    pub(super) fn finger_fits(&self, q: &Pose, c: usize) -> bool {
        let Some(b) = self.finger_box else { return true };
        in_box(&b, self.geom.world(q, self.geom.c_pre[c]))
    }

    /// Which transit nodes are in the finger's box, the slider at `q`.
    pub(super) fn update_allowed(&mut self, q: &Pose) {
        self.w.allowed.clear();
        self.w.has_box = self.finger_box.is_some();
        if let Some(b) = self.finger_box {
            let g = &self.geom;
            self.w.allowed.extend(g.graph.nodes.iter().map(|p| in_box(&b, g.world(q, *p))));
        }
    }

    // -- the finger's reference

    /// Plans from the measured `pose` (the outline frame's, world) and the finger's position,
    /// and returns the finger's reference at the next sample.
    pub fn step(&mut self, pose: [f64; 3], finger: [f64; 2]) -> Result<Reference, PlanError> {
        check_vec("goal.pose", &pose, 3)?;
        check_vec("goal.finger", &finger, 2)?;
        let finger = V2::new(finger[0], finger[1]);
        let q = self.geom.to_centre(&Pose::from(pose));
        let f_body = self.geom.body(&q, finger);
        let (clear, f_face, _) = self.geom.clearance_of(f_body);
        let (st, l, dt) = (self.geom.settings, self.l, self.dt);
        let err = self.geom.error2(&q, &self.q_goal).max(0.0).sqrt();
        self.path.clear();
        if err <= self.tol || self.done {
            self.done = err <= 2.0 * self.tol; // leave the goal only if pushed well away
            let g = &self.geom;
            let away = if clear > st.margin * l {
                finger
            } else {
                g.world(&q, f_body + (st.gap * l - clear) * g.normal_out[f_face])
            };
            return Ok(reference(away, V2::zeros(), Phase::Done, None));
        }
        let plan = self.plan_at(&q, f_body)?;
        let (k1, s1, u1) = (plan.face[0], plan.s[0], plan.u[0]);
        let g = &self.geom;
        // The finger against the first push's face: its arc length there and its gap.
        let rel = f_body - g.vertices[k1];
        let s_k = rel.dot(&g.tangent[k1]);
        let h_k = rel.dot(&g.normal_out[k1]) - g.radius;
        let on_face =
            (0.0..=g.face_length[k1]).contains(&s_k) && -(0.5 * g.radius).max(0.02 * l) < h_k && h_k < 1.5 * st.gap * l;
        if on_face && (h_k < 0.02 * l || (s_k - s1).abs() < 0.05 * l) {
            let (f_s, clear) = (s_k, h_k);
            // Push: slide towards s1 while pressing along the normal; slow for a one-push
            // plan's last length.
            let mut v_n = st.push_speed * l;
            if plan.u[1] == 0.0 {
                v_n = v_n.min((st.approach_speed * l).max(u1 / (3.0 * dt)));
            }
            let mut du = u1.min(v_n * dt);
            let ds = (s1 - f_s).clamp(-st.slide_speed * l * dt, st.slide_speed * l * dt);
            let s_next = f_s + ds;
            let gap = clear.max(0.0);
            if (s1 - f_s).abs() > 0.03 * l {
                du = 0.0; // slide first, without pushing, to where the push starts
            }
            let q_next = advance(&q, &g.twist(k1, s_next), (du - gap).max(0.0));
            // A finger that presses into a soft contact keeps its depth (the plant's
            // compliance is not the slider's motion).
            let depth = clear.min(0.0);
            let target = g.finger_point(k1, s_next) + ((gap - du).max(0.0) + depth) * g.normal_out[k1];
            let p = g.world(&q_next, target);
            // At rest at the push's end, so that the next transit does not start into the face.
            let pressing = 0.0 < du && du < u1 - 1e-9 * l;
            let v = if pressing { (p - finger) / dt } else { V2::zeros() };
            let mut r = reference(p, v, Phase::Push, Some(plan));
            if pressing {
                r.push = Some(Pressing { face: k1, s: s_next, speed: v_n, left: u1 });
            }
            return Ok(r);
        }
        // Transit to the first push's pre-contact point, around the slider.
        let pre = g.finger_point(k1, s1) + st.gap * l * g.normal_out[k1];
        self.update_allowed(&q);
        let allowed = self.w.has_box.then_some(&self.w.allowed[..]);
        let g = &self.geom;
        g.transit_path(self.start, pre, allowed, &mut self.w.transit, &mut self.w.route);
        if self.escaping {
            // Leave the face first, along its normal, and stop there: the finger may still
            // be moving into the face from a push.
            self.path.push(g.world(&q, f_body));
            self.path.extend(self.w.route.iter().map(|p| g.world(&q, *p)));
            return Ok(reference(self.path[1], V2::zeros(), Phase::Transit, Some(plan)));
        }
        self.path.extend(self.w.route.iter().map(|p| g.world(&q, *p)));
        let (p, v) = along(&self.path, finger, st.transit_speed * l, dt);
        Ok(reference(p, v, Phase::Transit, Some(plan)))
    }
}

fn in_box(b: &[f64; 4], p: V2) -> bool {
    p.x >= b[0] && p.x <= b[2] && p.y >= b[1] && p.y <= b[3]
}

fn reference(p: V2, v: V2, phase: Phase, plan: Option<Plan>) -> Reference {
    Reference { position: [p.x, p.y], velocity: [v.x, v.y], phase, plan, push: None }
}

/// The point one step further along the polyline from the finger at `here` (near its start),
/// and the velocity there (slowing to stop at its end).
fn along(path: &[V2], here: V2, speed: f64, dt: f64) -> (V2, V2) {
    let np = path.len().max(1);
    let pt = |i: usize| if i == 0 { here } else { path[i] };
    let total: f64 = (1..np).map(|i| (pt(i) - pt(i - 1)).norm()).sum();
    // Decelerate over the last stretch (a critically damped finger stops in about 2 steps).
    let step = (speed * dt).min(total).min((0.4 * total).max(0.0));
    let mut left = step;
    for i in 1..np {
        let (a, b) = (pt(i - 1), pt(i));
        let len = (b - a).norm();
        if left <= len || i == np - 1 {
            let d = if len > 0.0 { (b - a) / len } else { V2::zeros() };
            let p = a + left.min(len) * d;
            let remaining = total - step;
            let v = if remaining > 0.0 { d * speed.min(remaining / (2.0 * dt)) } else { V2::zeros() };
            return (p, v);
        }
        left -= len;
    }
    (pt(np - 1), V2::zeros())
}
