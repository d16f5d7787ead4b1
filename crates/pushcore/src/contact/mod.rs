//! The pusher-slider contact, the physics the plant and the state estimator share: the
//! linear complementarity problem of one substep (below), solved by Lemke's method
//! (`lcp.rs`) with its retries and a fallback enumeration of contact modes, and the
//! instantaneous resolution [`resolve_velocity`] of a pusher velocity into the slider's
//! twist and the contact modes (the inverse of [`Model::pusher_velocity`]).
//!
//! The geometry (contacts `q_c`, normals, gaps, end point velocities `v_c`) is the
//! plant's (module docs of [`crate::plant`]); this module takes it per contact.
//!
//! # The LCP of a substep of length `h`
//!
//! The command is the world velocity `v` of `P` and the bar's rate `ω_p` (ignored by the
//! point pusher). End point velocity in body axes: `v_c = R(θ)ᵀ (v + ω_p perp(R(θ_p)(0, o_c)))`,
//! `perp(a, b) = (-b, a)`. Per contact the unknowns are `z_c = (f_n, β⁺, β⁻, λ)`,
//! `f_t = β⁺ - β⁻`, and
//!
//! ```text
//! t        = A Σ_c J_cᵀ (n f_nc + d f_tc),   J_c = [[1, 0, -q_c.y], [0, 1, q_c.x]]
//! v_rel,c  = v_c - J_c t                     (pusher relative to the slider's material point)
//! g_c/h - v_rel,c.x  >= 0  ⟂  f_nc >= 0       (no penetration at the end of the substep)
//! λ_c - v_rel,c.y    >= 0  ⟂  β⁺_c >= 0
//! λ_c + v_rel,c.y    >= 0  ⟂  β⁻_c >= 0
//! mu_p f_nc - β⁺_c - β⁻_c >= 0 ⟂ λ_c >= 0    (Coulomb cone, maximal dissipation)
//! ```
//!
//! a Stewart-Trinkle style linear complementarity problem of size 4 (point) or 8 (line),
//! solved by Lemke's method (`lcp.rs`). A pusher sliding towards `+d` relative to the slider
//! (`v_rel.y > 0`, `ṗ > 0`) gets `f_t = +mu_p f_n`: model §3's "sliding left". The slider
//! pose then follows the exact SE(2) exponential of the body twist `t` over `h` (in the
//! plant).
//!
//! Two details keep the problem well posed. When both contacts of the line pusher stick, the
//! split of the force between them along the line joining them is indeterminate (`J A Jᵀ`
//! is singular). Lemke's method copes with that as it stands: its pivots are never on the
//! singular direction, and it returns a vertex solution (e.g. all the tangential force on
//! one contact when its cone allows); the twist is unique. No regularisation is used in the
//! first attempt (an `ε` small enough to leave the twist untouched, ~1e-10, makes the pivots
//! lose ~6 digits). Every result is checked against the LCP's conditions; if it fails, the
//! solve is retried with the right-hand side perturbed to break exact ties, then also
//! regularised (`1e-6 max diag(J A Jᵀ)` on the `β` block), then by enumerating the contact
//! modes (at most 16 small linear systems). A penetration (from a disturbance, or a pusher
//! coming back onto the face from beside the slider) is removed at most at
//! [`MAX_DEPENETRATION_SPEED`].
//!

mod lcp;

use crate::error::InputError;
use crate::model::{Input, Mode, Model, PusherKind, State, MAX_NC, MAX_NU};
use lcp::{Mat, Vec8, MAX_N};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Fastest rate at which the plant pushes a penetrating pusher back out \[m/s\].
pub const MAX_DEPENETRATION_SPEED: f64 = 0.1;
/// A contact whose normal force is at most this is separated \[N\].
pub const FORCE_TOL: f64 = 1e-9;
/// A contact whose tangential relative speed is at most this sticks \[m/s\].
/// (1e-7 m/s: Lemke on the line pusher's degenerate LCP resolves slip only to ~1e-8.)
pub const SLIP_TOL: f64 = 1e-7;

