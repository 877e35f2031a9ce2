//! Write-then-read round trips for every format and encoding, and the
//! dispatch rules of `cloud::io` (extensions, encodings, atomic replacement).

use std::path::{Path, PathBuf};

use cloud::io::pcd::{self, PcdData, PcdLayout};
use cloud::io::ply::{self, PlyEncoding};
use cloud::io::{
    Encoding, npy, read_point_cloud, read_triangle_mesh, write_point_cloud, write_point_cloud_with,
    write_triangle_mesh,
};
use cloud::nalgebra::{Point3, Vector3};
use cloud::{CloudError, PointCloud, TriangleMesh};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Points with awkward floats (signed zero, subnormal, extremes) among random
/// ones, unit normals, and colours on the 8-bit grid so they survive
/// quantisation exactly.
fn sample_cloud(seed: u64, n: usize) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let special = [
        0.0,
        -0.0,
        1e-45,
        1.175_494_4e-38,
        3.402_823_5e38,
        -1e-30,
        0.1,
        123_456.79,
    ];
    let mut points: Vec<Point3<f32>> = (0..n)
        .map(|_| Point3::from(std::array::from_fn(|_| rng.random_range(-2.0f32..2.0))))
        .collect();
    for (i, &s) in special.iter().enumerate().take(n) {
        points[i][i % 3] = s;
    }
    let normals = (0..n)
        .map(|_| {
            let v = Vector3::from(std::array::from_fn(|_| rng.random_range(-1.0f32..1.0)));
            v.try_normalize(1e-3).unwrap_or_else(Vector3::z)
        })
        .collect();
    let colors = (0..n)
        .map(|_| std::array::from_fn(|_| f32::from(rng.random::<u8>()) / 255.0))
        .collect();
    PointCloud::new(points)
        .with_normals(normals)
        .unwrap()
        .with_colors(colors)
        .unwrap()
}

fn bits3(v: impl IntoIterator<Item = f32>) -> Vec<u32> {
    v.into_iter().map(f32::to_bits).collect()
}

fn point_bits(c: &PointCloud) -> Vec<u32> {
    bits3(c.points().iter().flat_map(|p| [p.x, p.y, p.z]))
}

fn normal_bits(c: &PointCloud) -> Option<Vec<u32>> {
    c.normals()
        .map(|n| bits3(n.iter().flat_map(|v| [v.x, v.y, v.z])))
}

fn color_bits(c: &PointCloud) -> Option<Vec<u32>> {
    c.colors().map(|c| bits3(c.iter().flatten().copied()))
}

fn temp(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    (dir, path)
}

/// What a format keeps of a cloud.
struct Keeps {
    normals: bool,
    colors: bool,
}

fn check_round_trip(name: &str, encoding: Encoding, keeps: Keeps) {
    let cloud = sample_cloud(7, 200);
    let (_dir, path) = temp(name);
    write_point_cloud_with(&path, &cloud, encoding).unwrap();
    let back = read_point_cloud(&path).unwrap();
    let what = format!("{name} {encoding:?}");
    assert_eq!(point_bits(&back), point_bits(&cloud), "{what}: points");
    if keeps.normals {
        assert_eq!(normal_bits(&back), normal_bits(&cloud), "{what}: normals");
    } else {
        assert!(back.normals().is_none(), "{what}");
    }
    if keeps.colors {
        assert_eq!(color_bits(&back), color_bits(&cloud), "{what}: colours");
    } else {
        assert!(back.colors().is_none(), "{what}");
    }
}

