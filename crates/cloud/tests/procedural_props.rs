//! Properties of the procedural objects and of simulated partial views of them,
//! checked against independent references: edge counts and Euler
//! characteristics, analytic volumes, brute-force ray casting, analytic normals.

mod common;

use std::collections::{HashMap, HashSet};
use std::f64::consts::PI;

use cloud::TriangleMesh;
use cloud::nalgebra::{Point3, Vector3};
use cloud::partial_view::{ViewParams, random_view_around, simulate_partial_view};
use cloud::procedural::{
    BottleParams, CanParams, LATHE_SEGMENTS, MugParams, ObjectParams, ProceduralObject,
    ScissorsParams, generate_with,
};
use cloud::{CloudError, PointCloud};
use proptest::prelude::*;

const SEEDS: std::ops::Range<u64> = 0..6;

/// (undirected edges not shared by exactly two triangles, directed edges used
/// twice): both zero for a closed, consistently oriented surface.
fn edge_defects(mesh: &TriangleMesh) -> (usize, usize) {
    let mut undirected: HashMap<(u32, u32), usize> = HashMap::new();
    let mut directed = HashSet::new();
    let mut repeated = 0;
    for t in mesh.triangles() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *undirected.entry((a.min(b), a.max(b))).or_default() += 1;
            if !directed.insert((a, b)) {
                repeated += 1;
            }
        }
    }
    (undirected.values().filter(|&&c| c != 2).count(), repeated)
}

/// Connected components (by shared vertices) and the Euler characteristic
/// V − E + F of the used vertices.
fn components_and_euler(mesh: &TriangleMesh) -> (usize, i64) {
    let n = mesh.vertices().len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut edges = HashSet::new();
    let mut used = HashSet::new();
    for t in mesh.triangles() {
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            edges.insert((a.min(b), a.max(b)));
            used.insert(a);
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            parent[ra] = rb;
        }
    }
    let roots: HashSet<usize> = used.iter().map(|&v| find(&mut parent, v)).collect();
    let euler = used.len() as i64 - edges.len() as i64 + mesh.triangles().len() as i64;
    (roots.len(), euler)
}

/// Expected (closed parts, total genus): the mug's handle makes a through-hole,
/// each scissors finger loop is a torus, the drill is five parts.
fn expected_topology(object: ProceduralObject) -> (usize, i64) {
    match object {
        ProceduralObject::Mug => (1, 1),
        ProceduralObject::Drill => (5, 0),
        ProceduralObject::Scissors => (7, 2),
        _ => (1, 0),
    }
}

/// Bounding-box extents (x, y, z) in metres each object must fall within: the
/// sampled ranges of its YCB models, with room for rims, caps and handles.
fn extent_range(object: ProceduralObject) -> [(f32, f32); 3] {
    match object {
        ProceduralObject::Box => [(0.06, 0.20), (0.035, 0.10), (0.06, 0.22)],
        ProceduralObject::Can => [(0.059, 0.10), (0.059, 0.10), (0.07, 0.14)],
        ProceduralObject::Bottle => [(0.069, 0.10), (0.043, 0.07), (0.118, 0.265)],
        ProceduralObject::Mug => [(0.095, 0.13), (0.073, 0.09), (0.075, 0.10)],
        ProceduralObject::Bowl => [(0.13, 0.17), (0.13, 0.17), (0.045, 0.065)],
        ProceduralObject::Banana => [(0.12, 0.22), (0.025, 0.09), (0.03, 0.06)],
        ProceduralObject::Drill => [(0.16, 0.25), (0.05, 0.08), (0.13, 0.2)],
        ProceduralObject::Scissors => [(0.14, 0.26), (0.06, 0.11), (0.004, 0.008)],
    }
}

