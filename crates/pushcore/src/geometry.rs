//! Slider geometry and its ellipsoidal limit surface (model §1, §11).
//!
//! A slider is a convex [`Shape`] pressing uniformly on the table. With table friction `mu_g`:
//!
//! * `f_max = mu_g m g`,
//! * `m_max = mu_g (m g / area) ∫ |r| dA` (square: `mu_g m g a (sqrt(2) + ln(1 + sqrt(2))) / 6`;
//!   disk: `(2/3) mu_g m g r`),
//! * `H(w) = 1/2 wᵀ A w` with `A = diag(2/f_max², 2/f_max², 2/m_max²)`, and the body twist
//!   of the slider under wrench `w` is `t = A w` (maximal dissipation).
//!
//! # Shapes
//!
//! Everything the model, the MPC, the plant, the robot layer and the log need from the
//! slider's outline goes through a [`Frame`] at a *contact coordinate* `s` on the pushed part
//! of the boundary, and [`Slider::locate`] (a body-frame point to its `s` and gap):
//!
//! | shape | `s` | point `r(s)` | inward normal `n` | tangent `d = dr/ds / \|dr/ds\|` | `\|s\| <=` |
//! |---|---|---|---|---|---|
//! | rectangle | `p` \[m\] | `(-a/2, p)` | `(1, 0)` | `(0, 1)` | `b/2` |
//! | disk | `φ` \[rad\] | `r (-cos φ, sin φ)` | `(cos φ, -sin φ)` | `(sin φ, cos φ)` | 1.0 |
//!
//! | polygon, face `k` | `p` \[m\] | `m_k + p d_k` | `n_k` | `d_k` | `L_k/2` (see below) |
//!
//! A polygon ([`Shape::Polygon`], model §14) is any outline of [`crate::outline`], pushed on
//! one of its faces: face `k` runs from vertex `k` to vertex `k + 1` (counter-clockwise), `m_k`
//! is its midpoint, `d_k` its unit direction and `n_k = rot90(d_k)` its inward normal; the
//! contact frame is that of [`crate::outline::Face`]. The rectangle keeps its own sign
//! (`d = (0, 1)` on the face `x = -a/2`, i.e. `n = rot90(d)` rotated the other way), so the
//! paper's square and its numbers are unchanged; the same square given as an outline is face
//! 0 of [`Outline::rectangle`] with `d = (0, -1)` and `p` of the opposite sign.
//!
//! On a polygon, [`Slider::locate`] measures the gap against the whole outline (every edge
//! and corner): the pusher may touch any face, and the plant resolves it there. The contact
//! coordinate `s` stays the one on the pushed face.
//!
//! The model and the MPC only use frames.

use crate::error::SettingsError;
use crate::outline::{Face, Outline};
use serde::{Deserialize, Serialize};

/// The outline of a slider (model §1, §11).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// Sides `a` (body x, the pushing direction) and `b` (body y, the pushed face).
    #[default]
    Rectangle,
    /// A disk of radius `radius`.
    Disk,
    /// A polygon outline (`vertices`), pushed on face `face` (model §14).
    Polygon,
}

impl Shape {
    /// `"rectangle"` or `"disk"`.
    pub fn name(self) -> &'static str {
        match self {
            Shape::Rectangle => "rectangle",
            Shape::Disk => "disk",
            Shape::Polygon => "polygon",
        }
    }
}

/// The tee's unit `s` [m] (model §14): a `4s x s` bar on an `s x 3s` stem.
pub const TEE_S: f64 = 0.03;

/// The disk's contact-angle bound `|φ| <= 1.0` rad (model §11: the square's half face as arc
/// length on the paper's disk).
pub const DISK_PHI_MAX: f64 = 1.0;

/// Most boundary vertices a polygon slider may have.
pub const MAX_VERTICES: usize = 64;

/// A polygon's boundary vertices, counter-clockwise, in the body frame: at most
/// [`MAX_VERTICES`], stored inline so that a slider stays `Copy` and allocation-free.
/// Serialized as a list of `[x, y]`.
#[derive(Clone, Copy, PartialEq)]
pub struct Vertices {
    len: usize,
    v: [[f64; 2]; MAX_VERTICES],
}

impl Vertices {
    /// No vertices (the rectangle's and the disk's).
    pub const EMPTY: Vertices = Vertices { len: 0, v: [[0.0; 2]; MAX_VERTICES] };

    /// The vertices of `points`.
    ///
    /// # Errors
    /// More than [`MAX_VERTICES`] points.
    pub fn new(points: &[[f64; 2]]) -> Result<Self, SettingsError> {
        if points.len() > MAX_VERTICES {
            return Err(SettingsError::Invalid {
                name: "slider.vertices",
                value: points.len() as f64,
                reason: "too many vertices (at most 64)",
            });
        }
        let mut out = Self::EMPTY;
        out.v[..points.len()].copy_from_slice(points);
        out.len = points.len();
        Ok(out)
    }

