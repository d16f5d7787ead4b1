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

/// Settings of the estimator (module docs). Defaults: [`EstimatorSettings::default_for`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorSettings {
    /// Filter; off, the newest frame's state is passed through with `d = 0`.
    pub enabled: bool,
    /// Standard deviation of the measured slider position, per axis, `σ_s` \[m\].
    pub sigma_slider_pos: f64,
    /// Standard deviation of the measured slider angle `σ_θ` \[rad\].
    pub sigma_slider_angle: f64,
    /// Standard deviation of the measured pusher reference point, per axis, `σ_p` \[m\].
    pub sigma_pusher_pos: f64,
    /// Nominal frame rate \[Hz\]: turns `time_constant` into the disturbance's process noise.
    pub rate: f64,
    /// Time constant of the disturbance estimate `τ` \[s\] (see
    /// [`EstimatorSettings::disturbance_noise`]).
    pub time_constant: f64,
    /// Process noise density on `x, y`, `q_s` \[m/√s\].
    pub position_noise: f64,
    /// Process noise density on the contact coordinate `p`, `q_p` \[m/√s\].
    pub contact_noise: f64,
    /// Process noise density on `θ`, `q_θ` \[rad/√s\].
    pub angle_noise: f64,
    /// Initial standard deviation of `d` (`d_x, d_y, d_ω, d_p`) \[m/s, m/s, rad/s, m/s\].
    pub initial_disturbance_std: [f64; NX],
    /// Bound on `|d_x|, |d_y|, |d_p|` \[m/s\].
    pub max_velocity: f64,
    /// Bound on `|d_ω|` \[rad/s\].
    pub max_rate: f64,
    /// Slider position innovation above which the filter resets \[m\].
    pub reset_jump: f64,
    /// Normalised innovation `NIS` above which a frame is rejected \[-\] (chi-square, 5
    /// degrees of freedom: 20.5 is the 0.1 % tail; the default leaves room for noise 2x the
    /// configured one).
    pub gate: f64,
    /// Consecutive rejected frames after which the filter resets.
    pub max_rejections: u32,
    /// Predict the estimate from the frame's sample time to the time asked for.
    pub latency_compensation: bool,
    /// Longest integration substep `h_max` \[s\], in `(0, 0.01]`.
    pub max_substep: f64,
    /// Radius of the pusher's round tip (the measured reference point is its centre) \[m\].
    pub tip_radius: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma_slider_pos: 5e-4,
            sigma_slider_angle: 0.01,
            sigma_pusher_pos: 2e-4,
            rate: 250.0,
            time_constant: 1.0,
            position_noise: 1e-2,
            contact_noise: 1e-4,
            angle_noise: 2e-3,
            initial_disturbance_std: [2e-3, 2e-3, 2e-2, 2e-3],
            max_velocity: 0.02,
            max_rate: 0.2,
            reset_jump: 0.01,
            gate: 100.0,
            max_rejections: 5,
            latency_compensation: true,
            max_substep: 4e-3,
            tip_radius: 0.0,
        }
    }
}

impl EstimatorSettings {
    /// The default for `pusher`: `time_constant` 1 s (point) or 0.3 s (line), as the
    /// observer's; the point pusher lets the slider's position follow its frames
    /// (`position_noise` 1e-2) and keeps the contact point on the model (`contact_noise`
    /// 1e-4), the line pusher the other way round (1e-4, 3e-3). Chosen by measurement on both
    /// plants and the three sensing cases of model §13 (docs/realtime.md, "Observer or
    /// estimator"): with the former `1e-4` everywhere the estimator lost the noisy point
    /// pusher (0.72 mm against the observer's 0.42, built-in) and the noiseless MuJoCo line
    /// pusher (0.63 against 0.46); a large `position_noise` on the line pusher, or a large
    /// `contact_noise` on the point pusher, cost more on MuJoCo than it gave on the built-in
    /// plant.
    pub fn default_for(pusher: PusherKind) -> Self {
        match pusher {
            PusherKind::Point => Self::default(),
            PusherKind::Line => {
                Self { time_constant: 0.3, position_noise: 1e-4, contact_noise: 3e-3, ..Self::default() }
            }
        }
    }