#[test]
fn every_cloud_format_and_encoding_round_trips_bit_exactly() {
    let all = || Keeps {
        normals: true,
        colors: true,
    };
    for enc in [
        Encoding::Ascii,
        Encoding::BinaryLittleEndian,
        Encoding::BinaryBigEndian,
    ] {
        check_round_trip("c.ply", enc, all());
    }
    for enc in [
        Encoding::Ascii,
        Encoding::BinaryLittleEndian,
        Encoding::BinaryCompressed,
    ] {
        check_round_trip("c.pcd", enc, all());
    }
    let none = Keeps {
        normals: false,
        colors: false,
    };
    check_round_trip("c.npy", Encoding::BinaryLittleEndian, none);
    for name in ["c.xyz", "c.txt"] {
        let keeps = Keeps {
            normals: true,
            colors: false,
        };
        check_round_trip(name, Encoding::Ascii, keeps);
    }
    let keeps = Keeps {
        normals: false,
        colors: true,
    };
    check_round_trip("c.pts", Encoding::Ascii, keeps);
}

#[test]
fn bare_and_empty_clouds_round_trip() {
    let bare = PointCloud::new(sample_cloud(3, 17).into_parts().0);
    for name in ["b.ply", "b.pcd", "b.npy", "b.xyz", "b.pts"] {
        for cloud in [&bare, &PointCloud::default()] {
            let (_dir, path) = temp(name);
            write_point_cloud(&path, cloud).unwrap();
            let back = read_point_cloud(&path).unwrap();
            assert_eq!(&back, cloud, "{name} with {} points", cloud.len());
        }
    }
}

#[test]
fn default_encodings_are_binary_for_ply_pcd_npy() {
    let cloud = sample_cloud(1, 5);
    let header = |name: &str| {
        let (_dir, path) = temp(name);
        write_point_cloud(&path, &cloud).unwrap();
        std::fs::read(&path).unwrap()
    };
    let ply = header("d.ply");
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    let pcd = String::from_utf8_lossy(&header("d.pcd")).into_owned();
    assert!(pcd.contains("\nDATA binary\n"), "{pcd}");
    let npy = header("d.npy");
    assert!(npy.starts_with(b"\x93NUMPY"));
    let text = String::from_utf8_lossy(&npy[10..80]).into_owned();
    assert!(
        text.contains("'<f4'") && text.contains("'shape': (5, 3,"),
        "{text}"
    );
}

#[test]
fn pcd_in_three_encodings_reads_back_identical() {
    let cloud = sample_cloud(11, 333);
    let files: Vec<pcd::PcdFile> = [PcdData::Ascii, PcdData::Binary, PcdData::BinaryCompressed]
        .into_iter()
        .map(|data| {
            let (_dir, path) = temp("x.pcd");
            pcd::write_pcd(&path, &cloud, data).unwrap();
            let file = pcd::read_pcd(&path).unwrap();
            assert_eq!(file.header.data, data);
            file
        })
        .collect();
    for f in &files[1..] {
        assert_eq!(point_bits(&f.cloud), point_bits(&files[0].cloud));
        assert_eq!(normal_bits(&f.cloud), normal_bits(&files[0].cloud));
        assert_eq!(color_bits(&f.cloud), color_bits(&files[0].cloud));
        assert_eq!(f.layout(), files[0].layout());
        assert_eq!(f.header.fields, files[0].header.fields);
    }
}

#[test]
fn organized_pcd_keeps_layout_and_nan_points() {
    let mut points = sample_cloud(5, 6).into_parts().0;
    points[1] = Point3::new(f32::NAN, f32::NAN, f32::NAN);
    points[4] = Point3::new(f32::NAN, f32::NAN, f32::NAN);
    let cloud = PointCloud::new(points);
    let layout = PcdLayout {
        width: 3,
        height: 2,
        viewpoint: [0.5, -1.0, 2.0, 0.0, 1.0, 0.0, 0.0],
    };
    for data in [PcdData::Ascii, PcdData::Binary, PcdData::BinaryCompressed] {
        let (_dir, path) = temp("o.pcd");
        pcd::write_pcd_with_layout(&path, &cloud, data, &layout).unwrap();
        let file = pcd::read_pcd(&path).unwrap();
        assert_eq!(file.layout(), layout, "{data:?}");
        assert_eq!(point_bits(&file.cloud), point_bits(&cloud), "{data:?}");
        assert_eq!(file.non_finite_count(), 2);
        let finite = read_point_cloud(&path).unwrap();
        assert_eq!(finite.len(), 4);
        assert_eq!(finite.points()[1], cloud.points()[2]);
    }
    let (_dir, path) = temp("bad.pcd");
    let wrong = PcdLayout { width: 4, ..layout };
    assert!(matches!(
        pcd::write_pcd_with_layout(&path, &cloud, PcdData::Binary, &wrong),
        Err(CloudError::InvalidParameter { name: "layout", .. })
    ));
    assert!(!path.exists());
}

