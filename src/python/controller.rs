//! `Controller`: the core controller behind a lock that knows its owner (threads, signal
//! handlers, `fork()`).

use super::*;

/// The tailored MPC controller: OCP (18), its SQP solver and the feedback law (19) with warm
/// start and certified fallback.
///
/// Units: the state ``x = (x1, x2, x3)`` is the pose of the midpoint of the wheel axle,
/// ``x1``, ``x2`` in m and the heading ``x3`` in rad counter-clockwise from the x1 axis; the
/// input ``u = (u1, u2)`` is the forward speed in m/s and the turn rate in rad/s (ROS:
/// ``linear.x`` and ``angular.z`` of a Twist); ``dt`` is in s.
///
/// Parameters (docs/guide.md has a worked example):
///
/// * ``dt``: the control period [s] at which :meth:`step` is called (0.05 to 0.5 s).
/// * ``horizon`` ``N``: steps with the stage cost; 1 to 10 is the intended range (longer is
///   cheaper in closed loop, slower to solve). OCP (18) has ``N + 4`` steps.
/// * ``eta`` in ``[0.5, 1)``: the four terminal steps turn at most ``eta pi / dt`` (D of
///   (11)), i.e. ``eta pi`` rad per step (Lemma 2 needs a quarter turn: ``eta >= 0.5``).
///   The point g of (12) lies ``(dt u1 / 2) tan(dt u2 / 2) / (dt u2 / 2)`` ahead, which
///   grows without bound as ``eta`` nears 1, so a large ``eta`` makes ``g`` in C restrictive
///   near walls; 0.6 to 0.75 is a good start.
/// * ``Q`` (3x3 SPD): weight of the pose error (m², m², rad²); ``R`` (2x2 SPD): weight of the
///   input ((m/s)², (rad/s)²); a larger ``R`` gives slower, smoother motion.
/// * ``beta`` > 0: extra weight of the terminal steps' inputs (``l_phi``). Theorem 6 (the
///   value decrease (25), hence convergence) is proven for ``beta >= q / r`` of (21);
///   ``beta="auto"`` uses ``1.01 q / r`` (reported by :attr:`beta`, and
///   ``constants()["beta_satisfies_theorem"]`` is then True). Smaller values (the paper uses
///   10) often work, are checked along every simulated loop, but carry no proof.
///
/// Pickles and copies: the copy is a new controller built from the same arguments and settings,
/// with a cold warm start.
#[pyclass(module = "tmpc._core", name = "Controller", frozen)]
pub struct PyController {
    /// The stateful controller; locked (with the GIL released) by every call that uses it.
    pub(super) inner: Mutex<Controller>,
    /// Process id of the process whose thread holds `inner` (0: not held). Set right after
    /// locking and cleared right before unlocking: after a `fork()`, a lock held by a thread of
    /// the parent (which does not exist in the child) is recognized instead of waited for.
    pub(super) owner: AtomicU32,
    /// An immutable copy of the OCP for the read-only queries.
    pub(super) ocp: Ocp,
    pub(super) settings: ControllerSettings,
    /// `time_budget` as given (seconds), for pickling.
    pub(super) time_budget: Option<f64>,
    pub(super) constants: Constants,
}

thread_local! {
    /// The controllers (by address) whose lock this thread holds.
    static HELD: RefCell<Vec<usize>> = const { RefCell::new(Vec::new()) };
}

/// The locked controller (see [`PyController::lock`]).
pub(super) struct Locked<'a> {
    pub(super) guard: MutexGuard<'a, Controller>,
    pub(super) owner: &'a AtomicU32,
    pub(super) key: usize,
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
pub(super) const UNOWNED_LOCK_PATIENCE: Duration = Duration::from_secs(1);

/// How often a long simulation checks for Ctrl-C (and other signals) [wall time].
pub(super) const SIGNAL_CHECK_PERIOD: Duration = Duration::from_millis(20);

/// The signal check of a loop that runs without the GIL (`simulate`): at most every
/// [`SIGNAL_CHECK_PERIOD`] it takes the GIL and runs the signal handlers; the exception one
/// raised (KeyboardInterrupt for Ctrl-C) is kept in `signalled` and stops the loop.
pub(super) struct SignalCheck {
    last: Instant,
    pub(super) signalled: Option<PyErr>,
}

impl SignalCheck {
    pub(super) fn new() -> Self {
        Self {
            last: Instant::now(),
            signalled: None,
        }
    }

    /// Whether the loop must stop (a signal handler raised).
    pub(super) fn interrupted(&mut self) -> bool {
        if self.last.elapsed() < SIGNAL_CHECK_PERIOD {
            return false;
        }
        self.last = Instant::now();
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => false,
            Err(e) => {
                self.signalled = Some(e);
                true
            }
        }
    }
}

pub(super) fn reentrant_error() -> PyErr {
    SolverError::new_err(
        "the controller is already in use by this thread: a signal handler called it during \
         simulate (it would wait for itself forever); use it after simulate returns",
    )
}

pub(super) fn forked_error() -> PyErr {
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
    pub(super) fn lock<'a>(&'a self) -> PyResult<Locked<'a>> {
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
    pub(super) fn with_inner<T>(
        &self,
        f: impl FnOnce(&mut Controller) -> crate::Result<T>,
    ) -> PyResult<T> {
        let mut guard = self.lock()?;
        let out = catch(|| f(&mut guard));
        if out.is_err() {
            // a panic may have left the warm start half-updated
            guard.reset();
        }
        finish(out)
    }
}