    /// The vertices.
    pub fn as_slice(&self) -> &[[f64; 2]] {
        &self.v[..self.len]
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl Default for Vertices {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl std::fmt::Debug for Vertices {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

impl Serialize for Vertices {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.as_slice().serialize(s)
    }
}

impl<'de> Deserialize<'de> for Vertices {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v: Vec<[f64; 2]> = Vec::deserialize(d)?;
        Vertices::new(&v).map_err(serde::de::Error::custom)
    }
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_zero_usize(v: &usize) -> bool {
    *v == 0
}

/// Physical parameters of a slider. Defaults are the paper's square (model §1).
///
/// The polygon's fields (`vertices`, `face`, `c`) are left out of the serialized form when
/// unset, so a rectangle's or a disk's document is the same as before polygons existed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SliderParams {
    /// The outline.
    pub shape: Shape,
    /// Rectangle: side length along body x, the pushing direction [m].
    pub a: f64,
    /// Rectangle: side length along body y, the length of the pushed face [m].
    pub b: f64,
    /// Disk: radius [m].
    pub radius: f64,
    /// Mass [kg].
    pub mass: f64,
    /// Gravitational acceleration [m/s²].
    pub gravity: f64,
    /// Slider-table friction coefficient [-], in (0, 1].
    pub mu_g: f64,
    /// Scale applied to `m_max` to model a different pressure distribution than the uniform
    /// one (1 = uniform). Used by the plant to create controller/plant mismatch in `c`.
    /// The equivalent pressure ring `c` must lie inside the slider.
    pub pressure_scale: f64,
    /// Polygon: the outline's boundary vertices, counter-clockwise, in the body frame (origin
    /// at the centre of mass), collinear vertices merged (as [`Outline::vertices`] gives them).
    #[serde(skip_serializing_if = "Vertices::is_empty")]
    pub vertices: Vertices,
    /// Polygon: the pushed face, the edge from vertex `face` to vertex `face + 1`.
    #[serde(skip_serializing_if = "is_zero_usize")]
    pub face: usize,
    /// Polygon: an explicit limit-surface length `c = m_max / f_max` [m] replacing the
    /// uniform-pressure integral (0: computed from the outline).
    #[serde(skip_serializing_if = "is_zero")]
    pub c: f64,
}

impl Default for SliderParams {
    fn default() -> Self {
        Self {
            shape: Shape::Rectangle,
            a: 0.09,
            b: 0.09,
            radius: 0.045,
            mass: 0.827,
            gravity: 9.81,
            mu_g: 0.35,
            pressure_scale: 1.0,
            vertices: Vertices::EMPTY,
            face: 0,
            c: 0.0,
        }
    }
}

impl SliderParams {
    /// The paper's disk (model §11): radius 0.045 m, the square's mass and friction.
    pub fn disk() -> Self {
        Self { shape: Shape::Disk, ..Default::default() }
    }

    /// A polygon slider pushed on face `face` of `outline`, with the paper's mass and friction
    /// (change them on the result). Checked when the slider is built ([`Slider::new`]).
    ///
    /// # Errors
    /// More than [`MAX_VERTICES`] vertices.
    pub fn polygon(outline: &Outline, face: usize) -> Result<Self, SettingsError> {
        Ok(Self { shape: Shape::Polygon, vertices: Vertices::new(outline.vertices())?, face, ..Default::default() })
    }

    /// The T of Push-T in metres (model §14): [`Outline::tee`] with `s = 0.03` m (a 0.12 m
    /// bar), pushed on `face`, with the paper's square's mass and friction.
    pub fn tee(face: usize) -> Self {
        let outline = Outline::tee(TEE_S).expect("the tee is a valid outline");
        Self::polygon(&outline, face).expect("the tee has 8 vertices")
    }

    /// Checks every field: positive finite geometry and mass, friction in (0, 1], and a
    /// pressure distribution whose equivalent ring `c` lies inside the slider. A polygon's
    /// outline is checked by [`Slider::new`].
    pub fn validate(&self) -> Result<(), SettingsError> {
        match self.shape {
            Shape::Rectangle => {
                positive("slider.a", self.a)?;
                positive("slider.b", self.b)?;
            }
            Shape::Disk => positive("slider.radius", self.radius)?,
            Shape::Polygon => {
                if self.vertices.len < 3 {
                    return Err(SettingsError::Other {
                        name: "slider.vertices",
                        reason: "a polygon slider needs at least 3 vertices",
                    });
                }
                if self.face >= self.vertices.len {
                    return Err(SettingsError::Invalid {
                        name: "slider.face",
                        value: self.face as f64,
                        reason: "names no face of the outline (faces are numbered from 0)",
                    });
                }
                if !(self.c == 0.0 || (self.c.is_finite() && self.c > 0.0)) {
                    return Err(SettingsError::Invalid {
                        name: "slider.c",
                        value: self.c,
                        reason: "must be finite and > 0 (or 0: from the outline)",
                    });
                }
            }
        }
        if self.shape != Shape::Polygon && (!self.vertices.is_empty() || self.face != 0 || self.c != 0.0) {
            return Err(SettingsError::Other {
                name: "slider.shape",
                reason: "vertices, face and c belong to a polygon slider (shape \"polygon\")",
            });
        }
        positive("slider.mass", self.mass)?;
        positive("slider.gravity", self.gravity)?;
        friction("slider.mu_g", self.mu_g)?;
        positive("slider.pressure_scale", self.pressure_scale)?;
        if self.shape == Shape::Disk && self.pressure_scale * 2.0 / 3.0 > 1.0 {
            // c = scale 2r/3 is the radius of the ring carrying the load: beyond r it would
            // press outside the disk.
            return Err(SettingsError::Invalid {
                name: "slider.pressure_scale",
                value: self.pressure_scale,
                reason: "puts the disk's pressure ring (c = scale * 2r/3) outside the disk; must be <= 1.5",
            });
        }
        Ok(())
    }
}

impl SliderParams {
    /// The name the slider's shipped models go by: `square`, `disk`, `tee-face<k>` for the T
    /// of model §14 on face `k` (its outline and computed `c`), `polygon` for any other outline
    /// (none is shipped).
    pub fn model_name(&self) -> String {
        match self.shape {
            Shape::Rectangle => "square".into(),
            Shape::Disk => "disk".into(),
            Shape::Polygon if self.c == 0.0 && self.vertices == SliderParams::tee(self.face).vertices => {
                format!("tee-face{}", self.face)
            }
            Shape::Polygon => "polygon".into(),
        }
    }

    /// The support's area [m²]; `NaN` for a polygon whose vertices are not a valid outline.
    pub fn area(&self) -> f64 {
        match self.shape {
            Shape::Rectangle => self.a * self.b,
            Shape::Disk => std::f64::consts::PI * self.radius * self.radius,
            Shape::Polygon => self.outline().map(|o| o.area()).unwrap_or(f64::NAN),
        }
    }

    /// A polygon's outline, rebuilt from its vertices (allocates; for construction and
    /// reports, not the control path).
    ///
    /// # Errors
    /// Not a polygon, or vertices that are not a valid outline with the centre of mass (the
    /// origin) inside, or that are not already clean (collinear vertices merged: the face
    /// numbering would change).
    pub fn outline(&self) -> Result<Outline, SettingsError> {
        if self.shape != Shape::Polygon {
            return Err(SettingsError::Other { name: "slider.shape", reason: "only a polygon slider has vertices" });
        }
        let outline = Outline::polygon(self.vertices.as_slice(), Some([0.0, 0.0]))?;
        if outline.vertices().len() != self.vertices.len {
            return Err(SettingsError::Other {
                name: "slider.vertices",
                reason:
                    "has collinear or repeated vertices; give the outline's own vertices (faces are numbered on them)",
            });
        }
        Ok(outline)
    }
}

pub(crate) fn positive(name: &'static str, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SettingsError::Invalid { name, value: v, reason: "must be finite and > 0" })
    }
}

pub(crate) fn friction(name: &'static str, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v > 0.0 && v <= 1.0 {
        Ok(())
    } else {
        Err(SettingsError::Invalid { name, value: v, reason: "friction must lie in (0, 1]" })
    }
}

