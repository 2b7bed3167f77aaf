//! `Map`, `Navigator` and `NavigationLoop`: parking among static obstacles.

use super::*;
use crate::{
    simulate_navigator_with, CellKind, Map, NavigationLoop, Navigator, NavigatorReport,
    NavigatorSettings, NavigatorSpec,
};

/// Largest number of obstacles (``MAX_OBSTACLES``), checked before converting them.
fn check_obstacles(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Vec<Vector2<f64>>>> {
    if is_text(obj) {
        return Err(invalid("obstacles", "expected a sequence of (n, 2) arrays"));
    }
    let n = obj.len().map_err(|_| {
        invalid(
            "obstacles",
            format!(
                "expected a sequence of (n, 2) arrays, got {}",
                type_name(obj)
            ),
        )
    })?;
    if n > crate::MAX_OBSTACLES {
        return Err(invalid(
            "obstacles",
            format!(
                "at most {} obstacles are supported, got {n}",
                crate::MAX_OBSTACLES
            ),
        ));
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let o = obj.get_item(i)?;
        check_sides(&o, "obstacles", "vertices")?;
        out.push(points_arg(&o, "obstacles")?);
    }
    Ok(out)
}

/// A room with static obstacles: ``room`` a simple polygon (not necessarily convex; vertices in
/// order, either orientation, shape (n, 2)), ``obstacles`` convex polygons strictly inside it,
/// pairwise disjoint. The free space is the room minus the obstacles. Immutable; pickles.
#[pyclass(module = "tmpc._core", name = "Map", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyMap {
    pub(super) inner: Map,
}

#[pymethods]
impl PyMap {
    #[new]
    #[pyo3(signature = (room, obstacles = None))]
    fn new(room: &Bound<'_, PyAny>, obstacles: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        check_sides(room, "room", "vertices")?;
        let room = points_arg(room, "room")?;
        let obstacles = match obstacles {
            None => Vec::new(),
            Some(o) => check_obstacles(o)?,
        };
        let inner = guarded(|| Map::new(&room, &obstacles))?;
        Ok(Self { inner })
    }

    /// Room vertices (counter-clockwise), shape (n, 2).
    #[getter]
    fn room<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        read_only(points_array(py, self.inner.room()))
    }

    /// Obstacles: a list of vertex arrays (counter-clockwise), each shape (m, 2).
    #[getter]
    fn obstacles<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyArray2<f64>>> {
        self.inner
            .obstacles()
            .iter()
            .map(|o| read_only(points_array(py, o.vertices())))
            .collect()
    }

    /// Whether the point ``p`` (shape (2,)) lies in the free space (closed).
    fn is_free(&self, p: &Bound<'_, PyAny>) -> PyResult<bool> {
        let p = Vector2::from(fixed::<2>(p, "p")?);
        guarded(|| Ok(self.inner.is_free(&p)))
    }

    /// Distance of ``p`` to the nearest wall or obstacle (0 outside the free space); a disk of
    /// radius ``r`` about ``p`` is free iff ``clearance(p) >= r``.
    fn clearance(&self, p: &Bound<'_, PyAny>) -> PyResult<f64> {
        let p = Vector2::from(fixed::<2>(p, "p")?);
        guarded(|| Ok(self.inner.clearance(&p)))
    }

    /// Pickle support: rebuilt by the constructor.
    fn __reduce__<'py>(&self, py: Python<'py>) -> (Bound<'py, PyType>, MapArgs<'py>) {
        (py.get_type::<Self>(), (self.room(py), self.obstacles(py)))
    }

    fn __repr__(&self) -> String {
        format!(
            "Map(room with {} vertices, {} obstacles)",
            self.inner.room().len(),
            self.inner.obstacles().len()
        )
    }
}

/// The constructor arguments of a map (pickling).
type MapArgs<'py> = (Bound<'py, PyArray2<f64>>, Vec<Bound<'py, PyArray2<f64>>>);

/// A cell for Python: polygon, shrunk polygon, kind.
type CellRows = (Vec<Vector2<f64>>, Vec<Vector2<f64>>, String);

fn points_array<'py>(py: Python<'py>, pts: &[Vector2<f64>]) -> Bound<'py, PyArray2<f64>> {
    rows_to_array(py, pts.iter().map(|p| [p[0], p[1]]))
}

