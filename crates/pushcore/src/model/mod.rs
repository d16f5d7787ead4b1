//! Quasi-static pusher-slider model (model §2-3).
//!
//! Body frame: origin at the slider's centre. The slider's outline is seen only through the
//! contact frames of `geometry.rs`: at contact coordinate `s` the boundary point `r(s)`, the
//! inward normal `n(s)` and the tangent `d(s)` (rectangle: `r = (-a/2, p)`, `n = (1, 0)`,
//! `d = (0, 1)`, `s = p`; disk: `s = φ`, model §11).
//!
//! State `x = [x, y, θ, s]` (slider pose in the world, the contact coordinate; `p` on the
//! rectangle). Contacts `c` sit at `r_c = r(s + o_c)`: `o = [0]` for the point pusher and
//! `o = [-d_w/2, +d_w/2]` for the line pusher (flat faces only). Input
//! `u = [f_n1 .. f_nC, f_t1 .. f_tC, ṡ]` (point: `[f_n, f_t, ṗ]`; line:
//! `[f_n1, f_n2, f_t1, f_t2, ṗ]`).
//!
//! ```text
//! F_c = n_c f_nc + d_c f_tc,    w = Σ_c [F_c ; r_c × F_c]
//!     (rectangle: Σ_c [f_nc, f_tc, -(p + o_c) f_nc - (a/2) f_tc]; disk: [F ; -r f_t])
//! t = A w                      (ellipsoidal limit surface, geometry.rs)
//! ẋ = f(x, u) = [R(θ) t_xy ; t_ω ; ṡ]
//! v_pusher = R(θ) [t_xy + t_ω (-r_y, r_x) + ṡ dr/ds]   at r = r(s), turning at t_ω
//! ```
//!
//! Contact modes (model §3), on top of `f_nc >= 0`, `|f_tc| <= mu_p f_nc`:
//! sticking `ṗ = 0`; sliding left `ṗ >= 0, f_tc = +mu_p f_nc`; sliding right
//! `ṗ <= 0, f_tc = -mu_p f_nc`. Both contacts of the line pusher share one mode.

use crate::error::{InputError, SettingsError};
use crate::geometry::{positive, Frame, LimitSurface, Shape, Slider, SliderParams};
use nalgebra::{Matrix4, SMatrix, Vector3, Vector4};
use serde::{Deserialize, Serialize};

/// State dimension.
pub const NX: usize = 4;
/// Largest input dimension (line pusher).
pub const MAX_NU: usize = 5;
/// Largest number of contacts.
pub const MAX_NC: usize = 2;

/// `[x, y, θ, p]`.
pub type State = Vector4<f64>;
/// An input padded to [`MAX_NU`]; only the first `nu` entries are meaningful.
pub type Input = [f64; MAX_NU];
/// `∂f/∂x`.
pub type JacX = Matrix4<f64>;
/// `∂f/∂u`, padded to [`MAX_NU`] columns (the columns past `nu` are zero).
pub type JacU = SMatrix<f64, NX, MAX_NU>;

/// Which pusher.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PusherKind {
    /// One frictional point contact (case A).
    Point,
    /// Two rigidly joined point contacts, `d_w` apart (case B).
    Line,
}

impl PusherKind {
    /// `"point"` or `"line"`.
    pub fn name(self) -> &'static str {
        match self {
            PusherKind::Point => "point",
            PusherKind::Line => "line",
        }
    }

    /// Parses `"point"` or `"line"`.
    pub fn parse(s: &str) -> Result<Self, SettingsError> {
        match s {
            "point" => Ok(PusherKind::Point),
            "line" => Ok(PusherKind::Line),
            _ => Err(SettingsError::Other { name: "pusher", reason: "must be \"point\" or \"line\"" }),
        }
    }

    /// Number of contacts.
    pub fn n_contacts(self) -> usize {
        match self {
            PusherKind::Point => 1,
            PusherKind::Line => 2,
        }
    }

    /// Input dimension `2 C + 1`.
    pub fn nu(self) -> usize {
        2 * self.n_contacts() + 1
    }
}

