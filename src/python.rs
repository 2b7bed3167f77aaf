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
fn to_py_err(e: Error) -> PyErr {
    match e {
        Error::InvalidArgument { .. } | Error::OutsideSet { .. } => {
            TmpcError::new_err(e.to_string())
        }
        Error::NoAdmissibleInput(_) => SolverError::new_err(e.to_string()),
        Error::Interrupted => pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted"),
    }
}

/// Rename the argument of an error (the core's name -> the Python API's name).
fn rename(e: Error, renames: &[(&'static str, &'static str)]) -> Error {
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
fn invalid(name: &str, reason: impl std::fmt::Display) -> PyErr {
    TmpcError::new_err(format!("invalid argument `{name}`: {reason}"))
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

/// Run a call into the core, catching a panic (`Err` holds its message).
fn catch<T>(f: impl FnOnce() -> crate::Result<T>) -> Result<crate::Result<T>, String> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| panic_message(p.as_ref()))
}

/// Map the outcome of [`catch`]: core errors by kind, a panic to `SolverError("internal error")`.
/// Needs no GIL (a `PyErr` is built lazily), so it can run inside `py.detach`.
fn finish<T>(r: Result<crate::Result<T>, String>) -> PyResult<T> {
    match r {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py_err(e)),
        Err(msg) => Err(internal_error(&msg)),
    }
}

/// The `SolverError` of a caught panic.
fn internal_error(msg: &str) -> PyErr {
    SolverError::new_err(format!("internal error: {msg} (please report this bug)"))
}

/// Run a call into the core so that neither a core error nor a panic escapes unmapped.
fn guarded<T>(f: impl FnOnce() -> crate::Result<T>) -> PyResult<T> {
    finish(catch(f))
}

// ---------------------------------------------------------------------------------------------
// argument conversion

fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Whether `e`, raised while converting an argument, means "not a real number" (`TypeError`,
/// `ValueError`, `OverflowError`): such failures become a `TmpcError` naming the argument. Any
/// other exception (`KeyboardInterrupt`, `MemoryError`, `SystemExit`, an error of user code that
/// is not about the value) propagates unchanged.
fn is_conversion_failure(py: Python<'_>, e: &PyErr) -> bool {
    e.is_instance_of::<PyTypeError>(py)
        || e.is_instance_of::<PyValueError>(py)
        || e.is_instance_of::<PyOverflowError>(py)
}

/// Map an error of argument conversion: a conversion failure to `TmpcError` (with `what` and
/// Python's message), anything else unchanged.
fn conversion_error(py: Python<'_>, e: PyErr, name: &str, what: &str) -> PyErr {
    if is_conversion_failure(py, &e) {
        invalid(name, format!("{what} ({e})"))
    } else {
        e
    }
}

/// `entry 4` of a 1-D array, `entry (1, 1)` of a 2-D one (row-major flat index `i`).
fn entry_str(shape: &[usize], i: usize) -> String {
    if shape.len() <= 1 {
        return format!("entry {i}");
    }
    let mut idx = vec![0; shape.len()];
    let mut rest = i;
    for (d, &n) in shape.iter().enumerate().rev() {
        let n = n.max(1);
        idx[d] = rest % n;
        rest /= n;
    }
    format!(
        "entry ({})",
        idx.iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// A short description of an object's type, for messages.
fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map_or_else(|_| "?".to_string(), |n| n.to_string())
}

fn is_text(obj: &Bound<'_, PyAny>) -> bool {
    obj.is_instance_of::<PyString>()
        || obj.is_instance_of::<PyBytes>()
        || obj.is_instance_of::<PyByteArray>()
}

static NUMPY_ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
static NUMPY_MASKED_ARRAY: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static NUMPY_GETMASKARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// Any array-like of real numbers as an owned float64 array, with its shape; finite entries.
///
/// Accepted: lists/tuples (nested) of Python or NumPy numbers or objects with `__float__`,
/// arrays of a float, int or bool dtype (any strides), other objects NumPy reads as such arrays
/// (`__array__`, typed buffers), and masked arrays without a masked entry. Rejected with a
/// `TmpcError` naming the argument: `str`, `bytes` and `bytearray` (NumPy would parse the strings
/// or read the bytes as `uint8`), entries that are strings, `None` or complex, string, bytes,
/// object, complex, datetime and structured dtypes, masked entries, NaN and ±inf. Exceptions other
/// than conversion failures (see [`is_conversion_failure`]) propagate unchanged.
fn float_array(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let py = obj.py();
    let expected = "expected an array-like of real numbers";
    if is_text(obj) {
        return Err(invalid(
            name,
            format!("{expected}, got a {} object", type_name(obj)),
        ));
    }
    let (shape, data) = if let Some(v) = flat_number_sequence(obj)? {
        (vec![v.len()], v)
    } else {
        let (arr, given) = match obj.cast::<PyUntypedArray>() {
            Ok(a) => (a.clone(), true),
            Err(_) => {
                let asarray = NUMPY_ASARRAY.import(py, "numpy", "asarray")?;
                let a = asarray
                    .call1((obj,))
                    .map_err(|e| conversion_error(py, e, name, expected))?;
                let a = a
                    .cast_into::<PyUntypedArray>()
                    .map_err(|e| invalid(name, format!("{expected}, numpy.asarray gave {e}")))?;
                (a, false)
            }
        };
        let dtype = arr.dtype();
        match dtype.kind() {
            b'f' | b'i' | b'u' | b'b' => {}
            // a list of objects: each entry must be a real number (`__float__`), checked
            // entry by entry so that the message says which and what it is
            b'O' if !given => return object_entries(&arr, name),
            // from a list: say which entry is a string
            b'U' | b'S' if !given => {
                let asarray = NUMPY_ASARRAY.import(py, "numpy", "asarray")?;
                let objects = asarray
                    .call1((obj, "object"))
                    .map_err(|e| conversion_error(py, e, name, expected))?
                    .cast_into::<PyUntypedArray>()?;
                object_entries(&objects, name)?;
                return Err(invalid(
                    name,
                    format!("{expected}, got strings (dtype {dtype})"),
                ));
            }
            b'U' | b'S' => {
                return Err(invalid(
                    name,
                    format!("{expected}, got strings (dtype {dtype})"),
                ))
            }
            _ => return Err(invalid(name, format!("{expected}, got dtype {dtype}"))),
        }
        if given && !obj.is_exact_instance_of::<PyUntypedArray>() {
            check_unmasked(obj, name)?;
        }
        let a: PyArrayLikeDyn<'_, f64, AllowTypeChange> = arr
            .extract()
            .map_err(|e| conversion_error(py, e, name, expected))?;
        let view = a.as_array();
        let shape = view.shape().to_vec();
        (shape, view.iter().copied().collect()) // row-major (logical) order
    };
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(invalid(
            name,
            format!("{} is not finite ({})", entry_str(&shape, i), data[i]),
        ));
    }
    Ok((shape, data))
}

/// The fast path of [`float_array`]: a flat list or tuple of Python `float`s and `int`s (and
/// their subclasses: `bool`, `numpy.float64`), or `None` if `obj` is anything else.
fn flat_number_sequence(obj: &Bound<'_, PyAny>) -> PyResult<Option<Vec<f64>>> {
    let py = obj.py();
    let items: Vec<Bound<'_, PyAny>> = if let Ok(l) = obj.cast::<PyList>() {
        l.iter().collect()
    } else if let Ok(t) = obj.cast::<PyTuple>() {
        t.iter().collect()
    } else {
        return Ok(None);
    };
    if !items
        .iter()
        .all(|v| v.is_instance_of::<PyFloat>() || v.is_instance_of::<PyInt>())
    {
        return Ok(None);
    }
    let mut out = Vec::with_capacity(items.len());
    for v in &items {
        match v.extract::<f64>() {
            Ok(x) => out.push(x),
            // e.g. an int too large for a double: let the general path say which entry
            Err(e) if is_conversion_failure(py, &e) => return Ok(None),
            Err(e) => return Err(e),
        }
    }
    Ok(Some(out))
}

/// The entries of an object array made by `numpy.asarray` from a list, one by one.
fn object_entries(arr: &Bound<'_, PyUntypedArray>, name: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let py = arr.py();
    let shape = arr.shape().to_vec();
    let flat = arr.call_method0("ravel")?;
    let mut data = Vec::with_capacity(flat.len()?);
    for (i, v) in flat.try_iter()?.enumerate() {
        let v = v?;
        let at = entry_str(&shape, i);
        if v.is_none() {
            return Err(invalid(name, format!("{at} is None, not a number")));
        }
        if is_text(&v) {
            return Err(invalid(
                name,
                format!(
                    "{at} is a string ({}), not a number",
                    v.repr().map_or_else(|_| "?".into(), |r| r.to_string())
                ),
            ));
        }
        match v.extract::<f64>() {
            Ok(x) => data.push(x),
            Err(e) => {
                let what = format!("{at} is not a real number ({})", type_name(&v));
                return Err(conversion_error(py, e, name, &what));
            }
        }
    }
    Ok((shape, data))
}

