//! Offset-free MPC: a constant-disturbance model and its observer.
//!
//! The dynamics of model §2 are only as good as its limit surface, `mu_p` and the plant's
//! velocity tracking. What it gets wrong persistently shows up as a bias between measured
//! and predicted motion. The disturbance model adds a constant velocity offset expressed in
//! the slider's body frame, `d = (d_x, d_y, d_ω, d_p)`:
//!
//! ```text
//! ẋ = f(x, u) + D(θ) d,     D(θ) = blockdiag(R(θ), 1, 1)
//! ```
//!
//! (body frame, because a wrong `c` or a lagging pusher makes the slider move slower or
//! crab sideways relative to itself, which is constant along a lobe, while the same error in
//! the world frame rotates with the slider). The MPC plans with it: each step of the
//! horizon gets `h D(θ*_i) d` on the right-hand side of its dynamics rows, so the structure
//! of the QP and the number of solves are unchanged.
//!
//! The observer is a first-order filter on the prediction error over a window of
//! `window` seconds (one period would let pose noise through: 1 mm over 4 ms reads as
//! 0.25 m/s). From an anchor measurement `x_a`, each control period `Δ` with applied input
//! `u` from measured `x⁻` adds `Δ (f(x⁻, u) + D(θ⁻) d)` to the predicted displacement `δ`;
//! once the window has passed, the measurement `x` gives the innovation `e = x - (x_a + δ)`
//! and `d ← d + D(θ_a)ᵀ e / τ` (so `d` approaches the true offset with time constant `τ`),
//! each component clamped to its bound, and `x` becomes the next anchor. A position
//! innovation above `jump` (a push, a glitch) is not a model error: the window is dropped,
//! and above `reset_jump` the estimate is reset to zero; so it is when two consecutive
//! measurements are further apart than `reset_jump` plus 0.2 m/s times their interval
//! (a push, even inside a dropped window). A window is also dropped when a
//! command in it was not the MPC's own (approach, limited, held), when a period is not in
//! `(0, 0.1]` s, or when a measurement is not finite.
//!
//! # Steady-state target
//!
//! With `d` only in the predicted motion, the MPC still penalises the deviation from the
//! nominal inputs that cancelling `d` needs, so it settles where that cost balances a
//! position error: the offset stays (for a known `d` on the model itself, ~0.1-1 mm). With
//! `target` (the textbook offset-free MPC), each step of the horizon is planned around the
//! steady state of the disturbed model instead: the heading offset `δθ` and force offsets
//! `δf` of least weighted norm `Q_θ δθ² + δfᵀ R δf` (model §5's weights) with
//!
//! ```text
//! J_θ δθ + B_f δf + D(θ*) d = 0      (rows ẋ, ẏ, ω of the step's Jacobians)
//! ```
//!
//! a 3 x 3 solve per step, so zero position error is an equilibrium of the disturbed model.
//! The nominal `(x*, u*)` of the QP moves by `(δθ, δf)`; the constraints are unchanged in
//! absolute terms (they are written on `u* + ū`), and what the target leaves of `h D d` (the
//! `d_p` row, a target that changes along the horizon) stays on the dynamics' right-hand
//! side. Only `b` and the nominal change: the QP's structure and the number of solves are
//! those of model §5. `|δθ|` is bounded by `target_max_angle` (the whole offset is scaled
//! back). At `d = 0` the target is zero, so labels made at `d = 0` are unchanged.
//!
//! # Integral action
//!
//! A disturbance the model can express is removed by the observer; the MPC's *own* closed-
//! loop fixed point is not a model error (the plant may follow the model exactly) and leaves
//! a steady offset of ~0.6 mm with model §5's weights (docs/offset-free.md). With
//! `integral_gain > 0` the MPC also integrates the position error in the nominal's body frame,
//! `z ← clamp(z + k Δ e_xy, ±integral_limit)` (only while `|e_xy| <= integral_window`, so a
//! push does not wind it up), and plans from the shifted state `x + (R(θ*) z, 0, 0)`: its
//! fixed point moves until the true error is zero. The shift enters the classifier's input
//! too, so a schedule is always predicted for the state the QP sees; labels (made at `z = 0`)
//! stay valid. `z` is reset with the estimate. The fixed point is mirrored with the path's
//! turn (on the 8-track's clockwise lobe the lateral offset changes sign), so with
//! `integral_mirror` the lateral component is integrated and applied mirrored on clockwise
//! stretches, the symmetry the classifier uses (model §7); the integral then carries over from
//! lobe to lobe instead of unwinding at every switch.