/// Relative regularisation of the `β` block of the LCP in the retry after a failed solve
/// (the first attempt has none; see the module docs).
const REGULARISATION_RETRY: f64 = 1e-6;
/// Accepted relative LCP residual.
const LCP_RESIDUAL_TOL: f64 = 1e-4;
/// The state of one contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ContactMode {
    /// No normal force (moving away, or off the face).
    Separated,
    /// Loaded, no relative sliding.
    Stick,
    /// Loaded, the pusher slides towards `+d` relative to the slider (`ṗ > 0`,
    /// `f_t = +mu_p f_n`).
    SlideLeft,
    /// Loaded, the pusher slides towards `-d` (`ṗ < 0`, `f_t = -mu_p f_n`).
    SlideRight,
}

impl ContactMode {
    /// The model §3 mode of a loaded contact; `None` when separated.
    pub fn mode(self) -> Option<Mode> {
        match self {
            ContactMode::Separated => None,
            ContactMode::Stick => Some(Mode::Stick),
            ContactMode::SlideLeft => Some(Mode::SlideLeft),
            ContactMode::SlideRight => Some(Mode::SlideRight),
        }
    }
}

/// Outcome of the contact LCP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum LcpStatus {
    /// Solved (possibly trivially: no contact can be loaded).
    Solved,
    /// Lemke's method failed in every attempt (as posed, with ties broken, regularised) and
    /// so did the enumeration of contact modes; the contacts were treated as separated.
    Failed,
}

/// An instantaneous contact resolution, from [`resolve_velocity`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resolution {
    /// The slider's body twist `[v_x, v_y, ω]`.
    pub twist: Vector3<f64>,
    /// Rate of the pusher coordinate `p` along the face \[m/s\].
    pub pdot: f64,
    /// `[f_n.., f_t.., ṗ]` in the model's padded input layout.
    pub input: Input,
    /// Mode per contact (only the first `model.n_contacts()` are meaningful).
    pub modes: [ContactMode; MAX_NC],
    /// Outcome of the LCP.
    pub status: LcpStatus,
}

/// Resolves the contact between a flush pusher at zero gap and the slider in state `x`
/// (`[x, y, θ, p]`) when the pusher moves at world velocity `v_pusher = [v_x, v_y, ω_p]` (at
/// the reference point `r = (-a/2, p)`; the bar turns at `ω_p`). This is the inverse of
/// [`Model::pusher_velocity`]: for an admissible input `u` it returns `model.twist(p, u)`,
/// `ṗ = u[ṗ]` and forces that produce that twist (the split of a sticking line pusher's
/// force between its contacts is indeterminate; a vertex solution is returned).
///
/// # Errors
/// Non-finite arguments, or `|p| > p_max`.
pub fn resolve_velocity(model: &Model, x: &State, v_pusher: &Vector3<f64>) -> Result<Resolution, InputError> {
    if x.iter().any(|v| !v.is_finite()) {
        return Err(InputError::NonFinite("state"));
    }
    if v_pusher.iter().any(|v| !v.is_finite()) {
        return Err(InputError::NonFinite("pusher velocity"));
    }
    let p = x[3];
    if p.abs() > model.p_max() * (1.0 + 1e-12) {
        return Err(InputError::OffFace { p, limit: model.p_max() });
    }
    let (s, c) = x[2].sin_cos();
    let vb = [c * v_pusher[0] + s * v_pusher[1], -s * v_pusher[0] + c * v_pusher[1]];
    let omega = if model.kind() == PusherKind::Line { v_pusher[2] } else { 0.0 };
    let rf = model.slider().frame(p);
    let mut geom = [ContactGeom::default(); MAX_NC];
    for (k, g) in geom.iter_mut().enumerate().take(model.n_contacts()) {
        let fr = model.contact_frame(p, k);
        // The end point's velocity: the reference point's plus the bar turning about it.
        let rel = [fr.r[0] - rf.r[0], fr.r[1] - rf.r[1]];
        let ve = [vb[0] - omega * rel[1], vb[1] + omega * rel[0]];
        *g = ContactGeom { q: fr.r, n: fr.n, d: fr.d, gap: 0.0, v: in_contact_axes(&fr.n, &fr.d, ve), on_face: true };
    }
    let sol = solve_contacts(model, &geom, 1.0);
    let mut input = [0.0; MAX_NU];
    for k in 0..model.n_contacts() {
        input[model.fn_index(k)] = sol.f_n[k];
        input[model.ft_index(k)] = sol.f_t[k];
    }
    // ṡ: the reference point r(s) relative to the slider's material point, along d, per unit
    // of boundary length |dr/ds|.
    let vm = [sol.twist[0] - sol.twist[2] * rf.r[1], sol.twist[1] + sol.twist[2] * rf.r[0]];
    let slip = rf.d[0] * (vb[0] - vm[0]) + rf.d[1] * (vb[1] - vm[1]);
    let pdot = slip / rf.dr[0].hypot(rf.dr[1]);
    input[model.pdot_index()] = pdot;
    Ok(Resolution { twist: sol.twist, pdot, input, modes: sol.modes, status: sol.status })
}

