//! `Completer`: a trained completion model, metres in, metres out.

use std::path::PathBuf;

use cloud::PointCloud;
use completion::CompletionError;
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{self, to_numpy};
use crate::errors::io_or_value_error;

fn completion_error(e: CompletionError) -> PyErr {
    let source = match &e {
        CompletionError::Io { source, .. } => Some(source),
        _ => None,
    };
    io_or_value_error(&e, source)
}

/// A loaded model (`completion::Completer`): the checkpoint's network with the
/// normalisation it was trained with. `transsc.Completer` wraps it.
#[pyclass(name = "Completer", module = "transsc._core", frozen)]
pub struct PyCompleter {
    inner: completion::Completer,
    path: PathBuf,
}

#[pymethods]
impl PyCompleter {
    /// Loads the checkpoint at `path` to run on `threads` threads (1: the caller's).
    #[new]
    #[pyo3(signature = (path, threads=1))]
    fn new(py: Python<'_>, path: PathBuf, threads: usize) -> PyResult<Self> {
        let inner = py
            .detach(|| completion::Completer::load(&path)?.with_threads(threads))
            .map_err(completion_error)?;
        Ok(PyCompleter { inner, path })
    }

    /// The completion of `points` (a partial view of one object, `(N, 3)` metres): the
    /// network's output points in the same frame, metres. `seed` fixes the input resampling
    /// and the decoder's seed points; with `min_points`, completions with seeds `seed,
    /// seed + 1, ...` are gathered until there are at least that many points.
    #[pyo3(signature = (points, seed=0, min_points=None))]
    fn complete<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        seed: u64,
        min_points: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let partial = PointCloud::new(arrays::points(points, "points")?);
        let completed = py
            .detach(|| match min_points {
                None => self.inner.complete(&partial, seed),
                Some(n) => self.inner.complete_dense(&partial, seed, n),
            })
            .map_err(completion_error)?;
        Ok(to_numpy(py, completed.points()))
    }

    /// The completion snapped onto `points` and fused with them by what a camera at
    /// `viewpoint` could see (`completion::Completer::complete_fused`): the seen points
    /// first, then the completion points the view could not rule out, and the counts.
    /// `whole_silhouette`: the object stood alone and wholly inside the image
    /// (`completion::Silhouette::Whole`), so points outside the seen silhouette go too.
    #[pyo3(signature = (points, viewpoint=(0.0, 0.0, 0.0), seed=0, whole_silhouette=false))]
    fn complete_fused<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        viewpoint: (f32, f32, f32),
        seed: u64,
        whole_silhouette: bool,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyDict>)> {
        let partial = PointCloud::new(arrays::points(points, "points")?);
        let eye = nalgebra::Point3::new(viewpoint.0, viewpoint.1, viewpoint.2);
        let silhouette = if whole_silhouette {
            completion::Silhouette::Whole
        } else {
            completion::Silhouette::Partial
        };
        let fused = py
            .detach(|| {
                self.inner
                    .complete_fused_in(&partial, &eye, silhouette, seed)
            })
            .map_err(completion_error)?;
        let info = PyDict::new(py);
        let v = fused.visibility;
        info.set_item("seen_points", partial.len())?;
        info.set_item("occluded_kept", v.occluded_kept)?;
        info.set_item("outside_kept", v.outside_kept)?;
        info.set_item("outside_dropped", v.outside_dropped)?;
        info.set_item("free_space_dropped", v.free_space_dropped)?;
        info.set_item("on_surface_dropped", v.on_surface_dropped)?;
        let t = fused.snap.translation;
        info.set_item("snap_translation_m", (t.x, t.y, t.z))?;
        Ok((to_numpy(py, fused.cloud.points()), info))
    }

    /// Points the network outputs per completion.
    #[getter]
    fn output_points(&self) -> usize {
        self.inner.net().output_points()
    }

    /// Points the network takes (the partial is resampled to this many).
    #[getter]
    fn input_points(&self) -> usize {
        self.inner.settings().input_points
    }

    /// The checkpoint file.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    fn __repr__(&self) -> String {
        format!(
            "Completer({:?}, input_points={}, output_points={})",
            self.path.display().to_string(),
            self.input_points(),
            self.output_points()
        )
    }
}
