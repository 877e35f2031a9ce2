//! Readers against real files written by other tools (PCL, trimesh, assimp,
//! ply-rs, Blender, YCB, ACRONYM, Franka), under `$TRANSSC_SHARED_DATA`.
//! Expected counts come from the data's SOURCES.md or from the files' own
//! text (line counts, binary headers), never from our readers.

use std::path::{Path, PathBuf};

use cloud::io::pcd::{PcdData, read_pcd};
use cloud::io::ply::{PlyEncoding, read_ply};
use cloud::io::{read_point_cloud, read_triangle_mesh};
use cloud::{CloudError, Location, TriangleMesh};

mod common;

fn files_in(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some(ext))
        .collect();
    v.sort();
    v
}

/// Triangles a fan triangulation makes of the polygons of a PLY `face` element.
fn fan_triangles(path: &Path) -> usize {
    let data = read_ply(path).unwrap();
    let Some(face) = data.element("face") else {
        return 0;
    };
    let list = face
        .list("vertex_indices")
        .or_else(|| face.list("vertex_index"))
        .unwrap();
    list.rows().map(|r| r.len() - 2).sum()
}

#[test]
fn every_ply_file_parses_except_the_truncated_one() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let files = files_in(&root.join("formats/ply"), "ply");
    assert_eq!(files.len(), 24, "expected the 24 PLY files of SOURCES.md");
    for path in files {
        let result = read_ply(&path);
        if path.ends_with("plyrs_leading_spaces_ok_ascii.ply") {
            // ply-rs calls it "ok", but its header declares 4 points and the
            // file holds 5: reading 4 would silently drop one.
            match result {
                Err(CloudError::Parse {
                    location: Location::Line(13),
                    message,
                    ..
                }) => assert!(
                    message.contains(
                        "1 more data line(s) follow the last entry; the header \
                                      declares 4 point entries"
                    ),
                    "{message}"
                ),
                other => panic!("5 points under a count of 4 gave {other:?}"),
            }
        } else if path.ends_with("plyrs_single_elements_err_ascii.ply") {
            match result {
                Err(CloudError::Parse {
                    path: p,
                    location: Location::Line(10),
                    message,
                }) => {
                    assert_eq!(p, path);
                    assert!(
                        message.contains("file ends after 1 of the 2 point entries"),
                        "{message}"
                    );
                }
                other => panic!("truncated PLY gave {other:?}"),
            }
        } else {
            result.unwrap_or_else(|e| panic!("{e}"));
        }
    }
}