/// `∫ |r| dA` over the rectangle `[-a/2, a/2] x [-b/2, b/2]`, in closed form.
///
/// For a rectangle with half sides `p, q` and diagonal `d`, the integral over one quadrant is
/// `(2 p q d + p³ ln((q + d)/p) + q³ ln((p + d)/q)) / 6`.
pub fn rect_polar_moment_abs(a: f64, b: f64) -> f64 {
    let (p, q) = (0.5 * a, 0.5 * b);
    let d = (p * p + q * q).sqrt();
    4.0 * (2.0 * p * q * d + p.powi(3) * ((q + d) / p).ln() + q.powi(3) * ((p + d) / q).ln()) / 6.0
}

/// `∫ |r| dA` over the rectangle by composite Gauss-Legendre quadrature (`n` x `n` cells of
/// 5 x 5 points); the independent check of [`rect_polar_moment_abs`].
pub fn rect_polar_moment_abs_numeric(a: f64, b: f64, n: usize) -> f64 {
    const X: [f64; 5] =
        [-0.906_179_845_938_664, -0.538_469_310_105_683, 0.0, 0.538_469_310_105_683, 0.906_179_845_938_664];
    const W: [f64; 5] = [
        0.236_926_885_056_189,
        0.478_628_670_499_366,
        0.568_888_888_888_889,
        0.478_628_670_499_366,
        0.236_926_885_056_189,
    ];
    let (hx, hy) = (a / n as f64, b / n as f64);
    let mut sum = 0.0;
    for i in 0..n {
        for j in 0..n {
            let (cx, cy) = (-0.5 * a + (i as f64 + 0.5) * hx, -0.5 * b + (j as f64 + 0.5) * hy);
            for (xi, wi) in X.iter().zip(W) {
                for (yj, wj) in X.iter().zip(W) {
                    let (x, y) = (cx + 0.5 * hx * xi, cy + 0.5 * hy * yj);
                    sum += wi * wj * (x * x + y * y).sqrt();
                }
            }
        }
    }
    sum * 0.25 * hx * hy
}