/// Reject a NumPy masked array with a masked entry (its data there is arbitrary).
fn check_unmasked(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
    let py = obj.py();
    let masked_type = NUMPY_MASKED_ARRAY.import(py, "numpy.ma", "MaskedArray")?;
    if !obj.is_instance(masked_type)? {
        return Ok(());
    }
    let getmaskarray = NUMPY_GETMASKARRAY.import(py, "numpy.ma", "getmaskarray")?;
    let mask: PyArrayLikeDyn<'_, bool, AllowTypeChange> = getmaskarray.call1((obj,))?.extract()?;
    let mask = mask.as_array();
    if let Some(i) = mask.iter().position(|&m| m) {
        return Err(invalid(
            name,
            format!(
                "{} is masked (a masked array may be passed only without masked entries)",
                entry_str(mask.shape(), i)
            ),
        ));
    }
    Ok(())
}

fn fixed<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; N]> {
    let (shape, data) = float_array(obj, name)?;
    if shape != [N] {
        return Err(invalid(
            name,
            format!("expected shape ({N},), got {}", shape_str(&shape)),
        ));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&data);
    Ok(out)
}

fn state_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<State> {
    Ok(State::from(fixed::<3>(obj, name)?))
}

fn input_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Input> {
    Ok(Input::from(fixed::<2>(obj, name)?))
}

fn matrix_arg<const R: usize, const C: usize>(
    obj: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<SMatrix<f64, R, C>> {
    let (shape, data) = float_array(obj, name)?;
    if shape != [R, C] {
        return Err(invalid(
            name,
            format!("expected shape ({R}, {C}), got {}", shape_str(&shape)),
        ));
    }
    Ok(SMatrix::from_row_slice(&data))
}

/// An `(n, 2)` array as `n` points (the core checks `n`).
fn points_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Vector2<f64>>> {
    let (shape, data) = float_array(obj, name)?;
    if shape.len() != 2 || shape[1] != 2 {
        return Err(invalid(
            name,
            format!("expected shape (n, 2), got {}", shape_str(&shape)),
        ));
    }
    Ok(data
        .chunks_exact(2)
        .map(|c| Vector2::new(c[0], c[1]))
        .collect())
}

fn vector_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    let (shape, data) = float_array(obj, name)?;
    if shape.len() != 1 {
        return Err(invalid(
            name,
            format!("expected shape (m,), got {}", shape_str(&shape)),
        ));
    }
    Ok(data)
}

/// A Python integer argument of any size: `Ok(v)` if it fits in an `i64`, `Err(text)` with its
/// decimal text otherwise (so a huge value becomes a `TmpcError`, not an `OverflowError`).
/// Wrong types keep Python's `TypeError`.
#[derive(Clone)]
struct BigInt(Result<i64, String>);

impl<'a, 'py> FromPyObject<'a, 'py> for BigInt {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        match obj.extract::<i64>() {
            Ok(v) => Ok(Self(Ok(v))),
            Err(e) if e.is_instance_of::<PyOverflowError>(obj.py()) => Ok(Self(Err(obj
                .str()
                .map_or_else(|_| "?".into(), |s| s.to_string())))),
            Err(e) => Err(e),
        }
    }
}

impl BigInt {
    /// The value, if it lies in `lo..=hi`.
    fn get(&self, name: &str, lo: i64, hi: i64) -> PyResult<i64> {
        let range = if hi == i64::MAX {
            format!(">= {lo}")
        } else {
            format!("in {lo}..={hi}")
        };
        match &self.0 {
            Ok(v) if (lo..=hi).contains(v) => Ok(*v),
            Ok(v) => Err(invalid(name, format!("must be {range}, got {v}"))),
            Err(t) => Err(invalid(name, format!("must be {range}, got {t}"))),
        }
    }
}

/// Reject a non-finite result of finite arguments (IEEE overflow), naming the arguments.
fn finite_result<T: AsRef<[f64]>>(v: T, names: &str) -> PyResult<T> {
    if v.as_ref().iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(TmpcError::new_err(format!(
            "invalid arguments `{names}`: the result overflows (is not finite: {:?}); the \
             arguments are too large",
            v.as_ref()
        )))
    }
}

fn finite_arg(value: f64, name: &str) -> PyResult<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(invalid(name, format!("must be finite, got {value}")))
    }
}

// ---------------------------------------------------------------------------------------------
// output conversion

fn arr1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// A new 1-D array that does not own its buffer (so that once it is made read-only by
/// [`read_only`], Python cannot turn the flag back on).
fn vector_array<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    v.to_vec().into_pyarray(py)
}

/// Clear the `WRITEABLE` flag of a new array (attributes and properties: the value belongs to the
/// object). Arrays made by `into_pyarray` do not own their buffer, so NumPy refuses to set the
/// flag again (`setflags(write=True)` raises `ValueError`).
fn read_only<'py, D: numpy::ndarray::Dimension>(
    a: Bound<'py, PyArray<f64, D>>,
) -> Bound<'py, PyArray<f64, D>> {
    if let Ok(rw) = a.try_readwrite() {
        drop(rw.make_nonwriteable());
    }
    a
}

/// The value returned by `__reduce__`: a callable and its arguments.
type Reduced<'py> = (Bound<'py, PyAny>, (Bound<'py, PyAny>,));

/// `(T._from_state, (state,))`: the bound classmethod pickles by reference as
/// `getattr(T, "_from_state")`, with every pickle protocol.
fn reduced<'py, T: pyo3::PyTypeInfo>(
    py: Python<'py>,
    state: Bound<'py, PyDict>,
) -> PyResult<Reduced<'py>> {
    Ok((
        py.get_type::<T>().getattr("_from_state")?,
        (state.into_any(),),
    ))
}

/// An entry of a pickled state.
fn field<'py>(state: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    state
        .get_item(key)?
        .ok_or_else(|| PyKeyError::new_err(format!("pickled state without {key:?}")))
}

/// A pickled float array (any values, NaN included) of the given dimension.
fn state_array<'py, D: numpy::ndarray::Dimension>(
    obj: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let a: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj.extract()?;
    let view = a.as_array();
    if D::NDIM.is_some_and(|n| n != view.ndim()) {
        return Err(PyValueError::new_err(format!(
            "pickled state: `{name}` has shape {}",
            shape_str(view.shape())
        )));
    }
    Ok((view.shape().to_vec(), view.iter().copied().collect()))
}

/// A pickled `(n, C)` array as a new read-only array.
fn state_rows<'py, const C: usize>(
    obj: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (shape, data) = state_array::<numpy::Ix2>(obj, name)?;
    if shape[1] != C {
        return Err(PyValueError::new_err(format!(
            "pickled state: `{name}` has shape {}",
            shape_str(&shape)
        )));
    }
    let a = Array2::from_shape_vec((shape[0], C), data)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(read_only(a.into_pyarray(obj.py())))
}

/// A pickled 1-D array as a new read-only array.
fn state_vector<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (_, data) = state_array::<numpy::Ix1>(obj, name)?;
    Ok(read_only(vector_array(obj.py(), &data)))
}

fn rows_to_array<'py, const C: usize>(
    py: Python<'py>,
    rows: impl ExactSizeIterator<Item = [f64; C]>,
) -> Bound<'py, PyArray2<f64>> {
    let n = rows.len();
    let flat: Vec<f64> = rows.flat_map(|r| r.into_iter()).collect();
    Array2::from_shape_vec((n, C), flat)
        .expect("shape matches the data")
        .into_pyarray(py)
}

fn states_array<'py>(py: Python<'py>, xs: &[State]) -> Bound<'py, PyArray2<f64>> {
    rows_to_array(py, xs.iter().map(|x| [x[0], x[1], x[2]]))
}

fn inputs_array<'py>(py: Python<'py>, us: &[Input]) -> Bound<'py, PyArray2<f64>> {
    rows_to_array(py, us.iter().map(|u| [u[0], u[1]]))
}

fn matrix_array<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
) -> Bound<'py, PyArray2<f64>> {
    rows_to_array(
        py,
        (0..R).map(|i| std::array::from_fn::<f64, C, _>(|j| m[(i, j)])),
    )
}

fn constants_dict<'py>(
    py: Python<'py>,
    k: &Constants,
    beta: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("r", k.r)?;
    d.set_item("q", k.q)?;
    d.set_item("beta_min", k.beta_min)?;
    d.set_item("q_any_target", k.q_any_target)?;
    d.set_item("beta_min_any_target", k.beta_min_any_target)?;
    if let Some(b) = beta {
        d.set_item("beta_satisfies_theorem", k.beta_satisfies_theorem(b))?;
    }
    Ok(d)
}

