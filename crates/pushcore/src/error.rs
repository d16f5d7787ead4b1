//! Error types. Each module has a small enum; [`Error`] composes them.
//!
//! Errors that can arise in the control path ([`InputError`]) are `Copy` and carry only
//! `&'static str`, so reporting them never allocates.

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
    /// A weights file is invalid; see [`crate::mlp::WeightsError`].
    #[error(transparent)]
    Weights(#[from] crate::mlp::WeightsError),
    /// A learned model does not fit the controller; see [`crate::provenance`].
    #[error(transparent)]
    ModelMismatch(#[from] crate::provenance::MismatchError),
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
