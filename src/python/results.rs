//! The result objects `Solution`, `StepInfo` and `ClosedLoop`.

use super::*;

/// Result of :meth:`Controller.solve`: a cold multistart solve of OCP (18). Immutable (its arrays
/// are read-only); pickles and copies.
#[pyclass(module = "tmpc._core", name = "Solution", frozen, get_all)]
pub struct PySolution {
    /// ``V_N(x0)``: cost of the returned sequence.
    pub(super) cost: f64,
    /// Optimal inputs, shape (N+4, 2).
    pub(super) u: Py<PyArray2<f64>>,
    /// Their rollout with the exact model, shape (N+5, 3), headings in the caller's frame.
    pub(super) x: Py<PyArray2<f64>>,
    /// SQP status of the run that produced the sequence (``"converged"``, ``"iteration_limit"``,
    /// ``"time_limit"``, ``"infeasible_subproblem"``, ``"numerical_failure"``), or
    /// ``"initial_guess"`` when no run improved on the best (feasible) initial guess.
    pub(super) status: String,
    /// SQP iterations of that run.
    pub(super) iterations: usize,
    /// SQP iterations over all starts.
    pub(super) total_iterations: usize,
    /// QP (Clarabel) iterations of that run.
    pub(super) qp_iterations: usize,
    /// Scaled KKT residual of that run.
    pub(super) kkt_residual: f64,
    /// Largest constraint violation of the rollout of ``u``.
    pub(super) max_violation: f64,
    /// Wall time of the whole multistart [s].
    pub(super) solve_time: f64,
    /// Number of starts tried.
    pub(super) starts: usize,
    /// Number of starts whose SQP converged.
    pub(super) converged_starts: usize,
    /// Heading shift ``2 pi j`` of Remark 3 applied to the start.
    pub(super) heading_shift: f64,
}

impl PySolution {
    pub(super) fn new(py: Python<'_>, s: &Solution) -> Self {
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
    pub(super) u: Py<PyArray1<f64>>,
    /// Cost of the applied sequence: the value ``V_N(x)`` the controller certifies.
    pub(super) value: f64,
    /// Cost of the certified candidate (shifted sequence or guess (24)).
    pub(super) candidate_cost: f64,
    /// Which sequence was applied: ``"sqp"``, ``"fallback"`` or ``"cold"``.
    pub(super) path: String,
    /// ``path == "fallback"``.
    pub(super) fallback: bool,
    /// Whether the measured state was the one predicted at the previous step.
    pub(super) nominal: bool,
    /// Status of this step's SQP run.
    pub(super) status: String,
    /// SQP iterations of this step.
    pub(super) iterations: usize,
    /// QP (Clarabel) iterations of this step.
    pub(super) qp_iterations: usize,
    /// Whether this step's SQP run converged by the feasibility correction: stationary to
    /// tolerance and off only by the defects of its last step, its inputs rolled out and its
    /// terminal inputs put back on ``x*`` instead of one more QP.
    pub(super) feasibility_corrected: bool,
    /// Scaled KKT residual of this step's SQP run.
    pub(super) kkt_residual: f64,
    /// Largest constraint violation of the applied sequence (rollout).
    pub(super) max_violation: f64,
    /// Wall time of the step inside Rust [s].
    pub(super) solve_time: f64,
    /// Heading shift ``2 pi j`` of Remark 3.
    pub(super) heading_shift: f64,
    /// Max-norm distance by which the measured state was moved onto X∩E before planning: 0
    /// for a state in X∩E (up to ``SET_TOL``), at most :attr:`Controller.state_tolerance`.
    pub(super) projection: f64,
    /// Whether ``beta >= q / r`` (Lemma 5, Theorem 6).
    pub(super) beta_satisfies_theorem: bool,
}

impl PyStepInfo {
    pub(super) fn new(py: Python<'_>, r: &StepReport) -> Self {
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
            feasibility_corrected: r.sqp.feasibility_corrected,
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
        d.set_item("feasibility_corrected", self.feasibility_corrected)?;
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
            feasibility_corrected: field(state, "feasibility_corrected")?.extract()?,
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
    pub(super) x: Py<PyArray2<f64>>,
    /// Applied inputs ``u_0 .. u_{K-1}``, shape (K, 2).
    pub(super) u: Py<PyArray2<f64>>,
    /// ``V_N(x_k)`` for ``k = 0 .. K``, shape (K+1,).
    pub(super) value: Py<PyArray1<f64>>,
    /// ``l(x_k, u_k)`` of (8), shape (K,).
    pub(super) stage_cost: Py<PyArray1<f64>>,
    /// ``V_N(x_k) - l(x_k, u_k) - V_N(x_{k+1})``, non-negative when (25) holds; shape (K,).
    pub(super) decrease_margin: Py<PyArray1<f64>>,
    /// Wheel speeds ``(omega_1, omega_2)`` of (2) of the applied inputs, shape (K, 2).
    pub(super) wheel_speeds: Py<PyArray2<f64>>,
    /// Number of steps that applied the certified fallback.
    pub(super) fallbacks: usize,
    /// Which sequence each step applied (``"cold"``, ``"sqp"``, ``"fallback"``), length K.
    pub(super) paths: Vec<String>,
    /// Wall time of each step inside Rust [s], shape (K,).
    pub(super) solve_time: Py<PyArray1<f64>>,
    /// Largest continuous-time violation of C, E, U and D along the loop (dense sampling); for
    /// C it is how far the robot's footprint disk reaches out of the room C [m] (0 for a point
    /// robot inside C).
    pub(super) max_violation: f64,
    /// States of the prediction at ``k = 0``, shape (N+5, 3) (no rows if step 0 failed).
    pub(super) predicted_x: Py<PyArray2<f64>>,
    /// Inputs of the prediction at ``k = 0``, shape (N+4, 2) (no rows if step 0 failed).
    pub(super) predicted_u: Py<PyArray2<f64>>,
}

impl PyClosedLoop {
    pub(super) fn new(py: Python<'_>, cl: &ClosedLoop) -> Self {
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
