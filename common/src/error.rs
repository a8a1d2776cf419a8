//! The error type of the science core: bad specifications, never I/O.

use thiserror::Error;

/// A specification the science core cannot compute with.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SpecError {
    /// A numeric value lies outside its allowed interval (or is not finite).
    #[error("{name} = {value} is out of range: expected a finite number in [{lo}, {hi}]")]
    OutOfRange {
        /// The parameter's name.
        name: String,
        /// The offending value.
        value: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A parameter is unusable for another reason.
    #[error("{name} is invalid: {reason}")]
    Invalid {
        /// The parameter's name.
        name: String,
        /// Why it is unusable.
        reason: String,
    },
    /// A name (method, preset, phase) is not known.
    #[error("unknown {what} '{name}' (expected one of: {expected})")]
    UnknownName {
        /// What kind of name it is.
        what: String,
        /// The unknown name.
        name: String,
        /// The accepted names.
        expected: String,
    },
}
