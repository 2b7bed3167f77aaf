//! Errors for bad input. Only construction and argument checking produce them; a solver that
//! does not converge reports a status instead (see [`crate::SqpStatus`]).

use thiserror::Error;

/// Why an argument was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// An argument has a value outside its admissible range (NaN and inf included).
    #[error("invalid argument `{name}`: {reason}")]
    InvalidArgument {
        /// Name of the offending argument, as in the public API.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A state or target is outside the set the method is defined on (X, X∩E, ...).
    #[error("`{name}` is outside {set}: {reason}")]
    OutsideSet {
        /// Name of the offending argument.
        name: &'static str,
        /// The set it should belong to.
        set: &'static str,
        /// Details (which constraint, by how much).
        reason: String,
    },
    /// No admissible input exists (e.g. the state is outside the domain of attraction).
    #[error("no admissible input: {0}")]
    NoAdmissibleInput(String),
    /// A long call was interrupted by its caller (see [`crate::simulate_with`]).
    #[error("interrupted")]
    Interrupted,
}

/// Result alias used throughout tmpc.
pub type Result<T> = std::result::Result<T, Error>;

/// Reject NaN and inf.
pub(crate) fn check_finite(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidArgument {
            name,
            reason: format!("must be finite, got {value}"),
        })
    }
}

/// Reject values that are not finite and strictly positive.
pub(crate) fn check_positive(name: &'static str, value: f64) -> Result<()> {
    check_finite(name, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidArgument {
            name,
            reason: format!("must be > 0, got {value}"),
        })
    }
}

/// Reject slices that contain NaN or inf.
pub(crate) fn check_all_finite(name: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::InvalidArgument {
            name,
            reason: format!("entry {i} is not finite ({})", values[i]),
        }),
    }
}
