//! Slider outlines: polygons, their faces and their limit surface, for pushing any flat object.
//!
//! # Outlines
//!
//! A slider outline is a simple polygon given counter-clockwise in its own frame
//! ([`Outline::polygon`]), or a union of convex counter-clockwise polygons with disjoint
//! interiors ([`Outline::union`], e.g. the T of [`Outline::tee`]: two rectangles); the outline
//! is then the union's boundary, one simple counter-clockwise loop.
//!
//! The body frame's origin is the centre of mass: by default the area centroid (uniform
//! density); a user may give another point, in the frame of the vertices, which must lie
//! inside the outline. [`Outline::vertices`] are in the body frame, i.e. the given vertices
//! minus [`Outline::offset`] (the centre of mass in the vertices' frame).
//!
//! # Limit surface
//!
//! With table friction `mu_g`, mass `m` and gravity `g`, under uniform pressure (the centre of
//! pressure is the centre of mass):
//!
//! * `f_max = mu_g m g`,
//! * `m_max = mu_g (m g / area) ∫ |r| dA` over the outline, `r` from the centre of mass,
//! * `c = m_max / f_max = ∫ |r| dA / area` ([`Outline::c`]); an explicit `c` may replace it.
//!
//! Checks: a square of side `a` has `c = a (sqrt(2) + ln(1 + sqrt(2))) / 6` (0.0344338 m for
//! `a = 0.09`), a disk of radius `r` has `c = 2r/3`. The integral ([`Outline::polar_integral`])
//! is exact up to rounding: the outline is triangulated (ear clipping, or the convex pieces'
//! fans), each triangle split into three with the centre as common vertex, and a triangle
//! `(0, P, Q)` contributes `∫ ρ(θ)³/3 dθ` with `ρ(θ) = h / cos(θ - θ₀)` the distance to the
//! line `PQ` at distance `h`. In the line's own coordinate `t` (signed, from the foot of the
//! perpendicular, along `P -> Q`) that is `[h t sqrt(h² + t²) + h³ asinh(t / h)] / 6` from
//! `t_P` to `t_Q`.
//!
//! # Faces
//!
//! Face `k` is the boundary edge from vertex `k` to vertex `k + 1` (counter-clockwise, so the
//! slider lies on the left of the edge's direction). In face `k`'s contact frame: the inward
//! normal `n_k` (unit, pointing into the slider), the tangent `d_k` (unit, along the edge),
//! and `p`, the signed distance of the contact point from the edge's midpoint along `d_k`,
//! with `p_min <= p <= p_max` ([`Outline::faces`]). At a convex corner the bound is
//! `L_k/2 - margin`. Next to an inner (reflex) corner a round pusher of radius `r_p` cannot
//! reach the corner: its centre, at `r_p` off the face, would cut into the neighbouring edge.
//! With the interior angle `φ > π` at the corner and `α = φ - π`, the centre at distance `δ`
//! from the corner (along the face) clears the neighbouring edge's line when
//! `δ >= r_p tan(α / 2)`, so that end's bound shrinks by `r_p tan(α / 2)` (`r_p` at the T's
//! right-angled inner corners). The shrink is computed against the neighbouring edge as a
//! segment, so a neighbouring edge shorter than the contact point's reach blocks less; only
//! the two neighbouring edges are considered.

use crate::error::SettingsError;
use serde::Deserialize;

type P2 = [f64; 2];

/// Outlines with less area than this [m²] are refused.
pub const MIN_AREA: f64 = 1e-12;

/// Relative geometric tolerance: points closer than this times the outline's size coincide.
const REL_TOL: f64 = 1e-9;

/// A slider outline in its body frame (origin at the centre of mass).
#[derive(Debug, Clone, PartialEq)]
pub struct Outline {
    /// Boundary vertices, counter-clockwise, body frame.
    vertices: Vec<P2>,
    /// Convex pieces, counter-clockwise, body frame.
    pieces: Vec<Vec<P2>>,
    /// Triangles covering the outline once, counter-clockwise, body frame.
    triangles: Vec<[P2; 3]>,
    /// Area [m²].
    area: f64,
    /// Area centroid in the vertices' frame.
    centroid: P2,
    /// Centre of mass in the vertices' frame (the shift applied).
    offset: P2,
}

/// One boundary edge of an outline and the range a round pusher's contact point can take on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Face {
    /// Start vertex (vertex `k`), body frame [m].
    pub start: P2,
    /// End vertex (vertex `k + 1`), body frame [m].
    pub end: P2,
    /// Edge length `L_k` [m].
    pub length: f64,
    /// Edge midpoint, body frame [m]; `p = 0` there.
    pub midpoint: P2,
    /// Inward unit normal `n_k` (into the slider).
    pub normal: P2,
    /// Unit tangent `d_k`, from `start` to `end`.
    pub tangent: P2,
    /// Lowest reachable `p` [m]: `-(L_k/2 - margin - shrink at start)`.
    pub p_min: f64,
    /// Highest reachable `p` [m]: `L_k/2 - margin - shrink at end`.
    pub p_max: f64,
}

impl Face {
    /// The contact point at coordinate `p`, body frame: `midpoint + p d_k`.
    pub fn point(&self, p: f64) -> P2 {
        add(self.midpoint, scale(self.tangent, p))
    }

    /// Whether any contact point is reachable (`p_min <= p_max`).
    pub fn reachable(&self) -> bool {
        self.p_min <= self.p_max
    }
}

/// The limit-surface parameters of a slider on its outline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitSurfaceParams {
    /// Maximal friction force `mu_g m g` [N].
    pub f_max: f64,
    /// Maximal friction moment `c f_max` [N m].
    pub m_max: f64,
    /// `m_max / f_max` [m].
    pub c: f64,
}

/// The JSON form of an outline (see [`Outline::from_json`]).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OutlineJson {
    vertices: Option<Vec<P2>>,
    pieces: Option<Vec<Vec<P2>>>,
    centre_of_mass: Option<P2>,
}

impl Outline {
    /// A simple polygon (not necessarily convex), counter-clockwise, in its own frame;
    /// `centre_of_mass` in that frame (`None`: the area centroid). Collinear consecutive
    /// vertices are merged.
    pub fn polygon(vertices: &[P2], centre_of_mass: Option<P2>) -> Result<Self, SettingsError> {
        const NAME: &str = "outline.vertices";
        let v = clean_polygon(NAME, vertices)?;
        let triangles = ear_clip(NAME, &v)?;
        let area = signed_area(&v);
        let centroid = polygon_centroid(&v);
        let pieces = if is_convex(&v) { vec![v.clone()] } else { triangles.iter().map(|t| t.to_vec()).collect() };
        Self::finish(v, pieces, triangles, area, centroid, centre_of_mass)
    }

