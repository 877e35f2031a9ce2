//! α-hull meshing against analytic shapes: a sampled sphere and box come back
//! with their radius, extent and volume; a one-sided patch becomes a thin
//! closed shell; an L-shaped concavity wider than α stays open.

use cloud::reconstruction::{AlphaHullConfig, alpha_hull_mesh};
use cloud::sampling::sample_points_uniformly;
use cloud::{CloudError, TriangleMesh};
use nalgebra::Point3;

fn fibonacci_sphere(n: usize, radius: f32) -> Vec<Point3<f32>> {
    (0..n)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - y * y).sqrt();
            let th = i as f32 * 2.399_963;
            Point3::new(r * th.cos(), y, r * th.sin()) * radius
        })
        .collect()
}

#[test]
fn sphere_comes_back_with_its_radius_and_volume() {
    let radius = 0.05;
    let points = fibonacci_sphere(2048, radius);
    let (mesh, report) = alpha_hull_mesh(&points, &AlphaHullConfig::default()).unwrap();
    assert!(
        report.alpha_m > 0.004 && report.alpha_m < 0.02,
        "{report:?}"
    );
    let mean_r: f32 =
        mesh.vertices().iter().map(|v| v.coords.norm()).sum::<f32>() / mesh.vertices().len() as f32;
    assert!(
        (mean_r - radius - report.offset_m).abs() < report.voxel_m,
        "mean vertex radius {mean_r} vs {radius} + offset {} (voxel {})",
        report.offset_m,
        report.voxel_m
    );
    let volume = mesh.signed_volume();
    let want = 4.0 / 3.0 * std::f64::consts::PI * ((radius + report.offset_m) as f64).powi(3);
    assert!(
        (volume / want - 1.0).abs() < 0.12,
        "volume {volume} vs {want}"
    );
}

#[test]
fn box_extent_is_kept_and_surface_is_closed() {
    let size = [0.08, 0.05, 0.12];
    let cuboid = TriangleMesh::cuboid(size).unwrap();
    let points = sample_points_uniformly(&cuboid, 4000, 7).unwrap();
    let (mesh, report) = alpha_hull_mesh(points.points(), &AlphaHullConfig::default()).unwrap();
    let (lo, hi) = mesh.aabb().unwrap();
    for a in 0..3 {
        let got = hi[a] - lo[a];
        assert!(
            (got - size[a] - 2.0 * report.offset_m).abs() < 1.5 * report.voxel_m,
            "axis {a}: extent {got} vs {} + 2 · offset {} (voxel {})",
            size[a],
            report.offset_m,
            report.voxel_m
        );
    }
    // Closed: every edge is shared by an even number of triangles (surface
    // nets makes a few non-manifold edges where two sheets of the surface
    // meet in one grid cell, each used four times).
    let mut edges = std::collections::HashMap::new();
    for t in mesh.triangles() {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            *edges.entry((a.min(b), a.max(b))).or_insert(0u32) += 1;
        }
    }
    let mut histogram = std::collections::BTreeMap::new();
    for c in edges.values() {
        *histogram.entry(*c).or_insert(0usize) += 1;
    }
    assert!(
        edges.values().all(|&c| c % 2 == 0),
        "open edges: use counts {histogram:?}"
    );
    let non_manifold = edges.values().filter(|&&c| c != 2).count();
    assert!(non_manifold * 50 < edges.len(), "use counts {histogram:?}");
    // Smoothed faces: two thirds of the triangle normals within 15° of a face normal of
    // the box (a grasp planner's friction cones need that).
    let aligned = (0..mesh.triangles().len())
        .filter(|&t| {
            let n = mesh.triangle_normal(t);
            n.x.abs().max(n.y.abs()).max(n.z.abs()) > 15f32.to_radians().cos()
        })
        .count();
    assert!(
        aligned * 100 > mesh.triangles().len() * 65,
        "{aligned} of {} triangles aligned",
        mesh.triangles().len()
    );
    let volume = mesh.signed_volume();
    let grown = size.map(|s| (s + 2.0 * report.offset_m) as f64);
    // The α-ball rounds edges and corners, so a little less than the grown box.
    let want = grown[0] * grown[1] * grown[2];
    assert!(
        (volume / want - 1.0).abs() < 0.15,
        "volume {volume} vs {want}"
    );
}

