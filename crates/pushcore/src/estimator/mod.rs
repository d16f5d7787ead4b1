//! Offset-free state estimator: an extended Kalman filter on the state augmented with a
//! constant disturbance, fed by timestamped camera frames and the commands sent.
//!
//! It sits between the measurements and the controller: it knows the model and the commands,
//! nothing of the QP, the schedules or the classifier, and never reads a clock (every call
//! takes its time). Nothing here allocates after [`Estimator::new`].
//!
//! # Model
//!
//! Augmented state `z = [x, y, θ, p, d_x, d_y, d_ω, d_p]`, with the disturbance model of
//! `mpc::observer` (a constant velocity offset in the slider's body frame, a random walk):
//!
//! ```text
//! ż = g(z, v) + w,     g = [R(θ) (t_xy + d_xy) ; t_ω + d_ω ; ṗ + d_p ; 0 ; 0 ; 0 ; 0]
//! ```
//!
//! where `v = [v_x, v_y, ω]` is the commanded world pusher velocity (zero-order hold from
//! the time it was recorded) and `(t, ṗ) = contact::resolve_velocity(model, [x, y, θ, p̄], v)`
//! the controller's own quasi-static resolution of it for a flush pusher, `p̄ = clamp(p,
//! ±p_max)` (a failed resolution counts as `t = 0, ṗ = 0`). For a command the MPC planned
//! from `u`, `resolve_velocity` returns `f(x, u)`, so this is the MPC's `f(x, u) + D(θ) d`.
//! `w` is white with density `Q_c = diag(q_s², q_s², q_θ², q_p², q_d²)` (module
//! [`EstimatorSettings`]).
//!
//! **Out of contact** (a command recorded with `in_contact = false`) the slider is still:
//! `g = 0`, `d` is neither applied nor random-walked (its covariance frozen), the pose and
//! `p` get their process noise. The next frame taken out of contact re-initialises the
//! filter from the measurement anyway (below).
//!
//! # Discretisation (prediction from `t_0` to `t_1`)
//!
//! The interval is cut at every recorded command time; a piece of length `L` is split into
//! `n = max(1, ceil(L / h_max - 1e-9))` equal substeps `h = L / n` (`h_max` =
//! `max_substep`). A command is in effect at `τ` when it was recorded at `t_c <= τ + 1e-9`;
//! before the first command the pusher is still (zero velocity, in contact). One substep is
//! the explicit midpoint rule (as the plant's), with its exact derivative for the covariance:
//!
//! ```text
//! z_m = z + h/2 g(z),   z⁺ = z + h g(z_m)
//! F   = I + h G(z_m) (I + h/2 G(z)),   P⁺ = F P Fᵀ + h Q_c,   P⁺ ← (P⁺ + P⁺ᵀ)/2
//! ```
//!
//! `G = ∂g/∂z`: zero columns for `x, y`; central differences with step `1e-6` for `θ` and
//! `p` (the resolution is piecewise smooth, an LCP); `∂g/∂d = blockdiag(R(θ), 1, 1)` in
//! rows `0..4`. Out of contact `F = I` and `Q_c` has zero `d` block.
//!
//! # Measurement
//!
//! A frame at sample time `t_s` holds the slider pose `(x, y, θ)` and the pusher pose
//! (reference point and, line pusher, bar angle; model §13). Its model, five rows:
//!
//! ```text
//! h(z) = [x, y, θ, (x, y) + R(θ) q(p)],     q(p) = r(p) - r_tip n(p)
//! ```
//!
//! with `r, n` the boundary point and inward normal of `Slider::frame` (rectangle:
//! `q = (-a/2 - r_tip, p)`; disk: `(r + r_tip)(-cos p, sin p)`) and `r_tip` = `tip_radius`.
//! The bar angle is not used: the state has no bar angle (the contact model takes the bar
//! flush), and an unflush bar (up to the robot's `max_misalignment`) would bias `θ`.
//! `R = diag(σ_s², σ_s², σ_θ², σ_p², σ_p²)`. The angle row of the innovation `ν = y - h(z)`
//! is wrapped to `(-π, π]`. With `H = ∂h/∂z` (analytic), `S = H P Hᵀ + R`, the normalised
//! innovation `NIS = νᵀ S⁻¹ ν`, gain `K = P Hᵀ S⁻¹`, the update is `z ← z + K ν` and the
//! Joseph form `P ← (I - K H) P (I - K H)ᵀ + K R Kᵀ`, symmetrised; `d` is then clamped to
//! `±max_velocity` (`d_x, d_y, d_p`) and `±max_rate` (`d_ω`).
//!
//! # Time, latency and bad frames
//!
//! The filter is kept at the sample time `t_f` of the newest frame it used. A frame with
//! `t_s > t_f + 1e-9` is predicted to from `t_f` with the recorded commands, then used. A
//! frame at `|t_s - t_f| <= 1e-9` is a duplicate and one with `t_s < t_f` out of order: both
//! are ignored. A frame with a non-finite value is ignored. A missing frame needs nothing:
//! [`Estimator::estimate`] predicts further. Each case has a [`FrameStatus`] and a counter;
//! none is an error.
//!
//! [`Estimator::estimate`]`(t)` predicts the mean from `t_f` to `t` with the commands sent
//! since (latency compensation), without changing the filter; with `latency_compensation`
//! off it returns the filter's state at `t_f` (an old frame taken as new). `t <= t_f` gives
//! the filter's state.
//!
//! Commands live in a ring of [`COMMAND_CAPACITY`] entries; commands older than the one in
//! effect at `t_f` are dropped as frames are used. When the ring is full the oldest entry is
//! overwritten (counted): if the command in effect at `t_f` is lost, the history is
//! incomplete, the next frame re-initialises the filter ([`ResetReason::History`]), and an
//! estimate made meanwhile takes the pusher as still (in contact) until the oldest retained
//! command and says so (`Estimate::history_complete`). 128 entries hold 0.5 s at 250 Hz,
//! far more than a camera's latency; only a frame gap that long loses history.
//!
//! # Resets and gating
//!
//! The filter is (re-)initialised from a frame (`x, y, θ` measured, `p` the measured pusher's
//! contact coordinate `Slider::locate_inflated(R(θ)ᵀ(P - s), r_tip).s` clamped to `±p_max`,
//! `d = 0`, `P = P_0`) on the first frame, after [`Estimator::reset`], on a frame taken out
//! of contact, when the slider position innovation `|ν_xy|` exceeds `reset_jump` (a push, or
//! a lost contact), after more than `max_rejections` consecutive rejected frames, and when
//! the command history is incomplete. A frame whose `NIS` exceeds `gate` is rejected (an
//! outlier: the filter keeps its prediction to `t_s`). `P_0 = diag(σ_s², σ_s², σ_θ², σ_c²,
//! σ_d0²)` with `σ_c = sqrt(σ_s² + σ_p²) / |q'(0)|`.
//!
//! Switched off (`enabled = false`), the estimator passes the newest frame's state through
//! with `d = 0`, as the paper's controller reads a measurement.