#[test]
fn ply_counts_match_sources() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let dir = root.join("formats/ply");
    // (file, vertices, face-element count, has normals, has colours)
    let table: &[(&str, usize, usize, bool, bool)] = &[
        ("trimesh_bunny.ply", 8171, 16301, false, false),
        ("trimesh_cycloidal.ply", 21384, 43368, false, true),
        ("trimesh_fuze.ply", 502, 1000, false, true),
        ("trimesh_points_bin.ply", 5, 0, false, false),
        ("trimesh_points_ascii.ply", 5, 0, false, false),
        ("trimesh_points_ascii_with_lists.ply", 5, 0, false, false),
        ("trimesh_suzanne.ply", 1966, 500, true, false),
        ("trimesh_reference.ply", 845, 1610, false, true),
        ("trimesh_metadata.ply", 4, 2, false, false),
        ("trimesh_ply_empty_bin.ply", 0, 0, true, false),
        ("plyrs_house_2_ok_ascii.ply", 5, 3, false, false),
        ("plyrs_house_2_ok_little_endian.ply", 5, 3, false, false),
        ("plyrs_greg_turk_example2_ok_ascii.ply", 8, 7, false, true),
        ("assimp_points.ply", 4, 0, true, true),
        ("assimp_float-color.ply", 3, 1, false, true),
        ("assimp_cube.ply", 8, 6, false, false),
        (
            "assimp_cube_binary_header_with_RN_newline.ply",
            8,
            12,
            false,
            false,
        ),
        ("assimp_pond.0.ply", 70051, 0, true, true),
        ("pcl_cube.ply", 24, 12, false, false),
    ];
    for &(name, vertices, faces, normals, colors) in table {
        let path = dir.join(name);
        let cloud = read_point_cloud(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(cloud.len(), vertices, "{name} vertices");
        assert_eq!(cloud.normals().is_some(), normals, "{name} normals");
        assert_eq!(cloud.colors().is_some(), colors, "{name} colours");
        let data = read_ply(&path).unwrap();
        let declared_faces = data.element("face").map_or(0, |f| f.count);
        assert_eq!(declared_faces, faces, "{name} faces");
        let mesh = read_triangle_mesh(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(mesh.vertices().len(), vertices, "{name} mesh vertices");
        assert_eq!(
            mesh.triangles().len(),
            fan_triangles(&path),
            "{name} triangles"
        );
        if let Some(c) = cloud.colors() {
            assert!(
                c.iter().flatten().all(|v| (0.0..=1.0).contains(v)),
                "{name}"
            );
        }
    }
}

#[test]
fn ply_encodings_and_headers_are_recognised() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let dir = root.join("formats/ply");
    let enc = |n: &str| read_ply(&dir.join(n)).unwrap().encoding;
    assert_eq!(enc("trimesh_bunny.ply"), PlyEncoding::Ascii);
    assert_eq!(
        enc("trimesh_cycloidal.ply"),
        PlyEncoding::BinaryLittleEndian
    );
    // CRLF header before a binary body: the body must start right after "\r\n".
    let crlf =
        read_triangle_mesh(&dir.join("assimp_cube_binary_header_with_RN_newline.ply")).unwrap();
    for v in crlf.vertices() {
        assert!(v.iter().all(|c| c.abs() <= 1.0), "misaligned body: {v:?}");
    }
    // Stanford bunny: the zipper coordinates are in metres, about 0.15 m across.
    let bunny = read_point_cloud(&dir.join("trimesh_bunny.ply")).unwrap();
    let (lo, hi) = bunny.aabb().unwrap();
    let extent = hi - lo;
    assert!(extent.max() > 0.1 && extent.max() < 0.2, "{extent:?}");
    let bunny_ply = read_ply(&dir.join("trimesh_bunny.ply")).unwrap();
    let vertex = bunny_ply.element("vertex").unwrap();
    assert_eq!(vertex.scalar("confidence").unwrap().count(), 8171);
    // Float colours are taken as already in [0, 1].
    let float_color = read_point_cloud(&dir.join("assimp_float-color.ply")).unwrap();
    assert_eq!(float_color.colors().unwrap(), &[[0.0, 0.0, 1.0]; 3]);
    // Normals of the pond scan (declared after the colour-free xyz) are unit.
    let pond = read_point_cloud(&dir.join("assimp_pond.0.ply")).unwrap();
    let unit = pond
        .normals()
        .unwrap()
        .iter()
        .filter(|n| (n.norm() - 1.0).abs() < 1e-3)
        .count();
    assert!(
        unit as f64 > 0.99 * pond.len() as f64,
        "{unit} unit normals"
    );
}

#[test]
fn ply_ascii_syntax_cases_give_the_written_values() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let dir = root.join("formats/ply");
    let column = |file: &str, element: &str, name: &str| -> Vec<f64> {
        let data = read_ply(&dir.join(file)).unwrap();
        data.element(element)
            .unwrap()
            .scalar(name)
            .unwrap()
            .collect()
    };
    let f = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>();
    // Leading whitespace on data lines is fine once the count is made honest.
    let leading = "plyrs_leading_spaces_ok_ascii.ply";
    let text = std::fs::read_to_string(dir.join(leading)).unwrap();
    let honest = text.replace("element point 4", "element point 5");
    let data = cloud::io::ply::parse_ply(honest.as_bytes(), Path::new(leading)).unwrap();
    let point = data.element("point").unwrap();
    let x: Vec<f64> = point.scalar("x").unwrap().collect();
    assert_eq!(x, f(&[21.0, 1.0, 11.0, 1.2, 42.0]));
    let y: Vec<f64> = point.scalar("y").unwrap().collect();
    assert_eq!(y, f(&[14.0, 3.0, 12.0, 3.4, 17.0]));
    let exponent = "plyrs_exponent_values_ok_ascii.ply";
    assert_eq!(column(exponent, "point", "x"), f(&[-7e-2]));
    assert_eq!(column(exponent, "point", "y"), f(&[5e2]));
    let atomic = read_ply(&dir.join("plyrs_all_atomic_types_ok_ascii.ply")).unwrap();
    let point = atomic.element("point").unwrap();
    let values: Vec<f64> = point
        .properties
        .iter()
        .map(|p| point.scalar(&p.name).unwrap().next().unwrap())
        .collect();
    assert_eq!(
        values,
        (1..=8).flat_map(|v| [v as f64; 2]).collect::<Vec<_>>()
    );
    let header_min = read_ply(&dir.join("plyrs_header_min_ok_ascii.ply")).unwrap();
    assert!(header_min.elements.is_empty());
    // Files without a vertex element are not point clouds.
    assert!(matches!(
        read_point_cloud(&dir.join("plyrs_exponent_values_ok_ascii.ply")),
        Err(CloudError::Unsupported { message, .. }) if message.contains("vertex")
    ));
}