#[test]
fn one_sided_patch_becomes_a_thin_shell() {
    // A 6 cm square, as a camera sees one face of a box.
    let points: Vec<Point3<f32>> = (0..40)
        .flat_map(|i| (0..40).map(move |j| Point3::new(i as f32 * 0.0015, j as f32 * 0.0015, 0.0)))
        .collect();
    let (mesh, report) = alpha_hull_mesh(&points, &AlphaHullConfig::default()).unwrap();
    let (lo, hi) = mesh.aabb().unwrap();
    let thickness = hi.z - lo.z;
    assert!(
        thickness > 0.0 && thickness < 4.0 * report.voxel_m,
        "{thickness}"
    );
    assert!((hi.x - lo.x - 0.0585).abs() < 2.0 * report.voxel_m);
    assert!(mesh.signed_volume() > 0.0);
}

#[test]
fn concavity_wider_than_alpha_stays_open() {
    // Two perpendicular 10 cm plates meeting along an edge (an L in x-z):
    // the hull must not fill the empty quadrant between them.
    let mut points = Vec::new();
    for i in 0..50 {
        for j in 0..25 {
            let (u, w) = (i as f32 * 0.002, j as f32 * 0.002);
            points.push(Point3::new(u, w, 0.0));
            points.push(Point3::new(0.0, w, u));
        }
    }
    let config = AlphaHullConfig {
        alpha_m: Some(0.01),
        ..AlphaHullConfig::default()
    };
    let (mesh, _) = alpha_hull_mesh(&points, &config).unwrap();
    // The middle of the empty quadrant is outside: far from every vertex's
    // side, i.e. no vertex lies deep inside it, and the volume is that of two
    // thin plates, far below the filled quadrant's 0.1 · 0.1 · 0.05 / 2.
    let filled = 0.1 * 0.1 * 0.05 / 2.0;
    assert!(
        mesh.signed_volume() < 0.3 * filled,
        "{}",
        mesh.signed_volume()
    );
    assert!(
        !mesh
            .vertices()
            .iter()
            .any(|v| v.x > 0.03 && v.z > 0.03 && v.x < 0.09 && v.z < 0.09)
    );
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    assert!(matches!(
        alpha_hull_mesh(&[], &AlphaHullConfig::default()),
        Err(CloudError::Empty { .. })
    ));
    let nan = [Point3::new(0.0, f32::NAN, 0.0), Point3::origin()];
    let e = alpha_hull_mesh(&nan, &AlphaHullConfig::default()).unwrap_err();
    assert!(e.to_string().contains("point 0"), "{e}");
    let same = [Point3::origin(); 5];
    assert!(matches!(
        alpha_hull_mesh(&same, &AlphaHullConfig::default()),
        Err(CloudError::InvalidParameter { .. })
    ));
    let negative = AlphaHullConfig {
        alpha_m: Some(-1.0),
        ..AlphaHullConfig::default()
    };
    let e = alpha_hull_mesh(&fibonacci_sphere(100, 0.1), &negative).unwrap_err();
    assert!(e.to_string().contains("alpha_m"), "{e}");
    // A single point with an explicit α is a small closed blob.
    let one = AlphaHullConfig {
        alpha_m: Some(0.01),
        ..AlphaHullConfig::default()
    };
    let (mesh, _) = alpha_hull_mesh(&[Point3::origin()], &one).unwrap();
    assert!(mesh.signed_volume() > 0.0);
}
