//! The slider as the planner sees it ([`PushGeometry`]): its outline, the limit surface's
//! centre and length, the round finger, the push twist of a contact and the sampled contacts.

use super::poly::{cross, inside, linspace, merge_collinear, seg_dist, Pose, V2};
use super::settings::Settings;
use crate::error::SettingsError;

/// The slider's outline, its limit surface and the round finger, in the outline's frame (the
/// frame its poses are given in), with the contacts the planner samples and the finger's
/// transit graph around it (see `transit.rs`).
#[derive(Debug, Clone)]
pub struct PushGeometry {
    pub(super) settings: Settings,
    /// Counter-clockwise, collinear vertices merged.
    pub(super) vertices: Vec<V2>,
    pub(super) centre: V2,
    pub(super) c2: f64,
    pub(super) radius: f64,
    pub(super) mu: f64,
    /// `L`: the largest distance of a vertex from the centre.
    pub(super) size: f64,
    pub(super) area: f64,
    pub(super) centroid: V2,
    /// The polar second moment of the area about its centroid, over the area.
    pub(super) gyration2: f64,
    pub(super) face_length: Vec<f64>,
    pub(super) tangent: Vec<V2>,
    pub(super) normal_out: Vec<V2>,
    /// At vertex `k` (between faces `k - 1` and `k`).
    pub(super) convex: Vec<bool>,
    /// The longest run of each face's arc lengths the finger touches alone.
    pub(super) face_interval: Vec<Option<(f64, f64)>>,
    /// The sampled contacts: face, arc length, twist, finger centre, pre-contact point.
    pub(super) c_face: Vec<usize>,
    pub(super) c_s: Vec<f64>,
    pub(super) c_twist: Vec<Pose>,
    pub(super) c_pre: Vec<V2>,
    pub(super) graph: super::transit::Graph,
}

impl PushGeometry {
    /// The slider: `vertices` a simple polygon (either orientation) in the frame of its poses,
    /// `centre` the centre of the limit surface (of mass, or gravity) in that frame, `c` the
    /// limit surface's length (`sqrt(I / m)` for a body whose friction is its mass matrix),
    /// `radius` the finger's, `mu` the finger-slider friction (0: pushes along the normal).
    pub fn new(
        vertices: &[[f64; 2]],
        centre: [f64; 2],
        c: f64,
        radius: f64,
        mu: f64,
        settings: Settings,
    ) -> Result<Self, SettingsError> {
        settings.validate()?;
        if vertices.len() < 3 || vertices.iter().flatten().any(|x| !x.is_finite()) {
            return Err(SettingsError::Other {
                name: "goal.vertices",
                reason: "vertices must be N >= 3 points of finite numbers",
            });
        }
        if centre.iter().any(|x| !x.is_finite()) {
            return Err(SettingsError::Other { name: "goal.centre", reason: "the centre must be 2 finite numbers" });
        }
        if !(c.is_finite() && c > 0.0) {
            return Err(SettingsError::Invalid { name: "goal.c", value: c, reason: "c must be > 0" });
        }
        if !(radius.is_finite() && radius >= 0.0) {
            return Err(SettingsError::Invalid { name: "goal.radius", value: radius, reason: "radius must be >= 0" });
        }
        if !(mu.is_finite() && mu >= 0.0) {
            return Err(SettingsError::Invalid { name: "goal.mu", value: mu, reason: "the finger's mu must be >= 0" });
        }
        let mut v: Vec<V2> = vertices.iter().map(|p| V2::new(p[0], p[1])).collect();
        let n = v.len();
        let area2: f64 = (0..n).map(|i| cross(v[i], v[(i + 1) % n])).sum();
        if area2.abs() < 1e-12 {
            return Err(SettingsError::Other { name: "goal.vertices", reason: "the outline has no area" });
        }
        if area2 < 0.0 {
            v.reverse();
        }
        let v = merge_collinear(&v);
        let centre = V2::new(centre[0], centre[1]);
        if !inside(centre, &v) {
            return Err(SettingsError::Other { name: "goal.centre", reason: "the centre lies outside the outline" });
        }
        let n = v.len();
        let size = v.iter().map(|p| (p - centre).norm()).fold(0.0, f64::max);
        let (mut area, mut cen, mut j0) = (0.0, V2::zeros(), 0.0);
        for i in 0..n {
            let (a, b) = (v[i], v[(i + 1) % n]);
            let cr = cross(a, b);
            area += 0.5 * cr;
            cen += (a + b) * cr;
            j0 += cr * (a.x * a.x + a.x * b.x + b.x * b.x + a.y * a.y + a.y * b.y + b.y * b.y);
        }
        let centroid = cen / (6.0 * area);
        let gyration2 = j0 / 12.0 / area - centroid.dot(&centroid);
        let face_length: Vec<f64> = (0..n).map(|i| (v[(i + 1) % n] - v[i]).norm()).collect();
        let tangent: Vec<V2> = (0..n).map(|i| (v[(i + 1) % n] - v[i]) / face_length[i]).collect();
        let normal_out: Vec<V2> = tangent.iter().map(|t| V2::new(t.y, -t.x)).collect();
        let convex = (0..n).map(|k| cross(tangent[(k + n - 1) % n], tangent[k]) > 0.0).collect();
        let mut g = Self {
            settings,
            vertices: v,
            centre,
            c2: c * c,
            radius,
            mu,
            size,
            area,
            centroid,
            gyration2,
            face_length,
            tangent,
            normal_out,
            convex,
            face_interval: Vec::new(),
            c_face: Vec::new(),
            c_s: Vec::new(),
            c_twist: Vec::new(),
            c_pre: Vec::new(),
            graph: Default::default(),
        };
        g.sample_contacts()?;
        g.graph = super::transit::Graph::build(&g);
        Ok(g)
    }