fn direction_str(d: Direction) -> &'static str {
    match d {
        Direction::Forward => "forward",
        Direction::Backward => "backward",
    }
}

fn split_str(s: Split) -> &'static str {
    match s {
        Split::FirstRotation => "first_rotation",
        Split::LastRotation => "last_rotation",
        Split::Drive => "drive",
    }
}

fn hessian_str(h: HessianMode) -> &'static str {
    match h {
        HessianMode::ExactAugmented => "exact_augmented",
        HessianMode::ExactProjected => "exact_projected",
        HessianMode::GaussNewton => "gauss_newton",
    }
}

fn maneuver_dict<'py>(py: Python<'py>, m: &Maneuver) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("u", inputs_array(py, &m.inputs))?;
    d.set_item("x", states_array(py, &m.states))?;
    d.set_item("direction", direction_str(m.direction))?;
    d.set_item("split", split_str(m.split))?;
    d.set_item("heading", m.heading)?;
    Ok(d)
}

// ---------------------------------------------------------------------------------------------
// Robot

/// Differential-drive robot: wheel diameter ``d`` [m], track width ``b`` [m] and wheel speed
/// limit ``omega_max`` [rad/s], as in (2) and (4). Immutable; pickles and copies.
#[pyclass(module = "tmpc._core", name = "Robot", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyRobot {
    inner: Robot,
}

#[pymethods]
impl PyRobot {
    #[new]
    #[pyo3(signature = (wheel_diameter, track_width, omega_max))]
    fn new(wheel_diameter: f64, track_width: f64, omega_max: f64) -> PyResult<Self> {
        let inner = guarded(|| Robot::new(wheel_diameter, track_width, omega_max))?;
        Ok(Self { inner })
    }

    /// Wheel diameter ``d`` [m].
    #[getter]
    fn wheel_diameter(&self) -> f64 {
        self.inner.wheel_diameter()
    }

    /// Track width ``b`` [m].
    #[getter]
    fn track_width(&self) -> f64 {
        self.inner.track_width()
    }

    /// Wheel angular speed limit ``omega_max`` [rad/s].
    #[getter]
    fn omega_max(&self) -> f64 {
        self.inner.omega_max()
    }

    /// (2): wheel angular speeds ``(omega_1, omega_2)`` (left, right) of the input
    /// ``u = (u1, u2)``; shape (2,).
    fn wheel_speeds<'py>(
        &self,
        py: Python<'py>,
        u: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let u = input_arg(u, "u")?;
        let w = guarded(|| Ok(self.inner.wheel_speeds(&u)))?;
        let w = finite_result([w[0], w[1]], "u")?;
        Ok(arr1(py, &w))
    }

    /// Inverse of (2): the input ``u`` that produces the wheel speeds ``w``; shape (2,).
    fn input_from_wheel_speeds<'py>(
        &self,
        py: Python<'py>,
        w: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let w = Vector2::from(fixed::<2>(w, "w")?);
        let u = guarded(|| Ok(self.inner.input_from_wheel_speeds(&w)))?;
        let u = finite_result([u[0], u[1]], "w")?;
        Ok(arr1(py, &u))
    }

    /// Pickle support: rebuilt by the constructor.
    fn __reduce__<'py>(&self, py: Python<'py>) -> (Bound<'py, PyType>, (f64, f64, f64)) {
        (
            py.get_type::<Self>(),
            (
                self.inner.wheel_diameter(),
                self.inner.track_width(),
                self.inner.omega_max(),
            ),
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot(wheel_diameter={:?}, track_width={:?}, omega_max={:?})",
            self.inner.wheel_diameter(),
            self.inner.track_width(),
            self.inner.omega_max()
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Workspace

/// Reject a sized argument longer than [`crate::MAX_SIDES`] before converting it (converting a
/// huge list would hold the GIL for long); the core checks the converted length again.
fn check_sides(obj: &Bound<'_, PyAny>, name: &str, what: &str) -> PyResult<()> {
    if is_text(obj) {
        return Ok(()); // rejected by the conversion, with its own message
    }
    match obj.len() {
        Ok(n) if n > crate::MAX_SIDES => Err(invalid(
            name,
            format!(
                "at most {} {what} are supported, got {n} rows",
                crate::MAX_SIDES
            ),
        )),
        Err(e) if !e.is_instance_of::<PyTypeError>(obj.py()) => Err(e),
        _ => Ok(()), // unsized (TypeError): the conversion decides
    }
}

/// Convex, compact workspace ``C = {p : a_i . p <= b_i}`` with unit outward normals and its
/// vertices (counter-clockwise). Build it with :meth:`box`, :meth:`polygon` or
/// :meth:`from_halfspaces`. Immutable (its arrays are read-only); pickles and copies (as
/// ``Workspace.polygon(vertices)``, which rebuilds it exactly).
#[pyclass(module = "tmpc._core", name = "Workspace", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyWorkspace {
    inner: Workspace,
}

#[pymethods]
impl PyWorkspace {
    /// The rectangle ``[xmin, xmax] x [ymin, ymax]``.
    #[staticmethod]
    #[pyo3(signature = (xmin, xmax, ymin, ymax))]
    fn r#box(xmin: f64, xmax: f64, ymin: f64, ymax: f64) -> PyResult<Self> {
        let inner = guarded(|| Workspace::rectangle(xmin, xmax, ymin, ymax))?;
        Ok(Self { inner })
    }

    /// A convex polygon from its vertices in order (either orientation), shape (n, 2), n >= 3.
    #[staticmethod]
    #[pyo3(signature = (vertices))]
    fn polygon(vertices: &Bound<'_, PyAny>) -> PyResult<Self> {
        check_sides(vertices, "vertices", "vertices")?;
        let v = points_arg(vertices, "vertices")?;
        let inner = guarded(|| Workspace::polygon(&v))?;
        Ok(Self { inner })
    }

    /// The polygon ``{p : A p <= b}`` from half-spaces, ``A`` of shape (m, 2), ``b`` of shape
    /// (m,); it must be bounded and have positive area.
    #[staticmethod]
    #[pyo3(signature = (A, b))]
    fn from_halfspaces(A: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<Self> {
        check_sides(A, "A", "half-spaces")?;
        check_sides(b, "b", "half-spaces")?;
        let a = points_arg(A, "A")?;
        let b = vector_arg(b, "b")?;
        let inner =
            guarded(|| Workspace::from_halfspaces(&a, &b).map_err(|e| rename(e, &[("a", "A")])))?;
        Ok(Self { inner })
    }

    /// Vertices, counter-clockwise, shape (n, 2) (read-only).
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        read_only(rows_to_array(
            py,
            self.inner.vertices().iter().map(|v| [v[0], v[1]]),
        ))
    }

    /// Unit outward normals ``a_i``, shape (n, 2) (read-only); row ``i`` belongs to the edge from
    /// vertex ``i`` to vertex ``i + 1``.
    #[getter]
    fn normals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        read_only(rows_to_array(
            py,
            self.inner.normals().iter().map(|v| [v[0], v[1]]),
        ))
    }

    /// Offsets ``b_i`` (with unit normals, so ``a_i . p - b_i`` is a signed distance), shape (n,)
    /// (read-only).
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        read_only(vector_array(py, self.inner.offsets()))
    }

    /// Pickle support: ``Workspace.polygon(vertices)`` (the counter-clockwise vertices determine
    /// the normals and offsets, so the copy is equal bit for bit).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        Ok((
            py.get_type::<Self>().getattr("polygon")?,
            (self.vertices(py).into_any(),),
        ))
    }

    /// Whether the point ``p`` (shape (2,)) lies in C up to ``tol`` [m].
    #[pyo3(signature = (p, tol = 1e-9))]
    fn contains(&self, p: &Bound<'_, PyAny>, tol: f64) -> PyResult<bool> {
        let p = Vector2::from(fixed::<2>(p, "p")?);
        let tol = finite_arg(tol, "tol")?;
        guarded(|| Ok(self.inner.contains(&p, tol)))
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        let v: Vec<String> = self
            .inner
            .vertices()
            .iter()
            .map(|p| format!("({:?}, {:?})", p[0], p[1]))
            .collect();
        format!("Workspace.polygon([{}])", v.join(", "))
    }
}

// ---------------------------------------------------------------------------------------------
// results

