//! Object segmentation checked against independent references: brute-force connected
//! components for the clusters, a known noisy plane for RANSAC, a scene built from known
//! parts (table, object, clutter) for the table-top recipe.

use cloud::nalgebra::{Isometry3, Point3, Vector3};
use cloud::segmentation::{
    PlaneRansac, TabletopSegmentation, crop_box, euclidean_clusters, segment_plane,
    segment_tabletop_object,
};
use cloud::{CloudError, PointCloud};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Uniform in the box `lo..hi`; an axis with `lo == hi` is fixed there.
fn uniform(rng: &mut ChaCha8Rng, lo: [f32; 3], hi: [f32; 3]) -> Point3<f32> {
    let mut axis = |k: usize| {
        if lo[k] == hi[k] {
            lo[k]
        } else {
            rng.random_range(lo[k]..hi[k])
        }
    };
    Point3::new(axis(0), axis(1), axis(2))
}

#[test]
fn crop_box_keeps_exactly_the_points_inside_bounds_included() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut points: Vec<Point3<f32>> = (0..2000)
        .map(|_| uniform(&mut rng, [-1.0; 3], [1.0; 3]))
        .collect();
    // On the faces and corners: kept.
    points.push(Point3::new(0.5, -0.25, 0.0));
    points.push(Point3::new(-0.5, 0.25, 0.3));
    let cloud = PointCloud::new(points.clone());
    let (min, max) = (Point3::new(-0.5, -0.25, 0.0), Point3::new(0.5, 0.25, 0.3));
    let (cropped, kept) = crop_box(&cloud, &min, &max).unwrap();
    let expected: Vec<usize> = (0..points.len())
        .filter(|&i| {
            let p = points[i];
            p.x >= -0.5 && p.x <= 0.5 && p.y >= -0.25 && p.y <= 0.25 && p.z >= 0.0 && p.z <= 0.3
        })
        .collect();
    assert_eq!(kept, expected);
    assert!(kept.contains(&2000) && kept.contains(&2001));
    assert_eq!(cropped.len(), kept.len());
    assert_eq!(cropped.points()[0], points[kept[0]]);

    let err = crop_box(&cloud, &max, &min).unwrap_err();
    assert!(matches!(err, CloudError::InvalidParameter { .. }), "{err}");
    assert!(err.to_string().contains("min ≤ max"), "{err}");
}

/// Points on the plane through `origin` with unit normal `normal`, with Gaussian noise along
/// the normal, and uniform outliers in a box.
fn noisy_plane(
    rng: &mut ChaCha8Rng,
    normal: Vector3<f32>,
    origin: Point3<f32>,
    n: usize,
    sigma: f32,
) -> Vec<Point3<f32>> {
    let u = normal.cross(&Vector3::x()).normalize();
    let v = normal.cross(&u);
    let noise = Normal::new(0.0f32, sigma).unwrap();
    (0..n)
        .map(|_| {
            let a = rng.random_range(-0.4f32..0.4);
            let b = rng.random_range(-0.3f32..0.3);
            origin + u * a + v * b + normal * noise.sample(rng)
        })
        .collect()
}