#[test]
fn every_object_is_closed_oriented_finite_and_within_its_ycb_sizes() {
    for object in ProceduralObject::ALL {
        for seed in SEEDS {
            let mesh = object.generate(seed);
            let what = format!("{object} seed {seed}");
            assert!(
                mesh.vertices()
                    .iter()
                    .all(|p| p.iter().all(|c| c.is_finite())),
                "{what}"
            );
            assert_eq!(edge_defects(&mesh), (0, 0), "{what}");
            assert!(
                mesh.signed_volume() > 0.0,
                "{what}: {}",
                mesh.signed_volume()
            );
            let smallest = (0..mesh.triangles().len())
                .map(|t| mesh.triangle_area(t))
                .fold(f32::INFINITY, f32::min);
            assert!(
                smallest > 1e-9,
                "{what}: degenerate triangle of {smallest} m²"
            );
            let n = mesh.triangles().len();
            assert!((12..=5000).contains(&n), "{what}: {n} triangles");
            let (parts, euler) = components_and_euler(&mesh);
            let (want_parts, genus) = expected_topology(object);
            assert_eq!(parts, want_parts, "{what}");
            assert_eq!(euler, 2 * parts as i64 - 2 * genus, "{what}");
            // Resting on z = 0 with the base centred on the origin.
            let (lo, hi) = mesh.aabb().unwrap();
            assert!(lo.z.abs() < 1e-6, "{what}: lowest point at {}", lo.z);
            let extent = hi - lo;
            for (axis, (min, max)) in extent_range(object).into_iter().enumerate() {
                assert!(
                    (min..=max).contains(&extent[axis]),
                    "{what}: extent {} along axis {axis} outside [{min}, {max}]",
                    extent[axis]
                );
            }
            if object != ProceduralObject::Mug {
                let centre = (lo + hi.coords) / 2.0;
                assert!(
                    centre.x.abs() < 1e-5 && centre.y.abs() < 1e-5,
                    "{what}: {centre}"
                );
            }
        }
    }
}

#[test]
fn sampled_parameters_always_validate_and_build_closed_meshes() {
    // `generate` relies on this: its parameters come from the sampler only.
    for object in ProceduralObject::ALL {
        for seed in 0..2000 {
            let params = object.sample_params(seed);
            assert!(
                params.validate().is_ok(),
                "{object} seed {seed}: {:?}",
                params.validate()
            );
            if seed < 200 {
                let mesh = generate_with(&params).unwrap();
                assert_eq!(edge_defects(&mesh), (0, 0), "{object} seed {seed}");
                let (parts, euler) = components_and_euler(&mesh);
                let (want_parts, genus) = expected_topology(object);
                assert_eq!((parts, euler), (want_parts, 2 * parts as i64 - 2 * genus));
            }
        }
    }
}

#[test]
fn same_seed_gives_identical_bytes_and_seeds_differ() {
    let bits = |m: &TriangleMesh| -> Vec<u32> {
        m.vertices()
            .iter()
            .flat_map(|p| p.iter().map(|c| c.to_bits()))
            .collect()
    };
    for object in ProceduralObject::ALL {
        let (a, b, c) = (object.generate(7), object.generate(7), object.generate(8));
        assert_eq!(bits(&a), bits(&b), "{object}");
        assert_eq!(a.triangles(), b.triangles(), "{object}");
        assert_ne!(bits(&a), bits(&c), "{object}");
    }
}

#[test]
fn box_and_can_volumes_are_analytic() {
    for seed in SEEDS {
        let ObjectParams::Box(p) = ProceduralObject::Box.sample_params(seed) else {
            panic!("box parameters expected")
        };
        let mesh = ProceduralObject::Box.generate(seed);
        let v = p.size_x as f64 * p.size_y as f64 * p.size_z as f64;
        assert!(
            (mesh.signed_volume() - v).abs() < 1e-6 * v,
            "{} vs {v}",
            mesh.signed_volume()
        );

        let ObjectParams::Can(p) = ProceduralObject::Can.sample_params(seed) else {
            panic!("can parameters expected")
        };
        let mesh = ProceduralObject::Can.generate(seed);
        let (r, h, n) = (p.radius as f64, p.height as f64, LATHE_SEGMENTS as f64);
        // Exactly the inscribed regular prism, and within its tessellation
        // error (1 − sin(2π/n)/(2π/n), 0.29 % at 48 sides) of the cylinder.
        let prism = 0.5 * n * r * r * (2.0 * PI / n).sin() * h;
        assert!((mesh.signed_volume() - prism).abs() < 1e-5 * prism);
        let cylinder = PI * r * r * h;
        let tessellation = 1.0 - (2.0 * PI / n).sin() / (2.0 * PI / n);
        assert!((mesh.signed_volume() - cylinder).abs() <= tessellation * cylinder * 1.01);
    }
}

