//! The hand as solid boxes, and the point tests GPG runs against them.
//!
//! Boxes are the ones [`HandGeometry`]'s documentation
//! gives, in the hand frame of [`Grasp`] (x approach, y closing,
//! z = x × y, origin at the palm face's centre). A `margin` grows every box by
//! that many metres along each axis: GPG treats cloud points as balls of that
//! radius so the hand also clears the surface between two samples.

use nalgebra::{Point3, Vector3};

use crate::grasp::Grasp;
use crate::hand::HandGeometry;

/// The fingers and palm of a hand opened to `width` (metres, hand frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandBoxes {
    half_width: f32,
    finger_width: f32,
    depth: f32,
    half_height: f32,
}

impl HandBoxes {
    /// The boxes of `hand` with the inner finger faces `width` apart.
    pub fn new(hand: &HandGeometry, width: f32) -> HandBoxes {
        HandBoxes {
            half_width: 0.5 * width,
            finger_width: hand.finger_width,
            depth: hand.hand_depth,
            half_height: 0.5 * hand.hand_height,
        }
    }

    /// Whether the hand-frame point `p` lies in a finger or the palm grown by
    /// `margin` (boundaries included).
    #[inline]
    pub fn collides(&self, p: &Vector3<f32>, margin: f32) -> bool {
        let ay = p.y.abs();
        p.z.abs() <= self.half_height + margin
            && p.x >= -self.finger_width - margin
            && p.x <= self.depth + margin
            && ay <= self.half_width + self.finger_width + margin
            // The union of the grown boxes is the outer box less the channel
            // between the fingers in front of the palm.
            && !(p.x > margin && ay < self.half_width - margin)
    }

    /// Whether the hand-frame point `p` lies in the closing region (between the
    /// fingers: x ∈ [0, hand_depth], |y| ≤ width/2, |z| ≤ hand_height/2).
    #[inline]
    pub fn in_closing_region(&self, p: &Vector3<f32>) -> bool {
        p.x >= 0.0
            && p.x <= self.depth
            && p.y.abs() <= self.half_width
            && p.z.abs() <= self.half_height
    }

    /// Left finger (−y), right finger (+y) and palm as `(centre, half extents)`
    /// in the hand frame, metres.
    pub fn boxes(&self) -> [(Vector3<f32>, Vector3<f32>); 3] {
        let finger_half = Vector3::new(0.5 * self.depth, 0.5 * self.finger_width, self.half_height);
        let finger_y = self.half_width + 0.5 * self.finger_width;
        [
            (Vector3::new(0.5 * self.depth, -finger_y, 0.0), finger_half),
            (Vector3::new(0.5 * self.depth, finger_y, 0.0), finger_half),
            (
                Vector3::new(-0.5 * self.finger_width, 0.0, 0.0),
                Vector3::new(
                    0.5 * self.finger_width,
                    self.half_width + self.finger_width,
                    self.half_height,
                ),
            ),
        ]
    }
}

/// A point of the grasp's parent frame in the grasp's hand frame.
#[inline]
pub fn to_hand_frame(grasp: &Grasp, p: &Point3<f32>) -> Vector3<f32> {
    grasp.pose.inverse_transform_point(p).coords
}

/// Indices of the `points` (parent frame) that lie in the grasp's closing region.
pub fn points_in_closing_region(
    grasp: &Grasp,
    hand: &HandGeometry,
    points: &[Point3<f32>],
) -> Vec<usize> {
    let boxes = HandBoxes::new(hand, grasp.width);
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| boxes.in_closing_region(&to_hand_frame(grasp, p)))
        .map(|(i, _)| i)
        .collect()
}

/// Whether any of `points` (parent frame) lies in the grasp's fingers or palm
/// grown by `margin` metres.
pub fn grasp_collides_with_points(
    grasp: &Grasp,
    hand: &HandGeometry,
    points: &[Point3<f32>],
    margin: f32,
) -> bool {
    let boxes = HandBoxes::new(hand, grasp.width);
    points
        .iter()
        .any(|p| boxes.collides(&to_hand_frame(grasp, p), margin))
}

