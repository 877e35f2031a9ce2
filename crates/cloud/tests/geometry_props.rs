//! Geometry checked against independent references: brute-force scans for the
//! kd-tree, FPS and the outlier filters, hand computations for voxels, analytic
//! surfaces for normals, statistics for surface sampling, parry for mesh measures.

use std::collections::HashMap;

use cloud::filters::{remove_radius_outlier, remove_statistical_outlier, voxel_down_sample};
use cloud::fps::{
    farthest_point_down_sample, farthest_point_down_sample_brute_force,
    farthest_point_down_sample_brute_force_from, farthest_point_down_sample_from,
    resample_to_count,
};
use cloud::kdtree::KdTree;
use cloud::nalgebra::{Point3, Vector3};
use cloud::normalize::{UnitSphereNormalization, normalize_to_unit_sphere};
use cloud::normals::{NeighborSearch, estimate_normals, orient_normals_towards_camera_location};
use cloud::parry_interop::from_parry_trimesh;
use cloud::sampling::sample_points_uniformly;
use cloud::{CloudError, PointCloud, TriangleMesh};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_cloud(n: usize, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            Point3::new(
                rng.random_range(-0.2f32..0.2),
                rng.random_range(-0.1f32..0.1),
                rng.random_range(0.5f32..0.8),
            )
        })
        .collect()
}

/// Coordinates on a 1/8 m lattice: every squared distance is exact in f32, so the
/// kd-tree and the brute force must agree bit for bit, ties included.
fn lattice_points() -> impl Strategy<Value = Vec<Point3<f32>>> {
    prop::collection::vec((-8i32..8, -8i32..8, -4i32..4), 1..300).prop_map(|v| {
        v.into_iter()
            .map(|(x, y, z)| Point3::new(x as f32 / 8.0, y as f32 / 8.0, z as f32 / 8.0))
            .collect()
    })
}

fn lattice_query() -> impl Strategy<Value = Point3<f32>> {
    (-80i32..80, -80i32..80, -40i32..40)
        .prop_map(|(x, y, z)| Point3::new(x as f32 / 64.0, y as f32 / 64.0, z as f32 / 64.0))
}

fn brute_sorted(points: &[Point3<f32>], q: &Point3<f32>) -> Vec<(usize, f32)> {
    let mut all: Vec<(usize, f32)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (dx, dy, dz) = (p.x - q.x, p.y - q.y, p.z - q.z);
            (i, dx * dx + dy * dy + dz * dz)
        })
        .collect();
    all.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    all
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn kdtree_matches_brute_force_on_lattice(
        points in lattice_points(),
        queries in prop::collection::vec(lattice_query(), 1..8),
        k in 1usize..40,
        r_eighths in 1u32..12,
    ) {
        let tree = KdTree::build(&points);
        let r = r_eighths as f32 / 8.0;
        // Queries at the points themselves put other points exactly on the
        // radius, which checks that the boundary is excluded.
        for q in queries.iter().chain(points.iter().take(8)) {
            let all = brute_sorted(&points, q);
            prop_assert_eq!(tree.nearest(q), all.first().copied());
            let expected_knn: Vec<_> = all.iter().copied().take(k).collect();
            prop_assert_eq!(tree.knn(q, k), expected_knn);
            let expected_r: Vec<_> = all.iter().copied().filter(|&(_, d)| d < r * r).collect();
            prop_assert_eq!(tree.within_radius(q, r), expected_r.clone());
            let mut unsorted = tree.within_radius_unsorted(q, r);
            unsorted.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
            prop_assert_eq!(unsorted, expected_r);
            let expected_h: Vec<_> = all.iter().copied().take(k).filter(|&(_, d)| d < r * r).collect();
            prop_assert_eq!(tree.knn_within_radius(q, k, r), expected_h);
        }
    }
}