    /// These settings with the measurement model of `camera`: its noise, with a floor (1e-4
    /// m, 2e-3 rad) so an ideal camera still gives a well-posed filter, and its frame rate
    /// (`control_rate` for a camera that gives a frame every control period).
    pub fn told_camera(self, camera: &crate::sensing::SensingSettings, control_rate: f64) -> Self {
        Self {
            sigma_slider_pos: camera.slider_position_std.max(1e-4),
            sigma_slider_angle: camera.slider_angle().max(2e-3),
            sigma_pusher_pos: camera.pusher_position_std.max(1e-4),
            rate: if camera.camera_rate > 0.0 { camera.camera_rate } else { control_rate },
            ..self
        }
    }

    /// Switched off, other fields at their defaults.
    pub fn off() -> Self {
        Self { enabled: false, ..Self::default() }
    }

    /// Parses a JSON document (missing keys take their defaults, unknown keys are errors)
    /// and validates it.
    pub fn from_json(text: &str) -> Result<Self, SettingsError> {
        let s: Self = serde_json::from_str(text).map_err(|e| SettingsError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SettingsError::Invalid { name, value: v, reason: "must be finite and > 0" })
            }
        };
        let nonneg = |name: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(SettingsError::Invalid { name, value: v, reason: "must be finite and >= 0" })
            }
        };
        pos("estimator.sigma_slider_pos", self.sigma_slider_pos)?;
        pos("estimator.sigma_slider_angle", self.sigma_slider_angle)?;
        pos("estimator.sigma_pusher_pos", self.sigma_pusher_pos)?;
        pos("estimator.rate", self.rate)?;
        pos("estimator.max_velocity", self.max_velocity)?;
        pos("estimator.max_rate", self.max_rate)?;
        pos("estimator.reset_jump", self.reset_jump)?;
        pos("estimator.gate", self.gate)?;
        nonneg("estimator.position_noise", self.position_noise)?;
        nonneg("estimator.contact_noise", self.contact_noise)?;
        nonneg("estimator.angle_noise", self.angle_noise)?;
        nonneg("estimator.tip_radius", self.tip_radius)?;
        for v in self.initial_disturbance_std {
            nonneg("estimator.initial_disturbance_std", v)?;
        }
        if !(self.time_constant.is_finite() && (0.01..=100.0).contains(&self.time_constant)) {
            return Err(SettingsError::Invalid {
                name: "estimator.time_constant",
                value: self.time_constant,
                reason: "must be in [0.01, 100] s",
            });
        }
        if !(self.max_substep.is_finite() && self.max_substep > 0.0 && self.max_substep <= 0.01) {
            return Err(SettingsError::Invalid {
                name: "estimator.max_substep",
                value: self.max_substep,
                reason: "must be in (0, 0.01] s",
            });
        }
        if self.tip_radius > 0.1 {
            return Err(SettingsError::Invalid {
                name: "estimator.tip_radius",
                value: self.tip_radius,
                reason: "must be at most 0.1 m",
            });
        }
        Ok(())
    }

    /// Process noise density of `d` `[q_dx, q_dy, q_dω, q_dp]` (per √s): for a measured
    /// coordinate with a velocity offset that is a random walk, position measured with
    /// noise density `r = σ²/rate`, the steady-state Kalman filter is a second-order system
    /// with `ω = (q_d²/r)^{1/4}` and damping `1/√2`; `q_d² = r (1.75/τ)⁴` makes its step
    /// response reach 63 % at `τ`. `σ` is `σ_s` for `d_x, d_y`, `σ_θ` for `d_ω` and `σ_c`
    /// (module docs) for `d_p`. The pose's own process noise makes the true response a
    /// little slower.
    pub fn disturbance_noise(&self, sigma_c: f64) -> [f64; NX] {
        let w2 = (OMEGA_TAU / self.time_constant).powi(2);
        let q = |sigma: f64| sigma * w2 / self.rate.sqrt();
        [q(self.sigma_slider_pos), q(self.sigma_slider_pos), q(self.sigma_slider_angle), q(sigma_c)]
    }
}