    /// The union of convex counter-clockwise pieces with disjoint interiors (they may share
    /// edges or parts of edges); `centre_of_mass` in the pieces' frame (`None`: the area
    /// centroid). The outline is the union's boundary, which must be one simple loop: pieces
    /// touching only at a point, disconnected pieces and pieces enclosing a hole are refused.
    pub fn union(pieces: &[Vec<P2>], centre_of_mass: Option<P2>) -> Result<Self, SettingsError> {
        const NAME: &str = "outline.pieces";
        if pieces.is_empty() {
            return Err(SettingsError::Other { name: NAME, reason: "needs at least one piece" });
        }
        let mut clean = Vec::with_capacity(pieces.len());
        for p in pieces {
            let p = clean_polygon(NAME, p)?;
            if !is_convex(&p) {
                return Err(SettingsError::Other { name: NAME, reason: "a piece is not convex" });
            }
            clean.push(p);
        }
        let tol = REL_TOL * size(clean.iter().flatten());
        for i in 0..clean.len() {
            for j in i + 1..clean.len() {
                if convex_overlap(&clean[i], &clean[j], tol) {
                    return Err(SettingsError::Other {
                        name: NAME,
                        reason: "pieces overlap (their interiors intersect)",
                    });
                }
            }
        }
        let boundary = union_boundary(NAME, &clean, tol)?;
        let mut triangles = Vec::new();
        let mut area = 0.0;
        let mut moment = [0.0, 0.0];
        for p in &clean {
            for k in 1..p.len() - 1 {
                triangles.push([p[0], p[k], p[k + 1]]);
            }
            let a = signed_area(p);
            area += a;
            moment = add(moment, scale(polygon_centroid(p), a));
        }
        let boundary_area = signed_area(&boundary);
        if (boundary_area - area).abs() > 1e-9 * area {
            return Err(SettingsError::Other {
                name: NAME,
                reason: "the pieces' boundary does not enclose their union",
            });
        }
        let centroid = scale(moment, 1.0 / area);
        Self::finish(boundary, clean, triangles, area, centroid, centre_of_mass)
    }

    /// A rectangle of side `a` along x and `b` along y, centred on the origin. Its vertices
    /// start at `(-a/2, b/2)`, so face 0 is the face `x = -a/2`, with `d_0 = (0, -1)` and
    /// `n_0 = (1, 0)`. The project's square is `rectangle(0.09, 0.09)`.
    pub fn rectangle(a: f64, b: f64) -> Result<Self, SettingsError> {
        positive("outline.a", a)?;
        positive("outline.b", b)?;
        let (x, y) = (a / 2.0, b / 2.0);
        Self::polygon(&[[-x, y], [-x, -y], [x, -y], [x, y]], None)
    }

    /// A regular `n`-gon with circumradius `radius`, centred on the origin; face 0 is the face
    /// facing -x (inward normal `(1, 0)`), like the rectangle's. Approximates a disk.
    pub fn regular(n: usize, radius: f64) -> Result<Self, SettingsError> {
        if n < 3 {
            return Err(SettingsError::Invalid {
                name: "outline.n",
                value: n as f64,
                reason: "needs at least 3 sides",
            });
        }
        positive("outline.radius", radius)?;
        let beta = std::f64::consts::PI / n as f64;
        let v: Vec<P2> = (0..n)
            .map(|k| {
                let th = std::f64::consts::PI - beta + 2.0 * beta * k as f64;
                [radius * th.cos(), radius * th.sin()]
            })
            .collect();
        Self::polygon(&v, None)
    }

    /// The T: a bar `4s x s` on a stem `s x 3s`, the union of `[-2s, 2s] x [0, s]` and
    /// `[-s/2, s/2] x [s, 4s]`; uniform density, centre of mass `(0, 9.5 s / 7)` in that frame.
    /// The project's T has `s = 0.03` m.
    pub fn tee(s: f64) -> Result<Self, SettingsError> {
        positive("outline.s", s)?;
        let bar = vec![[-2.0 * s, 0.0], [2.0 * s, 0.0], [2.0 * s, s], [-2.0 * s, s]];
        let stem = vec![[-s / 2.0, s], [s / 2.0, s], [s / 2.0, 4.0 * s], [-s / 2.0, 4.0 * s]];
        Self::union(&[bar, stem], None)
    }

    /// An outline from JSON: `{"vertices": [[x, y], ...]}` (a simple polygon) or
    /// `{"pieces": [[[x, y], ...], ...]}` (a union of convex pieces), with an optional
    /// `"centre_of_mass": [x, y]`.
    pub fn from_json(text: &str) -> Result<Self, SettingsError> {
        let j: OutlineJson = serde_json::from_str(text).map_err(|e| SettingsError::Parse(format!("outline: {e}")))?;
        match (j.vertices, j.pieces) {
            (Some(v), None) => Self::polygon(&v, j.centre_of_mass),
            (None, Some(p)) => Self::union(&p, j.centre_of_mass),
            _ => {
                Err(SettingsError::Other { name: "outline", reason: "give exactly one of \"vertices\" and \"pieces\"" })
            }
        }
    }

    fn finish(
        vertices: Vec<P2>,
        pieces: Vec<Vec<P2>>,
        triangles: Vec<[P2; 3]>,
        area: f64,
        centroid: P2,
        centre_of_mass: Option<P2>,
    ) -> Result<Self, SettingsError> {
        const NAME: &str = "outline.centre_of_mass";
        let offset = match centre_of_mass {
            None => centroid,
            Some(c) => {
                if !(c[0].is_finite() && c[1].is_finite()) {
                    return Err(SettingsError::Other { name: NAME, reason: "contains NaN or infinite values" });
                }
                let tol = REL_TOL * size(vertices.iter());
                if !(inside_closed(&vertices, c, tol) && boundary_distance(&vertices, c) > tol) {
                    return Err(SettingsError::Other {
                        name: NAME,
                        reason: "lies outside the outline (or on its boundary)",
                    });
                }
                c
            }
        };
        let shift = |p: &P2| sub(*p, offset);
        Ok(Outline {
            vertices: vertices.iter().map(shift).collect(),
            pieces: pieces.iter().map(|p| p.iter().map(shift).collect()).collect(),
            triangles: triangles.iter().map(|t| [shift(&t[0]), shift(&t[1]), shift(&t[2])]).collect(),
            area,
            centroid,
            offset,
        })
    }

    /// Boundary vertices, counter-clockwise, in the body frame (origin at the centre of mass).
    pub fn vertices(&self) -> &[P2] {
        &self.vertices
    }

    /// Boundary vertices, counter-clockwise, in the frame the outline was given in (the body
    /// frame shifted back by [`Outline::offset`]; allocates).
    pub fn given_vertices(&self) -> Vec<P2> {
        self.vertices.iter().map(|v| [v[0] + self.offset[0], v[1] + self.offset[1]]).collect()
    }

    /// The convex pieces, body frame: a union's pieces; a polygon itself when convex, else its
    /// ear-clipping triangles.
    pub fn pieces(&self) -> &[Vec<P2>] {
        &self.pieces
    }

