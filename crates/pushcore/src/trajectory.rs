//! Nominal trajectories (model §4), evaluated exactly as functions of time.
//!
//! A [`Track`] gives the slider's nominal pose, forward speed and path curvature at time
//! `t`; [`nominal`] combines it with a [`Model`] into `(x*(t), u*(t))`: sticking, `f_t = 0`,
//! body twist `(v, 0, v κ)`.
//!
//! The 8-track is two tangent circles of radius `R` at speed `v`, starting at the origin
//! heading `+x`: the first lobe turns counter-clockwise about `(0, R)`, the second clockwise
//! about `(0, -R)`, each one full circle; lap time `T = 4πR/v`; it repeats.

use crate::error::SettingsError;
use crate::geometry::{positive, Shape};
use crate::model::{wrap_angle, Input, Model, State};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The nominal motion of the slider at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// `[x, y, θ]` in the world, `θ` the path tangent wrapped to `(-π, π]`.
    pub pose: Vector3<f64>,
    /// Forward speed `v` [m/s].
    pub speed: f64,
    /// Path curvature `κ` [1/m] (positive turning left).
    pub curvature: f64,
    /// `dκ/dt` [1/(m s)].
    pub curvature_rate: f64,
}

impl TrackPoint {
    /// The nominal body twist `(v, 0, v κ)`.
    pub fn twist(&self) -> Vector3<f64> {
        Vector3::new(self.speed, 0.0, self.speed * self.curvature)
    }
}

/// A smooth user path: a natural cubic spline through waypoints, parametrised by chord
/// length and travelled at constant arc-length speed (with optional accelerating and
/// decelerating ramps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathTrack {
    waypoints: Vec<[f64; 2]>,
    speed: f64,
    ramp: f64,
    #[serde(skip)]
    spline: Spline,
}

#[derive(Debug, Clone, Default, PartialEq)]
struct Spline {
    /// Knot parameters (cumulative chord length).
    knots: Vec<f64>,
    /// Per segment and axis, cubic coefficients `c0 + c1 s + c2 s² + c3 s³` in the local
    /// parameter `s = u - knot`.
    coef: Vec<[[f64; 4]; 2]>,
    /// Cumulative arc length at each knot.
    arc: Vec<f64>,
}