/// A contact mode, shared by all contacts of a pusher (model §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[repr(u8)]
pub enum Mode {
    /// `ṗ = 0`.
    Stick = 0,
    /// `ṗ >= 0`, `f_t = +mu_p f_n`.
    SlideLeft = 1,
    /// `ṗ <= 0`, `f_t = -mu_p f_n`.
    SlideRight = 2,
}

impl Mode {
    /// All modes in label order.
    pub const ALL: [Mode; 3] = [Mode::Stick, Mode::SlideLeft, Mode::SlideRight];

    /// From the label index 0, 1, 2.
    pub fn from_index(i: u8) -> Option<Mode> {
        Mode::ALL.get(i as usize).copied()
    }

    /// The mirrored mode (left and right swap).
    pub fn mirrored(self) -> Mode {
        match self {
            Mode::Stick => Mode::Stick,
            Mode::SlideLeft => Mode::SlideRight,
            Mode::SlideRight => Mode::SlideLeft,
        }
    }
}

/// Pusher parameters. Defaults are the paper's (model §1-2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PusherParams {
    /// Point or line pusher.
    pub kind: PusherKind,
    /// Pusher-slider friction coefficient [-], in [0, 1]. Zero is frictionless contact
    /// (model §14): the force is along the normal, the pusher slides freely along the face,
    /// and there is one contact mode ([`Model::frictionless`]).
    pub mu_p: f64,
    /// Distance between the line pusher's two contacts `d_w` [m] (unused by the point pusher).
    pub line_width: f64,
    /// The round tip's radius [m], which keeps a polygon face's contact range clear of an
    /// inner corner (model §14; [`crate::outline::Outline::faces`]). 0: an ideal point.
    /// Unused on the rectangle and the disk. Left out of the serialized form when 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub radius: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for PusherParams {
    fn default() -> Self {
        Self { kind: PusherKind::Point, mu_p: 0.3, line_width: 0.03, radius: 0.0 }
    }
}

/// A pusher-slider model: the slider, the pusher and the dynamics between them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    slider: Slider,
    pusher: PusherParams,
    offsets: [f64; MAX_NC],
    /// Largest `|p|` (see [`Model::p_max`]).
    p_max: f64,
}

impl Model {
    /// Validates both parameter sets. The line pusher must fit on the face (`d_w < b`).
    pub fn new(slider: SliderParams, pusher: PusherParams) -> Result<Self, SettingsError> {
        let slider = Slider::new(slider)?;
        if !(pusher.mu_p.is_finite() && (0.0..=1.0).contains(&pusher.mu_p)) {
            return Err(SettingsError::Invalid {
                name: "pusher.mu_p",
                value: pusher.mu_p,
                reason: "pusher friction must lie in [0, 1] (0: frictionless)",
            });
        }
        if pusher.mu_p == 0.0 && slider.curved() {
            return Err(SettingsError::Other {
                name: "pusher.mu_p",
                reason: "a frictionless pusher cannot turn a disk (its normal force passes through the centre)",
            });
        }
        if !(pusher.radius.is_finite() && pusher.radius >= 0.0) {
            return Err(SettingsError::Invalid {
                name: "pusher.radius",
                value: pusher.radius,
                reason: "must be finite and >= 0",
            });
        }
        // The reachable range of the reference point on the face, symmetric about p = 0.
        let reach = match slider.pushed_face(pusher.radius)? {
            Some(f) => {
                let r = f.p_max.min(-f.p_min);
                if r <= 0.0 {
                    return Err(SettingsError::Other {
                        name: "slider.face",
                        reason: "the pusher cannot reach this face (too short for its radius next to an inner corner)",
                    });
                }
                r
            }
            None => slider.s_max(),
        };
        let offsets = match pusher.kind {
            PusherKind::Point => [0.0, 0.0],
            PusherKind::Line if !slider.has_flat_face() => {
                return Err(SettingsError::Other {
                    name: "pusher.kind",
                    reason: "the line pusher needs a flat face; a disk takes the point pusher",
                });
            }
            PusherKind::Line => {
                positive("pusher.line_width", pusher.line_width)?;
                if pusher.line_width >= 2.0 * reach {
                    return Err(SettingsError::Invalid {
                        name: "pusher.line_width",
                        value: pusher.line_width,
                        reason: "must be smaller than the pushed face's length (b on the rectangle)",
                    });
                }
                [-0.5 * pusher.line_width, 0.5 * pusher.line_width]
            }
        };
        let p_max = match pusher.kind {
            PusherKind::Point => reach,
            PusherKind::Line => reach - 0.5 * pusher.line_width,
        };
        Ok(Self { slider, pusher, offsets, p_max })
    }