use crate::error::SettingsError;
use crate::model::{wrap_angle, Input, Model, State, NX};
use serde::{Deserialize, Serialize};

/// Settings of the disturbance observer (module docs). `OffsetFree::off()` is model §5's MPC.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OffsetFree {
    /// Estimate and plan with the disturbance.
    pub enabled: bool,
    /// Observer time constant `τ` [s].
    pub time_constant: f64,
    /// Bound on `|d_x|, |d_y|, |d_p|` [m/s].
    pub max_velocity: f64,
    /// Bound on `|d_ω|` [rad/s].
    pub max_rate: f64,
    /// Position innovation above which an update is skipped [m].
    pub jump: f64,
    /// Position innovation above which the estimate is reset [m].
    pub reset_jump: f64,
    /// Length of the prediction window [s].
    pub window: f64,
    /// Integral action gain `k` on the position error [1/s]; 0 = off (module docs). The
    /// default 0.5 was measured on both plants (docs/offset-free.md).
    pub integral_gain: f64,
    /// Bound on each component of the integral state `z` [m].
    pub integral_limit: f64,
    /// The error is integrated only while `|e_xy|` is at most this [m].
    pub integral_window: f64,
    /// Mirror the lateral integral on clockwise stretches of the track (module docs).
    pub integral_mirror: bool,
    /// Plan around the steady-state target of the disturbed model (module docs, "Steady-
    /// state target"); off, `d` only enters the predicted motion.
    pub target: bool,
    /// Bound on the target's heading offset `|δθ_s|` [rad].
    pub target_max_angle: f64,
}

impl Default for OffsetFree {
    fn default() -> Self {
        Self {
            enabled: true,
            time_constant: 1.0,
            max_velocity: 0.02,
            max_rate: 0.2,
            jump: 0.004,
            reset_jump: 0.01,
            window: 0.2,
            integral_gain: 0.5,
            integral_limit: 0.003,
            integral_window: 0.004,
            integral_mirror: true,
            target: true,
            target_max_angle: 0.15,
        }
    }
}

impl OffsetFree {
    /// The project's default for `pusher`: [`OffsetFree::default`], with a faster observer
    /// (`time_constant` 0.3 s) for the line pusher. Measured on both plants, 7 laps: the line
    /// pusher's MuJoCo error falls from 0.77 to 0.43 mm with the built-in one unchanged
    /// (0.28 mm), while the point pusher's MuJoCo error rises from 0.84 to 1.42 mm
    /// (docs/offset-free.md, the time-constant table).
    pub fn default_for(pusher: crate::model::PusherKind) -> Self {
        match pusher {
            crate::model::PusherKind::Point => Self::default(),
            crate::model::PusherKind::Line => Self { time_constant: 0.3, ..Self::default() },
        }
    }

