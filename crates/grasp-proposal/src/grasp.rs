//! One parallel-jaw grasp: a hand pose and an opening width.
//!
//! Convention (GPG's): the pose maps the hand frame into the frame of the cloud
//! or mesh. The hand frame's origin is the centre of the palm face between the
//! finger bases (GPG's "bottom"); its x axis is the approach direction (palm →
//! fingertips, pointing into the object), y the closing direction (the fingers
//! move towards each other along ±y), z = x × y (GPG's hand "axis"). Lengths
//! are metres. [`HandGeometry`] gives the finger and palm
//! boxes in this frame.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::{GraspError, Result};
use crate::hand::HandGeometry;

/// A parallel-jaw grasp (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Hand frame → object/cloud frame.
    pub pose: Isometry3<f32>,
    /// Opening between the inner finger faces, metres.
    pub width: f32,
}

impl Grasp {
    /// A grasp from its palm centre, approach and closing directions. The
    /// closing direction is made orthogonal to the approach (Gram–Schmidt);
    /// both are normalised. Fails when either is zero, non-finite or they are
    /// parallel, or when the width is not a finite positive length.
    pub fn from_axes(
        bottom: Point3<f32>,
        approach: Vector3<f32>,
        closing: Vector3<f32>,
        width: f32,
    ) -> Result<Grasp> {
        let invalid = |message: String| GraspError::InvalidInput {
            what: "grasp",
            message,
        };
        if !(width.is_finite() && width > 0.0) {
            return Err(invalid(format!(
                "width must be a finite length > 0 m, got {width}"
            )));
        }
        if !(bottom.coords.iter().all(|v| v.is_finite())) {
            return Err(invalid(format!("palm position is not finite: {bottom:?}")));
        }
        let x = approach
            .try_normalize(1e-9)
            .filter(|v| v.iter().all(|c| c.is_finite()))
            .ok_or_else(|| invalid(format!("approach {approach:?} has no direction")))?;
        let y = (closing - x * x.dot(&closing))
            .try_normalize(1e-6)
            .filter(|v| v.iter().all(|c| c.is_finite()))
            .ok_or_else(|| {
                invalid(format!(
                    "closing {closing:?} is parallel to approach {approach:?} or zero"
                ))
            })?;
        let z = x.cross(&y);
        let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        Ok(Grasp {
            pose: Isometry3::from_parts(
                Translation3::from(bottom.coords),
                UnitQuaternion::from_rotation_matrix(&rotation),
            ),
            width,
        })
    }

    /// Centre of the palm face between the finger bases (the pose's origin).
    pub fn bottom(&self) -> Point3<f32> {
        Point3::from(self.pose.translation.vector)
    }

    /// Unit approach direction (hand x axis) in the object frame.
    pub fn approach(&self) -> Vector3<f32> {
        self.pose.rotation * Vector3::x()
    }

    /// Unit closing direction (hand y axis) in the object frame.
    pub fn closing(&self) -> Vector3<f32> {
        self.pose.rotation * Vector3::y()
    }

    /// Unit hand z axis (approach × closing) in the object frame.
    pub fn minor_axis(&self) -> Vector3<f32> {
        self.pose.rotation * Vector3::z()
    }

    /// Centre of the closing region: half the finger length along the approach.
    pub fn center(&self, hand: &HandGeometry) -> Point3<f32> {
        self.bottom() + self.approach() * (0.5 * hand.hand_depth)
    }

    /// The rotation as a unit quaternion `[w, x, y, z]` (the `grasps --json` order).
    pub fn rotation_wxyz(&self) -> [f32; 4] {
        let q = self.pose.rotation.quaternion();
        [q.w, q.i, q.j, q.k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_are_orthonormalised_and_right_handed() {
        let g = Grasp::from_axes(
            Point3::new(0.1, 0.2, 0.3),
            Vector3::new(0.0, 0.0, -2.0),
            Vector3::new(1.0, 0.0, 0.5),
            0.04,
        )
        .unwrap();
        assert!((g.approach() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6);
        assert!((g.closing() - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-6);
        assert!((g.minor_axis() - g.approach().cross(&g.closing())).norm() < 1e-6);
        assert!((g.bottom() - Point3::new(0.1, 0.2, 0.3)).norm() < 1e-7);
        let c = g.center(&HandGeometry::default());
        assert!((c - Point3::new(0.1, 0.2, 0.3 - 0.0625)).norm() < 1e-6);
        let [w, x, y, z] = g.rotation_wxyz();
        assert!(((w * w + x * x + y * y + z * z) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn degenerate_axes_and_widths_are_refused() {
        let p = Point3::origin();
        for bad in [
            Grasp::from_axes(p, Vector3::x(), Vector3::x() * 3.0, 0.04),
            Grasp::from_axes(p, Vector3::zeros(), Vector3::y(), 0.04),
            Grasp::from_axes(p, Vector3::x(), Vector3::y(), 0.0),
            Grasp::from_axes(p, Vector3::x(), Vector3::y(), f32::NAN),
        ] {
            assert!(
                matches!(bad, Err(crate::GraspError::InvalidInput { .. })),
                "{bad:?}"
            );
        }
        let e = Grasp::from_axes(p, Vector3::x(), Vector3::y(), -1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("width"), "{e}");
    }
}