const GL_X: [f64; 8] = [
    -0.960_289_856_497_536_3,
    -0.796_666_477_413_626_7,
    -0.525_532_409_916_329,
    -0.183_434_642_495_649_8,
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
const GL_W: [f64; 8] = [
    0.101_228_536_290_376_3,
    0.222_381_034_453_374_5,
    0.313_706_645_877_887_3,
    0.362_683_783_378_362,
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

impl Spline {
    fn natural(pts: &[[f64; 2]]) -> Spline {
        let n = pts.len();
        let mut knots = vec![0.0; n];
        for i in 1..n {
            let (dx, dy) = (pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1]);
            knots[i] = knots[i - 1] + (dx * dx + dy * dy).sqrt();
        }
        let mut coef = vec![[[0.0; 4]; 2]; n - 1];
        for axis in 0..2 {
            let y: Vec<f64> = pts.iter().map(|p| p[axis]).collect();
            let h: Vec<f64> = (0..n - 1).map(|i| knots[i + 1] - knots[i]).collect();
            // Second derivatives m_i with m_0 = m_{n-1} = 0 (Thomas algorithm).
            let mut m = vec![0.0; n];
            if n > 2 {
                let k = n - 2;
                let (mut diag, mut rhs) = (vec![0.0; k], vec![0.0; k]);
                let mut sup = vec![0.0; k];
                for j in 0..k {
                    let i = j + 1;
                    diag[j] = 2.0 * (h[i - 1] + h[i]);
                    sup[j] = h[i];
                    rhs[j] = 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1]);
                }
                for j in 1..k {
                    let w = h[j] / diag[j - 1];
                    diag[j] -= w * sup[j - 1];
                    rhs[j] -= w * rhs[j - 1];
                }
                m[k] = rhs[k - 1] / diag[k - 1];
                for j in (0..k - 1).rev() {
                    m[j + 1] = (rhs[j] - sup[j] * m[j + 2]) / diag[j];
                }
            }
            for i in 0..n - 1 {
                let hi = h[i];
                coef[i][axis] = [
                    y[i],
                    (y[i + 1] - y[i]) / hi - hi * (2.0 * m[i] + m[i + 1]) / 6.0,
                    0.5 * m[i],
                    (m[i + 1] - m[i]) / (6.0 * hi),
                ];
            }
        }
        let mut sp = Spline { knots, coef, arc: vec![0.0; n] };
        for i in 0..n - 1 {
            let len = sp.segment_arc(i, sp.knots[i + 1] - sp.knots[i]);
            sp.arc[i + 1] = sp.arc[i] + len;
        }
        sp
    }

    /// Derivatives `[r, r', r'', r''']` of segment `i` at local parameter `s`.
    fn eval(&self, i: usize, s: f64) -> [[f64; 2]; 4] {
        let mut out = [[0.0; 2]; 4];
        for axis in 0..2 {
            let c = self.coef[i][axis];
            out[0][axis] = c[0] + s * (c[1] + s * (c[2] + s * c[3]));
            out[1][axis] = c[1] + s * (2.0 * c[2] + 3.0 * s * c[3]);
            out[2][axis] = 2.0 * c[2] + 6.0 * s * c[3];
            out[3][axis] = 6.0 * c[3];
        }
        out
    }

    fn speed_at(&self, i: usize, s: f64) -> f64 {
        let d = self.eval(i, s)[1];
        (d[0] * d[0] + d[1] * d[1]).sqrt()
    }

    /// Arc length of segment `i` from local parameter 0 to `s` (Gauss-Legendre, 2 x 8 points).
    fn segment_arc(&self, i: usize, s: f64) -> f64 {
        let mut sum = 0.0;
        for half in 0..2 {
            let (lo, hi) = (0.5 * s * half as f64, 0.5 * s * (half + 1) as f64);
            let (mid, rad) = (0.5 * (lo + hi), 0.5 * (hi - lo));
            for (x, w) in GL_X.iter().zip(GL_W) {
                sum += w * rad * self.speed_at(i, mid + rad * x);
            }
        }
        sum
    }

    fn length(&self) -> f64 {
        *self.arc.last().unwrap_or(&0.0)
    }

    /// Segment and local parameter at arc length `l` (clamped to the path), by Newton's method.
    fn locate(&self, l: f64) -> (usize, f64) {
        let l = l.clamp(0.0, self.length());
        let nseg = self.coef.len();
        let i = match self.arc.binary_search_by(|a| a.partial_cmp(&l).unwrap_or(std::cmp::Ordering::Less)) {
            Ok(k) => k.min(nseg - 1),
            Err(k) => (k.max(1) - 1).min(nseg - 1),
        };
        let target = l - self.arc[i];
        let hi = self.knots[i + 1] - self.knots[i];
        let seg_len = self.arc[i + 1] - self.arc[i];
        let mut s = if seg_len > 0.0 { hi * target / seg_len } else { 0.0 };
        for _ in 0..30 {
            let err = self.segment_arc(i, s) - target;
            let ds = err / self.speed_at(i, s).max(1e-12);
            s = (s - ds).clamp(0.0, hi);
            if ds.abs() < 1e-15 {
                break;
            }
        }
        (i, s)
    }
}

