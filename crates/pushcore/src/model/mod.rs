//! Quasi-static pusher-slider model (SPEC §2-3).
//!
//! Body frame: origin at the slider's centre, x from the pushed face (`x = -a/2`) towards
//! the centre; face normal `n = (1, 0)`, tangent `d = (0, 1)`.
//!
//! State `x = [x, y, θ, p]` (slider pose in the world, pusher coordinate `p` along the face).
//! Contacts `c` sit at `r_c = (-a/2, p + o_c)`: `o = [0]` for the point pusher and
//! `o = [-d_w/2, +d_w/2]` for the line pusher. Input
//! `u = [f_n1 .. f_nC, f_t1 .. f_tC, ṗ]` (point: `[f_n, f_t, ṗ]`; line:
//! `[f_n1, f_n2, f_t1, f_t2, ṗ]`).
//!
//! ```text
//! w = Σ_c J_cᵀ (n f_nc + d f_tc) = Σ_c [f_nc, f_tc, -(p + o_c) f_nc - (a/2) f_tc]
//! t = A w                      (ellipsoidal limit surface, geometry.rs)
//! ẋ = f(x, u) = [R(θ) t_xy ; t_ω ; ṗ]
//! v_pusher = R(θ) [t_xy + t_ω (-r_y, r_x) + ṗ d]   at r = (-a/2, p), turning at t_ω
//! ```
//!
//! Contact modes (SPEC §3), on top of `f_nc >= 0`, `|f_tc| <= mu_p f_nc`:
//! sticking `ṗ = 0`; sliding left `ṗ >= 0, f_tc = +mu_p f_nc`; sliding right
//! `ṗ <= 0, f_tc = -mu_p f_nc`. Both contacts of the line pusher share one mode.

use crate::error::{InputError, SettingsError};
use crate::geometry::{friction, positive, LimitSurface, Slider, SliderParams};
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

/// A contact mode, shared by all contacts of a pusher (SPEC §3).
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

/// Pusher parameters. Defaults are the paper's (SPEC §1-2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PusherParams {
    /// Point or line pusher.
    pub kind: PusherKind,
    /// Pusher-slider friction coefficient [-], in (0, 1].
    pub mu_p: f64,
    /// Distance between the line pusher's two contacts `d_w` [m] (unused by the point pusher).
    pub line_width: f64,
}

impl Default for PusherParams {
    fn default() -> Self {
        Self { kind: PusherKind::Point, mu_p: 0.3, line_width: 0.03 }
    }
}

/// A pusher-slider model: the slider, the pusher and the dynamics between them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    slider: Slider,
    pusher: PusherParams,
    offsets: [f64; MAX_NC],
}

impl Model {
    /// Validates both parameter sets. The line pusher must fit on the face (`d_w < b`).
    pub fn new(slider: SliderParams, pusher: PusherParams) -> Result<Self, SettingsError> {
        let slider = Slider::new(slider)?;
        friction("pusher.mu_p", pusher.mu_p)?;
        let offsets = match pusher.kind {
            PusherKind::Point => [0.0, 0.0],
            PusherKind::Line => {
                positive("pusher.line_width", pusher.line_width)?;
                if pusher.line_width >= slider.params().b {
                    return Err(SettingsError::Invalid {
                        name: "pusher.line_width",
                        value: pusher.line_width,
                        reason: "must be smaller than the face length b",
                    });
                }
                [-0.5 * pusher.line_width, 0.5 * pusher.line_width]
            }
        };
        Ok(Self { slider, pusher, offsets })
    }

    /// The paper's model for `kind`.
    pub fn paper(kind: PusherKind) -> Self {
        Self::new(SliderParams::default(), PusherParams { kind, ..Default::default() })
            .expect("paper parameters are valid")
    }

