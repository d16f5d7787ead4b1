//! Velocity-driven quasi-static plant: what a robot pushing a slider on a table does
//! (model §8).
//!
//! The plant receives a commanded pusher velocity in the world (zero-order hold) and moves
//! the slider by quasi-static mechanics with **its own** [`Model`] (its own `mu_p` and limit
//! surface, which may differ from the controller's). It never integrates a controller's
//! `f(x, u)`.
//!
//! # Geometry
//!
//! Slider pose `s = (x, y, θ)`, pusher pose `P = (p_x, p_y, θ_p)` in the world. The bar of a
//! line pusher points along `R(θ_p)(0, 1)` (flush with the face when `θ_p = θ`); its contacts
//! are the end points `E_c = P + R(θ_p)(0, o_c)`, `o = (-d_w/2, +d_w/2)`; the point pusher's
//! single contact is `P` itself. In the slider's body frame a contact sits at
//! `q_c = R(θ)ᵀ (E_c - s)` with gap `g_c = -a/2 - q_c.x` (`>= 0`: not penetrating). A
//! contact is *on the face* when `|q_c.y| <= b/2` and `q_c.x <= 0` (not beyond the slider's
//! centre line); contacts off the face carry no force.
//!
//! # Mechanics, per substep of length `h`
//!
//! The command is the world velocity `v` of `P` and the bar's rate `ω_p` (ignored by the
//! point pusher). The contact LCP of [`crate::contact`] gives the slider's body twist `t`
//! from the contacts' geometry and end point velocities; the slider pose then follows the
//! exact SE(2) exponential of `t` over `h` (`pose.rs`), and the pusher moves kinematically
//! (`P += v h`, `θ_p += ω_p h`).
//!
//! Each substep is an explicit midpoint step (see `Plant::substep`), so a sticking contact
//! does not creep along the face.
//!
//! Separation falls out of the complementarity: a pusher moving away gets `f_n = 0`, the
//! slider stays put and the gap opens; contact resumes when the pusher reaches the face.

mod disturbance;
mod pose;

use crate::contact::{in_contact_axes, solve_contacts, ContactGeom, ContactSolution};
pub use crate::contact::{
    resolve_velocity, ContactMode, LcpStatus, Resolution, FORCE_TOL, MAX_DEPENETRATION_SPEED, SLIP_TOL,
};
pub use crate::rng::Rng;
use disturbance::CommandQueue;
use pose::integrate_pose;

use crate::error::{check_finite, InputError, SettingsError};
use crate::geometry::SliderParams;
use crate::model::{wrap_angle, Mode, Model, PusherKind, PusherParams, State, MAX_NC};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Largest integration substep \[s\] (model §8).
pub const MAX_DT: f64 = 1e-3;
/// Largest supported latency \[s\].
pub const MAX_LATENCY: f64 = 1.0;
/// Commands that can be in flight at once (sent but not yet superseded by a command that has
/// taken effect); e.g. 1 s of latency at 1 kHz.
pub const COMMAND_BUFFER: usize = 1024;
/// Longest `duration` accepted by [`Plant::step`] \[s\].
pub const MAX_STEP_DURATION: f64 = 60.0;
/// Times closer than this are the same instant \[s\].
const TIME_EPS: f64 = 1e-12;

/// Settings of the plant. Defaults are the paper's parameters with no disturbances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantSettings {
    /// The plant's slider (may differ from the controller's, e.g. `pressure_scale` for `c`).
    pub slider: SliderParams,
    /// The plant's pusher (kind, `mu_p`, `d_w`; `mu_p` may differ from the controller's).
    pub pusher: PusherParams,
    /// Largest integration substep \[s\], in `(0, 1e-3]`.
    pub dt: f64,
    /// Standard deviation of the pose measurement noise of [`Plant::measure`]: `x`, `y` \[m\]
    /// and `θ` \[rad\]; each `>= 0`.
    pub pose_noise_std: [f64; 3],
    /// Control latency \[s\], in `[0, 1]`: a command takes effect this long after it is sent.
    pub latency: f64,
    /// Seed of the measurement noise.
    pub seed: u64,
}

impl Default for PlantSettings {
    fn default() -> Self {
        Self {
            slider: SliderParams::default(),
            pusher: PusherParams::default(),
            dt: MAX_DT,
            pose_noise_std: [0.0; 3],
            latency: 0.0,
            seed: 0,
        }
    }
}