impl PathTrack {
    /// A path through `waypoints` (at least 2, consecutive points distinct) travelled at
    /// `speed`, with `ramp` seconds of constant acceleration from rest at the start and of
    /// deceleration to rest at the end (0 = start and end at full speed).
    pub fn new(waypoints: Vec<[f64; 2]>, speed: f64, ramp: f64) -> Result<Self, SettingsError> {
        positive("track.speed", speed)?;
        if !(ramp.is_finite() && ramp >= 0.0) {
            return Err(SettingsError::Invalid { name: "track.ramp", value: ramp, reason: "must be finite and >= 0" });
        }
        if waypoints.len() < 2 {
            return Err(SettingsError::Other { name: "track.waypoints", reason: "need at least 2 waypoints" });
        }
        if waypoints.iter().flatten().any(|v| !v.is_finite()) {
            return Err(SettingsError::Other { name: "track.waypoints", reason: "contain NaN or infinite values" });
        }
        if waypoints.windows(2).any(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt() < 1e-9) {
            return Err(SettingsError::Other {
                name: "track.waypoints",
                reason: "consecutive waypoints must be distinct",
            });
        }
        let spline = Spline::natural(&waypoints);
        if 2.0 * 0.5 * speed * ramp > spline.length() {
            return Err(SettingsError::Invalid {
                name: "track.ramp",
                value: ramp,
                reason: "ramps are longer than the path",
            });
        }
        Ok(Self { waypoints, speed, ramp, spline })
    }

    /// Total duration [s].
    pub fn duration(&self) -> f64 {
        self.spline.length() / self.speed + self.ramp
    }

    /// Arc length and speed at time `t` (trapezoidal speed profile).
    fn progress(&self, t: f64) -> (f64, f64, f64) {
        let (v, r, total) = (self.speed, self.ramp, self.duration());
        let t = t.clamp(0.0, total);
        if r > 0.0 && t < r {
            (0.5 * v * t * t / r, v * t / r, v / r)
        } else if r > 0.0 && t > total - r {
            let tau = total - t;
            (self.spline.length() - 0.5 * v * tau * tau / r, v * tau / r, -v / r)
        } else if t >= total {
            (self.spline.length(), 0.0, 0.0)
        } else {
            (v * (t - 0.5 * r), v, 0.0)
        }
    }

    fn point(&self, t: f64) -> TrackPoint {
        let (l, v, _) = self.progress(t);
        let (i, s) = self.spline.locate(l);
        let [r, d1, d2, d3] = self.spline.eval(i, s);
        let sp2 = d1[0] * d1[0] + d1[1] * d1[1];
        let sp = sp2.sqrt();
        let cross = d1[0] * d2[1] - d1[1] * d2[0];
        let kappa = cross / (sp2 * sp);
        let dcross = d1[0] * d3[1] - d1[1] * d3[0];
        let dot = d1[0] * d2[0] + d1[1] * d2[1];
        let dkappa_du = dcross / (sp2 * sp) - 3.0 * cross * dot / (sp2 * sp2 * sp);
        TrackPoint {
            pose: Vector3::new(r[0], r[1], d1[1].atan2(d1[0])),
            speed: v,
            curvature: kappa,
            curvature_rate: dkappa_du / sp * v,
        }
    }
}

/// A nominal trajectory for the slider.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Track {
    /// The paper's 8-shaped track.
    Eight {
        /// Lobe radius [m].
        radius: f64,
        /// Speed [m/s].
        speed: f64,
    },
    /// One circle from the origin heading `+x`, repeated.
    Circle {
        /// Radius [m].
        radius: f64,
        /// Speed [m/s].
        speed: f64,
        /// Counter-clockwise (centre `(0, R)`) or clockwise (centre `(0, -R)`).
        ccw: bool,
    },
    /// A straight line from the origin.
    Line {
        /// Speed [m/s].
        speed: f64,
        /// Direction [rad].
        heading: f64,
    },
    /// A user path.
    Path(PathTrack),
    /// One push of a goal plan (model §15), a constant body twist from a start pose.
    Push(PushArc),
}

/// One push as a nominal (model §15, "Pushes tracked by the MPC"): from `start`, the slider's
/// body moves by the constant body twist `twist` per second, the contact held at `p` on the
/// pushed face with the constant input `input = (f_n, f_t)` (sticking, `ṗ = 0`); past its
/// planned end it extrapolates. Built by [`PushArc::sticking`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushArc {
    /// The slider's pose `(x, y, θ)` at `t = 0` [m, m, rad].
    pub start: [f64; 3],
    /// The body twist `(v_x, v_y, ω)` [m/s, m/s, rad/s].
    pub twist: [f64; 3],
    /// The contact's `p` on the pushed face [m].
    pub p: f64,
    /// `(f_n, f_t)` of the point pusher (the model's force units).
    pub input: [f64; 2],
}