    /// Triangles covering the outline once (counter-clockwise, body frame).
    pub fn triangles(&self) -> &[[P2; 3]] {
        &self.triangles
    }

    /// Area [m²].
    pub fn area(&self) -> f64 {
        self.area
    }

    /// The area centroid in the frame the vertices were given in (before the shift).
    pub fn centroid(&self) -> P2 {
        self.centroid
    }

    /// The shift applied: the centre of mass in the frame the vertices were given in; body
    /// frame = given frame - offset.
    pub fn offset(&self) -> P2 {
        self.offset
    }

    /// Whether a body-frame point lies inside the outline or on its boundary.
    pub fn contains(&self, point: P2) -> bool {
        if !(point[0].is_finite() && point[1].is_finite()) {
            return false;
        }
        inside_closed(&self.vertices, point, REL_TOL * size(self.vertices.iter()))
    }

    /// The faces (face `k` from vertex `k` to vertex `k + 1`) and the range of `p` a round
    /// pusher of radius `pusher_radius` reaches on each, keeping `margin` from the ends
    /// (see the module docs for the reflex-corner shrink). A face too short for the pusher
    /// has `p_min > p_max` ([`Face::reachable`]).
    pub fn faces(&self, pusher_radius: f64, margin: f64) -> Result<Vec<Face>, SettingsError> {
        non_negative("outline.pusher_radius", pusher_radius)?;
        non_negative("outline.margin", margin)?;
        let v = &self.vertices;
        let n = v.len();
        let faces = (0..n)
            .map(|k| {
                let (start, end) = (v[k], v[(k + 1) % n]);
                let length = norm(sub(end, start));
                let e = sub(end, start);
                let tangent = [e[0] / length, e[1] / length];
                let normal = [-tangent[1], tangent[0]];
                // At the end: the next edge; at the start: the previous edge, seen mirrored.
                let next = v[(k + 2) % n];
                let prev = v[(k + n - 1) % n];
                let shrink_end = corner_shrink(end, next, tangent, normal, pusher_radius);
                let shrink_start = corner_shrink(start, prev, scale(tangent, -1.0), normal, pusher_radius);
                Face {
                    start,
                    end,
                    length,
                    midpoint: scale(add(start, end), 0.5),
                    normal,
                    tangent,
                    p_min: -(length / 2.0 - margin - shrink_start),
                    p_max: length / 2.0 - margin - shrink_end,
                }
            })
            .collect();
        Ok(faces)
    }

    /// `∫ |r - centre| dA` over the outline [m³], `centre` in the body frame (exact up to
    /// rounding; see the module docs).
    pub fn polar_integral(&self, centre: P2) -> f64 {
        self.triangles
            .iter()
            .map(|[a, b, c]| fan_polar(centre, *a, *b) + fan_polar(centre, *b, *c) + fan_polar(centre, *c, *a))
            .sum()
    }

    /// `c = m_max / f_max = ∫ |r| dA / area` about the centre of mass [m] (uniform pressure).
    pub fn c(&self) -> f64 {
        self.polar_integral([0.0, 0.0]) / self.area
    }

    /// The limit surface of a slider of `mass` [kg] on a table with friction `mu_g` under
    /// gravity `g` [m/s²]: `f_max = mu_g m g`, `m_max = c f_max`, with `c` = `explicit_c` if
    /// given, else [`Outline::c`].
    pub fn limit_surface(
        &self,
        mass: f64,
        mu_g: f64,
        g: f64,
        explicit_c: Option<f64>,
    ) -> Result<LimitSurfaceParams, SettingsError> {
        positive("slider.mass", mass)?;
        if !(mu_g.is_finite() && mu_g > 0.0 && mu_g <= 1.0) {
            return Err(SettingsError::Invalid {
                name: "slider.mu_g",
                value: mu_g,
                reason: "friction must lie in (0, 1]",
            });
        }
        positive("slider.gravity", g)?;
        let c = match explicit_c {
            Some(c) => {
                positive("slider.c", c)?;
                c
            }
            None => self.c(),
        };
        let f_max = mu_g * mass * g;
        Ok(LimitSurfaceParams { f_max, m_max: c * f_max, c })
    }
}

// ---- Validation ----

fn positive(name: &'static str, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SettingsError::Invalid { name, value: v, reason: "must be finite and > 0" })
    }
}

fn non_negative(name: &'static str, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(SettingsError::Invalid { name, value: v, reason: "must be finite and >= 0" })
    }
}

/// Checks a polygon (count, finite, no repeated vertices, simple, area, counter-clockwise)
/// and merges collinear consecutive vertices.
fn clean_polygon(name: &'static str, v: &[P2]) -> Result<Vec<P2>, SettingsError> {
    if v.len() < 3 {
        return Err(SettingsError::Other { name, reason: "a polygon needs at least 3 vertices" });
    }
    if v.iter().flatten().any(|x| !x.is_finite()) {
        return Err(SettingsError::Other { name, reason: "vertices contain NaN or infinite values" });
    }
    let tol = REL_TOL * size(v.iter());
    let n = v.len();
    if (0..n).any(|i| norm(sub(v[(i + 1) % n], v[i])) <= tol) {
        return Err(SettingsError::Other { name, reason: "repeated vertex (zero-length edge)" });
    }
    check_simple(name, v, tol)?;
    let a = signed_area(v);
    if a.abs() < MIN_AREA {
        return Err(SettingsError::Other { name, reason: "polygon has zero area (< 1e-12 m²)" });
    }
    if a < 0.0 {
        return Err(SettingsError::Other { name, reason: "vertices are clockwise; give them counter-clockwise" });
    }
    Ok(merge_collinear(v.to_vec(), tol))
}

/// Fails if two edges of the closed polygon cross or touch (other than neighbours at their
/// common vertex), or neighbours fold back onto each other.
fn check_simple(name: &'static str, v: &[P2], tol: f64) -> Result<(), SettingsError> {
    let n = v.len();
    let err = Err(SettingsError::Other { name, reason: "polygon is self-intersecting (not simple)" });
    for i in 0..n {
        let (a, b) = (v[i], v[(i + 1) % n]);
        // Neighbour i -> i+1 -> i+2 folding back: the turn is a reversal.
        let c = v[(i + 2) % n];
        if line_distance(a, b, c).abs() <= tol && dot(sub(b, a), sub(c, b)) < 0.0 {
            return err;
        }
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue; // neighbours through vertex 0
            }
            if segments_touch(a, b, v[j], v[(j + 1) % n], tol) {
                return err;
            }
        }
    }
    Ok(())
}

fn merge_collinear(mut v: Vec<P2>, tol: f64) -> Vec<P2> {
    let mut i = 0;
    while v.len() > 3 && i < v.len() {
        let n = v.len();
        let (a, b, c) = (v[(i + n - 1) % n], v[i], v[(i + 1) % n]);
        if line_distance(a, c, b).abs() <= tol && dot(sub(b, a), sub(c, b)) > 0.0 {
            v.remove(i);
            i = i.saturating_sub(1);
        } else {
            i += 1;
        }
    }
    v
}

