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
//! A third convex shape adds a [`Shape`] variant and its arms here; the model and the MPC
//! only use frames.

use crate::error::SettingsError;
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
}

impl Shape {
    /// `"rectangle"` or `"disk"`.
    pub fn name(self) -> &'static str {
        match self {
            Shape::Rectangle => "rectangle",
            Shape::Disk => "disk",
        }
    }
}

/// The disk's contact-angle bound `|φ| <= 1.0` rad (model §11: the square's half face as arc
/// length on the paper's disk).
pub const DISK_PHI_MAX: f64 = 1.0;

/// Physical parameters of a slider. Defaults are the paper's square (model §1).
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
        }
    }
}

impl SliderParams {
    /// The paper's disk (model §11): radius 0.045 m, the square's mass and friction.
    pub fn disk() -> Self {
        Self { shape: Shape::Disk, ..Default::default() }
    }

    /// Checks every field: positive finite geometry and mass, friction in (0, 1], and a
    /// pressure distribution whose equivalent ring `c` lies inside the slider.
    pub fn validate(&self) -> Result<(), SettingsError> {
        match self.shape {
            Shape::Rectangle => {
                positive("slider.a", self.a)?;
                positive("slider.b", self.b)?;
            }
            Shape::Disk => positive("slider.radius", self.radius)?,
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

/// A validated slider: its parameters and limit surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slider {
    params: SliderParams,
    ls: LimitSurface,
}

impl Slider {
    /// Validates the parameters and computes the limit surface.
    pub fn new(params: SliderParams) -> Result<Self, SettingsError> {
        params.validate()?;
        let f_max = params.mu_g * params.mass * params.gravity;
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
        };
        let ls = LimitSurface { f_max, m_max, a11: 2.0 / (f_max * f_max), a33: 2.0 / (m_max * m_max) };
        Ok(Self { params, ls })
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
            Shape::Rectangle => false,
            Shape::Disk => true,
        }
    }

    /// Largest `|s|` of the pushable boundary: `b/2` (rectangle), [`DISK_PHI_MAX`] (disk).
    pub fn s_max(&self) -> f64 {
        match self.params.shape {
            Shape::Rectangle => 0.5 * self.params.b,
            Shape::Disk => DISK_PHI_MAX,
        }
    }

    /// Whether contacts a fixed boundary distance apart (a line pusher's two ends) fit: only
    /// a flat face takes a bar flush.
    pub fn has_flat_face(&self) -> bool {
        self.params.shape == Shape::Rectangle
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
        }
    }

    /// The sampling standard deviation of the contact coordinate's error (model §7, §11):
    /// 0.025 m on the rectangle, 0.55 rad on the disk (the same arc length).
    pub fn contact_error_std(&self) -> f64 {
        match self.params.shape {
            Shape::Rectangle => 0.025,
            Shape::Disk => 0.55,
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
        }
    }

    /// The sticking nominal of a point pusher at forward speed `vx` on a path of curvature
    /// `kappa` (changing at `dkappa_dt`), model §4 and §11: `(s*, f_n*, f_t*, ṡ*, Δθ*)` with
    /// `Δθ*` the slider's heading relative to the path tangent.
    ///
    /// * Rectangle: `f_t* = 0`, the contact moves to `p* = -(A_11/A_33) kappa` to make the
    ///   moment, `Δθ* = 0`.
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