#[test]
fn ransac_recovers_a_tilted_noisy_plane_among_outliers() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let normal = Vector3::new(0.2f32, -0.5, 0.84).normalize();
    let origin = Point3::new(0.1f32, 0.05, 0.9);
    let mut points = noisy_plane(&mut rng, normal, origin, 3000, 0.001);
    for _ in 0..1500 {
        points.push(uniform(&mut rng, [-0.5, -0.5, 0.3], [0.5, 0.5, 1.5]));
    }
    let cloud = PointCloud::new(points.clone());
    let settings = PlaneRansac {
        distance_threshold_m: 0.004,
        iterations: 300,
        seed: 7,
    };
    let plane = segment_plane(&cloud, &settings).unwrap().unwrap();
    // The origin (the "sensor") is on the positive side.
    assert!(plane.d >= 0.0);
    let truth_d = -normal.dot(&origin.coords);
    let (truth_n, truth_d) = if truth_d < 0.0 {
        (-normal, -truth_d)
    } else {
        (normal, truth_d)
    };
    let angle = plane.normal.dot(&truth_n).clamp(-1.0, 1.0).acos();
    assert!(angle < 0.2f32.to_radians(), "normal off by {angle} rad");
    assert!((plane.d - truth_d).abs() < 5e-4, "{} vs {truth_d}", plane.d);
    // The inliers are exactly the points within the threshold of the returned plane.
    let expected: Vec<usize> = (0..points.len())
        .filter(|&i| (plane.normal.dot(&points[i].coords) + plane.d).abs() <= 0.004)
        .collect();
    assert_eq!(plane.inliers, expected);
    // At σ = 1 mm a 4 mm band holds all but ~6e-5 of the plane's points, and few outliers.
    let on_plane = plane.inliers.iter().filter(|&&i| i < 3000).count();
    assert!(on_plane >= 2995, "{on_plane} of 3000 plane points");
    assert!(plane.inliers.len() - on_plane < 60);

    // Same seed: the same plane, whatever the thread count.
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let again = pool
            .install(|| segment_plane(&cloud, &settings))
            .unwrap()
            .unwrap();
        assert_eq!(again, plane, "{threads} threads");
    }
}

#[test]
fn ransac_edge_cases_and_errors() {
    let line = PointCloud::new((0..50).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect());
    assert_eq!(
        segment_plane(&line, &PlaneRansac::default()).unwrap(),
        None,
        "collinear points span no plane"
    );
    let two = PointCloud::new(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)]);
    assert_eq!(segment_plane(&two, &PlaneRansac::default()).unwrap(), None);
    let cloud = PointCloud::new(vec![Point3::origin(); 10]);
    for (settings, name) in [
        (
            PlaneRansac {
                distance_threshold_m: 0.0,
                ..PlaneRansac::default()
            },
            "distance_threshold_m",
        ),
        (
            PlaneRansac {
                iterations: 0,
                ..PlaneRansac::default()
            },
            "iterations",
        ),
    ] {
        let err = segment_plane(&cloud, &settings).unwrap_err();
        assert!(err.to_string().contains(name), "{err}");
    }
    let bad = PointCloud::new(vec![
        Point3::origin(),
        Point3::new(f32::NAN, 0.0, 0.0),
        Point3::new(0.0, 1.0, 0.0),
    ]);
    assert!(matches!(
        segment_plane(&bad, &PlaneRansac::default()),
        Err(CloudError::NonFinite { .. })
    ));
}

/// Connected components by union-find over all pairs: the reference.
fn brute_force_components(points: &[Point3<f32>], tolerance: f32) -> Vec<Vec<usize>> {
    let n = points.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            if (points[i] - points[j]).norm_squared() < tolerance * tolerance {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
    for i in 0..n {
        let r = find(&mut parent, i);
        groups.entry(r).or_default().push(i);
    }
    groups.into_values().collect()
}

#[test]
fn clusters_equal_brute_force_components() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for trial in 0..6 {
        // Clumps of different densities plus scattered points: chains, merges and singletons.
        let mut points = Vec::new();
        for _ in 0..5 {
            let c = uniform(&mut rng, [-0.3; 3], [0.3; 3]);
            let spread = rng.random_range(0.01f32..0.06);
            let count = rng.random_range(20..200);
            for _ in 0..count {
                points.push(c + uniform(&mut rng, [-spread; 3], [spread; 3]).coords);
            }
        }
        for _ in 0..100 {
            points.push(uniform(&mut rng, [-0.4; 3], [0.4; 3]));
        }
        let tolerance = [0.005f32, 0.01, 0.02][trial % 3];
        let min_points = [1usize, 10][trial % 2];
        let cloud = PointCloud::new(points.clone());
        let got = euclidean_clusters(&cloud, tolerance, min_points).unwrap();
        let mut expected: Vec<Vec<usize>> = brute_force_components(&points, tolerance)
            .into_iter()
            .filter(|c| c.len() >= min_points)
            .collect();
        expected.sort_by_key(|c| std::cmp::Reverse(c.len()));
        assert_eq!(got, expected, "trial {trial}");
    }
    let cloud = PointCloud::new(vec![Point3::origin()]);
    assert!(matches!(
        euclidean_clusters(&cloud, -1.0, 1),
        Err(CloudError::InvalidParameter { .. })
    ));
    assert!(matches!(
        euclidean_clusters(&cloud, 0.01, 0),
        Err(CloudError::InvalidParameter { .. })
    ));
    assert_eq!(
        euclidean_clusters(&PointCloud::default(), 0.01, 1).unwrap(),
        Vec::<Vec<usize>>::new()
    );
}

