//! Python bindings (`tmpc._core`), compiled only with the `python` cargo feature.
//!
//! Thin wrappers: every entry point converts its arguments (any array-like of real numbers,
//! shape and finiteness checked here with an error naming the argument, see [`float_array`]),
//! calls the Rust core inside [`guarded`] (so a panic becomes `SolverError("internal error:
//! ...")` and never reaches Python), and returns new float64 NumPy arrays. Array attributes and
//! properties are read-only ([`read_only`]); those of the result objects `Solution`, `StepInfo`,
//! `ClosedLoop` are created once, when the result is built. Every class pickles through
//! `__reduce__`. Solves, steps and simulations release the GIL (`py.detach`), so controllers can
//! run in parallel threads; a simulation checks for signals (Ctrl-C) about every 20 ms.
//!
//! Errors: [`crate::Error::InvalidArgument`] and [`crate::Error::OutsideSet`] become `TmpcError`
//! (a `ValueError`), [`crate::Error::NoAdmissibleInput`] becomes `SolverError` (a
//! `RuntimeError`), [`crate::Error::Interrupted`] the exception of the signal handler
//! (`KeyboardInterrupt`). A failed simulation attaches the loop done so far to the exception
//! (`closed_loop`, `step`). A solver that does not converge is a status, not an exception.

// PyO3's generated code and the paper's names (`Q`, `R`, `A`) trip these lints.
#![allow(non_snake_case)]
#![allow(clippy::too_many_arguments)]

use crate::{
    constants as core_constants, maneuvers as core_maneuvers, ClosedLoop, Constants, Controller,
    ControllerSettings, Direction, Discretization, Error, HessianMode, Input, Maneuver, Ocp,
    OcpSpec, Robot, Solution, Split, StageCost, StageKind, State, StepPath, StepReport,
    TurnRateSet, Workspace,
};
use nalgebra::{SMatrix, Vector2};
use numpy::ndarray::Array2;
use numpy::prelude::*;
use numpy::{AllowTypeChange, PyArray, PyArray1, PyArray2, PyArrayLikeDyn, PyUntypedArray};
use pyo3::create_exception;
use pyo3::exceptions::{PyKeyError, PyOverflowError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{
    PyByteArray, PyBytes, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple, PyType,
};
use std::cell::RefCell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard, PoisonError, TryLockError};
use std::time::{Duration, Instant};

mod controller;
mod convert;
mod errors;
mod functions;
mod geometry;
#[cfg(feature = "navigation")]
mod navigation;
mod results;

use controller::*;
use convert::*;
use errors::*;
use functions::*;
use geometry::*;
#[cfg(feature = "navigation")]
use navigation::*;
use results::*;

/// The compiled core of tmpc; use the :mod:`tmpc` package.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("TmpcError", py.get_type::<TmpcError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add_class::<PyRobot>()?;
    m.add_class::<PyWorkspace>()?;
    m.add_class::<PyController>()?;
    m.add_class::<PySolution>()?;
    m.add_class::<PyStepInfo>()?;
    m.add_class::<PyClosedLoop>()?;
    #[cfg(feature = "navigation")]
    {
        m.add_class::<PyMap>()?;
        m.add_class::<PyNavigator>()?;
        m.add_class::<PyNavigatorStepInfo>()?;
        m.add_class::<PyNavigationLoop>()?;
    }
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(xi, m)?)?;
    m.add_function(wrap_pyfunction!(discretize, m)?)?;
    m.add_function(wrap_pyfunction!(aux_point, m)?)?;
    m.add_function(wrap_pyfunction!(stage_cost, m)?)?;
    m.add_function(wrap_pyfunction!(maneuvers, m)?)?;
    m.add_function(wrap_pyfunction!(constants, m)?)?;
    m.add_function(wrap_pyfunction!(setup, m)?)?;
    Ok(())
}