/// Result of :meth:`Controller.solve`: a cold multistart solve of OCP (18). Immutable (its arrays
/// are read-only); pickles and copies.
#[pyclass(module = "tmpc._core", name = "Solution", frozen, get_all)]
pub struct PySolution {
    /// ``V_N(x0)``: cost of the returned sequence.
    cost: f64,
    /// Optimal inputs, shape (N+4, 2).
    u: Py<PyArray2<f64>>,
    /// Their rollout with the exact model, shape (N+5, 3), headings in the caller's frame.
    x: Py<PyArray2<f64>>,
    /// SQP status of the run that produced the sequence (``"converged"``, ``"iteration_limit"``,
    /// ``"time_limit"``, ``"infeasible_subproblem"``, ``"numerical_failure"``), or
    /// ``"initial_guess"`` when no run improved on the best (feasible) initial guess.
    status: String,
    /// SQP iterations of that run.
    iterations: usize,
    /// SQP iterations over all starts.
    total_iterations: usize,
    /// QP (Clarabel) iterations of that run.
    qp_iterations: usize,
    /// Scaled KKT residual of that run.
    kkt_residual: f64,
    /// Largest constraint violation of the rollout of ``u``.
    max_violation: f64,
    /// Wall time of the whole multistart [s].
    solve_time: f64,
    /// Number of starts tried.
    starts: usize,
    /// Number of starts whose SQP converged.
    converged_starts: usize,
    /// Heading shift ``2 pi j`` of Remark 3 applied to the start.
    heading_shift: f64,
}

impl PySolution {
    fn new(py: Python<'_>, s: &Solution) -> Self {
        Self {
            cost: s.cost,
            u: read_only(inputs_array(py, &s.inputs)).unbind(),
            x: read_only(states_array(py, &s.states)).unbind(),
            status: if s.from_guess {
                "initial_guess".to_string()
            } else {
                s.sqp.status.as_str().to_string()
            },
            iterations: s.sqp.iterations,
            total_iterations: s.total_iterations,
            qp_iterations: s.sqp.qp_iterations,
            kkt_residual: s.sqp.kkt_residual,
            max_violation: s.max_violation,
            solve_time: s.solve_time.as_secs_f64(),
            starts: s.starts,
            converged_starts: s.converged_starts,
            heading_shift: s.heading_shift,
        }
    }
}

#[pymethods]
impl PySolution {
    fn __repr__(&self) -> String {
        format!(
            "Solution(cost={:?}, status={:?}, iterations={}, starts={}, converged_starts={}, \
             max_violation={:.3e}, solve_time={:.3e})",
            self.cost,
            self.status,
            self.iterations,
            self.starts,
            self.converged_starts,
            self.max_violation,
            self.solve_time
        )
    }

    /// Pickle support: rebuilt by :meth:`_from_state` from a dict of the fields.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let d = PyDict::new(py);
        d.set_item("cost", self.cost)?;
        d.set_item("u", self.u.bind(py))?;
        d.set_item("x", self.x.bind(py))?;
        d.set_item("status", &self.status)?;
        d.set_item("iterations", self.iterations)?;
        d.set_item("total_iterations", self.total_iterations)?;
        d.set_item("qp_iterations", self.qp_iterations)?;
        d.set_item("kkt_residual", self.kkt_residual)?;
        d.set_item("max_violation", self.max_violation)?;
        d.set_item("solve_time", self.solve_time)?;
        d.set_item("starts", self.starts)?;
        d.set_item("converged_starts", self.converged_starts)?;
        d.set_item("heading_shift", self.heading_shift)?;
        reduced::<Self>(py, d)
    }

    /// Rebuild from the state of :meth:`__reduce__` (used by pickle and copy).
    #[classmethod]
    fn _from_state(_cls: &Bound<'_, PyType>, state: &Bound<'_, PyDict>) -> PyResult<Self> {
        Ok(Self {
            cost: field(state, "cost")?.extract()?,
            u: state_rows::<2>(&field(state, "u")?, "u")?.unbind(),
            x: state_rows::<3>(&field(state, "x")?, "x")?.unbind(),
            status: field(state, "status")?.extract()?,
            iterations: field(state, "iterations")?.extract()?,
            total_iterations: field(state, "total_iterations")?.extract()?,
            qp_iterations: field(state, "qp_iterations")?.extract()?,
            kkt_residual: field(state, "kkt_residual")?.extract()?,
            max_violation: field(state, "max_violation")?.extract()?,
            solve_time: field(state, "solve_time")?.extract()?,
            starts: field(state, "starts")?.extract()?,
            converged_starts: field(state, "converged_starts")?.extract()?,
            heading_shift: field(state, "heading_shift")?.extract()?,
        })
    }
}

/// What the last :meth:`Controller.step` did. Immutable (its array is read-only); pickles and
/// copies.
#[pyclass(module = "tmpc._core", name = "StepInfo", frozen, get_all)]
pub struct PyStepInfo {
    /// The applied input ``mu(x)``, shape (2,).
    u: Py<PyArray1<f64>>,
    /// Cost of the applied sequence: the value ``V_N(x)`` the controller certifies.
    value: f64,
    /// Cost of the certified candidate (shifted sequence or guess (24)).
    candidate_cost: f64,
    /// Which sequence was applied: ``"sqp"``, ``"fallback"`` or ``"cold"``.
    path: String,
    /// ``path == "fallback"``.
    fallback: bool,
    /// Whether the measured state was the one predicted at the previous step.
    nominal: bool,
    /// Status of this step's SQP run.
    status: String,
    /// SQP iterations of this step.
    iterations: usize,
    /// QP (Clarabel) iterations of this step.
    qp_iterations: usize,
    /// Scaled KKT residual of this step's SQP run.
    kkt_residual: f64,
    /// Largest constraint violation of the applied sequence (rollout).
    max_violation: f64,
    /// Wall time of the step inside Rust [s].
    solve_time: f64,
    /// Heading shift ``2 pi j`` of Remark 3.
    heading_shift: f64,
    /// Max-norm distance by which the measured state was moved onto X∩E before planning: 0
    /// for a state in X∩E (up to ``SET_TOL``), at most :attr:`Controller.state_tolerance`.
    projection: f64,
    /// Whether ``beta >= q / r`` (Lemma 5, Theorem 6).
    beta_satisfies_theorem: bool,
}

impl PyStepInfo {
    fn new(py: Python<'_>, r: &StepReport) -> Self {
        Self {
            u: read_only(vector_array(py, r.input.as_slice())).unbind(),
            value: r.value,
            candidate_cost: r.candidate_cost,
            path: r.path.as_str().to_string(),
            fallback: r.path == StepPath::Fallback,
            nominal: r.nominal,
            status: r.sqp.status.as_str().to_string(),
            iterations: r.sqp.iterations,
            qp_iterations: r.sqp.qp_iterations,
            kkt_residual: r.sqp.kkt_residual,
            max_violation: r.max_violation,
            solve_time: r.solve_time.as_secs_f64(),
            heading_shift: r.heading_shift,
            projection: r.projection,
            beta_satisfies_theorem: r.beta_satisfies_theorem,
        }
    }
}

#[pymethods]
impl PyStepInfo {
    fn __repr__(&self, py: Python<'_>) -> String {
        let u = self.u.bind(py).to_vec().unwrap_or_default();
        format!(
            "StepInfo(u={:?}, value={:?}, path={:?}, nominal={}, status={:?}, iterations={}, \
             solve_time={:.3e})",
            u, self.value, self.path, self.nominal, self.status, self.iterations, self.solve_time
        )
    }

    /// Pickle support: rebuilt by :meth:`_from_state` from a dict of the fields.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let d = PyDict::new(py);
        d.set_item("u", self.u.bind(py))?;
        d.set_item("value", self.value)?;
        d.set_item("candidate_cost", self.candidate_cost)?;
        d.set_item("path", &self.path)?;
        d.set_item("fallback", self.fallback)?;
        d.set_item("nominal", self.nominal)?;
        d.set_item("status", &self.status)?;
        d.set_item("iterations", self.iterations)?;
        d.set_item("qp_iterations", self.qp_iterations)?;
        d.set_item("kkt_residual", self.kkt_residual)?;
        d.set_item("max_violation", self.max_violation)?;
        d.set_item("solve_time", self.solve_time)?;
        d.set_item("heading_shift", self.heading_shift)?;
        d.set_item("projection", self.projection)?;
        d.set_item("beta_satisfies_theorem", self.beta_satisfies_theorem)?;
        reduced::<Self>(py, d)
    }

    /// Rebuild from the state of :meth:`__reduce__` (used by pickle and copy).
    #[classmethod]
    fn _from_state(_cls: &Bound<'_, PyType>, state: &Bound<'_, PyDict>) -> PyResult<Self> {
        Ok(Self {
            u: state_vector(&field(state, "u")?, "u")?.unbind(),
            value: field(state, "value")?.extract()?,
            candidate_cost: field(state, "candidate_cost")?.extract()?,
            path: field(state, "path")?.extract()?,
            fallback: field(state, "fallback")?.extract()?,
            nominal: field(state, "nominal")?.extract()?,
            status: field(state, "status")?.extract()?,
            iterations: field(state, "iterations")?.extract()?,
            qp_iterations: field(state, "qp_iterations")?.extract()?,
            kkt_residual: field(state, "kkt_residual")?.extract()?,
            max_violation: field(state, "max_violation")?.extract()?,
            solve_time: field(state, "solve_time")?.extract()?,
            heading_shift: field(state, "heading_shift")?.extract()?,
            projection: field(state, "projection")?.extract()?,
            beta_satisfies_theorem: field(state, "beta_satisfies_theorem")?.extract()?,
        })
    }
}