impl PushArc {
    /// The sticking push of `model`'s face at `p` that the goal planner plans (model §15),
    /// from `start`: the finger moves with the contact point along the face's inward normal at
    /// `speed` (body frame), the force `(f_n, f_t)` that makes the point move so. `None` when
    /// that force lies outside the friction cone (the planner then pushes at the cone's
    /// edge, where the sticking MPC's friction constraint is active on the nominal and could
    /// correct one way only), for frictionless contact, a non-positive speed or another
    /// pusher than the point pusher.
    pub fn sticking(model: &Model, start: [f64; 3], p: f64, speed: f64) -> Option<PushArc> {
        let mu = model.pusher().mu_p;
        if model.kind() != crate::model::PusherKind::Point || !(speed.is_finite() && speed > 0.0) || mu <= 0.0 {
            return None;
        }
        // The contact point's body velocity `v + ω z × r` is linear in the force `(f_n, f_t)`.
        let fr = model.contact_frame(p, 0);
        let point_velocity = |fn_: f64, ft: f64| {
            let t = model.twist(p, &[fn_, ft, 0.0]);
            [t[0] - t[2] * fr.r[1], t[1] + t[2] * fr.r[0]]
        };
        let (vn, vt) = (point_velocity(1.0, 0.0), point_velocity(0.0, 1.0));
        let proj = |v: [f64; 2], e: [f64; 2]| v[0] * e[0] + v[1] * e[1];
        // [[vn·n, vt·n], [vn·d, vt·d]] (f_n, f_t) = (speed, 0): the point moves along n.
        let (a, b, c, d) = (proj(vn, fr.n), proj(vt, fr.n), proj(vn, fr.d), proj(vt, fr.d));
        let det = a * d - b * c;
        if det.abs() <= 1e-300 {
            return None;
        }
        let (fn_, ft) = (speed * d / det, -speed * c / det);
        if !(fn_ > 0.0 && fn_.is_finite() && ft.abs() <= mu * fn_) {
            return None;
        }
        let t = model.twist(p, &[fn_, ft, 0.0]);
        Some(PushArc { start, twist: [t[0], t[1], t[2]], p, input: [fn_, ft] })
    }

    /// The slider's pose at `t`.
    pub fn pose(&self, t: f64) -> Vector3<f64> {
        let q = Vector3::from(self.start);
        let q = crate::goal::poly::advance(&q, &Vector3::from(self.twist), t);
        Vector3::new(q[0], q[1], wrap_angle(q[2]))
    }

    fn validate(&self) -> Result<(), SettingsError> {
        let all = self.start.iter().chain(&self.twist).chain(&self.input).chain(std::iter::once(&self.p));
        if all.into_iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(SettingsError::Other {
                name: "track.push",
                reason: "a push's start, twist, p and input must be finite",
            })
        }
    }
}

impl Track {
    /// The paper's 8-track (`R = 0.15`, `v = 0.05`).
    pub fn paper() -> Track {
        Track::Eight { radius: 0.15, speed: 0.05 }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), SettingsError> {
        match self {
            Track::Eight { radius, speed } | Track::Circle { radius, speed, .. } => {
                positive("track.radius", *radius)?;
                positive("track.speed", *speed)
            }
            Track::Line { speed, heading } => {
                positive("track.speed", *speed)?;
                if heading.is_finite() {
                    Ok(())
                } else {
                    Err(SettingsError::Invalid { name: "track.heading", value: *heading, reason: "must be finite" })
                }
            }
            Track::Path(p) => PathTrack::new(p.waypoints.clone(), p.speed, p.ramp).map(|_| ()),
            Track::Push(a) => a.validate(),
        }
    }

