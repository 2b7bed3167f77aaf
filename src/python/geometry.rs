//! `Robot` and `Workspace`.

use super::*;

/// Differential-drive robot: wheel diameter ``d`` [m], track width ``b`` [m] and wheel speed
/// limit ``omega_max`` [rad/s], as in (2) and (4). Immutable; pickles and copies.
#[pyclass(module = "tmpc._core", name = "Robot", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyRobot {
    pub(super) inner: Robot,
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
/// vertices (counter-clockwise). Build it with :meth:`box`, :meth:`polygon` or
/// :meth:`from_halfspaces`. Immutable (its arrays are read-only); pickles and copies (as
/// ``Workspace.polygon(vertices)``, which rebuilds it exactly).
#[pyclass(module = "tmpc._core", name = "Workspace", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyWorkspace {
    pub(super) inner: Workspace,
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
