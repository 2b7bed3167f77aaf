//! Argument conversion (array-likes of real numbers, checked with errors naming the argument) and
//! output conversion (new, read-only float64 arrays; pickled states).

use super::*;

pub(super) fn shape_str(shape: &[usize]) -> String {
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
pub(super) fn is_conversion_failure(py: Python<'_>, e: &PyErr) -> bool {
    e.is_instance_of::<PyTypeError>(py)
        || e.is_instance_of::<PyValueError>(py)
        || e.is_instance_of::<PyOverflowError>(py)
}

/// Map an error of argument conversion: a conversion failure to `TmpcError` (with `what` and
/// Python's message), anything else unchanged.
pub(super) fn conversion_error(py: Python<'_>, e: PyErr, name: &str, what: &str) -> PyErr {
    if is_conversion_failure(py, &e) {
        invalid(name, format!("{what} ({e})"))
    } else {
        e
    }
}

/// `entry 4` of a 1-D array, `entry (1, 1)` of a 2-D one (row-major flat index `i`).
pub(super) fn entry_str(shape: &[usize], i: usize) -> String {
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
pub(super) fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map_or_else(|_| "?".to_string(), |n| n.to_string())
}

pub(super) fn is_text(obj: &Bound<'_, PyAny>) -> bool {
    obj.is_instance_of::<PyString>()
        || obj.is_instance_of::<PyBytes>()
        || obj.is_instance_of::<PyByteArray>()
}

pub(super) static NUMPY_ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
pub(super) static NUMPY_MASKED_ARRAY: PyOnceLock<Py<PyType>> = PyOnceLock::new();
pub(super) static NUMPY_GETMASKARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// Any array-like of real numbers as an owned float64 array, with its shape; finite entries.
///
/// Accepted: lists/tuples (nested) of Python or NumPy numbers or objects with `__float__`,
/// arrays of a float, int or bool dtype (any strides), other objects NumPy reads as such arrays
/// (`__array__`, typed buffers), and masked arrays without a masked entry. Rejected with a
/// `TmpcError` naming the argument: `str`, `bytes` and `bytearray` (NumPy would parse the strings
/// or read the bytes as `uint8`), entries that are strings, `None` or complex, string, bytes,
/// object, complex, datetime and structured dtypes, masked entries, NaN and ±inf. Exceptions other
/// than conversion failures (see [`is_conversion_failure`]) propagate unchanged.
pub(super) fn float_array(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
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
pub(super) fn flat_number_sequence(obj: &Bound<'_, PyAny>) -> PyResult<Option<Vec<f64>>> {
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
pub(super) fn object_entries(
    arr: &Bound<'_, PyUntypedArray>,
    name: &str,
) -> PyResult<(Vec<usize>, Vec<f64>)> {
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
pub(super) fn check_unmasked(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<()> {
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

pub(super) fn fixed<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; N]> {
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

pub(super) fn state_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<State> {
    Ok(State::from(fixed::<3>(obj, name)?))
}

pub(super) fn input_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Input> {
    Ok(Input::from(fixed::<2>(obj, name)?))
}

pub(super) fn matrix_arg<const R: usize, const C: usize>(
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
pub(super) fn points_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Vector2<f64>>> {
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

pub(super) fn vector_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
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
pub(super) struct BigInt(pub(super) Result<i64, String>);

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
    pub(super) fn get(&self, name: &str, lo: i64, hi: i64) -> PyResult<i64> {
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
pub(super) fn finite_result<T: AsRef<[f64]>>(v: T, names: &str) -> PyResult<T> {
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

pub(super) fn finite_arg(value: f64, name: &str) -> PyResult<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(invalid(name, format!("must be finite, got {value}")))
    }
}

// ---------------------------------------------------------------------------------------------
// output conversion

pub(super) fn arr1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// A new 1-D array that does not own its buffer (so that once it is made read-only by
/// [`read_only`], Python cannot turn the flag back on).
pub(super) fn vector_array<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    v.to_vec().into_pyarray(py)
}

/// Clear the `WRITEABLE` flag of a new array (attributes and properties: the value belongs to the
/// object). Arrays made by `into_pyarray` do not own their buffer, so NumPy refuses to set the
/// flag again (`setflags(write=True)` raises `ValueError`).
pub(super) fn read_only<'py, D: numpy::ndarray::Dimension>(
    a: Bound<'py, PyArray<f64, D>>,
) -> Bound<'py, PyArray<f64, D>> {
    if let Ok(rw) = a.try_readwrite() {
        drop(rw.make_nonwriteable());
    }
    a
}

/// The value returned by `__reduce__`: a callable and its arguments.
pub(super) type Reduced<'py> = (Bound<'py, PyAny>, (Bound<'py, PyAny>,));

/// `(T._from_state, (state,))`: the bound classmethod pickles by reference as
/// `getattr(T, "_from_state")`, with every pickle protocol.
pub(super) fn reduced<'py, T: pyo3::PyTypeInfo>(
    py: Python<'py>,
    state: Bound<'py, PyDict>,
) -> PyResult<Reduced<'py>> {
    Ok((
        py.get_type::<T>().getattr("_from_state")?,
        (state.into_any(),),
    ))
}

/// An entry of a pickled state.
pub(super) fn field<'py>(state: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    state
        .get_item(key)?
        .ok_or_else(|| PyKeyError::new_err(format!("pickled state without {key:?}")))
}

/// A pickled float array (any values, NaN included) of the given dimension.
pub(super) fn state_array<'py, D: numpy::ndarray::Dimension>(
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
pub(super) fn state_rows<'py, const C: usize>(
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
pub(super) fn state_vector<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (_, data) = state_array::<numpy::Ix1>(obj, name)?;
    Ok(read_only(vector_array(obj.py(), &data)))
}

pub(super) fn rows_to_array<'py, const C: usize>(
    py: Python<'py>,
    rows: impl ExactSizeIterator<Item = [f64; C]>,
) -> Bound<'py, PyArray2<f64>> {
    let n = rows.len();
    let flat: Vec<f64> = rows.flat_map(|r| r.into_iter()).collect();
    Array2::from_shape_vec((n, C), flat)
        .expect("shape matches the data")
        .into_pyarray(py)
}

