//! NumPy arrays in and out: shapes checked with errors that say what was expected and what came.

use numpy::ndarray::{Array2, Array3};
use numpy::{
    AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayDescrMethods, PyArrayLike1, PyArrayLike2,
    PyArrayLike3, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyBool;

use crate::errors::ConfigError;

/// `points` (`[x, y]` rows) as a float64 array of shape `(len, 2)`.
pub fn points<'py>(py: Python<'py>, points: &[[f64; 2]]) -> Bound<'py, PyArray2<f64>> {
    rows(py, points)
}

/// Fixed-width rows as a float64 array of shape `(len, W)`.
pub fn rows<'py, const W: usize>(py: Python<'py>, rows: &[[f64; W]]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    Array2::from_shape_vec((rows.len(), W), flat).expect("len * W values").into_pyarray(py)
}

/// `B` blocks of `R` rows of width `W` as a float64 array of shape `(B, R, W)`.
pub fn blocks<'py, const W: usize>(py: Python<'py>, blocks: &[Vec<[f64; W]>], r: usize) -> Bound<'py, PyArray3<f64>> {
    let flat: Vec<f64> = blocks.iter().flat_map(|b| b.iter().flatten().copied()).collect();
    Array3::from_shape_vec((blocks.len(), r, W), flat).expect("every block has r rows").into_pyarray(py)
}

/// An observation vector (float32).
pub fn observation<'py>(py: Python<'py>, values: Vec<f32>) -> Bound<'py, PyArray1<f32>> {
    PyArray1::from_vec(py, values)
}

pub fn vector<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, values)
}

/// A 1-D float array of exactly `N` finite values, named `what` in errors. A list or tuple of `N` floats
/// (the common case for a state) is read directly, without building an array first.
pub fn fixed<const N: usize>(value: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; N]> {
    if value.is_instance_of::<pyo3::types::PyList>() || value.is_instance_of::<pyo3::types::PyTuple>() {
        if let Ok(values) = value.extract::<[f64; N]>() {
            if !elements_are_real(value)? {
                return Err(not_real(value, what));
            }
            finite(&values, what)?;
            return Ok(values);
        }
    }
    let value = &real(value, what)?;
    let a: PyArrayLike1<'_, f64, AllowTypeChange> = value
        .extract()
        .map_err(|_| ConfigError::new_err(format!("`{what}` must be {N} numbers, got {}", describe(value))))?;
    let view = a.as_array();
    if view.len() != N {
        return Err(ConfigError::new_err(format!("`{what}` must have shape ({N},), got ({},)", view.len())));
    }
    let mut out = [0.0; N];
    for (o, v) in out.iter_mut().zip(view.iter()) {
        *o = *v;
    }
    finite(&out, what)?;
    Ok(out)
}

/// A float array of shape `(rows, W)` (any row count when `rows` is `None`) of finite values.
pub fn matrix<const W: usize>(value: &Bound<'_, PyAny>, rows: Option<usize>, what: &str) -> PyResult<Vec<[f64; W]>> {
    let value = &real(value, what)?;
    let a: PyArrayLike2<'_, f64, AllowTypeChange> = value.extract().map_err(|_| {
        ConfigError::new_err(format!("`{what}` must be a 2-D array of numbers, got {}", describe(value)))
    })?;
    let view = a.as_array();
    let (n, w) = view.dim();
    if w != W || rows.is_some_and(|r| r != n) {
        return Err(ConfigError::new_err(match rows {
            Some(r) => format!("`{what}` must have shape ({r}, {W}), got ({n}, {w})"),
            None => format!("`{what}` must have {W} columns, got shape ({n}, {w})"),
        }));
    }
    let out: Vec<[f64; W]> = view.rows().into_iter().map(|r| std::array::from_fn(|j| r[j])).collect();
    finite_rows(out.iter().map(|row| row.as_slice()), what)?;
    Ok(out)
}

/// A float array of shape `(blocks, rows, W)` of finite values, as one `Vec` per block.
pub fn stack<const W: usize>(
    value: &Bound<'_, PyAny>,
    blocks: usize,
    rows: Option<usize>,
    what: &str,
) -> PyResult<Vec<Vec<[f64; W]>>> {
    let value = &real(value, what)?;
    let a: PyArrayLike3<'_, f64, AllowTypeChange> = value.extract().map_err(|_| {
        ConfigError::new_err(format!("`{what}` must be a 3-D array of numbers, got {}", describe(value)))
    })?;
    let view = a.as_array();
    let (b, n, w) = view.dim();
    if b != blocks || w != W || rows.is_some_and(|r| r != n) {
        return Err(ConfigError::new_err(match rows {
            Some(r) => format!("`{what}` must have shape ({blocks}, {r}, {W}), got ({b}, {n}, {w})"),
            None => format!("`{what}` must have {blocks} blocks of {W} columns, got shape ({b}, {n}, {w})"),
        }));
    }
    let out: Vec<Vec<[f64; W]>> = view
        .outer_iter()
        .map(|block| block.rows().into_iter().map(|r| std::array::from_fn(|j| r[j])).collect())
        .collect();
    finite_rows(out.iter().map(|block| block.as_flattened()), what)?;
    Ok(out)
}

