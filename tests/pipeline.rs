//! The crates working together: objects → simulated scans → files → metrics.

use cloud::PointCloud;
use cloud::procedural::ProceduralObject;
use metrics::emd::AuctionEmd;

fn complete_and_partial(object: ProceduralObject, seed: u64, n: usize) -> (PointCloud, PointCloud) {
    let mesh = object.generate(seed);
    let dense = cloud::sampling::sample_points_uniformly(&mesh, 20 * n, seed).unwrap();
    let complete =
        dense.select(&cloud::fps::farthest_point_down_sample(dense.points(), n).unwrap());
    let aabb = mesh.aabb().unwrap();
    let view = cloud::partial_view::random_view_around(aabb, (0.5, 0.8), seed).unwrap();
    let raw = cloud::partial_view::simulate_partial_view(&mesh, &view).unwrap();
    let partial = cloud::fps::resample_to_count(&raw, n, seed).unwrap();
    (complete, partial)
}

#[test]
fn a_scan_lies_on_the_surface_but_misses_its_far_side() {
    for object in [
        ProceduralObject::Can,
        ProceduralObject::Mug,
        ProceduralObject::Box,
    ] {
        let mesh = object.generate(3);
        let surface = cloud::sampling::sample_points_uniformly(&mesh, 100_000, 1).unwrap();
        let (_, partial) = complete_and_partial(object, 3, 1024);
        let cd = metrics::chamfer::chamfer_distance(partial.points(), surface.points()).unwrap();
        // Every scanned point is within sensor noise of the true surface...
        assert!(cd.mean_pred_to_gt < 0.004, "{object:?}: {cd:?}");
        // ...but much of the surface is far from any scanned point.
        assert!(
            cd.mean_gt_to_pred > 3.0 * cd.mean_pred_to_gt,
            "{object:?}: {cd:?}"
        );
    }
}

#[test]
fn metrics_survive_a_file_round_trip_exactly() {
    let (complete, partial) = complete_and_partial(ProceduralObject::Bottle, 5, 512);
    let dir = std::env::temp_dir().join(format!("transsc-pipeline-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let before = metrics::chamfer::chamfer_distance(partial.points(), complete.points()).unwrap();
    for ext in ["ply", "pcd", "npy"] {
        let (pa, pc) = (dir.join(format!("p.{ext}")), dir.join(format!("c.{ext}")));
        cloud::io::write_point_cloud(&pa, &partial).unwrap();
        cloud::io::write_point_cloud(&pc, &complete).unwrap();
        let (ra, rc) = (
            cloud::io::read_point_cloud(&pa).unwrap(),
            cloud::io::read_point_cloud(&pc).unwrap(),
        );
        assert_eq!(ra.points(), partial.points(), "{ext}");
        let after = metrics::chamfer::chamfer_distance(ra.points(), rc.points()).unwrap();
        assert_eq!(before.l2(), after.l2(), "{ext}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn normalising_scales_each_metric_by_its_units() {
    let (complete, partial) = complete_and_partial(ProceduralObject::Banana, 2, 512);
    let (norm, t) = cloud::normalize::normalize_to_unit_sphere(&complete).unwrap();
    let partial_n = t.apply(&partial);
    let cd_m = metrics::chamfer::chamfer_distance(partial.points(), complete.points()).unwrap();
    let cd_n = metrics::chamfer::chamfer_distance(partial_n.points(), norm.points()).unwrap();
    let s = 1.0 / t.scale as f64;
    // Lengths scale by 1/scale, squared lengths by its square: the unit in each
    // metric's name is the unit it carries.
    assert!(
        (cd_n.l1() - cd_m.l1() * s).abs() < 1e-4 * cd_n.l1(),
        "{cd_m:?} {cd_n:?}"
    );
    assert!((cd_n.l2() - cd_m.l2() * s * s).abs() < 1e-3 * cd_n.l2());
    let emd = AuctionEmd::new(1e-5).unwrap();
    let e_m = emd.solve(partial.points(), complete.points()).unwrap();
    let e_n = AuctionEmd::new((1e-5 * s) as f32)
        .unwrap()
        .solve(partial_n.points(), norm.points())
        .unwrap();
    let tol = (e_m.gap_bound + e_n.gap_bound / s) * s + 1e-6;
    assert!(
        (e_n.cost - e_m.cost * s).abs() <= tol,
        "{} vs {}",
        e_n.cost,
        e_m.cost * s
    );
}

#[test]
fn real_ycb_scan_through_the_pipeline() {
    let Some(data) = transsc_tests::shared_data_dir() else {
        return;
    };
    let path = data.join("ycb/006_mustard_bottle/textured.obj");
    let mesh = cloud::io::read_triangle_mesh(&path).unwrap();
    // Google 16k scans are metres with the origin at the base: a mustard bottle is
    // about 0.19 m tall.
    let (lo, hi) = mesh.aabb().unwrap();
    assert!((0.15..0.25).contains(&(hi - lo).max()), "{lo} {hi}");
    let view = cloud::partial_view::random_view_around((lo, hi), (0.5, 0.8), 11).unwrap();
    let raw = cloud::partial_view::simulate_partial_view(&mesh, &view).unwrap();
    assert!(raw.len() > 500, "only {} points seen", raw.len());
    let partial = cloud::fps::resample_to_count(&raw, 2048, 0).unwrap();
    let surface = cloud::sampling::sample_points_uniformly(&mesh, 2048, 0).unwrap();
    let emd = AuctionEmd::default()
        .solve(partial.points(), surface.points())
        .unwrap();
    let oracle = cloud::sampling::sample_points_uniformly(&mesh, 2048, 1).unwrap();
    let floor = AuctionEmd::default()
        .solve(oracle.points(), surface.points())
        .unwrap();
    assert!(
        emd.cost > 2.0 * floor.cost,
        "partial {} vs oracle {}",
        emd.cost,
        floor.cost
    );
}