/// Points on a closed cylinder's side and top, standing on z = 0 at `(x, y)`.
fn cylinder(
    rng: &mut ChaCha8Rng,
    x: f32,
    y: f32,
    radius: f32,
    height: f32,
    n: usize,
) -> Vec<Point3<f32>> {
    (0..n)
        .map(|i| {
            let a = rng.random_range(0.0f32..std::f32::consts::TAU);
            if i % 4 == 0 {
                let r = radius * rng.random_range(0.0f32..1.0).sqrt();
                Point3::new(x + r * a.cos(), y + r * a.sin(), height)
            } else {
                let z = rng.random_range(0.0f32..height);
                Point3::new(x + radius * a.cos(), y + radius * a.sin(), z)
            }
        })
        .collect()
}

#[test]
fn tabletop_recipe_cuts_out_the_largest_object() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let noise = Normal::new(0.0f32, 0.001).unwrap();
    // World: a 1.2 m × 0.8 m table at z = 0, a can (the object), a smaller box of clutter,
    // a few floating specks, and a floor 0.7 m below the table seen past its edge.
    let mut world: Vec<(Point3<f32>, u8)> = Vec::new();
    for _ in 0..20000 {
        let p = uniform(&mut rng, [-0.6, -0.4, 0.0], [0.6, 0.4, 0.0]);
        world.push((Point3::new(p.x, p.y, noise.sample(&mut rng)), 0));
    }
    for p in cylinder(&mut rng, 0.05, 0.02, 0.035, 0.12, 3000) {
        world.push((p, 1));
    }
    for _ in 0..600 {
        // The top of a small box, 4 cm up: close enough points to be one cluster.
        let p = uniform(&mut rng, [-0.35, 0.15, 0.04], [-0.28, 0.22, 0.04]);
        world.push((p, 2));
    }
    for _ in 0..10 {
        world.push((uniform(&mut rng, [-0.5, -0.3, 0.3], [0.5, 0.3, 0.5]), 3));
    }
    for _ in 0..3000 {
        let p = uniform(&mut rng, [0.7, -0.4, -0.7], [1.2, 0.4, -0.7]);
        world.push((p, 4));
    }
    // A camera 0.8 m up and 0.5 m back, looking down at the table: its frame has the
    // optical axis as z (REP 103 optical frame), so the cloud is what a depth camera publishes.
    let eye = Point3::new(0.0f32, -0.5, 0.8);
    let camera_to_world = Isometry3::face_towards(&eye, &Point3::origin(), &Vector3::z());
    let world_to_camera = camera_to_world.inverse();
    let mut order: Vec<usize> = (0..world.len()).collect();
    // Shuffle so the object's points are not a contiguous block.
    for i in (1..order.len()).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let points: Vec<Point3<f32>> = order
        .iter()
        .map(|&i| world_to_camera.transform_point(&world[i].0))
        .collect();
    let labels: Vec<u8> = order.iter().map(|&i| world[i].1).collect();
    let cloud = PointCloud::new(points);

    let found = segment_tabletop_object(&cloud, &TabletopSegmentation::default())
        .unwrap()
        .expect("an object");
    let plane = found.plane.as_ref().expect("the table");
    // The table's normal, back in the world, is up.
    let up = camera_to_world.rotation * plane.normal;
    assert!(up.z > 0.999, "table normal in the world {up:?}");
    assert!(
        found.indices.iter().all(|&i| labels[i] == 1),
        "only the can"
    );
    let can_above = (0..labels.len())
        .filter(|&i| labels[i] == 1 && plane.signed_distance(&cloud.points()[i]) > 0.005)
        .count();
    assert_eq!(
        found.indices.len(),
        can_above,
        "all of the can above the band"
    );
    assert_eq!(found.cluster_sizes.len(), 2, "{:?}", found.cluster_sizes);
    assert_eq!(found.cluster_sizes[0], can_above);
    // The floor is behind the table as the camera sees it: removed with it.
    assert!(found.above_plane < 3000 + 600 + 10 + 100);

    // No table in view (the object alone): nothing is taken for a plane.
    let alone: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == 1).collect();
    let alone = cloud.select(&alone);
    let settings = TabletopSegmentation {
        min_plane_fraction: 0.5,
        ..TabletopSegmentation::default()
    };
    let found = segment_tabletop_object(&alone, &settings).unwrap().unwrap();
    assert!(found.plane.is_none());
    assert_eq!(found.indices.len(), alone.len());

    // Nothing big enough: None.
    let specks = PointCloud::new(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)]);
    assert_eq!(
        segment_tabletop_object(&specks, &TabletopSegmentation::default()).unwrap(),
        None
    );
}