/// Whether the hand opened to the grasp's width stays at least `margin`
/// metres above the plane through `plane_point` with unit normal `up` (a
/// table top), both at the grasp and `approach_back` metres back along its
/// approach, where a trial starts (lengths in metres, the grasp's parent
/// frame). The hand moves on a straight line between the two, so checking
/// the box corners at both ends checks the whole approach.
pub fn hand_clears_plane(
    grasp: &Grasp,
    hand: &HandGeometry,
    plane_point: &Point3<f32>,
    up: &Vector3<f32>,
    approach_back: f32,
    margin: f32,
) -> bool {
    let boxes = HandBoxes::new(hand, grasp.width);
    let back = -grasp.approach() * approach_back;
    boxes.boxes().iter().all(|(centre, half)| {
        (0..8).all(|corner| {
            let sign = |bit: u32| if corner & bit == 0 { -1.0 } else { 1.0 };
            let local = centre + Vector3::new(sign(1) * half.x, sign(2) * half.y, sign(4) * half.z);
            let at_grasp = grasp.pose * Point3::from(local);
            [at_grasp, at_grasp + back]
                .iter()
                .all(|p| (p - plane_point).dot(up) >= margin)
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inside test against the three explicit boxes, the reference for the
    /// union-minus-channel shortcut.
    fn in_some_box(b: &HandBoxes, p: &Vector3<f32>, margin: f32) -> bool {
        b.boxes().iter().any(|(c, h)| {
            let d = p - c;
            d.x.abs() <= h.x + margin && d.y.abs() <= h.y + margin && d.z.abs() <= h.z + margin
        })
    }

    #[test]
    fn shortcut_equals_the_three_boxes() {
        let hand = HandGeometry::default();
        let b = HandBoxes::new(&hand, 0.05);
        let mut n_in = 0;
        for i in 0..40 {
            for j in 0..40 {
                for k in 0..9 {
                    // Offsets keep grid points off the box faces, where
                    // rounding could decide either way.
                    let p = Vector3::new(
                        -0.04 + 0.18 * i as f32 / 39.0 + 1.37e-4,
                        -0.09 + 0.18 * j as f32 / 39.0 + 2.91e-4,
                        -0.02 + 0.04 * k as f32 / 8.0 + 3.3e-5,
                    );
                    for margin in [0.0, 0.002] {
                        let want = in_some_box(&b, &p, margin);
                        assert_eq!(b.collides(&p, margin), want, "{p:?} margin {margin}");
                        n_in += want as usize;
                    }
                }
            }
        }
        assert!(n_in > 1000, "the grid should hit the boxes: {n_in}");
        assert!(b.in_closing_region(&Vector3::new(0.05, 0.02, 0.0)));
        assert!(!b.collides(&Vector3::new(0.05, 0.02, 0.0), 0.002));
        assert!(!b.in_closing_region(&Vector3::new(0.05, 0.03, 0.0)));
    }

    #[test]
    fn hand_clears_the_table_from_above_but_not_from_below() {
        let hand = HandGeometry::default();
        let table = Point3::origin();
        let up = Vector3::z();
        // Top-down grasp of something 10 cm tall: approach −z, palm 15 cm up.
        let from_above = Grasp::from_axes(
            Point3::new(0.0, 0.0, 0.15),
            -Vector3::z(),
            Vector3::x(),
            0.05,
        )
        .unwrap();
        assert!(hand_clears_plane(
            &from_above,
            &hand,
            &table,
            &up,
            0.2,
            0.005
        ));
        // The same grasp lowered until the finger tips pass the table top.
        let too_low = Grasp::from_axes(
            Point3::new(0.0, 0.0, hand.hand_depth - 0.01),
            -Vector3::z(),
            Vector3::x(),
            0.05,
        )
        .unwrap();
        assert!(!hand_clears_plane(&too_low, &hand, &table, &up, 0.2, 0.0));
        // From below: the start pose, 20 cm back, is under the table.
        let from_below = Grasp::from_axes(
            Point3::new(0.0, 0.0, 0.05),
            Vector3::z(),
            Vector3::x(),
            0.05,
        )
        .unwrap();
        assert!(!hand_clears_plane(
            &from_below,
            &hand,
            &table,
            &up,
            0.2,
            0.0
        ));
        // A side grasp high enough clears it; a margin larger than the
        // clearance does not.
        let half_height = 0.5 * hand.hand_height;
        let side = Grasp::from_axes(
            Point3::new(-0.1, 0.0, half_height + 0.01),
            Vector3::x(),
            Vector3::y(),
            0.05,
        )
        .unwrap();
        assert!(hand_clears_plane(&side, &hand, &table, &up, 0.2, 0.005));
        assert!(!hand_clears_plane(&side, &hand, &table, &up, 0.2, 0.02));
    }
}