#[test]
fn ply_twins_in_different_encodings_agree() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let dir = root.join("formats/ply");
    let ascii = read_ply(&dir.join("plyrs_house_2_ok_ascii.ply")).unwrap();
    let binary = read_ply(&dir.join("plyrs_house_2_ok_little_endian.ply")).unwrap();
    assert_eq!(ascii.elements, binary.elements);
    let a = read_triangle_mesh(&dir.join("plyrs_house_2_ok_ascii.ply")).unwrap();
    let b = read_triangle_mesh(&dir.join("plyrs_house_2_ok_little_endian.ply")).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.triangles(), &[[0, 1, 2], [0, 3, 1], [1, 3, 4]]);
    let pa = read_point_cloud(&dir.join("trimesh_points_ascii.ply")).unwrap();
    let pb = read_point_cloud(&dir.join("trimesh_points_bin.ply")).unwrap();
    assert_eq!(pa.points(), pb.points());
}

#[test]
fn pcd_counts_and_headers_match_sources() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let dir = root.join("formats/pcd");
    // (file, points, data, normals, colours)
    let table: &[(&str, usize, PcdData, bool, bool)] = &[
        ("bunny.pcd", 397, PcdData::Ascii, false, false),
        ("bun0.pcd", 397, PcdData::Ascii, true, false),
        ("nhood_test.pcd", 36, PcdData::Ascii, false, false),
        ("octants.pcd", 8, PcdData::Ascii, false, false),
        ("colored_cloud.pcd", 1000, PcdData::Binary, true, true),
        ("office1_keypoints.pcd", 1318, PcdData::Binary, false, false),
        ("curve_close.pcd", 110, PcdData::Binary, false, false),
        ("milk.pcd", 13704, PcdData::BinaryCompressed, false, false),
        ("car6.pcd", 10031, PcdData::BinaryCompressed, false, false),
        (
            "cturtle.pcd",
            167198,
            PcdData::BinaryCompressed,
            false,
            false,
        ),
        (
            "milk_color.pcd",
            13704,
            PcdData::BinaryCompressed,
            false,
            true,
        ),
        (
            "pcl_logo.pcd",
            12909,
            PcdData::BinaryCompressed,
            false,
            true,
        ),
        ("chef.pcd", 5092, PcdData::BinaryCompressed, true, false),
    ];
    for &(name, points, data, normals, colors) in table {
        let path = dir.join(name);
        let file = read_pcd(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(file.header.points, points, "{name}");
        assert_eq!(file.header.data, data, "{name}");
        assert_eq!(file.non_finite_count(), 0, "{name}");
        let cloud = read_point_cloud(&path).unwrap();
        assert_eq!(cloud.len(), points, "{name}");
        assert_eq!(cloud.normals().is_some(), normals, "{name}");
        assert_eq!(cloud.colors().is_some(), colors, "{name}");
        if let Some(n) = cloud.normals() {
            let unit = n.iter().filter(|n| (n.norm() - 1.0).abs() < 1e-3).count();
            assert!(
                unit as f64 > 0.99 * n.len() as f64,
                "{name}: {unit} unit normals"
            );
        }
    }
    let bunny = read_pcd(&dir.join("bunny.pcd")).unwrap();
    assert_eq!(bunny.header.version, ".5");
    assert_eq!(bunny.header.viewpoint, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    let column = read_pcd(&dir.join("colored_cloud.pcd")).unwrap();
    assert_eq!((column.header.width, column.header.height), (1, 1000));
    let logo = read_pcd(&dir.join("pcl_logo.pcd")).unwrap();
    assert_eq!(logo.header.viewpoint, [0.0, 0.0, -2.0, 0.0, 1.0, 0.0, 0.0]);
}

#[test]
fn pcd_values_agree_across_files_and_with_the_text() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let dir = root.join("formats/pcd");
    // The same scan stored compressed without and with colour.
    let milk = read_point_cloud(&dir.join("milk.pcd")).unwrap();
    let milk_color = read_point_cloud(&dir.join("milk_color.pcd")).unwrap();
    assert_eq!(milk.points(), milk_color.points());
    // The same bunny in VERSION .5 and 0.7 ascii.
    let bunny = read_point_cloud(&dir.join("bunny.pcd")).unwrap();
    let bun0 = read_point_cloud(&dir.join("bun0.pcd")).unwrap();
    assert_eq!(bunny.points(), bun0.points());
    // Every ascii point equals the numbers on its line.
    let text = std::fs::read_to_string(dir.join("bunny.pcd")).unwrap();
    let body = text.split_once("DATA ascii\n").unwrap().1;
    let parsed: Vec<[f32; 3]> = body
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f32> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    let ours: Vec<[f32; 3]> = bunny.points().iter().map(|p| [p.x, p.y, p.z]).collect();
    assert_eq!(ours, parsed);
}