    /// The paper's model for `kind`.
    pub fn paper(kind: PusherKind) -> Self {
        Self::new(SliderParams::default(), PusherParams { kind, ..Default::default() })
            .expect("paper parameters are valid")
    }

    /// The paper's disk with the point pusher (model §11).
    pub fn disk() -> Self {
        Self::new(SliderParams::disk(), PusherParams::default()).expect("the paper's disk is valid")
    }

    /// The slider.
    pub fn slider(&self) -> &Slider {
        &self.slider
    }

    /// Frictionless contact (`mu_p = 0`, model §14): `f_t = 0` and `ṗ` free, one contact mode.
    /// Every schedule then plans as [`crate::mpc::Schedule::RELAXED`].
    pub fn frictionless(&self) -> bool {
        self.pusher.mu_p == 0.0
    }

    /// The pusher parameters.
    pub fn pusher(&self) -> &PusherParams {
        &self.pusher
    }

    /// Point or line.
    pub fn kind(&self) -> PusherKind {
        self.pusher.kind
    }

    /// Input dimension.
    pub fn nu(&self) -> usize {
        self.pusher.kind.nu()
    }

    /// Number of contacts.
    pub fn n_contacts(&self) -> usize {
        self.pusher.kind.n_contacts()
    }

    /// Index of `f_nc` in the input.
    pub fn fn_index(&self, c: usize) -> usize {
        c
    }

    /// Index of `f_tc` in the input.
    pub fn ft_index(&self, c: usize) -> usize {
        self.n_contacts() + c
    }

    /// Index of `ṗ` in the input.
    pub fn pdot_index(&self) -> usize {
        2 * self.n_contacts()
    }

    /// Offset `o_c` of contact `c` from the pusher coordinate `p` along the face.
    pub fn contact_offset(&self, c: usize) -> f64 {
        self.offsets[c]
    }

    /// Largest `|s|` that keeps every contact on the pushable boundary: `b/2` (point on a
    /// rectangle), `(b - d_w)/2` (line), 1 rad (disk). On a polygon face `L/2`, less what an
    /// inner corner blocks for a round tip of [`PusherParams::radius`] (the smaller end, so
    /// the range stays symmetric), less `d_w/2` for the line pusher.
    pub fn p_max(&self) -> f64 {
        self.p_max
    }

    /// The contact frame of contact `c` at contact coordinate `s`.
    pub fn contact_frame(&self, s: f64, c: usize) -> Frame {
        self.slider.frame(s + self.offsets[c])
    }

    /// The limit surface.
    pub fn ls(&self) -> &LimitSurface {
        self.slider.limit_surface()
    }