#[test]
fn kdtree_matches_brute_force_on_continuous_points() {
    for seed in 0..20 {
        let points = random_cloud(2000, seed);
        let tree = KdTree::build(&points);
        for q in random_cloud(20, 100 + seed) {
            let all = brute_sorted(&points, &q);
            let got = tree.knn(&q, 16);
            assert_eq!(got.len(), 16);
            for (g, e) in got.iter().zip(&all) {
                // kiddo may round a distance differently by an ulp; indices agree
                // wherever the reference distances are not within that rounding.
                assert!((g.1 - e.1).abs() <= 1e-6 * e.1.max(1e-6), "{g:?} vs {e:?}");
            }
            let ids: Vec<usize> = got.iter().map(|g| g.0).collect();
            let eids: Vec<usize> = all.iter().take(16).map(|e| e.0).collect();
            assert_eq!(ids, eids, "seed {seed}");
            let r = 0.03;
            let mut within: Vec<usize> = tree.within_radius(&q, r).iter().map(|g| g.0).collect();
            within.sort_unstable();
            let mut expected: Vec<usize> =
                all.iter().filter(|e| e.1 < r * r).map(|e| e.0).collect();
            expected.sort_unstable();
            assert_eq!(within, expected);
        }
    }
}

#[test]
fn kdtree_with_many_identical_points_and_a_few_others() {
    let mut points = vec![Point3::new(0.1, 0.2, 0.3); 10_000];
    points.push(Point3::new(1.0, 1.0, 1.0));
    points.insert(5000, Point3::new(-1.0, 0.0, 0.0));
    let tree = KdTree::build(&points);
    assert_eq!(tree.len(), 10_002);
    assert_eq!(
        tree.nearest(&Point3::new(0.9, 0.9, 0.9)).map(|r| r.0),
        Some(10_001)
    );
    assert_eq!(
        tree.nearest(&Point3::new(-0.9, 0.0, 0.0)).map(|r| r.0),
        Some(5000)
    );
    let knn = tree.knn(&Point3::new(0.1, 0.2, 0.3), 3);
    assert_eq!(knn.iter().map(|r| r.0).collect::<Vec<_>>(), vec![0, 1, 2]);
    assert_eq!(
        tree.within_radius(&Point3::new(0.1, 0.2, 0.3), 0.5).len(),
        10_000
    );
}

// ---------------------------------------------------------------- FPS

/// Clouds that stress the accelerated FPS: duplicates, collinear runs, flat
/// sheets, tiny clouds, and sizes spanning one to many kd-leaves.
fn fps_cases() -> Vec<(String, Vec<Point3<f32>>)> {
    let mut cases = Vec::new();
    for (seed, n) in [1usize, 2, 3, 7, 64, 127, 128, 129, 300, 1000, 2500]
        .into_iter()
        .enumerate()
    {
        cases.push((format!("random {n}"), random_cloud(n, seed as u64)));
    }
    let mut dup = random_cloud(400, 77);
    for i in 0..200 {
        dup[i] = dup[399 - i / 2];
    }
    cases.push(("duplicates".into(), dup));
    cases.push((
        "one point 500x".into(),
        vec![Point3::new(0.3, 0.3, 0.3); 500],
    ));
    cases.push((
        "collinear".into(),
        (0..700)
            .map(|i| Point3::new((i % 97) as f32 * 0.01, 0.0, 0.0))
            .collect(),
    ));
    cases.push((
        "plane lattice".into(),
        (0..900)
            .map(|i| Point3::new((i % 30) as f32, (i / 30) as f32, 0.0))
            .collect(),
    ));
    cases
}

#[test]
fn fps_fast_equals_brute_force() {
    for (name, pts) in fps_cases() {
        let n = pts.len();
        for k in [1, 2, n / 3 + 1, n] {
            let k = k.min(n).max(1);
            assert_eq!(
                farthest_point_down_sample(&pts, k).unwrap(),
                farthest_point_down_sample_brute_force(&pts, k).unwrap(),
                "{name} k = {k}"
            );
            let start = (n * 7) / 11;
            assert_eq!(
                farthest_point_down_sample_from(&pts, k, start).unwrap(),
                farthest_point_down_sample_brute_force_from(&pts, k, start).unwrap(),
                "{name} k = {k} start = {start}"
            );
        }
    }
}