/// A body-axes vector in contact axes `(n, d)`.
pub(crate) fn in_contact_axes(n: &[f64; 2], d: &[f64; 2], v: [f64; 2]) -> [f64; 2] {
    [n[0] * v[0] + n[1] * v[1], d[0] * v[0] + d[1] * v[1]]
}

/// Geometry of one contact for the LCP.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ContactGeom {
    /// Contact point in the body frame.
    pub(crate) q: [f64; 2],
    /// Inward normal at the contact (body frame).
    pub(crate) n: [f64; 2],
    /// Tangent at the contact (body frame).
    pub(crate) d: [f64; 2],
    /// Gap.
    pub(crate) gap: f64,
    /// Pusher end point velocity in contact axes `(n, d)`.
    pub(crate) v: [f64; 2],
    /// Whether the contact can carry force.
    pub(crate) on_face: bool,
}

/// Result of the contact LCP of one substep.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ContactSolution {
    pub(crate) twist: Vector3<f64>,
    pub(crate) f_n: [f64; MAX_NC],
    pub(crate) f_t: [f64; MAX_NC],
    pub(crate) v_rel: [[f64; 2]; MAX_NC],
    pub(crate) modes: [ContactMode; MAX_NC],
    pub(crate) status: LcpStatus,
    pub(crate) retried: bool,
    pub(crate) pivots: usize,
}