    /// Rebuilds derived data after deserialisation (the path spline) and validates.
    pub fn prepared(self) -> Result<Track, SettingsError> {
        match self {
            Track::Path(p) => Ok(Track::Path(PathTrack::new(p.waypoints, p.speed, p.ramp)?)),
            other => {
                other.validate()?;
                Ok(other)
            }
        }
    }

    /// The repeat period (lap time) of a closed track, `None` for an open one.
    pub fn period(&self) -> Option<f64> {
        match self {
            Track::Eight { radius, speed } => Some(4.0 * PI * radius / speed),
            Track::Circle { radius, speed, .. } => Some(2.0 * PI * radius / speed),
            _ => None,
        }
    }

    /// Duration of one traversal: the period, or an open track's length in time
    /// (`f64::INFINITY` for a line).
    pub fn duration(&self) -> f64 {
        match self {
            Track::Line { .. } | Track::Push(_) => f64::INFINITY,
            Track::Path(p) => p.duration(),
            _ => self.period().unwrap_or(f64::INFINITY),
        }
    }

    /// The nominal motion at time `t`.
    pub fn point(&self, t: f64) -> TrackPoint {
        match self {
            Track::Eight { radius, speed } => {
                let period = 4.0 * PI * radius / speed;
                let tau = t.rem_euclid(period);
                let (phi, ccw) = if tau < 0.5 * period {
                    (speed * tau / radius, true)
                } else {
                    (speed * (tau - 0.5 * period) / radius, false)
                };
                circle_point(*radius, *speed, phi, ccw)
            }
            Track::Circle { radius, speed, ccw } => {
                let period = 2.0 * PI * radius / speed;
                circle_point(*radius, *speed, speed * t.rem_euclid(period) / radius, *ccw)
            }
            Track::Line { speed, heading } => {
                let (s, c) = heading.sin_cos();
                TrackPoint {
                    pose: Vector3::new(speed * t * c, speed * t * s, wrap_angle(*heading)),
                    speed: *speed,
                    curvature: 0.0,
                    curvature_rate: 0.0,
                }
            }
            Track::Path(p) => p.point(t),
            Track::Push(a) => {
                // The body's pose (not a path tangent: a push may move the body sideways).
                let speed = a.twist[0].hypot(a.twist[1]);
                let curvature = if speed > 0.0 { a.twist[2] / speed } else { 0.0 };
                TrackPoint { pose: a.pose(t), speed, curvature, curvature_rate: 0.0 }
            }
        }
    }
}

fn circle_point(radius: f64, speed: f64, phi: f64, ccw: bool) -> TrackPoint {
    let sign = if ccw { 1.0 } else { -1.0 };
    TrackPoint {
        pose: Vector3::new(radius * phi.sin(), sign * radius * (1.0 - phi.cos()), wrap_angle(sign * phi)),
        speed,
        curvature: sign / radius,
        curvature_rate: 0.0,
    }
}

