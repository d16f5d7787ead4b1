//! What the estimator reports: the status of each frame and command, its counters, the
//! estimate and a snapshot of the filter.

use super::*;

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
