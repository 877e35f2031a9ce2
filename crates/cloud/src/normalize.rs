//! Normalisation into the unit ball, and back.
//!
//! The TransSC network sees coordinates in `[-1, 1]` (its decoder ends in `tanh`),
//! so clouds are moved and scaled into the unit ball before inference and the
//! prediction is mapped back to metres afterwards with the same parameters.
//!
//! Convention: `normalised = (p − center) / scale`, where `center` is the centre of
//! the axis-aligned bounding box and `scale` the largest distance (metres) from it
//! to a point. The box centre, rather than the centroid, is used because it depends
//! only on the cloud's extent: a partial view sampled densely near the camera
//! would drag a centroid towards that side. Normals are unchanged by a translation
//! plus uniform scale, so they are passed through.

use nalgebra::Point3;

use crate::error::{CloudError, Result};
use crate::point_cloud::{PointCloud, aabb, check_finite_points};

/// The translation and uniform scale that map a cloud into the unit ball.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitSphereNormalization {
    /// Centre of the original cloud's bounding box, metres.
    pub center: Point3<f32>,
    /// Largest distance from `center` to a point, metres (> 0).
    pub scale: f32,
}

impl UnitSphereNormalization {
    /// Fits the normalisation to `points`. `scale` is the largest centre-to-point
    /// distance, rounded up by the few ULPs needed for every normalised point to
    /// have norm ≤ 1 in f32 arithmetic.
    ///
    /// Errors: no points, a non-finite coordinate, or all points identical (no
    /// extent to scale).
    pub fn fit(points: &[Point3<f32>]) -> Result<Self> {
        check_finite_points(points)?;
        let Some((lo, hi)) = aabb(points) else {
            return Err(CloudError::Empty {
                operation: "UnitSphereNormalization::fit",
            });
        };
        let center =
            Point3::from(((lo.coords.cast::<f64>() + hi.coords.cast::<f64>()) * 0.5).cast::<f32>());
        let max_dist = points
            .iter()
            .map(|p| (p.coords.cast::<f64>() - center.coords.cast::<f64>()).norm())
            .fold(0.0f64, f64::max);
        if max_dist <= 0.0 {
            return Err(CloudError::invalid(
                "points",
                "all points coincide, so there is no extent to scale to the unit sphere",
            ));
        }
        if !(max_dist as f32).is_finite() {
            return Err(CloudError::invalid(
                "points",
                format!("extent {max_dist} m does not fit in f32"),
            ));
        }
        let mut n = UnitSphereNormalization {
            center,
            scale: max_dist as f32,
        };
        while points.iter().any(|p| n.apply_point(p).coords.norm() > 1.0) {
            n.scale = n.scale.next_up();
        }
        Ok(n)
    }

    /// Maps a point in metres into the unit ball.
    pub fn apply_point(&self, p: &Point3<f32>) -> Point3<f32> {
        Point3::from((p - self.center) / self.scale)
    }

    /// Maps a normalised point back to metres.
    pub fn undo_point(&self, p: &Point3<f32>) -> Point3<f32> {
        self.center + p.coords * self.scale
    }

    /// The cloud mapped into the unit ball (normals and colours unchanged).
    pub fn apply(&self, cloud: &PointCloud) -> PointCloud {
        let mut out = cloud.clone();
        for p in out.points_mut() {
            *p = self.apply_point(p);
        }
        out
    }

    /// The cloud mapped back to metres (normals and colours unchanged).
    pub fn undo(&self, cloud: &PointCloud) -> PointCloud {
        let mut out = cloud.clone();
        for p in out.points_mut() {
            *p = self.undo_point(p);
        }
        out
    }
}

/// Fits a [`UnitSphereNormalization`] to `cloud` and applies it; keep the returned
/// parameters to map predictions back with [`UnitSphereNormalization::undo`].
pub fn normalize_to_unit_sphere(
    cloud: &PointCloud,
) -> Result<(PointCloud, UnitSphereNormalization)> {
    let n = UnitSphereNormalization::fit(cloud.points())?;
    Ok((n.apply(cloud), n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_centre_and_max_distance() {
        // Box centre (1, 0, 0) even though most points sit at x = 0.
        let pts = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(1.0, 0.5, 0.0),
        ];
        let n = UnitSphereNormalization::fit(&pts).unwrap();
        assert_eq!(n.center, Point3::new(1.0, 0.25, 0.0));
        let expected = (1.0f32 + 0.0625).sqrt();
        assert!((n.scale - expected).abs() <= 4.0 * f32::EPSILON * expected);
        let far = n.apply_point(&Point3::new(2.0, 0.0, 0.0));
        assert!((far.coords.norm() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn errors() {
        assert!(matches!(
            UnitSphereNormalization::fit(&[]),
            Err(CloudError::Empty { .. })
        ));
        assert!(matches!(
            UnitSphereNormalization::fit(&[Point3::new(1.0, 2.0, 3.0); 4]),
            Err(CloudError::InvalidParameter { .. })
        ));
        assert!(matches!(
            UnitSphereNormalization::fit(&[Point3::origin(), Point3::new(f32::NAN, 0.0, 0.0)]),
            Err(CloudError::NonFinite { index: 1, .. })
        ));
    }
}