#[test]
fn incompressible_pcd_round_trips_through_literal_lzf() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let points = (0..500)
        .map(|_| {
            Point3::from(std::array::from_fn(|_| {
                f32::from_bits(rng.random::<u32>() >> 2)
            }))
        })
        .collect();
    let cloud = PointCloud::new(points);
    let (_dir, path) = temp("r.pcd");
    pcd::write_pcd(&path, &cloud, PcdData::BinaryCompressed).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let data = bytes
        .windows(23)
        .position(|w| w == b"DATA binary_compressed\n")
        .unwrap()
        + 23;
    let packed = u32::from_le_bytes(bytes[data..data + 4].try_into().unwrap()) as usize;
    assert!(packed >= 500 * 12, "random floats should not compress");
    assert_eq!(
        point_bits(&pcd::read_pcd(&path).unwrap().cloud),
        point_bits(&cloud)
    );
}

#[test]
fn ply_big_endian_file_differs_from_little_endian_but_decodes_the_same() {
    let cloud = sample_cloud(2, 9);
    let mut le = Vec::new();
    let mut be = Vec::new();
    ply::write_ply_cloud_to(&mut le, &cloud, PlyEncoding::BinaryLittleEndian).unwrap();
    ply::write_ply_cloud_to(&mut be, &cloud, PlyEncoding::BinaryBigEndian).unwrap();
    assert_ne!(le, be);
    assert!(be.starts_with(b"ply\nformat binary_big_endian 1.0\n"));
    let path = Path::new("mem.ply");
    let a = ply::parse_ply_cloud(&le, path).unwrap();
    let b = ply::parse_ply_cloud(&be, path).unwrap();
    assert_eq!(point_bits(&a), point_bits(&b));
    // Big-endian bytes of the first x, independently encoded.
    let x = cloud.points()[0].x.to_be_bytes();
    let body = be.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!(&be[body..body + 4], &x);
}

/// A closed octahedron plus a detached triangle.
fn sample_mesh() -> TriangleMesh {
    let mut v: Vec<Point3<f32>> = vec![
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ]
    .into_iter()
    .map(Point3::from)
    .collect();
    v.extend([
        Point3::new(3.1, 0.2, -0.7),
        Point3::new(3.3, 0.25, -0.7),
        Point3::new(3.2, 0.4, -0.6e-7),
    ]);
    let t = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
        [6, 7, 8],
    ];
    TriangleMesh::new(v, t).unwrap()
}

