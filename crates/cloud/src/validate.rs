//! Plausibility checks on clouds read from files, for commands that need metres.
//!
//! A file in millimetres, a corrupt float or one far outlier all read without
//! error and then silently ruin everything downstream (voxel sizes, normalisation,
//! grasp widths), so commands call [`check_metric_extent`] right after reading.

use std::path::Path;

use nalgebra::Point3;

use crate::error::{CloudError, Result};
use crate::point_cloud::PointCloud;

/// Smallest plausible bounding-box diagonal of an object cloud in metres (1 mm).
pub const MIN_EXTENT_M: f64 = 1e-3;
/// Largest plausible bounding-box diagonal of a cloud in metres (100 m).
pub const MAX_EXTENT_M: f64 = 100.0;

const EXPECTED: &str = "metres with an extent between 1 mm and 100 m";

/// Checks that `cloud` (read from `source`, named in the error) looks like
/// metres: every coordinate finite and the bounding-box diagonal within
/// [`MIN_EXTENT_M`]..=[`MAX_EXTENT_M`]. The error names the first non-finite
/// point, or the point farthest from the per-axis median (the one that makes
/// the cloud so wide, if it is an outlier). An empty cloud is
/// [`CloudError::Empty`].
pub fn check_metric_extent(cloud: &PointCloud, source: &Path) -> Result<()> {
    let points = cloud.points();
    if points.is_empty() {
        return Err(CloudError::Empty {
            operation: "check_metric_extent",
        });
    }
    let out_of_range = |what: String, value: f64, hint: &str| CloudError::OutOfRange {
        path: source.to_path_buf(),
        what,
        value,
        expected: format!("{EXPECTED}{hint}"),
    };
    if let Some((i, p)) = points
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
    {
        return Err(out_of_range(
            format!("point {i} at {} is not finite", show(p)),
            f64::NAN,
            "",
        ));
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(f64::from(p[k]));
            hi[k] = hi[k].max(f64::from(p[k]));
        }
    }
    // In f64: an f32 coordinate near f32::MAX squares past f32's range.
    let extent = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt();
    if (MIN_EXTENT_M..=MAX_EXTENT_M).contains(&extent) {
        return Ok(());
    }
    let (i, p) = farthest_from_median(points);
    if extent > MAX_EXTENT_M {
        let hint = if (MIN_EXTENT_M..=MAX_EXTENT_M).contains(&(extent / 1000.0)) {
            " (is the file in millimetres?)"
        } else {
            " (an outlier or a corrupt value?)"
        };
        Err(out_of_range(
            format!(
                "point {i} at {} m makes the cloud {extent:.3e} m wide",
                show(p)
            ),
            extent,
            hint,
        ))
    } else {
        Err(out_of_range(
            format!(
                "the cloud is only {extent:.3e} m wide (point {i}, farthest out, is at {} m)",
                show(p)
            ),
            extent,
            " (is the file in kilometres, or all one point?)",
        ))
    }
}

/// The point farthest from the per-axis median, which outliers cannot drag.
fn farthest_from_median(points: &[Point3<f32>]) -> (usize, &Point3<f32>) {
    let mut median = [0f64; 3];
    for (k, m) in median.iter_mut().enumerate() {
        let mut axis: Vec<f64> = points.iter().map(|p| f64::from(p[k])).collect();
        let mid = axis.len() / 2;
        *m = *axis.select_nth_unstable_by(mid, f64::total_cmp).1;
    }
    let dist = |p: &Point3<f32>| {
        (0..3)
            .map(|k| (f64::from(p[k]) - median[k]).powi(2))
            .sum::<f64>()
    };
    points
        .iter()
        .enumerate()
        .max_by(|a, b| dist(a.1).total_cmp(&dist(b.1)))
        .unwrap_or((0, &points[0]))
}

fn show(p: &Point3<f32>) -> String {
    format!("({}, {}, {})", num(p.x), num(p.y), num(p.z))
}

/// Plain for everyday magnitudes, exponent form for huge and tiny ones.
fn num(v: f32) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}