impl PlantSettings {
    /// Checks every field (including the slider and pusher parameters).
    pub fn validate(&self) -> Result<(), SettingsError> {
        Model::new(self.slider, self.pusher)?;
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= MAX_DT) {
            return Err(SettingsError::Invalid { name: "plant.dt", value: self.dt, reason: "must lie in (0, 1e-3] s" });
        }
        const NAMES: [&str; 3] = ["plant.pose_noise_std[0]", "plant.pose_noise_std[1]", "plant.pose_noise_std[2]"];
        for (name, &v) in NAMES.iter().zip(&self.pose_noise_std) {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SettingsError::Invalid { name, value: v, reason: "must be finite and >= 0" });
            }
        }
        if !(self.latency.is_finite() && (0.0..=MAX_LATENCY).contains(&self.latency)) {
            return Err(SettingsError::Invalid {
                name: "plant.latency",
                value: self.latency,
                reason: "must lie in [0, 1] s",
            });
        }
        Ok(())
    }

    /// Parses settings from JSON (missing keys take their defaults, unknown keys are an
    /// error) and validates them.
    pub fn from_json(text: &str) -> Result<Self, SettingsError> {
        let s: Self = serde_json::from_str(text).map_err(|e| SettingsError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }
}

/// One contact after a substep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Separated, sticking or sliding.
    pub mode: ContactMode,
    /// Normal force `f_n` \[N\] during the last substep.
    pub normal_force: f64,
    /// Tangential force `f_t` \[N\] during the last substep (along `d`, on the slider).
    pub tangential_force: f64,
    /// Gap `g = -a/2 - q.x` \[m\] at the current pose (negative: penetrating).
    pub gap: f64,
    /// Contact point `q` in the slider's body frame \[m\] at the current pose.
    pub position: [f64; 2],
    /// Whether the contact point lies on the pushed face (see the module docs).
    pub on_face: bool,
    /// Velocity of the pusher relative to the slider's material point, body axes \[m/s\],
    /// during the last substep.
    pub relative_velocity: [f64; 2],
}

impl Default for Contact {
    fn default() -> Self {
        Self {
            mode: ContactMode::Separated,
            normal_force: 0.0,
            tangential_force: 0.0,
            gap: 0.0,
            position: [0.0; 2],
            on_face: false,
            relative_velocity: [0.0; 2],
        }
    }
}

/// The contacts of the pusher after a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactInfo {
    /// Number of meaningful entries in `contacts` (1 point, 2 line).
    pub n_contacts: usize,
    /// Per contact.
    pub contacts: [Contact; MAX_NC],
    /// The slider's body twist `[v_x, v_y, ω]` during the last substep.
    pub twist: Vector3<f64>,
}

impl ContactInfo {
    /// The meaningful contacts.
    pub fn active(&self) -> &[Contact] {
        &self.contacts[..self.n_contacts]
    }

    /// Whether any contact carries a normal force.
    pub fn in_contact(&self) -> bool {
        self.active().iter().any(|c| c.mode != ContactMode::Separated)
    }

    /// The pusher's overall mode: `None` when no contact is loaded, `Stick` when every loaded
    /// contact sticks, otherwise the sliding direction of the first sliding contact.
    pub fn mode(&self) -> Option<Mode> {
        let mut out = None;
        for c in self.active() {
            match c.mode.mode() {
                Some(Mode::Stick) => out = out.or(Some(Mode::Stick)),
                Some(m) => return Some(m),
                None => {}
            }
        }
        out
    }

    /// The smallest gap over the contacts \[m\].
    pub fn min_gap(&self) -> f64 {
        self.active().iter().fold(f64::INFINITY, |g, c| g.min(c.gap))
    }
}

/// What one call to [`Plant::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Integration substeps taken.
    pub substeps: u32,
    /// Substeps whose LCP failed and were treated as separated.
    pub lcp_failures: u32,
    /// Substeps whose LCP needed a retry (ties broken, regularised, or the enumeration of
    /// contact modes).
    pub lcp_retries: u32,
    /// Largest number of Lemke pivots in a substep.
    pub max_pivots: u32,
    /// Commands dropped because [`COMMAND_BUFFER`] commands were in flight (latency only).
    pub dropped_commands: u32,
    /// The contacts after the step.
    pub contact: ContactInfo,
}

/// The velocity-driven quasi-static plant (module docs).
#[derive(Debug, Clone)]
pub struct Plant {
    settings: PlantSettings,
    model: Model,
    /// Slider pose `(x, y, θ)`, `θ` unwrapped.
    slider: Vector3<f64>,
    /// Pusher pose `(p_x, p_y, θ_p)`, `θ_p` unwrapped.
    pusher: Vector3<f64>,
    time: f64,
    contact: ContactInfo,
    rng: Rng,
    queue: CommandQueue,
}

