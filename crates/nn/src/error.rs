//! The crate's error type: every user-facing shape or parameter mistake becomes an [`NnError`]
//! naming the buffer or setting at fault and what was expected, instead of a panic.

use thiserror::Error;

/// Errors from layer calls, the parameter store and the optimiser.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum NnError {
    /// A buffer's length does not match the shape given in the call.
    #[error("{op}: buffer `{buffer}` has {got} elements, expected {expected} ({shape})")]
    Shape {
        /// The operation that checked the buffer, e.g. `linear_forward`.
        op: &'static str,
        /// The argument's name, e.g. `weight`.
        buffer: &'static str,
        /// Elements the shape implies.
        expected: usize,
        /// Elements the buffer has.
        got: usize,
        /// The shape in words, e.g. `[rows=16, c_in=3]`.
        shape: String,
    },
    /// A size or setting is out of its valid range (zero channels, heads not dividing the model
    /// width, a dropout probability outside [0, 1), ...).
    #[error("{op}: invalid `{name}`: {message}")]
    InvalidParameter {
        /// The operation that rejected the value.
        op: &'static str,
        /// The parameter's name.
        name: &'static str,
        /// What was expected.
        message: String,
    },
    /// A named parameter or buffer is not in the store.
    #[error("no parameter or buffer named `{name}` in the store")]
    UnknownName {
        /// The name looked up.
        name: String,
    },
    /// A name was registered twice in one store.
    #[error("the name `{name}` is already registered in the store")]
    DuplicateName {
        /// The repeated name.
        name: String,
    },
    /// A handle was used with a store it does not belong to (its range lies outside the store).
    #[error(
        "handle `{what}` (offset {offset}, length {len}) lies outside the store of {store_len} values"
    )]
    ForeignHandle {
        /// Which kind of handle.
        what: &'static str,
        /// The handle's offset.
        offset: usize,
        /// The handle's length.
        len: usize,
        /// Values in the store.
        store_len: usize,
    },
    /// Optimiser state and parameter store disagree in size.
    #[error("optimiser state holds {state} values but the store has {params} parameters")]
    StateMismatch {
        /// Values in the optimiser's moment buffers.
        state: usize,
        /// Trainable values in the store.
        params: usize,
    },
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, NnError>;

/// Checks that `buf` holds exactly `expected` elements.
pub(crate) fn check_len(
    op: &'static str,
    buffer: &'static str,
    got: usize,
    expected: usize,
    shape: impl FnOnce() -> String,
) -> Result<()> {
    if got == expected {
        Ok(())
    } else {
        Err(NnError::Shape {
            op,
            buffer,
            expected,
            got,
            shape: shape(),
        })
    }
}

/// Checks that a size is non-zero.
pub(crate) fn check_nonzero(op: &'static str, name: &'static str, value: usize) -> Result<()> {
    if value == 0 {
        Err(NnError::InvalidParameter {
            op,
            name,
            message: "must be at least 1".into(),
        })
    } else {
        Ok(())
    }
}

/// Multiplies sizes, reporting overflow as an invalid parameter instead of wrapping.
pub(crate) fn checked_product(
    op: &'static str,
    name: &'static str,
    dims: &[usize],
) -> Result<usize> {
    dims.iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| NnError::InvalidParameter {
            op,
            name,
            message: format!("the product of {dims:?} overflows usize"),
        })
}
