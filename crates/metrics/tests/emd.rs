//! Auction EMD against the exact solver (lsap), analytic cases, invariances,
//! error cases, and EMD gradients against central finite differences.

mod common;

use common::{cube, finite_difference, max_gradient_error, permutation, sphere, to_f64};
use metrics::MetricsError;
use metrics::emd::{AuctionEmd, EmdSolution, emd_gradient, emd_squared_gradient, exact_emd};
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

fn assert_permutation(assignment: &[u32]) {
    let mut seen = vec![false; assignment.len()];
    for &j in assignment {
        assert!(!seen[j as usize], "target {j} used twice");
        seen[j as usize] = true;
    }
}

/// Mean matched distance recomputed here in f64.
fn matched_cost(a: &[Point3<f32>], b: &[Point3<f32>], assignment: &[u32]) -> f64 {
    let (a, b) = (to_f64(a), to_f64(b));
    let sum: f64 = a
        .iter()
        .zip(assignment)
        .map(|(p, &j)| (p - b[j as usize]).norm())
        .sum();
    sum / a.len() as f64
}

/// The auction's promises, checked against an exact optimum.
fn check_against_exact(sol: &EmdSolution, exact: f64, a: &[Point3<f32>], b: &[Point3<f32>]) {
    assert_permutation(&sol.assignment);
    let recomputed = matched_cost(a, b, &sol.assignment);
    assert!(
        (sol.cost - recomputed).abs() < 1e-12,
        "{} vs {recomputed}",
        sol.cost
    );
    let eps = f64::from(sol.epsilon);
    let gap = sol.cost - exact;
    assert!(
        gap >= -1e-9,
        "auction {} below the optimum {exact}",
        sol.cost
    );
    assert!(gap <= eps + 1e-9, "gap {gap} exceeds epsilon {eps}");
    assert!(
        sol.gap_bound >= gap - 1e-9,
        "gap_bound {} < actual gap {gap}",
        sol.gap_bound
    );
    assert!(
        sol.gap_bound <= eps,
        "gap_bound {} > epsilon {eps}",
        sol.gap_bound
    );
}

#[test]
fn auction_is_within_epsilon_of_lsap_on_random_clouds() {
    let cases = [
        (8, 1e-3),
        (16, 1e-4),
        (17, 1e-3),
        (50, 5e-3),
        (200, 1e-4),
        (333, 1e-3),
        (600, 2e-4),
    ];
    for (k, &(n, eps)) in cases.iter().enumerate() {
        let seed = 10 * k as u64;
        for (a, b) in [
            (cube(n, seed), cube(n, seed + 1)),
            (sphere(n, seed + 2), sphere(n, seed + 3)),
        ] {
            let exact = exact_emd(&a, &b).unwrap();
            assert_permutation(&exact.assignment);
            assert_eq!(exact.gap_bound, 0.0);
            let sol = AuctionEmd::new(eps).unwrap().solve(&a, &b).unwrap();
            check_against_exact(&sol, exact.cost, &a, &b);
        }
    }
}

#[test]
fn auction_on_2048_sphere_points_is_far_within_one_percent() {
    let (a, b) = (sphere(2048, 1), sphere(2048, 2));
    let exact = exact_emd(&a, &b).unwrap();
    let sol = AuctionEmd::default().solve(&a, &b).unwrap();
    check_against_exact(&sol, exact.cost, &a, &b);
    assert!(
        sol.cost <= exact.cost * 1.001,
        "{} vs {}",
        sol.cost,
        exact.cost
    );
    assert!(
        sol.relative_gap_bound() < 0.01,
        "{}",
        sol.relative_gap_bound()
    );
}

#[test]
fn emd_of_a_cloud_with_itself_is_exactly_zero() {
    for (n, seed) in [(1, 1), (2, 2), (100, 3), (1000, 4)] {
        let x = sphere(n, seed);
        let sol = AuctionEmd::default().solve(&x, &x).unwrap();
        assert_eq!(sol.cost, 0.0);
        assert_eq!(sol.assignment, (0..n as u32).collect::<Vec<_>>());
    }
}

