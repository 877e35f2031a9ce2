//! The network's input: the object points inside a grasp's closing region, in the hand frame,
//! resampled to a fixed count.
//!
//! The closing region is the box GPG and [`HandGeometry`] define in the hand frame (metres):
//! x ∈ [0, hand_depth], |y| ≤ width/2, |z| ≤ hand_height/2, boundaries included. The grasp's
//! pose maps the hand frame into the cloud's frame, so a cloud point `p` is at
//! `pose⁻¹ · p` in the hand frame.

use nalgebra::Point3;
use rand::Rng;
use rand::SeedableRng;
use rand::seq::index;
use rand_chacha::ChaCha8Rng;

use grasp_proposal::{Grasp, HandGeometry};

use super::error::{Result, invalid_input};

/// The points of `points` (cloud frame, metres) inside `grasp`'s closing region, expressed in
/// the hand frame, in their input order. Non-finite points are never inside. An invalid hand
/// (a negative depth, say) gives an empty region rather than an error: it holds no point.
pub fn crop_closing_region(
    points: &[Point3<f32>],
    grasp: &Grasp,
    hand: &HandGeometry,
) -> Vec<Point3<f32>> {
    let half_width = 0.5 * grasp.width;
    let half_height = 0.5 * hand.hand_height;
    points
        .iter()
        .map(|p| grasp.pose.inverse_transform_point(p))
        .filter(|q| {
            q.x >= 0.0
                && q.x <= hand.hand_depth
                && q.y.abs() <= half_width
                && q.z.abs() <= half_height
        })
        .collect()
}