/// Distance along the ray `origin + t·dir` (unit `dir`) to the first triangle it
/// hits (Möller–Trumbore, both faces), brute force over the whole mesh.
fn first_hit(mesh: &TriangleMesh, origin: &Point3<f32>, dir: &Vector3<f32>) -> Option<f64> {
    let (o, d) = (origin.coords.cast::<f64>(), dir.cast::<f64>());
    let mut best: Option<f64> = None;
    for t in 0..mesh.triangles().len() {
        let [a, b, c] = mesh.triangle(t).map(|p| p.coords.cast::<f64>());
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(&e2);
        let det = e1.dot(&p);
        if det.abs() < 1e-18 {
            continue;
        }
        let s = o - a;
        let u = s.dot(&p) / det;
        let q = s.cross(&e1);
        let v = d.dot(&q) / det;
        if u < -1e-9 || v < -1e-9 || u + v > 1.0 + 1e-9 {
            continue;
        }
        let dist = e2.dot(&q) / det;
        if dist > 1e-9 && best.is_none_or(|b| dist < b) {
            best = Some(dist);
        }
    }
    best
}

#[test]
fn mug_and_bowl_are_open_vessels() {
    for seed in SEEDS {
        let ObjectParams::Mug(p) = ProceduralObject::Mug.sample_params(seed) else {
            panic!("mug parameters expected")
        };
        let mesh = ProceduralObject::Mug.generate(seed);
        let (r, h, t) = (
            p.outer_radius as f64,
            p.height as f64,
            p.wall_thickness as f64,
        );
        let solid = PI * r * r * h;
        let side_wall = PI * (r * r - (r - t) * (r - t)) * (h - t);
        let v = mesh.signed_volume();
        assert!(
            v < 0.6 * solid && v > 0.95 * side_wall,
            "seed {seed}: {v} vs {solid}, {side_wall}"
        );
        // Looking down the axis from above, the first surface is the inside of
        // the bottom, not a lid.
        let above = Point3::new(0.0, 0.0, 1.0);
        let down = -Vector3::z();
        let hit = first_hit(&mesh, &above, &down).unwrap();
        assert!(
            (1.0 - hit - p.bottom_thickness as f64).abs() < 1e-6,
            "seed {seed}: {hit}"
        );
        // A horizontal ray through the handle's opening passes between the
        // handle and the wall to hit the body.
        let between = Point3::new(
            p.outer_radius + 0.5 * p.handle_reach,
            1.0,
            p.handle_centre_z,
        );
        let hit = first_hit(&mesh, &between, &-Vector3::y());
        assert!(
            hit.is_none(),
            "seed {seed}: the handle's opening is closed at {hit:?}"
        );
        let through_handle = Point3::new(p.outer_radius + p.handle_reach, 1.0, p.handle_centre_z);
        let hit = first_hit(&mesh, &through_handle, &-Vector3::y()).unwrap();
        assert!(
            (1.0 - hit - p.handle_half_width as f64).abs() < 1e-3,
            "seed {seed}: {hit}"
        );

        let ObjectParams::Bowl(p) = ProceduralObject::Bowl.sample_params(seed) else {
            panic!("bowl parameters expected")
        };
        let mesh = ProceduralObject::Bowl.generate(seed);
        let hit = first_hit(&mesh, &above, &down).unwrap();
        assert!(
            (1.0 - hit - p.wall_thickness as f64).abs() < 1e-6,
            "seed {seed}: {hit}"
        );
        let outer_cap = PI * (p.rim_radius as f64).powi(2) * p.height as f64;
        assert!(mesh.signed_volume() < 0.3 * outer_cap);
    }
}