impl Plant {
    /// A plant with the slider at `x0 = [x, y, θ, p]` and the pusher flush on the face at
    /// contact coordinate `p`, gap 0.
    ///
    /// # Errors
    /// Invalid settings, a non-finite `x0`, or `|p| > p_max`.
    pub fn new(settings: PlantSettings, x0: &State) -> crate::Result<Self> {
        settings.validate()?;
        let model = Model::new(settings.slider, settings.pusher)?;
        if x0.iter().any(|v| !v.is_finite()) {
            return Err(InputError::NonFinite("initial state").into());
        }
        if x0[3].abs() > model.p_max() {
            return Err(InputError::OffFace { p: x0[3], limit: model.p_max() }.into());
        }
        let slider = Vector3::new(x0[0], x0[1], x0[2]);
        let r = model.slider().frame(x0[3]).r;
        let (s, c) = x0[2].sin_cos();
        let pusher = Vector3::new(x0[0] + c * r[0] - s * r[1], x0[1] + s * r[0] + c * r[1], x0[2]);
        Ok(Self::build(settings, model, slider, pusher))
    }

    /// A plant with explicit slider pose `(x, y, θ)` and pusher pose `(p_x, p_y, θ_p)`
    /// (e.g. starting separated).
    ///
    /// # Errors
    /// Invalid settings, non-finite poses, or a pusher penetrating the pushed face.
    pub fn with_poses(
        settings: PlantSettings,
        slider_pose: &Vector3<f64>,
        pusher_pose: &Vector3<f64>,
    ) -> crate::Result<Self> {
        settings.validate()?;
        let model = Model::new(settings.slider, settings.pusher)?;
        if slider_pose.iter().chain(pusher_pose.iter()).any(|v| !v.is_finite()) {
            return Err(InputError::NonFinite("initial pose").into());
        }
        let plant = Self::build(settings, model, *slider_pose, *pusher_pose);
        if plant.penetration() > 1e-12 {
            return Err(InputError::Invalid("the pusher penetrates the pushed face").into());
        }
        Ok(plant)
    }

    fn build(settings: PlantSettings, model: Model, slider: Vector3<f64>, pusher: Vector3<f64>) -> Self {
        let mut plant = Self {
            settings,
            model,
            slider,
            pusher,
            time: 0.0,
            contact: ContactInfo { n_contacts: model.n_contacts(), ..Default::default() },
            rng: Rng::new(settings.seed),
            queue: CommandQueue::new(),
        };
        plant.refresh_geometry();
        plant
    }

    /// The settings.
    pub fn settings(&self) -> &PlantSettings {
        &self.settings
    }

    /// The plant's own model (built from its settings).
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Simulated time \[s\].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Slider pose `(x, y, θ)`, `θ` wrapped to `(-π, π]`.
    pub fn slider_pose(&self) -> Vector3<f64> {
        Vector3::new(self.slider[0], self.slider[1], wrap_angle(self.slider[2]))
    }

    /// Pusher pose `(p_x, p_y, θ_p)` of the reference point, `θ_p` wrapped to `(-π, π]`.
    pub fn pusher_pose(&self) -> Vector3<f64> {
        Vector3::new(self.pusher[0], self.pusher[1], wrap_angle(self.pusher[2]))
    }

    /// The true state `[x, y, θ, p]`, `p` the body-y coordinate of the pusher's reference
    /// point (meaningful when separated too).
    pub fn state(&self) -> State {
        self.state_from(&self.slider)
    }

    /// The smallest gap between the pusher's contacts and the face's line \[m\] (negative:
    /// penetrating); off-face contacts count too.
    pub fn gap(&self) -> f64 {
        self.contact.min_gap()
    }

    /// The contacts: forces, mode and relative velocity of the last substep, and the
    /// geometry (gap, position, on-face) at the current pose.
    pub fn contact(&self) -> &ContactInfo {
        &self.contact
    }