    /// The wrench `w` applied to the slider, in the body frame.
    pub fn wrench(&self, p: f64, u: &[f64]) -> Vector3<f64> {
        let mut w = Vector3::zeros();
        for c in 0..self.n_contacts() {
            let (fnc, ftc) = (u[self.fn_index(c)], u[self.ft_index(c)]);
            let fr = self.contact_frame(p, c);
            let f = [fr.n[0] * fnc + fr.d[0] * ftc, fr.n[1] * fnc + fr.d[1] * ftc];
            w[0] += f[0];
            w[1] += f[1];
            w[2] += fr.r[0] * f[1] - fr.r[1] * f[0];
        }
        w
    }

    /// The slider's body twist `t = A w`.
    pub fn twist(&self, p: f64, u: &[f64]) -> Vector3<f64> {
        let ls = self.ls();
        let w = self.wrench(p, u);
        Vector3::new(ls.a11 * w[0], ls.a11 * w[1], ls.a33 * w[2])
    }

    /// `f(x, u)`. `u` must hold at least `nu` entries.
    pub fn f(&self, x: &State, u: &[f64]) -> State {
        let t = self.twist(x[3], u);
        let (s, c) = x[2].sin_cos();
        Vector4::new(c * t[0] - s * t[1], s * t[0] + c * t[1], t[2], u[self.pdot_index()])
    }

    /// Analytic Jacobians `(∂f/∂x, ∂f/∂u)` at `(x, u)`.
    pub fn jacobians(&self, x: &State, u: &[f64]) -> (JacX, JacU) {
        let ls = *self.ls();
        let t = self.twist(x[3], u);
        let (s, c) = x[2].sin_cos();
        let mut ja = JacX::zeros();
        ja[(0, 2)] = -s * t[0] - c * t[1];
        ja[(1, 2)] = c * t[0] - s * t[1];
        // ∂w/∂s = Σ_c [F'_c ; r'_c × F_c + r_c × F'_c], F' = n' f_n + d' f_t.
        let mut dw = [0.0; 3];
        let mut jb = JacU::zeros();
        for k in 0..self.n_contacts() {
            let (i_n, i_t) = (self.fn_index(k), self.ft_index(k));
            let (fnc, ftc) = (u[i_n], u[i_t]);
            let fr = self.contact_frame(x[3], k);
            let f = [fr.n[0] * fnc + fr.d[0] * ftc, fr.n[1] * fnc + fr.d[1] * ftc];
            let df = [fr.dn[0] * fnc + fr.dd[0] * ftc, fr.dn[1] * fnc + fr.dd[1] * ftc];
            dw[0] += df[0];
            dw[1] += df[1];
            dw[2] += (fr.dr[0] * f[1] - fr.dr[1] * f[0]) + (fr.r[0] * df[1] - fr.r[1] * df[0]);
            // ∂t/∂f_n = A [n ; r × n], ∂t/∂f_t = A [d ; r × d]
            for (col, v) in [(i_n, fr.n), (i_t, fr.d)] {
                let b = [ls.a11 * v[0], ls.a11 * v[1]];
                jb[(0, col)] = c * b[0] - s * b[1];
                jb[(1, col)] = s * b[0] + c * b[1];
                jb[(2, col)] = ls.a33 * (fr.r[0] * v[1] - fr.r[1] * v[0]);
            }
        }
        if self.slider.curved() {
            let b = [ls.a11 * dw[0], ls.a11 * dw[1]];
            ja[(0, 3)] = c * b[0] - s * b[1];
            ja[(1, 3)] = s * b[0] + c * b[1];
        }
        ja[(2, 3)] = ls.a33 * dw[2];
        jb[(3, self.pdot_index())] = 1.0;
        (ja, jb)
    }

    /// The pusher velocity `[v_x, v_y, ω]` in the world frame implied by `(x, u)`, at the
    /// pusher's reference point `r(s)`; `ω = t_ω` is the rate at which a line pusher's bar
    /// turns (a point pusher ignores it).
    pub fn pusher_velocity(&self, x: &State, u: &[f64]) -> Vector3<f64> {
        let t = self.twist(x[3], u);
        let fr = self.slider.frame(x[3]);
        let (rx, ry) = (fr.r[0], fr.r[1]);
        let sd = u[self.pdot_index()];
        let vb = (t[0] - t[2] * ry + sd * fr.dr[0], t[1] + t[2] * rx + sd * fr.dr[1]);
        let (s, c) = x[2].sin_cos();
        Vector3::new(c * vb.0 - s * vb.1, s * vb.0 + c * vb.1, t[2])
    }