/// The ellipsoidal limit surface of a slider: `t = A w`, `A = diag(a11, a11, a33)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitSurface {
    /// Maximum friction force `mu_g m g` [N].
    pub f_max: f64,
    /// Maximum friction moment [N m].
    pub m_max: f64,
    /// `A_11 = A_22 = 2 / f_max²` [1/N² scaled to m/s per N].
    pub a11: f64,
    /// `A_33 = 2 / m_max²`.
    pub a33: f64,
}

impl LimitSurface {
    /// `c = m_max / f_max` [m], the limit surface's characteristic length.
    pub fn c(&self) -> f64 {
        self.m_max / self.f_max
    }
}

/// The contact frame at contact coordinate `s` (body frame; module docs): the boundary point
/// `r`, the inward normal `n`, the unit tangent `d` (towards increasing `s`) and their
/// derivatives with respect to `s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Boundary point `r(s)`.
    pub r: [f64; 2],
    /// Inward unit normal.
    pub n: [f64; 2],
    /// Unit tangent, the direction of `dr/ds`.
    pub d: [f64; 2],
    /// `dr/ds`.
    pub dr: [f64; 2],
    /// `dn/ds`.
    pub dn: [f64; 2],
    /// `dd/ds`.
    pub dd: [f64; 2],
}

/// A body-frame point seen from the boundary: [`Slider::locate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Located {
    /// Contact coordinate of the nearest point of the pushed boundary (unclamped).
    pub s: f64,
    /// Distance outside the boundary along `-n` (negative: inside).
    pub gap: f64,
    /// Whether the point faces the pushable part of the boundary: the rectangle's pushed face
    /// (`|y| <= b/2`, not beyond the centre line), the disk's half facing body `-x`
    /// (`|φ| <= π/2`).
    pub on_face: bool,
    /// The frame at `s`, with `n` and `d` evaluated at the point's own direction.
    pub frame: Frame,
}

/// A polygon's pushed face: the contact frame of [`crate::outline::Face`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct PushedFace {
    /// Midpoint `m_k` (`p = 0`), body frame.
    mid: [f64; 2],
    /// Inward unit normal `n_k`.
    n: [f64; 2],
    /// Unit tangent `d_k`.
    d: [f64; 2],
    /// Half its length `L_k / 2`.
    half: f64,
}

/// A validated slider: its parameters and limit surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slider {
    params: SliderParams,
    ls: LimitSurface,
    /// The pushed face of a polygon (unused otherwise).
    face: PushedFace,
}

impl Slider {
    /// Validates the parameters and computes the limit surface.
    pub fn new(params: SliderParams) -> Result<Self, SettingsError> {
        params.validate()?;
        let f_max = params.mu_g * params.mass * params.gravity;
        let mut face = PushedFace::default();
        let m_max = match params.shape {
            Shape::Rectangle => {
                let area = params.a * params.b;
                params.pressure_scale
                    * params.mu_g
                    * (params.mass * params.gravity / area)
                    * rect_polar_moment_abs(params.a, params.b)
            }
            // ∫|r| dA = 2π r³/3 over an area π r².
            Shape::Disk => {
                params.pressure_scale * params.mu_g * params.mass * params.gravity * (2.0 / 3.0) * params.radius
            }
            Shape::Polygon => {
                let outline = params.outline()?;
                let f = outline.faces(0.0, 0.0)?[params.face];
                face = PushedFace { mid: f.midpoint, n: f.normal, d: f.tangent, half: 0.5 * f.length };
                let c = params.pressure_scale * if params.c > 0.0 { params.c } else { outline.c() };
                let reach = outline.vertices().iter().map(|v| v[0].hypot(v[1])).fold(0.0, f64::max);
                if c >= reach {
                    return Err(SettingsError::Invalid {
                        name: "slider.c",
                        value: c,
                        reason: "puts the pressure's equivalent ring (c times pressure_scale) outside the outline",
                    });
                }
                c * f_max
            }
        };
        let ls = LimitSurface { f_max, m_max, a11: 2.0 / (f_max * f_max), a33: 2.0 / (m_max * m_max) };
        Ok(Self { params, ls, face })
    }

