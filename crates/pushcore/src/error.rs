//! Error types. Each module has a small enum; [`Error`] composes them.
//!
//! Errors that can arise in the control path ([`InputError`]) are `Copy` and carry only
//! `&'static str`, so reporting them never allocates.

use std::fmt;
use thiserror::Error;

/// A setting that is out of range, unknown or not changeable.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SettingsError {
    /// A numeric setting outside its valid range.
    #[error("invalid setting {name} = {value}: {reason}")]
    Invalid {
        /// Dotted name of the setting.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// What the valid range is.
        reason: &'static str,
    },
    /// A setting that cannot change after construction (horizon, pusher kind).
    #[error("setting {0} is fixed at construction and cannot be updated")]
    Fixed(&'static str),
    /// A malformed settings document (unknown key, wrong type), with the parser's message.
    #[error("invalid settings: {0}")]
    Parse(String),
    /// Anything else, with an explanation.
    #[error("invalid setting {name}: {reason}")]
    Other {
        /// Dotted name of the setting.
        name: &'static str,
        /// Why it is rejected.
        reason: &'static str,
    },
}

/// Bad numeric input to a model, controller or plant call.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum InputError {
    /// A value is NaN or infinite.
    #[error("{0} contains NaN or infinite values")]
    NonFinite(&'static str),
    /// An array has the wrong length.
    #[error("{what} must have length {expected}, got {got}")]
    Length {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// The state puts the pusher off the pushed face.
    #[error("pusher position p = {p} is off the face (|p| must be <= {limit})")]
    OffFace {
        /// The pusher coordinate.
        p: f64,
        /// The allowed bound.
        limit: f64,
    },
    /// Any other invalid argument.
    #[error("invalid argument: {0}")]
    Invalid(&'static str),
}

/// Why the goal planner (`crate::goal`) gives no reference.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum PlanError {
    /// A pose or finger position that is not finite.
    #[error(transparent)]
    Input(#[from] InputError),
    /// Every push from this pose takes the slider out of the workspace.
    #[error("goal: no push keeps the slider in the workspace from this pose")]
    NoPush,
}

/// Checks that a slice has the expected length and only finite values.
pub fn check_vec(what: &'static str, v: &[f64], expected: usize) -> Result<(), InputError> {
    if v.len() != expected {
        return Err(InputError::Length { what, expected, got: v.len() });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(InputError::NonFinite(what));
    }
    Ok(())
}

/// Checks that a scalar is finite.
pub fn check_finite(what: &'static str, v: f64) -> Result<(), InputError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(InputError::NonFinite(what))
    }
}

// ---- Weights files (read by `crate::mlp`) ----

/// Value of the `format_version` metadata key this code writes (and reads).
pub const FORMAT_VERSION: &str = "2";
/// The older version this code also reads: no label settings.
pub const LEGACY_FORMAT_VERSION: &str = "1";

/// Why a weights file was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WeightsError {
    /// The file ends before the length its header declares.
    #[error("weights file truncated: {found} bytes, header declares at least {expected}")]
    Truncated {
        /// Bytes the header declares (header length prefix + header, or + data).
        expected: u64,
        /// Bytes present.
        found: usize,
    },
    /// The file is not a valid safetensors file (bad header, JSON, offsets, trailing bytes).
    #[error("weights file corrupt: {0}")]
    Corrupt(String),
    /// `format_version` names a version this code does not read.
    #[error(
        "unsupported weights format version {found:?} (this build reads {LEGACY_FORMAT_VERSION:?} and {FORMAT_VERSION:?})"
    )]
    UnsupportedVersion {
        /// The file's version.
        found: String,
    },
    /// A required metadata key is absent.
    #[error("weights metadata key {0:?} missing")]
    MissingMetadata(&'static str),
    /// A metadata key that the format does not define.
    #[error("unknown weights metadata key {0:?}")]
    UnknownMetadata(String),
    /// A metadata value differs from what the caller or the format requires.
    #[error("weights metadata {key:?} is {found:?}, expected {expected:?}")]
    MetadataMismatch {
        /// The key.
        key: &'static str,
        /// Required value.
        expected: String,
        /// Value in the file.
        found: String,
    },
    /// A metadata value that is not one of the allowed values.
    #[error("weights metadata {key:?} has invalid value {found:?}: {reason}")]
    InvalidMetadata {
        /// The key.
        key: &'static str,
        /// Value in the file.
        found: String,
        /// What is allowed.
        reason: &'static str,
    },
    /// A label-settings key whose JSON does not parse as, or validate for, its type.
    #[error("weights metadata {key:?} does not hold valid settings: {reason}")]
    InvalidLabelSettings {
        /// The key.
        key: &'static str,
        /// The parser's or validator's message.
        reason: String,
    },
    /// A required tensor is absent.
    #[error("weights tensor {0:?} missing")]
    MissingTensor(String),
    /// A tensor the format does not define.
    #[error("unknown weights tensor {0:?}")]
    UnknownTensor(String),
    /// A tensor with the wrong shape.
    #[error("weights tensor {name:?} has shape {found:?}, expected {expected:?}")]
    WrongShape {
        /// Tensor name.
        name: String,
        /// Required shape.
        expected: Vec<usize>,
        /// Shape in the file.
        found: Vec<usize>,
    },
    /// A tensor that is not F32.
    #[error("weights tensor {name:?} has dtype {found}, expected F32")]
    WrongDtype {
        /// Tensor name.
        name: String,
        /// Dtype in the file.
        found: String,
    },
    /// A tensor holding NaN or infinite values.
    #[error("weights tensor {0:?} contains NaN or infinite values")]
    NonFinite(String),
    /// A `norm.std` entry that is not strictly positive.
    #[error("weights input normalisation: norm.std[{index}] = {value} must be > 0")]
    BadNormalisation {
        /// Feature index.
        index: usize,
        /// The offending value.
        value: f64,
    },
}

