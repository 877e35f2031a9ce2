//! Chamfer distance and F-score against independent brute-force references,
//! hand cases, and Chamfer gradients against central finite differences.

mod common;

use common::{cube, finite_difference, max_gradient_error, mean_nearest, sphere, to_f64};
use metrics::chamfer::{chamfer_distance_reference, chamfer_l1_gradient, chamfer_l2_gradient};
use metrics::{MetricsError, chamfer_distance, fscore};
use nalgebra::Point3;
use proptest::prelude::*;

fn assert_close(got: f64, want: f64, what: &str) {
    let tol = 1e-9 + 1e-6 * want.abs();
    assert!((got - want).abs() <= tol, "{what}: got {got}, want {want}");
}

fn assert_matches_reference(pred: &[Point3<f32>], gt: &[Point3<f32>]) {
    let fast = chamfer_distance(pred, gt).unwrap();
    let (p, g) = (to_f64(pred), to_f64(gt));
    assert_close(
        fast.mean_sq_pred_to_gt,
        mean_nearest(&p, &g, 2),
        "mean_sq_pred_to_gt",
    );
    assert_close(
        fast.mean_sq_gt_to_pred,
        mean_nearest(&g, &p, 2),
        "mean_sq_gt_to_pred",
    );
    assert_close(
        fast.mean_pred_to_gt,
        mean_nearest(&p, &g, 1),
        "mean_pred_to_gt",
    );
    assert_close(
        fast.mean_gt_to_pred,
        mean_nearest(&g, &p, 1),
        "mean_gt_to_pred",
    );
    let reference = chamfer_distance_reference(pred, gt).unwrap();
    assert_close(fast.l2(), reference.l2(), "l2");
    assert_close(fast.l1(), reference.l1(), "l1");
}

#[test]
fn chamfer_matches_brute_force_on_random_clouds_of_different_sizes() {
    for (n, m, seed) in [
        (1, 1, 1),
        (1, 40, 2),
        (37, 5, 3),
        (300, 211, 4),
        (1000, 1500, 5),
    ] {
        assert_matches_reference(&cube(n, seed), &sphere(m, seed + 100));
    }
}

#[test]
fn chamfer_on_clouds_large_enough_for_the_kd_tree_matches_the_reference() {
    // 40000 × 1000 pairs is past the brute-force limit on any CPU.
    let (pred, gt) = (cube(40_000, 31), sphere(1000, 32));
    let fast = chamfer_distance(&pred, &gt).unwrap();
    let reference = chamfer_distance_reference(&pred, &gt).unwrap();
    assert_close(
        fast.mean_sq_pred_to_gt,
        reference.mean_sq_pred_to_gt,
        "pred→gt",
    );
    assert_close(
        fast.mean_sq_gt_to_pred,
        reference.mean_sq_gt_to_pred,
        "gt→pred",
    );
    assert_close(fast.l1(), reference.l1(), "l1");
}

#[test]
fn chamfer_handles_duplicates_and_far_offsets() {
    let mut pred = cube(50, 7);
    pred.extend_from_slice(&pred.clone()[..20]);
    let gt: Vec<_> = cube(33, 8)
        .into_iter()
        .flat_map(|p| [p, p, p])
        .map(|p| p + nalgebra::Vector3::new(100.0, -50.0, 3.0))
        .collect();
    assert_matches_reference(&pred, &gt);
}

#[test]
fn chamfer_conventions_on_a_hand_case() {
    // pred {0, 1} on the x axis, gt {0, 3}: nearest distances pred→gt {0, 1},
    // gt→pred {0, 2}.
    let pred = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
    let gt = [Point3::new(0.0, 0.0, 0.0), Point3::new(3.0, 0.0, 0.0)];
    let cd = chamfer_distance(&pred, &gt).unwrap();
    assert_eq!(cd.mean_sq_pred_to_gt, 0.5);
    assert_eq!(cd.mean_sq_gt_to_pred, 2.0);
    assert_eq!(cd.mean_pred_to_gt, 0.5);
    assert_eq!(cd.mean_gt_to_pred, 1.0);
    assert_eq!(
        cd.l2(),
        2.5,
        "CD-L2 is the sum of the two mean squared distances"
    );
    assert_eq!(
        cd.l1(),
        0.75,
        "CD-L1 is the average of the two mean distances"
    );
}