/// `value` as the array to read numbers from, refused unless they are real numbers: numpy would turn
/// complex numbers into floats by dropping their imaginary part, strings by parsing them and bools into
/// 0 and 1. A non-array is converted here; one numpy cannot convert goes on to the caller's conversion,
/// whose error names what came, as do object arrays (of `Decimal`s, say).
pub fn real<'py>(value: &Bound<'py, PyAny>, what: &str) -> PyResult<Bound<'py, PyAny>> {
    if !elements_are_real(value)? {
        return Err(not_real(value, what));
    }
    let array = if value.cast::<PyUntypedArray>().is_ok() {
        value.clone()
    } else {
        match value.py().import("numpy").and_then(|numpy| numpy.call_method1("asarray", (value,))) {
            Ok(array) => array,
            Err(_) => return Ok(value.clone()),
        }
    };
    match array.cast::<PyUntypedArray>() {
        Ok(untyped) if !holds_real_numbers(untyped) => Err(not_real(value, what)),
        Ok(_) => Ok(array),
        Err(_) => Ok(value.clone()),
    }
}

/// Whether `array`'s dtype holds numbers that convert to floats without loss of meaning: floats, ints,
/// or objects (converted one by one, which refuses what is not a number).
pub fn holds_real_numbers(array: &Bound<'_, PyUntypedArray>) -> bool {
    matches!(array.dtype().kind(), b'f' | b'i' | b'u' | b'O')
}

/// Whether no element of `value` (nested lists and tuples, an array, an object array's elements, or a
/// scalar) is a bool, a string, bytes or a complex number, NumPy's included: numpy would convert a list
/// mixing them with numbers to floats (`[True, 8.0]` to `[1.0, 8.0]`), and an object array's strings by
/// parsing them. Plain floats and ints, the common case, are checked by type alone. Nesting deeper than
/// any accepted shape is left to the shape checks (so the recursion is bounded).
fn elements_are_real(value: &Bound<'_, PyAny>) -> PyResult<bool> {
    elements_are_real_below(value, 0)
}

fn elements_are_real_below(value: &Bound<'_, PyAny>, depth: usize) -> PyResult<bool> {
    use pyo3::types::{PyBytes, PyComplex, PyFloat, PyInt, PyList, PyString, PyTuple};
    if value.is_exact_instance_of::<PyFloat>() || value.is_exact_instance_of::<PyInt>() {
        return Ok(true);
    }
    if value.is_instance_of::<PyBool>()
        || value.is_instance_of::<PyString>()
        || value.is_instance_of::<PyBytes>()
        || value.is_instance_of::<PyComplex>()
    {
        return Ok(false);
    }
    if depth > 4 {
        return Ok(true);
    }
    let all_real = |items: Bound<'_, PyAny>| -> PyResult<bool> {
        for item in items.try_iter()? {
            if !elements_are_real_below(&item?, depth + 1)? {
                return Ok(false);
            }
        }
        Ok(true)
    };
    if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        return all_real(value.clone());
    }
    if let Ok(array) = value.cast::<PyUntypedArray>() {
        return match array.dtype().kind() {
            b'O' => all_real(value.call_method0("ravel")?),
            _ => Ok(holds_real_numbers(array)),
        };
    }
    // Another scalar (a NumPy one, a Decimal): its kind as numpy reads it.
    match value.py().import("numpy").and_then(|numpy| numpy.call_method1("asarray", (value,))) {
        Ok(array) => Ok(array.cast::<PyUntypedArray>().map_or(true, |a| holds_real_numbers(a))),
        Err(_) => Ok(true),
    }
}

/// A number given as a Python or NumPy scalar, refused unless it is a real number (see [`real`]) that
/// a float holds.
pub fn real_scalar(value: &Bound<'_, PyAny>, what: &str) -> PyResult<f64> {
    let refused = || {
        ConfigError::new_err(format!(
            "`{what}` must be a real number that fits a float (a Python or NumPy float or int), got {}",
            describe(value)
        ))
    };
    let exact =
        value.is_exact_instance_of::<pyo3::types::PyFloat>() || value.is_exact_instance_of::<pyo3::types::PyInt>();
    let value = if exact { value.clone() } else { real(value, what).map_err(|_| refused())? };
    value.extract::<f64>().map_err(|_| refused())
}

fn not_real(value: &Bound<'_, PyAny>, what: &str) -> PyErr {
    ConfigError::new_err(format!("`{what}` must be real numbers, got {}", describe(value)))
}

fn finite(values: &[f64], what: &str) -> PyResult<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(not_finite(what))
    }
}

fn not_finite(what: &str) -> PyErr {
    ConfigError::new_err(format!("`{what}` must be finite (no NaN or infinity)"))
}

/// [`finite`] of each row (or block) of `what`, an error naming the first bad one (`states[7]`).
fn finite_rows<'a>(rows: impl Iterator<Item = &'a [f64]>, what: &str) -> PyResult<()> {
    for (i, row) in rows.enumerate() {
        if !row.iter().all(|v| v.is_finite()) {
            return Err(not_finite(&format!("{what}[{i}]")));
        }
    }
    Ok(())
}

/// A short description of a Python value for error messages: its shape for arrays, else its type.
pub fn describe(value: &Bound<'_, PyAny>) -> String {
    match value.cast::<numpy::PyUntypedArray>() {
        Ok(a) => format!("an array of shape {:?} and dtype {}", a.shape(), a.dtype()),
        Err(_) => {
            let name = value.get_type().name().map_or_else(|_| "value".to_owned(), |n| n.to_string());
            let article = if name.starts_with(['a', 'e', 'i', 'o', 'u']) { "an" } else { "a" };
            format!("{article} {name}")
        }
    }
}