// ---- Model provenance (checked by `crate::provenance`) ----

/// One field whose recorded value differs from the controller's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Difference {
    /// Dotted path, e.g. `mpc.q[3]`, `slider.a`, `pusher.mu_p`.
    pub field: String,
    /// The recorded value as JSON (`(absent)` if the record lacks the field).
    pub labelled: String,
    /// The controller's value as JSON (`(absent)` if it lacks the field).
    pub controller: String,
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: model labelled with {}, controller has {}", self.field, self.labelled, self.controller)
    }
}

/// Why a model may not serve a controller.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum MismatchError {
    /// The file records no label settings.
    #[error(
        "the model records no label settings (weights format_version 1, written before they were recorded); if you \
         know which settings labelled it, record them with `python -m trainer.export --retag FILE --settings paper` \
         (or default, or the dataset's manifest.json)"
    )]
    Unrecorded,
    /// Label-relevant differences, in field order.
    #[error("the model was labelled with other settings than the controller's: {}", join(.0))]
    Differs(Vec<Difference>),
}

fn join(d: &[Difference]) -> String {
    d.iter().map(Difference::to_string).collect::<Vec<_>>().join("; ")
}

/// Any error of the crate.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// See [`SettingsError`].
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// See [`InputError`].
    #[error(transparent)]
    Input(#[from] InputError),
    /// The QP solver could not be set up.
    #[error("solver setup failed: {0}")]
    Solver(String),
    /// A weights file is invalid; see [`WeightsError`].
    #[error(transparent)]
    Weights(#[from] WeightsError),
    /// A learned model does not fit the controller; see [`crate::provenance`].
    #[error(transparent)]
    ModelMismatch(#[from] MismatchError),
    /// A file could not be read or written.
    #[error("i/o error: {0}")]
    Io(String),
}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::Io(e.to_string())
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