use crate::contact::resolve_velocity;
use crate::error::SettingsError;
use crate::model::{wrap_angle, Model, PusherKind, State, NX};
use nalgebra::{SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

mod commands;
mod dynamics;
mod settings;
mod status;

pub use crate::sensing::CameraFrame;
use commands::{Command, Ring};
pub use settings::{EstimatorChoice, EstimatorOverrides, EstimatorSettings};
pub use status::{CommandStatus, Counters, Estimate, FrameStatus, ResetReason, Snapshot};

/// Dimension of the augmented state `z`.
pub const NZ: usize = 8;
/// Rows of the measurement model.
pub const NY: usize = 5;
/// Entries of the command ring (module docs).
pub const COMMAND_CAPACITY: usize = 128;
/// Times closer than this are the same instant \[s\].
pub const TIME_EPS: f64 = 1e-9;
/// Central-difference step of `G = ∂g/∂z` in `θ` \[rad\] and `p` \[m or rad\].
pub const FD_STEP: f64 = 1e-6;
/// Ratio `ω τ` of the chain's natural frequency to the time constant (module docs of
/// [`EstimatorSettings::disturbance_noise`]): a second-order step response with damping
/// `1/√2` reaches 63 % at `ω t ≈ 1.75`.
const OMEGA_TAU: f64 = 1.75;

/// Augmented state vector.
pub type ZVec = SVector<f64, NZ>;
/// Augmented covariance.
pub type ZMat = SMatrix<f64, NZ, NZ>;
/// Measurement vector.
pub type YVec = SVector<f64, NY>;

/// The offset-free extended Kalman filter (module docs).
#[derive(Debug, Clone)]
pub struct Estimator {
    model: Model,
    settings: EstimatorSettings,
    /// `Q_c` diagonal in and out of contact.
    q_contact: ZVec,
    q_free: ZVec,
    p0: ZMat,
    r_diag: YVec,
    ring: Ring,
    t: f64,
    initialized: bool,
    z: ZVec,
    p: ZMat,
    innovation: YVec,
    nis: f64,
    rejections: u32,
    /// [`Estimator::reset`] was called on an initialised filter.
    pending_reset: bool,
    status: Option<FrameStatus>,
    counters: Counters,
    /// Estimator off: the newest frame's state.
    passthrough: Option<(f64, State)>,
}

impl Estimator {
    /// An estimator for `model` (the controller's).
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(model: Model, settings: EstimatorSettings) -> Result<Self, SettingsError> {
        settings.validate()?;
        let mut e = Self {
            model,
            settings,
            q_contact: ZVec::zeros(),
            q_free: ZVec::zeros(),
            p0: ZMat::zeros(),
            r_diag: YVec::zeros(),
            ring: Ring::new(),
            t: f64::NAN,
            initialized: false,
            z: ZVec::zeros(),
            p: ZMat::zeros(),
            innovation: YVec::zeros(),
            nis: 0.0,
            rejections: 0,
            pending_reset: false,
            status: None,
            counters: Counters::default(),
            passthrough: None,
        };
        e.derive();
        Ok(e)
    }

    fn derive(&mut self) {
        let s = &self.settings;
        let fr = self.model.slider().frame(0.0);
        let dq = (fr.dr[0] - s.tip_radius * fr.dn[0]).hypot(fr.dr[1] - s.tip_radius * fr.dn[1]);
        let sigma_c = s.sigma_slider_pos.hypot(s.sigma_pusher_pos) / dq;
        let qd = s.disturbance_noise(sigma_c);
        let (qs, qt, qp) = (s.position_noise, s.angle_noise, s.contact_noise);
        let base = [qs * qs, qs * qs, qt * qt, qp * qp];
        for i in 0..NX {
            self.q_contact[i] = base[i];
            self.q_free[i] = base[i];
            self.q_contact[NX + i] = qd[i] * qd[i];
            self.q_free[NX + i] = 0.0;
        }
        let sd = s.initial_disturbance_std;
        let p0 = [s.sigma_slider_pos, s.sigma_slider_pos, s.sigma_slider_angle, sigma_c, sd[0], sd[1], sd[2], sd[3]];
        self.p0 = ZMat::from_diagonal(&ZVec::from_fn(|i, _| p0[i] * p0[i]));
        let (a, b, c) = (s.sigma_slider_pos, s.sigma_slider_angle, s.sigma_pusher_pos);
        self.r_diag = YVec::new(a * a, a * a, b * b, c * c, c * c);
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The settings.
    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    /// Replaces the settings and resets the filter (the command history is kept).
    ///
    /// # Errors
    /// Invalid settings (nothing changes).
    pub fn set_settings(&mut self, settings: EstimatorSettings) -> Result<(), SettingsError> {
        settings.validate()?;
        self.settings = settings;
        self.derive();
        self.reset();
        Ok(())
    }

    /// Forgets the state: the next frame re-initialises the filter (a push or a lost contact
    /// the caller knows of). Commands are kept.
    pub fn reset(&mut self) {
        if self.initialized {
            self.pending_reset = true;
        }
        self.initialized = false;
        self.passthrough = None;
        self.rejections = 0;
    }
}

impl Estimator {
    /// Records the command sent at `t`: world pusher velocity `v = [v_x, v_y, ω]`, held
    /// until the next, and whether the controller was pushing (in contact) when it sent it.
    /// Commands must come in time order; one at the newest one's time replaces it.
    pub fn record_command(&mut self, t: f64, v: &Vector3<f64>, in_contact: bool) -> CommandStatus {
        if !t.is_finite() || v.iter().any(|x| !x.is_finite()) {
            self.counters.commands_ignored += 1;
            return CommandStatus::NonFinite;
        }
        let c = Command { t, v: *v, contact: in_contact };
        if let Some(last) = self.ring.last() {
            if (t - last.t).abs() <= TIME_EPS {
                let i = (self.ring.start + self.ring.len - 1) % COMMAND_CAPACITY;
                self.ring.buf[i] = Command { t: last.t, ..c };
                return CommandStatus::Replaced;
            }
            if t < last.t {
                self.counters.commands_ignored += 1;
                return CommandStatus::OutOfOrder;
            }
        }
        self.counters.commands += 1;
        if self.ring.push(c) {
            self.counters.commands_overwritten += 1;
            CommandStatus::Overwrote
        } else {
            CommandStatus::Recorded
        }
    }

    /// Uses the frame (module docs, "Time, latency and bad frames"); `in_contact`: whether
    /// the caller judges the pusher in contact in this frame (out of contact the filter is
    /// re-initialised from it).
    pub fn update(&mut self, frame: &CameraFrame, in_contact: bool) -> FrameStatus {
        let st = self.update_inner(frame, in_contact);
        self.status = Some(st);
        let c = &mut self.counters;
        c.frames += 1;
        match st {
            FrameStatus::Updated => c.updated += 1,
            FrameStatus::Rejected => c.rejected += 1,
            FrameStatus::Duplicate => c.duplicates += 1,
            FrameStatus::OutOfOrder => c.out_of_order += 1,
            FrameStatus::NonFinite => c.non_finite += 1,
            FrameStatus::Initialized | FrameStatus::Passthrough => {}
            FrameStatus::Reset(r) => match r {
                ResetReason::Jump => c.resets_jump += 1,
                ResetReason::Outliers => c.resets_outliers += 1,
                ResetReason::NoContact => c.resets_no_contact += 1,
                ResetReason::History => c.resets_history += 1,
                ResetReason::Requested => {}
            },
        }
        if matches!(st, FrameStatus::Initialized | FrameStatus::Reset(_)) {
            c.resets += 1;
        }
        st
    }

    fn update_inner(&mut self, frame: &CameraFrame, in_contact: bool) -> FrameStatus {
        if !frame.time.is_finite() || frame.slider.iter().chain(frame.pusher.iter()).any(|v| !v.is_finite()) {
            return FrameStatus::NonFinite;
        }
        if !self.settings.enabled {
            if let Some((tp, _)) = self.passthrough {
                if (frame.time - tp).abs() <= TIME_EPS {
                    return FrameStatus::Duplicate;
                }
                if frame.time < tp {
                    return FrameStatus::OutOfOrder;
                }
            }
            self.passthrough = Some((frame.time, self.measured_state(frame)));
            self.t = frame.time;
            return FrameStatus::Passthrough;
        }
        if self.t.is_finite() {
            if (frame.time - self.t).abs() <= TIME_EPS {
                return FrameStatus::Duplicate;
            }
            if frame.time < self.t {
                return FrameStatus::OutOfOrder;
            }
        }
        if !self.initialized {
            let st = if std::mem::take(&mut self.pending_reset) {
                FrameStatus::Reset(ResetReason::Requested)
            } else {
                FrameStatus::Initialized
            };
            return self.reinit(frame, st);
        }
        if !in_contact {
            return self.reinit(frame, FrameStatus::Reset(ResetReason::NoContact));
        }
        if !self.ring.complete_from(self.t) {
            return self.reinit(frame, FrameStatus::Reset(ResetReason::History));
        }
        let (mut z, mut p) = (self.z, self.p);
        self.predict(&mut z, Some(&mut p), self.t, frame.time);
        self.z = z;
        self.p = p;
        self.t = frame.time;
        self.ring.prune(self.t);
        let y = YVec::new(frame.slider[0], frame.slider[1], frame.slider[2], frame.pusher[0], frame.pusher[1]);
        let (hz, hm) = self.measure_model(&self.z);
        let mut nu = y - hz;
        nu[2] = wrap_angle(nu[2]);
        self.innovation = nu;
        let s = hm * self.p * hm.transpose() + SMatrix::<f64, NY, NY>::from_diagonal(&self.r_diag);
        let Some(chol) = s.cholesky() else {
            self.nis = f64::INFINITY;
            return self.reinit(frame, FrameStatus::Reset(ResetReason::Outliers));
        };
        let s_inv_nu = chol.solve(&nu);
        self.nis = nu.dot(&s_inv_nu);
        if nu[0].hypot(nu[1]) > self.settings.reset_jump {
            return self.reinit(frame, FrameStatus::Reset(ResetReason::Jump));
        }
        if self.nis.is_nan() || self.nis > self.settings.gate {
            self.rejections += 1;
            if self.rejections > self.settings.max_rejections {
                return self.reinit(frame, FrameStatus::Reset(ResetReason::Outliers));
            }
            return FrameStatus::Rejected;
        }
        self.rejections = 0;
        // K = P Hᵀ S⁻¹ = (S⁻¹ H P)ᵀ (S and P symmetric).
        let k = chol.solve(&(hm * self.p)).transpose();
        self.z += k * nu;
        let ikh = ZMat::identity() - k * hm;
        let r = SMatrix::<f64, NY, NY>::from_diagonal(&self.r_diag);
        let pn = ikh * self.p * ikh.transpose() + k * r * k.transpose();
        self.p = 0.5 * (pn + pn.transpose());
        let s = &self.settings;
        let bounds = [s.max_velocity, s.max_velocity, s.max_rate, s.max_velocity];
        for i in 0..NX {
            self.z[NX + i] = self.z[NX + i].clamp(-bounds[i], bounds[i]);
        }
        FrameStatus::Updated
    }

    /// The estimate for the controller at `t` (module docs); `None` before the first frame
    /// (or after a reset, until the next) and for a non-finite `t`.
    pub fn estimate(&self, t: f64) -> Option<Estimate> {
        if !t.is_finite() {
            return None;
        }
        if !self.settings.enabled {
            let (tp, x) = self.passthrough?;
            return Some(Estimate { t, state: x, disturbance: [0.0; NX], age: t - tp, history_complete: true });
        }
        if !self.initialized {
            return None;
        }
        let mut z = self.z;
        let complete = self.ring.complete_from(self.t);
        if self.settings.latency_compensation && t > self.t + TIME_EPS {
            self.predict(&mut z, None, self.t, t);
        }
        Some(Estimate {
            t,
            state: State::new(z[0], z[1], z[2], z[3]),
            disturbance: [z[4], z[5], z[6], z[7]],
            age: t - self.t,
            history_complete: complete,
        })
    }

    /// The filter's state, covariance, last innovation and counters.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            t: self.t,
            initialized: self.initialized,
            z: self.z,
            covariance: self.p,
            innovation: self.innovation,
            nis: self.nis,
            status: self.status,
            counters: self.counters,
        }
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The state `[x, y, θ, p]` a frame measures (module docs, "Resets and gating").
    pub fn measured_state(&self, frame: &CameraFrame) -> State {
        let sl = &frame.slider;
        let (s, c) = sl[2].sin_cos();
        let (dx, dy) = (frame.pusher[0] - sl[0], frame.pusher[1] - sl[1]);
        let q = [c * dx + s * dy, -s * dx + c * dy];
        let pm = self.model.p_max();
        let p = self.model.slider().locate_inflated(q, self.settings.tip_radius).s.clamp(-pm, pm);
        State::new(sl[0], sl[1], sl[2], p)
    }

    fn reinit(&mut self, frame: &CameraFrame, status: FrameStatus) -> FrameStatus {
        let x = self.measured_state(frame);
        self.z = ZVec::zeros();
        for i in 0..NX {
            self.z[i] = x[i];
        }
        self.p = self.p0;
        self.t = frame.time;
        self.initialized = true;
        self.pending_reset = false;
        self.rejections = 0;
        if matches!(status, FrameStatus::Reset(ResetReason::Jump | ResetReason::Outliers)) {
            // The innovation and NIS that caused it stay visible.
        } else {
            self.innovation = YVec::zeros();
            self.nis = 0.0;
        }
        self.ring.prune(self.t);
        status
    }
}