/// Result of :func:`simulate`: the closed loop ``x_{k+1} = f(x_k, mu(x_k))`` (20) over K steps.
/// Immutable (its arrays are read-only); pickles and copies. A loop that stopped early (the
/// ``closed_loop`` attribute of an exception raised by :func:`simulate`) holds the K steps done:
/// ``x`` has K + 1 rows, ``value`` one entry per state whose step succeeded (K), and
/// ``decrease_margin`` one per step whose successor has a value (K - 1).
#[pyclass(module = "tmpc._core", name = "ClosedLoop", frozen, get_all)]
pub struct PyClosedLoop {
    /// States ``x_0 .. x_K``, shape (K+1, 3).
    x: Py<PyArray2<f64>>,
    /// Applied inputs ``u_0 .. u_{K-1}``, shape (K, 2).
    u: Py<PyArray2<f64>>,
    /// ``V_N(x_k)`` for ``k = 0 .. K``, shape (K+1,).
    value: Py<PyArray1<f64>>,
    /// ``l(x_k, u_k)`` of (8), shape (K,).
    stage_cost: Py<PyArray1<f64>>,
    /// ``V_N(x_k) - l(x_k, u_k) - V_N(x_{k+1})``, non-negative when (25) holds; shape (K,).
    decrease_margin: Py<PyArray1<f64>>,
    /// Wheel speeds ``(omega_1, omega_2)`` of (2) of the applied inputs, shape (K, 2).
    wheel_speeds: Py<PyArray2<f64>>,
    /// Number of steps that applied the certified fallback.
    fallbacks: usize,
    /// Which sequence each step applied (``"cold"``, ``"sqp"``, ``"fallback"``), length K.
    paths: Vec<String>,
    /// Wall time of each step inside Rust [s], shape (K,).
    solve_time: Py<PyArray1<f64>>,
    /// Largest continuous-time violation of C, E, U and D along the loop (dense sampling).
    max_violation: f64,
    /// States of the prediction at ``k = 0``, shape (N+5, 3) (no rows if step 0 failed).
    predicted_x: Py<PyArray2<f64>>,
    /// Inputs of the prediction at ``k = 0``, shape (N+4, 2) (no rows if step 0 failed).
    predicted_u: Py<PyArray2<f64>>,
}

impl PyClosedLoop {
    fn new(py: Python<'_>, cl: &ClosedLoop) -> Self {
        let v1 = |v: &[f64]| read_only(vector_array(py, v)).unbind();
        Self {
            x: read_only(states_array(py, &cl.states)).unbind(),
            u: read_only(inputs_array(py, &cl.inputs)).unbind(),
            value: v1(&cl.values),
            stage_cost: v1(&cl.stage_costs),
            decrease_margin: v1(&cl.decrease_margins),
            wheel_speeds: read_only(rows_to_array(py, cl.wheel_speeds.iter().copied())).unbind(),
            fallbacks: cl.fallbacks(),
            paths: cl.paths.iter().map(|p| p.as_str().to_string()).collect(),
            solve_time: v1(&cl
                .solve_times
                .iter()
                .map(Duration::as_secs_f64)
                .collect::<Vec<_>>()),
            max_violation: cl.max_violation,
            predicted_x: read_only(states_array(py, &cl.predicted_states)).unbind(),
            predicted_u: read_only(inputs_array(py, &cl.predicted_inputs)).unbind(),
        }
    }
}

#[pymethods]
impl PyClosedLoop {
    fn __repr__(&self) -> String {
        format!(
            "ClosedLoop(steps={}, fallbacks={}, max_violation={:.3e})",
            self.paths.len(),
            self.fallbacks,
            self.max_violation
        )
    }

    /// Pickle support: rebuilt by :meth:`_from_state` from a dict of the fields.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let d = PyDict::new(py);
        d.set_item("x", self.x.bind(py))?;
        d.set_item("u", self.u.bind(py))?;
        d.set_item("value", self.value.bind(py))?;
        d.set_item("stage_cost", self.stage_cost.bind(py))?;
        d.set_item("decrease_margin", self.decrease_margin.bind(py))?;
        d.set_item("wheel_speeds", self.wheel_speeds.bind(py))?;
        d.set_item("fallbacks", self.fallbacks)?;
        d.set_item("paths", &self.paths)?;
        d.set_item("solve_time", self.solve_time.bind(py))?;
        d.set_item("max_violation", self.max_violation)?;
        d.set_item("predicted_x", self.predicted_x.bind(py))?;
        d.set_item("predicted_u", self.predicted_u.bind(py))?;
        reduced::<Self>(py, d)
    }

    /// Rebuild from the state of :meth:`__reduce__` (used by pickle and copy).
    #[classmethod]
    fn _from_state(_cls: &Bound<'_, PyType>, state: &Bound<'_, PyDict>) -> PyResult<Self> {
        let v1 = |key: &str| -> PyResult<Py<PyArray1<f64>>> {
            Ok(state_vector(&field(state, key)?, key)?.unbind())
        };
        Ok(Self {
            x: state_rows::<3>(&field(state, "x")?, "x")?.unbind(),
            u: state_rows::<2>(&field(state, "u")?, "u")?.unbind(),
            value: v1("value")?,
            stage_cost: v1("stage_cost")?,
            decrease_margin: v1("decrease_margin")?,
            wheel_speeds: state_rows::<2>(&field(state, "wheel_speeds")?, "wheel_speeds")?.unbind(),
            fallbacks: field(state, "fallbacks")?.extract()?,
            paths: field(state, "paths")?.extract()?,
            solve_time: v1("solve_time")?,
            max_violation: field(state, "max_violation")?.extract()?,
            predicted_x: state_rows::<3>(&field(state, "predicted_x")?, "predicted_x")?.unbind(),
            predicted_u: state_rows::<2>(&field(state, "predicted_u")?, "predicted_u")?.unbind(),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Controller

/// The tailored MPC controller: OCP (18), its SQP solver and the feedback law (19) with warm
/// start and certified fallback. Pickles and copies: the copy is a new controller built from the
/// same arguments and settings, with a cold warm start.
#[pyclass(module = "tmpc._core", name = "Controller", frozen)]
pub struct PyController {
    /// The stateful controller; locked (with the GIL released) by every call that uses it.
    inner: Mutex<Controller>,
    /// Process id of the process whose thread holds `inner` (0: not held). Set right after
    /// locking and cleared right before unlocking: after a `fork()`, a lock held by a thread of
    /// the parent (which does not exist in the child) is recognized instead of waited for.
    owner: AtomicU32,
    /// An immutable copy of the OCP for the read-only queries.
    ocp: Ocp,
    settings: ControllerSettings,
    /// `time_budget` as given (seconds), for pickling.
    time_budget: Option<f64>,
    constants: Constants,
}

thread_local! {
    /// The controllers (by address) whose lock this thread holds.
    static HELD: RefCell<Vec<usize>> = const { RefCell::new(Vec::new()) };
}

/// The locked controller (see [`PyController::lock`]).
struct Locked<'a> {
    guard: MutexGuard<'a, Controller>,
    owner: &'a AtomicU32,
    key: usize,
}

impl Drop for Locked<'_> {
    fn drop(&mut self) {
        // before `guard` unlocks (fields are dropped after `drop`)
        self.owner.store(0, Ordering::SeqCst);
        let key = self.key;
        HELD.with(|h| h.borrow_mut().retain(|&k| k != key));
    }
}

impl std::ops::Deref for Locked<'_> {
    type Target = Controller;
    fn deref(&self) -> &Controller {
        &self.guard
    }
}

impl std::ops::DerefMut for Locked<'_> {
    fn deref_mut(&mut self) -> &mut Controller {
        &mut self.guard
    }
}

/// How long a lock that is held but has no owner recorded is waited for before it counts as
/// left behind by a `fork()` (a live holder records itself within nanoseconds).
const UNOWNED_LOCK_PATIENCE: Duration = Duration::from_secs(1);

/// How often a long simulation checks for Ctrl-C (and other signals) [wall time].
const SIGNAL_CHECK_PERIOD: Duration = Duration::from_millis(20);

fn reentrant_error() -> PyErr {
    SolverError::new_err(
        "the controller is already in use by this thread: a signal handler called it during \
         simulate (it would wait for itself forever); use it after simulate returns",
    )
}

