//! Numpy arrays in and out. Every cloud argument is a float32 or float64 array of shape
//! `(N, 3)` (or `(B, N, 3)` for the batched forms), C-ordered or not; anything else is a
//! `ValueError` that names the argument and says what it got. Points are copied into f32
//! (the precision of every computation here) before the GIL is released.

use nalgebra::Point3;
use numpy::{
    Element, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The shape `(N, 3)` of one cloud, or `(B, N, 3)` of a batch.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    Cloud,
    Batch,
}

impl Layout {
    fn ndim(self) -> usize {
        match self {
            Layout::Cloud => 2,
            Layout::Batch => 3,
        }
    }

    fn spelled(self) -> &'static str {
        match self {
            Layout::Cloud => "(N, 3)",
            Layout::Batch => "(B, N, 3)",
        }
    }
}

/// The points of `obj` (argument `name`) in C order, as f32, with the array's shape.
pub fn points_with_shape(
    obj: &Bound<'_, PyAny>,
    name: &str,
    layout: Layout,
) -> PyResult<(Vec<Point3<f32>>, Vec<usize>)> {
    let (flat, shape) = floats(obj, name, layout.ndim(), 3, layout.spelled())?;
    let points = flat
        .chunks_exact(3)
        .map(|c| Point3::new(c[0], c[1], c[2]))
        .collect();
    Ok((points, shape))
}

/// The `(K, width)` rows of `obj` (argument `name`), flattened, as f32.
pub fn matrix(obj: &Bound<'_, PyAny>, name: &str, width: usize) -> PyResult<Vec<f32>> {
    floats(obj, name, 2, width, &format!("(K, {width})")).map(|(f, _)| f)
}

/// The values of a one-dimensional `obj` (argument `name`) as f32.
pub fn vector(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f32>> {
    let (flat, _) = floats(obj, name, 1, 0, "(K,)")?;
    Ok(flat)
}

/// A float32/float64 array with `ndim` dimensions, the last of size `last` (any size when
/// 0), copied to f32 in C order; `spelled` is the expected shape for the error.
fn floats(
    obj: &Bound<'_, PyAny>,
    name: &str,
    ndim: usize,
    last: usize,
    spelled: &str,
) -> PyResult<(Vec<f32>, Vec<usize>)> {
    let expected =
        || format!("{name}: expected a float32 or float64 numpy array of shape {spelled}");
    let Ok(array) = obj.cast::<PyUntypedArray>() else {
        let type_name = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        return Err(PyValueError::new_err(format!(
            "{}, got a {type_name}",
            expected()
        )));
    };
    let shape = array.shape().to_vec();
    let dtype = array.dtype();
    if shape.len() != ndim || (last != 0 && shape.last() != Some(&last)) {
        return Err(PyValueError::new_err(format!(
            "{}, got shape {}",
            expected(),
            spell_shape(&shape)
        )));
    }
    let flat: Vec<f32> = if dtype.is_equiv_to(&numpy::dtype::<f32>(obj.py())) {
        copy_as_f32::<f32>(obj, |v| v)?
    } else if dtype.is_equiv_to(&numpy::dtype::<f64>(obj.py())) {
        copy_as_f32::<f64>(obj, |v| v as f32)?
    } else {
        let kind = dtype.str().map(|s| s.to_string()).unwrap_or_default();
        return Err(PyValueError::new_err(format!(
            "{}, got dtype {kind}",
            expected()
        )));
    };
    Ok((flat, shape))
}

/// [`points_with_shape`] of a single `(N, 3)` cloud.
pub fn points(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Point3<f32>>> {
    points_with_shape(obj, name, Layout::Cloud).map(|(p, _)| p)
}

/// The clouds of a `(B, N, 3)` batch.
pub fn batch(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<Vec<Point3<f32>>>> {
    let (points, shape) = points_with_shape(obj, name, Layout::Batch)?;
    let n = shape[1];
    if n == 0 {
        return Ok(vec![Vec::new(); shape[0]]);
    }
    Ok(points.chunks_exact(n).map(|c| c.to_vec()).collect())
}

fn copy_as_f32<T: Element + Copy>(
    obj: &Bound<'_, PyAny>,
    convert: impl Fn(T) -> f32,
) -> PyResult<Vec<f32>> {
    let typed = obj.cast::<PyArrayDyn<T>>()?;
    let view = typed.try_readonly()?;
    // `iter` walks the logical (C) order whatever the strides are.
    Ok(view.as_array().iter().map(|&v| convert(v)).collect())
}

fn spell_shape(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// An `(N, 3)` float32 array of `points`.
pub fn to_numpy<'py>(py: Python<'py>, points: &[Point3<f32>]) -> Bound<'py, PyArray2<f32>> {
    let flat: Vec<f32> = points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    rows(py, flat, 3)
}

/// An `(N, 3)` float32 array of vectors (normals, gradients).
pub fn vectors_to_numpy<'py>(
    py: Python<'py>,
    vectors: &[nalgebra::Vector3<f32>],
) -> Bound<'py, PyArray2<f32>> {
    let flat: Vec<f32> = vectors.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
    rows(py, flat, 3)
}

/// A `(len / width, width)` array of `flat` in C order.
pub fn rows<'py, T: Element>(
    py: Python<'py>,
    flat: Vec<T>,
    width: usize,
) -> Bound<'py, PyArray2<T>> {
    let n = flat.len() / width;
    PyArray1::from_vec(py, flat)
        .reshape([n, width])
        .expect("len is n * width")
}