pub(super) fn parse_hessian(h: &str) -> PyResult<HessianMode> {
    HESSIAN_NAMES
        .iter()
        .find(|(_, s)| *s == h)
        .map(|(m, _)| *m)
        .ok_or_else(|| {
            let names: Vec<String> = HESSIAN_NAMES
                .iter()
                .map(|(_, s)| format!("{s:?}"))
                .collect();
            invalid(
                "hessian",
                format!("must be one of {}, got {h:?}", names.join(", ")),
            )
        })
}

/// The inputs and states of a plan, as arrays.
type PlanArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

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
        accept_tolerance = ControllerSettings::default().accept_tolerance,
        real_time = false
    ), text_signature = "(robot, workspace, target, dt, horizon, eta, Q, R, beta, *, \
        normalize_heading=True, max_iterations=100, kkt_tolerance=1e-08, time_budget=None, \
        hessian='exact_augmented', multistart_threads=1, qp_failure_period=0, \
        state_tolerance=1e-06, nominal_tolerance=1e-08, accept_tolerance=1e-07, \
        real_time=False)")]
    fn new(
        robot: PyRef<'_, PyRobot>,
        workspace: PyRef<'_, PyWorkspace>,
        target: &Bound<'_, PyAny>,
        dt: f64,
        horizon: BigInt,
        eta: f64,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        beta: &Bound<'_, PyAny>,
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
        real_time: bool,
    ) -> PyResult<Self> {
        let target = state_arg(target, "target")?;
        let q = matrix_arg::<3, 3>(Q, "Q")?;
        let r = matrix_arg::<2, 2>(R, "R")?;
        // beta: a number, or "auto" for 1.01 q/r (tmpc::auto_beta), computed below
        let auto = match beta.cast::<PyString>() {
            Ok(s) if s.to_cow()? == "auto" => true,
            Ok(s) => {
                return Err(invalid(
                    "beta",
                    format!("must be a number or \"auto\", got {:?}", s.to_cow()?),
                ))
            }
            Err(_) => false,
        };
        let beta: f64 = if auto {
            1.0 // replaced by auto_beta
        } else {
            beta.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "argument 'beta': must be a real number or \"auto\", not {}",
                    beta.get_type()
                        .name()
                        .map(|n| n.to_string())
                        .unwrap_or_default()
                ))
            })?
        };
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
            real_time,
            ..ControllerSettings::default()
        };
        settings.sqp.max_iterations = max_iterations;
        settings.sqp.kkt_tolerance = kkt_tolerance;
        settings.sqp.time_budget = budget;
        settings.sqp.hessian = parse_hessian(hessian)?;
        settings.sqp.faults.qp_failure_period = qp_failure_period;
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
            let spec = if auto { spec.with_auto_beta()? } else { spec };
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
    /// Terminal input weight ``beta`` of ``l_phi`` (for ``beta="auto"``: the computed
    /// ``1.01 q / r``).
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
    /// The workspace C as given (the room: the robot's footprint disk stays inside it).
    #[getter]
    fn workspace(&self) -> PyWorkspace {
        PyWorkspace::new(self.ocp.spec().workspace.clone())
    }
    /// The workspace of the reference point, ``C ⊖ disk = workspace.shrink(robot.radius)``:
    /// the set the constraints of OCP (18) use (C itself for radius 0). Rust:
    /// ``Ocp::workspace``.
    #[getter]
    fn reference_workspace(&self) -> PyResult<PyWorkspace> {
        let r = self.ocp.spec().robot.radius();
        if r > 0.0 {
            Ok(PyWorkspace {
                inner: self.ocp.workspace().clone(),
                origin: Some(Box::new((self.workspace(), r))),
            })
        } else {
            Ok(self.workspace())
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
    /// Certified real-time mode: one QP per warm step, terminal-corrected, applied only when it
    /// passes the acceptance test (else the certified candidate, or where no QP step was taken
    /// and it waits, a cheaper prompt guess).
    #[getter]
    fn real_time(&self) -> bool {
        self.settings.real_time
    }
    /// Fault injection: every ``qp_failure_period``-th QP of a solve is reported as failed
    /// (0: never).
    #[getter]
    fn qp_failure_period(&self) -> usize {
        self.settings.sqp.faults.qp_failure_period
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
        kw.set_item(
            "qp_failure_period",
            self.settings.sqp.faults.qp_failure_period,
        )?;
        kw.set_item("state_tolerance", self.settings.state_tolerance)?;
        kw.set_item("real_time", self.settings.real_time)?;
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

    /// The plan applied at the last :meth:`step`: its ``N + 4`` inputs, shape (N+4, 2), and the
    /// ``N + 5`` states it predicts from the measured state, shape (N+5, 3), in the caller's
    /// heading frame (the heading shift of Remark 3 undone); None before the first step, after
    /// :meth:`reset` or after a failed step. New arrays on every access.
    #[getter]
    fn plan<'py>(&self, py: Python<'py>) -> PyResult<Option<PlanArrays<'py>>> {
        let plan = py.detach(|| {
            self.with_inner(|c| {
                Ok(c.last_step().and_then(|r| {
                    let shift = r.heading_shift;
                    c.plan().map(|(u, x)| {
                        let xs: Vec<State> = x
                            .iter()
                            .map(|p| State::new(p[0], p[1], p[2] + shift))
                            .collect();
                        (u.to_vec(), xs)
                    })
                }))
            })
        })?;
        Ok(plan.map(|(u, x)| (inputs_array(py, &u), states_array(py, &x))))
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
