//! Files and geometry of the `cloud` crate: `read_cloud`, `write_cloud`,
//! `farthest_point_sample`, `voxel_down_sample`, `estimate_normals`.

use std::path::PathBuf;

use cloud::PointCloud;
use cloud::normals::NeighborSearch;
use nalgebra::{Point3, Vector3};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::arrays::{self, to_numpy, vectors_to_numpy};
use crate::errors::{cloud_error, on_threads};

/// The points of a cloud file (PLY, PCD, NPY, XYZ/XYZN/XYZRGB/TXT, PTS, OBJ vertices, STL
/// vertices), `(N, 3)` float32; with `normals=True` also its `(N, 3)` normals (`None` when
/// the file has none). Points with a NaN or infinite coordinate are dropped, as Open3D does.
#[pyfunction]
#[pyo3(signature = (path, normals=false))]
pub fn read_cloud(py: Python<'_>, path: PathBuf, normals: bool) -> PyResult<Py<PyAny>> {
    let cloud = py
        .detach(|| cloud::io::read_point_cloud(&path))
        .map_err(cloud_error)?;
    let points = to_numpy(py, cloud.points()).into_any().unbind();
    if !normals {
        return Ok(points);
    }
    let normals = match cloud.normals() {
        Some(n) => vectors_to_numpy(py, n).into_any().unbind(),
        None => py.None(),
    };
    Ok((points, normals).into_pyobject(py)?.into_any().unbind())
}

/// Writes `points` (and optional `normals`, both `(N, 3)`) in the format the extension names
/// (PLY and PCD binary, NPY, XYZ/XYZN, PTS), replacing the file atomically.
#[pyfunction]
#[pyo3(signature = (path, points, normals=None))]
pub fn write_cloud(
    py: Python<'_>,
    path: PathBuf,
    points: &Bound<'_, PyAny>,
    normals: Option<&Bound<'_, PyAny>>,
) -> PyResult<()> {
    let mut cloud = PointCloud::new(arrays::points(points, "points")?);
    if let Some(normals) = normals {
        let n: Vec<Vector3<f32>> = arrays::points(normals, "normals")?
            .into_iter()
            .map(|p| p.coords)
            .collect();
        cloud.set_normals(Some(n)).map_err(cloud_error)?;
    }
    py.detach(|| cloud::io::write_point_cloud(&path, &cloud))
        .map_err(cloud_error)
}

/// Exact farthest-point sampling of `n` points starting at `start_index` (Open3D's rule):
/// the `(n, 3)` points in selection order, or their indices with `return_indices=True`.
#[pyfunction]
#[pyo3(signature = (points, n, start_index=0, return_indices=false))]
pub fn farthest_point_sample(
    py: Python<'_>,
    points: &Bound<'_, PyAny>,
    n: usize,
    start_index: usize,
    return_indices: bool,
) -> PyResult<Py<PyAny>> {
    let points = arrays::points(points, "points")?;
    let indices = py
        .detach(|| cloud::fps::farthest_point_down_sample_from(&points, n, start_index))
        .map_err(cloud_error)?;
    if return_indices {
        let idx: Vec<i64> = indices.iter().map(|&i| i as i64).collect();
        return Ok(PyArray1::from_vec(py, idx).into_any().unbind());
    }
    let picked: Vec<Point3<f32>> = indices.iter().map(|&i| points[i]).collect();
    Ok(to_numpy(py, &picked).into_any().unbind())
}

/// The centroid of the points in each cube of side `voxel_size` metres (Open3D's grid),
/// ordered by voxel (x, then y, then z).
#[pyfunction]
pub fn voxel_down_sample<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    voxel_size: f32,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let cloud = PointCloud::new(arrays::points(points, "points")?);
    let down = py
        .detach(|| cloud::filters::voxel_down_sample(&cloud, voxel_size))
        .map_err(cloud_error)?;
    Ok(to_numpy(py, down.points()))
}

/// Unit normals by PCA of each point's neighbours: the `knn` nearest, or with `radius` the
/// `knn` nearest within `radius` metres (Open3D's hybrid search). With `camera` (a position,
/// metres) each normal is turned towards it, as for a single view.
#[pyfunction]
#[pyo3(signature = (points, knn=30, radius=None, camera=None, threads=None))]
pub fn estimate_normals<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    knn: usize,
    radius: Option<f32>,
    camera: Option<[f32; 3]>,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let mut cloud = PointCloud::new(arrays::points(points, "points")?);
    let search = match radius {
        None => NeighborSearch::Knn(knn),
        Some(radius) => NeighborSearch::Hybrid {
            radius,
            max_nn: knn,
        },
    };
    if let Some(c) = camera
        && !c.iter().all(|v| v.is_finite())
    {
        return Err(PyValueError::new_err(format!(
            "camera: expected a finite position (x, y, z) in metres, got {c:?}"
        )));
    }
    py.detach(|| {
        on_threads(threads, || {
            cloud::normals::estimate_normals(&mut cloud, search).map_err(cloud_error)?;
            if let Some([x, y, z]) = camera {
                cloud::normals::orient_normals_towards_camera_location(
                    &mut cloud,
                    Point3::new(x, y, z),
                )
                .map_err(cloud_error)?;
            }
            Ok(())
        })
    })??;
    let normals = cloud.normals().unwrap_or_default();
    Ok(vectors_to_numpy(py, normals))
}