#[test]
fn tabletop_recipe_survives_sensor_noise_on_a_dense_table() {
    // A 2 mm pixel grid of table (as a VGA depth camera sees it from about a metre) with
    // depth noise σ, and a can with the same noise: points of the table beyond the 5 mm band
    // are scattered, too sparse to join into a cluster or onto the can.
    // The band removed is 3 σ (6 and 15 mm), so the can is checked from 1 and 2 cm up; at
    // 5 mm a few of its own points are thrown more than a cluster tolerance from the rest.
    for (sigma, from_z, must_keep) in [(0.002f32, 0.01f32, 1.0f64), (0.005, 0.02, 0.995)] {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let noise = Normal::new(0.0f32, sigma).unwrap();
        let mut points = Vec::new();
        let mut is_can = Vec::new();
        for i in 0..400 {
            for j in 0..300 {
                let (x, y) = (-0.4 + i as f32 * 0.002, -0.3 + j as f32 * 0.002);
                if x.hypot(y) > 0.035 {
                    points.push(Point3::new(x, y, noise.sample(&mut rng)));
                    is_can.push(false);
                }
            }
        }
        for p in cylinder(&mut rng, 0.0, 0.0, 0.035, 0.12, 4000) {
            let n = Vector3::new(p.x, p.y, 0.0).normalize() * noise.sample(&mut rng);
            points.push(p + n);
            is_can.push(true);
        }
        let camera_from_world = Isometry3::face_towards(
            &Point3::new(0.0, -0.6, 0.8),
            &Point3::origin(),
            &Vector3::z(),
        )
        .inverse();
        let cloud = PointCloud::new(points.clone()).transformed(&camera_from_world);
        let found = segment_tabletop_object(&cloud, &TabletopSegmentation::default())
            .unwrap()
            .expect("the can");
        let high = |i: usize| is_can[i] && points[i].z > from_z;
        let can_high = (0..points.len()).filter(|&i| high(i)).count();
        let high_kept = found.indices.iter().filter(|&&i| high(i)).count();
        let table_kept = found.indices.iter().filter(|&&i| !is_can[i]).count();
        assert!(
            high_kept as f64 >= must_keep * can_high as f64,
            "σ {sigma}: {high_kept} of the {can_high} can points {from_z} m up kept"
        );
        let band = found.table_band_m;
        assert!(
            (band - 3.0 * sigma).abs() < 0.1 * 3.0 * sigma,
            "σ {sigma}: band {band} m, not 3σ"
        );
        assert!(
            table_kept * 100 <= found.indices.len(),
            "σ {sigma}: {table_kept} table points among {}",
            found.indices.len()
        );
    }
}