#[test]
fn chamfer_of_a_cloud_with_itself_is_zero() {
    let x = sphere(500, 9);
    let cd = chamfer_distance(&x, &x).unwrap();
    assert_eq!((cd.l1(), cd.l2()), (0.0, 0.0));
}

#[test]
fn chamfer_rejects_empty_and_non_finite_clouds() {
    let x = cube(4, 1);
    assert_eq!(
        chamfer_distance(&[], &x),
        Err(MetricsError::EmptyCloud { argument: "pred" })
    );
    assert_eq!(
        chamfer_distance(&x, &[]),
        Err(MetricsError::EmptyCloud { argument: "gt" })
    );
    let mut bad = x.clone();
    bad[2].y = f32::NAN;
    assert_eq!(
        chamfer_distance(&x, &bad),
        Err(MetricsError::NonFinite {
            argument: "gt",
            index: 2
        })
    );
    bad[2].y = 2e18;
    assert_eq!(
        chamfer_distance(&bad, &x),
        Err(MetricsError::NonFinite {
            argument: "pred",
            index: 2
        })
    );
    bad[2].y = f32::INFINITY;
    assert_eq!(
        chamfer_l2_gradient(&bad, &x).unwrap_err(),
        MetricsError::NonFinite {
            argument: "pred",
            index: 2
        }
    );
    assert!(matches!(
        chamfer_l1_gradient(&x, &[]),
        Err(MetricsError::EmptyCloud { argument: "gt" })
    ));
}

/// f64 CD-L2 and CD-L1 evaluated from scratch, for finite differences.
fn cd_l2(p: &[nalgebra::Vector3<f64>], g: &[nalgebra::Vector3<f64>]) -> f64 {
    mean_nearest(p, g, 2) + mean_nearest(g, p, 2)
}
fn cd_l1(p: &[nalgebra::Vector3<f64>], g: &[nalgebra::Vector3<f64>]) -> f64 {
    0.5 * (mean_nearest(p, g, 1) + mean_nearest(g, p, 1))
}

#[test]
fn chamfer_l2_gradient_matches_finite_differences() {
    let (pred, gt) = (cube(24, 11), cube(31, 12));
    let (value, grad) = chamfer_l2_gradient(&pred, &gt).unwrap();
    let (p, g) = (to_f64(&pred), to_f64(&gt));
    assert_close(value, cd_l2(&p, &g), "value");
    let numeric = finite_difference(&p, 1e-6, |x| cd_l2(x, &g));
    let err = max_gradient_error(&grad, &numeric);
    assert!(err < 1e-5, "max gradient error {err}");
    // Both directions contribute: some pred point is nearest to several gt
    // points, so its gradient differs from the one-directional term alone.
    assert!(grad.iter().any(|v| v.norm() > 0.0));
}

#[test]
fn chamfer_l1_gradient_matches_finite_differences() {
    let (pred, gt) = (sphere(28, 13), sphere(19, 14));
    let (value, grad) = chamfer_l1_gradient(&pred, &gt).unwrap();
    let (p, g) = (to_f64(&pred), to_f64(&gt));
    assert_close(value, cd_l1(&p, &g), "value");
    let numeric = finite_difference(&p, 1e-6, |x| cd_l1(x, &g));
    let err = max_gradient_error(&grad, &numeric);
    assert!(err < 1e-5, "max gradient error {err}");
}

#[test]
fn chamfer_l1_gradient_is_zero_for_coincident_points_and_ties_go_to_the_lowest_index() {
    // gt point 0 coincides with pred point 0; gt point 1 is equidistant from
    // pred points 1 and 2 and must pull only pred point 1.
    let pred = [
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(2.0, 1.0, 0.0),
        Point3::new(2.0, -1.0, 0.0),
    ];
    let gt = [Point3::new(0.0, 0.0, 0.0), Point3::new(2.0, 0.0, 0.0)];
    let (_, grad) = chamfer_l1_gradient(&pred, &gt).unwrap();
    assert_eq!(grad[0], nalgebra::Vector3::zeros());
    let (_, grad2) = chamfer_l2_gradient(&pred, &gt).unwrap();
    // pred 1 and 2 are each pulled toward gt 1 by pred→gt (1/3 · 2 · (±1) in y);
    // only pred 1 gets gt→pred's extra 1/2 · 2 · 1.
    assert!(
        (grad2[1].y - (2.0 / 3.0 + 1.0)).abs() < 1e-6,
        "{:?}",
        grad2[1]
    );
    assert!((grad2[2].y + 2.0 / 3.0).abs() < 1e-6, "{:?}", grad2[2]);
}

