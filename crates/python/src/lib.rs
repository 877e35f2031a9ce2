//! The Python extension module `transsc._core`: numpy in, numpy out, over the workspace's
//! one-call APIs (`metrics`, `cloud::io`, `completion::Completer`,
//! `grasp_quality::GraspPlanner`, `grasp_sim::GraspTrials`). The package `transsc`
//! (`python/transsc/`) wraps it with named results, the shipped model's path and the
//! PyTorch losses (`transsc.torch`).
//!
//! Not for: anything with science of its own. Every function converts its arrays, releases
//! the GIL, calls one library function and converts back; errors become `ValueError` (bad
//! arguments or files) or `OSError` (files that cannot be read or written).
//!
//! Built by maturin (`pip install ./crates/python`); tested by pytest (`crates/python/tests`),
//! not by `cargo test`, which cannot link an extension module without libpython.

#![warn(missing_docs)]
#![cfg_attr(not(test), deny(clippy::print_stdout))]

mod arrays;
mod cloud;
mod completion;
mod errors;
mod grasps;
mod metrics;

use pyo3::prelude::*;

/// The module `transsc._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(metrics::emd, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::emd_batch, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::chamfer, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::chamfer_batch, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::fscore, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::fscore_batch, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::emd_with_gradients, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::chamfer_with_gradients, m)?)?;
    m.add_function(wrap_pyfunction!(cloud::read_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(cloud::write_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(cloud::farthest_point_sample, m)?)?;
    m.add_function(wrap_pyfunction!(cloud::voxel_down_sample, m)?)?;
    m.add_function(wrap_pyfunction!(cloud::estimate_normals, m)?)?;
    m.add_function(wrap_pyfunction!(grasps::propose_grasps, m)?)?;
    m.add_function(wrap_pyfunction!(grasps::simulate_grasps, m)?)?;
    m.add_class::<completion::PyCompleter>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