#[test]
fn fps_fast_equals_brute_force_on_a_large_sphere() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pts: Vec<Point3<f32>> = (0..20_000)
        .map(|_| {
            let v = Vector3::new(
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            );
            Point3::from(v.normalize() * 0.07)
        })
        .collect();
    assert_eq!(
        farthest_point_down_sample(&pts, 600).unwrap(),
        farthest_point_down_sample_brute_force(&pts, 600).unwrap()
    );
}

#[test]
fn fps_spacing_properties() {
    let pts = random_cloud(3000, 9);
    let k = 200;
    // One pick more than k: its distance is the covering radius of the first k.
    let sel = farthest_point_down_sample(&pts, k + 1).unwrap();
    let d = |a: usize, b: usize| (pts[a] - pts[b]).norm();
    let to_set =
        |i: usize, set: &[usize]| set.iter().map(|&s| d(s, i)).fold(f32::INFINITY, f32::min);
    // delta[j]: distance of pick j to the picks before it, when it was taken.
    let delta: Vec<f32> = (0..=k).map(|j| to_set(sel[j], &sel[..j])).collect();
    let tol = 1.0 + 1e-6;
    // Greedy picks get no farther apart as the set grows...
    assert!(delta.windows(2).all(|w| w[1] <= w[0] * tol));
    // ...the first k picks are pairwise at least delta[k - 1] apart...
    for a in 0..k {
        for b in 0..a {
            assert!(d(sel[a], sel[b]) * tol >= delta[k - 1]);
        }
    }
    // ...and every point lies within delta[k] of them.
    for i in 0..pts.len() {
        assert!(to_set(i, &sel[..k]) <= delta[k] * tol, "point {i}");
    }
    let mut sorted = sel.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted.len(), sel.len());
    assert_eq!(sel[0], 0);
}

#[test]
fn resample_to_count_down_and_up() {
    let pts = random_cloud(50, 3);
    let colors: Vec<[f32; 3]> = (0..50).map(|i| [i as f32 / 50.0, 0.0, 1.0]).collect();
    let cloud = PointCloud::new(pts.clone()).with_colors(colors).unwrap();

    let down = resample_to_count(&cloud, 20, 1).unwrap();
    let idx = farthest_point_down_sample(&pts, 20).unwrap();
    assert_eq!(down, cloud.select(&idx));

    let up = resample_to_count(&cloud, 128, 42).unwrap();
    assert_eq!(up.len(), 128);
    assert_eq!(&up.points()[..50], cloud.points());
    // Every extra point is one of the originals, with its own colour.
    for (p, c) in up.points().iter().zip(up.colors().unwrap()).skip(50) {
        let i = pts.iter().position(|q| q == p).unwrap();
        assert_eq!(*c, cloud.colors().unwrap()[i]);
    }
    assert_eq!(up, resample_to_count(&cloud, 128, 42).unwrap());
    assert_ne!(up, resample_to_count(&cloud, 128, 43).unwrap());
    assert_eq!(resample_to_count(&cloud, 50, 0).unwrap(), cloud);
    assert!(matches!(
        resample_to_count(&PointCloud::default(), 10, 0),
        Err(CloudError::Empty { .. })
    ));
    assert!(matches!(
        resample_to_count(&cloud, 0, 0),
        Err(CloudError::InvalidParameter { .. })
    ));
}

// ---------------------------------------------------------------- sampling

fn two_triangles() -> TriangleMesh {
    // Triangle 0: legs 1 and 2 (area 1) in z = 0; triangle 1: legs 2 and 3
    // (area 3) in the plane x = 5.
    TriangleMesh::new(
        vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 2.0, 0.0),
            Point3::new(5.0, 0.0, 0.0),
            Point3::new(5.0, 2.0, 0.0),
            Point3::new(5.0, 0.0, 3.0),
        ],
        vec![[0, 1, 2], [3, 4, 5]],
    )
    .unwrap()
}