#[test]
fn emd_of_a_translated_copy_is_the_translation_length() {
    // For any permutation σ, Σ|a_i − b_σ(i)| ≥ |Σ a_i − Σ b_i|, so the mean
    // shift is a lower bound on EMD, reached by the identity.
    let a = cube(300, 5);
    for t in [
        Vector3::new(0.01f32, 0.0, 0.0),
        Vector3::new(0.3, -0.2, 0.1),
        Vector3::new(5.0, 2.0, -4.0),
    ] {
        let b: Vec<_> = a.iter().map(|p| p + t).collect();
        let identity: Vec<u32> = (0..a.len() as u32).collect();
        let identity_cost = matched_cost(&a, &b, &identity);
        let (a64, b64) = (to_f64(&a), to_f64(&b));
        let mean_shift = (b64.iter().sum::<Vector3<f64>>() - a64.iter().sum::<Vector3<f64>>())
            .norm()
            / a.len() as f64;
        assert!((identity_cost - f64::from(t.norm())).abs() < 1e-5);
        let solver = AuctionEmd::new(1e-4).unwrap();
        let sol = solver.solve(&a, &b).unwrap();
        assert_permutation(&sol.assignment);
        assert!(sol.cost >= mean_shift - 1e-9, "{} < {mean_shift}", sol.cost);
        assert!(
            sol.cost <= identity_cost + 1e-4 + 1e-9,
            "{} vs {identity_cost}",
            sol.cost
        );
    }
}

#[test]
fn shuffling_either_cloud_permutes_the_assignment_and_nothing_else() {
    let (a, b) = (sphere(700, 6), cube(700, 7));
    let solver = AuctionEmd::new(1e-3).unwrap();
    let base = solver.solve(&a, &b).unwrap();
    let perm = permutation(b.len(), 8);
    let shuffled: Vec<_> = perm.iter().map(|&k| b[k]).collect();
    let sol = solver.solve(&a, &shuffled).unwrap();
    assert_eq!(sol.cost, base.cost);
    assert_eq!(
        (sol.gap_bound, sol.bids, sol.phases),
        (base.gap_bound, base.bids, base.phases)
    );
    for (i, &j) in sol.assignment.iter().enumerate() {
        assert_eq!(perm[j as usize] as u32, base.assignment[i]);
    }
    let perm_a = permutation(a.len(), 9);
    let shuffled_a: Vec<_> = perm_a.iter().map(|&k| a[k]).collect();
    let sol = solver.solve(&shuffled_a, &b).unwrap();
    assert_eq!(sol.cost, base.cost);
    for (i, &k) in perm_a.iter().enumerate() {
        assert_eq!(sol.assignment[i], base.assignment[k]);
    }
}

#[test]
fn duplicates_clusters_and_far_frames_still_give_bijections_within_epsilon() {
    // b: 40 distinct points each repeated 5 times; a: a tight cluster plus outliers.
    let b: Vec<_> = cube(40, 11).into_iter().flat_map(|p| [p; 5]).collect();
    let mut a: Vec<_> = cube(180, 12).into_iter().map(|p| p * 0.01).collect();
    a.extend(cube(20, 13).into_iter().map(|p| p * 3.0));
    // Both clouds 1 km from the origin: only their joint extent matters.
    let offset = Vector3::new(1000.0f32, -1000.0, 500.0);
    let (a, b): (Vec<_>, Vec<_>) = (
        a.iter().map(|p| p + offset).collect(),
        b.iter().map(|p| p + offset).collect(),
    );
    let exact = exact_emd(&a, &b).unwrap();
    let sol = AuctionEmd::new(1e-3).unwrap().solve(&a, &b).unwrap();
    check_against_exact(&sol, exact.cost, &a, &b);
    // All points identical: any bijection is optimal.
    let same = vec![Point3::new(0.5f32, 0.5, 0.5); 33];
    let sol = AuctionEmd::default().solve(&same, &same).unwrap();
    assert_eq!(sol.cost, 0.0);
    assert_permutation(&sol.assignment);
}