    /// Advances the plant by `duration` seconds holding the commanded pusher velocity
    /// `cmd = [v_x, v_y, ω_p]` (world frame, at the reference point; `ω_p` is ignored by the
    /// point pusher), taking effect after the configured latency (until then the previous
    /// command holds, zero before the first). Substeps are at most `dt` long and split at the
    /// instants a command takes effect. Allocation-free.
    ///
    /// # Errors
    /// A non-finite command, or `duration` not in `[0, 60]` s; the plant is unchanged.
    pub fn step(&mut self, cmd: &Vector3<f64>, duration: f64) -> Result<StepInfo, InputError> {
        if cmd.iter().any(|v| !v.is_finite()) {
            return Err(InputError::NonFinite("pusher velocity command"));
        }
        if !(duration.is_finite() && (0.0..=MAX_STEP_DURATION).contains(&duration)) {
            return Err(InputError::Invalid("step duration must lie in [0, 60] s"));
        }
        let mut info = StepInfo {
            substeps: 0,
            lcp_failures: 0,
            lcp_retries: 0,
            max_pivots: 0,
            dropped_commands: 0,
            contact: self.contact,
        };
        if self.queue.push(self.time + self.settings.latency, *cmd) {
            info.dropped_commands += 1;
        }
        let t_end = self.time + duration;
        let mut tau = self.time;
        while t_end - tau > TIME_EPS {
            let (v, next) = self.queue.at(tau);
            let seg_end = next.min(t_end);
            let len = seg_end - tau;
            let n = ((len / self.settings.dt) * (1.0 - 1e-12)).ceil().max(1.0);
            let h = len / n;
            for _ in 0..n as u64 {
                let sol = self.substep(&v, h);
                info.substeps += 1;
                info.lcp_failures += u32::from(sol.status == LcpStatus::Failed);
                info.lcp_retries += u32::from(sol.retried);
                info.max_pivots = info.max_pivots.max(sol.pivots as u32);
            }
            tau = seg_end;
        }
        self.time = t_end;
        self.refresh_geometry();
        info.contact = self.contact;
        Ok(info)
    }

    /// Contact geometry for slider pose `slider`, pusher pose `pusher` and command `cmd`.
    fn geometry(&self, slider: &Vector3<f64>, pusher: &Vector3<f64>, cmd: &Vector3<f64>) -> [ContactGeom; MAX_NC] {
        let omega = if self.model.kind() == PusherKind::Line { cmd[2] } else { 0.0 };
        let (s, c) = slider[2].sin_cos();
        let (sp, cp) = pusher[2].sin_cos();
        let mut geom = [ContactGeom::default(); MAX_NC];
        for (k, g) in geom.iter_mut().enumerate().take(self.model.n_contacts()) {
            let o = self.model.contact_offset(k);
            let off = [-sp * o, cp * o];
            let e = [pusher[0] + off[0], pusher[1] + off[1]];
            let ve = [cmd[0] - omega * off[1], cmd[1] + omega * off[0]];
            let (dx, dy) = (e[0] - slider[0], e[1] - slider[1]);
            let q = [c * dx + s * dy, -s * dx + c * dy];
            let loc = self.model.slider().locate(q);
            let (n, d) = (loc.frame.n, loc.frame.d);
            *g = ContactGeom {
                q,
                n,
                d,
                gap: loc.gap,
                v: in_contact_axes(&n, &d, [c * ve[0] + s * ve[1], -s * ve[0] + c * ve[1]]),
                on_face: loc.on_face,
            };
        }
        geom
    }

    /// The pusher pose after moving at `cmd` for `h`.
    fn pusher_after(&self, cmd: &Vector3<f64>, h: f64) -> Vector3<f64> {
        let turn = if self.model.kind() == PusherKind::Line { cmd[2] * h } else { 0.0 };
        self.pusher + Vector3::new(cmd[0] * h, cmd[1] * h, turn)
    }

    /// Deepest penetration of an on-face contact (0 if none).
    fn penetration(&self) -> f64 {
        self.deepest_penetration().0
    }

    /// Deepest penetration of an on-face contact (0 if none) and that contact's normal.
    fn deepest_penetration(&self) -> (f64, [f64; 2]) {
        let geom = self.geometry(&self.slider, &self.pusher, &Vector3::zeros());
        geom[..self.model.n_contacts()].iter().filter(|g| g.on_face).fold((0.0f64, [1.0, 0.0]), |(p, n), g| {
            if -g.gap > p {
                (-g.gap, g.n)
            } else {
                (p, n)
            }
        })
    }

    fn refresh_geometry(&mut self) {
        let geom = self.geometry(&self.slider, &self.pusher, &Vector3::zeros());
        for (c, g) in self.contact.contacts.iter_mut().zip(&geom) {
            c.gap = g.gap;
            c.position = g.q;
            c.on_face = g.on_face;
        }
    }