pub(super) fn states_array<'py>(py: Python<'py>, xs: &[State]) -> Bound<'py, PyArray2<f64>> {
    rows_to_array(py, xs.iter().map(|x| [x[0], x[1], x[2]]))
}

pub(super) fn inputs_array<'py>(py: Python<'py>, us: &[Input]) -> Bound<'py, PyArray2<f64>> {
    rows_to_array(py, us.iter().map(|u| [u[0], u[1]]))
}

pub(super) fn matrix_array<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: &SMatrix<f64, R, C>,
) -> Bound<'py, PyArray2<f64>> {
    rows_to_array(
        py,
        (0..R).map(|i| std::array::from_fn::<f64, C, _>(|j| m[(i, j)])),
    )
}

pub(super) fn constants_dict<'py>(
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

pub(super) fn direction_str(d: Direction) -> &'static str {
    match d {
        Direction::Forward => "forward",
        Direction::Backward => "backward",
    }
}

pub(super) fn split_str(s: Split) -> &'static str {
    match s {
        Split::FirstRotation => "first_rotation",
        Split::LastRotation => "last_rotation",
        Split::Drive => "drive",
    }
}

/// The Python names of the Hessian modes (one table for both directions).
pub(super) const HESSIAN_NAMES: [(HessianMode, &str); 3] = [
    (HessianMode::ExactAugmented, "exact_augmented"),
    (HessianMode::ExactProjected, "exact_projected"),
    (HessianMode::GaussNewton, "gauss_newton"),
];

pub(super) fn hessian_str(h: HessianMode) -> &'static str {
    HESSIAN_NAMES
        .iter()
        .find(|(m, _)| *m == h)
        .map_or("unknown", |(_, s)| s)
}

pub(super) fn maneuver_dict<'py>(py: Python<'py>, m: &Maneuver) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("u", inputs_array(py, &m.inputs))?;
    d.set_item("x", states_array(py, &m.states))?;
    d.set_item("direction", direction_str(m.direction))?;
    d.set_item("split", split_str(m.split))?;
    d.set_item("heading", m.heading)?;
    Ok(d)
}
