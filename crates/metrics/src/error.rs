//! The one error type of the metrics crate.
//!
//! Every entry point validates its inputs before computing anything, so a
//! metric never silently returns NaN or a meaningless number: a wrong call
//! gives one of these variants, naming the argument (`pred`, `gt`, `a`, `b`,
//! `assignment`, ...) exactly as the function signature spells it.

/// Errors from metric and loss computations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// Two clouds that must have equal sizes (EMD is a bijection) do not.
    #[error("{first} has {first_len} points but {second} has {second_len}; EMD needs equal sizes")]
    SizeMismatch {
        /// Argument name of the first cloud.
        first: &'static str,
        /// Number of points in the first cloud.
        first_len: usize,
        /// Argument name of the second cloud.
        second: &'static str,
        /// Number of points in the second cloud.
        second_len: usize,
    },
    /// A cloud has no points, so no mean distance is defined.
    #[error("{argument} is an empty point cloud")]
    EmptyCloud {
        /// Argument name of the empty cloud.
        argument: &'static str,
    },
    /// A coordinate is NaN, infinite, or beyond ±10¹⁸ m (where f32 squared
    /// distances overflow).
    #[error("{argument} point {index} has a non-finite coordinate (or one beyond ±1e18 m)")]
    NonFinite {
        /// Argument name of the cloud.
        argument: &'static str,
        /// Index of the offending point.
        index: usize,
    },
    /// A numeric parameter or an assignment is outside its valid range.
    #[error("invalid {name}: {message}")]
    InvalidParameter {
        /// Name of the parameter or argument.
        name: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// One pair of a batch failed; `index` is its position in the batch.
    #[error("batch pair {index}: {source}")]
    InPair {
        /// Position of the failing pair in the batch.
        index: usize,
        #[source]
        /// The pair's own error.
        source: Box<MetricsError>,
    },
}

impl MetricsError {
    pub(crate) fn invalid(name: &'static str, message: impl Into<String>) -> Self {
        MetricsError::InvalidParameter {
            name,
            message: message.into(),
        }
    }
}

/// Result alias for the metrics crate.
pub type Result<T> = std::result::Result<T, MetricsError>;
