//! A pinhole camera in the OpenCV convention, and a look-at pose for it.
//!
//! Camera frame: the camera looks along +z, x points right in the image and y
//! points down. Pixel coordinates `(u, v)`: u to the right (columns), v down
//! (rows), with the centre of pixel column `i`, row `j` at `(u, v) = (i, j)`,
//! as OpenCV's `projectPoints`. Depth is the z coordinate in the camera frame
//! (distance along the optical axis, not along the ray), metres.
//!
//! Poses are `world_from_camera` (camera-to-world): applied to a point in the
//! camera frame they give it in the world frame.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::error::{CloudError, Result};

/// Intrinsics of an ideal pinhole camera without distortion: focal lengths and
/// principal point in pixels, image size in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// Horizontal focal length, pixels.
    pub fx: f32,
    /// Vertical focal length, pixels.
    pub fy: f32,
    /// Principal point, column, pixels.
    pub cx: f32,
    /// Principal point, row, pixels.
    pub cy: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// Largest image side accepted, to bound depth-buffer allocations.
pub const MAX_IMAGE_SIDE: u32 = 16_384;

impl PinholeCamera {
    /// The YCB-Video dataset's camera (its intrinsics for data_syn and most real
    /// sequences): 640 × 480.
    pub fn ycb_video() -> Self {
        PinholeCamera {
            fx: 1066.778,
            fy: 1067.487,
            cx: 312.9869,
            cy: 241.3109,
            width: 640,
            height: 480,
        }
    }

    /// Checks the focal lengths are positive and finite, the principal point is
    /// finite and the image is 1 to [`MAX_IMAGE_SIDE`] pixels on each side.
    pub fn validate(&self) -> Result<()> {
        for (name, f) in [("camera.fx", self.fx), ("camera.fy", self.fy)] {
            if !(f.is_finite() && f > 0.0) {
                return Err(CloudError::invalid(
                    name,
                    format!("{f} px is not a positive focal length"),
                ));
            }
        }
        for (name, c) in [("camera.cx", self.cx), ("camera.cy", self.cy)] {
            if !c.is_finite() {
                return Err(CloudError::invalid(name, format!("{c} px is not finite")));
            }
        }
        for (name, side) in [("camera.width", self.width), ("camera.height", self.height)] {
            if !(1..=MAX_IMAGE_SIDE).contains(&side) {
                return Err(CloudError::invalid(
                    name,
                    format!("{side} px is outside [1, {MAX_IMAGE_SIDE}]"),
                ));
            }
        }
        Ok(())
    }

    /// Pixel coordinates `(u, v)` of a point given in the camera frame, or `None`
    /// when it is not in front of the camera (z ≤ 0 or not finite). The result
    /// may lie outside the image; see [`PinholeCamera::contains`].
    pub fn project(&self, p_cam: &Point3<f32>) -> Option<(f32, f32)> {
        if !(p_cam.z > 0.0 && p_cam.coords.iter().all(|c| c.is_finite())) {
            return None;
        }
        Some((
            self.fx * p_cam.x / p_cam.z + self.cx,
            self.fy * p_cam.y / p_cam.z + self.cy,
        ))
    }

    /// The camera-frame point seen at pixel `(u, v)` with depth `depth_m` (its z).
    pub fn back_project(&self, u: f32, v: f32, depth_m: f32) -> Point3<f32> {
        Point3::new(
            (u - self.cx) / self.fx * depth_m,
            (v - self.cy) / self.fy * depth_m,
            depth_m,
        )
    }

    /// Whether `(u, v)` falls on a pixel of the image (within half a pixel of a
    /// pixel centre).
    pub fn contains(&self, u: f32, v: f32) -> bool {
        (-0.5..self.width as f32 - 0.5).contains(&u)
            && (-0.5..self.height as f32 - 0.5).contains(&v)
    }
}

