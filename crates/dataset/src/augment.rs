//! Training-time augmentation of a stored pair that keeps it a view a camera could have
//! taken.
//!
//! A network trained on a few dozen objects learns their shapes; what makes it complete an
//! object it has never seen is variety it cannot memorise. Rendering more scenes adds rest
//! poses and viewpoints but never a new shape. These transforms add shapes and views at no
//! rendering cost, and each is chosen so that the partial stays exactly the surface the
//! camera sees of the transformed object:
//!
//! - **Per-axis scale about the camera centre** (camera axes, each drawn log-uniformly in
//!   `[1/s, s]`): a linear map with positive diagonal sends every ray from the camera centre
//!   to a ray from the camera centre and keeps the order of points along it, so what was
//!   the first surface hit stays the first. This is the scale jitter, made
//!   anisotropic: a uniform scale disappears in the unit-sphere normalisation, a per-axis
//!   one makes a squatter can or a longer bottle.
//! - **Mirror** across the plane through the camera centre that holds the ray to the
//!   object's centre and the camera's `y` (image down) axis: a reflection through the
//!   camera centre maps rays to rays, and this plane keeps the table's side of the image
//!   where it was.
//! - **Roll** about the ray from the camera centre to the object's centre: a rotation about
//!   an axis through the camera centre, so again rays to rays; a small range keeps gravity
//!   roughly where a robot's camera has it.
//!
//! The composed map is linear in the camera frame, `L = S · R · M`, and `R`, `M` fix the
//! object's centre `c`. A sample is stored normalised (`metres = p · scale + center`, in its
//! [`crate::pairs::PairFrame`]'s frame), so [`ViewTransform::stored_affine`] expresses `L` in
//! those units. The result is no longer unit-sphere normalised; training re-normalises each
//! pair from its partial anyway (`completion::InferenceSettings::estimate`).
//!
//! Not here: sensor noise, occlusion by neighbours, rest poses and camera positions, which
//! the scene renderer already varies ([`crate::synthetic`]).

use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Unit, Vector3};
use rand::Rng;

use crate::error::{DatasetError, Result};
use crate::manifest::SampleRecord;

/// How strongly to augment; [`ViewAugmentation::none`] leaves pairs as stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewAugmentation {
    /// Each camera axis is scaled by a factor drawn log-uniformly in `[1/s, s]` (1: none).
    pub axis_scale: f32,
    /// Probability of the mirror.
    pub mirror_probability: f32,
    /// Roll about the ray to the object, uniform in `[-r, r]` radians.
    pub roll_rad: f32,
}

/// One draw of [`ViewAugmentation`]: the transform of a single pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewTransform {
    /// Scale of the camera's x, y and z axes.
    pub axis_scale: Vector3<f32>,
    /// Whether the view is mirrored.
    pub mirror: bool,
    /// Roll about the ray to the object, radians.
    pub roll_rad: f32,
}

impl ViewAugmentation {
    /// No augmentation.
    pub fn none() -> Self {
        ViewAugmentation {
            axis_scale: 1.0,
            mirror_probability: 0.0,
            roll_rad: 0.0,
        }
    }

    /// Checks the ranges, naming the field that is out of range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &'static str, expected: &str, value: f32| {
            Err(DatasetError::InvalidParameter {
                name,
                message: format!("{value}; expected {expected}"),
            })
        };
        if !(self.axis_scale.is_finite() && (1.0..=4.0).contains(&self.axis_scale)) {
            return bad("axis_scale", "a factor in [1, 4]", self.axis_scale);
        }
        if !(0.0..=1.0).contains(&self.mirror_probability) {
            return bad("mirror_probability", "in [0, 1]", self.mirror_probability);
        }
        if !(self.roll_rad.is_finite() && (0.0..=std::f32::consts::PI).contains(&self.roll_rad)) {
            return bad("roll_rad", "in [0, π] radians", self.roll_rad);
        }
        Ok(())
    }

    /// Draws one transform. Always takes the same number of draws from `rng`, so a batch's
    /// later samples do not depend on the earlier ones' outcomes.
    pub fn draw<R: Rng>(&self, rng: &mut R) -> ViewTransform {
        let log_s = self.axis_scale.ln();
        let mut axis = || (log_s * (2.0 * rng.random::<f32>() - 1.0)).exp();
        let axis_scale = Vector3::new(axis(), axis(), axis());
        let mirror = rng.random::<f32>() < self.mirror_probability;
        let roll_rad = self.roll_rad * (2.0 * rng.random::<f32>() - 1.0);
        ViewTransform {
            axis_scale,
            mirror,
            roll_rad,
        }
    }
}