#[test]
fn organized_pcd_with_nan_keeps_raw_points_and_drops_them_on_read() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let path = root.join("formats/pcd/table_scene_mug_stereo_textured.pcd");
    let file = read_pcd(&path).unwrap();
    assert_eq!((file.header.width, file.header.height), (640, 480));
    assert!(file.header.is_organized());
    assert_eq!(file.cloud.len(), 640 * 480);
    // w = 0, x = 1: a half turn about x; the reader exposes it unchanged.
    assert_eq!(file.header.viewpoint, [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    assert!(file.header.sensor_pose().is_some());
    let nan = file.non_finite_count();
    assert!(nan > 10_000 && nan < 640 * 480 / 2, "{nan} NaN points");
    // PCL marks a missing pixel by setting all three coordinates to NaN.
    for p in file.cloud.points() {
        let bad = p.iter().filter(|c| !c.is_finite()).count();
        assert!(bad == 0 || bad == 3, "partially invalid point {p:?}");
    }
    let cloud = read_point_cloud(&path).unwrap();
    assert_eq!(cloud.len(), 640 * 480 - nan);
    assert_eq!(cloud.colors().unwrap().len(), cloud.len());
    cloud.check_finite().unwrap();
}

#[test]
fn rgba_only_pcd_is_unsupported_naming_the_missing_fields() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let path = root.join("formats/pcd/stereo_left.pcd");
    match read_point_cloud(&path) {
        Err(CloudError::Unsupported { path: p, message }) => {
            assert_eq!(p, path);
            assert!(message.contains("x, y, z"), "{message}");
            assert!(message.contains("rgba"), "{message}");
        }
        other => panic!("expected Unsupported, got {other:?}"),
    }
}

/// `v` and `f` records counted from the text; asserts faces are triangles.
fn obj_counts(path: &Path) -> (usize, usize) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut v = 0;
    let mut f = 0;
    for line in text.lines() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => v += 1,
            Some("f") => {
                assert_eq!(words.count(), 3, "{}: non-triangle face", path.display());
                f += 1;
            }
            _ => {}
        }
    }
    (v, f)
}

fn binary_stl_triangles(path: &Path) -> usize {
    let bytes = std::fs::read(path).unwrap();
    let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
    assert_eq!(
        bytes.len(),
        84 + 50 * n,
        "{} is not binary STL",
        path.display()
    );
    n
}

fn check_extent_in_metres(mesh: &TriangleMesh, name: &str) {
    let (lo, hi) = mesh.aabb().unwrap();
    let extent = (hi - lo).max();
    assert!(extent > 0.01 && extent < 0.6, "{name}: extent {extent} m");
}