#[test]
fn fscore_hand_cases() {
    let o = Point3::new(0.0, 0.0, 0.0);
    let x = |v: f32| Point3::new(v, 0.0, 0.0);
    // pred {0, 0.2, 5}, gt {0, 0.3}: at τ = 0.25, pred within: 0 and 0.2 (2/3);
    // gt within: 0 and 0.3 (0.3 is 0.1 from 0.2) → 1.
    let f = fscore(&[o, x(0.2), x(5.0)], &[o, x(0.3)], 0.25).unwrap();
    assert!((f.precision - 2.0 / 3.0).abs() < 1e-12);
    assert_eq!(f.recall, 1.0);
    assert!((f.fscore - 0.8).abs() < 1e-12);
    // Nothing within τ: all zero, no NaN.
    let f = fscore(&[x(10.0)], &[o], 0.5).unwrap();
    assert_eq!((f.precision, f.recall, f.fscore), (0.0, 0.0, 0.0));
    // "Within" is strict: exactly τ away does not count (0.5 and 0.25 are exact in f32).
    let f = fscore(&[x(0.5)], &[o], 0.5).unwrap();
    assert_eq!(f.fscore, 0.0);
    let f = fscore(&[x(0.5)], &[o], 0.5000001).unwrap();
    assert_eq!(f.fscore, 1.0);
}

#[test]
fn fscore_matches_brute_force_and_validates() {
    let (pred, gt) = (sphere(400, 21), sphere(300, 22));
    let tau = 0.05f32;
    let f = fscore(&pred, &gt, tau).unwrap();
    let (p, g) = (to_f64(&pred), to_f64(&gt));
    let within = |from: &[nalgebra::Vector3<f64>], to: &[nalgebra::Vector3<f64>]| {
        let hits = from
            .iter()
            .filter(|a| to.iter().any(|b| (*a - b).norm() < f64::from(tau)))
            .count();
        hits as f64 / from.len() as f64
    };
    assert_eq!(f.precision, within(&p, &g));
    assert_eq!(f.recall, within(&g, &p));
    assert!(
        f.precision > 0.1 && f.precision < 0.9,
        "a non-trivial case: {f:?}"
    );
    for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        assert!(matches!(
            fscore(&pred, &gt, bad),
            Err(MetricsError::InvalidParameter {
                name: "threshold_m",
                ..
            })
        ));
    }
    assert!(matches!(
        fscore(&pred, &[], 0.1),
        Err(MetricsError::EmptyCloud { argument: "gt" })
    ));
}

fn cloud_strategy(max: usize) -> impl Strategy<Value = Vec<Point3<f32>>> {
    prop::collection::vec((-2.0f32..2.0, -2.0f32..2.0, -2.0f32..2.0), 1..max).prop_map(|v| {
        v.into_iter()
            .map(|(x, y, z)| Point3::new(x, y, z))
            .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn chamfer_equals_reference_and_is_symmetric(pred in cloud_strategy(90), gt in cloud_strategy(90)) {
        assert_matches_reference(&pred, &gt);
        let ab = chamfer_distance(&pred, &gt).unwrap();
        let ba = chamfer_distance(&gt, &pred).unwrap();
        prop_assert_eq!(ab.l2(), ba.l2());
        prop_assert_eq!(ab.mean_pred_to_gt, ba.mean_gt_to_pred);
    }

    #[test]
    fn fscore_is_a_harmonic_mean_in_unit_range(pred in cloud_strategy(60), gt in cloud_strategy(60), tau in 0.01f32..3.0) {
        let f = fscore(&pred, &gt, tau).unwrap();
        prop_assert!((0.0..=1.0).contains(&f.precision) && (0.0..=1.0).contains(&f.recall));
        prop_assert!(f.fscore <= f.precision.max(f.recall) + 1e-12);
        prop_assert!(f.fscore >= f.precision.min(f.recall) - 1e-12);
    }
}