    /// The slider.
    pub fn slider(&self) -> &Slider {
        &self.slider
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

    /// Largest `|p|` that keeps every contact on the face: `b/2` (point), `(b - d_w)/2` (line).
    pub fn p_max(&self) -> f64 {
        let b = self.slider.params().b;
        match self.kind() {
            PusherKind::Point => 0.5 * b,
            PusherKind::Line => 0.5 * (b - self.pusher.line_width),
        }
    }

    /// The limit surface.
    pub fn ls(&self) -> &LimitSurface {
        self.slider.limit_surface()
    }

    fn half_a(&self) -> f64 {
        0.5 * self.slider.params().a
    }

    /// The wrench `w` applied to the slider, in the body frame.
    pub fn wrench(&self, p: f64, u: &[f64]) -> Vector3<f64> {
        let ha = self.half_a();
        let mut w = Vector3::zeros();
        for c in 0..self.n_contacts() {
            let (fnc, ftc) = (u[self.fn_index(c)], u[self.ft_index(c)]);
            w[0] += fnc;
            w[1] += ftc;
            w[2] += -(p + self.offsets[c]) * fnc - ha * ftc;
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
        let sum_fn: f64 = (0..self.n_contacts()).map(|k| u[self.fn_index(k)]).sum();
        ja[(2, 3)] = -ls.a33 * sum_fn;
        let mut jb = JacU::zeros();
        let ha = self.half_a();
        for k in 0..self.n_contacts() {
            let (i_n, i_t) = (self.fn_index(k), self.ft_index(k));
            // ∂t/∂f_n = A [1, 0, -(p + o)], ∂t/∂f_t = A [0, 1, -a/2]
            jb[(0, i_n)] = c * ls.a11;
            jb[(1, i_n)] = s * ls.a11;
            jb[(2, i_n)] = -ls.a33 * (x[3] + self.offsets[k]);
            jb[(0, i_t)] = -s * ls.a11;
            jb[(1, i_t)] = c * ls.a11;
            jb[(2, i_t)] = -ls.a33 * ha;
        }
        jb[(3, self.pdot_index())] = 1.0;
        (ja, jb)
    }

    /// The pusher velocity `[v_x, v_y, ω]` in the world frame implied by `(x, u)`, at the
    /// pusher's reference point `r = (-a/2, p)`; `ω = t_ω` is the rate at which a line
    /// pusher's bar turns (a point pusher ignores it).
    pub fn pusher_velocity(&self, x: &State, u: &[f64]) -> Vector3<f64> {
        let t = self.twist(x[3], u);
        let (rx, ry) = (-self.half_a(), x[3]);
        let vb = (t[0] - t[2] * ry, t[1] + t[2] * rx + u[self.pdot_index()]);
        let (s, c) = x[2].sin_cos();
        Vector3::new(c * vb.0 - s * vb.1, s * vb.0 + c * vb.1, t[2])
    }

    /// The nominal sticking input (SPEC §4) for forward speed `vx` along a path of curvature
    /// `kappa` changing at `dkappa_dt`: `f_t = 0`, body twist `(vx, 0, vx kappa)`.
    /// Returns `(p*, u*)`. Point pusher: `p* = -(A_11/A_33) kappa` (`= -c²/R` on a circle) and
    /// `u*[ṗ] = dp*/dt`, which is zero on constant-curvature tracks; line pusher: `p* = 0`.
    pub fn nominal_input(&self, vx: f64, kappa: f64, dkappa_dt: f64) -> (f64, Input) {
        let ls = self.ls();
        let mut u = [0.0; MAX_NU];
        let fn_total = vx / ls.a11;
        let ratio = ls.a11 / ls.a33;
        let p = match self.kind() {
            PusherKind::Point => {
                u[0] = fn_total;
                u[self.pdot_index()] = -ratio * dkappa_dt;
                -ratio * kappa
            }
            PusherKind::Line => {
                let diff = 2.0 * vx * kappa / (ls.a33 * self.pusher.line_width);
                u[0] = 0.5 * (fn_total + diff);
                u[1] = 0.5 * (fn_total - diff);
                0.0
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