#[test]
fn ycb_meshes_read_with_the_counts_in_their_text() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let mut objects = 0;
    for entry in std::fs::read_dir(root.join("ycb")).unwrap() {
        let dir = entry.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        objects += 1;
        let name = dir.file_name().unwrap().to_string_lossy().into_owned();
        let obj = dir.join("textured.obj");
        let mesh = read_triangle_mesh(&obj).unwrap_or_else(|e| panic!("{e}"));
        let (v, f) = obj_counts(&obj);
        assert_eq!(f, 16384, "{name}: SOURCES says 16,384 triangles");
        assert_eq!(mesh.triangles().len(), f, "{name}");
        assert_eq!(
            mesh.vertices().len(),
            v,
            "{name}: every vertex is used once"
        );
        assert_eq!(read_point_cloud(&obj).unwrap().len(), v, "{name}");
        assert!(mesh.signed_volume() > 0.0, "{name}: outward faces");
        check_extent_in_metres(&mesh, &name);

        let stl = dir.join("textured_vhacd.stl");
        let hull = read_triangle_mesh(&stl).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(hull.triangles().len(), binary_stl_triangles(&stl), "{name}");
        assert!(
            hull.vertices().len() < 3 * hull.triangles().len(),
            "{name}: not merged"
        );
        // The convex decomposition covers the object: similar bounds.
        let ((a0, a1), (b0, b1)) = (mesh.aabb().unwrap(), hull.aabb().unwrap());
        assert!(
            (a0 - b0).amax() < 0.02 && (a1 - b1).amax() < 0.02,
            "{name}: bounds differ"
        );
    }
    assert_eq!(objects, 13);
}

#[test]
fn grasp_and_gripper_meshes_read() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let mug =
        root.join("formats/grasp/acronym/examples/meshes/Mug/10f6e09036350e92b3f21f1137c3c347.obj");
    let mesh = read_triangle_mesh(&mug).unwrap();
    let (v, f) = obj_counts(&mug);
    assert_eq!((mesh.vertices().len(), mesh.triangles().len()), (v, f));
    let gripper = root.join("formats/grasp/acronym/franka_gripper_collision_mesh.stl");
    let mesh = read_triangle_mesh(&gripper).unwrap();
    assert_eq!(mesh.triangles().len(), binary_stl_triangles(&gripper));
    check_extent_in_metres(&mesh, "franka gripper");

    let panda = root.join("formats/urdf/franka_panda_pybullet/meshes");
    let mut n = 0;
    for sub in ["collision", "visual"] {
        for path in files_in(&panda.join(sub), "obj") {
            let mesh = read_triangle_mesh(&path).unwrap_or_else(|e| panic!("{e}"));
            let (v, f) = obj_counts(&path);
            assert_eq!(mesh.triangles().len(), f, "{}", path.display());
            assert!(mesh.vertices().len() <= v, "{}", path.display());
            assert_eq!(read_point_cloud(&path).unwrap().len(), v);
            n += 1;
        }
    }
    assert_eq!(n, 12, "10 collision and 2 visual meshes");
    // The same Franka hand collision shape from two repositories, OBJ and STL.
    let hand_obj = read_triangle_mesh(&panda.join("collision/hand.obj")).unwrap();
    let hand_stl = read_triangle_mesh(
        &root.join("formats/urdf/franka_description_xacro/meshes/collision/hand.stl"),
    )
    .unwrap();
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs();
    assert!(rel(hand_obj.surface_area(), hand_stl.surface_area()) < 1e-5);
    assert!(rel(hand_obj.signed_volume(), hand_stl.signed_volume()) < 1e-5);
}

#[test]
fn ycb_video_model_points_read() {
    let Some(root) = common::shared_data_dir() else {
        return;
    };
    let mut n = 0;
    for entry in std::fs::read_dir(root.join("formats/ycb_video/models")).unwrap() {
        let path = entry.unwrap().path().join("points.xyz");
        let lines = std::fs::read_to_string(&path)
            .unwrap()
            .lines()
            .filter(|l| !l.trim().is_empty())
            .count();
        let cloud = read_point_cloud(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(cloud.len(), lines, "{}", path.display());
        assert_eq!(cloud.len(), 2621, "{}", path.display());
        let (lo, hi) = cloud.aabb().unwrap();
        assert!((hi - lo).max() < 0.6, "{}: not metres", path.display());
        n += 1;
    }
    assert_eq!(n, 7);
}