/// `(x*(t), u*(t))` for `model` on `track`.
pub fn nominal(model: &Model, track: &Track, t: f64) -> (State, Input) {
    if let Track::Push(a) = track {
        let q = a.pose(t);
        let mut u = [0.0; crate::model::MAX_NU];
        u[0] = a.input[0];
        u[1] = a.input[1];
        return (State::new(q[0], q[1], q[2], a.p), u);
    }
    let tp = track.point(t);
    let (p, u) = model.nominal_input(tp.speed, tp.curvature, tp.curvature_rate);
    let mut theta = tp.pose[2];
    if model.slider().curved() || model.slider().shape() == Shape::Polygon {
        // The disk's nominal slides sideways at β from its body x (model §11); a polygon's
        // moves along its pushed face's normal (model §14).
        theta = wrap_angle(theta + model.nominal_heading_offset(tp.speed, tp.curvature));
    }
    (State::new(tp.pose[0], tp.pose[1], theta, p), u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PusherKind;
    use approx::assert_relative_eq;

    fn check_derivative(model: &Model, track: &Track, t: f64) {
        let (x, u) = nominal(model, track, t);
        let f = model.f(&x, &u);
        let h = 1e-5;
        let (xp, _) = nominal(model, track, t + h);
        let (xm, _) = nominal(model, track, t - h);
        let mut d = (xp - xm) / (2.0 * h);
        d[2] = wrap_angle(xp[2] - xm[2]) / (2.0 * h);
        assert!((f - d).amax() < 1e-9, "t = {t}: f = {f}, dx*/dt = {d}");
    }

    #[test]
    fn eight_track_is_consistent_with_the_dynamics() {
        let track = Track::paper();
        let period = track.period().unwrap();
        assert_relative_eq!(period, 37.699_111_843, epsilon = 1e-8);
        for m in [Model::paper(PusherKind::Point), Model::paper(PusherKind::Line), Model::disk()] {
            for k in 1..40 {
                let t = period * k as f64 / 40.0 + 1e-3;
                check_derivative(&m, &track, t);
            }
        }
    }

    #[test]
    fn eight_track_geometry() {
        let track = Track::paper();
        let t = track.period().unwrap();
        let p0 = track.point(0.0).pose;
        assert_relative_eq!(p0, Vector3::zeros(), epsilon = 1e-15);
        let q = track.point(t / 8.0).pose; // quarter of the first lobe: (R, R), heading π/2
        assert_relative_eq!(q, Vector3::new(0.15, 0.15, PI / 2.0), epsilon = 1e-12);
        let q = track.point(5.0 * t / 8.0).pose; // quarter of the second lobe: (R, -R), -π/2
        assert_relative_eq!(q, Vector3::new(0.15, -0.15, -PI / 2.0), epsilon = 1e-12);
        let (xs, _) = nominal(&Model::paper(PusherKind::Point), &track, 1.0);
        assert_relative_eq!(xs[3], -0.007_904_6, epsilon = 5e-8);
        let (xs, _) = nominal(&Model::paper(PusherKind::Point), &track, 0.75 * t);
        assert_relative_eq!(xs[3], 0.007_904_6, epsilon = 5e-8);
    }

    #[test]
    fn path_track_is_consistent_with_the_dynamics() {
        let pts = vec![[0.0, 0.0], [0.1, 0.02], [0.2, 0.05], [0.3, 0.03], [0.4, -0.02]];
        let track = Track::Path(PathTrack::new(pts, 0.05, 0.0).unwrap());
        let m = Model::paper(PusherKind::Point);
        for k in 1..20 {
            let t = track.duration() * k as f64 / 21.0;
            let (x, u) = nominal(&m, &track, t);
            let f = m.f(&x, &u);
            let h = 1e-4;
            let (xp, _) = nominal(&m, &track, t + h);
            let (xm, _) = nominal(&m, &track, t - h);
            let d = (xp - xm) / (2.0 * h);
            assert!((f - d).amax() < 1e-6, "t = {t}: {f} vs {d}");
        }
        let end = track.point(track.duration() + 1.0).pose;
        assert_relative_eq!(end[0], 0.4, epsilon = 1e-9);
        assert_relative_eq!(end[1], -0.02, epsilon = 1e-9);
    }

    #[test]
    fn straight_and_circle() {
        let m = Model::paper(PusherKind::Line);
        for track in [Track::Line { speed: 0.05, heading: 0.3 }, Track::Circle { radius: 0.2, speed: 0.04, ccw: false }]
        {
            for k in 0..10 {
                check_derivative(&m, &track, 0.7 * k as f64 + 0.1);
            }
        }
    }

    #[test]
    fn bad_tracks_are_rejected() {
        assert!(Track::Eight { radius: -1.0, speed: 0.05 }.validate().is_err());
        assert!(Track::Line { speed: f64::NAN, heading: 0.0 }.validate().is_err());
        assert!(PathTrack::new(vec![[0.0, 0.0]], 0.05, 0.0).is_err());
        assert!(PathTrack::new(vec![[0.0, 0.0], [0.0, 0.0]], 0.05, 0.0).is_err());
    }
}