fn is_convex(v: &[P2]) -> bool {
    let n = v.len();
    (0..n).all(|i| cross(sub(v[(i + 1) % n], v[i]), sub(v[(i + 2) % n], v[(i + 1) % n])) > 0.0)
}

// ---- Triangulation ----

/// Ear clipping of a simple counter-clockwise polygon without collinear vertices.
fn ear_clip(name: &'static str, v: &[P2]) -> Result<Vec<[P2; 3]>, SettingsError> {
    let tol = REL_TOL * size(v.iter());
    let mut idx: Vec<usize> = (0..v.len()).collect();
    let mut out = Vec::with_capacity(v.len().saturating_sub(2));
    while idx.len() > 3 {
        let m = idx.len();
        let ear = (0..m).find(|&i| {
            let (ia, ib, ic) = (idx[(i + m - 1) % m], idx[i], idx[(i + 1) % m]);
            let (a, b, c) = (v[ia], v[ib], v[ic]);
            if line_distance(a, c, b) >= -tol {
                return false; // b is not a strictly convex vertex
            }
            idx.iter().all(|&j| j == ia || j == ib || j == ic || !in_triangle_closed(a, b, c, v[j], tol))
        });
        let Some(i) = ear else {
            return Err(SettingsError::Other { name, reason: "polygon could not be triangulated (degenerate)" });
        };
        out.push([v[idx[(i + m - 1) % m]], v[idx[i]], v[idx[(i + 1) % m]]]);
        idx.remove(i);
    }
    out.push([v[idx[0]], v[idx[1]], v[idx[2]]]);
    Ok(out)
}

fn in_triangle_closed(a: P2, b: P2, c: P2, p: P2, tol: f64) -> bool {
    // Counter-clockwise triangle: p is inside when on the left of (or on) every edge.
    line_distance(a, b, p) >= -tol && line_distance(b, c, p) >= -tol && line_distance(c, a, p) >= -tol
}

// ---- Union boundary ----

/// Separating-axis test: whether the interiors of two convex polygons intersect.
fn convex_overlap(a: &[P2], b: &[P2], tol: f64) -> bool {
    for poly in [a, b] {
        let n = poly.len();
        for i in 0..n {
            let e = sub(poly[(i + 1) % n], poly[i]);
            let axis = scale([-e[1], e[0]], 1.0 / norm(e));
            let range = |p: &[P2]| {
                p.iter()
                    .map(|q| dot(*q, axis))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)))
            };
            let (alo, ahi) = range(a);
            let (blo, bhi) = range(b);
            if ahi <= blo + tol || bhi <= alo + tol {
                return false;
            }
        }
    }
    true
}

/// The boundary of a union of convex CCW pieces with disjoint interiors, as one CCW loop.
fn union_boundary(name: &'static str, pieces: &[Vec<P2>], tol: f64) -> Result<Vec<P2>, SettingsError> {
    // Every edge split at the other pieces' vertices lying on it.
    let mut segs: Vec<(P2, P2)> = Vec::new();
    for (i, p) in pieces.iter().enumerate() {
        let n = p.len();
        for k in 0..n {
            let (a, b) = (p[k], p[(k + 1) % n]);
            let len = norm(sub(b, a));
            let dir = scale(sub(b, a), 1.0 / len);
            let mut ts: Vec<f64> = pieces
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .flat_map(|(_, q)| q.iter())
                .filter(|q| line_distance(a, b, **q).abs() <= tol)
                .map(|q| dot(sub(*q, a), dir))
                .filter(|t| *t > tol && *t < len - tol)
                .collect();
            ts.sort_by(f64::total_cmp);
            ts.dedup_by(|x, y| (*x - *y).abs() <= tol);
            let mut from = a;
            for t in ts {
                let to = add(a, scale(dir, t));
                segs.push((from, to));
                from = to;
            }
            segs.push((from, b));
        }
    }
    // Drop segments two pieces share (they run in opposite directions).
    let same = |p: P2, q: P2| norm(sub(p, q)) <= tol;
    let kept: Vec<(P2, P2)> =
        segs.iter().filter(|(a, b)| !segs.iter().any(|(c, d)| same(*a, *d) && same(*b, *c))).copied().collect();
    let not_loop = SettingsError::Other {
        name,
        reason:
            "the union's boundary is not one simple loop (pieces disconnected, touching at a point, or around a hole)",
    };
    if kept.len() < 3 {
        return Err(not_loop);
    }
    // Chain: every boundary point must start exactly one segment.
    for (a, _) in &kept {
        if kept.iter().filter(|(c, _)| same(*a, *c)).count() != 1 {
            return Err(not_loop);
        }
    }
    let mut used = vec![false; kept.len()];
    let mut loop_pts = Vec::with_capacity(kept.len());
    let mut cur = 0;
    loop {
        used[cur] = true;
        loop_pts.push(kept[cur].0);
        let end = kept[cur].1;
        let Some(next) = kept.iter().position(|(c, _)| same(*c, end)) else {
            return Err(not_loop);
        };
        if next == 0 {
            break;
        }
        if used[next] {
            return Err(not_loop);
        }
        cur = next;
    }
    if used.iter().any(|u| !u) {
        return Err(not_loop);
    }
    let boundary = merge_collinear(loop_pts, tol);
    check_simple(name, &boundary, tol)?;
    if signed_area(&boundary) <= 0.0 {
        return Err(not_loop);
    }
    Ok(boundary)
}

// ---- Faces ----

/// How far (along the face, from `corner`) a round pusher of radius `r` touching the face
/// must stay from `corner` so as not to cut into the neighbouring edge `corner -> other`.
/// `toward` is the unit direction from the face into the corner, `normal` the face's inward
/// normal. Zero at convex corners.
fn corner_shrink(corner: P2, other: P2, toward: P2, normal: P2, r: f64) -> f64 {
    let len = norm(sub(other, corner));
    if r <= 0.0 || len <= 0.0 {
        return 0.0;
    }
    // Local frame: x along `toward` (the corner at 0, the face at x < 0), y along the inward
    // normal (the slider at y > 0 near the face, the pusher's centre at (-δ, -r)).
    let e = scale(sub(other, corner), 1.0 / len);
    let (c, s) = (dot(e, toward), -dot(e, normal));
    if s <= 1e-12 {
        return 0.0; // the neighbour turns into the slider: a convex (or straight) corner
    }
    // The centre (-δ, -r) is within r of the segment {t (c, -s), 0 <= t <= len} for δ in an
    // interval (the segment's capsule is convex); the shrink is that interval's upper end.
    // Strip part: 0 <= t(δ) = -c δ + r s <= len and |h(δ)| = |s δ + c r| < r.
    let mut lo = f64::NEG_INFINITY;
    let mut hi = f64::INFINITY;
    let mut clip = |a: f64, b: f64, min: f64, max: f64| {
        // min <= a δ + b <= max
        if a.abs() < 1e-300 {
            if b < min || b > max {
                lo = f64::INFINITY;
            }
        } else {
            let (x, y) = ((min - b) / a, (max - b) / a);
            lo = lo.max(x.min(y));
            hi = hi.min(x.max(y));
        }
    };
    clip(-c, r * s, 0.0, len);
    clip(s, c * r, -r, r);
    let mut sup: f64 = if lo < hi { hi } else { 0.0 };
    // Disk around the far end E = len (c, -s): (δ + len c)² + (r - len s)² < r².
    let w2 = r * r - (r - len * s).powi(2);
    if w2 > 0.0 {
        sup = sup.max(-len * c + w2.sqrt());
    }
    sup.max(0.0)
}