    /// Face `k`'s first and second vertex (outline frame; `k < n_faces()`).
    pub fn face_vertices(&self, k: usize) -> ([f64; 2], [f64; 2]) {
        let (a, b) = (self.vertices[k], self.vertices[(k + 1) % self.vertices.len()]);
        ([a.x, a.y], [b.x, b.y])
    }

    /// The number of faces (vertices of the merged outline).
    pub fn n_faces(&self) -> usize {
        self.vertices.len()
    }

    /// The outline's vertices, counter-clockwise, in the frame of the poses.
    pub fn vertices(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.vertices.iter().map(|p| [p.x, p.y])
    }

    /// The slider's size `L` (the largest distance of a vertex from the centre).
    pub fn size(&self) -> f64 {
        self.size
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The outline's area.
    pub fn area(&self) -> f64 {
        self.area
    }

    /// The polar second moment of the area about its centroid, over the area (`ρ²`).
    pub fn gyration2(&self) -> f64 {
        self.gyration2
    }

    /// The sampled contacts `(face, arc length)`.
    pub fn contacts(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.c_face.iter().copied().zip(self.c_s.iter().copied())
    }

    /// Whether the finger can touch face `k` at arc length `s` alone (the circle clears the
    /// other faces; at an inner corner by the clearance).
    fn feasible(&self, k: usize, s: f64) -> bool {
        let n = self.n_faces();
        let need_far = self.radius + self.settings.clearance * self.size;
        let centre = self.vertices[k] + s * self.tangent[k] + self.radius * self.normal_out[k];
        (0..n).filter(|&j| j != k).all(|j| {
            let d = seg_dist(centre, self.vertices[j], self.vertices[(j + 1) % n]);
            let shared_convex =
                (j == (k + n - 1) % n && self.convex[k]) || (j == (k + 1) % n && self.convex[(k + 1) % n]);
            d >= if shared_convex { self.radius - 1e-9 } else { need_far }
        })
    }

    fn sample_contacts(&mut self) -> Result<(), SettingsError> {
        let (st, l) = (self.settings, self.size);
        for k in 0..self.n_faces() {
            let (lo, hi) = (st.end_margin * l, self.face_length[k] - st.end_margin * l);
            if hi <= lo {
                self.face_interval.push(None);
                continue;
            }
            let m = 3usize.max(((hi - lo) / (0.005 * l)).ceil() as usize + 1);
            // The longest run of feasible samples.
            let (mut best, mut best_span, mut run) = (None, -1.0, None);
            let mut prev = lo;
            for (i, s) in linspace(lo, hi, m).chain([f64::NAN]).enumerate() {
                let good = i < m && self.feasible(k, s);
                match (good, run) {
                    (true, None) => run = Some(s),
                    (false, Some(start)) => {
                        if prev - start > best_span {
                            best = Some((start, prev));
                            best_span = prev - start;
                        }
                        run = None;
                    }
                    _ => {}
                }
                prev = s;
            }
            self.face_interval.push(best);
            let Some((lo, hi)) = best else { continue };
            let n_s = if hi - lo < 1e-9 {
                1
            } else {
                2usize.max(st.samples.min(((hi - lo) / (0.06 * l)).ceil() as usize + 1))
            };
            let mut s_k: Vec<f64> = if n_s > 1 { linspace(lo, hi, n_s).collect() } else { vec![lo] };
            if let Some(s0) = self.zero_moment(k) {
                if lo <= s0 && s0 <= hi && s_k.iter().map(|x| (s0 - x).abs()).fold(f64::INFINITY, f64::min) > 0.01 * l {
                    s_k.push(s0);
                }
            }
            for s in s_k {
                self.c_face.push(k);
                self.c_s.push(s);
                self.c_twist.push(self.twist(k, s));
                self.c_pre.push(self.finger_point(k, s) + st.gap * l * self.normal_out[k]);
            }
        }
        if self.c_face.is_empty() {
            return Err(SettingsError::Other {
                name: "goal.radius",
                reason: "the finger touches no face of this outline alone (too large a radius)",
            });
        }
        Ok(())
    }

    /// The arc length on face `k` whose normal passes through the centre, if any.
    fn zero_moment(&self, k: usize) -> Option<f64> {
        let n = -self.normal_out[k];
        let (a, t) = (self.vertices[k] - self.centre, self.tangent[k]);
        let den = cross(t, n);
        (den.abs() >= 1e-12).then(|| -cross(a, n) / den)
    }

    /// The point of face `k` at arc length `s` (outline frame).
    pub(super) fn contact_point(&self, k: usize, s: f64) -> V2 {
        self.vertices[k] + s * self.tangent[k]
    }

    /// The finger's centre when it touches face `k` at `s` (outline frame).
    pub(super) fn finger_point(&self, k: usize, s: f64) -> V2 {
        self.contact_point(k, s) + self.radius * self.normal_out[k]
    }

    /// The slider's body twist about the centre per unit normal travel of the finger on face
    /// `k` at arc length `s`, the finger following the contact point (model §15).
    ///
    /// With `J = z × r = (-r_y, r_x)` and `A = I + J Jᵀ / c²`, the force that makes the contact
    /// point move with the finger along the inward normal `n` is `f = A⁻¹ n = n - J (J·n) /
    /// (c² + |J|²)` (sticking); outside the friction cone (`|f·t| > μ f·n`) the cone's edge
    /// `n ± μ t` is the force (sliding). The twist is `k (f, J·f / c²)` with `k = 1 / (f·n +
    /// (J·f)(J·n) / c²)`, so that the contact point's normal velocity is the finger's.
    pub fn twist(&self, k: usize, s: f64) -> Pose {
        let (t, n) = (self.tangent[k], -self.normal_out[k]);
        let r = self.contact_point(k, s) - self.centre;
        let j = V2::new(-r.y, r.x);
        let jn = j.dot(&n);
        let mut f = n - j * (jn / (self.c2 + j.norm_squared()));
        let (fn_, ft) = (f.dot(&n), f.dot(&t));
        if ft.abs() > self.mu * fn_ {
            f = n + (if ft > 0.0 { self.mu } else { -self.mu }) * t;
        }
        let jf = j.dot(&f);
        let gain = 1.0 / (f.dot(&n) + jf * jn / self.c2);
        Pose::new(gain * f.x, gain * f.y, gain * jf / self.c2)
    }

    /// The frictionless twist in closed form: `(n, (r × n) / c²) / (1 + (r × n)² / c²)`.
    pub fn twist_frictionless(&self, k: usize, s: f64) -> Pose {
        let n = -self.normal_out[k];
        let r = self.contact_point(k, s) - self.centre;
        let m = cross(r, n);
        let lam = 1.0 / (1.0 + m * m / self.c2);
        Pose::new(lam * n.x, lam * n.y, lam * m / self.c2)
    }

    // -- poses: the outline frame's (x, y, θ) and the centre's

    /// The pose of the limit surface's centre, the outline frame at `pose`.
    pub fn to_centre(&self, pose: &Pose) -> Pose {
        let (s, c) = pose.z.sin_cos();
        let (cx, cy) = (self.centre.x, self.centre.y);
        Pose::new(pose.x + c * cx - s * cy, pose.y + s * cx + c * cy, pose.z)
    }

    /// The outline frame's pose of the centre's pose `q`.
    pub fn from_centre(&self, q: &Pose) -> Pose {
        let (s, c) = q.z.sin_cos();
        let (cx, cy) = (self.centre.x, self.centre.y);
        Pose::new(q.x - c * cx + s * cy, q.y - s * cx - c * cy, q.z)
    }

    /// The outline-frame point `p` in the world, the slider at centre pose `q`.
    pub(super) fn world(&self, q: &Pose, p: V2) -> V2 {
        let d = p - self.centre;
        let (s, c) = q.z.sin_cos();
        V2::new(q.x + c * d.x - s * d.y, q.y + s * d.x + c * d.y)
    }

    /// The world point `p` in the outline frame, the slider at centre pose `q`.
    pub(super) fn body(&self, q: &Pose, p: V2) -> V2 {
        let d = V2::new(p.x - q.x, p.y - q.y);
        let (s, c) = q.z.sin_cos();
        V2::new(c * d.x + s * d.y, -s * d.x + c * d.y) + self.centre
    }

    /// The mean squared displacement of the slider's points between centre poses:
    /// `|Δc|² + 2 ρ² (1 - cos Δθ)`.
    pub(super) fn error2(&self, q: &Pose, goal: &Pose) -> f64 {
        let d = self.world(q, self.centroid) - self.world(goal, self.centroid);
        d.norm_squared() + 2.0 * self.gyration2 * (1.0 - (q.z - goal.z).cos())
    }

    /// The finger centre's distance beyond its radius from the outline (negative:
    /// overlapping), the nearest face and the arc length on it.
    pub(super) fn clearance_of(&self, p: V2) -> (f64, usize, f64) {
        let mut best = (f64::INFINITY, 0, 0.0);
        for k in 0..self.n_faces() {
            let s = (p - self.vertices[k]).dot(&self.tangent[k]).clamp(0.0, self.face_length[k]);
            let d = (p - self.contact_point(k, s)).norm();
            if d < best.0 {
                best = (d, k, s);
            }
        }
        let (d, k, s) = best;
        let d = if inside(p, &self.vertices) { -d } else { d };
        (d - self.radius, k, s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEE: [[f64; 2]; 8] =
        [[-60., 0.], [60., 0.], [60., 30.], [15., 30.], [15., 120.], [-15., 120.], [-15., 30.], [-60., 30.]];

    fn tee(mu: f64) -> PushGeometry {
        PushGeometry::new(&TEE, [0.0, 45.0], 3000f64.sqrt(), 15.0, mu, Settings::default()).unwrap()
    }

    #[test]
    fn the_frictionless_twist_is_the_closed_form() {
        let g = tee(0.0);
        for (k, s) in g.contacts() {
            assert!((g.twist(k, s) - g.twist_frictionless(k, s)).norm() < 1e-14);
        }
    }

    #[test]
    fn a_push_moves_the_contact_point_by_the_finger_s_normal_travel() {
        // The contact point's normal velocity is the finger's; the force lies in the friction
        // cone; the twist is the limit surface's for that force; a sticking contact moves
        // with the finger.
        for mu in [0.0, 0.3, 5.0] {
            let g = tee(mu);
            for (k, s) in g.contacts() {
                let xi = g.twist(k, s);
                let r = g.contact_point(k, s) - g.centre;
                let (n, t) = (-g.normal_out[k], g.tangent[k]);
                let v = V2::new(xi.x, xi.y) + xi.z * V2::new(-r.y, r.x);
                assert!((v.dot(&n) - 1.0).abs() < 1e-12);
                let f = V2::new(xi.x, xi.y);
                assert!((xi.z * g.c2 - cross(r, f)).abs() < 1e-9);
                assert!(f.dot(&n) > 0.0 && f.dot(&t).abs() <= mu * f.dot(&n) + 1e-12);
                if f.dot(&t).abs() < mu * f.dot(&n) - 1e-9 {
                    assert!(v.dot(&t).abs() < 1e-12, "a sticking contact slips");
                }
            }
        }
    }

    #[test]
    fn contacts_keep_clear_of_the_inner_corners() {
        let g = tee(0.0);
        let n = g.n_faces();
        assert_eq!(n, 8);
        for (k, s) in g.contacts() {
            let c = g.finger_point(k, s);
            assert!(g.clearance_of(c).0.abs() < 1e-9);
            for j in (0..n).filter(|&j| j != k) {
                assert!(seg_dist(c, g.vertices[j], g.vertices[(j + 1) % n]) >= g.radius - 1e-9);
            }
        }
        assert!((g.area - (120.0 * 30.0 + 30.0 * 90.0)).abs() < 1e-9);
    }

    #[test]
    fn bad_geometry_is_refused() {
        let s = Settings::default();
        let msg = |r: Result<PushGeometry, SettingsError>| r.unwrap_err().to_string();
        assert!(msg(PushGeometry::new(&[[0., 0.], [1., 0.]], [0.5, 0.1], 1.0, 0.1, 0.0, s)).contains("vertices"));
        assert!(msg(PushGeometry::new(&TEE, [100., 45.], 1.0, 15.0, 0.0, s)).contains("outside the outline"));
        assert!(msg(PushGeometry::new(&TEE, [0., 45.], 1.0, -1.0, 0.0, s)).contains("radius"));
        assert!(msg(PushGeometry::new(&TEE, [0., 45.], 0.0, 15.0, 0.0, s)).contains("c must be"));
        assert!(msg(PushGeometry::new(&TEE, [0., f64::NAN], 1.0, 15.0, 0.0, s)).contains("centre"));
        let ends = Settings { end_margin: 0.9, ..s };
        assert!(msg(PushGeometry::new(&TEE, [0., 45.], 50.0, 15.0, 0.0, ends)).contains("too large"));
        let flat = [[0., 0.], [1., 0.], [2., 0.]];
        assert!(msg(PushGeometry::new(&flat, [0.5, 0.0], 1.0, 0.0, 0.0, s)).contains("no area"));
    }
}
