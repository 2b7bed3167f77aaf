//! `Robot` and `Workspace`.

use super::*;

/// Differential-drive robot: wheel diameter ``d`` [m], track width ``b`` [m], wheel speed
/// limit ``omega_max`` [rad/s], as in (2) and (4), and footprint ``radius`` [m] (default 0).
///
/// Its top speed is ``d omega_max / 2`` [m/s] (both wheels at ``omega_max``) and its top turn
/// rate ``d omega_max / b`` [rad/s] (turning on the spot). The footprint is the disk of
/// ``radius`` around the reference point (the midpoint of the wheel axle, whose pose is the
/// state); it must stay inside the workspace C at the samples and between them, which the
/// controller guarantees by working on ``C.shrink(radius)``. Immutable; pickles and copies.
#[pyclass(module = "tmpc._core", name = "Robot", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyRobot {
    pub(super) inner: Robot,
}

#[pymethods]
impl PyRobot {
    #[new]
    #[pyo3(signature = (wheel_diameter, track_width, omega_max, radius = 0.0))]
    fn new(wheel_diameter: f64, track_width: f64, omega_max: f64, radius: f64) -> PyResult<Self> {
        let inner =
            guarded(|| Robot::new(wheel_diameter, track_width, omega_max)?.with_radius(radius))?;
        Ok(Self { inner })
    }

    /// Footprint radius [m]: the disk of this radius around the reference point (the midpoint
    /// of the wheel axle) must stay inside the workspace C; the controller works on
    /// ``C.shrink(radius)``. 0 (the default) is the paper's point robot.
    #[getter]
    fn radius(&self) -> f64 {
        self.inner.radius()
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

    /// Pickle support: rebuilt by the constructor (radius included).
    fn __reduce__<'py>(&self, py: Python<'py>) -> (Bound<'py, PyType>, (f64, f64, f64, f64)) {
        (
            py.get_type::<Self>(),
            (
                self.inner.wheel_diameter(),
                self.inner.track_width(),
                self.inner.omega_max(),
                self.inner.radius(),
            ),
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot(wheel_diameter={:?}, track_width={:?}, omega_max={:?}, radius={:?})",
            self.inner.wheel_diameter(),
            self.inner.track_width(),
            self.inner.omega_max(),
            self.inner.radius()
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Workspace

/// Reject a sized argument longer than [`crate::MAX_SIDES`] before converting it (converting a
/// huge list would hold the GIL for long); the core checks the converted length again.
pub(super) fn check_sides(obj: &Bound<'_, PyAny>, name: &str, what: &str) -> PyResult<()> {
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
/// vertices (counter-clockwise), coordinates in metres. Build it with :meth:`box`,
/// :meth:`polygon` or :meth:`from_halfspaces`; :meth:`shrink` gives the positions where a disk
/// fits. Immutable (its arrays are read-only); pickles and copies (as
/// ``Workspace.polygon(vertices)``, which rebuilds it exactly, or, for a shrunk workspace, as
/// the same :meth:`shrink` of the pickled original).
#[pyclass(module = "tmpc._core", name = "Workspace", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyWorkspace {
    pub(super) inner: Workspace,
    /// For a workspace made by :meth:`shrink`: the workspace it was shrunk from and the
    /// distance (pickling rebuilds it by the same call, bit for bit).
    pub(super) origin: Option<Box<(PyWorkspace, f64)>>,
}

impl PyWorkspace {
    /// A workspace built by a constructor (pickled as ``Workspace.polygon(vertices)``).
    pub(super) fn new(inner: Workspace) -> Self {
        Self {
            inner,
            origin: None,
        }
    }
}

#[pymethods]
impl PyWorkspace {
    /// The rectangle ``[xmin, xmax] x [ymin, ymax]``.
    #[staticmethod]
    #[pyo3(signature = (xmin, xmax, ymin, ymax))]
    fn r#box(xmin: f64, xmax: f64, ymin: f64, ymax: f64) -> PyResult<Self> {
        let inner = guarded(|| Workspace::rectangle(xmin, xmax, ymin, ymax))?;
        Ok(Self::new(inner))
    }

    /// A convex polygon from its vertices in order (either orientation), shape (n, 2), n >= 3.
    #[staticmethod]
    #[pyo3(signature = (vertices))]
    fn polygon(vertices: &Bound<'_, PyAny>) -> PyResult<Self> {
        check_sides(vertices, "vertices", "vertices")?;
        let v = points_arg(vertices, "vertices")?;
        let inner = guarded(|| Workspace::polygon(&v))?;
        Ok(Self::new(inner))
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
        Ok(Self::new(inner))
    }

    /// The Minkowski difference ``C ⊖ disk(distance)`` [m]: the positions where a disk of
    /// radius ``distance`` lies inside C. Exactly the half-planes ``a_i . p <= b_i - distance``
    /// (the same normals, offsets moved in), with the sides this makes redundant removed and
    /// the vertices recomputed; again a convex polygon. ``shrink(0)`` is C itself. A
    /// ``distance`` that is negative, not finite, or leaves no room (the result empty, a segment
    /// or a point) raises :class:`TmpcError` naming ``distance``.
    #[pyo3(signature = (distance))]
    fn shrink(&self, distance: f64) -> PyResult<Self> {
        let inner = guarded(|| self.inner.shrink(distance))?;
        Ok(Self {
            inner,
            origin: Some(Box::new((self.clone(), distance))),
        })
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
    /// the normals and offsets, so the copy is equal bit for bit); a shrunk workspace as
    /// ``Workspace.shrink(original, distance)``.
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        if let Some(o) = &self.origin {
            let (orig, d) = &**o;
            let orig = Bound::new(py, orig.clone())?.into_any();
            let d = d.into_pyobject(py)?.into_any();
            return Ok((
                py.get_type::<Self>().getattr("shrink")?,
                PyTuple::new(py, [orig, d])?,
            ));
        }
        Ok((
            py.get_type::<Self>().getattr("polygon")?,
            PyTuple::new(py, [self.vertices(py).into_any()])?,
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
