//! Input checks shared by every entry point, so each metric rejects empty,
//! non-finite or mismatched clouds the same way before any arithmetic.

use nalgebra::Point3;

use crate::error::{MetricsError, Result};

/// Largest coordinate magnitude accepted (m): squared differences of larger
/// ones overflow f32, so nearest neighbours could not be told apart.
pub(crate) const MAX_COORDINATE_M: f32 = 1e18;

/// Fails on an empty cloud or on the first point with a coordinate that is
/// NaN, infinite or beyond ±[`MAX_COORDINATE_M`].
pub(crate) fn cloud(points: &[Point3<f32>], argument: &'static str) -> Result<()> {
    if points.is_empty() {
        return Err(MetricsError::EmptyCloud { argument });
    }
    if points.len() > u32::MAX as usize {
        // Indices (assignments, nearest neighbours) are u32.
        return Err(MetricsError::invalid(
            argument,
            format!("{} points; at most 2^32 - 1 are supported", points.len()),
        ));
    }
    let usable = |c: &f32| c.abs() <= MAX_COORDINATE_M;
    match points.iter().position(|p| !p.coords.iter().all(usable)) {
        Some(index) => Err(MetricsError::NonFinite { argument, index }),
        None => Ok(()),
    }
}

/// Validates two clouds that may differ in size (Chamfer, F-score).
pub(crate) fn pair(
    first: &[Point3<f32>],
    first_name: &'static str,
    second: &[Point3<f32>],
    second_name: &'static str,
) -> Result<()> {
    cloud(first, first_name)?;
    cloud(second, second_name)
}

/// Validates two clouds that must have equal sizes (EMD).
pub(crate) fn equal_pair(
    first: &[Point3<f32>],
    first_name: &'static str,
    second: &[Point3<f32>],
    second_name: &'static str,
) -> Result<()> {
    if first.len() != second.len() {
        return Err(MetricsError::SizeMismatch {
            first: first_name,
            first_len: first.len(),
            second: second_name,
            second_len: second.len(),
        });
    }
    pair(first, first_name, second, second_name)
}

/// Checks that `assignment` is a permutation of `0..n`.
pub(crate) fn permutation(assignment: &[u32], n: usize) -> Result<()> {
    if assignment.len() != n {
        return Err(MetricsError::invalid(
            "assignment",
            format!(
                "has {} entries but the clouds have {n} points",
                assignment.len()
            ),
        ));
    }
    let mut seen = vec![false; n];
    for (i, &j) in assignment.iter().enumerate() {
        let Some(slot) = seen.get_mut(j as usize) else {
            return Err(MetricsError::invalid(
                "assignment",
                format!("entry {i} is {j}, not below {n}"),
            ));
        };
        if *slot {
            return Err(MetricsError::invalid(
                "assignment",
                format!("entry {i} repeats target {j}; EMD needs a bijection"),
            ));
        }
        *slot = true;
    }
    Ok(())
}

/// Checks a length parameter in metres: finite and strictly positive.
pub(crate) fn positive_length(value: f32, name: &'static str) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(MetricsError::invalid(
            name,
            format!("{value} m; expected a finite length > 0 m"),
        ))
    }
}