#[test]
fn names_round_trip_and_unknown_names_list_the_valid_ones() {
    for object in ProceduralObject::ALL {
        assert_eq!(object.name().parse::<ProceduralObject>().unwrap(), object);
        let shouted = object.name().to_ascii_uppercase();
        assert_eq!(shouted.parse::<ProceduralObject>().unwrap(), object);
        assert_eq!(object.to_string(), object.name());
        assert_eq!(object.sample_params(3).object(), object);
    }
    let err = "teapot".parse::<ProceduralObject>().unwrap_err();
    let message = err.to_string();
    assert!(message.contains("teapot"), "{message}");
    for object in ProceduralObject::ALL {
        assert!(message.contains(object.name()), "{message}");
    }
}

#[test]
fn bad_parameters_are_errors_naming_the_field() {
    let name_of = |p: ObjectParams| match generate_with(&p) {
        Err(CloudError::InvalidParameter { name, .. }) => name,
        other => panic!("expected an invalid parameter, got {other:?}"),
    };
    let can = CanParams {
        radius: f32::NAN,
        height: 0.1,
    };
    assert_eq!(name_of(ObjectParams::Can(can)), "can.radius");
    let ObjectParams::Mug(mug) = ProceduralObject::Mug.sample_params(0) else {
        panic!("mug parameters expected")
    };
    let thick = MugParams {
        wall_thickness: mug.outer_radius,
        ..mug.clone()
    };
    assert_eq!(name_of(ObjectParams::Mug(thick)), "mug.wall_thickness");
    let low = MugParams {
        handle_centre_z: 0.01,
        ..mug
    };
    assert_eq!(name_of(ObjectParams::Mug(low)), "mug.handle_span");
    let ObjectParams::Bottle(bottle) = ProceduralObject::Bottle.sample_params(0) else {
        panic!("bottle parameters expected")
    };
    let flat_cap = BottleParams {
        cap_radius: bottle.neck_radius,
        ..bottle
    };
    assert_eq!(name_of(ObjectParams::Bottle(flat_cap)), "bottle.cap_radius");
}