    /// The slider's heading relative to the path tangent on the nominal (model §11: `-β` on
    /// the disk, 0 on the rectangle).
    pub fn nominal_heading_offset(&self, vx: f64, kappa: f64) -> f64 {
        match self.kind() {
            PusherKind::Point => self.slider.point_nominal(vx, kappa, 0.0).4,
            PusherKind::Line if self.slider.shape() == Shape::Polygon => {
                let n = self.slider.frame(0.0).n;
                -n[1].atan2(n[0])
            }
            PusherKind::Line => 0.0,
        }
    }

    /// The nominal sticking input (model §4, §11) for forward speed `vx` along a path of
    /// curvature `kappa` changing at `dkappa_dt`. Returns `(s*, u*)`. Point pusher on a
    /// rectangle: `f_t = 0`, body twist `(vx, 0, vx kappa)`, `p* = -(A_11/A_33) kappa`
    /// (`= -c²/R` on a circle) and `u*[ṗ] = dp*/dt`, zero on constant-curvature tracks; on a
    /// disk `φ* = 0` and the moment comes from `f_t*` ([`Slider::point_nominal`]). Line pusher:
    /// `p* = 0` on the rectangle; on a polygon face the point where the face's normal line
    /// passes through the centre of mass (clamped to the reach), the two normal forces split
    /// to make the path's turn rate.
    pub fn nominal_input(&self, vx: f64, kappa: f64, dkappa_dt: f64) -> (f64, Input) {
        let ls = self.ls();
        let mut u = [0.0; MAX_NU];
        let fn_total = vx / ls.a11;
        let p = match self.kind() {
            PusherKind::Point => {
                let (p, fnn, ft, pd, _) = self.slider.point_nominal(vx, kappa, dkappa_dt);
                u[0] = fnn;
                u[1] = ft;
                u[self.pdot_index()] = pd;
                p
            }
            PusherKind::Line => {
                // Moment balance about the centre: F (m x n + p d x n) + (w/2)(d x n)(f_1 - f_0)
                // = vx kappa / A_33 with F = f_0 + f_1. The rectangle has m x n = 0, d x n = -1
                // and p* = 0; a polygon face puts p* where the normal line passes through the
                // centre (within reach), and the split makes the rest of the moment.
                let (p, diff) = if self.slider.shape() == Shape::Polygon {
                    let (mn, dn) = self.slider.face_moment_arms();
                    let p = (-mn / dn).clamp(-self.p_max, self.p_max);
                    (p, -(vx * kappa / ls.a33 - fn_total * (mn + p * dn)) / (0.5 * self.pusher.line_width * dn))
                } else {
                    (0.0, 2.0 * vx * kappa / (ls.a33 * self.pusher.line_width))
                };
                u[0] = 0.5 * (fn_total + diff);
                u[1] = 0.5 * (fn_total - diff);
                p
            }
        };
        (p, u)
    }

    /// Largest violation of the constraints of `mode` (including the mode-independent ones)
    /// by input `u`; `<= 0` means `u` is admissible. `None` checks the friction cone only.
    pub fn mode_violation(&self, u: &[f64], mode: Option<Mode>) -> f64 {
        let mu = self.pusher.mu_p;
        let mut v = f64::NEG_INFINITY;
        for c in 0..self.n_contacts() {
            let (fnc, ftc) = (u[self.fn_index(c)], u[self.ft_index(c)]);
            v = v.max(-fnc).max(ftc.abs() - mu * fnc);
            match mode {
                Some(Mode::SlideLeft) => v = v.max((ftc - mu * fnc).abs()),
                Some(Mode::SlideRight) => v = v.max((ftc + mu * fnc).abs()),
                _ => {}
            }
        }
        let pd = u[self.pdot_index()];
        match mode {
            Some(Mode::Stick) => v.max(pd.abs()),
            Some(Mode::SlideLeft) => v.max(-pd),
            Some(Mode::SlideRight) => v.max(pd),
            None => v,
        }
    }