/// What the last :meth:`Navigator.step` did (immutable; pickles and copies).
#[pyclass(module = "tmpc._core", name = "NavigatorStepInfo", frozen, get_all)]
pub struct PyNavigatorStepInfo {
    /// The phase controller's :class:`StepInfo` (its ``solve_time`` includes a switch's cold
    /// solve).
    step: Py<PyStepInfo>,
    /// The phase that produced the input (0-based).
    phase: usize,
    /// Number of phases of the route.
    phases: usize,
    /// Whether this step switched to a new phase (its controller solved cold).
    switched: bool,
    /// Wall time of the switch's cold step [s] (0 without a switch).
    switch_time: f64,
    /// Wall time of planning the route and building the controllers [s] (first step only).
    plan_time: f64,
    /// Wall time of the whole step [s].
    total_time: f64,
}

impl PyNavigatorStepInfo {
    fn new(py: Python<'_>, r: &NavigatorReport) -> PyResult<Self> {
        Ok(Self {
            step: Py::new(py, PyStepInfo::new(py, &r.step))?,
            phase: r.phase,
            phases: r.phases,
            switched: r.switched,
            switch_time: r.switch_time.as_secs_f64(),
            plan_time: r.plan_time.as_secs_f64(),
            total_time: r.total_time.as_secs_f64(),
        })
    }
}

#[pymethods]
impl PyNavigatorStepInfo {
    /// The applied input, shape (2,).
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.step.bind(py).getattr("u")
    }

    fn __repr__(&self) -> String {
        format!(
            "NavigatorStepInfo(phase={}/{}, switched={}, total_time={:.3e})",
            self.phase, self.phases, self.switched, self.total_time
        )
    }

    /// Pickle support: rebuilt by :meth:`_from_state` from a dict of the fields.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let d = PyDict::new(py);
        d.set_item("step", self.step.bind(py))?;
        d.set_item("phase", self.phase)?;
        d.set_item("phases", self.phases)?;
        d.set_item("switched", self.switched)?;
        d.set_item("switch_time", self.switch_time)?;
        d.set_item("plan_time", self.plan_time)?;
        d.set_item("total_time", self.total_time)?;
        reduced::<Self>(py, d)
    }

    /// Rebuild from the state of :meth:`__reduce__` (used by pickle and copy).
    #[classmethod]
    fn _from_state(_cls: &Bound<'_, PyType>, state: &Bound<'_, PyDict>) -> PyResult<Self> {
        Ok(Self {
            step: field(state, "step")?.extract()?,
            phase: field(state, "phase")?.extract()?,
            phases: field(state, "phases")?.extract()?,
            switched: field(state, "switched")?.extract()?,
            switch_time: field(state, "switch_time")?.extract()?,
            plan_time: field(state, "plan_time")?.extract()?,
            total_time: field(state, "total_time")?.extract()?,
        })
    }
}

/// Result of :func:`simulate` of a :class:`Navigator` (immutable; pickles and copies).
#[pyclass(module = "tmpc._core", name = "NavigationLoop", frozen, get_all)]
pub struct PyNavigationLoop {
    /// The closed loop (values, stage costs and the dense check ``max_violation`` of the active
    /// phase's OCP; ``solve_time`` the whole step including switches and the plan).
    closed_loop: Py<PyClosedLoop>,
    /// The phase of each step, length K.
    phase: Vec<usize>,
    /// The steps at which a switch happened.
    switch_steps: Vec<usize>,
    /// Wall time of each switch's cold step [s] (same order as ``switch_steps``).
    switch_time: Py<PyArray1<f64>>,
    /// Wall time of planning the route at the first step [s].
    plan_time: f64,
    /// Cell of each phase of the route (indices into :attr:`Navigator.cells`).
    route_cells: Vec<usize>,
    /// Goal of each phase (waypoint positions, the target's last), shape (m, 2).
    goals: Py<PyArray2<f64>>,
    /// The route's metric: polyline length plus ``min_overlap`` per leg [m].
    route_length: f64,
}