    /// The pushed face of a polygon (its contact frame and the range a round pusher of
    /// `pusher_radius` reaches on it, [`Outline::faces`]); `None` for the rectangle and the disk.
    ///
    /// # Errors
    /// A negative or non-finite radius.
    pub fn pushed_face(&self, pusher_radius: f64) -> Result<Option<Face>, SettingsError> {
        if self.params.shape != Shape::Polygon {
            return Ok(None);
        }
        Ok(Some(self.params.outline()?.faces(pusher_radius, 0.0)?[self.params.face]))
    }

    /// The paper's disk (model §11).
    pub fn disk() -> Self {
        Self::new(SliderParams::disk()).expect("the paper's disk is valid")
    }

    /// The parameters it was built from.
    pub fn params(&self) -> &SliderParams {
        &self.params
    }

    /// The outline.
    pub fn shape(&self) -> Shape {
        self.params.shape
    }

    /// The limit surface.
    pub fn limit_surface(&self) -> &LimitSurface {
        &self.ls
    }

    /// Whether the normal turns along the boundary (`dn/ds != 0`): the dynamics then depend
    /// on `s` through the force direction too, which adds structural nonzeros to `∂f/∂x`.
    pub fn curved(&self) -> bool {
        match self.params.shape {
            Shape::Rectangle | Shape::Polygon => false,
            Shape::Disk => true,
        }
    }

    /// Largest `|s|` of the pushable boundary: `b/2` (rectangle), [`DISK_PHI_MAX`] (disk),
    /// `L_k/2` (polygon face `k`; [`crate::Model::p_max`] narrows it for a round pusher).
    pub fn s_max(&self) -> f64 {
        match self.params.shape {
            Shape::Rectangle => 0.5 * self.params.b,
            Shape::Disk => DISK_PHI_MAX,
            Shape::Polygon => self.face.half,
        }
    }

    /// The length of the pushed face: `b` (rectangle), `L_k` (polygon), 0 (the disk has no
    /// flat face).
    pub fn face_length(&self) -> f64 {
        match self.params.shape {
            Shape::Rectangle => self.params.b,
            Shape::Disk => 0.0,
            Shape::Polygon => 2.0 * self.face.half,
        }
    }

    /// Whether contacts a fixed boundary distance apart (a line pusher's two ends) fit: only
    /// a flat face takes a bar flush.
    pub fn has_flat_face(&self) -> bool {
        self.params.shape != Shape::Disk
    }

    /// The pusher heading relative to the slider's that puts a line pusher's bar (its frame's
    /// `y` axis) along the pushed face's `d`: 0 on the rectangle, `atan2(d_y, d_x) - π/2` on a
    /// polygon face.
    pub fn face_angle(&self) -> f64 {
        match self.params.shape {
            Shape::Polygon => self.face.d[1].atan2(self.face.d[0]) - std::f64::consts::FRAC_PI_2,
            _ => 0.0,
        }
    }

    /// Whether the slider is its own mirror image about the line through its centre of mass
    /// along the pushed face's normal, with the pushed face mapped onto itself (model §7's
    /// symmetry, the classifier's and the dataset's): the rectangle and the disk always; a
    /// polygon when its outline is (to 1e-9 of its size).
    pub fn mirror_symmetric(&self) -> bool {
        if self.params.shape != Shape::Polygon {
            return true;
        }
        let v = self.params.vertices.as_slice();
        let f = &self.face;
        let size = v.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
        let tol = 1e-9 * size;
        // The face's midpoint on the axis, and every vertex's mirror image a vertex.
        let on_axis = (f.mid[0] * f.n[1] - f.mid[1] * f.n[0]).abs() <= tol;
        let mirror = |p: &[f64; 2]| {
            let k = 2.0 * (p[0] * f.n[0] + p[1] * f.n[1]);
            [k * f.n[0] - p[0], k * f.n[1] - p[1]]
        };
        on_axis
            && v.iter().all(|p| {
                let m = mirror(p);
                v.iter().any(|q| (q[0] - m[0]).hypot(q[1] - m[1]) <= tol)
            })
    }

    /// The moment arm of the pushed face's normal about the centre of mass, `m_k x n_k`, and
    /// `d_k x n_k` (`(0, -1)` on the rectangle, whose normal line through `p = 0` passes
    /// through the centre). The moment of a normal force `f_n` at `p` is
    /// `(m x n + p d x n) f_n`.
    pub fn face_moment_arms(&self) -> (f64, f64) {
        let f = self.frame(0.0);
        (f.r[0] * f.n[1] - f.r[1] * f.n[0], f.d[0] * f.n[1] - f.d[1] * f.n[0])
    }