#[test]
fn emd_rejects_bad_input() {
    let (a, b) = (cube(5, 1), cube(6, 2));
    let solver = AuctionEmd::default();
    let mismatch = MetricsError::SizeMismatch {
        first: "a",
        first_len: 5,
        second: "b",
        second_len: 6,
    };
    assert_eq!(solver.solve(&a, &b).unwrap_err(), mismatch);
    assert_eq!(exact_emd(&a, &b).unwrap_err(), mismatch);
    assert_eq!(
        solver.solve(&[], &[]).unwrap_err(),
        MetricsError::EmptyCloud { argument: "a" }
    );
    let mut bad = cube(5, 3);
    bad[4].z = f32::NEG_INFINITY;
    assert_eq!(
        solver.solve(&a, &bad).unwrap_err(),
        MetricsError::NonFinite {
            argument: "b",
            index: 4
        }
    );
    assert_eq!(
        exact_emd(&bad, &a).unwrap_err(),
        MetricsError::NonFinite {
            argument: "a",
            index: 4
        }
    );
    for eps in [0.0, -1e-3, f32::NAN, f32::INFINITY] {
        assert!(matches!(
            AuctionEmd::new(eps),
            Err(MetricsError::InvalidParameter {
                name: "epsilon",
                ..
            })
        ));
    }
    let big = cube(10_001, 5);
    assert!(matches!(
        exact_emd(&big, &big),
        Err(MetricsError::InvalidParameter { .. })
    ));
    // Finer than f32 resolves at this scale (joint extent ≈ 3.5 m): refused at solve.
    let err = AuctionEmd::new(1e-7)
        .unwrap()
        .solve(&a, &cube(5, 4))
        .unwrap_err();
    assert!(
        matches!(
            err,
            MetricsError::InvalidParameter {
                name: "epsilon",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn default_epsilon_is_documented_value() {
    assert_eq!(
        AuctionEmd::default().epsilon(),
        AuctionEmd::DEFAULT_EPSILON_M
    );
    assert_eq!(AuctionEmd::DEFAULT_EPSILON_M, 1e-4);
}

fn emd_value(p: &[Vector3<f64>], g: &[Vector3<f64>], assignment: &[u32], power: i32) -> f64 {
    let sum: f64 = p
        .iter()
        .zip(assignment)
        .map(|(x, &j)| (x - g[j as usize]).norm().powi(power))
        .sum();
    sum / p.len() as f64
}

#[test]
fn emd_gradients_match_finite_differences_with_the_matching_fixed() {
    let (pred, gt) = (cube(30, 21), sphere(30, 22));
    let sol = AuctionEmd::new(1e-4).unwrap().solve(&pred, &gt).unwrap();
    let (p, g) = (to_f64(&pred), to_f64(&gt));
    for (power, grad) in [
        (1, emd_gradient(&pred, &gt, &sol.assignment).unwrap()),
        (
            2,
            emd_squared_gradient(&pred, &gt, &sol.assignment).unwrap(),
        ),
    ] {
        let numeric = finite_difference(&p, 1e-6, |x| emd_value(x, &g, &sol.assignment, power));
        let err = max_gradient_error(&grad, &numeric);
        assert!(err < 1e-6, "power {power}: max gradient error {err}");
    }
}

#[test]
fn emd_gradient_is_zero_on_coincident_pairs_and_validates_the_assignment() {
    let pred = [Point3::new(1.0f32, 2.0, 3.0), Point3::new(0.0, 0.0, 0.0)];
    let gt = [Point3::new(3.0f32, 0.0, 0.0), Point3::new(1.0, 2.0, 3.0)];
    let g = emd_gradient(&pred, &gt, &[1, 0]).unwrap();
    assert_eq!(g[0], Vector3::zeros());
    assert!(
        (g[1] - Vector3::new(-0.5, 0.0, 0.0)).norm() < 1e-7,
        "{:?}",
        g[1]
    );
    let g2 = emd_squared_gradient(&pred, &gt, &[1, 0]).unwrap();
    assert!(
        (g2[1] - Vector3::new(-3.0, 0.0, 0.0)).norm() < 1e-6,
        "{:?}",
        g2[1]
    );
    for bad in [&[0u32][..], &[0, 0], &[0, 2]] {
        assert!(matches!(
            emd_gradient(&pred, &gt, bad),
            Err(MetricsError::InvalidParameter {
                name: "assignment",
                ..
            })
        ));
    }
    assert!(matches!(
        emd_squared_gradient(&pred, &gt[..1], &[0]),
        Err(MetricsError::SizeMismatch { .. })
    ));
}

fn cloud_pair(max: usize) -> impl Strategy<Value = (Vec<Point3<f32>>, Vec<Point3<f32>>)> {
    (1..max).prop_flat_map(|n| {
        let point =
            (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0).prop_map(|(x, y, z)| Point3::new(x, y, z));
        (
            prop::collection::vec(point.clone(), n),
            prop::collection::vec(point, n),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn auction_matches_exact_on_small_random_clouds((a, b) in cloud_pair(48), eps in 1e-4f32..0.05) {
        let exact = exact_emd(&a, &b).unwrap();
        let sol = AuctionEmd::new(eps).unwrap().solve(&a, &b).unwrap();
        check_against_exact(&sol, exact.cost, &a, &b);
    }
}