/// Builds and solves the LCP of the module docs for the contacts in `geom` over a substep `h`.
pub(crate) fn solve_contacts(model: &Model, geom: &[ContactGeom; MAX_NC], h: f64) -> ContactSolution {
    let nc = model.n_contacts();
    let ls = model.ls();
    let a_diag = [ls.a11, ls.a11, ls.a33];
    let mu = model.pusher().mu_p;
    let mut sol = ContactSolution {
        twist: Vector3::zeros(),
        f_n: [0.0; MAX_NC],
        f_t: [0.0; MAX_NC],
        v_rel: [[0.0; 2]; MAX_NC],
        modes: [ContactMode::Separated; MAX_NC],
        status: LcpStatus::Solved,
        retried: false,
        pivots: 0,
    };
    // The contacts that can carry force, and their Jacobians J_k (2 x 3).
    let mut act = [0usize; MAX_NC];
    let mut na = 0;
    for c in 0..nc {
        if geom[c].on_face {
            act[na] = c;
            na += 1;
        }
    }
    // Rows: the material point's velocity at q along n and along d, per unit twist.
    let jac = |c: usize| {
        let g = &geom[c];
        let (q, n, d) = (g.q, g.n, g.d);
        [[n[0], n[1], n[0] * -q[1] + n[1] * q[0]], [d[0], d[1], d[0] * -q[1] + d[1] * q[0]]]
    };
    if na > 0 {
        // W_kl = J_k A J_lᵀ.
        let mut w = [[[[0.0; 2]; 2]; MAX_NC]; MAX_NC];
        let mut wmax = 0.0f64;
        for k in 0..na {
            let jk = jac(act[k]);
            for l in 0..na {
                let jl = jac(act[l]);
                for i in 0..2 {
                    for j in 0..2 {
                        w[k][l][i][j] = (0..3).map(|m| jk[i][m] * a_diag[m] * jl[j][m]).sum();
                    }
                }
            }
            wmax = wmax.max(w[k][k][0][0]).max(w[k][k][1][1]);
        }
        let n = 4 * na;
        let mut m: Mat = [[0.0; MAX_N]; MAX_N];
        let mut q: Vec8 = [0.0; MAX_N];
        for k in 0..na {
            let g = &geom[act[k]];
            let (rn, rp, rm, rs) = (4 * k, 4 * k + 1, 4 * k + 2, 4 * k + 3);
            let gap = g.gap.max(-MAX_DEPENETRATION_SPEED * h);
            q[rn] = gap / h - g.v[0];
            q[rp] = -g.v[1];
            q[rm] = g.v[1];
            for l in 0..na {
                let wkl = &w[k][l];
                let (cn, cp, cm) = (4 * l, 4 * l + 1, 4 * l + 2);
                m[rn][cn] = wkl[0][0];
                m[rn][cp] = wkl[0][1];
                m[rn][cm] = -wkl[0][1];
                m[rp][cn] = wkl[1][0];
                m[rp][cp] = wkl[1][1];
                m[rp][cm] = -wkl[1][1];
                m[rm][cn] = -wkl[1][0];
                m[rm][cp] = -wkl[1][1];
                m[rm][cm] = wkl[1][1];
            }
            m[rp][rs] = 1.0;
            m[rm][rs] = 1.0;
            m[rs][rn] = mu;
            m[rs][rp] = -1.0;
            m[rs][rm] = -1.0;
        }
        let mut z: Vec8 = [0.0; MAX_N];
        let mut solved = false;
        if (0..na).all(|k| q[4 * k] >= 0.0) {
            // No contact is approached beyond its gap: f = 0, β = 0, λ = |v_rel.y| solves the
            // LCP. Taking it directly avoids the exactly tied rows (ρ± = ±v.y) that make this
            // common case degenerate for pivoting.
            for k in 0..na {
                z[4 * k + 3] = q[4 * k + 1].abs();
            }
            solved = true;
        }
        // Attempts: as posed; with the right-hand side perturbed by distinct tiny amounts
        // (breaks exact ties between contacts); and regularised as well.
        let qscale = q[..n].iter().fold(0.0f64, |a, &b| a.max(b.abs())).max(1e-12);
        let attempts = [(0.0, 0.0), (0.0, 1e-10), (REGULARISATION_RETRY, 1e-10)];
        for (attempt, &(reg, pert)) in attempts.iter().enumerate() {
            if solved {
                break;
            }
            let reg = reg * wmax;
            let mut mr = m;
            let mut qr = q;
            for k in 0..na {
                mr[4 * k + 1][4 * k + 1] += reg;
                mr[4 * k + 2][4 * k + 2] += reg;
            }
            for (i, v) in qr[..n].iter_mut().enumerate() {
                *v += pert * qscale * (1.0 + i as f64) / n as f64;
            }
            if let Ok(piv) = lcp::lemke(&mr, &qr, n, &mut z) {
                sol.pivots = sol.pivots.max(piv);
                if lcp::residual(&mr, &qr, n, &z) <= LCP_RESIDUAL_TOL && z[..n].iter().all(|v| v.is_finite()) {
                    solved = true;
                    sol.retried = attempt > 0;
                }
            }
        }
        if !solved {
            let mut gh = [0.0; MAX_NC];
            let mut vk = [[0.0; 2]; MAX_NC];
            for k in 0..na {
                gh[k] = q[4 * k] + geom[act[k]].v[0];
                vk[k] = geom[act[k]].v;
            }
            if let Some(f) = enumerate_modes(&w, &vk, &gh, mu, na, wmax) {
                z = [0.0; MAX_N];
                for k in 0..na {
                    z[4 * k] = f[2 * k];
                    z[4 * k + 1] = f[2 * k + 1].max(0.0);
                    z[4 * k + 2] = (-f[2 * k + 1]).max(0.0);
                }
                solved = true;
                sol.retried = true;
            }
        }
        if solved {
            let mut wrench = [0.0; 3];
            for k in 0..na {
                let c = act[k];
                let (f_n, f_t) = (z[4 * k], z[4 * k + 1] - z[4 * k + 2]);
                sol.f_n[c] = f_n;
                sol.f_t[c] = f_t;
                let jc = jac(c);
                for (i, wi) in wrench.iter_mut().enumerate() {
                    *wi += jc[0][i] * f_n + jc[1][i] * f_t;
                }
            }
            sol.twist = Vector3::new(a_diag[0] * wrench[0], a_diag[1] * wrench[1], a_diag[2] * wrench[2]);
        } else {
            sol.status = LcpStatus::Failed;
        }
    }
    for c in 0..nc {
        let jc = jac(c);
        let t = &sol.twist;
        let vm =
            [jc[0][0] * t[0] + jc[0][1] * t[1] + jc[0][2] * t[2], jc[1][0] * t[0] + jc[1][1] * t[1] + jc[1][2] * t[2]];
        sol.v_rel[c] = [geom[c].v[0] - vm[0], geom[c].v[1] - vm[1]];
        sol.modes[c] = if sol.f_n[c] <= FORCE_TOL {
            ContactMode::Separated
        } else if sol.v_rel[c][1] > SLIP_TOL {
            ContactMode::SlideLeft
        } else if sol.v_rel[c][1] < -SLIP_TOL {
            ContactMode::SlideRight
        } else {
            ContactMode::Stick
        };
    }
    sol
}

