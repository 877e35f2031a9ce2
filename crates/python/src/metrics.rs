//! `emd`, `chamfer`, `fscore`, their batched forms and the gradients `transsc.torch` uses.

use metrics::{AuctionEmd, ChamferDistance, EmdSolution, MetricsError};
use nalgebra::Point3;
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;

use crate::arrays::{self, rows, vectors_to_numpy};
use crate::errors::{on_threads, value_error};

fn metrics_error(e: MetricsError) -> PyErr {
    value_error(as_python_arguments(e))
}

/// The library calls Chamfer's and F-score's clouds `pred` and `gt`; here they are `a` and
/// `b`, so its messages say so.
fn as_python_arguments(e: MetricsError) -> MetricsError {
    let rename = |name: &'static str| match name {
        "pred" => "a",
        "gt" => "b",
        "threshold_m" => "threshold",
        "epsilon" => "eps",
        other => other,
    };
    match e {
        MetricsError::SizeMismatch {
            first,
            first_len,
            second,
            second_len,
        } => MetricsError::SizeMismatch {
            first: rename(first),
            first_len,
            second: rename(second),
            second_len,
        },
        MetricsError::EmptyCloud { argument } => MetricsError::EmptyCloud {
            argument: rename(argument),
        },
        MetricsError::NonFinite { argument, index } => MetricsError::NonFinite {
            argument: rename(argument),
            index,
        },
        MetricsError::InPair { index, source } => MetricsError::InPair {
            index,
            source: Box::new(as_python_arguments(*source)),
        },
        MetricsError::InvalidParameter { name, message } => MetricsError::InvalidParameter {
            name: rename(name),
            message,
        },
    }
}

/// Pair `index`'s error, as the library's batches report it.
fn in_pair(index: usize) -> impl Fn(MetricsError) -> MetricsError {
    move |e| MetricsError::InPair {
        index,
        source: Box::new(e),
    }
}

/// The solver for `a` and `b`: ε = `eps` metres, or the default for their size.
fn solver(
    a: &[Point3<f32>],
    b: &[Point3<f32>],
    eps: Option<f32>,
) -> Result<AuctionEmd, MetricsError> {
    match eps {
        Some(e) => AuctionEmd::new(e),
        None => AuctionEmd::default_for(a, b),
    }
}

fn assignment_array<'py>(py: Python<'py>, s: &EmdSolution) -> Bound<'py, PyArray1<i64>> {
    PyArray1::from_vec(py, s.assignment.iter().map(|&j| j as i64).collect())
}

/// `(cost, assignment, gap_bound)` of the auction EMD of two equal-size clouds (metres).
#[pyfunction]
#[pyo3(signature = (a, b, eps=None))]
pub fn emd<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    eps: Option<f32>,
) -> PyResult<(f64, Bound<'py, PyArray1<i64>>, f64)> {
    let (a, b) = (arrays::points(a, "a")?, arrays::points(b, "b")?);
    let s = py
        .detach(|| solver(&a, &b, eps)?.solve(&a, &b))
        .map_err(metrics_error)?;
    Ok((s.cost, assignment_array(py, &s), s.gap_bound))
}

/// Batched [`emd`] over `(B, N, 3)`: costs `(B,)`, assignments `(B, N)`, gap bounds `(B,)`.
#[pyfunction]
#[pyo3(signature = (a, b, eps=None, threads=None))]
#[allow(clippy::type_complexity)]
pub fn emd_batch<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    eps: Option<f32>,
    threads: Option<usize>,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<i64>>,
    Bound<'py, PyArray1<f64>>,
)> {
    let solutions = per_pair(py, a, b, threads, |a, b| solver(a, b, eps)?.solve(a, b))?;
    let n = solutions.first().map_or(0, |s| s.assignment.len());
    let costs = solutions.iter().map(|s| s.cost).collect();
    let gaps = solutions.iter().map(|s| s.gap_bound).collect();
    let assignment = solutions
        .iter()
        .flat_map(|s| s.assignment.iter().map(|&j| j as i64))
        .collect();
    Ok((
        PyArray1::from_vec(py, costs),
        rows(py, assignment, n.max(1)),
        PyArray1::from_vec(py, gaps),
    ))
}

type Cloud = Vec<Point3<f32>>;

/// `f` on every pair of the batches `a` and `b` (checked: same length), in parallel without
/// the GIL, results in pair order; the first failing pair's error names it.
fn per_pair<T: Send>(
    py: Python<'_>,
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    threads: Option<usize>,
    f: impl Fn(&Cloud, &Cloud) -> Result<T, MetricsError> + Sync,
) -> PyResult<Vec<T>> {
    let (a, b) = (arrays::batch(a, "a")?, arrays::batch(b, "b")?);
    if a.len() != b.len() {
        return Err(PyValueError::new_err(format!(
            "a holds {} clouds but b holds {}; a batch pairs them one to one",
            a.len(),
            b.len()
        )));
    }
    py.detach(|| {
        on_threads(threads, || {
            a.par_iter()
                .zip(&b)
                .enumerate()
                .map(|(i, (a, b))| f(a, b).map_err(in_pair(i)))
                .collect::<Result<Vec<_>, _>>()
                .map_err(metrics_error)
        })
    })?
}

fn chamfer_value(cd: &ChamferDistance, convention: Convention) -> f64 {
    match convention {
        Convention::L2 => cd.l2(),
        Convention::L1 => cd.l1(),
    }
}

#[derive(Clone, Copy)]
enum Convention {
    L2,
    L1,
}