pub use crate::sensing::CameraFrame;

/// Why the filter was re-initialised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResetReason {
    /// A slider position innovation above `reset_jump` (a push).
    Jump,
    /// More than `max_rejections` consecutive rejected frames.
    Outliers,
    /// The frame was taken out of contact.
    NoContact,
    /// [`Estimator::reset`] was called.
    Requested,
    /// The command in effect at the filter's time was overwritten in the ring.
    History,
}

/// What [`Estimator::update`] did with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    /// The first frame: the filter starts from it.
    Initialized,
    /// Predicted to the frame and updated.
    Updated,
    /// Predicted to the frame; the frame failed the gate and was not used.
    Rejected,
    /// Re-initialised from the frame.
    Reset(ResetReason),
    /// Same sample time as the filter's: ignored.
    Duplicate,
    /// Older than the filter's time: ignored.
    OutOfOrder,
    /// A non-finite time or pose: ignored.
    NonFinite,
    /// Estimator off: the frame's state is passed through.
    Passthrough,
}

impl FrameStatus {
    /// A short snake_case name (for logs and bindings).
    pub fn name(self) -> &'static str {
        match self {
            FrameStatus::Initialized => "initialized",
            FrameStatus::Updated => "updated",
            FrameStatus::Rejected => "rejected",
            FrameStatus::Reset(ResetReason::Jump) => "reset_jump",
            FrameStatus::Reset(ResetReason::Outliers) => "reset_outliers",
            FrameStatus::Reset(ResetReason::NoContact) => "reset_no_contact",
            FrameStatus::Reset(ResetReason::Requested) => "reset_requested",
            FrameStatus::Reset(ResetReason::History) => "reset_history",
            FrameStatus::Duplicate => "duplicate",
            FrameStatus::OutOfOrder => "out_of_order",
            FrameStatus::NonFinite => "non_finite",
            FrameStatus::Passthrough => "passthrough",
        }
    }
}

/// What [`Estimator::record_command`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandStatus {
    /// Stored.
    Recorded,
    /// Stored; the ring was full and its oldest entry was overwritten.
    Overwrote,
    /// Same time as the newest command: it replaces that one.
    Replaced,
    /// Older than the newest command: ignored.
    OutOfOrder,
    /// A non-finite time or velocity: ignored.
    NonFinite,
}

/// Counters of everything the estimator was given (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Counters {
    /// Frames given to [`Estimator::update`].
    pub frames: u64,
    /// Frames used in an update.
    pub updated: u64,
    /// Frames rejected by the gate.
    pub rejected: u64,
    /// Duplicate frames.
    pub duplicates: u64,
    /// Out-of-order frames.
    pub out_of_order: u64,
    /// Non-finite frames.
    pub non_finite: u64,
    /// Initialisations and resets, all reasons (the first frame included).
    pub resets: u64,
    /// Resets after a jump.
    pub resets_jump: u64,
    /// Resets after consecutive rejections.
    pub resets_outliers: u64,
    /// Resets on a frame out of contact.
    pub resets_no_contact: u64,
    /// Resets for an incomplete command history.
    pub resets_history: u64,
    /// Commands stored.
    pub commands: u64,
    /// Commands overwritten in the full ring.
    pub commands_overwritten: u64,
    /// Commands ignored (out of order or non-finite).
    pub commands_ignored: u64,
}