/// Fallback when pivoting fails (near-singular `J A Jᵀ` of an almost flush line pusher): tries
/// every combination of contact modes (separated, sticking, sliding either way), solving the
/// linear equations each implies by Gaussian elimination with partial pivoting, and returns
/// the forces `[f_n1, f_t1, f_n2, f_t2]` of the first combination that satisfies every
/// condition of the LCP. `gh[k] = g_k / h`, `v[k]` the end point velocities in body axes.
pub(crate) fn enumerate_modes(
    w: &[[[[f64; 2]; 2]; MAX_NC]; MAX_NC],
    v: &[[f64; 2]; MAX_NC],
    gh: &[f64; MAX_NC],
    mu: f64,
    na: usize,
    wmax: f64,
) -> Option<[f64; 2 * MAX_NC]> {
    const N: usize = 2 * MAX_NC;
    let eps = 1e-12 * wmax;
    let combos = 4usize.pow(na as u32);
    // Fewest loaded contacts first (mode 0 = separated).
    let mut order = [0usize; 16];
    let mut len = 0;
    for loaded in 0..=na {
        for code in 0..combos {
            let n_loaded = (0..na).filter(|&k| (code >> (2 * k)) & 3 != 0).count();
            if n_loaded == loaded {
                order[len] = code;
                len += 1;
            }
        }
    }
    for &code in &order[..len] {
        let n = 2 * na;
        let mut a = [[0.0; N + 1]; N];
        for k in 0..na {
            let mode = (code >> (2 * k)) & 3;
            let (rx, ry) = (2 * k, 2 * k + 1);
            match mode {
                0 => {
                    a[rx][rx] = 1.0;
                    a[ry][ry] = 1.0;
                }
                _ => {
                    // Normal: Σ_l W_kl[0] F_l = v_k.x - g_k/h.
                    for l in 0..na {
                        a[rx][2 * l] = w[k][l][0][0];
                        a[rx][2 * l + 1] = w[k][l][0][1];
                    }
                    a[rx][rx] += eps;
                    a[rx][n] = v[k][0] - gh[k];
                    if mode == 1 {
                        // Stick: Σ_l W_kl[1] F_l = v_k.y.
                        for l in 0..na {
                            a[ry][2 * l] = w[k][l][1][0];
                            a[ry][2 * l + 1] = w[k][l][1][1];
                        }
                        a[ry][ry] += eps;
                        a[ry][n] = v[k][1];
                    } else {
                        // Slide: f_t = ±mu f_n.
                        let sgn = if mode == 2 { 1.0 } else { -1.0 };
                        a[ry][ry] = 1.0;
                        a[ry][rx] = -sgn * mu;
                    }
                }
            }
        }
        let Some(f) = solve_dense::<N>(&mut a, n) else {
            continue;
        };
        let fscale = 1.0 + f[..n].iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let vscale = 1.0 + v[..na].iter().fold(0.0f64, |m, x| m.max(x[0].abs()).max(x[1].abs()));
        let (tf, tv) = (1e-9 * fscale, 1e-9 * vscale);
        let ok = (0..na).all(|k| {
            let mut vr = v[k];
            for l in 0..na {
                for i in 0..2 {
                    vr[i] -= w[k][l][i][0] * f[2 * l] + w[k][l][i][1] * f[2 * l + 1];
                }
            }
            let (f_n, f_t) = (f[2 * k], f[2 * k + 1]);
            match (code >> (2 * k)) & 3 {
                0 => gh[k] - vr[0] >= -tv,
                1 => f_n >= -tf && f_t.abs() <= mu * f_n + tf,
                2 => f_n >= -tf && vr[1] >= -tv,
                _ => f_n >= -tf && vr[1] <= tv,
            }
        });
        if ok && f[..n].iter().all(|x| x.is_finite()) {
            let mut out = [0.0; N];
            for k in 0..na {
                out[2 * k] = f[2 * k].max(0.0);
                out[2 * k + 1] = f[2 * k + 1].clamp(-mu * out[2 * k], mu * out[2 * k]);
            }
            return Some(out);
        }
    }
    None
}