/// The camera-to-world pose of a camera at `eye` looking at `target`, with the
/// image's up (camera -y) as close to `up` as possible: camera +z points from
/// `eye` to `target`, camera +x is `forward × up` (image right).
///
/// Errors when `eye` and `target` coincide, `up` is (nearly) parallel to the
/// viewing direction, or an input is not finite.
pub fn look_at(
    eye: &Point3<f32>,
    target: &Point3<f32>,
    up: &Vector3<f32>,
) -> Result<Isometry3<f32>> {
    let finite = eye
        .iter()
        .chain(target.iter())
        .chain(up.iter())
        .all(|c| c.is_finite());
    if !finite {
        return Err(CloudError::invalid(
            "look_at",
            "eye, target and up must be finite",
        ));
    }
    let forward = (target - eye).try_normalize(1e-9).ok_or_else(|| {
        CloudError::invalid("look_at", format!("eye {eye} and target {target} coincide"))
    })?;
    let right = forward.cross(up).try_normalize(1e-6).ok_or_else(|| {
        CloudError::invalid(
            "look_at",
            format!("up {up} is parallel to the viewing direction {forward}"),
        )
    })?;
    let down = forward.cross(&right);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
    Ok(Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_and_back_project_invert_each_other() {
        let cam = PinholeCamera::ycb_video();
        for p in [
            Point3::new(0.1f32, -0.05, 0.7),
            Point3::new(-0.2, 0.15, 1.3),
            Point3::new(0.0, 0.0, 0.2),
        ] {
            let (u, v) = cam.project(&p).unwrap();
            let q = cam.back_project(u, v, p.z);
            assert!((q - p).norm() < 1e-6, "{p} -> ({u}, {v}) -> {q}");
        }
        // The principal point is the image of the optical axis.
        let (u, v) = cam.project(&Point3::new(0.0, 0.0, 2.0)).unwrap();
        assert_eq!((u, v), (cam.cx, cam.cy));
        assert!(cam.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(cam.project(&Point3::new(0.0, 0.0, 0.0)).is_none());
        assert!(cam.project(&Point3::new(f32::NAN, 0.0, 1.0)).is_none());
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target_with_up_above() {
        let cam = PinholeCamera::ycb_video();
        let eye = Point3::new(0.6f32, -0.4, 0.5);
        let target = Point3::new(0.0f32, 0.05, 0.08);
        let pose = look_at(&eye, &target, &Vector3::z()).unwrap();
        assert!((pose * Point3::origin() - eye).norm() < 1e-6);
        let camera_from_world = pose.inverse();
        let (u, v) = cam.project(&(camera_from_world * target)).unwrap();
        assert!((u - cam.cx).abs() < 1e-3 && (v - cam.cy).abs() < 1e-3);
        // A point straight above the target appears higher in the image (smaller v).
        let (_, v_above) = cam
            .project(&(camera_from_world * (target + Vector3::new(0.0, 0.0, 0.05))))
            .unwrap();
        assert!(v_above < v);
        // Image right is forward × up: looking along +y from -y, world +x is right.
        let pose = look_at(
            &Point3::new(0.0, -1.0, 0.0),
            &Point3::origin(),
            &Vector3::z(),
        )
        .unwrap();
        let (u_right, _) = cam
            .project(&(pose.inverse() * Point3::new(0.1, 0.0, 0.0)))
            .unwrap();
        assert!(u_right > cam.cx);
    }

    #[test]
    fn bad_look_at_and_intrinsics_are_errors() {
        let p = Point3::new(1.0f32, 2.0, 3.0);
        assert_err!(
            look_at(&p, &p, &Vector3::z()),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            look_at(
                &Point3::origin(),
                &Point3::new(0.0, 0.0, 1.0),
                &Vector3::z()
            ),
            crate::CloudError::InvalidParameter { .. }
        );
        assert_err!(
            look_at(
                &Point3::origin(),
                &Point3::new(f32::NAN, 0.0, 1.0),
                &Vector3::z()
            ),
            crate::CloudError::InvalidParameter { .. }
        );
        assert!(PinholeCamera::ycb_video().validate().is_ok());
        let bad = PinholeCamera {
            fx: 0.0,
            ..PinholeCamera::ycb_video()
        };
        assert!(matches!(
            bad.validate(),
            Err(CloudError::InvalidParameter {
                name: "camera.fx",
                ..
            })
        ));
        let bad = PinholeCamera {
            width: 0,
            ..PinholeCamera::ycb_video()
        };
        assert_err!(bad.validate(), crate::CloudError::InvalidParameter { .. });
    }
}