fn forked_error() -> PyErr {
    SolverError::new_err(
        "the controller was in use by another thread when this process was forked: fork() \
         copies its lock but not the thread that held it, so the controller is unusable in this \
         process; create a new controller in the child process",
    )
}

impl PyController {
    /// Lock the controller. Call without the GIL: the lock may be held by a solve in another
    /// thread, which is waited for. A lock held by a thread of the parent process at a
    /// `fork()` raises `SolverError` instead of deadlocking, and so does a call from the thread
    /// that holds the lock (a Python signal handler run by the Ctrl-C check of `simulate`).
    fn lock<'a>(&'a self) -> PyResult<Locked<'a>> {
        let me = std::process::id();
        let key = self as *const Self as usize;
        if HELD.with(|h| h.borrow().contains(&key)) {
            return Err(reentrant_error());
        }
        let owner = &self.owner;
        let locked = |guard: MutexGuard<'a, Controller>| {
            owner.store(me, Ordering::SeqCst);
            HELD.with(|h| h.borrow_mut().push(key));
            Locked { guard, owner, key }
        };
        let mut unowned_since: Option<Instant> = None;
        loop {
            match self.inner.try_lock() {
                Ok(g) => return Ok(locked(g)),
                Err(TryLockError::Poisoned(p)) => return Ok(locked(p.into_inner())),
                Err(TryLockError::WouldBlock) => {}
            }
            match self.owner.load(Ordering::SeqCst) {
                // a thread of this process holds it: wait for it
                o if o == me => {
                    return Ok(locked(
                        self.inner.lock().unwrap_or_else(PoisonError::into_inner),
                    ))
                }
                // the holder is between locking and recording itself (or between clearing and
                // unlocking); only a holder that vanished in that window stays unrecorded
                0 => {
                    let since = *unowned_since.get_or_insert_with(Instant::now);
                    if since.elapsed() > UNOWNED_LOCK_PATIENCE {
                        return Err(forked_error());
                    }
                    std::thread::sleep(Duration::from_micros(50));
                }
                // held by a thread of another process: this is a forked child
                _ => return Err(forked_error()),
            }
        }
    }

    /// Lock the controller and run `f` guarded. Call without the GIL (see [`Self::lock`]). After
    /// a panic the warm start is dropped.
    fn with_inner<T>(&self, f: impl FnOnce(&mut Controller) -> crate::Result<T>) -> PyResult<T> {
        let mut guard = self.lock()?;
        let out = catch(|| f(&mut guard));
        if out.is_err() {
            // a panic may have left the warm start half-updated
            guard.reset();
        }
        finish(out)
    }
}

