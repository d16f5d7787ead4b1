//! Slider geometry and its ellipsoidal limit surface (SPEC §1).
//!
//! The slider is a rectangle of sides `a` (body x) and `b` (body y) pressing uniformly on
//! the table. With table friction `mu_g`:
//!
//! * `f_max = mu_g m g`,
//! * `m_max = mu_g (m g / area) ∫ |r| dA` (closed form for a square:
//!   `mu_g m g a (sqrt(2) + ln(1 + sqrt(2))) / 6`),
//! * `H(w) = 1/2 wᵀ A w` with `A = diag(2/f_max², 2/f_max², 2/m_max²)`, and the body twist
//!   of the slider under wrench `w` is `t = A w` (maximal dissipation).

use crate::error::SettingsError;
use serde::{Deserialize, Serialize};

/// Physical parameters of a rectangular slider. Defaults are the paper's (SPEC §1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SliderParams {
    /// Side length along body x, the pushing direction [m].
    pub a: f64,
    /// Side length along body y, the length of the pushed face [m].
    pub b: f64,
    /// Mass [kg].
    pub mass: f64,
    /// Gravitational acceleration [m/s²].
    pub gravity: f64,
    /// Slider-table friction coefficient [-], in (0, 1].
    pub mu_g: f64,
    /// Scale applied to `m_max` to model a different pressure distribution than the uniform
    /// one (1 = uniform). Used by the plant to create controller/plant mismatch in `c`.
    pub pressure_scale: f64,
}

impl Default for SliderParams {
    fn default() -> Self {
        Self { a: 0.09, b: 0.09, mass: 0.827, gravity: 9.81, mu_g: 0.35, pressure_scale: 1.0 }
    }
}

impl SliderParams {
    /// Checks every field: positive finite geometry and mass, friction in (0, 1].
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("slider.a", self.a)?;
        positive("slider.b", self.b)?;
        positive("slider.mass", self.mass)?;
        positive("slider.gravity", self.gravity)?;
        friction("slider.mu_g", self.mu_g)?;
        positive("slider.pressure_scale", self.pressure_scale)?;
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
        let area = params.a * params.b;
        let m_max = params.pressure_scale
            * params.mu_g
            * (params.mass * params.gravity / area)
            * rect_polar_moment_abs(params.a, params.b);
        let ls = LimitSurface { f_max, m_max, a11: 2.0 / (f_max * f_max), a33: 2.0 / (m_max * m_max) };
        Ok(Self { params, ls })
    }

    /// The parameters it was built from.
    pub fn params(&self) -> &SliderParams {
        &self.params
    }

    /// The limit surface.
    pub fn limit_surface(&self) -> &LimitSurface {
        &self.ls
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
