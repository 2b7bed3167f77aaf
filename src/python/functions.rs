//! Module functions: `simulate`, the model functions and the named setups.

use super::*;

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
pub(super) fn simulate(
    py: Python<'_>,
    ctrl: &Bound<'_, PyAny>,
    x0: &Bound<'_, PyAny>,
    steps: BigInt,
) -> PyResult<Py<PyAny>> {
    let x0 = state_arg(x0, "x0")?;
    let steps = steps.get("steps", 0, crate::MAX_SIMULATION_STEPS as i64)? as usize;
    // a Navigator runs its phases (tmpc::simulate_navigator)
    #[cfg(feature = "navigation")]
    if let Ok(nav) = ctrl.cast::<PyNavigator>() {
        return Ok(nav
            .get()
            .simulate(py, &x0, steps)?
            .into_pyobject(py)?
            .into_any()
            .unbind());
    }
    let ctrl = ctrl.cast::<PyController>().map_err(|_| {
        PyTypeError::new_err(format!(
            "argument 'ctrl': expected a Controller or a Navigator, got {}",
            type_name(ctrl)
        ))
    })?;
    let c = ctrl.get();
    let mut check = SignalCheck::new();
    let out = py.detach(|| -> PyResult<_> {
        let mut guard = c.lock()?;
        let mut interrupt = |_k: usize| check.interrupted();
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
        Ok(Ok(cl)) => Ok(PyClosedLoop::new(py, &cl)
            .into_pyobject(py)?
            .into_any()
            .unbind()),
        Ok(Err(e)) => {
            let err = match (e.error, check.signalled) {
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
pub(super) fn xi<'py>(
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
pub(super) fn discretize<'py>(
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
pub(super) fn aux_point<'py>(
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
pub(super) fn stage_cost(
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
pub(super) fn maneuvers<'py>(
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
/// ``beta_min_any_target`` (the worst case over all targets in C). For a robot with a
/// footprint, X of (3) is ``workspace.shrink(robot.radius)``, as in the controller, so this
/// equals :meth:`Controller.constants` (without ``beta_satisfies_theorem``).
#[pyfunction]
#[pyo3(signature = (robot, workspace, target, Q, R))]
pub(super) fn constants<'py>(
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
pub(super) fn setup<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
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
