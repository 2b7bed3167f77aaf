//! Python bindings (`tmpc._core`), compiled only with the `python` cargo feature.
//!
//! Thin wrappers: every entry point converts its arguments (any array-like of floats, shape and
//! finiteness checked here with an error naming the argument), calls the Rust core inside
//! [`guarded`] (so a panic becomes `SolverError("internal error: ...")` and never reaches
//! Python), and returns new float64 NumPy arrays (the array attributes of the result objects
//! `Solution`, `StepInfo`, `ClosedLoop` are created once, when the result is built). Solves, steps and simulations release the GIL
//! (`py.detach`), so controllers can run in parallel threads.
//!
//! Errors: [`crate::Error::InvalidArgument`] and [`crate::Error::OutsideSet`] become `TmpcError`
//! (a `ValueError`), [`crate::Error::NoAdmissibleInput`] becomes `SolverError` (a
//! `RuntimeError`). A solver that does not converge is a status, not an exception.

// PyO3's generated code and the paper's names (`Q`, `R`, `A`) trip these lints.
#![allow(non_snake_case)]
#![allow(clippy::too_many_arguments)]

use crate::{
    constants as core_constants, maneuvers as core_maneuvers, simulate as core_simulate,
    ClosedLoop, Constants, Controller, ControllerSettings, Direction, Discretization, Error,
    HessianMode, Input, Maneuver, Ocp, OcpSpec, Robot, Solution, Split, StageCost, StageKind,
    State, StepPath, StepReport, TurnRateSet, Workspace,
};
use nalgebra::{SMatrix, Vector2};
use numpy::ndarray::{Array1, Array2};
use numpy::prelude::*;
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLikeDyn, PyUntypedArray};
use pyo3::create_exception;
use pyo3::exceptions::{PyOverflowError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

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
        Err(msg) => Err(SolverError::new_err(format!(
            "internal error: {msg} (please report this bug)"
        ))),
    }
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

/// Any array-like of real numbers as an owned float64 array, with its shape; finite entries.
fn float_array(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    if let Ok(arr) = obj.cast::<PyUntypedArray>() {
        let kind = arr.dtype().kind();
        if !matches!(kind, b'f' | b'i' | b'u' | b'b') {
            return Err(invalid(
                name,
                format!(
                    "expected an array of real numbers, got dtype {}",
                    arr.dtype()
                ),
            ));
        }
    }
    let a: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj.extract().map_err(|e| {
        invalid(
            name,
            format!("expected an array-like of real numbers ({e})"),
        )
    })?;
    let view = a.as_array();
    let shape = view.shape().to_vec();
    let data: Vec<f64> = view.iter().copied().collect(); // row-major (logical) order
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(invalid(
            name,
            format!("entry {i} (row-major) is not finite ({})", data[i]),
        ));
    }
    Ok((shape, data))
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
/// limit ``omega_max`` [rad/s], as in (2) and (4). Immutable.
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

/// Convex, compact workspace ``C = {p : a_i . p <= b_i}`` with unit outward normals and its
/// vertices (counter-clockwise). Build it with :meth:`box`, :meth:`polygon` or
/// :meth:`from_halfspaces`. Immutable.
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
        let v = points_arg(vertices, "vertices")?;
        let inner = guarded(|| Workspace::polygon(&v))?;
        Ok(Self { inner })
    }

    /// The polygon ``{p : A p <= b}`` from half-spaces, ``A`` of shape (m, 2), ``b`` of shape
    /// (m,); it must be bounded and have positive area.
    #[staticmethod]
    #[pyo3(signature = (A, b))]
    fn from_halfspaces(A: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<Self> {
        let a = points_arg(A, "A")?;
        let b = vector_arg(b, "b")?;
        let inner =
            guarded(|| Workspace::from_halfspaces(&a, &b).map_err(|e| rename(e, &[("a", "A")])))?;
        Ok(Self { inner })
    }

    /// Vertices, counter-clockwise, shape (n, 2).
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        rows_to_array(py, self.inner.vertices().iter().map(|v| [v[0], v[1]]))
    }

    /// Unit outward normals ``a_i``, shape (n, 2); row ``i`` belongs to the edge from vertex
    /// ``i`` to vertex ``i + 1``.
    #[getter]
    fn normals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        rows_to_array(py, self.inner.normals().iter().map(|v| [v[0], v[1]]))
    }

    /// Offsets ``b_i`` (with unit normals, so ``a_i . p - b_i`` is a signed distance), shape (n,).
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, self.inner.offsets())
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

/// Result of :meth:`Controller.solve`: a cold multistart solve of OCP (18).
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
            u: inputs_array(py, &s.inputs).unbind(),
            x: states_array(py, &s.states).unbind(),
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
}