// ---- Integrals ----

/// Signed `∫ |r - o| dA` over the triangle `(o, p, q)` (positive when counter-clockwise).
fn fan_polar(o: P2, p: P2, q: P2) -> f64 {
    let (a, b) = (sub(p, o), sub(q, o));
    let cr = cross(a, b);
    let len = norm(sub(b, a));
    if cr == 0.0 || len == 0.0 {
        return 0.0;
    }
    let e = scale(sub(b, a), 1.0 / len);
    let h = (cr / len).abs();
    if h == 0.0 {
        return 0.0;
    }
    let f = |t: f64| h * t * (h * h + t * t).sqrt() + h * h * h * (t / h).asinh();
    cr.signum() * (f(dot(b, e)) - f(dot(a, e))) / 6.0
}

fn signed_area(v: &[P2]) -> f64 {
    let n = v.len();
    // Relative to the first vertex, for accuracy far from the origin.
    let o = v[0];
    (1..n.saturating_sub(1)).map(|k| cross(sub(v[k], o), sub(v[k + 1], o))).sum::<f64>() / 2.0
}

fn polygon_centroid(v: &[P2]) -> P2 {
    let o = v[0];
    let mut m = [0.0, 0.0];
    let mut a2 = 0.0;
    for k in 1..v.len() - 1 {
        let (p, q) = (sub(v[k], o), sub(v[k + 1], o));
        let w = cross(p, q);
        a2 += w;
        m = add(m, scale(add(p, q), w / 3.0));
    }
    add(o, scale(m, 1.0 / a2))
}

// ---- Small vector helpers ----

fn add(a: P2, b: P2) -> P2 {
    [a[0] + b[0], a[1] + b[1]]
}

fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}

fn scale(a: P2, k: f64) -> P2 {
    [a[0] * k, a[1] * k]
}