    /// The frame at contact coordinate `s` (module docs).
    pub fn frame(&self, s: f64) -> Frame {
        match self.params.shape {
            Shape::Rectangle => Frame {
                r: [-0.5 * self.params.a, s],
                n: [1.0, 0.0],
                d: [0.0, 1.0],
                dr: [0.0, 1.0],
                dn: [0.0, 0.0],
                dd: [0.0, 0.0],
            },
            Shape::Disk => {
                let r = self.params.radius;
                let (sn, cs) = s.sin_cos();
                Frame {
                    r: [-r * cs, r * sn],
                    n: [cs, -sn],
                    d: [sn, cs],
                    dr: [r * sn, r * cs],
                    dn: [-sn, -cs],
                    dd: [cs, -sn],
                }
            }
            Shape::Polygon => {
                let f = &self.face;
                Frame {
                    r: [f.mid[0] + s * f.d[0], f.mid[1] + s * f.d[1]],
                    n: f.n,
                    d: f.d,
                    dr: f.d,
                    dn: [0.0, 0.0],
                    dd: [0.0, 0.0],
                }
            }
        }
    }

    /// A body-frame point `q` seen from the boundary (see [`Located`]): for the rectangle
    /// `s = q.y`, gap `-a/2 - q.x`; for the disk `φ = atan2(q.y, -q.x)`, gap `|q| - r`.
    pub fn locate(&self, q: [f64; 2]) -> Located {
        self.locate_inflated(q, 0.0)
    }

    /// [`Slider::locate`] against the outline grown outwards by `margin` (a round tip's
    /// radius): the gap of a tip centred at `q`.
    pub fn locate_inflated(&self, q: [f64; 2], margin: f64) -> Located {
        match self.params.shape {
            Shape::Rectangle => {
                let (ha, hb) = (0.5 * self.params.a, 0.5 * self.params.b);
                Located {
                    s: q[1],
                    gap: -ha - margin - q[0],
                    on_face: q[1].abs() <= hb && q[0] <= 0.0,
                    frame: self.frame(q[1]),
                }
            }
            Shape::Disk => {
                let rho = q[0].hypot(q[1]);
                let phi = q[1].atan2(-q[0]);
                Located {
                    s: phi,
                    gap: rho - (self.params.radius + margin),
                    on_face: q[0] <= 0.0,
                    frame: self.frame(phi),
                }
            }
            Shape::Polygon => self.locate_polygon(q, margin),
        }
    }

    /// [`Slider::locate_inflated`] on a polygon: `s` on the pushed face's line, the gap and
    /// frame at the nearest point of the whole outline (an edge's normal inside an edge, the
    /// direction to the corner at a corner). Allocation-free.
    fn locate_polygon(&self, q: [f64; 2], margin: f64) -> Located {
        let v = self.params.vertices.as_slice();
        let f = &self.face;
        let s = (q[0] - f.mid[0]) * f.d[0] + (q[1] - f.mid[1]) * f.d[1];
        let (mut best, mut point, mut normal, mut at_corner) = (f64::INFINITY, q, f.n, false);
        let mut inside = false;
        for k in 0..v.len() {
            let (a, b) = (v[k], v[(k + 1) % v.len()]);
            let e = [b[0] - a[0], b[1] - a[1]];
            let l2 = e[0] * e[0] + e[1] * e[1];
            let t = (((q[0] - a[0]) * e[0] + (q[1] - a[1]) * e[1]) / l2).clamp(0.0, 1.0);
            let c = [a[0] + t * e[0], a[1] + t * e[1]];
            let d2 = (q[0] - c[0]).powi(2) + (q[1] - c[1]).powi(2);
            if d2 < best {
                let l = l2.sqrt();
                (best, point, normal, at_corner) = (d2, c, [-e[1] / l, e[0] / l], t == 0.0 || t == 1.0);
            }
            // Crossing number (half-open in y) for inside.
            if (a[1] > q[1]) != (b[1] > q[1]) && q[0] < a[0] + (q[1] - a[1]) / (b[1] - a[1]) * e[0] {
                inside = !inside;
            }
        }
        let dist = best.sqrt();
        if at_corner && !inside && dist > 0.0 {
            normal = [(point[0] - q[0]) / dist, (point[1] - q[1]) / dist];
        }
        let gap = if inside { -dist } else { dist } - margin;
        let d = [normal[1], -normal[0]];
        Located {
            s,
            gap,
            on_face: true,
            frame: Frame { r: point, n: normal, d, dr: d, dn: [0.0, 0.0], dd: [0.0, 0.0] },
        }
    }