/// Solves the `n x n` system in the augmented matrix `a` by Gaussian elimination with partial
/// pivoting; `None` if singular.
pub(crate) fn solve_dense<const N: usize>(a: &mut [[f64; 2 * MAX_NC + 1]; N], n: usize) -> Option<[f64; N]> {
    for col in 0..n {
        let piv = (col..n).max_by(|&r, &s| a[r][col].abs().total_cmp(&a[s][col].abs()))?;
        if a[piv][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, piv);
        for r in col + 1..n {
            let f = a[r][col] / a[col][col];
            for c in col..=n {
                a[r][c] -= f * a[col][c];
            }
        }
    }
    let mut x = [0.0; N];
    for r in (0..n).rev() {
        let mut s = a[r][n];
        for c in r + 1..n {
            s -= a[r][c] * x[c];
        }
        x[r] = s / a[r][r];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn point_push_straight_sticks() {
        let m = Model::paper(PusherKind::Point);
        let r = resolve_velocity(&m, &State::zeros(), &Vector3::new(0.05, 0.0, 0.0)).unwrap();
        assert_eq!(r.modes[0], ContactMode::Stick);
        assert_relative_eq!(r.twist, Vector3::new(0.05, 0.0, 0.0), epsilon = 1e-12);
        assert_relative_eq!(r.input[0], 0.05 / m.ls().a11, max_relative = 1e-9);
        // Moving away: nothing happens.
        let r = resolve_velocity(&m, &State::zeros(), &Vector3::new(-0.05, 0.01, 0.0)).unwrap();
        assert_eq!(r.modes[0], ContactMode::Separated);
        assert_eq!(r.twist, Vector3::zeros());
        assert_relative_eq!(r.pdot, 0.01);
    }

    #[test]
    fn mode_enumeration_agrees_with_lemke() {
        let m = Model::paper(PusherKind::Line);
        let ls = m.ls();
        let a = [ls.a11, ls.a11, ls.a33];
        for (i, v) in [[0.05, 0.0], [0.05, 0.03], [0.02, -0.05], [-0.01, 0.02], [0.04, 0.011]].into_iter().enumerate() {
            let omega = 0.3 * (i as f64 - 2.0);
            let x = State::new(0.0, 0.0, 0.0, 0.01);
            let r = resolve_velocity(&m, &x, &Vector3::new(v[0], v[1], omega)).unwrap();
            let mut w = [[[[0.0; 2]; 2]; MAX_NC]; MAX_NC];
            let mut vk = [[0.0; 2]; MAX_NC];
            let jac = |c: usize| [[1.0, 0.0, -(0.01 + m.contact_offset(c))], [0.0, 1.0, -0.045]];
            let mut wmax = 0.0f64;
            for k in 0..2 {
                vk[k] = [v[0] - omega * m.contact_offset(k), v[1]];
                for l in 0..2 {
                    for ii in 0..2 {
                        for jj in 0..2 {
                            w[k][l][ii][jj] = (0..3).map(|q| jac(k)[ii][q] * a[q] * jac(l)[jj][q]).sum();
                            wmax = wmax.max(w[k][l][ii][jj].abs());
                        }
                    }
                }
            }
            let f = enumerate_modes(&w, &vk, &[0.0; 2], m.pusher().mu_p, 2, wmax).unwrap();
            let twist = |f_n: [f64; 2], f_t: [f64; 2]| {
                let u = [f_n[0], f_n[1], f_t[0], f_t[1], 0.0];
                m.twist(0.01, &u)
            };
            let te = twist([f[0], f[2]], [f[1], f[3]]);
            assert_relative_eq!(te, r.twist, epsilon = 1e-8);
        }
    }
}