/// What the last :meth:`Controller.step` did.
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
    /// Whether ``beta >= q / r`` (Lemma 5, Theorem 6).
    beta_satisfies_theorem: bool,
}

impl PyStepInfo {
    fn new(py: Python<'_>, r: &StepReport) -> Self {
        Self {
            u: arr1(py, r.input.as_slice()).unbind(),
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
}

/// Result of :func:`simulate`: the closed loop ``x_{k+1} = f(x_k, mu(x_k))`` (20) over K steps.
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
    /// States of the prediction at ``k = 0``, shape (N+5, 3).
    predicted_x: Py<PyArray2<f64>>,
    /// Inputs of the prediction at ``k = 0``, shape (N+4, 2).
    predicted_u: Py<PyArray2<f64>>,
}

impl PyClosedLoop {
    fn new(py: Python<'_>, cl: &ClosedLoop) -> Self {
        let v1 = |v: &[f64]| Array1::from(v.to_vec()).into_pyarray(py).unbind();
        Self {
            x: states_array(py, &cl.states).unbind(),
            u: inputs_array(py, &cl.inputs).unbind(),
            value: v1(&cl.values),
            stage_cost: v1(&cl.stage_costs),
            decrease_margin: v1(&cl.decrease_margins),
            wheel_speeds: rows_to_array(py, cl.wheel_speeds.iter().copied()).unbind(),
            fallbacks: cl.fallbacks(),
            paths: cl.paths.iter().map(|p| p.as_str().to_string()).collect(),
            solve_time: v1(&cl
                .solve_times
                .iter()
                .map(Duration::as_secs_f64)
                .collect::<Vec<_>>()),
            max_violation: cl.max_violation,
            predicted_x: states_array(py, &cl.predicted_states).unbind(),
            predicted_u: inputs_array(py, &cl.predicted_inputs).unbind(),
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
}

// ---------------------------------------------------------------------------------------------
// Controller

/// The tailored MPC controller: OCP (18), its SQP solver and the feedback law (19) with warm
/// start and certified fallback.
#[pyclass(module = "tmpc._core", name = "Controller", frozen)]
pub struct PyController {
    /// The stateful controller; locked (with the GIL released) by every call that uses it.
    inner: Mutex<Controller>,
    /// An immutable copy of the OCP for the read-only queries.
    ocp: Ocp,
    settings: ControllerSettings,
    constants: Constants,
}

impl PyController {
    /// Lock the controller and run `f` guarded. Call without the GIL: the lock may be held by
    /// a solve in another thread. After a panic the warm start is dropped.
    fn with_inner<T>(&self, f: impl FnOnce(&mut Controller) -> crate::Result<T>) -> PyResult<T> {
        let mut guard: MutexGuard<'_, Controller> =
            self.inner.lock().unwrap_or_else(|e| e.into_inner());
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
        qp_failure_period = BigInt(Ok(0))
    ), text_signature = "(robot, workspace, target, dt, horizon, eta, Q, R, beta, *, \
        normalize_heading=True, max_iterations=100, kkt_tolerance=1e-08, time_budget=None, \
        hessian='exact_augmented', multistart_threads=1, qp_failure_period=0)")]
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
        let time_budget = match time_budget {
            None => None,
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
            ..ControllerSettings::default()
        };
        settings.sqp.max_iterations = max_iterations;
        settings.sqp.kkt_tolerance = kkt_tolerance;
        settings.sqp.time_budget = time_budget;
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
            ocp,
            settings,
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
    /// Target ``x*``, shape (3,).
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, self.ocp.target().as_slice())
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
    /// State weight ``Q``, shape (3, 3).
    #[getter]
    fn Q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_array(py, &self.ocp.spec().q)
    }
    /// Input weight ``R``, shape (2, 2).
    #[getter]
    fn R<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_array(py, &self.ocp.spec().r)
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
#[pyfunction]
#[pyo3(signature = (ctrl, x0, steps = BigInt(Ok(60))), text_signature = "(ctrl, x0, steps=60)")]
fn simulate(
    py: Python<'_>,
    ctrl: &Bound<'_, PyController>,
    x0: &Bound<'_, PyAny>,
    steps: BigInt,
) -> PyResult<PyClosedLoop> {
    let x0 = state_arg(x0, "x0")?;
    let steps = steps.get("steps", 0, i64::MAX)? as usize;
    let c = ctrl.get();
    let cl = py.detach(|| {
        c.with_inner(|inner| {
            // the core names a rejected start `x0` and a rejected later state `x_k`
            core_simulate(inner, &x0, steps)
        })
    })?;
    Ok(PyClosedLoop::new(py, &cl))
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
    Ok(())
}