#[test]
fn meshes_round_trip_through_ply_obj_and_stl() {
    let mesh = sample_mesh();
    for name in ["m.ply", "m.PLY"] {
        let (_dir, path) = temp(name);
        write_triangle_mesh(&path, &mesh).unwrap();
        assert_eq!(read_triangle_mesh(&path).unwrap(), mesh, "{name}");
    }
    for enc in [PlyEncoding::Ascii, PlyEncoding::BinaryBigEndian] {
        let (_dir, path) = temp("e.ply");
        ply::write_ply_mesh(&path, &mesh, enc).unwrap();
        assert_eq!(read_triangle_mesh(&path).unwrap(), mesh, "{enc:?}");
    }
    // STL stores corners, not indices, and tobj numbers OBJ vertices by first
    // use: both keep every triangle's corners, in order, exactly.
    for name in ["m.stl", "m.obj"] {
        let (_dir, path) = temp(name);
        write_triangle_mesh(&path, &mesh).unwrap();
        let back = read_triangle_mesh(&path).unwrap();
        assert_eq!(back.vertices().len(), mesh.vertices().len(), "{name}");
        assert_eq!(back.triangles().len(), mesh.triangles().len(), "{name}");
        for t in 0..mesh.triangles().len() {
            assert_eq!(back.triangle(t), mesh.triangle(t), "{name}");
        }
        assert!((back.signed_volume() - mesh.signed_volume()).abs() < 1e-12);
    }
    let (_dir, path) = temp("m.stl");
    write_triangle_mesh(&path, &mesh).unwrap();
    // Facet normals in the file follow the right-hand rule.
    let bytes = std::fs::read(&path).unwrap();
    let n: Vec<f32> = (0..3)
        .map(|k| f32::from_le_bytes(bytes[84 + 4 * k..88 + 4 * k].try_into().unwrap()))
        .collect();
    let expected = mesh.triangle_normal(0);
    assert!((Vector3::new(n[0], n[1], n[2]) - expected).norm() < 1e-6);
    // A mesh file read as a cloud gives its vertices.
    let cloud = read_point_cloud(&path).unwrap();
    assert_eq!(cloud.len(), mesh.vertices().len());
}

#[test]
fn npy_reads_fortran_order_big_endian_and_normals() {
    let rows: [[f64; 6]; 3] = [
        [1.0, 2.0, 3.0, 0.0, 0.0, 1.0],
        [-4.5, 5.25, 6.0, 1.0, 0.0, 0.0],
        [7.0, -8.0, 9.125, 0.0, 1.0, 0.0],
    ];
    // Hand-built files, independent of npyz's writer.
    let npy_file = |descr: &str, fortran: bool, cols: usize, value: &dyn Fn(f64) -> Vec<u8>| {
        let mut header = format!(
            "{{'descr': '{descr}', 'fortran_order': {}, 'shape': (3, {cols}), }}",
            if fortran { "True" } else { "False" }
        );
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        let order: Vec<(usize, usize)> = if fortran {
            (0..cols)
                .flat_map(|j| (0..3).map(move |i| (i, j)))
                .collect()
        } else {
            (0..3)
                .flat_map(|i| (0..cols).map(move |j| (i, j)))
                .collect()
        };
        for (i, j) in order {
            out.extend(value(rows[i][j]));
        }
        out
    };
    let path = Path::new("mem.npy");
    let expect_points: Vec<Point3<f32>> = rows
        .iter()
        .map(|r| Point3::new(r[0] as f32, r[1] as f32, r[2] as f32))
        .collect();
    let be8 = npy_file(">f8", true, 3, &|v| v.to_be_bytes().to_vec());
    let cloud = npy::parse_npy_cloud(&be8, path).unwrap();
    assert_eq!(cloud.points(), expect_points.as_slice());
    assert!(cloud.normals().is_none());
    let le4 = npy_file("<f4", false, 6, &|v| (v as f32).to_le_bytes().to_vec());
    let cloud = npy::parse_npy_cloud(&le4, path).unwrap();
    assert_eq!(cloud.points(), expect_points.as_slice());
    let normals: Vec<Vector3<f32>> = rows
        .iter()
        .map(|r| Vector3::new(r[3] as f32, r[4] as f32, r[5] as f32))
        .collect();
    assert_eq!(cloud.normals().unwrap(), normals.as_slice());
    let be4_fortran6 = npy_file(">f4", true, 6, &|v| (v as f32).to_be_bytes().to_vec());
    assert_eq!(npy::parse_npy_cloud(&be4_fortran6, path).unwrap(), cloud);
}