/// Any parameters `generate_with` accepts give a closed, oriented, finite mesh.
fn assert_sound_or_rejected(params: ObjectParams) -> Result<(), TestCaseError> {
    if let Ok(mesh) = generate_with(&params) {
        prop_assert!(
            mesh.vertices()
                .iter()
                .all(|p| p.iter().all(|c| c.is_finite()))
        );
        prop_assert_eq!(edge_defects(&mesh), (0, 0));
        prop_assert!(mesh.signed_volume() > 0.0, "{:?}", params);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn perturbed_mugs_are_sound_or_rejected(
        seed in 0u64..1000,
        scale in prop::collection::vec(0.3f32..3.0, 9),
    ) {
        let ObjectParams::Mug(p) = ProceduralObject::Mug.sample_params(seed) else {
            panic!("mug parameters expected")
        };
        let p = MugParams {
            outer_radius: p.outer_radius * scale[0],
            height: p.height * scale[1],
            wall_thickness: p.wall_thickness * scale[2],
            bottom_thickness: p.bottom_thickness * scale[3],
            handle_centre_z: p.handle_centre_z * scale[4],
            handle_span: p.handle_span * scale[5],
            handle_reach: p.handle_reach * scale[6],
            handle_half_width: p.handle_half_width * scale[7],
            handle_half_thickness: p.handle_half_thickness * scale[8],
        };
        assert_sound_or_rejected(ObjectParams::Mug(p))?;
    }

    #[test]
    fn perturbed_scissors_and_bottles_are_sound_or_rejected(
        seed in 0u64..1000,
        scale in prop::collection::vec(0.3f32..3.0, 9),
    ) {
        let ObjectParams::Scissors(s) = ProceduralObject::Scissors.sample_params(seed) else {
            panic!("scissors parameters expected")
        };
        let s = ScissorsParams {
            blade_length: s.blade_length * scale[0],
            blade_width: s.blade_width * scale[1],
            handle_length: s.handle_length * scale[2],
            loop_offset: s.loop_offset * scale[3],
            loop_inner_radius: [s.loop_inner_radius[0] * scale[4], s.loop_inner_radius[1] * scale[5]],
            loop_band: s.loop_band * scale[6],
            thickness: s.thickness * scale[7],
        };
        assert_sound_or_rejected(ObjectParams::Scissors(s))?;
        let ObjectParams::Bottle(b) = ProceduralObject::Bottle.sample_params(seed) else {
            panic!("bottle parameters expected")
        };
        let b = BottleParams {
            body_half_x: b.body_half_x * scale[0],
            body_half_y: b.body_half_y * scale[1],
            body_exponent: b.body_exponent * scale[2],
            body_height: b.body_height * scale[3],
            shoulder_height: b.shoulder_height * scale[4],
            neck_height: b.neck_height * scale[5],
            neck_radius: b.neck_radius * scale[6],
            cap_height: b.cap_height * scale[7],
            cap_radius: b.cap_radius * scale[8],
        };
        assert_sound_or_rejected(ObjectParams::Bottle(b))?;
    }
}

fn noiseless_view(mesh: &TriangleMesh, seed: u64) -> ViewParams {
    let mut view = random_view_around(mesh.aabb().unwrap(), (0.5, 0.9), seed).unwrap();
    view.depth_noise_std_m = 0.0;
    view
}

#[test]
fn random_views_look_at_the_centre_from_above_within_range() {
    let (lo, hi) = (
        Point3::new(-0.04f32, -0.03, 0.0),
        Point3::new(0.06f32, 0.03, 0.2),
    );
    for seed in 0..50 {
        let view = random_view_around((lo, hi), (0.5, 0.9), seed).unwrap();
        assert_eq!(view.target, Point3::new(0.01, 0.0, 0.1));
        let d = (view.eye - view.target).norm();
        assert!((0.5 - 1e-5..=0.9 + 1e-5).contains(&d), "{d}");
        assert!(view.eye.z > view.target.z, "{}", view.eye);
        assert_eq!(
            view,
            random_view_around((lo, hi), (0.5, 0.9), seed).unwrap()
        );
    }
}

#[test]
fn every_object_is_seen_by_many_pixels_all_on_visible_surface() {
    for object in ProceduralObject::ALL {
        for seed in 0..2 {
            let mesh = object.generate(seed);
            let view = noiseless_view(&mesh, seed);
            let cloud = simulate_partial_view(&mesh, &view).unwrap();
            let what = format!("{object} seed {seed}");
            assert!(cloud.len() > 1500, "{what}: only {} points", cloud.len());
            // Every point is the first surface along its ray from the eye.
            for p in cloud.points().iter().step_by(cloud.len() / 150) {
                let to_p = p - view.eye;
                let hit = first_hit(&mesh, &view.eye, &to_p.normalize()).unwrap();
                let gap = (hit - to_p.norm() as f64).abs();
                assert!(gap < 2e-4, "{what}: point {p} is {gap} m off the first hit");
            }
        }
    }
}

/// The outward normals of the can's faces (side facet, lid, bottom) that `p`
/// lies on: one, or two on a rim.
fn can_face_normals(p: &Point3<f32>, params: &CanParams) -> Vec<Vector3<f32>> {
    let step = std::f32::consts::TAU / LATHE_SEGMENTS as f32;
    let facet = (p.y.atan2(p.x).rem_euclid(std::f32::consts::TAU) / step).floor();
    let mid = (facet + 0.5) * step;
    let side = Vector3::new(mid.cos(), mid.sin(), 0.0);
    let apothem = params.radius * (step / 2.0).cos();
    let mut faces = Vec::new();
    if (side.dot(&p.coords) - apothem).abs() < 1e-5 {
        faces.push(side);
    }
    if (p.z - params.height).abs() < 1e-5 {
        faces.push(Vector3::z());
    }
    if p.z.abs() < 1e-5 {
        faces.push(-Vector3::z());
    }
    assert!(!faces.is_empty(), "{p} is on no face of the can");
    faces
}

#[test]
fn a_view_of_a_can_sees_only_its_camera_facing_side() {
    for seed in SEEDS {
        let ObjectParams::Can(params) = ProceduralObject::Can.sample_params(seed) else {
            panic!("can parameters expected")
        };
        let mesh = ProceduralObject::Can.generate(seed);
        let view = noiseless_view(&mesh, seed);
        let cloud = simulate_partial_view(&mesh, &view).unwrap();
        assert!(cloud.len() > 3000, "{}", cloud.len());
        let (mut side, mut top) = (0, 0);
        for p in cloud.points() {
            let faces = can_face_normals(p, &params);
            let towards_eye = (view.eye - p).normalize();
            let facing = faces
                .iter()
                .map(|n| n.dot(&towards_eye))
                .fold(f32::MIN, f32::max);
            assert!(facing > -1e-3, "seed {seed}: {p} faces away ({facing})");
            assert!(
                faces != [-Vector3::z()],
                "seed {seed}: the bottom is on the table"
            );
            match faces[..] {
                [n] if n.z == 0.0 => side += 1,
                [n] if n.z == 1.0 => top += 1,
                _ => {}
            }
        }
        // A camera above the can sees part of its side and its lid.
        assert!(
            side > 500 && top > 500,
            "seed {seed}: side {side}, top {top}"
        );
    }
}

fn flat_bits(c: &PointCloud) -> Vec<u32> {
    c.to_flat().iter().map(|x| x.to_bits()).collect()
}

#[test]
fn noisy_views_are_seeded_and_noise_is_axial_with_the_asked_spread() {
    let mesh = ProceduralObject::Bottle.generate(4);
    let clean_view = noiseless_view(&mesh, 4);
    let clean = simulate_partial_view(&mesh, &clean_view).unwrap();
    let sigma = 0.002f32;
    let noisy_view = ViewParams {
        depth_noise_std_m: sigma,
        seed: 99,
        ..clean_view.clone()
    };
    let noisy = simulate_partial_view(&mesh, &noisy_view).unwrap();
    let again = simulate_partial_view(&mesh, &noisy_view).unwrap();
    assert_eq!(flat_bits(&noisy), flat_bits(&again));
    let other = simulate_partial_view(
        &mesh,
        &ViewParams {
            seed: 100,
            ..noisy_view.clone()
        },
    )
    .unwrap();
    assert_ne!(flat_bits(&noisy), flat_bits(&other));

    // Pixel by pixel, the noisy point lies on the clean point's ray (axial
    // noise), displaced in depth by a N(0, σ) draw.
    assert_eq!(noisy.len(), clean.len());
    let pose = noisy_view.world_from_camera().unwrap().inverse();
    let diffs: Vec<f64> = clean
        .points()
        .iter()
        .zip(noisy.points())
        .map(|(c, n)| {
            let (c, n) = (pose * c, pose * n);
            let ray = c.coords / c.z;
            assert!((n.coords / n.z - ray).norm() < 1e-5, "{c} vs {n}");
            (n.z - c.z) as f64
        })
        .collect();
    let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
    let std = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diffs.len() as f64).sqrt();
    assert!(mean.abs() < 0.1 * sigma as f64, "{mean}");
    assert!((std / sigma as f64 - 1.0).abs() < 0.05, "{std}");
}

