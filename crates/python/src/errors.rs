//! The library's typed errors as Python exceptions, and the `threads=` pool.
//!
//! A file that cannot be opened or written is an `OSError` (`FileNotFoundError` when it does
//! not exist); everything the caller passed wrongly (a shape, a NaN, a parameter, a file that
//! is not what it should be) is a `ValueError`. The message is the library's, which names
//! the file, line or argument.

use std::fmt::Display;

use pyo3::PyErr;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};

/// A `ValueError` carrying `e`'s message.
pub fn value_error(e: impl Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// An error whose cause is the I/O failure `source` (when there is one): `FileNotFoundError`
/// for a missing file, `OSError` for any other, and `ValueError` when it is no I/O failure.
pub fn io_or_value_error(e: impl Display, source: Option<&std::io::Error>) -> PyErr {
    match source {
        Some(io) if io.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        Some(_) => PyOSError::new_err(e.to_string()),
        None => value_error(e),
    }
}

/// A cloud-crate error: I/O failures as `OSError`, the rest as `ValueError`.
pub fn cloud_error(e: cloud::CloudError) -> PyErr {
    let source = match &e {
        cloud::CloudError::Io { source, .. } => Some(source),
        _ => None,
    };
    io_or_value_error(&e, source)
}

/// Runs `job` on a pool of `threads` workers of its own, or on rayon's global pool (every
/// core) when `threads` is `None`. The results never depend on the count.
pub fn on_threads<T: Send>(
    threads: Option<usize>,
    job: impl FnOnce() -> Result<T, PyErr> + Send,
) -> Result<Result<T, PyErr>, PyErr> {
    match threads {
        None => Ok(job()),
        Some(0) => Err(PyValueError::new_err("threads: expected at least 1")),
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| PyOSError::new_err(format!("starting {n} threads: {e}")))?;
            Ok(pool.install(job))
        }
    }
}