fn convention(name: &str) -> PyResult<Convention> {
    match name {
        "l2" => Ok(Convention::L2),
        "l1" => Ok(Convention::L1),
        other => Err(PyValueError::new_err(format!(
            "convention: expected \"l2\" (TransSC/MSN: sum of the two mean squared distances, \
             m²) or \"l1\" (PCN/PoinTr: average of the two mean distances, m), got {other:?}"
        ))),
    }
}

/// CD-L2 (m², the sum of both directions' mean squared distances) or CD-L1 (m).
#[pyfunction]
#[pyo3(signature = (a, b, convention="l2"))]
pub fn chamfer(
    py: Python<'_>,
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    convention: &str,
) -> PyResult<f64> {
    let convention = self::convention(convention)?;
    let (a, b) = (arrays::points(a, "a")?, arrays::points(b, "b")?);
    let cd = py
        .detach(|| metrics::chamfer_distance(&a, &b))
        .map_err(metrics_error)?;
    Ok(chamfer_value(&cd, convention))
}

/// Batched [`chamfer`] over `(B, N, 3)` and `(B, M, 3)`: `(B,)`.
#[pyfunction]
#[pyo3(signature = (a, b, convention="l2", threads=None))]
pub fn chamfer_batch<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    convention: &str,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let convention = self::convention(convention)?;
    let values = per_pair(py, a, b, threads, |a, b| {
        metrics::chamfer_distance(a, b).map(|cd| chamfer_value(&cd, convention))
    })?;
    Ok(PyArray1::from_vec(py, values))
}

/// `(fscore, precision, recall)` of `a` (the prediction) against `b` at `threshold` metres.
#[pyfunction]
pub fn fscore(
    py: Python<'_>,
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    threshold: f32,
) -> PyResult<(f64, f64, f64)> {
    let (a, b) = (arrays::points(a, "a")?, arrays::points(b, "b")?);
    let f = py
        .detach(|| metrics::fscore(&a, &b, threshold))
        .map_err(metrics_error)?;
    Ok((f.fscore, f.precision, f.recall))
}

/// Batched [`fscore`]: `(B,)` F-scores, precisions and recalls.
#[pyfunction]
#[pyo3(signature = (a, b, threshold, threads=None))]
#[allow(clippy::type_complexity)]
pub fn fscore_batch<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    threshold: f32,
    threads: Option<usize>,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
)> {
    let scores = per_pair(py, a, b, threads, |a, b| metrics::fscore(a, b, threshold))?;
    Ok((
        PyArray1::from_vec(py, scores.iter().map(|f| f.fscore).collect()),
        PyArray1::from_vec(py, scores.iter().map(|f| f.precision).collect()),
        PyArray1::from_vec(py, scores.iter().map(|f| f.recall).collect()),
    ))
}

/// For the losses: per pair of a `(B, N, 3)` batch, the EMD (mean matched distance, m) and
/// its gradients with respect to `a` and to `b` (the matching held fixed).
#[pyfunction]
#[pyo3(signature = (a, b, eps=None, threads=None))]
#[allow(clippy::type_complexity)]
pub fn emd_with_gradients<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    eps: Option<f32>,
    threads: Option<usize>,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray2<f32>>,
)> {
    let results = per_pair(py, a, b, threads, |a, b| {
        let s = solver(a, b, eps)?.solve(a, b)?;
        let grad_a = metrics::emd::emd_gradient(a, b, &s.assignment)?;
        let mut inverse = vec![0u32; s.assignment.len()];
        for (i, &j) in s.assignment.iter().enumerate() {
            inverse[j as usize] = i as u32;
        }
        let grad_b = metrics::emd::emd_gradient(b, a, &inverse)?;
        Ok((s.cost, grad_a, grad_b))
    })?;
    gradients_out(py, results)
}

/// For the losses: per pair, the Chamfer distance in `convention` and its gradients with
/// respect to `a` and to `b` (nearest neighbours held fixed; both conventions are symmetric).
#[pyfunction]
#[pyo3(signature = (a, b, convention="l2", threads=None))]
#[allow(clippy::type_complexity)]
pub fn chamfer_with_gradients<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    convention: &str,
    threads: Option<usize>,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray2<f32>>,
)> {
    let convention = self::convention(convention)?;
    let gradient = match convention {
        Convention::L2 => metrics::chamfer::chamfer_l2_gradient,
        Convention::L1 => metrics::chamfer::chamfer_l1_gradient,
    };
    let results = per_pair(py, a, b, threads, |a, b| {
        // Validated by the first call, the swapped one cannot fail.
        let (value, grad_a) = gradient(a, b)?;
        let (_, grad_b) = gradient(b, a)?;
        Ok((value, grad_a, grad_b))
    })?;
    gradients_out(py, results)
}

type PairGradients = (
    f64,
    Vec<nalgebra::Vector3<f32>>,
    Vec<nalgebra::Vector3<f32>>,
);

/// Values `(B,)` and the gradients stacked as `(B·N, 3)` and `(B·M, 3)` (reshaped in Python).
#[allow(clippy::type_complexity)]
fn gradients_out(
    py: Python<'_>,
    results: Vec<PairGradients>,
) -> PyResult<(
    Bound<'_, PyArray1<f64>>,
    Bound<'_, PyArray2<f32>>,
    Bound<'_, PyArray2<f32>>,
)> {
    let values = results.iter().map(|r| r.0).collect();
    let grad_a: Vec<_> = results.iter().flat_map(|r| r.1.iter().copied()).collect();
    let grad_b: Vec<_> = results.iter().flat_map(|r| r.2.iter().copied()).collect();
    Ok((
        PyArray1::from_vec(py, values),
        vectors_to_numpy(py, &grad_a),
        vectors_to_numpy(py, &grad_b),
    ))
}