#[test]
fn a_real_ycb_scan_renders_to_its_first_surface() {
    let Some(data) = common::shared_data_dir() else {
        return;
    };
    let path = data.join("ycb/006_mustard_bottle/textured.obj");
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(&path, &options).unwrap();
    let (mut vertices, mut triangles) = (Vec::new(), Vec::new());
    for m in &models {
        let offset = vertices.len() as u32;
        vertices.extend(
            m.mesh
                .positions
                .chunks_exact(3)
                .map(|p| Point3::new(p[0], p[1], p[2])),
        );
        triangles.extend(
            m.mesh
                .indices
                .chunks_exact(3)
                .map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]),
        );
    }
    let mesh = TriangleMesh::new(vertices, triangles).unwrap();
    assert!(mesh.triangles().len() > 10_000);
    let view = noiseless_view(&mesh, 11);
    let cloud = simulate_partial_view(&mesh, &view).unwrap();
    assert!(cloud.len() > 5000, "only {} points", cloud.len());
    for p in cloud.points().iter().step_by(cloud.len() / 60) {
        let to_p = p - view.eye;
        let hit = first_hit(&mesh, &view.eye, &to_p.normalize()).unwrap();
        assert!(
            (hit - to_p.norm() as f64).abs() < 2e-4,
            "{p} is not the first hit"
        );
    }
}