#[test]
fn samples_lie_on_their_triangles_with_its_normal() {
    let mesh = two_triangles();
    let s = sample_points_uniformly(&mesh, 4000, 11).unwrap();
    let normals = s.normals().unwrap();
    for (p, n) in s.points().iter().zip(normals) {
        if p.x == 5.0 {
            // In triangle 1: y/2 + z/3 <= 1, y, z >= 0, normal along +x.
            assert!(p.y >= 0.0 && p.z >= 0.0 && p.y / 2.0 + p.z / 3.0 <= 1.0 + 1e-6);
            assert!((n - Vector3::x()).norm() < 1e-6);
        } else {
            assert_eq!(p.z, 0.0);
            assert!(p.x >= 0.0 && p.y >= 0.0 && p.x + p.y / 2.0 <= 1.0 + 1e-6);
            assert!((n - Vector3::z()).norm() < 1e-6);
        }
    }
}

#[test]
fn sampling_is_area_weighted_and_uniform_within_a_triangle() {
    let mesh = two_triangles();
    let n = 40_000;
    let s = sample_points_uniformly(&mesh, n, 2024).unwrap();
    let big = s.points().iter().filter(|p| p.x == 5.0).count() as f64;
    let small = n as f64 - big;
    let (e_small, e_big) = (n as f64 * 0.25, n as f64 * 0.75);
    let chi2 = (small - e_small).powi(2) / e_small + (big - e_big).powi(2) / e_big;
    // 1 degree of freedom: 10.83 is the 0.1% critical value.
    assert!(chi2 < 10.83, "chi2 = {chi2} ({small} vs {big})");

    // Midpoint subdivision splits triangle 0 into 4 equal areas; the corner
    // sub-triangles are x + y/2 < 1/2 (at the right angle), x > 1/2, y > 1, and
    // the middle one is everything else.
    let mut counts = [0f64; 4];
    for p in s.points().iter().filter(|p| p.x != 5.0) {
        let c = if p.x + p.y / 2.0 < 0.5 {
            0
        } else if p.x > 0.5 {
            1
        } else if p.y > 1.0 {
            2
        } else {
            3
        };
        counts[c] += 1.0;
    }
    let e = small / 4.0;
    let chi2: f64 = counts.iter().map(|c| (c - e).powi(2) / e).sum();
    // 3 degrees of freedom: 16.27 is the 0.1% critical value.
    assert!(chi2 < 16.27, "chi2 = {chi2} {counts:?}");
}

// ---------------------------------------------------------------- filters

#[test]
fn voxel_down_sample_by_hand() {
    // Min corner (0,0,0), size 0.1: origin -0.05, voxel = floor((p + 0.05) / 0.1).
    let pts = vec![
        Point3::new(0.0, 0.0, 0.0),    // voxel (0,0,0)
        Point3::new(0.04, 0.0, 0.0),   // (0,0,0)
        Point3::new(0.06, 0.0, 0.0),   // (1,0,0)
        Point3::new(0.0, 0.2, 0.0),    // (0,2,0)
        Point3::new(0.02, 0.21, 0.01), // (0,2,0)
        Point3::new(0.0, 0.0, 0.3),    // (0,0,3)
    ];
    let normals = vec![
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        Vector3::z(),
        Vector3::z(),
        -Vector3::x(),
    ];
    let colors = vec![
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.5, 0.5, 0.5],
        [0.2, 0.2, 0.2],
        [0.4, 0.4, 0.4],
        [0.0, 0.0, 1.0],
    ];
    let cloud = PointCloud::new(pts)
        .with_normals(normals)
        .unwrap()
        .with_colors(colors)
        .unwrap();
    let out = voxel_down_sample(&cloud, 0.1).unwrap();
    // Sorted by voxel key: (0,0,0), (0,0,3), (0,2,0), (1,0,0).
    let expected_points = [
        Point3::new(0.02, 0.0, 0.0),
        Point3::new(0.0, 0.0, 0.3),
        Point3::new(0.01, 0.205, 0.005),
        Point3::new(0.06, 0.0, 0.0),
    ];
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let expected_normals = [
        Vector3::new(h, h, 0.0),
        -Vector3::x(),
        Vector3::z(),
        Vector3::z(),
    ];
    let expected_colors = [
        [0.5, 0.5, 0.0],
        [0.0, 0.0, 1.0],
        [0.3, 0.3, 0.3],
        [0.5, 0.5, 0.5],
    ];
    assert_eq!(out.len(), 4);
    for i in 0..4 {
        assert!((out.points()[i] - expected_points[i]).norm() < 1e-6, "{i}");
        assert!(
            (out.normals().unwrap()[i] - expected_normals[i]).norm() < 1e-6,
            "{i}"
        );
        for (got, want) in out.colors().unwrap()[i].iter().zip(expected_colors[i]) {
            assert!((got - want).abs() < 1e-6, "{i}");
        }
    }
}