impl PyNavigationLoop {
    fn new(py: Python<'_>, nl: &NavigationLoop) -> PyResult<Self> {
        Ok(Self {
            closed_loop: Py::new(py, PyClosedLoop::new(py, &nl.closed_loop))?,
            phase: nl.phases.clone(),
            switch_steps: nl.switch_steps.clone(),
            switch_time: read_only(vector_array(
                py,
                &nl.switch_times
                    .iter()
                    .map(Duration::as_secs_f64)
                    .collect::<Vec<_>>(),
            ))
            .unbind(),
            plan_time: nl.plan_time.as_secs_f64(),
            route_cells: nl.route.cells.clone(),
            goals: read_only(points_array(py, &nl.route.goals)).unbind(),
            route_length: nl.route.length,
        })
    }
}

#[pymethods]
impl PyNavigationLoop {
    /// States ``x_0 .. x_K``, shape (K+1, 3) (of :attr:`closed_loop`).
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.closed_loop.bind(py).getattr("x")
    }
    /// Applied inputs, shape (K, 2) (of :attr:`closed_loop`).
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.closed_loop.bind(py).getattr("u")
    }
    fn __repr__(&self) -> String {
        format!(
            "NavigationLoop(steps={}, phases={}, switches={})",
            self.phase.len(),
            self.route_cells.len(),
            self.switch_steps.len()
        )
    }

    /// Pickle support: rebuilt by :meth:`_from_state` from a dict of the fields.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let d = PyDict::new(py);
        d.set_item("closed_loop", self.closed_loop.bind(py))?;
        d.set_item("phase", &self.phase)?;
        d.set_item("switch_steps", &self.switch_steps)?;
        d.set_item("switch_time", self.switch_time.bind(py))?;
        d.set_item("plan_time", self.plan_time)?;
        d.set_item("route_cells", &self.route_cells)?;
        d.set_item("goals", self.goals.bind(py))?;
        d.set_item("route_length", self.route_length)?;
        reduced::<Self>(py, d)
    }

    /// Rebuild from the state of :meth:`__reduce__` (used by pickle and copy).
    #[classmethod]
    fn _from_state(cls: &Bound<'_, PyType>, state: &Bound<'_, PyDict>) -> PyResult<Self> {
        let py = cls.py();
        let switch_time: Vec<f64> = field(state, "switch_time")?.extract()?;
        let goals: Vec<[f64; 2]> = field(state, "goals")?.extract()?;
        Ok(Self {
            closed_loop: field(state, "closed_loop")?.extract()?,
            phase: field(state, "phase")?.extract()?,
            switch_steps: field(state, "switch_steps")?.extract()?,
            switch_time: read_only(vector_array(py, &switch_time)).unbind(),
            plan_time: field(state, "plan_time")?.extract()?,
            route_cells: field(state, "route_cells")?.extract()?,
            goals: read_only(rows_to_array(py, goals.into_iter())).unbind(),
            route_length: field(state, "route_length")?.extract()?,
        })
    }
}

/// Parking among static obstacles: one tailored controller per phase of a route through
/// overlapping convex cells of the free space (shrunk by the footprint ``radius``), switched as
/// soon as the next phase's controller is feasible (see the Rust docs of ``tmpc::Navigator``
/// for the guarantees and their conditions). The route is planned at the first :meth:`step`
/// (or after :meth:`reset`) from the measured state.
#[pyclass(module = "tmpc._core", name = "Navigator", frozen)]
pub struct PyNavigator {
    inner: Mutex<Navigator>,
    map: Map,
    spec: NavigatorSpec,
    settings: NavigatorSettings,
    cells: Vec<CellRows>,
    overlaps: Vec<(usize, usize, Vector2<f64>, f64)>,
}

impl PyNavigator {
    fn with_inner<T>(&self, f: impl FnOnce(&mut Navigator) -> crate::Result<T>) -> PyResult<T> {
        let mut guard = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        let out = catch(|| f(&mut guard));
        if out.is_err() {
            guard.reset();
        }
        finish(out)
    }

    pub(super) fn simulate(
        &self,
        py: Python<'_>,
        x0: &State,
        steps: usize,
    ) -> PyResult<PyNavigationLoop> {
        let mut check = SignalCheck::new();
        let out = py.detach(|| {
            let mut interrupt = |_k: usize| check.interrupted();
            self.with_inner(|n| simulate_navigator_with(n, x0, steps, &mut interrupt))
        });
        match (out, check.signalled) {
            (Ok(nl), _) => PyNavigationLoop::new(py, &nl),
            (Err(_), Some(sig)) => Err(sig),
            (Err(e), None) => Err(e),
        }
    }
}