/// `n` points drawn from `points` for a seed: a random subset without replacement when there are
/// at least `n` (so exactly `n` distinct input points, in random order), uniform draws with
/// replacement when there are fewer (PointNetGPD's rule). The same `points`, `n` and `seed` give
/// the same result. Errors when `points` is empty or `n` is zero.
pub fn resample_to(points: &[Point3<f32>], n: usize, seed: u64) -> Result<Vec<Point3<f32>>> {
    if points.is_empty() {
        return Err(invalid_input(
            "resample_to",
            "no points to resample (the closing region is empty)",
        ));
    }
    if n == 0 {
        return Err(invalid_input(
            "resample_to",
            "asked for 0 points; the network needs at least 1",
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Ok(if points.len() >= n {
        index::sample(&mut rng, points.len(), n)
            .into_iter()
            .map(|i| points[i])
            .collect()
    } else {
        (0..n)
            .map(|_| points[rng.random_range(0..points.len())])
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn random_grasp(rng: &mut ChaCha8Rng) -> Grasp {
        let v = |rng: &mut ChaCha8Rng| {
            Vector3::new(
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            )
        };
        loop {
            let bottom = Point3::from(v(rng) * 0.05);
            let (a, c) = (v(rng), v(rng));
            if let Ok(g) = Grasp::from_axes(bottom, a, c, rng.random_range(0.01f32..0.085)) {
                return g;
            }
        }
    }

    /// The region test written out from the axes: `R = [approach closing minor]`, so the hand
    /// coordinates of `p` are `Rᵀ (p − bottom)`. Returns them and the signed distance to the
    /// box's boundary (positive inside).
    fn brute_force(p: &Point3<f32>, g: &Grasp, hand: &HandGeometry) -> (Point3<f32>, f32) {
        let r = Matrix3::from_columns(&[g.approach(), g.closing(), g.minor_axis()]);
        let d = r.transpose() * (p - g.bottom());
        let slack = [
            d.x,
            hand.hand_depth - d.x,
            0.5 * g.width - d.y.abs(),
            0.5 * hand.hand_height - d.z.abs(),
        ];
        (
            Point3::from(d),
            slack.into_iter().fold(f32::INFINITY, f32::min),
        )
    }

    #[test]
    fn crop_matches_a_brute_force_box_test_on_random_grasps() {
        let hand = HandGeometry::default();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut inside, mut outside) = (0, 0);
        for _ in 0..50 {
            let g = random_grasp(&mut rng);
            // Points around the closing region's centre, a good share of them inside.
            let c = g.center(&hand);
            let points: Vec<Point3<f32>> = (0..400)
                .map(|_| {
                    c + Vector3::new(
                        rng.random_range(-0.08f32..0.08),
                        rng.random_range(-0.08f32..0.08),
                        rng.random_range(-0.08f32..0.08),
                    )
                })
                .collect();
            let got = crop_closing_region(&points, &g, &hand);
            let mut want = Vec::new();
            for p in &points {
                let (q, slack) = brute_force(p, &g, &hand);
                let kept = crop_closing_region(std::slice::from_ref(p), &g, &hand);
                // Within rounding of a face the two computations may disagree; elsewhere the
                // decision and the hand-frame coordinates must match.
                if slack.abs() < 1e-5 {
                    want.extend(kept);
                    continue;
                }
                if slack > 0.0 {
                    assert_eq!(kept.len(), 1, "{p:?} is inside by {slack} m");
                    assert!((kept[0] - q).norm() < 1e-6, "{:?} vs {q:?}", kept[0]);
                    want.push(kept[0]);
                    inside += 1;
                } else {
                    assert!(kept.is_empty(), "{p:?} is outside by {} m", -slack);
                    outside += 1;
                }
            }
            // The whole-cloud call keeps the same points, in input order.
            assert_eq!(got, want);
        }
        assert!(
            inside > 200 && outside > 200,
            "{inside} inside, {outside} outside"
        );
    }

    #[test]
    fn crop_keeps_the_faces_and_rejects_nan() {
        let hand = HandGeometry::default();
        let g = Grasp::from_axes(Point3::origin(), Vector3::x(), Vector3::y(), 0.04).unwrap();
        let d = hand.hand_depth;
        let h = 0.5 * hand.hand_height;
        let points = [
            Point3::new(0.0, 0.02, h),
            Point3::new(d, -0.02, -h),
            Point3::new(0.05, 0.0, 0.0),
            Point3::new(-1e-4, 0.0, 0.0),
            Point3::new(0.05, 0.0201, 0.0),
            Point3::new(0.05, 0.0, h + 1e-4),
            Point3::new(d + 1e-4, 0.0, 0.0),
            Point3::new(f32::NAN, 0.0, 0.0),
        ];
        let got = crop_closing_region(&points, &g, &hand);
        assert_eq!(got, points[..3].to_vec());
    }

    #[test]
    fn resample_is_deterministic_and_follows_pointnetgpd_rule() {
        let pts: Vec<Point3<f32>> = (0..40).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
        // More points than asked: distinct input points.
        let a = resample_to(&pts, 25, 3).unwrap();
        assert_eq!(a, resample_to(&pts, 25, 3).unwrap());
        assert_ne!(a, resample_to(&pts, 25, 4).unwrap());
        let mut ids: Vec<i32> = a.iter().map(|p| p.x as i32).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), 25);
        // As many as asked: a permutation.
        let mut all: Vec<i32> = resample_to(&pts, 40, 1)
            .unwrap()
            .iter()
            .map(|p| p.x as i32)
            .collect();
        all.sort();
        assert_eq!(all, (0..40).collect::<Vec<_>>());
        // Fewer: with replacement, every draw an input point, several repeated.
        let few = &pts[..5];
        let b = resample_to(few, 1000, 9).unwrap();
        assert_eq!(b.len(), 1000);
        assert!(b.iter().all(|p| few.contains(p)));
        for p in few {
            let count = b.iter().filter(|q| *q == p).count();
            assert!((120..280).contains(&count), "{count} draws of {p:?}");
        }
        assert_eq!(b, resample_to(few, 1000, 9).unwrap());
    }

    #[test]
    fn resample_refuses_empty_input_and_zero_count() {
        let e = resample_to(&[], 750, 0).unwrap_err().to_string();
        assert!(e.contains("no points"), "{e}");
        let e = resample_to(&[Point3::origin()], 0, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("0 points"), "{e}");
    }
}