impl ViewTransform {
    /// The identity.
    pub fn identity() -> Self {
        ViewTransform {
            axis_scale: Vector3::repeat(1.0),
            mirror: false,
            roll_rad: 0.0,
        }
    }

    /// The map in the camera frame (metres, camera centre at the origin) for an object
    /// centred at `center_camera`: `S · R · M`.
    pub fn camera_linear(&self, center_camera: &Vector3<f64>) -> Result<Matrix3<f64>> {
        let ray =
            Unit::try_new(*center_camera, 1e-9).ok_or_else(|| DatasetError::InvalidParameter {
                name: "center",
                message: "augmentation: the object's centre is at the camera centre".into(),
            })?;
        let mirror = if self.mirror {
            // Normal of the plane holding the ray and the camera's y axis; x when the ray
            // is along y (the camera looks straight down the plane).
            let normal = Unit::try_new(ray.cross(&Vector3::y()), 1e-9).unwrap_or(Vector3::x_axis());
            Matrix3::identity() - 2.0 * normal.into_inner() * normal.transpose()
        } else {
            Matrix3::identity()
        };
        let roll = Rotation3::from_axis_angle(&ray, f64::from(self.roll_rad)).into_inner();
        let scale = Matrix3::from_diagonal(&self.axis_scale.cast::<f64>());
        Ok(scale * roll * mirror)
    }

    /// The map in `record`'s stored units (homogeneous, 4×4): stored → its frame in metres →
    /// camera → [`Self::camera_linear`] → back.
    pub fn stored_affine(&self, record: &SampleRecord) -> Result<Matrix4<f64>> {
        let scale = f64::from(record.scale);
        if !(scale.is_finite() && scale > 0.0) {
            return Err(DatasetError::InvalidParameter {
                name: "sample",
                message: format!(
                    "augmentation: sample {}/{} has normalisation scale {}",
                    record.scene, record.frame, record.scale
                ),
            });
        }
        let center = Vector3::from(record.center).cast::<f64>();
        let metres_from_stored = Matrix4::new_translation(&center) * Matrix4::new_scaling(scale);
        let camera_from_frame = match record.frame_variant.as_str() {
            "camera" => Matrix4::identity(),
            "canonical" => {
                let m = &record.camera_from_object;
                Matrix4::new(
                    m[0][0], m[0][1], m[0][2], m[0][3], m[1][0], m[1][1], m[1][2], m[1][3],
                    m[2][0], m[2][1], m[2][2], m[2][3], 0.0, 0.0, 0.0, 1.0,
                )
            }
            other => {
                return Err(DatasetError::InvalidParameter {
                    name: "sample",
                    message: format!(
                        "augmentation: sample {}/{} has frame `{other}`; expected camera or canonical",
                        record.scene, record.frame
                    ),
                });
            }
        };
        let camera_from_stored = camera_from_frame * metres_from_stored;
        let stored_from_camera =
            camera_from_stored
                .try_inverse()
                .ok_or_else(|| DatasetError::InvalidParameter {
                    name: "sample",
                    message: format!(
                        "augmentation: sample {}/{} has a singular camera_from_object",
                        record.scene, record.frame
                    ),
                })?;
        let center_camera = camera_from_stored.transform_point(&Point3::origin()).coords;
        let linear = self.camera_linear(&center_camera)?.to_homogeneous();
        Ok(stored_from_camera * linear * camera_from_stored)
    }
}

/// Applies a homogeneous map to flat `[n][3]` points in place.
pub fn transform_flat(affine: &Matrix4<f64>, flat: &mut [f32]) {
    for p in flat.chunks_exact_mut(3) {
        let q = affine.transform_point(&Point3::new(
            f64::from(p[0]),
            f64::from(p[1]),
            f64::from(p[2]),
        ));
        p.copy_from_slice(&[q.x as f32, q.y as f32, q.z as f32]);
    }
}