    /// The sampling standard deviation of the contact coordinate's error (model §7, §11):
    /// 0.025 m on the rectangle, 0.55 rad on the disk (the same arc length), on a polygon's
    /// face the rectangle's share of its face, `0.025 L_k / 0.09`.
    pub fn contact_error_std(&self) -> f64 {
        match self.params.shape {
            Shape::Rectangle => 0.025,
            Shape::Disk => 0.55,
            Shape::Polygon => 0.025 * 2.0 * self.face.half / 0.09,
        }
    }

    /// The outline as a closed polygon in the body frame (counter-clockwise, `n` points; a
    /// rectangle gives its 4 corners whatever `n`). For drawing and logs.
    pub fn outline(&self, n: usize) -> Vec<[f64; 2]> {
        match self.params.shape {
            Shape::Rectangle => {
                let (ha, hb) = (0.5 * self.params.a, 0.5 * self.params.b);
                vec![[-ha, -hb], [ha, -hb], [ha, hb], [-ha, hb]]
            }
            Shape::Disk => {
                let n = n.max(8);
                let r = self.params.radius;
                (0..n)
                    .map(|k| {
                        let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                        [r * a.cos(), r * a.sin()]
                    })
                    .collect()
            }
            Shape::Polygon => self.params.vertices.as_slice().to_vec(),
        }
    }

    /// The sticking nominal of a point pusher at forward speed `vx` on a path of curvature
    /// `kappa` (changing at `dkappa_dt`), model §4 and §11: `(s*, f_n*, f_t*, ṡ*, Δθ*)` with
    /// `Δθ*` the slider's heading relative to the path tangent.
    ///
    /// * Rectangle: `f_t* = 0`, the contact moves to `p* = -(A_11/A_33) kappa` to make the
    ///   moment, `Δθ* = 0`.
    /// * Polygon face: `f_t* = 0` as on the rectangle; the body moves along `n`, so the heading
    ///   relative to the path is `Δθ* = -atan2(n_y, n_x)`, and the moment
    ///   `(m x n + p d x n) f_n = vx kappa / A_33` puts the contact at
    ///   `p* = ((A_11/A_33) kappa - m x n) / (d x n)` ([`Slider::face_moment_arms`]).
    /// * Disk: the normal force passes through the centre, so the moment comes from
    ///   `f_t* = -vx kappa / (A_33 r)` at `φ* = 0`, `f_n* = sqrt((vx/A_11)² - f_t*²)`; the body
    ///   velocity then points `β = atan2(f_t*, f_n*)` from body x and `Δθ* = -β`. (On paths
    ///   whose curvature changes, `dβ/dt` is left out of the twist.)
    pub fn point_nominal(&self, vx: f64, kappa: f64, dkappa_dt: f64) -> (f64, f64, f64, f64, f64) {
        let ls = &self.ls;
        let fn_total = vx / ls.a11;
        match self.params.shape {
            Shape::Rectangle => {
                let ratio = ls.a11 / ls.a33;
                (-ratio * kappa, fn_total, 0.0, -ratio * dkappa_dt, 0.0)
            }
            Shape::Disk => {
                let ft = -vx * kappa / (ls.a33 * self.params.radius);
                let fnn = (fn_total * fn_total - ft * ft).max(0.0).sqrt();
                (0.0, fnn, ft, 0.0, -ft.atan2(fnn))
            }
            Shape::Polygon => {
                let ratio = ls.a11 / ls.a33;
                let (mn, dn) = self.face_moment_arms();
                let n = self.face.n;
                ((ratio * kappa - mn) / dn, fn_total, 0.0, ratio * dkappa_dt / dn, -n[1].atan2(n[0]))
            }
        }
    }
}