fn dot(a: P2, b: P2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn cross(a: P2, b: P2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn norm(a: P2) -> f64 {
    a[0].hypot(a[1])
}

/// The size of a point set (its bounding box's diagonal), at least 1e-300.
fn size<'a>(pts: impl Iterator<Item = &'a P2>) -> f64 {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in pts {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let d = norm(sub(hi, lo));
    if d.is_finite() && d > 1e-300 {
        d
    } else {
        1e-300
    }
}

/// Signed distance of `p` from the line `a -> b` (positive on the left).
fn line_distance(a: P2, b: P2, p: P2) -> f64 {
    let e = sub(b, a);
    let l = norm(e);
    if l == 0.0 {
        norm(sub(p, a))
    } else {
        cross(e, sub(p, a)) / l
    }
}

fn on_segment(a: P2, b: P2, p: P2, tol: f64) -> bool {
    segment_distance(a, b, p) <= tol
}

fn segment_distance(a: P2, b: P2, p: P2) -> f64 {
    let e = sub(b, a);
    let l2 = dot(e, e);
    let t = if l2 > 0.0 { (dot(sub(p, a), e) / l2).clamp(0.0, 1.0) } else { 0.0 };
    norm(sub(p, add(a, scale(e, t))))
}

/// Whether the closed segments `ab` and `cd` cross or touch.
fn segments_touch(a: P2, b: P2, c: P2, d: P2, tol: f64) -> bool {
    let (o1, o2) = (line_distance(a, b, c), line_distance(a, b, d));
    let (o3, o4) = (line_distance(c, d, a), line_distance(c, d, b));
    if ((o1 > tol && o2 < -tol) || (o1 < -tol && o2 > tol)) && ((o3 > tol && o4 < -tol) || (o3 < -tol && o4 > tol)) {
        return true;
    }
    on_segment(a, b, c, tol) || on_segment(a, b, d, tol) || on_segment(c, d, a, tol) || on_segment(c, d, b, tol)
}

fn boundary_distance(v: &[P2], p: P2) -> f64 {
    let n = v.len();
    (0..n).map(|i| segment_distance(v[i], v[(i + 1) % n], p)).fold(f64::INFINITY, f64::min)
}

/// Inside or on the boundary (within `tol`) of a simple polygon: even-odd ray casting.
fn inside_closed(v: &[P2], p: P2, tol: f64) -> bool {
    if boundary_distance(v, p) <= tol {
        return true;
    }
    let n = v.len();
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (v[i], v[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if x > p[0] {
                inside = !inside;
            }
        }
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQRT2: f64 = std::f64::consts::SQRT_2;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    /// `∫ |r| dA / area` about the centre by the midpoint rule on an `n x n` grid of the
    /// rectangle `[x0, x1] x [y0, y1]`, restricted to the outline (body frame).
    fn grid_c(o: &Outline, lo: P2, hi: P2, n: usize) -> f64 {
        let (dx, dy) = ((hi[0] - lo[0]) / n as f64, (hi[1] - lo[1]) / n as f64);
        let (mut s, mut a) = (0.0, 0.0);
        for i in 0..n {
            for j in 0..n {
                let p = [lo[0] + (i as f64 + 0.5) * dx, lo[1] + (j as f64 + 0.5) * dy];
                if o.contains(p) {
                    s += norm(p);
                    a += 1.0;
                }
            }
        }
        s / a
    }

    #[test]
    fn square_c_matches_closed_form() {
        let a = 0.09;
        let o = Outline::rectangle(a, a).unwrap();
        let exact = a * (SQRT2 + (1.0 + SQRT2).ln()) / 6.0;
        assert!(close(o.c(), exact, 1e-12), "{} vs {exact}", o.c());
        assert!((o.c() - 0.0344338).abs() < 1e-7);
        assert!(close(o.area(), a * a, 1e-14));
        assert_eq!(o.centroid(), [0.0, 0.0]);
        // Face 0 is x = -a/2, going down, inward normal +x.
        let f = o.faces(0.0, 0.0).unwrap();
        assert_eq!(o.vertices()[0], [-a / 2.0, a / 2.0]);
        assert_eq!(o.vertices()[1], [-a / 2.0, -a / 2.0]);
        assert_eq!(f[0].tangent, [0.0, -1.0]);
        assert_eq!(f[0].normal, [1.0, 0.0]);
        assert_eq!(f[0].midpoint, [-a / 2.0, 0.0]);
        for face in &f {
            assert!(close(face.length, a, 1e-14));
        }
        // The polygon's own c equals the regular n-gon formula (n = 4).
        assert!(close(o.c(), regular_c(4, a / SQRT2), 1e-12));
    }

    #[test]
    fn integral_is_exact_about_any_centre() {
        // About a corner of a unit square: ∫|r| = (sqrt(2) + ln(1 + sqrt(2))) / 3.
        let o = Outline::polygon(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], Some([0.5, 0.5])).unwrap();
        let exact = (SQRT2 + (1.0 + SQRT2).ln()) / 3.0;
        assert!(close(o.polar_integral([-0.5, -0.5]), exact, 1e-12));
        // About a point outside (the split into three signed triangles still holds).
        let far = o.polar_integral([10.0, 0.0]);
        let brute = {
            let n = 1000;
            let h = 1.0 / n as f64;
            let mut s = 0.0;
            for i in 0..n {
                for j in 0..n {
                    let p = [-0.5 + (i as f64 + 0.5) * h, -0.5 + (j as f64 + 0.5) * h];
                    s += norm(sub(p, [10.0, 0.0])) * h * h;
                }
            }
            s
        };
        assert!(close(far, brute, 1e-6), "{far} vs {brute}");
    }

    #[test]
    fn rectangle_c_matches_fine_grid() {
        let (a, b) = (0.09, 0.05);
        let o = Outline::rectangle(a, b).unwrap();
        let g = grid_c(&o, [-a / 2.0, -b / 2.0], [a / 2.0, b / 2.0], 1500);
        assert!(close(o.c(), g, 1e-4), "{} vs {g}", o.c());
        // Closed form of a rectangle about its centre, for the record.
        let d = (a * a + b * b).sqrt();
        let exact = (2.0 * a * b * d + a.powi(3) * ((b + d) / a).ln() + b.powi(3) * ((a + d) / b).ln()) / 12.0;
        assert!(close(o.polar_integral([0.0, 0.0]), exact, 1e-12));
    }

    /// `c` of a regular n-gon of circumradius `r` (exact).
    fn regular_c(n: usize, r: f64) -> f64 {
        let beta = std::f64::consts::PI / n as f64;
        let h = r * beta.cos();
        let (sec, tan) = (1.0 / beta.cos(), beta.tan());
        h * (sec * tan + tan.asinh()) / (3.0 * tan)
    }

    #[test]
    fn disk_c_is_two_thirds_radius() {
        let r = 0.045;
        let o = Outline::regular(720, r).unwrap();
        assert!(close(o.c(), regular_c(720, r), 1e-11), "{} vs {}", o.c(), regular_c(720, r));
        // The 720-gon differs from the disk by about (pi/720)²/3 = 6.3e-6.
        assert!(close(o.c(), 2.0 * r / 3.0, 1e-5), "{} vs {}", o.c(), 2.0 * r / 3.0);
        assert!(o.centroid()[0].abs() < 1e-15 && o.centroid()[1].abs() < 1e-15);
        let f = o.faces(0.0, 0.0).unwrap();
        assert!(close(f[0].normal[0], 1.0, 1e-15) && f[0].normal[1].abs() < 1e-15);
    }

    /// The tee's boundary in the frame of its vertices, counter-clockwise from the bar's
    /// bottom-left corner.
    fn tee_vertices(s: f64) -> [[f64; 2]; 8] {
        [
            [-2.0 * s, 0.0],
            [2.0 * s, 0.0],
            [2.0 * s, s],
            [s / 2.0, s],
            [s / 2.0, 4.0 * s],
            [-s / 2.0, 4.0 * s],
            [-s / 2.0, s],
            [-2.0 * s, s],
        ]
    }

    #[test]
    fn nonconvex_polygon_is_triangulated() {
        // The tee as a simple polygon equals the tee as a union.
        let s = 0.03;
        let v = tee_vertices(s);
        let p = Outline::polygon(&v, None).unwrap();
        let u = Outline::tee(s).unwrap();
        assert_eq!(p.triangles().len(), 6);
        let tri_area: f64 = p.triangles().iter().map(|t| signed_area(t)).sum();
        assert!(close(tri_area, 7.0 * s * s, 1e-12));
        assert!(close(p.area(), u.area(), 1e-12));
        assert!(close(p.c(), u.c(), 1e-11), "{} vs {}", p.c(), u.c());
        for k in 0..8 {
            assert!(norm(sub(p.vertices()[k], u.vertices()[k])) < 1e-15);
        }
        // And against the grid.
        let g = grid_c(&u, [-2.0 * s, -9.5 * s / 7.0], [2.0 * s, 4.0 * s - 9.5 * s / 7.0], 1600);
        assert!(close(u.c(), g, 1e-4), "{} vs {g}", u.c());
        // An L (non-convex, no collinear vertices) whose ear clipping must skip a vertex.
        let l =
            Outline::polygon(&[[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]], None).unwrap();
        assert!(close(l.area(), 3.0, 1e-14));
        assert!(close(l.centroid()[0], 5.0 / 6.0, 1e-14) && close(l.centroid()[1], 5.0 / 6.0, 1e-14));
        assert_eq!(l.pieces().len(), 4);
    }

    #[test]
    fn tee_geometry_and_faces() {
        let s = 0.03;
        let t = Outline::tee(s).unwrap();
        assert!(close(t.area(), 7.0 * s * s, 1e-12));
        let c = t.centroid();
        assert!(c[0].abs() < 1e-15 && close(c[1], 9.5 * s / 7.0, 1e-12), "{c:?}");
        assert_eq!(t.offset(), c);
        assert_eq!(t.vertices().len(), 8);
        assert!(signed_area(t.vertices()) > 0.0, "boundary must be CCW");
        assert_eq!(t.pieces().len(), 2);
        // Body frame: the vertex frame shifted by the centroid.
        let y0 = 9.5 * s / 7.0;
        let expected = tee_vertices(s);
        for (v, e) in t.vertices().iter().zip(expected) {
            assert!(norm(sub(*v, [e[0], e[1] - y0])) < 1e-15, "{v:?} vs {e:?}");
        }
        let rp = 0.005;
        let margin = 0.001;
        let f = t.faces(rp, margin).unwrap();
        let lengths: Vec<f64> = f.iter().map(|f| f.length / s).collect();
        let want = [4.0, 1.0, 1.5, 3.0, 1.0, 3.0, 1.5, 1.0];
        for (l, w) in lengths.iter().zip(want) {
            assert!(close(*l, w, 1e-12), "{lengths:?}");
        }
        // Largest: the bar's bottom (4s, normal +y); then the stem's sides (3s).
        assert!(norm(sub(f[0].normal, [0.0, 1.0])) < 1e-15);
        assert!(norm(sub(f[3].normal, [-1.0, 0.0])) < 1e-15);
        assert!(norm(sub(f[5].normal, [1.0, 0.0])) < 1e-15);
        // Every normal points into the slider.
        for face in &f {
            assert!(t.contains(add(face.midpoint, scale(face.normal, 1e-4))));
            assert!(!t.contains(add(face.midpoint, scale(face.normal, -1e-4))));
        }
        // Convex ends: L/2 - margin. Reflex ends (the 90° inner corners, at vertices 3 and
        // 6): shrink by r_p tan(45°) = r_p.
        let half = |k: usize| f[k].length / 2.0 - margin;
        for k in [0, 1, 4, 7] {
            assert!(close(f[k].p_min, -half(k), 1e-12) && close(f[k].p_max, half(k), 1e-12), "face {k}");
        }
        assert!(close(f[2].p_max, half(2) - rp, 1e-12) && close(f[2].p_min, -half(2), 1e-12));
        assert!(close(f[3].p_min, -(half(3) - rp), 1e-12) && close(f[3].p_max, half(3), 1e-12));
        assert!(close(f[5].p_max, half(5) - rp, 1e-12) && close(f[5].p_min, -half(5), 1e-12));
        assert!(close(f[6].p_min, -(half(6) - rp), 1e-12) && close(f[6].p_max, half(6), 1e-12));
        // The pusher at the bound just touches the neighbour; one micron further cuts into it.
        for (k, end) in [(2, true), (3, false), (5, true), (6, false)] {
            let p = if end { f[k].p_max + margin } else { f[k].p_min - margin };
            let centre = sub(f[k].point(p), scale(f[k].normal, rp));
            let d = boundary_distance(t.vertices(), centre);
            assert!(close(d, rp, 1e-9), "face {k}: {d}");
            let beyond = sub(f[k].point(p + if end { 1e-6 } else { -1e-6 }), scale(f[k].normal, rp));
            assert!(boundary_distance(t.vertices(), beyond) < rp - 1e-7);
        }
        assert!(f.iter().all(Face::reachable));
    }

    #[test]
    fn reflex_shrink_for_other_angles() {
        let r = 0.01;
        // A convex outline (a house): nothing shrinks.
        let o = Outline::polygon(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 1.5], [0.0, 1.0]], None).unwrap();
        let f = o.faces(r, 0.0).unwrap();
        assert!(f.iter().all(|f| close(f.p_max, f.length / 2.0, 1e-12) && close(f.p_min, -f.length / 2.0, 1e-12)));
        // At (0.5, 1): edge (1,1.5)->(0.5,1) (direction (-1,-1)/sqrt 2), then (0.5,1)->(0,1)
        // (direction (-1,0)): a right turn of 45°, interior angle 225°, shrink r tan(22.5°).
        let w = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.5], [0.5, 1.0], [0.0, 1.0]];
        let o = Outline::polygon(&w, None).unwrap();
        let f = o.faces(r, 0.0).unwrap();
        let shrink = r * (std::f64::consts::PI / 8.0).tan();
        assert!(close(f[2].p_max, f[2].length / 2.0 - shrink, 1e-12), "{} {}", f[2].p_max, f[2].length / 2.0 - shrink);
        assert!(close(f[3].p_min, -(f[3].length / 2.0 - shrink), 1e-12));
        for (k, p) in [(2, f[2].p_max), (3, f[3].p_min)] {
            let centre = sub(f[k].point(p), scale(f[k].normal, r));
            assert!(close(boundary_distance(o.vertices(), centre), r, 1e-9));
        }
        // A neighbour shorter than the reach blocks less: a step up by h < r after a reflex
        // corner; the pusher's centre (0.5 + δ, 1 + r) must clear the step's end (0.5, 1 + h).
        let h = 0.003;
        let q = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 1.0], [0.5, 1.0 + h], [0.0, 1.0 + h]];
        let o = Outline::polygon(&q, None).unwrap();
        let f = o.faces(r, 0.0).unwrap();
        let shrink = (r * r - (r - h) * (r - h)).sqrt();
        assert!(close(f[2].p_max, f[2].length / 2.0 - shrink, 1e-12), "{} {}", f[2].p_max, f[2].length / 2.0 - shrink);
        let centre = sub(f[2].point(f[2].p_max), scale(f[2].normal, r));
        assert!(close(boundary_distance(o.vertices(), centre), r, 1e-9));
        // With a zero-radius pusher nothing shrinks.
        let f = o.faces(0.0, 0.0).unwrap();
        assert!(close(f[2].p_max, f[2].length / 2.0, 1e-12));
    }

    #[test]
    fn explicit_centre_of_mass() {
        let o = Outline::polygon(&[[0.0, 0.0], [0.09, 0.0], [0.09, 0.09], [0.0, 0.09]], Some([0.03, 0.045])).unwrap();
        assert_eq!(o.offset(), [0.03, 0.045]);
        for (g, b) in o.given_vertices().iter().zip(o.vertices()) {
            assert_eq!(*g, [b[0] + 0.03, b[1] + 0.045]);
        }
        assert!(norm(sub(o.centroid(), [0.045, 0.045])) < 1e-15);
        assert!(norm(sub(o.vertices()[0], [-0.03, -0.045])) < 1e-15);
        // c about an off-centre point is larger than about the centroid.
        assert!(o.c() > Outline::rectangle(0.09, 0.09).unwrap().c());
    }

    #[test]
    fn bad_outlines_are_refused() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let cw: Vec<P2> = sq.iter().rev().copied().collect();
        let err = |r: Result<Outline, SettingsError>| r.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err(Outline::polygon(&cw, None)).contains("clockwise"));
        assert!(err(Outline::polygon(&[[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]], None))
            .contains("self-intersecting"));
        assert!(err(Outline::polygon(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], None)).contains("self-intersecting"));
        assert!(
            err(Outline::polygon(&[[0.0, 0.0], [1e-7, 0.0], [1e-7, 1e-7], [0.0, 1e-7]], None)).contains("zero area")
        );
        assert!(err(Outline::polygon(&[[0.0, 0.0], [1.0, 0.0], [1.0, f64::NAN], [0.0, 1.0]], None)).contains("NaN"));
        assert!(err(Outline::polygon(&[[0.0, 0.0], [1.0, f64::INFINITY], [0.0, 1.0]], None)).contains("NaN"));
        assert!(err(Outline::polygon(&sq[..2], None)).contains("at least 3"));
        assert!(err(Outline::polygon(&[[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], None)).contains("repeated"));
        assert!(err(Outline::polygon(&sq, Some([2.0, 0.5]))).contains("outside"));
        assert!(err(Outline::polygon(&sq, Some([1.0, 0.5]))).contains("outside"));
        assert!(err(Outline::polygon(&sq, Some([f64::NAN, 0.5]))).contains("NaN"));
        // The tee's centre of mass outside: in the notch beside the stem.
        let s = 0.03;
        let bar = vec![[-2.0 * s, 0.0], [2.0 * s, 0.0], [2.0 * s, s], [-2.0 * s, s]];
        let stem = vec![[-s / 2.0, s], [s / 2.0, s], [s / 2.0, 4.0 * s], [-s / 2.0, 4.0 * s]];
        assert!(err(Outline::union(&[bar.clone(), stem.clone()], Some([s, 2.0 * s]))).contains("outside"));
        assert!(Outline::union(&[bar.clone(), stem], Some([0.0, 2.0 * s])).is_ok());
        // Union errors.
        let shifted = |p: &[P2], dx: f64, dy: f64| p.iter().map(|q| [q[0] + dx, q[1] + dy]).collect::<Vec<_>>();
        assert!(err(Outline::union(&[sq.to_vec(), shifted(&sq, 0.5, 0.5)], None)).contains("overlap"));
        assert!(err(Outline::union(&[sq.to_vec(), sq.to_vec()], None)).contains("overlap"));
        assert!(err(Outline::union(&[sq.to_vec(), shifted(&sq, 3.0, 0.0)], None)).contains("not one simple loop"));
        assert!(err(Outline::union(&[sq.to_vec(), shifted(&sq, 1.0, 1.0)], None)).contains("not one simple loop"));
        let l = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]];
        assert!(err(Outline::union(&[l], None)).contains("not convex"));
        assert!(err(Outline::union(std::slice::from_ref(&cw), None)).contains("clockwise"));
        assert!(err(Outline::union(&[], None)).contains("at least one"));
        // A ring of four rectangles around a hole.
        let rect = |x0: f64, y0: f64, x1: f64, y1: f64| vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]];
        let ring =
            [rect(0.0, 0.0, 3.0, 1.0), rect(2.0, 1.0, 3.0, 3.0), rect(0.0, 2.0, 2.0, 3.0), rect(0.0, 1.0, 1.0, 2.0)];
        assert!(err(Outline::union(&ring, None)).contains("not one simple loop"));
        // Bad numbers elsewhere.
        assert!(Outline::rectangle(0.0, 1.0).is_err());
        assert!(Outline::rectangle(f64::NAN, 1.0).is_err());
        assert!(Outline::regular(2, 1.0).is_err());
        assert!(Outline::tee(-1.0).is_err());
        let o = Outline::rectangle(0.09, 0.09).unwrap();
        assert!(o.faces(-1.0, 0.0).is_err());
        assert!(o.faces(0.0, f64::NAN).is_err());
    }

    #[test]
    fn union_of_partly_shared_edges() {
        // Two unit squares side by side, offset by half: an 8-vertex staircase, and a square
        // split into two rectangles merges back into 4 vertices.
        let a = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let b = vec![[1.0, 0.5], [2.0, 0.5], [2.0, 1.5], [1.0, 1.5]];
        let u = Outline::union(&[a.clone(), b], None).unwrap();
        assert_eq!(u.vertices().len(), 8);
        assert!(close(u.area(), 2.0, 1e-14));
        let halves = [
            vec![[0.0, 0.0], [1.0, 0.0], [1.0, 0.5], [0.0, 0.5]],
            vec![[0.0, 0.5], [1.0, 0.5], [1.0, 1.0], [0.0, 1.0]],
        ];
        let u = Outline::union(&halves, None).unwrap();
        assert_eq!(u.vertices().len(), 4);
        let sq = Outline::polygon(&a, None).unwrap();
        assert!(close(u.c(), sq.c(), 1e-12));
        // Three pieces meeting along one line (a T-junction of shared edges).
        let p1 = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]];
        let p2 = vec![[0.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]];
        let p3 = vec![[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]];
        let u = Outline::union(&[p1, p2, p3], None).unwrap();
        assert_eq!(u.vertices().len(), 4);
        assert!(close(u.area(), 4.0, 1e-14));
    }

    #[test]
    fn contains_points() {
        let t = Outline::tee(0.03).unwrap();
        let y0 = 9.5 * 0.03 / 7.0;
        assert!(t.contains([0.0, 0.0]));
        assert!(t.contains([0.05, 0.015 - y0])); // in the bar
        assert!(t.contains([0.0, 0.1 - y0])); // in the stem
        assert!(!t.contains([0.03, 0.06 - y0])); // beside the stem
        assert!(!t.contains([0.0, -y0 - 0.001])); // below the bar
        assert!(t.contains([0.0, -y0])); // on the boundary
        assert!(!t.contains([f64::NAN, 0.0]));
    }

    #[test]
    fn limit_surface_params() {
        let o = Outline::rectangle(0.09, 0.09).unwrap();
        let ls = o.limit_surface(1.05, 0.35, 9.81, None).unwrap();
        assert!(close(ls.f_max, 0.35 * 1.05 * 9.81, 1e-15));
        assert!(close(ls.c, o.c(), 1e-15));
        assert!(close(ls.m_max, ls.c * ls.f_max, 1e-15));
        let ls = o.limit_surface(1.05, 0.35, 9.81, Some(0.02)).unwrap();
        assert_eq!(ls.c, 0.02);
        assert!(o.limit_surface(0.0, 0.35, 9.81, None).is_err());
        assert!(o.limit_surface(f64::INFINITY, 0.35, 9.81, None).is_err());
        assert!(o.limit_surface(1.0, 0.0, 9.81, None).is_err());
        assert!(o.limit_surface(1.0, 0.35, -9.81, None).is_err());
        assert!(o.limit_surface(1.0, 0.35, 9.81, Some(f64::NAN)).is_err());
        assert!(o.limit_surface(1.0, 0.35, 9.81, Some(-0.1)).is_err());
    }

    #[test]
    fn json() {
        let o =
            Outline::from_json(r#"{"vertices": [[-0.045, 0.045], [-0.045, -0.045], [0.045, -0.045], [0.045, 0.045]]}"#)
                .unwrap();
        assert_eq!(o, Outline::rectangle(0.09, 0.09).unwrap());
        let s = 0.03;
        let text = format!(
            r#"{{"pieces": [[[{a}, 0], [{b}, 0], [{b}, {s}], [{a}, {s}]], [[{c}, {s}], [{d}, {s}], [{d}, {e}], [{c}, {e}]]], "centre_of_mass": [0, 0.05]}}"#,
            a = -2.0 * s,
            b = 2.0 * s,
            c = -s / 2.0,
            d = s / 2.0,
            e = 4.0 * s
        );
        let t = Outline::from_json(&text).unwrap();
        assert_eq!(t.offset(), [0.0, 0.05]);
        assert!(close(t.area(), 7.0 * s * s, 1e-12));
        assert!(matches!(Outline::from_json("{"), Err(SettingsError::Parse(_))));
        assert!(matches!(Outline::from_json(r#"{"vertices": [], "extra": 1}"#), Err(SettingsError::Parse(_))));
        assert!(matches!(Outline::from_json("{}"), Err(SettingsError::Other { .. })));
        assert!(matches!(
            Outline::from_json(r#"{"vertices": [[0,0],[1,0],[0,1]], "pieces": []}"#),
            Err(SettingsError::Other { .. })
        ));
        assert!(Outline::from_json(r#"{"vertices": [[0,0],[0,1],[1,0]]}"#).is_err());
        // clockwise
    }
}