#[pymethods]
impl PyNavigator {
    #[new]
    #[pyo3(signature = (
        robot, map, target, dt, horizon, eta, Q, R, beta, *, radius = 0.0, min_overlap = 0.01,
        max_iterations = BigInt(Ok(100)), real_time = false
    ), text_signature = "(robot, map, target, dt, horizon, eta, Q, R, beta, *, radius=0.0, \
        min_overlap=0.01, max_iterations=100, real_time=False)")]
    fn new(
        robot: PyRef<'_, PyRobot>,
        map: PyRef<'_, PyMap>,
        target: &Bound<'_, PyAny>,
        dt: f64,
        horizon: BigInt,
        eta: f64,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        beta: f64,
        radius: f64,
        min_overlap: f64,
        max_iterations: BigInt,
        real_time: bool,
    ) -> PyResult<Self> {
        let target = state_arg(target, "target")?;
        let q = matrix_arg::<3, 3>(Q, "Q")?;
        let r = matrix_arg::<2, 2>(R, "R")?;
        let horizon = horizon.get("horizon", 1, crate::MAX_HORIZON as i64)? as usize;
        let max_iterations = max_iterations.get("max_iterations", 1, i64::MAX)? as usize;
        let mut settings = NavigatorSettings {
            min_overlap,
            ..NavigatorSettings::default()
        };
        settings.controller.sqp.max_iterations = max_iterations;
        settings.controller.real_time = real_time;
        let spec = NavigatorSpec {
            robot: robot.inner,
            radius,
            target,
            dt,
            horizon,
            eta,
            q,
            r,
            beta,
        };
        let nav = guarded(|| Navigator::new(spec, map.inner.clone(), settings))?;
        // the radius used (the robot's own when ``radius`` is 0)
        let spec = nav.spec().clone();
        let cells = nav
            .cover()
            .cells()
            .iter()
            .map(|c| {
                let kind = match c.kind {
                    CellKind::Piece(_) => "piece",
                    CellKind::Bridge(..) => "bridge",
                    CellKind::Chain(..) => "chain",
                    CellKind::Seeded => "seeded",
                };
                (
                    c.polygon.vertices().to_vec(),
                    c.shrunk.vertices().to_vec(),
                    kind.to_string(),
                )
            })
            .collect();
        let overlaps = nav
            .cover()
            .overlaps()
            .iter()
            .map(|o| (o.cells.0, o.cells.1, o.waypoint, o.depth))
            .collect();
        Ok(Self {
            inner: Mutex::new(nav),
            map: map.inner.clone(),
            spec,
            settings,
            cells,
            overlaps,
        })
    }

    /// The map.
    #[getter]
    fn map(&self) -> PyMap {
        PyMap {
            inner: self.map.clone(),
        }
    }
    /// Footprint radius [m] (``radius``, or the robot's own when it was 0).
    #[getter]
    fn radius(&self) -> f64 {
        self.spec.radius
    }
    /// Parking pose ``x*``, shape (3,).
    #[getter]
    fn target<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        read_only(vector_array(py, self.spec.target.as_slice()))
    }
    /// Sampling period [s].
    #[getter]
    fn dt(&self) -> f64 {
        self.spec.dt
    }

    /// The cells of the cover: a list of dicts with ``polygon`` (vertices, shape (n, 2)),
    /// ``shrunk`` (the polygon shrunk by the radius: the workspace of its phase's controller)
    /// and ``kind`` (``"piece"``, ``"bridge"``, ``"chain"`` or ``"seeded"``).
    #[getter]
    fn cells<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.cells
            .iter()
            .map(|(p, s, k)| {
                let d = PyDict::new(py);
                d.set_item("polygon", read_only(points_array(py, p)))?;
                d.set_item("shrunk", read_only(points_array(py, s)))?;
                d.set_item("kind", k)?;
                Ok(d)
            })
            .collect()
    }

    /// The overlaps (graph edges): a list of dicts with ``cells`` (two indices),
    /// ``waypoint`` (shape (2,)) and ``depth`` [m].
    #[getter]
    fn overlaps<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.overlaps
            .iter()
            .map(|(a, b, w, depth)| {
                let d = PyDict::new(py);
                d.set_item("cells", (*a, *b))?;
                d.set_item("waypoint", read_only(vector_array(py, w.as_slice())))?;
                d.set_item("depth", *depth)?;
                Ok(d)
            })
            .collect()
    }

    /// The route planned at the first step (None before): a dict with ``cells`` (cell of each
    /// phase), ``targets`` (target pose of each phase, shape (m, 3): waypoints with their
    /// headings, then ``x*``) and ``length`` [m].
    #[getter]
    fn route<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let r = py.detach(|| {
            self.with_inner(|n| {
                Ok(n.route().cloned().map(|r| {
                    let t: Vec<State> = (0..r.cells.len())
                        .filter_map(|i| n.phase_target(i))
                        .collect();
                    (r, t)
                }))
            })
        })?;
        match r {
            None => Ok(None),
            Some((r, t)) => {
                let d = PyDict::new(py);
                d.set_item("cells", r.cells)?;
                d.set_item("targets", read_only(states_array(py, &t)))?;
                d.set_item("length", r.length)?;
                Ok(Some(d))
            }
        }
    }

    /// The feedback: the input ``u`` (shape (2,)) of the current phase's controller at ``x``,
    /// after a switch when the rule allows one (see :attr:`last_step`).
    fn step<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = state_arg(x, "x")?;
        let u = py.detach(|| self.with_inner(|n| n.step(&x)))?;
        Ok(arr1(py, u.as_slice()))
    }

    /// Report of the last :meth:`step`, or None.
    #[getter]
    fn last_step(&self, py: Python<'_>) -> PyResult<Option<PyNavigatorStepInfo>> {
        let rep = py.detach(|| self.with_inner(|n| Ok(n.last_step().copied())))?;
        rep.map(|r| PyNavigatorStepInfo::new(py, &r)).transpose()
    }

    /// Forget the route and the warm starts: the next :meth:`step` plans anew.
    fn reset(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| {
            self.with_inner(|n| {
                n.reset();
                Ok(())
            })
        })
    }

    /// Pickle support: rebuilt by the constructor (with the same arguments; the route and
    /// the warm starts are not kept).
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let s = &self.spec;
        let args: Vec<Bound<'py, PyAny>> = vec![
            Bound::new(py, PyRobot { inner: s.robot })?.into_any(),
            Bound::new(
                py,
                PyMap {
                    inner: self.map.clone(),
                },
            )?
            .into_any(),
            vector_array(py, s.target.as_slice()).into_any(),
            PyFloat::new(py, s.dt).into_any(),
            s.horizon.into_pyobject(py)?.into_any(),
            PyFloat::new(py, s.eta).into_any(),
            matrix_array(py, &s.q).into_any(),
            matrix_array(py, &s.r).into_any(),
            PyFloat::new(py, s.beta).into_any(),
            PyFloat::new(py, s.radius).into_any(),
            PyFloat::new(py, self.settings.min_overlap).into_any(),
            self.settings
                .controller
                .sqp
                .max_iterations
                .into_pyobject(py)?
                .into_any(),
            pyo3::types::PyBool::new(py, self.settings.controller.real_time)
                .to_owned()
                .into_any(),
        ];
        let args = PyTuple::new(py, args)?;
        Ok((py.get_type::<Self>().getattr("_rebuild")?, args))
    }

    /// Rebuild from the arguments of :meth:`__reduce__` (pickle and copy).
    #[staticmethod]
    fn _rebuild(
        robot: PyRef<'_, PyRobot>,
        map: PyRef<'_, PyMap>,
        target: &Bound<'_, PyAny>,
        dt: f64,
        horizon: BigInt,
        eta: f64,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        beta: f64,
        radius: f64,
        min_overlap: f64,
        max_iterations: BigInt,
        real_time: bool,
    ) -> PyResult<Self> {
        Self::new(
            robot,
            map,
            target,
            dt,
            horizon,
            eta,
            Q,
            R,
            beta,
            radius,
            min_overlap,
            max_iterations,
            real_time,
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "Navigator({} cells, {} overlaps, radius={:?})",
            self.cells.len(),
            self.overlaps.len(),
            self.spec.radius
        )
    }
}