impl Default for Slider {
    fn default() -> Self {
        Self::new(SliderParams::default()).expect("default slider parameters are valid")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn square_closed_form_matches_spec() {
        let s = Slider::default();
        let ls = s.limit_surface();
        let closed = 0.35 * 0.827 * 9.81 * 0.09 * (2f64.sqrt() + (1.0 + 2f64.sqrt()).ln()) / 6.0;
        assert_relative_eq!(ls.m_max, closed, max_relative = 1e-12);
        assert_relative_eq!(ls.m_max, 0.097_775_0, epsilon = 5e-8);
        assert_relative_eq!(ls.c(), 0.034_433_8, epsilon = 5e-8);
        assert_relative_eq!(ls.f_max, 0.35 * 0.827 * 9.81, max_relative = 1e-15);
    }

    #[test]
    fn rectangle_closed_form_matches_quadrature() {
        for (a, b) in [(0.09, 0.09), (0.05, 0.12), (0.2, 0.03), (1.0, 1.0)] {
            let c = rect_polar_moment_abs(a, b);
            let n = rect_polar_moment_abs_numeric(a, b, 40);
            assert_relative_eq!(c, n, max_relative = 1e-7);
        }
    }

    #[test]
    fn disk_closed_form_matches_spec() {
        let d = Slider::disk();
        let ls = d.limit_surface();
        assert_relative_eq!(ls.c(), 0.03, epsilon = 1e-15);
        assert_relative_eq!(ls.f_max, 0.35 * 0.827 * 9.81, max_relative = 1e-15);
        assert_relative_eq!(ls.m_max, (2.0 / 3.0) * 0.35 * 0.827 * 9.81 * 0.045, max_relative = 1e-14);
    }

    #[test]
    fn disk_frames_match_spec_and_derivatives() {
        let d = Slider::disk();
        let f0 = d.frame(0.0);
        assert_eq!((f0.r, f0.n, f0.d), ([-0.045, 0.0], [1.0, 0.0], [0.0, 1.0]));
        for phi in [-0.9, -0.3, 0.0, 0.4, 1.0] {
            let (f, h) = (d.frame(phi), 1e-6);
            let (fp, fm) = (d.frame(phi + h), d.frame(phi - h));
            for i in 0..2 {
                assert_relative_eq!(f.dr[i], (fp.r[i] - fm.r[i]) / (2.0 * h), epsilon = 1e-9);
                assert_relative_eq!(f.dn[i], (fp.n[i] - fm.n[i]) / (2.0 * h), epsilon = 1e-9);
                assert_relative_eq!(f.dd[i], (fp.d[i] - fm.d[i]) / (2.0 * h), epsilon = 1e-9);
            }
            // n points from r to the centre, d along dr/ds.
            assert_relative_eq!(f.n[0], -f.r[0] / 0.045, epsilon = 1e-15);
            assert_relative_eq!(f.n[1], -f.r[1] / 0.045, epsilon = 1e-15);
            let loc = d.locate([1.2 * f.r[0], 1.2 * f.r[1]]);
            assert_relative_eq!(loc.s, phi, epsilon = 1e-12);
            assert_relative_eq!(loc.gap, 0.2 * 0.045, epsilon = 1e-12);
            assert!(loc.on_face);
        }
        assert!(!d.locate([0.01, 0.0]).on_face);
    }

    #[test]
    fn disk_nominal_ratio_matches_spec() {
        let d = Slider::disk();
        for sign in [1.0, -1.0] {
            let (s, fnn, ft, sd, dth) = d.point_nominal(0.05, sign / 0.15, 0.0);
            assert_eq!((s, sd), (0.0, 0.0));
            // The ratio 0.133 of model §11 is f_t*/|F| = sin β = c²/(R r) = 0.1333; the tangent
            // f_t*/f_n* = tan β is 0.1345.
            let sb = (0.03f64 * 0.03) / (0.15 * 0.045);
            assert_relative_eq!(ft / fnn.hypot(ft), -sign * sb, epsilon = 1e-12);
            assert_relative_eq!(ft / fnn.hypot(ft), -sign * 0.133, epsilon = 5e-4);
            assert_relative_eq!(ft / fnn, -sign * sb / (1.0 - sb * sb).sqrt(), epsilon = 1e-12);
            assert_relative_eq!(dth, -(ft / fnn).atan(), epsilon = 1e-15);
            let ls = d.limit_surface();
            assert_relative_eq!(ls.a11 * fnn.hypot(ft), 0.05, max_relative = 1e-14);
        }
    }

    #[test]
    fn bad_disks_are_rejected() {
        for p in [
            SliderParams { radius: 0.0, ..SliderParams::disk() },
            SliderParams { radius: -0.01, ..SliderParams::disk() },
            SliderParams { radius: f64::INFINITY, ..SliderParams::disk() },
            SliderParams { pressure_scale: 1.6, ..SliderParams::disk() },
        ] {
            let e = Slider::new(p).unwrap_err().to_string();
            assert!(e.contains("radius") || e.contains("outside the disk"), "{e}");
        }
        // The rectangle's sides are not checked for a disk, nor the radius for a rectangle.
        assert!(Slider::new(SliderParams { a: 0.0, ..SliderParams::disk() }).is_ok());
        assert!(Slider::new(SliderParams { radius: 0.0, ..Default::default() }).is_ok());
    }

    #[test]
    fn bad_parameters_are_rejected() {
        for p in [
            SliderParams { a: 0.0, ..Default::default() },
            SliderParams { b: -1.0, ..Default::default() },
            SliderParams { mass: f64::NAN, ..Default::default() },
            SliderParams { mu_g: 1.5, ..Default::default() },
            SliderParams { mu_g: 0.0, ..Default::default() },
        ] {
            assert!(Slider::new(p).is_err());
        }
    }
}