#[test]
fn voxel_down_sample_matches_a_direct_grouping() {
    let pts = random_cloud(5000, 21);
    let size = 0.013f32;
    let out = voxel_down_sample(&PointCloud::new(pts.clone()), size).unwrap();
    let (lo, _) = cloud::point_cloud::aabb(&pts).unwrap();
    let mut groups: HashMap<[i64; 3], Vec<Point3<f32>>> = HashMap::new();
    for p in &pts {
        let key = [0, 1, 2].map(|a| {
            ((p[a] as f64 - (lo[a] as f64 - size as f64 / 2.0)) / size as f64).floor() as i64
        });
        groups.entry(key).or_default().push(*p);
    }
    let mut keys: Vec<_> = groups.keys().copied().collect();
    keys.sort();
    assert_eq!(out.len(), keys.len());
    for (k, got) in keys.iter().zip(out.points()) {
        let g = &groups[k];
        let mean = g
            .iter()
            .map(|p| p.coords.cast::<f64>())
            .sum::<Vector3<f64>>()
            / g.len() as f64;
        assert!((got.coords.cast::<f64>() - mean).norm() < 1e-6);
    }
}

/// Open3D's radius rule by brute force: strictly-within count, self included.
fn radius_reference(pts: &[Point3<f32>], nb: usize, r: f32) -> Vec<usize> {
    (0..pts.len())
        .filter(|&i| {
            pts.iter()
                .filter(|q| {
                    let d = *q - pts[i];
                    d.x * d.x + d.y * d.y + d.z * d.z < r * r
                })
                .count()
                > nb
        })
        .collect()
}

/// Open3D's statistical rule by brute force (self among the k neighbours, sample
/// standard deviation, means of exactly zero dropped).
fn statistical_reference(pts: &[Point3<f32>], k: usize, ratio: f64) -> Vec<usize> {
    let n = pts.len();
    let means: Vec<f64> = (0..n)
        .map(|i| {
            let mut d: Vec<f64> = pts
                .iter()
                .map(|q| {
                    let v = *q - pts[i];
                    ((v.x * v.x + v.y * v.y + v.z * v.z) as f64).sqrt()
                })
                .collect();
            d.sort_by(f64::total_cmp);
            let m = k.min(n);
            d[..m].iter().sum::<f64>() / m as f64
        })
        .collect();
    let mu = means.iter().filter(|&&m| m > 0.0).sum::<f64>() / n as f64;
    let var = means
        .iter()
        .filter(|&&m| m > 0.0)
        .map(|m| (m - mu).powi(2))
        .sum::<f64>()
        / (n - 1) as f64;
    let t = mu + ratio * var.sqrt();
    (0..n).filter(|&i| means[i] > 0.0 && means[i] < t).collect()
}

#[test]
fn outlier_filters_match_brute_force_rules() {
    for seed in 0..6u64 {
        let mut pts = random_cloud(600, seed);
        // A few far outliers and some exact duplicates (mean distance 0 for k = 2).
        pts.push(Point3::new(3.0, 3.0, 3.0));
        pts.push(Point3::new(-2.0, 0.0, 1.0));
        pts.push(pts[10]);
        pts.push(pts[10]);
        let cloud = PointCloud::new(pts.clone());
        for (nb, r) in [(1, 0.02), (4, 0.03), (10, 0.05)] {
            let (out, keep) = remove_radius_outlier(&cloud, nb, r).unwrap();
            assert_eq!(keep, radius_reference(&pts, nb, r), "seed {seed} nb {nb}");
            assert_eq!(out, cloud.select(&keep));
        }
        for (k, ratio) in [(2, 1.0), (8, 2.0), (20, 0.5)] {
            let (out, keep) = remove_statistical_outlier(&cloud, k, ratio).unwrap();
            assert_eq!(
                keep,
                statistical_reference(&pts, k, ratio as f64),
                "seed {seed} k {k}"
            );
            assert_eq!(out, cloud.select(&keep));
            assert!(!keep.contains(&600) && !keep.contains(&601));
        }
    }
}