#[test]
fn encodings_a_format_lacks_are_invalid_parameters_and_write_nothing() {
    let cloud = sample_cloud(4, 3);
    for (name, enc) in [
        ("a.xyz", Encoding::BinaryLittleEndian),
        ("a.pts", Encoding::BinaryCompressed),
        ("a.ply", Encoding::BinaryCompressed),
        ("a.pcd", Encoding::BinaryBigEndian),
        ("a.npy", Encoding::Ascii),
        ("a.npy", Encoding::BinaryBigEndian),
    ] {
        let (_dir, path) = temp(name);
        let err = write_point_cloud_with(&path, &cloud, enc).unwrap_err();
        assert!(
            matches!(
                &err,
                CloudError::InvalidParameter {
                    name: "encoding",
                    ..
                }
            ),
            "{name} {enc:?}: {err}"
        );
        assert!(!path.exists());
    }
    for name in ["a.obj", "a.stl"] {
        let (_dir, path) = temp(name);
        assert!(matches!(
            write_point_cloud(&path, &cloud),
            Err(CloudError::Unsupported { .. })
        ));
    }
}

#[test]
fn extensions_are_case_insensitive_and_unknown_ones_are_named() {
    let cloud = sample_cloud(6, 4);
    let (_dir, path) = temp("UPPER.PcD");
    write_point_cloud(&path, &cloud).unwrap();
    assert_eq!(
        point_bits(&read_point_cloud(&path).unwrap()),
        point_bits(&cloud)
    );
    for name in ["x.las", "noext"] {
        let path = Path::new(name);
        match read_point_cloud(path) {
            Err(CloudError::UnknownFormat { path: p, expected }) => {
                assert_eq!(p, path);
                assert!(expected.contains(".pcd"));
            }
            other => panic!("{other:?}"),
        }
    }
    assert!(matches!(
        read_triangle_mesh(Path::new("cloud.pcd")),
        Err(CloudError::UnknownFormat { .. })
    ));
}

#[test]
fn ascii_ply_refuses_non_finite_values_binary_keeps_them() {
    let mut points = sample_cloud(8, 3).into_parts().0;
    points[1].y = f32::INFINITY;
    let cloud = PointCloud::new(points);
    let (_dir, path) = temp("nf.ply");
    assert!(matches!(
        write_point_cloud_with(&path, &cloud, Encoding::Ascii),
        Err(CloudError::NonFinite { index: 1, .. })
    ));
    assert!(!path.exists());
    write_point_cloud(&path, &cloud).unwrap();
    assert_eq!(ply::read_ply_cloud(&path).unwrap().len(), 3);
    assert_eq!(read_point_cloud(&path).unwrap().len(), 2);
}

#[test]
fn writing_replaces_an_existing_file() {
    let (dir, path) = temp("r.xyz");
    std::fs::write(&path, "9 9 9\n").unwrap();
    let cloud = sample_cloud(9, 2);
    write_point_cloud(&path, &cloud).unwrap();
    assert_eq!(
        point_bits(&read_point_cloud(&path).unwrap()),
        point_bits(&cloud)
    );
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

fn finite_f32() -> impl Strategy<Value = f32> {
    any::<u32>()
        .prop_map(f32::from_bits)
        .prop_filter("finite", |v| v.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Shortest round-trip printing makes every text format exact for any
    /// finite f32, including subnormals and extremes.
    #[test]
    fn text_formats_are_exact_for_any_finite_float(
        xyz in prop::collection::vec([finite_f32(), finite_f32(), finite_f32()], 0..12)
    ) {
        let cloud = PointCloud::new(xyz.into_iter().map(Point3::from).collect());
        for (name, enc) in [("p.ply", Encoding::Ascii), ("p.pcd", Encoding::Ascii),
                            ("p.xyz", Encoding::Ascii), ("p.pts", Encoding::Ascii)] {
            let (_dir, path) = temp(name);
            write_point_cloud_with(&path, &cloud, enc).unwrap();
            let back = read_point_cloud(&path).unwrap();
            prop_assert_eq!(point_bits(&back), point_bits(&cloud), "{}", name);
        }
    }
}