    /// One explicit-midpoint substep: the LCP at the start predicts the slider's motion; the
    /// LCP again at the predicted mid-substep poses (contact points and body axes, keeping
    /// the start's gaps and on-face flags) gives the twist applied over the whole substep.
    /// The midpoint makes a sticking pusher's ZOH straight-line path and the slider's arc
    /// agree to `O(h³)` per substep; a single start-of-substep solve lets `p` drift at
    /// `O(h ω v)`.
    fn substep(&mut self, cmd: &Vector3<f64>, h: f64) -> ContactSolution {
        let start = self.geometry(&self.slider, &self.pusher, cmd);
        let pred = solve_contacts(&self.model, &start, h);
        let sol = if pred.f_n.iter().all(|&f| f == 0.0) {
            // Nothing loaded: the slider stays put and the corrector would repeat the same.
            pred
        } else {
            let mut mid_slider = self.slider;
            integrate_pose(&mut mid_slider, &pred.twist, 0.5 * h);
            let mut mid = self.geometry(&mid_slider, &self.pusher_after(cmd, 0.5 * h), cmd);
            for (m, s) in mid.iter_mut().zip(&start) {
                m.gap = s.gap;
                m.on_face = s.on_face;
            }
            let mut sol = solve_contacts(&self.model, &mid, h);
            sol.pivots = sol.pivots.max(pred.pivots);
            sol.retried |= pred.retried;
            sol
        };
        integrate_pose(&mut self.slider, &sol.twist, h);
        self.pusher = self.pusher_after(cmd, h);
        self.contact.twist = sol.twist;
        for c in 0..self.model.n_contacts() {
            let ct = &mut self.contact.contacts[c];
            ct.mode = sol.modes[c];
            ct.normal_force = sol.f_n[c];
            ct.tangential_force = sol.f_t[c];
            ct.relative_velocity = sol.v_rel[c];
        }
        sol
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn se2_exponential_matches_fine_euler() {
        let t = Vector3::new(0.05, -0.01, 0.8);
        let mut exact = Vector3::new(0.1, -0.2, 0.3);
        let mut euler = exact;
        integrate_pose(&mut exact, &t, 0.5);
        let n = 200_000;
        for _ in 0..n {
            let (s, c) = euler[2].sin_cos();
            let h = 0.5 / n as f64;
            euler += h * Vector3::new(c * t[0] - s * t[1], s * t[0] + c * t[1], t[2]);
        }
        assert_relative_eq!(exact, euler, epsilon = 1e-6);
        // Straight motion through the series branch.
        let mut p = Vector3::zeros();
        integrate_pose(&mut p, &Vector3::new(1.0, 2.0, 0.0), 0.1);
        assert_relative_eq!(p, Vector3::new(0.1, 0.2, 0.0), epsilon = 1e-15);
    }

    #[test]
    fn normals_have_unit_variance() {
        let mut rng = Rng::new(7);
        let n = 100_000;
        let (mut m, mut v) = (0.0, 0.0);
        for _ in 0..n {
            let x = rng.normal();
            m += x;
            v += x * x;
        }
        m /= n as f64;
        v = v / n as f64 - m * m;
        assert!(m.abs() < 0.02 && (v - 1.0).abs() < 0.02, "mean {m}, var {v}");
    }

    #[test]
    fn queue_applies_latency_and_drops_when_full() {
        let mut q = CommandQueue::new();
        assert_eq!(q.at(0.0), (Vector3::zeros(), f64::INFINITY));
        q.push(0.5, Vector3::x());
        assert_eq!(q.at(0.0), (Vector3::zeros(), 0.5));
        q.push(1.0, Vector3::y());
        assert_eq!(q.at(0.6), (Vector3::x(), 1.0));
        assert_eq!(q.at(1.0), (Vector3::y(), f64::INFINITY));
        let mut dropped = 0;
        for i in 0..COMMAND_BUFFER + 5 {
            dropped += usize::from(q.push(2.0 + i as f64, Vector3::z()));
        }
        assert_eq!(dropped, 6);
        assert_eq!(q.at(1.5).0, Vector3::y());
    }

    #[test]
    fn almost_flush_line_pusher_sequence_solves() {
        // Found by the random-command property test: a near-singular J A Jᵀ on which
        // pivoting alone loses its way.
        let mut s = PlantSettings::default();
        s.pusher.kind = PusherKind::Line;
        s.pusher.mu_p = 0.05;
        let m = Model::new(s.slider, s.pusher).unwrap();
        let x0 = State::new(0.0, 0.0, 0.0, -0.8755367130600081 * m.p_max());
        let mut plant = Plant::new(s, &x0).unwrap();
        let mut cmds = [[0.0; 3]; 12];
        cmds[8][2] = -0.0009534643764502607;
        cmds[9][1] = 0.07761855810098946;
        for c in &cmds {
            let v = Vector3::new(c[0] + 0.1, c[1], 10.0 * c[2]);
            let info = plant.step(&v, 0.004).unwrap();
            assert_eq!(info.lcp_failures, 0);
            assert!(plant.gap() > -1e-9);
        }
    }
}