fn parse_hessian(h: &str) -> PyResult<HessianMode> {
    match h {
        "exact_augmented" => Ok(HessianMode::ExactAugmented),
        "exact_projected" => Ok(HessianMode::ExactProjected),
        "gauss_newton" => Ok(HessianMode::GaussNewton),
        other => Err(invalid(
            "hessian",
            format!(
                "must be one of \"exact_augmented\", \"exact_projected\", \"gauss_newton\", \
                 got {other:?}"
            ),
        )),
    }
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (
        robot, workspace, target, dt, horizon, eta, Q, R, beta, *,
        normalize_heading = true, max_iterations = BigInt(Ok(100)), kkt_tolerance = 1e-8,
        time_budget = None, hessian = "exact_augmented", multistart_threads = BigInt(Ok(1)),
        qp_failure_period = BigInt(Ok(0)),
        state_tolerance = ControllerSettings::default().state_tolerance,
        nominal_tolerance = ControllerSettings::default().nominal_tolerance,
        accept_tolerance = ControllerSettings::default().accept_tolerance
    ), text_signature = "(robot, workspace, target, dt, horizon, eta, Q, R, beta, *, \
        normalize_heading=True, max_iterations=100, kkt_tolerance=1e-08, time_budget=None, \
        hessian='exact_augmented', multistart_threads=1, qp_failure_period=0, \
        state_tolerance=1e-06, nominal_tolerance=1e-08, accept_tolerance=1e-07)")]
    fn new(
        robot: PyRef<'_, PyRobot>,
        workspace: PyRef<'_, PyWorkspace>,
        target: &Bound<'_, PyAny>,
        dt: f64,
        horizon: BigInt,
        eta: f64,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        beta: f64,
        normalize_heading: bool,
        max_iterations: BigInt,
        kkt_tolerance: f64,
        time_budget: Option<f64>,
        hessian: &str,
        multistart_threads: BigInt,
        qp_failure_period: BigInt,
        state_tolerance: f64,
        nominal_tolerance: f64,
        accept_tolerance: f64,
    ) -> PyResult<Self> {
        let target = state_arg(target, "target")?;
        let q = matrix_arg::<3, 3>(Q, "Q")?;
        let r = matrix_arg::<2, 2>(R, "R")?;
        let horizon = horizon.get("horizon", 1, crate::MAX_HORIZON as i64)? as usize;
        let max_iterations = max_iterations.get("max_iterations", 1, i64::MAX)? as usize;
        let multistart_threads = multistart_threads.get(
            "multistart_threads",
            1,
            crate::MAX_MULTISTART_THREADS as i64,
        )? as usize;
        let qp_failure_period = qp_failure_period.get("qp_failure_period", 0, i64::MAX)? as usize;
        let budget = match time_budget {
            None => None,
            Some(s) if s.is_finite() && s > 0.0 && s < 1e-9 => {
                return Err(invalid(
                    "time_budget",
                    format!(
                        "must be at least 1e-9 s (1 ns, the resolution of the budget), got {s}"
                    ),
                ))
            }
            Some(s) if s.is_finite() && s > 0.0 => Some(
                Duration::try_from_secs_f64(s)
                    .map_err(|e| invalid("time_budget", format!("{e}, got {s}")))?,
            ),
            Some(s) => {
                return Err(invalid(
                    "time_budget",
                    format!("must be None or a positive number of seconds, got {s}"),
                ))
            }
        };
        let mut settings = ControllerSettings {
            normalize_heading,
            multistart_threads,
            state_tolerance,
            nominal_tolerance,
            accept_tolerance,
            ..ControllerSettings::default()
        };
        settings.sqp.max_iterations = max_iterations;
        settings.sqp.kkt_tolerance = kkt_tolerance;
        settings.sqp.time_budget = budget;
        settings.sqp.hessian = parse_hessian(hessian)?;
        settings.sqp.qp_failure_period = qp_failure_period;
        let spec = OcpSpec {
            robot: robot.inner,
            workspace: workspace.inner.clone(),
            target,
            dt,
            horizon,
            eta,
            q,
            r,
            beta,
        };
        let (ctrl, ocp) = guarded(|| {
            let ocp = Ocp::new(spec.clone())?;
            Ok((Controller::new(spec, settings)?, ocp))
        })?;
        let constants = *ctrl.constants();
        Ok(Self {
            inner: Mutex::new(ctrl),
            owner: AtomicU32::new(0),
            ocp,
            settings,
            time_budget,
            constants,
        })
    }

    /// Prediction horizon ``N`` (OCP (18) has ``N + 4`` steps).
    #[getter]
    fn horizon(&self) -> usize {
        self.ocp.horizon()
    }
    /// Sampling period ``dt`` [s].
    #[getter]
    fn dt(&self) -> f64 {
        self.ocp.spec().dt
    }
    /// ``eta`` of the turn-rate set D (11).
    #[getter]
    fn eta(&self) -> f64 {
        self.ocp.spec().eta
    }
    /// Terminal input weight ``beta`` of ``l_phi``.
    #[getter]
    fn beta(&self) -> f64 {
        self.ocp.spec().beta
    }
    /// Target ``x*``, shape (3,) (read-only).
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        read_only(vector_array(py, self.ocp.target().as_slice()))
    }
    /// The robot.
    #[getter]
    fn robot(&self) -> PyRobot {
        PyRobot {
            inner: self.ocp.spec().robot,
        }
    }
    /// The workspace C.
    #[getter]
    fn workspace(&self) -> PyWorkspace {
        PyWorkspace {
            inner: self.ocp.workspace().clone(),
        }
    }
    /// State weight ``Q``, shape (3, 3) (read-only).
    #[getter]
    fn Q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        read_only(matrix_array(py, &self.ocp.spec().q))
    }
    /// Input weight ``R``, shape (2, 2) (read-only).
    #[getter]
    fn R<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        read_only(matrix_array(py, &self.ocp.spec().r))
    }
    /// Whether headings outside E are shifted by ``2 pi j`` (Remark 3).
    #[getter]
    fn normalize_heading(&self) -> bool {
        self.settings.normalize_heading
    }
    /// SQP iteration cap.
    #[getter]
    fn max_iterations(&self) -> usize {
        self.settings.sqp.max_iterations
    }
    /// SQP KKT tolerance.
    #[getter]
    fn kkt_tolerance(&self) -> f64 {
        self.settings.sqp.kkt_tolerance
    }
    /// Threads of the first multistart phase of a cold solve (the solution does not depend on
    /// it).
    #[getter]
    fn multistart_threads(&self) -> usize {
        self.settings.multistart_threads
    }
    /// Fault injection: every ``qp_failure_period``-th QP of a solve is reported as failed
    /// (0: never).
    #[getter]
    fn qp_failure_period(&self) -> usize {
        self.settings.sqp.qp_failure_period
    }
    /// Wall-time budget of one SQP solve [s], or None.
    #[getter]
    fn time_budget(&self) -> Option<f64> {
        self.settings.sqp.time_budget.map(|d| d.as_secs_f64())
    }
    /// Hessian approximation of the SQP.
    #[getter]
    fn hessian(&self) -> &'static str {
        hessian_str(self.settings.sqp.hessian)
    }
    /// A measured state outside X∩E by at most this much (max-norm: metres, and radians for the
    /// heading when Remark 3 is off) is projected onto X∩E (:attr:`StepInfo.projection`); further
    /// out it raises ``TmpcError``.
    #[getter]
    fn state_tolerance(&self) -> f64 {
        self.settings.state_tolerance
    }
    /// A measured state within this max-norm distance of the predicted one counts as nominal
    /// (the shifted plan is tried as the certified candidate); at most :attr:`accept_tolerance`.
    #[getter]
    fn nominal_tolerance(&self) -> f64 {
        self.settings.nominal_tolerance
    }
    /// Largest constraint violation (rollout with the exact model, terminal equality in the
    /// max-norm) accepted for an applied sequence.
    #[getter]
    fn accept_tolerance(&self) -> f64 {
        self.settings.accept_tolerance
    }

    /// Pickle support: a new controller from the same arguments and settings (the warm start
    /// does not travel: the copy's first :meth:`step` solves cold).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let s = self.ocp.spec();
        let args = (
            self.robot(),
            self.workspace(),
            self.target(py),
            s.dt,
            s.horizon,
            s.eta,
            self.Q(py),
            self.R(py),
            s.beta,
        );
        let kw = PyDict::new(py);
        kw.set_item("normalize_heading", self.settings.normalize_heading)?;
        kw.set_item("max_iterations", self.settings.sqp.max_iterations)?;
        kw.set_item("kkt_tolerance", self.settings.sqp.kkt_tolerance)?;
        kw.set_item("time_budget", self.time_budget)?;
        kw.set_item("hessian", self.hessian())?;
        kw.set_item("multistart_threads", self.settings.multistart_threads)?;
        kw.set_item("qp_failure_period", self.settings.sqp.qp_failure_period)?;
        kw.set_item("state_tolerance", self.settings.state_tolerance)?;
        kw.set_item("nominal_tolerance", self.settings.nominal_tolerance)?;
        kw.set_item("accept_tolerance", self.settings.accept_tolerance)?;
        let state = PyDict::new(py);
        state.set_item("args", args)?;
        state.set_item("kwargs", kw)?;
        reduced::<Self>(py, state)
    }

    /// Rebuild from the state of :meth:`__reduce__`: ``Controller(*args, **kwargs)``.
    #[classmethod]
    fn _from_state<'py>(
        cls: &Bound<'py, PyType>,
        state: &Bound<'py, PyDict>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let args = field(state, "args")?.cast_into::<PyTuple>()?;
        let kwargs = field(state, "kwargs")?.cast_into::<PyDict>()?;
        cls.call(args, Some(&kwargs))
    }

    /// Cold multistart solve of OCP (18) from ``x0`` (shape (3,)); does not change the warm
    /// start. Releases the GIL.
    fn solve(&self, py: Python<'_>, x0: &Bound<'_, PyAny>) -> PyResult<PySolution> {
        let x0 = state_arg(x0, "x0")?;
        let sol = py.detach(|| self.with_inner(|c| c.solve(&x0)))?;
        Ok(PySolution::new(py, &sol))
    }

    /// The feedback law (19): the input ``mu(x)`` to apply at the measured state ``x``,
    /// shape (2,). The first call (and the first after :meth:`reset`) solves cold; later calls
    /// warm-start from the previous plan. Releases the GIL.
    fn step<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = state_arg(x, "x")?;
        let u = py.detach(|| self.with_inner(|c| c.step(&x)))?;
        Ok(arr1(py, u.as_slice()))
    }

    /// Report of the last :meth:`step`, or None (before the first step or after :meth:`reset`).
    #[getter]
    fn last_step(&self, py: Python<'_>) -> PyResult<Option<PyStepInfo>> {
        let rep = py.detach(|| self.with_inner(|c| Ok(c.last_step().copied())))?;
        Ok(rep.map(|r| PyStepInfo::new(py, &r)))
    }

    /// Forget the warm start: the next :meth:`step` solves cold.
    fn reset(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| {
            self.with_inner(|c| {
                c.reset();
                Ok(())
            })
        })
    }

    /// The constants of (21): ``r``, ``q``, ``beta_min = q / r``, ``q_any_target``,
    /// ``beta_min_any_target`` and ``beta_satisfies_theorem`` (``beta >= beta_min``).
    fn constants<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        constants_dict(py, &self.constants, Some(self.ocp.spec().beta))
    }

    /// The stage cost ``l(x, u)`` of (8), or ``l_phi(x, u)`` if ``terminal``.
    #[pyo3(signature = (x, u, terminal = false))]
    fn stage_cost(
        &self,
        x: &Bound<'_, PyAny>,
        u: &Bound<'_, PyAny>,
        terminal: bool,
    ) -> PyResult<f64> {
        let x = state_arg(x, "x")?;
        let u = input_arg(u, "u")?;
        let kind = if terminal {
            StageKind::Terminal
        } else {
            StageKind::Regular
        };
        let v = guarded(|| Ok(self.ocp.cost().value(&x, &u, kind)))?;
        Ok(finite_result([v], "x, u")?[0])
    }

    /// Cost of (18) and largest constraint violation of the input sequence ``u_seq``
    /// (shape (N+4, 2)) applied from ``x0`` (rollout with the exact model).
    fn evaluate(&self, x0: &Bound<'_, PyAny>, u_seq: &Bound<'_, PyAny>) -> PyResult<(f64, f64)> {
        let x0 = state_arg(x0, "x0")?;
        let (shape, data) = float_array(u_seq, "u_seq")?;
        let m = self.ocp.steps();
        if shape != [m, 2] {
            return Err(invalid(
                "u_seq",
                format!(
                    "expected shape (N + 4, 2) = ({m}, 2), got {}",
                    shape_str(&shape)
                ),
            ));
        }
        let inputs: Vec<Input> = data
            .chunks_exact(2)
            .map(|c| Input::new(c[0], c[1]))
            .collect();
        let (e, _) = guarded(|| {
            self.ocp
                .evaluate(&x0, &inputs)
                .map_err(|e| rename(e, &[("inputs", "u_seq")]))
        })?;
        Ok((e.cost, e.max_violation))
    }

    fn __repr__(&self) -> String {
        let s = self.ocp.spec();
        format!(
            "Controller(horizon={}, dt={:?}, eta={:?}, beta={:?}, target=[{:?}, {:?}, {:?}], \
             hessian={:?})",
            s.horizon,
            s.dt,
            s.eta,
            s.beta,
            s.target[0],
            s.target[1],
            s.target[2],
            hessian_str(self.settings.sqp.hessian)
        )
    }
}

// ---------------------------------------------------------------------------------------------
// functions

