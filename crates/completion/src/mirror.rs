//! The *Mirror* baseline of the paper's grasp table: complete a partial view
//! by reflecting it through a plane of symmetry (after Bohg et al., "Mind the
//! gap — robotic grasping under incomplete observation", ICRA 2011).
//!
//! Household objects standing on a table are mostly symmetric about some
//! vertical plane, and a camera sees the side facing it. Bohg et al. search
//! over plane positions and orientations for the one whose mirrored points
//! least contradict what the camera saw; we keep their symmetry assumption
//! and place the plane by a rule instead (no search, no depth image needed):
//!
//! - the plane is vertical (contains `up`) and faces the camera: its normal
//!   `n` is the horizontal part of the direction from the viewpoint to the
//!   partial's centroid;
//! - along `n` it sits where the object's depth equals its visible width
//!   (the partial's extent along the horizontal direction across the view),
//!   i.e. a footprint as deep as it is wide, but never in front of the
//!   middle of the visible depth, so mirrored points never land in front of
//!   seen ones.
//!
//! The output is the partial followed by its mirror image (twice the points),
//! in the input's frame. Metres.

use nalgebra::{Point3, Vector3};

use crate::error::{CompletionError, Result};

/// The partial and its reflection through the estimated symmetry plane;
/// `viewpoint` is the camera centre and `up` the table normal, both in the
/// partial's frame.
pub fn mirror_completion(
    partial: &[Point3<f32>],
    viewpoint: &Point3<f32>,
    up: &Vector3<f32>,
) -> Result<Vec<Point3<f32>>> {
    let invalid = |message: &str| CompletionError::InvalidConfig {
        field: "mirror_completion",
        message: message.to_string(),
    };
    if partial.is_empty() {
        return Err(invalid("the partial cloud has no points"));
    }
    let finite = |v: &Vector3<f32>| v.iter().all(|c| c.is_finite());
    if !partial.iter().all(|p| finite(&p.coords)) || !finite(&viewpoint.coords) || !finite(up) {
        return Err(invalid("points, viewpoint and up must be finite"));
    }
    let up = up
        .try_normalize(1e-9)
        .ok_or_else(|| invalid("`up` has zero length"))?;
    let centroid =
        partial.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / partial.len() as f32;
    let view = centroid - viewpoint.coords;
    // A camera straight above gives no horizontal view direction: use any
    // horizontal axis (the plane is then a guess either way).
    let n = (view - up * up.dot(&view))
        .try_normalize(1e-6)
        .unwrap_or_else(|| {
            let any = if up.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            (any - up * up.dot(&any)).normalize()
        });
    let across = up.cross(&n);
    let (mut front, mut back) = (f32::INFINITY, f32::NEG_INFINITY);
    let (mut left, mut right) = (f32::INFINITY, f32::NEG_INFINITY);
    for p in partial {
        let d = p.coords - centroid;
        let (a, b) = (d.dot(&n), d.dot(&across));
        front = front.min(a);
        back = back.max(a);
        left = left.min(b);
        right = right.max(b);
    }
    let width = right - left;
    let plane = (front + width / 2.0).max((front + back) / 2.0);
    let mut out = partial.to_vec();
    out.extend(partial.iter().map(|p| {
        let a = (p.coords - centroid).dot(&n);
        Point3::from(p.coords - n * (2.0 * (a - plane)))
    }));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The half of a vertical cylinder (radius r, axis z through the origin)
    /// that a camera on the −x axis sees.
    fn visible_half_cylinder(r: f32) -> Vec<Point3<f32>> {
        let mut points = Vec::new();
        for i in 0..=40 {
            let angle = std::f32::consts::FRAC_PI_2 + std::f32::consts::PI * i as f32 / 40.0;
            for k in 0..10 {
                points.push(Point3::new(
                    r * angle.cos(),
                    r * angle.sin(),
                    0.01 * k as f32,
                ));
            }
        }
        points
    }

    #[test]
    fn a_seen_half_cylinder_is_completed_to_the_whole() {
        let r = 0.04;
        let partial = visible_half_cylinder(r);
        let camera = Point3::new(-1.0, 0.0, 0.05);
        let full = mirror_completion(&partial, &camera, &Vector3::z()).unwrap();
        assert_eq!(full.len(), 2 * partial.len());
        // Every mirrored point lies on the true cylinder, on the far side.
        for p in &full[partial.len()..] {
            assert!((p.xy().coords.norm() - r).abs() < 1e-4, "{p:?}");
            assert!(p.x >= -1e-4, "{p:?}");
            assert!((p.z - 0.045).abs() <= 0.045 + 1e-6);
        }
    }

    #[test]
    fn a_seen_box_face_gets_a_back_face_one_width_behind() {
        // Front face of a 6 cm cube at x = 0 seen from −x: the back face
        // comes out at x = 6 cm (depth assumed equal to the visible width).
        let partial: Vec<Point3<f32>> = (0..=12)
            .flat_map(|i| {
                (0..=12).map(move |k| Point3::new(0.0, 0.005 * i as f32, 0.005 * k as f32))
            })
            .collect();
        let camera = Point3::new(-0.8, 0.03, 0.03);
        let full = mirror_completion(&partial, &camera, &Vector3::z()).unwrap();
        for p in &full[partial.len()..] {
            assert!((p.x - 0.06).abs() < 1e-5, "{p:?}");
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let camera = Point3::origin();
        assert!(matches!(
            mirror_completion(&[], &camera, &Vector3::z()),
            Err(CompletionError::InvalidConfig {
                field: "mirror_completion",
                ..
            })
        ));
        let nan = [Point3::new(f32::NAN, 0.0, 0.0)];
        assert!(matches!(
            mirror_completion(&nan, &camera, &Vector3::z()),
            Err(CompletionError::InvalidConfig {
                field: "mirror_completion",
                ..
            })
        ));
        let one = [Point3::new(1.0, 0.0, 0.0)];
        assert!(matches!(
            mirror_completion(&one, &camera, &Vector3::zeros()),
            Err(CompletionError::InvalidConfig {
                field: "mirror_completion",
                ..
            })
        ));
    }
}