/// The estimate for the controller at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The time it is for \[s\].
    pub t: f64,
    /// `[x, y, θ, p]`.
    pub state: State,
    /// `d = [d_x, d_y, d_ω, d_p]` (zero when off).
    pub disturbance: [f64; NX],
    /// `t` minus the sample time of the newest frame used \[s\].
    pub age: f64,
    /// Whether every command since that frame was still in the ring.
    pub history_complete: bool,
}

/// Everything about the filter's last frame, for traces and logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Sample time of the newest frame used \[s\] (NaN before the first).
    pub t: f64,
    /// Whether the filter has a state.
    pub initialized: bool,
    /// Augmented state `z` at `t`.
    pub z: ZVec,
    /// Covariance `P` at `t`.
    pub covariance: ZMat,
    /// Innovation `ν` of the last frame predicted to (zero after a reset).
    pub innovation: YVec,
    /// Its normalised magnitude `NIS = νᵀ S⁻¹ ν`.
    pub nis: f64,
    /// What happened to the last frame given.
    pub status: Option<FrameStatus>,
    /// The counters.
    pub counters: Counters,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Command {
    t: f64,
    v: Vector3<f64>,
    contact: bool,
}

const IDLE: Command = Command { t: f64::NEG_INFINITY, v: Vector3::new(0.0, 0.0, 0.0), contact: true };

/// Fixed-capacity ring of commands in time order.
#[derive(Debug, Clone, Copy)]
struct Ring {
    buf: [Command; COMMAND_CAPACITY],
    start: usize,
    len: usize,
    /// An entry was ever overwritten.
    lost: bool,
}