#[test]
fn statistical_filter_on_small_clouds_uses_the_sample_deviation() {
    // With a handful of points, n versus n - 1 in the deviation moves the threshold
    // enough to change decisions; many small random clouds hit such cases.
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for case in 0..400 {
        let n = rng.random_range(3usize..12);
        let pts = random_cloud(n, 1000 + case);
        let cloud = PointCloud::new(pts.clone());
        let k = rng.random_range(2usize..5);
        let ratio = [0.3f32, 0.7, 1.0][case as usize % 3];
        let (_, keep) = remove_statistical_outlier(&cloud, k, ratio).unwrap();
        assert_eq!(
            keep,
            statistical_reference(&pts, k, ratio as f64),
            "case {case}"
        );
    }
}

// ---------------------------------------------------------------- normals

#[test]
fn normals_of_a_tilted_plane() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let pts: Vec<Point3<f32>> = (0..3000)
        .map(|_| {
            let (x, y) = (
                rng.random_range(-0.1f32..0.1),
                rng.random_range(-0.1f32..0.1),
            );
            Point3::new(x, y, 0.3 * x - 0.2 * y + 0.5)
        })
        .collect();
    let truth = Vector3::new(-0.3f32, 0.2, 1.0).normalize();
    for search in [
        NeighborSearch::Knn(20),
        NeighborSearch::Radius(0.02),
        NeighborSearch::Hybrid {
            radius: 0.02,
            max_nn: 30,
        },
    ] {
        let mut c = PointCloud::new(pts.clone());
        estimate_normals(&mut c, search).unwrap();
        for n in c.normals().unwrap() {
            assert!((n.norm() - 1.0).abs() < 1e-5);
            assert!(n.dot(&truth).abs() > 1.0 - 1e-4, "{search:?}: {n:?}");
        }
        orient_normals_towards_camera_location(&mut c, Point3::new(0.0, 0.0, 2.0)).unwrap();
        assert!(
            c.normals()
                .unwrap()
                .iter()
                .all(|n| (n - truth).norm() < 1e-2)
        );
    }
}

fn sphere(n: usize, radius: f32, seed: u64) -> Vec<Point3<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let v = Vector3::new(
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            );
            Point3::from(v.normalize() * radius)
        })
        .collect()
}

#[test]
fn sphere_normals_are_radial_and_orient_towards_the_camera() {
    let pts = sphere(8000, 0.05, 8);
    let mut c = PointCloud::new(pts.clone());
    estimate_normals(&mut c, NeighborSearch::Knn(15)).unwrap();
    for (p, n) in pts.iter().zip(c.normals().unwrap()) {
        let radial = p.coords.normalize();
        assert!(n.dot(&radial).abs() > 0.98, "{p:?} {n:?}");
    }
    // A camera at the centre turns every normal inwards...
    orient_normals_towards_camera_location(&mut c, Point3::origin()).unwrap();
    for (p, n) in pts.iter().zip(c.normals().unwrap()) {
        assert!(n.dot(&p.coords) < 0.0);
    }
    // ...and one outside makes every normal face it.
    let cam = Point3::new(0.0, 0.0, 0.5);
    orient_normals_towards_camera_location(&mut c, cam).unwrap();
    for (p, n) in pts.iter().zip(c.normals().unwrap()) {
        assert!(n.dot(&(cam - p)) >= 0.0);
    }
}

#[test]
fn normals_do_not_depend_on_thread_count() {
    let pts = sphere(3000, 0.05, 12);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut c = PointCloud::new(pts.clone());
            estimate_normals(
                &mut c,
                NeighborSearch::Hybrid {
                    radius: 0.01,
                    max_nn: 20,
                },
            )
            .unwrap();
            c
        })
    };
    assert_eq!(run(1), run(3));
}