    /// Switched off (the paper's MPC), other fields at their defaults.
    pub fn off() -> Self {
        Self { enabled: false, ..Self::default() }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        for (name, v) in [
            ("mpc.offset_free.time_constant", self.time_constant),
            ("mpc.offset_free.max_velocity", self.max_velocity),
            ("mpc.offset_free.max_rate", self.max_rate),
            ("mpc.offset_free.jump", self.jump),
            ("mpc.offset_free.reset_jump", self.reset_jump),
            ("mpc.offset_free.window", self.window),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SettingsError::Invalid { name, value: v, reason: "must be finite and > 0" });
            }
        }
        if self.time_constant < 0.01 {
            return Err(SettingsError::Invalid {
                name: "mpc.offset_free.time_constant",
                value: self.time_constant,
                reason: "must be >= 0.01 s (faster makes the estimate follow noise)",
            });
        }
        if self.window > self.time_constant || self.window > 2.0 {
            return Err(SettingsError::Invalid {
                name: "mpc.offset_free.window",
                value: self.window,
                reason: "must be at most time_constant and 2 s",
            });
        }
        if self.reset_jump < self.jump {
            return Err(SettingsError::Other { name: "mpc.offset_free.reset_jump", reason: "must be >= jump" });
        }
        if !(self.integral_gain.is_finite() && (0.0..=10.0).contains(&self.integral_gain)) {
            return Err(SettingsError::Invalid {
                name: "mpc.offset_free.integral_gain",
                value: self.integral_gain,
                reason: "must be in [0, 10] 1/s",
            });
        }
        if !(self.target_max_angle.is_finite() && self.target_max_angle > 0.0 && self.target_max_angle <= 0.5) {
            return Err(SettingsError::Invalid {
                name: "mpc.offset_free.target_max_angle",
                value: self.target_max_angle,
                reason: "must be in (0, 0.5] rad",
            });
        }
        for (name, v) in [
            ("mpc.offset_free.integral_limit", self.integral_limit),
            ("mpc.offset_free.integral_window", self.integral_window),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 0.05) {
                return Err(SettingsError::Invalid { name, value: v, reason: "must be in (0, 0.05] m" });
            }
        }
        Ok(())
    }
}

/// A partial [`OffsetFree`], as a settings document gives it: the keys of [`OffsetFree`],
/// each optional (unknown keys are errors); [`OffsetFreeOverrides::apply`] fills the others
/// from a base, the pusher's default where the MPC settings resolve it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OffsetFreeOverrides {
    /// [`OffsetFree::enabled`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// [`OffsetFree::time_constant`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_constant: Option<f64>,
    /// [`OffsetFree::max_velocity`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_velocity: Option<f64>,
    /// [`OffsetFree::max_rate`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_rate: Option<f64>,
    /// [`OffsetFree::jump`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jump: Option<f64>,
    /// [`OffsetFree::reset_jump`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reset_jump: Option<f64>,
    /// [`OffsetFree::window`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub window: Option<f64>,
    /// [`OffsetFree::integral_gain`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub integral_gain: Option<f64>,
    /// [`OffsetFree::integral_limit`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub integral_limit: Option<f64>,
    /// [`OffsetFree::integral_window`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub integral_window: Option<f64>,
    /// [`OffsetFree::integral_mirror`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub integral_mirror: Option<bool>,
    /// [`OffsetFree::target`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<bool>,
    /// [`OffsetFree::target_max_angle`], when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_max_angle: Option<f64>,
}

impl OffsetFreeOverrides {
    /// `base` with the fields set here replaced.
    pub fn apply(&self, base: OffsetFree) -> OffsetFree {
        OffsetFree {
            enabled: self.enabled.unwrap_or(base.enabled),
            time_constant: self.time_constant.unwrap_or(base.time_constant),
            max_velocity: self.max_velocity.unwrap_or(base.max_velocity),
            max_rate: self.max_rate.unwrap_or(base.max_rate),
            jump: self.jump.unwrap_or(base.jump),
            reset_jump: self.reset_jump.unwrap_or(base.reset_jump),
            window: self.window.unwrap_or(base.window),
            integral_gain: self.integral_gain.unwrap_or(base.integral_gain),
            integral_limit: self.integral_limit.unwrap_or(base.integral_limit),
            integral_window: self.integral_window.unwrap_or(base.integral_window),
            integral_mirror: self.integral_mirror.unwrap_or(base.integral_mirror),
            target: self.target.unwrap_or(base.target),
            target_max_angle: self.target_max_angle.unwrap_or(base.target_max_angle),
        }
    }
}

