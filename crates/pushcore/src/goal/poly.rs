//! Plane geometry of the planner: arcs of a constant twist, points against polygons, the grown
//! outline.

use nalgebra::{Vector2, Vector3};

/// A point or vector of the plane.
pub type V2 = Vector2<f64>;
/// A pose `(x, y, θ)` or a body twist `(v_x, v_y, ω)`.
pub type Pose = Vector3<f64>;

/// The z component of `a × b`.
pub fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// The pose `q` moved by the constant body twist `xi` for `u`: the SE(2) exponential.
pub fn advance(q: &Pose, xi: &Pose, u: f64) -> Pose {
    let w = xi.z * u;
    let (a, b) = if w.abs() < 1e-9 { (1.0 - w * w / 6.0, w / 2.0) } else { (w.sin() / w, (1.0 - w.cos()) / w) };
    let dx = (a * xi.x - b * xi.y) * u;
    let dy = (b * xi.x + a * xi.y) * u;
    let (s, c) = q.z.sin_cos();
    Pose::new(q.x + c * dx - s * dy, q.y + s * dx + c * dy, q.z + w)
}

/// The distance of `p` from the segment `a b`.
pub fn seg_dist(p: V2, a: V2, b: V2) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.dot(&ab)).clamp(0.0, 1.0);
    (p - (a + t * ab)).norm()
}

/// Even-odd test of `p` against the polygon `poly`.
pub fn inside(p: V2, poly: &[V2]) -> bool {
    let n = poly.len();
    let mut count = 0usize;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) {
            let xc = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < xc {
                count += 1;
            }
        }
    }
    count % 2 == 1
}

/// Whether the segment `p q` enters the polygon: a proper crossing of an edge, or its
/// midpoint inside.
pub fn segment_enters(p: V2, q: V2, poly: &[V2]) -> bool {
    let n = poly.len();
    let d = q - p;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let e = b - a;
        let ap = a - p;
        let den = cross(d, e);
        if den.abs() > 1e-12 {
            let t = cross(ap, e) / den;
            let s = cross(ap, d) / den;
            if t > 1e-9 && t < 1.0 - 1e-9 && s > 1e-9 && s < 1.0 - 1e-9 {
                return true;
            }
        }
    }
    inside(0.5 * (p + q), poly)
}

/// The counter-clockwise polygon grown by `d`: inner corners mitred, outer corners cut by two
/// chords that stay at least `d` from the corner (three points per outer corner).
pub fn offset(poly: &[V2], d: f64) -> Vec<V2> {
    let n = poly.len();
    let t: Vec<V2> = (0..n).map(|i| (poly[(i + 1) % n] - poly[i]).normalize()).collect();
    let normal = |i: usize| V2::new(t[i].y, -t[i].x); // outward
    let mut out = Vec::with_capacity(3 * n);
    for i in 0..n {
        let prev = (i + n - 1) % n;
        let (n0, n1) = (normal(prev), normal(i));
        if cross(t[prev], t[i]) <= 0.0 {
            out.push(poly[i] + d * (n0 + n1) / (1.0 + n0.dot(&n1)));
            continue;
        }
        let phi = n0.dot(&n1).clamp(-1.0, 1.0).acos(); // the exterior angle
        let dd = d / (phi / 4.0).cos();
        let m = (n0 + n1) / (n0 + n1).norm().max(1e-12);
        out.extend([poly[i] + dd * n0, poly[i] + dd * m, poly[i] + dd * n1]);
    }
    out
}

/// The polygon without vertices collinear with their neighbours.
pub fn merge_collinear(v: &[V2]) -> Vec<V2> {
    let n = v.len();
    (0..n)
        .filter(|&i| {
            let (a, b, c) = (v[(i + n - 1) % n], v[i], v[(i + 1) % n]);
            cross(b - a, c - b).abs() > 1e-9 * 1f64.max((b - a).norm() * (c - b).norm())
        })
        .map(|i| v[i])
        .collect()
}

/// Shortest distances between every pair of nodes (Floyd-Warshall, in place; `n × n`).
pub fn all_pairs(d: &mut [f64], n: usize) {
    for k in 0..n {
        for i in 0..n {
            let dik = d[i * n + k];
            if !dik.is_finite() {
                continue;
            }
            for j in 0..n {
                let via = dik + d[k * n + j];
                if via < d[i * n + j] {
                    d[i * n + j] = via;
                }
            }
        }
    }
}

/// `n` points from `lo` to `hi`, evenly spaced, both ends included (numpy's `linspace`).
pub fn linspace(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> {
    let step = if n > 1 { (hi - lo) / (n - 1) as f64 } else { 0.0 };
    (0..n).map(move |i| if i + 1 == n && n > 1 { hi } else { lo + i as f64 * step })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advance_is_the_exponential_of_a_constant_twist() {
        // The closed-form arc against many small midpoint steps.
        let q = Pose::new(10.0, -3.0, 0.7);
        let xi = Pose::new(0.4, -0.2, 0.013);
        let n = 20000;
        let d = 150.0 / n as f64;
        let mut p = q;
        for _ in 0..n {
            let (s, c) = (p.z + 0.5 * d * xi.z).sin_cos();
            p += d * Pose::new(c * xi.x - s * xi.y, s * xi.x + c * xi.y, xi.z);
        }
        assert!((advance(&q, &xi, 150.0) - p).norm() < 1e-6);
        // and a straight push
        let a = advance(&q, &Pose::new(1.0, 0.0, 0.0), 2.0);
        assert!((a - Pose::new(10.0 + 2.0 * 0.7f64.cos(), -3.0 + 2.0 * 0.7f64.sin(), 0.7)).norm() < 1e-12);
    }

    #[test]
    fn polygon_tests() {
        let sq = [V2::new(0.0, 0.0), V2::new(1.0, 0.0), V2::new(1.0, 1.0), V2::new(0.0, 1.0)];
        assert!(inside(V2::new(0.5, 0.5), &sq) && !inside(V2::new(1.5, 0.5), &sq));
        assert!(segment_enters(V2::new(-1.0, 0.5), V2::new(2.0, 0.5), &sq));
        assert!(!segment_enters(V2::new(-1.0, 2.0), V2::new(2.0, 2.0), &sq));
        let grown = offset(&sq, 0.1);
        assert_eq!(grown.len(), 12);
        for p in &grown {
            let d = (0..4).map(|k| seg_dist(*p, sq[k], sq[(k + 1) % 4])).fold(f64::INFINITY, f64::min);
            assert!(d >= 0.1 - 1e-12, "{p} at {d}");
        }
        let with_mid = [sq[0], V2::new(0.5, 0.0), sq[1], sq[2], sq[3]];
        assert_eq!(merge_collinear(&with_mid).len(), 4);
        let v: Vec<f64> = linspace(1.0, 2.0, 3).collect();
        assert_eq!(v, vec![1.0, 1.5, 2.0]);
    }
}
