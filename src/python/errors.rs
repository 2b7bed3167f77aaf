//! The Python exceptions and the mapping of core errors and panics onto them.

use super::*;

create_exception!(
    tmpc._core,
    TmpcError,
    PyValueError,
    "Bad input: an argument has the wrong shape or type, is not finite, is out of range, or a \
     state/target lies outside the set the method is defined on. The message names the argument."
);
create_exception!(
    tmpc._core,
    SolverError,
    PyRuntimeError,
    "The solver could not produce an admissible input (or an internal error occurred)."
);

// ---------------------------------------------------------------------------------------------
// errors and panics

/// Map a core error to the Python exception of its kind.
pub(super) fn to_py_err(e: Error) -> PyErr {
    match e {
        Error::InvalidArgument { .. } | Error::OutsideSet { .. } => {
            TmpcError::new_err(e.to_string())
        }
        Error::NoAdmissibleInput(_) => SolverError::new_err(e.to_string()),
        Error::Interrupted => pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted"),
    }
}

/// Rename the argument of an error (the core's name -> the Python API's name).
pub(super) fn rename(e: Error, renames: &[(&'static str, &'static str)]) -> Error {
    let map = |n: &'static str| {
        renames
            .iter()
            .find(|(from, _)| *from == n)
            .map_or(n, |(_, to)| *to)
    };
    match e {
        Error::InvalidArgument { name, reason } => Error::InvalidArgument {
            name: map(name),
            reason,
        },
        Error::OutsideSet { name, set, reason } => Error::OutsideSet {
            name: map(name),
            set,
            reason,
        },
        other => other,
    }
}

/// A `TmpcError` with the core's message format.
pub(super) fn invalid(name: &str, reason: impl std::fmt::Display) -> PyErr {
    TmpcError::new_err(format!("invalid argument `{name}`: {reason}"))
}

pub(super) fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

/// Run a call into the core, catching a panic (`Err` holds its message).
pub(super) fn catch<T>(f: impl FnOnce() -> crate::Result<T>) -> Result<crate::Result<T>, String> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| panic_message(p.as_ref()))
}

/// Map the outcome of [`catch`]: core errors by kind, a panic to `SolverError("internal error")`.
/// Needs no GIL (a `PyErr` is built lazily), so it can run inside `py.detach`.
pub(super) fn finish<T>(r: Result<crate::Result<T>, String>) -> PyResult<T> {
    match r {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py_err(e)),
        Err(msg) => Err(internal_error(&msg)),
    }
}

/// The `SolverError` of a caught panic.
pub(super) fn internal_error(msg: &str) -> PyErr {
    SolverError::new_err(format!("internal error: {msg} (please report this bug)"))
}

/// Run a call into the core so that neither a core error nor a panic escapes unmapped.
pub(super) fn guarded<T>(f: impl FnOnce() -> crate::Result<T>) -> PyResult<T> {
    finish(catch(f))
}