/// What the observer did on its last call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObserverEvent {
    /// Off, or nothing to compare with.
    Idle,
    /// Updated from the innovation.
    Updated,
    /// Skipped (a jump, a foreign command, an odd period).
    Skipped,
    /// Reset to zero after a large jump.
    Reset,
}

/// The disturbance estimate and the last step it predicts from (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observer {
    settings: OffsetFree,
    d: [f64; NX],
    prev: Option<(f64, State, Input)>,
    /// Anchor measurement of the window and the displacement predicted since.
    anchor: Option<(f64, State)>,
    delta: [f64; NX],
    /// The last measurement, for the jump test (kept across dropped windows).
    last: Option<(f64, State)>,
    event: ObserverEvent,
}

/// `D(θ) v`: body velocity offsets to world rates.
pub fn to_world(theta: f64, d: &[f64; NX]) -> [f64; NX] {
    let (s, c) = theta.sin_cos();
    [c * d[0] - s * d[1], s * d[0] + c * d[1], d[2], d[3]]
}

impl Observer {
    /// A zero estimate.
    pub fn new(settings: OffsetFree) -> Self {
        Self {
            settings,
            d: [0.0; NX],
            prev: None,
            anchor: None,
            delta: [0.0; NX],
            last: None,
            event: ObserverEvent::Idle,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &OffsetFree {
        &self.settings
    }

    /// Replaces the settings (the estimate is kept, or zeroed when switched off).
    pub fn set_settings(&mut self, s: OffsetFree) {
        self.settings = s;
        if !s.enabled {
            self.reset();
        }
    }

    /// The estimate `d` (zero when off).
    pub fn estimate(&self) -> [f64; NX] {
        self.d
    }

    /// What the last [`Observer::observe`] did.
    pub fn event(&self) -> ObserverEvent {
        self.event
    }

    /// Zeroes the estimate and forgets the previous step.
    pub fn reset(&mut self) {
        self.d = [0.0; NX];
        self.forget();
        self.last = None;
    }

    /// Forgets the previous step: the next observation is skipped (the command in between
    /// was not the one remembered).
    pub fn forget(&mut self) {
        self.prev = None;
        self.anchor = None;
    }

    /// Records the step just taken: time, measured state and applied input.
    pub fn remember(&mut self, t: f64, x: &State, u: &Input) {
        if self.settings.enabled {
            self.prev = Some((t, *x, *u));
        }
    }

    /// Updates the estimate from the measurement `x` at `t` (module docs).
    pub fn observe(&mut self, model: &Model, t: f64, x: &State) -> ObserverEvent {
        self.event = self.update(model, t, x);
        self.event
    }

    fn update(&mut self, model: &Model, t: f64, x: &State) -> ObserverEvent {
        let s = self.settings;
        if !s.enabled {
            self.d = [0.0; NX];
            return ObserverEvent::Idle;
        }
        if x.iter().any(|v| !v.is_finite()) {
            self.forget();
            return ObserverEvent::Skipped;
        }
        // A jump between two measurements (a push) resets the estimate, whatever the
        // window: the slider cannot move that far in one period (0.2 m/s allowed).
        let last = self.last.replace((t, *x));
        if let Some((tl, xl)) = last {
            let dt = (t - tl).abs();
            if (x[0] - xl[0]).hypot(x[1] - xl[1]) > s.reset_jump + 0.2 * dt {
                self.d = [0.0; NX];
                self.forget();
                return ObserverEvent::Reset;
            }
        }
        // Extend the window's prediction by the period just past.
        match self.prev.take() {
            Some((tp, xp, up)) if self.anchor.is_some() => {
                let dt = t - tp;
                if !(dt > 0.0 && dt <= 0.1) {
                    self.anchor = Some((t, *x));
                    self.delta = [0.0; NX];
                    return ObserverEvent::Skipped;
                }
                let f = model.f(&xp, &up);
                let dw = to_world(xp[2], &self.d);
                for j in 0..NX {
                    self.delta[j] += dt * (f[j] + dw[j]);
                }
            }
            _ => {
                self.anchor = Some((t, *x));
                self.delta = [0.0; NX];
                return ObserverEvent::Idle;
            }
        }
        let Some((ta, xa)) = self.anchor else {
            return ObserverEvent::Idle;
        };
        if t - ta < s.window - 1e-9 {
            return ObserverEvent::Idle;
        }
        let mut e = [0.0; NX];
        for j in 0..NX {
            e[j] = x[j] - (xa[j] + self.delta[j]);
        }
        e[2] = wrap_angle(e[2]);
        self.anchor = Some((t, *x));
        self.delta = [0.0; NX];
        let exy = e[0].hypot(e[1]);
        if exy > s.reset_jump {
            self.d = [0.0; NX];
            return ObserverEvent::Reset;
        }
        if exy > s.jump || e[2].abs() > 0.1 || e[3].abs() > s.jump {
            return ObserverEvent::Skipped;
        }
        let (sn, cs) = xa[2].sin_cos();
        let eb = [cs * e[0] + sn * e[1], -sn * e[0] + cs * e[1], e[2], e[3]];
        let bounds = [s.max_velocity, s.max_velocity, s.max_rate, s.max_velocity];
        for j in 0..NX {
            self.d[j] = (self.d[j] + eb[j] / s.time_constant).clamp(-bounds[j], bounds[j]);
        }
        ObserverEvent::Updated
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PusherKind;

    #[test]
    fn converges_to_a_constant_body_offset_and_stays_bounded() {
        let model = Model::paper(PusherKind::Point);
        let mut obs = Observer::new(OffsetFree::default());
        let truth = [-0.002, 0.001, 0.01, 0.0];
        let u = [0.8, 0.05, 0.0, 0.0, 0.0];
        let mut x = State::new(0.0, 0.0, 0.3, 0.005);
        let dt = 0.004;
        for k in 0..3000 {
            let t = k as f64 * dt;
            obs.observe(&model, t, &x);
            obs.remember(t, &x, &u);
            let f = model.f(&x, &u);
            let dw = to_world(x[2], &truth);
            for j in 0..NX {
                x[j] += dt * (f[j] + dw[j]);
            }
        }
        let d = obs.estimate();
        for j in 0..NX {
            assert!((d[j] - truth[j]).abs() < 1e-4, "d = {d:?}");
        }
        // A push resets or skips, never blows up.
        x[1] += 0.05;
        obs.observe(&model, 12.0, &x);
        obs.remember(12.0, &x, &u);
        let mut ev = ObserverEvent::Idle;
        for k in 1..=60 {
            let t = 12.0 + k as f64 * dt;
            ev = obs.observe(&model, t, &x);
            obs.remember(t, &x, &u);
            if ev != ObserverEvent::Idle {
                break;
            }
        }
        assert_eq!(ev, ObserverEvent::Reset);
        assert_eq!(obs.estimate(), [0.0; NX]);
    }

    #[test]
    fn bounded_under_noise() {
        let model = Model::paper(PusherKind::Line);
        let mut obs = Observer::new(OffsetFree::default());
        let u = [0.1, 0.1, 0.0, 0.0, 0.0];
        let mut rng = 12345u64;
        let mut noise = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng as f64 / u64::MAX as f64 - 0.5) * 0.004
        };
        let x = State::new(0.0, 0.0, 0.0, 0.0);
        for k in 0..20_000 {
            let t = k as f64 * 0.004;
            let xm = State::new(x[0] + noise(), x[1] + noise(), x[2] + noise(), x[3]);
            obs.observe(&model, t, &xm);
            obs.remember(t, &xm, &u);
            let d = obs.estimate();
            assert!(d[0].abs() <= 0.02 && d[1].abs() <= 0.02 && d[2].abs() <= 0.2 && d[3].abs() <= 0.02);
        }
    }

    #[test]
    fn settings_are_checked() {
        assert!(OffsetFree::default().validate().is_ok());
        assert!(OffsetFree { time_constant: 0.0, ..Default::default() }.validate().is_err());
        assert!(OffsetFree { jump: 0.02, reset_jump: 0.01, ..Default::default() }.validate().is_err());
    }
}