impl Ring {
    fn new() -> Self {
        Self { buf: [IDLE; COMMAND_CAPACITY], start: 0, len: 0, lost: false }
    }
    fn get(&self, i: usize) -> &Command {
        &self.buf[(self.start + i) % COMMAND_CAPACITY]
    }
    fn last(&self) -> Option<&Command> {
        (self.len > 0).then(|| self.get(self.len - 1))
    }
    fn push(&mut self, c: Command) -> bool {
        if self.len == COMMAND_CAPACITY {
            self.buf[self.start] = c;
            self.start = (self.start + 1) % COMMAND_CAPACITY;
            self.lost = true;
            true
        } else {
            self.buf[(self.start + self.len) % COMMAND_CAPACITY] = c;
            self.len += 1;
            false
        }
    }
    /// Whether the command in effect at `tau` is known.
    fn complete_from(&self, tau: f64) -> bool {
        !self.lost || (self.len > 0 && self.get(0).t <= tau + TIME_EPS)
    }
    /// The command in effect at `tau` (the idle command before the first) and the time of
    /// the next one (`+∞` if none).
    fn at(&self, tau: f64) -> (Command, f64) {
        let mut cur = IDLE;
        for i in 0..self.len {
            let c = *self.get(i);
            if c.t <= tau + TIME_EPS {
                cur = c;
            } else {
                return (cur, c.t);
            }
        }
        (cur, f64::INFINITY)
    }
    /// Drops the entries before the one in effect at `tau`.
    fn prune(&mut self, tau: f64) {
        while self.len >= 2 && self.get(1).t <= tau + TIME_EPS {
            self.start = (self.start + 1) % COMMAND_CAPACITY;
            self.len -= 1;
        }
    }
}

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

    /// `h(z)` and `H = ∂h/∂z` (module docs, "Measurement").
    fn measure_model(&self, z: &ZVec) -> (YVec, SMatrix<f64, NY, NZ>) {
        let rt = self.settings.tip_radius;
        let fr = self.model.slider().frame(z[3]);
        let q = [fr.r[0] - rt * fr.n[0], fr.r[1] - rt * fr.n[1]];
        let dq = [fr.dr[0] - rt * fr.dn[0], fr.dr[1] - rt * fr.dn[1]];
        let (s, c) = z[2].sin_cos();
        let h = YVec::new(z[0], z[1], z[2], z[0] + c * q[0] - s * q[1], z[1] + s * q[0] + c * q[1]);
        let mut hm = SMatrix::<f64, NY, NZ>::zeros();
        hm[(0, 0)] = 1.0;
        hm[(1, 1)] = 1.0;
        hm[(2, 2)] = 1.0;
        hm[(3, 0)] = 1.0;
        hm[(4, 1)] = 1.0;
        hm[(3, 2)] = -s * q[0] - c * q[1];
        hm[(4, 2)] = c * q[0] - s * q[1];
        hm[(3, 3)] = c * dq[0] - s * dq[1];
        hm[(4, 3)] = s * dq[0] + c * dq[1];
        (h, hm)
    }

    /// `g(z, v)` in contact (module docs, "Model").
    fn g(&self, z: &ZVec, v: &Vector3<f64>) -> ZVec {
        let pm = self.model.p_max();
        let x = State::new(z[0], z[1], z[2], z[3].clamp(-pm, pm));
        let (t, pdot) = match resolve_velocity(&self.model, &x, v) {
            Ok(r) => (r.twist, r.pdot),
            Err(_) => (Vector3::zeros(), 0.0),
        };
        let (s, c) = z[2].sin_cos();
        let (bx, by) = (t[0] + z[4], t[1] + z[5]);
        let mut g = ZVec::zeros();
        g[0] = c * bx - s * by;
        g[1] = s * bx + c * by;
        g[2] = t[2] + z[6];
        g[3] = pdot + z[7];
        g
    }

    /// `G = ∂g/∂z` (module docs, "Discretisation").
    fn g_jacobian(&self, z: &ZVec, v: &Vector3<f64>) -> ZMat {
        let mut gm = ZMat::zeros();
        for j in [2, 3] {
            let (mut zp, mut zm) = (*z, *z);
            zp[j] += FD_STEP;
            zm[j] -= FD_STEP;
            let col = (self.g(&zp, v) - self.g(&zm, v)) / (2.0 * FD_STEP);
            gm.set_column(j, &col);
        }
        let (s, c) = z[2].sin_cos();
        gm[(0, 4)] = c;
        gm[(0, 5)] = -s;
        gm[(1, 4)] = s;
        gm[(1, 5)] = c;
        gm[(2, 6)] = 1.0;
        gm[(3, 7)] = 1.0;
        gm
    }

    /// Predicts `z` (and `P`, if given) from `t0` to `t1` with the recorded commands.
    fn predict(&self, z: &mut ZVec, mut p: Option<&mut ZMat>, t0: f64, t1: f64) {
        let hmax = self.settings.max_substep;
        let mut tau = t0;
        while tau < t1 - TIME_EPS {
            let (cmd, t_next) = self.ring.at(tau);
            let end = t_next.min(t1);
            let len = end - tau;
            let n = ((len / hmax - 1e-9).ceil()).max(1.0) as usize;
            let h = len / n as f64;
            for _ in 0..n {
                if !cmd.contact {
                    if let Some(p) = p.as_deref_mut() {
                        *p += ZMat::from_diagonal(&(self.q_free * h));
                    }
                    continue;
                }
                let g0 = self.g(z, &cmd.v);
                let zm = *z + g0 * (0.5 * h);
                let g1 = self.g(&zm, &cmd.v);
                if let Some(p) = p.as_deref_mut() {
                    let j0 = self.g_jacobian(z, &cmd.v);
                    let j1 = self.g_jacobian(&zm, &cmd.v);
                    let f = ZMat::identity() + j1 * (ZMat::identity() + j0 * (0.5 * h)) * h;
                    let pn = f * *p * f.transpose() + ZMat::from_diagonal(&(self.q_contact * h));
                    *p = 0.5 * (pn + pn.transpose());
                }
                *z += g1 * h;
            }
            tau = end;
        }
    }
}