    /// Checks a state (length, finiteness) for use by a public entry point.
    pub fn check_state(&self, x: &[f64]) -> Result<State, InputError> {
        crate::error::check_vec("state", x, NX)?;
        Ok(State::from_column_slice(x))
    }

    /// Checks an input (length, finiteness) and pads it.
    pub fn check_input(&self, u: &[f64]) -> Result<Input, InputError> {
        crate::error::check_vec("input", u, self.nu())?;
        let mut out = [0.0; MAX_NU];
        out[..u.len()].copy_from_slice(u);
        Ok(out)
    }
}

/// Wraps an angle to `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    let mut r = a % (2.0 * PI);
    if r <= -PI {
        r += 2.0 * PI;
    } else if r > PI {
        r -= 2.0 * PI;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn fd_jacobians(m: &Model, x: &State, u: &Input) -> (JacX, JacU) {
        let h = 1e-6;
        let mut ja = JacX::zeros();
        let mut jb = JacU::zeros();
        for j in 0..NX {
            let (mut xp, mut xm) = (*x, *x);
            xp[j] += h;
            xm[j] -= h;
            ja.set_column(j, &((m.f(&xp, u) - m.f(&xm, u)) / (2.0 * h)));
        }
        for j in 0..m.nu() {
            let (mut up, mut um) = (*u, *u);
            up[j] += h;
            um[j] -= h;
            jb.set_column(j, &((m.f(x, &up) - m.f(x, &um)) / (2.0 * h)));
        }
        (ja, jb)
    }

    proptest! {
        #[test]
        fn jacobians_match_central_differences(
            kind in prop_oneof![Just(PusherKind::Point), Just(PusherKind::Line)],
            x in prop::array::uniform4(-1.0f64..1.0),
            u in prop::array::uniform5(-1.0f64..1.0),
        ) {
            let m = Model::paper(kind);
            let mut x = State::from(x);
            x[3] *= 0.04;
            let (ja, jb) = m.jacobians(&x, &u);
            let (fa, fb) = fd_jacobians(&m, &x, &u);
            prop_assert!((ja - fa).amax() < 1e-6 * (1.0 + fa.amax()), "A: {ja} vs {fa}");
            prop_assert!((jb - fb).amax() < 1e-6 * (1.0 + fb.amax()), "B: {jb} vs {fb}");
        }
    }

    proptest! {
        #[test]
        fn disk_jacobians_match_central_differences(
            x in prop::array::uniform4(-1.0f64..1.0),
            u in prop::array::uniform5(-1.0f64..1.0),
        ) {
            let m = Model::disk();
            let x = State::from(x);
            let (ja, jb) = m.jacobians(&x, &u);
            let (fa, fb) = fd_jacobians(&m, &x, &u);
            prop_assert!((ja - fa).amax() < 1e-6 * (1.0 + fa.amax()), "A: {ja} vs {fa}");
            prop_assert!((jb - fb).amax() < 1e-6 * (1.0 + fb.amax()), "B: {jb} vs {fb}");
        }

        #[test]
        fn disk_motion_depends_on_theta_minus_phi_only(
            x in prop::array::uniform4(-1.0f64..1.0),
            u in prop::array::uniform3(-1.0f64..1.0),
            delta in -1.0f64..1.0,
        ) {
            // (θ + δ, φ + δ) is the same physical configuration (model §11).
            let m = Model::disk();
            let x = State::from(x);
            let xd = x + Vector4::new(0.0, 0.0, delta, delta);
            let (f, fd) = (m.f(&x, &u), m.f(&xd, &u));
            prop_assert!((f - fd).rows(0, 3).amax() < 1e-12, "{f} vs {fd}");
            let (v, vd) = (m.pusher_velocity(&x, &u), m.pusher_velocity(&xd, &u));
            prop_assert!((v - vd).amax() < 1e-12, "{v} vs {vd}");
        }
    }

    #[test]
    fn disk_wrench_matches_spec() {
        let m = Model::disk();
        let (phi, fnn, ft) = (0.3f64, 0.7, -0.2);
        let w = m.wrench(phi, &[fnn, ft, 0.0]);
        let (n, d) = ([phi.cos(), -phi.sin()], [phi.sin(), phi.cos()]);
        assert_relative_eq!(
            w,
            Vector3::new(n[0] * fnn + d[0] * ft, n[1] * fnn + d[1] * ft, -0.045 * ft),
            epsilon = 1e-15
        );
        assert!(
            Model::new(SliderParams::disk(), PusherParams { kind: PusherKind::Line, ..Default::default() }).is_err()
        );
        assert_eq!(m.p_max(), 1.0);
    }

    #[test]
    fn disk_nominal_produces_the_twist() {
        let m = Model::disk();
        for w in [0.05 / 0.15, -0.05 / 0.15, 0.0] {
            let (p, u) = m.nominal_input(0.05, w / 0.05, 0.0);
            assert_eq!(p, 0.0);
            let t = m.twist(p, &u);
            let beta = -m.nominal_heading_offset(0.05, w / 0.05);
            assert_relative_eq!(t, Vector3::new(0.05 * beta.cos(), 0.05 * beta.sin(), w), epsilon = 1e-12);
            assert!(m.mode_violation(&u, Some(Mode::Stick)) <= 0.0);
            if w != 0.0 {
                assert_relative_eq!((u[1] / u[0].hypot(u[1])).abs(), 0.133, epsilon = 5e-4);
                assert!((u[1] / u[0]).abs() < m.pusher().mu_p);
            }
        }
    }

    #[test]
    fn nominal_inputs_match_spec() {
        let v = 0.05;
        let w = v / 0.15;
        let (p, u) = Model::paper(PusherKind::Point).nominal_input(v, w / v, 0.0);
        assert_relative_eq!(p, -0.007_904_6, epsilon = 5e-8);
        assert_relative_eq!(u[0], v / Model::paper(PusherKind::Point).ls().a11, max_relative = 1e-14);
        let (p, u) = Model::paper(PusherKind::Line).nominal_input(v, w / v, 0.0);
        assert_eq!(p, 0.0);
        assert_relative_eq!(u[0], 0.153_896, epsilon = 5e-7);
        assert_relative_eq!(u[1], 0.047_674, epsilon = 5e-7);
    }

    #[test]
    fn nominal_input_produces_the_twist() {
        for kind in [PusherKind::Point, PusherKind::Line] {
            let m = Model::paper(kind);
            for w in [0.3, -0.3, 0.0] {
                let (p, u) = m.nominal_input(0.05, w / 0.05, 0.0);
                let t = m.twist(p, &u);
                assert_relative_eq!(t, Vector3::new(0.05, 0.0, w), epsilon = 1e-12);
                assert!(m.mode_violation(&u, Some(Mode::Stick)) <= 0.0);
            }
        }
    }

    #[test]
    fn wrap_angle_range() {
        use std::f64::consts::PI;
        assert_relative_eq!(wrap_angle(PI), PI);
        assert_relative_eq!(wrap_angle(-PI), PI);
        assert_relative_eq!(wrap_angle(3.0 * PI / 2.0), -PI / 2.0, epsilon = 1e-12);
        assert_relative_eq!(wrap_angle(0.1 + 20.0 * PI), 0.1, epsilon = 1e-9);
    }
}