/// Closed-loop simulation (20) of ``ctrl`` from ``x0`` for ``steps`` steps with the exact model.
/// Resets the controller's warm start first. Releases the GIL.
///
/// ``steps`` must lie in ``0 ..= 10_000_000`` (``MAX_SIMULATION_STEPS``; storage grows with the
/// steps done). When a step fails, the loop stops and the exception (``TmpcError`` for a rejected
/// state, ``SolverError``, or ``KeyboardInterrupt`` on Ctrl-C, which is checked about every 20 ms
/// when called from the main thread) carries the loop done so far: ``e.closed_loop`` (a
/// :class:`ClosedLoop` of the states ``x_0 .. x_k`` and the inputs before step ``k``) and
/// ``e.step`` (``k``, the step that failed; 0 when ``x0`` itself is rejected). Bad arguments
/// (``x0`` not a state, ``steps`` out of range) raise before the loop, without these attributes.
#[pyfunction]
#[pyo3(signature = (ctrl, x0, steps = BigInt(Ok(60))), text_signature = "(ctrl, x0, steps=60)")]
fn simulate(
    py: Python<'_>,
    ctrl: &Bound<'_, PyController>,
    x0: &Bound<'_, PyAny>,
    steps: BigInt,
) -> PyResult<PyClosedLoop> {
    let x0 = state_arg(x0, "x0")?;
    let steps = steps.get("steps", 0, crate::MAX_SIMULATION_STEPS as i64)? as usize;
    let c = ctrl.get();
    // the exception a signal handler raised (KeyboardInterrupt for Ctrl-C)
    let mut signalled: Option<PyErr> = None;
    let out = py.detach(|| -> PyResult<_> {
        let mut guard = c.lock()?;
        let mut last_check = Instant::now();
        let mut interrupt = |_k: usize| -> bool {
            if last_check.elapsed() < SIGNAL_CHECK_PERIOD {
                return false;
            }
            last_check = Instant::now();
            match Python::attach(|py| py.check_signals()) {
                Ok(()) => false,
                Err(e) => {
                    signalled = Some(e);
                    true
                }
            }
        };
        let r = catch_unwind(AssertUnwindSafe(|| {
            crate::simulate_with(&mut guard, &x0, steps, &mut interrupt)
        }));
        if r.is_err() {
            // a panic may have left the warm start half-updated
            guard.reset();
        }
        Ok(r.map_err(|p| panic_message(p.as_ref())))
    })?;
    match out {
        Ok(Ok(cl)) => Ok(PyClosedLoop::new(py, &cl)),
        Ok(Err(e)) => {
            let err = match (e.error, signalled) {
                (Error::Interrupted, Some(sig)) => sig,
                (other, _) => to_py_err(other),
            };
            let value = err.value(py);
            // setting attributes on an exception instance cannot fail for these types
            let _ = value.setattr("closed_loop", PyClosedLoop::new(py, &e.partial));
            let _ = value.setattr("step", e.step);
            Err(err)
        }
        Err(msg) => Err(internal_error(&msg)),
    }
}

/// (6)/(7): the state ``xi(t, x, u)`` reached after time ``t`` from ``x`` under the constant
/// input ``u``; shape (3,).
#[pyfunction]
#[pyo3(signature = (t, x, u))]
fn xi<'py>(
    py: Python<'py>,
    t: f64,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let t = finite_arg(t, "t")?;
    let x = state_arg(x, "x")?;
    let u = input_arg(u, "u")?;
    let v = guarded(|| Ok(crate::xi(t, &x, &u)))?;
    let v = finite_result([v[0], v[1], v[2]], "t, x, u")?;
    Ok(arr1(py, &v))
}

/// The exact discrete-time model ``f(x, u) = xi(dt, x, u)``; shape (3,).
#[pyfunction]
#[pyo3(signature = (x, u, dt))]
fn discretize<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    dt: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = state_arg(x, "x")?;
    let u = input_arg(u, "u")?;
    let v = guarded(|| Ok(Discretization::new(dt)?.f(&x, &u)))?;
    let v = finite_result([v[0], v[1], v[2]], "x, u, dt")?;
    Ok(arr1(py, &v))
}

/// (12): the auxiliary point ``g(x, u)`` of Lemma 1; shape (2,). Needs ``|dt u2 / 2| < pi/2``.
#[pyfunction]
#[pyo3(signature = (x, u, dt))]
fn aux_point<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    dt: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let x = state_arg(x, "x")?;
    let u = input_arg(u, "u")?;
    let g = guarded(|| crate::aux_point(dt, &x, &u))?;
    let g = finite_result([g[0], g[1]], "x, u, dt")?;
    Ok(arr1(py, &g))
}

/// The stage cost ``l(x, u)`` of (8) (exactly integrated), or ``l_phi(x, u) = l(x, u) +
/// beta dt ||u||_R^2`` if ``terminal``.
#[pyfunction]
#[pyo3(signature = (x, u, *, dt, Q, R, target, beta = 1.0, terminal = false))]
fn stage_cost(
    x: &Bound<'_, PyAny>,
    u: &Bound<'_, PyAny>,
    dt: f64,
    Q: &Bound<'_, PyAny>,
    R: &Bound<'_, PyAny>,
    target: &Bound<'_, PyAny>,
    beta: f64,
    terminal: bool,
) -> PyResult<f64> {
    let x = state_arg(x, "x")?;
    let u = input_arg(u, "u")?;
    let q = matrix_arg::<3, 3>(Q, "Q")?;
    let r = matrix_arg::<2, 2>(R, "R")?;
    let target = state_arg(target, "target")?;
    let kind = if terminal {
        StageKind::Terminal
    } else {
        StageKind::Regular
    };
    let v = guarded(|| Ok(StageCost::new(q, r, dt, beta, target)?.value(&x, &u, kind)))?;
    Ok(finite_result([v], "x, u, dt, Q, R, target, beta")?[0])
}

/// Every admissible four-step terminal maneuver of Lemma 2 from ``x`` to ``target``: a list of
/// dicts with ``u`` (4, 2), ``x`` (5, 3), ``direction`` (``"forward"``/``"backward"``),
/// ``split`` (``"first_rotation"``, ``"last_rotation"`` or ``"drive"``) and ``heading`` (the
/// driving heading ``gamma_j``), ordered by total turning.
#[pyfunction]
#[pyo3(signature = (x, *, target, dt, eta, workspace))]
fn maneuvers<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    target: &Bound<'py, PyAny>,
    dt: f64,
    eta: f64,
    workspace: PyRef<'py, PyWorkspace>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let x = state_arg(x, "x")?;
    let target = state_arg(target, "target")?;
    let ms = guarded(|| {
        let d = TurnRateSet::new(eta, dt)?;
        core_maneuvers(&x, &target, dt, &d, &workspace.inner)
            .map_err(|e| rename(e, &[("x_tilde", "x")]))
    })?;
    ms.iter().map(|m| maneuver_dict(py, m)).collect()
}

/// The constants ``r``, ``q`` of (21), ``beta_min = q / r``, and ``q_any_target``,
/// ``beta_min_any_target`` (the worst case over all targets in C).
#[pyfunction]
#[pyo3(signature = (robot, workspace, target, Q, R))]
fn constants<'py>(
    py: Python<'py>,
    robot: PyRef<'py, PyRobot>,
    workspace: PyRef<'py, PyWorkspace>,
    target: &Bound<'py, PyAny>,
    Q: &Bound<'py, PyAny>,
    R: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let target = state_arg(target, "target")?;
    let q = matrix_arg::<3, 3>(Q, "Q")?;
    let r = matrix_arg::<2, 2>(R, "R")?;
    let k = guarded(|| core_constants(&robot.inner, &workspace.inner, &target, &q, &r))?;
    constants_dict(py, &k, None)
}

/// The parameters of a named setup, defined once in the Rust core (``OcpSpec::paper`` and
/// ``OcpSpec::pentagon``): ``"paper"`` is Section VI of the paper (d = b = 0.1 m,
/// omega_max = 5 rad/s, dt = 0.5 s, C = [-2, 2]^2, x* = (1.5, 1.5, 0), eta = 0.75,
/// Q = diag(1, 1, 0.2), R = diag(1.5, 0.5), beta = 10); ``"pentagon"`` is the studies' second
/// setup (d = 0.15 m, b = 0.3 m, omega_max = 8 rad/s, dt = 0.3 s, eta = 0.6, a convex pentagon,
/// x* = (0.5, 0.5, pi/4), Q = diag(1, 2, 0.3), R = diag(1, 0.2), beta = 20).
///
/// Returns a dict with ``wheel_diameter``, ``track_width``, ``omega_max`` (floats),
/// ``vertices`` (``(n, 2)``, counter-clockwise), ``target`` (``(3,)``), ``dt``, ``eta``,
/// ``beta`` (floats), ``Q`` (``(3, 3)``) and ``R`` (``(2, 2)``): the keyword arguments of
/// :class:`Robot` and :class:`Controller`.
#[pyfunction]
fn setup<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let spec = match name {
        "paper" => OcpSpec::paper(1),
        "pentagon" => OcpSpec::pentagon(1),
        other => {
            return Err(invalid(
                "name",
                format!("unknown setup {other:?} (known: \"paper\", \"pentagon\")"),
            ))
        }
    };
    let d = PyDict::new(py);
    d.set_item("wheel_diameter", spec.robot.wheel_diameter())?;
    d.set_item("track_width", spec.robot.track_width())?;
    d.set_item("omega_max", spec.robot.omega_max())?;
    let v = spec.workspace.vertices();
    d.set_item(
        "vertices",
        rows_to_array(py, v.iter().map(|p| [p[0], p[1]])),
    )?;
    d.set_item("target", arr1(py, spec.target.as_slice()))?;
    d.set_item("dt", spec.dt)?;
    d.set_item("eta", spec.eta)?;
    d.set_item("beta", spec.beta)?;
    d.set_item("Q", matrix_array(py, &spec.q))?;
    d.set_item("R", matrix_array(py, &spec.r))?;
    Ok(d)
}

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