#[test]
fn existing_normals_decide_the_sign() {
    let pts = sphere(2000, 0.05, 3);
    let outward: Vec<Vector3<f32>> = pts.iter().map(|p| p.coords.normalize()).collect();
    let mut c = PointCloud::new(pts).with_normals(outward.clone()).unwrap();
    estimate_normals(&mut c, NeighborSearch::Knn(12)).unwrap();
    for (n, o) in c.normals().unwrap().iter().zip(&outward) {
        assert!(n.dot(o) > 0.98);
    }
}

// ---------------------------------------------------------------- normalize

#[test]
fn unit_sphere_round_trip() {
    let pts = random_cloud(1000, 30);
    let normals: Vec<Vector3<f32>> = (0..1000).map(|_| Vector3::y()).collect();
    let cloud = PointCloud::new(pts).with_normals(normals).unwrap();
    let (unit, t) = normalize_to_unit_sphere(&cloud).unwrap();
    let max = unit
        .points()
        .iter()
        .map(|p| p.coords.norm())
        .fold(0.0f32, f32::max);
    assert!(max <= 1.0 && max > 1.0 - 1e-5, "max norm {max}");
    assert_eq!(unit.normals(), cloud.normals());
    let back = t.undo(&unit);
    for (a, b) in back.points().iter().zip(cloud.points()) {
        assert!((a - b).norm() <= 1e-6 * t.scale.max(1.0), "{a:?} vs {b:?}");
    }
    let p = Point3::new(0.1, 0.05, 0.7);
    assert!((t.undo_point(&t.apply_point(&p)) - p).norm() < 1e-6);
    // The bounding box of the normalised cloud is centred on the origin.
    let (lo, hi) = unit.aabb().unwrap();
    assert!((lo.coords + hi.coords).norm() < 1e-5);
    assert_eq!(UnitSphereNormalization::fit(cloud.points()).unwrap(), t);
}

// ---------------------------------------------------------------- parry

/// An octahedron with vertices 2 m from its centre (1, 2, 3), outward
/// counter-clockwise faces: area 16·√3 m², volume (4/3)·2³ m³.
fn octahedron() -> TriangleMesh {
    let c = Vector3::new(1.0f32, 2.0, 3.0);
    let v: Vec<Point3<f32>> = [
        [2.0, 0.0, 0.0],
        [-2.0, 0.0, 0.0],
        [0.0, 2.0, 0.0],
        [0.0, -2.0, 0.0],
        [0.0, 0.0, 2.0],
        [0.0, 0.0, -2.0],
    ]
    .iter()
    .map(|a| Point3::from(Vector3::from(*a) + c))
    .collect();
    let t = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    TriangleMesh::new(v, t).unwrap()
}

#[test]
fn parry_agrees_on_area_volume_and_bounds() {
    let mesh = octahedron();
    // Faces are equilateral with side 2√2: area √3/4·8 each.
    let area = 8.0 * 3f64.sqrt() / 4.0 * 8.0;
    assert!((mesh.surface_area() - area).abs() < 1e-4);
    assert!((mesh.signed_volume() - 32.0 / 3.0).abs() < 1e-4);

    let tm = mesh.to_parry_trimesh().unwrap();
    let parry_area: f64 = tm.triangles().map(|t| t.area() as f64).sum();
    assert!((parry_area - mesh.surface_area()).abs() < 1e-4);
    let mp =
        parry3d::mass_properties::MassProperties::from_trimesh(1.0, tm.vertices(), tm.indices());
    assert!(
        (mp.mass() as f64 - mesh.signed_volume()).abs() < 1e-3,
        "{}",
        mp.mass()
    );
    assert!((mp.local_com - parry3d::math::Vector::new(1.0, 2.0, 3.0)).length() < 1e-5);
    let aabb = tm.local_aabb();
    let (lo, hi) = mesh.aabb().unwrap();
    assert_eq!(cloud::parry_interop::point_from_parry(aabb.mins), lo);
    assert_eq!(cloud::parry_interop::point_from_parry(aabb.maxs), hi);

    assert_eq!(from_parry_trimesh(&tm).unwrap(), mesh);
}
