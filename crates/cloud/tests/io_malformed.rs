//! Bad input: each malformed case gives the documented typed error naming the
//! file (and the line or byte where one applies), and no parser panics on
//! arbitrary or mutated bytes.

use std::path::Path;

use cloud::io::pcd::{self, PcdData};
use cloud::io::ply::{self, PlyEncoding};
use cloud::io::{npy, obj, read_point_cloud, stl, xyz};
use cloud::nalgebra::{Point3, Vector3};
use cloud::{CloudError, Location, PointCloud, Result, TriangleMesh};
use proptest::prelude::*;

const P: &str = "bad/input.file";

fn path() -> &'static Path {
    Path::new(P)
}

/// Asserts a parse error naming `P` at `location`, whose message contains `needle`.
#[track_caller]
fn assert_parse<T: std::fmt::Debug>(r: Result<T>, location: Location, needle: &str) {
    match r {
        Err(CloudError::Parse {
            path: p,
            location: l,
            message,
        }) => {
            assert_eq!(p, Path::new(P));
            assert_eq!(l, location, "{message}");
            assert!(
                message.to_lowercase().contains(&needle.to_lowercase()),
                "{message:?} lacks {needle:?}"
            );
        }
        other => panic!("expected a parse error at {location:?}, got {other:?}"),
    }
}

#[track_caller]
fn assert_unsupported<T: std::fmt::Debug>(r: Result<T>, needle: &str) {
    match r {
        Err(CloudError::Unsupported { path: p, message }) => {
            assert_eq!(p, Path::new(P));
            assert!(message.contains(needle), "{message:?} lacks {needle:?}");
        }
        other => panic!("expected Unsupported, got {other:?}"),
    }
}

fn small_cloud() -> PointCloud {
    let points = (0..4)
        .map(|i| Point3::new(i as f32, 0.5 * i as f32, -1.0))
        .collect();
    PointCloud::new(points)
        .with_normals(vec![Vector3::z(); 4])
        .unwrap()
        .with_colors(vec![[0.2, 0.4, 1.0]; 4])
        .unwrap()
}

fn tetra() -> TriangleMesh {
    let v = vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(0.0, 1.0, 0.0),
        Point3::new(0.0, 0.0, 1.0),
    ];
    TriangleMesh::new(v, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
}

fn bytes_of(write: impl FnOnce(&mut Vec<u8>) -> std::io::Result<()>) -> Vec<u8> {
    let mut v = Vec::new();
    write(&mut v).unwrap();
    v
}

// ---------------------------------------------------------------- PLY

#[test]
fn ply_malformed_inputs() {
    let cloud = small_cloud();
    let binary = bytes_of(|w| ply::write_ply_cloud_to(w, &cloud, PlyEncoding::BinaryLittleEndian));
    // Truncated body: caught before parsing, at the byte where the body starts.
    let body = binary
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    assert_parse(
        ply::parse_ply_cloud(&binary[..binary.len() - 5], path()),
        Location::Byte(body as u64),
        "only",
    );
    // Wrong magic.
    assert_parse(
        ply::parse_ply(b"plx\nformat ascii 1.0\nend_header\n", path()),
        Location::Line(1),
        "magic",
    );
    let header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    // Count mismatch: 3 declared, 2 present.
    assert_parse(
        ply::parse_ply_cloud(format!("{header}0 0 0\n1 1 1\n").as_bytes(), path()),
        Location::Line(10),
        "file ends after 2 of the 3 vertex entries the header declares",
    );
    // Bad number on the second data line.
    assert_parse(
        ply::parse_ply_cloud(
            format!("{header}0 0 0\n1 abc 1\n2 2 2\n").as_bytes(),
            path(),
        ),
        Location::Line(9),
        "vertex 1, property y: expected a number (float), found \"abc\"",
    );
    // Missing coordinate property.
    assert_unsupported(
        ply::parse_ply_cloud(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n", path()),
        "x, y",
    );
    // Face referring past the vertices.
    let mesh_header = format!(
        "{}element face 1\nproperty list uchar int vertex_indices\nend_header\n",
        header.trim_end_matches("end_header\n")
    );
    assert_parse(
        ply::parse_ply_mesh(
            format!("{mesh_header}0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").as_bytes(),
            path(),
        ),
        Location::Element(0),
        "vertex 7",
    );
    // Negative index and a two-vertex face.
    assert_parse(
        ply::parse_ply_mesh(
            format!("{mesh_header}0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n").as_bytes(),
            path(),
        ),
        Location::Element(0),
        "negative",
    );
    assert_parse(
        ply::parse_ply_mesh(
            format!("{mesh_header}0 0 0\n1 0 0\n0 1 0\n2 0 1\n").as_bytes(),
            path(),
        ),
        Location::Element(0),
        "at least 3",
    );
    // NaN vertex in a binary mesh: the mesh rejects it, naming file and vertex.
    let mut nan_mesh =
        bytes_of(|w| ply::write_ply_mesh_to(w, &tetra(), PlyEncoding::BinaryLittleEndian));
    let body = nan_mesh
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    nan_mesh[body + 12 + 4..body + 12 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_parse(
        ply::parse_ply_mesh(&nan_mesh, path()),
        Location::Element(1),
        "vertex 1 is not finite",
    );
    // A colour type we cannot scale.
    assert_unsupported(
        ply::parse_ply_cloud(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty int red\nproperty int green\nproperty int blue\nend_header\n0 0 0 1 2 3\n", path()),
        "red",
    );
}

// ---------------------------------------------------------------- PCD

const PCD_HEAD: &str = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n";

#[test]
fn pcd_malformed_headers() {
    let with = |tail: &str| format!("{PCD_HEAD}{tail}");
    assert_parse(
        pcd::parse_pcd(PCD_HEAD.as_bytes(), path()),
        Location::Line(9),
        "without a DATA",
    );
    assert_parse(
        pcd::parse_pcd(
            with("DATA ascii\n")
                .replace("POINTS 3", "POINTS 4")
                .as_bytes(),
            path(),
        ),
        Location::Line(10),
        "does not equal POINTS",
    );
    assert_parse(
        pcd::parse_pcd(
            with("DATA ascii\n")
                .replace("SIZE 4 4 4", "SIZE 4 4")
                .as_bytes(),
            path(),
        ),
        Location::Line(10),
        "SIZE has 2 entries",
    );
    assert_parse(
        pcd::parse_pcd(
            with("DATA ascii\n")
                .replace("TYPE F F F", "TYPE F F Q")
                .as_bytes(),
            path(),
        ),
        Location::Line(4),
        "TYPE \"Q\"",
    );
    assert_parse(
        pcd::parse_pcd(with("COLOUR red\nDATA ascii\n").as_bytes(), path()),
        Location::Line(10),
        "unknown header keyword",
    );
    assert_parse(
        pcd::parse_pcd(with("DATA zipped\n").as_bytes(), path()),
        Location::Line(10),
        "DATA \"zipped\"",
    );
    assert_parse(
        pcd::parse_pcd(
            with("DATA ascii\n")
                .replace("VIEWPOINT 0 0 0 1 0 0 0", "VIEWPOINT 0 0 1")
                .as_bytes(),
            path(),
        ),
        Location::Line(8),
        "VIEWPOINT needs 7",
    );
    assert_parse(
        pcd::parse_pcd(
            with("DATA binary\n")
                .replace("COUNT 1 1 1", "COUNT 1 1 1 3000000000000000000")
                .replace("FIELDS x y z", "FIELDS x y z d")
                .replace("SIZE 4 4 4", "SIZE 4 4 4 8")
                .replace("TYPE F F F", "TYPE F F F F")
                .as_bytes(),
            path(),
        ),
        Location::Line(10),
        "overflows",
    );
    assert_unsupported(
        pcd::parse_pcd(
            with("DATA ascii\n")
                .replace("SIZE 4 4 4", "SIZE 4 4 2")
                .as_bytes(),
            path(),
        ),
        "SIZE 2",
    );
    assert_unsupported(
        pcd::parse_pcd(
            with("DATA ascii\n")
                .replace("FIELDS x y z", "FIELDS x y intensity")
                .as_bytes(),
            path(),
        ),
        "no z field",
    );
}

#[test]
fn pcd_malformed_bodies() {
    let ascii = |body: &str| format!("{PCD_HEAD}DATA ascii\n{body}");
    assert_parse(
        pcd::parse_pcd(ascii("1 2 3\n4 5 6\n").as_bytes(), path()),
        Location::Line(12),
        "declares 3 points but the data has 2",
    );
    assert_parse(
        pcd::parse_pcd(ascii("1 2 3\n4 five 6\n7 8 9\n").as_bytes(), path()),
        Location::Line(12),
        "\"five\"",
    );
    assert_parse(
        pcd::parse_pcd(ascii("1 2 3\n4 5\n7 8 9\n").as_bytes(), path()),
        Location::Line(12),
        "expected 3 values",
    );
    let int_head = PCD_HEAD
        .replace("FIELDS x y z", "FIELDS x y z i")
        .replace("SIZE 4 4 4", "SIZE 4 4 4 1")
        .replace("TYPE F F F", "TYPE F F F U")
        .replace("COUNT 1 1 1", "COUNT 1 1 1 1");
    assert_parse(
        pcd::parse_pcd(
            format!("{int_head}DATA ascii\n1 2 3 7\n1 2 3 256\n1 2 3 0\n").as_bytes(),
            path(),
        ),
        Location::Line(12),
        "field i",
    );

    let cloud = small_cloud();
    let layout = pcd::PcdLayout::unorganized(4);
    let binary = bytes_of(|w| pcd::write_pcd_to(w, &cloud, PcdData::Binary, &layout));
    let data_at = binary
        .windows(12)
        .position(|w| w == b"DATA binary\n")
        .unwrap()
        + 12;
    assert_parse(
        pcd::parse_pcd(&binary[..binary.len() - 1], path()),
        Location::Byte(data_at as u64),
        "binary body has",
    );

    let packed = bytes_of(|w| pcd::write_pcd_to(w, &cloud, PcdData::BinaryCompressed, &layout));
    let data_at = packed
        .windows(23)
        .position(|w| w == b"DATA binary_compressed\n")
        .unwrap()
        + 23;
    // Compressed block cut short.
    assert_parse(
        pcd::parse_pcd(&packed[..packed.len() - 3], path()),
        Location::Byte(data_at as u64),
        "only",
    );
    // Uncompressed size that disagrees with the header.
    let mut wrong = packed.clone();
    wrong[data_at + 4] ^= 0x10;
    assert_parse(
        pcd::parse_pcd(&wrong, path()),
        Location::Byte(data_at as u64 + 4),
        "uncompressed size",
    );
    // Sizes LZF cannot produce, a run past the declared size, and a
    // back-reference before the start of the output.
    let need = 4 * 28u32;
    let with_block = |packed_len: u32, block: &[u8]| {
        let mut f = packed[..data_at].to_vec();
        f.extend_from_slice(&packed_len.to_le_bytes());
        f.extend_from_slice(&need.to_le_bytes());
        f.extend_from_slice(block);
        f
    };
    let at = |k: u64| Location::Byte(data_at as u64 + k);
    assert_parse(
        pcd::parse_pcd(&with_block(1, &[0]), path()),
        at(4),
        "cannot expand",
    );
    assert_parse(
        pcd::parse_pcd(&with_block(3, &[0xe0, 0xff, 0xff]), path()),
        at(8),
        "corrupt",
    );
    assert_parse(
        pcd::parse_pcd(&with_block(2, &[0x20, 0x05]), path()),
        at(8),
        "corrupt",
    );
    assert_parse(
        pcd::parse_pcd(&with_block(2, &[0x01, 0x05]), path()),
        at(8),
        "corrupt",
    );
}

// ---------------------------------------------------------------- NPY

fn npy_bytes(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

#[test]
fn npy_malformed_inputs() {
    assert_unsupported(
        npy::parse_npy_cloud(&npy_bytes("<f4", "(4, 2)", &[0; 32]), path()),
        "(4, 2)",
    );
    assert_unsupported(
        npy::parse_npy_cloud(&npy_bytes("<f4", "(12,)", &[0; 48]), path()),
        "(12)",
    );
    assert_unsupported(
        npy::parse_npy_cloud(&npy_bytes("<i4", "(2, 3)", &[0; 24]), path()),
        "'<i4'",
    );
    let short = npy_bytes("<f4", "(2, 3)", &[0; 20]);
    let data_at = (short.len() - 20) as u64;
    assert_parse(
        npy::parse_npy_cloud(&short, path()),
        Location::Byte(data_at),
        "needs",
    );
    assert_parse(
        npy::parse_npy_cloud(b"\x93NUMPX\x01\x00", path()),
        Location::Byte(0),
        "magic",
    );
    assert_parse(
        npy::parse_npy_cloud(b"\x93NUMPY\x09\x00\x10\x00", path()),
        Location::Byte(6),
        "version 9.0",
    );
    let huge = npy_bytes("<f4", "(4294967296, 4294967296, 3)", &[]);
    assert_parse(
        npy::parse_npy_cloud(&huge, path()),
        Location::Byte(10),
        "64 bits",
    );
    let deep = npy_bytes(
        "<f4",
        &format!("{}2, 3{}", "(".repeat(40), ")".repeat(40)),
        &[],
    );
    assert_parse(
        npy::parse_npy_cloud(&deep, path()),
        Location::Byte(10),
        "nested",
    );
    let mut header_too_long = npy_bytes("<f4", "(2, 3)", &[]);
    header_too_long[8] = 0xff;
    assert_parse(
        npy::parse_npy_cloud(&header_too_long, path()),
        Location::Byte(8),
        "header length",
    );
}

// ---------------------------------------------------------------- text

#[test]
fn xyz_and_pts_malformed_inputs() {
    assert_parse(
        xyz::parse_xyz(b"1 2 3\n# c\n1 x 3\n", path()),
        Location::Line(3),
        "\"x\" is not a number",
    );
    assert_parse(
        xyz::parse_xyz(b"1 2 3\n\n1 2 3 0 0 1\n", path()),
        Location::Line(3),
        "expected 3 values",
    );
    assert_parse(
        xyz::parse_xyz(b"1,2,3,4\n", path()),
        Location::Line(1),
        "3 or 6",
    );
    assert_parse(
        xyz::parse_xyz(b"1 2 3\n\xff\xfe\n", path()),
        Location::Line(2),
        "utf-8",
    );
    assert_parse(
        xyz::parse_pts(b"3\n1 2 3\n4 5 6\n", path()),
        Location::Line(3),
        "declares 3 points but 2",
    );
    assert_parse(
        xyz::parse_pts(b"2.5\n1 2 3\n", path()),
        Location::Line(1),
        "whole number",
    );
    assert_parse(
        xyz::parse_pts(b"1 2 3 0 300 0\n", path()),
        Location::Line(1),
        "0..=255",
    );
    let ok = xyz::parse_xyz(b"# header\n1, 2, 3 # trailing\n\r\n4\t5 6\r\n", path()).unwrap();
    assert_eq!(
        ok.points(),
        &[Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)]
    );
    let pts = xyz::parse_pts(b"2\n1 2 3 9 255 0 51\n4 5 6 9 0 0 0\n", path()).unwrap();
    assert_eq!(pts.colors().unwrap()[0], [1.0, 0.0, 0.2]);
}

// ---------------------------------------------------------------- meshes

#[test]
fn obj_malformed_inputs() {
    let verts = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    assert_parse(
        obj::parse_obj_mesh(format!("{verts}f 1 2 4\n").as_bytes(), path()),
        Location::Line(4),
        "vertex index \"4\"",
    );
    assert_parse(
        obj::parse_obj_mesh(format!("{verts}f 1 2 -4\n").as_bytes(), path()),
        Location::Line(4),
        "-3..=-1",
    );
    assert_parse(
        obj::parse_obj_mesh(format!("{verts}f 1/1 2/1 3/1\n").as_bytes(), path()),
        Location::Line(4),
        "texture coordinate",
    );
    assert_parse(
        obj::parse_obj_mesh(
            format!("{verts}vt 0 0\nf 1/-9223372036854775807 2 3\n").as_bytes(),
            path(),
        ),
        Location::Line(5),
        "texture coordinate",
    );
    assert_parse(
        obj::parse_obj_mesh(b"v 0 0 zero\n", path()),
        Location::Line(1),
        "\"zero\"",
    );
    assert_parse(
        obj::parse_obj_mesh(b"v 0 0\n", path()),
        Location::Line(1),
        "2 values",
    );
    assert_parse(
        obj::parse_obj_mesh(format!("v nan 0 0\n{verts}f 1 2 3\n").as_bytes(), path()),
        Location::Element(0),
        "vertex 0 is not finite",
    );
    // tobj's own errors get the line it stopped on.
    assert_parse(
        obj::parse_obj_mesh(format!("{verts}vn 0 1\nf 1 2 3\n").as_bytes(), path()),
        Location::Line(4),
        "normal",
    );
    // Negative (relative) indices resolve against the vertices so far.
    let rel = obj::parse_obj_mesh(format!("{verts}f -3 -2 -1\n").as_bytes(), path()).unwrap();
    assert_eq!(rel.triangles().len(), 1);
    // Quads are fanned; materials are never opened.
    let quad = obj::parse_obj_mesh(
        b"mtllib missing.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl nothing\nf 1 2 3 4\n",
        path(),
    )
    .unwrap();
    assert_eq!(quad.triangles().len(), 2);
    assert!((quad.surface_area() - 1.0).abs() < 1e-9);
}

#[test]
fn stl_malformed_inputs() {
    let binary = bytes_of(|w| stl::write_stl_to(w, &tetra()));
    assert_parse(
        stl::parse_stl_mesh(&binary[..binary.len() - 10], path()),
        Location::Byte(binary.len() as u64 - 10),
        "declares 4 triangles",
    );
    assert_parse(
        stl::parse_stl_mesh(b"short", path()),
        Location::Byte(5),
        "too short",
    );
    let ascii = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 oops\nendloop\nendfacet\nendsolid t\n";
    assert_parse(
        stl::parse_stl_mesh(ascii, path()),
        Location::Line(6),
        "ascii STL: vertex coordinate \"oops\" is not a number",
    );
    let mut nan = binary.clone();
    nan[84 + 12..84 + 16].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_parse(
        stl::parse_stl_mesh(&nan, path()),
        Location::Element(0),
        "not finite",
    );
    // Facet normals are ignored, so Assimp's `-nan` normals do not stop an ascii read.
    let nan_normals = b"solid AssimpScene\n facet normal -nan -nan -nan\n  outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 0 1 0\n  endloop\n endfacet\nendsolid AssimpScene\n";
    let m = stl::parse_stl_mesh(nan_normals, path()).unwrap();
    assert_eq!((m.vertices().len(), m.triangles().len()), (3, 1));
    // A binary STL whose header happens to start with "solid " is still binary.
    let mut solid = binary.clone();
    solid[..6].copy_from_slice(b"solid ");
    assert_eq!(
        stl::parse_stl_mesh(&solid, path()).unwrap(),
        stl::parse_stl_mesh(&binary, path()).unwrap()
    );
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nothing.pcd");
    assert!(
        matches!(read_point_cloud(&missing), Err(CloudError::Io { path, .. }) if path == missing)
    );
}

// ---------------------------------------------------------------- fuzzing

type Parser = fn(&[u8], &Path) -> Result<()>;

fn parsers() -> Vec<(&'static str, Parser)> {
    vec![
        ("ply", |b, p| ply::parse_ply(b, p).map(drop)),
        ("ply cloud", |b, p| ply::parse_ply_cloud(b, p).map(drop)),
        ("ply mesh", |b, p| ply::parse_ply_mesh(b, p).map(drop)),
        ("pcd", |b, p| pcd::parse_pcd(b, p).map(drop)),
        ("npy", |b, p| npy::parse_npy_cloud(b, p).map(drop)),
        ("xyz", |b, p| xyz::parse_xyz(b, p).map(drop)),
        ("pts", |b, p| xyz::parse_pts(b, p).map(drop)),
        ("obj mesh", |b, p| obj::parse_obj_mesh(b, p).map(drop)),
        ("obj vertices", |b, p| {
            obj::parse_obj_vertices(b, p).map(drop)
        }),
        ("stl", |b, p| stl::parse_stl_mesh(b, p).map(drop)),
    ]
}

/// Valid files of every format and encoding, the seeds for mutation.
fn seeds() -> Vec<Vec<u8>> {
    let cloud = small_cloud();
    let mesh = tetra();
    let layout = pcd::PcdLayout::unorganized(cloud.len());
    let mut v = Vec::new();
    for enc in [
        PlyEncoding::Ascii,
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ] {
        v.push(bytes_of(|w| ply::write_ply_cloud_to(w, &cloud, enc)));
        v.push(bytes_of(|w| ply::write_ply_mesh_to(w, &mesh, enc)));
    }
    for data in [PcdData::Ascii, PcdData::Binary, PcdData::BinaryCompressed] {
        v.push(bytes_of(|w| pcd::write_pcd_to(w, &cloud, data, &layout)));
    }
    v.push(bytes_of(|w| npy::write_npy_to(w, &cloud)));
    v.push(bytes_of(|w| xyz::write_xyz_to(w, &cloud)));
    v.push(bytes_of(|w| xyz::write_pts_to(w, &cloud)));
    v.push(bytes_of(|w| obj::write_obj_to(w, &mesh)));
    v.push(bytes_of(|w| stl::write_stl_to(w, &mesh)));
    v.push(b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n".to_vec());
    v
}

/// Every error a parser returns names the file it was given.
fn check_names_path(name: &str, r: Result<()>) -> std::result::Result<(), TestCaseError> {
    match r {
        Ok(()) => Ok(()),
        Err(
            CloudError::Io { path, .. }
            | CloudError::Parse { path, .. }
            | CloudError::Unsupported { path, .. }
            | CloudError::UnknownFormat { path, .. },
        ) => {
            prop_assert_eq!(path, Path::new(P), "{}", name);
            Ok(())
        }
        Err(e) => Err(TestCaseError::fail(format!(
            "{name}: error without the file: {e:?}"
        ))),
    }
}

#[derive(Debug, Clone)]
enum Edit {
    Flip(usize, u8),
    Insert(usize, Vec<u8>),
    Remove(usize, usize),
    /// Overwrite with ASCII digits, to hit counts and sizes in headers.
    Digits(usize, u64),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 1u8..=255).prop_map(|(i, b)| Edit::Flip(i, b)),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(i, b)| Edit::Insert(i, b)),
        (any::<usize>(), 1usize..64).prop_map(|(i, n)| Edit::Remove(i, n)),
        (any::<usize>(), any::<u64>()).prop_map(|(i, d)| Edit::Digits(i, d)),
    ]
}

fn apply(mut bytes: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for e in edits {
        let at = |i: usize, len: usize| if len == 0 { 0 } else { i % len };
        match e {
            Edit::Flip(i, b) if !bytes.is_empty() => {
                let k = at(*i, bytes.len());
                bytes[k] ^= b;
            }
            Edit::Insert(i, b) => {
                let k = at(*i, bytes.len() + 1);
                bytes.splice(k..k, b.iter().copied());
            }
            Edit::Remove(i, n) if !bytes.is_empty() => {
                let k = at(*i, bytes.len());
                let end = (k + n).min(bytes.len());
                bytes.drain(k..end);
            }
            Edit::Digits(i, d) if !bytes.is_empty() => {
                let k = at(*i, bytes.len());
                for (j, c) in d.to_string().bytes().enumerate() {
                    if let Some(b) = bytes.get_mut(k + j) {
                        *b = c;
                    }
                }
            }
            _ => {}
        }
    }
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        for (name, parse) in parsers() {
            check_names_path(name, parse(&bytes, path()))?;
        }
    }

    #[test]
    fn mutated_valid_files_never_panic(
        seed in 0usize..15,
        edits in prop::collection::vec(edit(), 1..6),
    ) {
        let seeds = seeds();
        let bytes = apply(seeds[seed % seeds.len()].clone(), &edits);
        for (name, parse) in parsers() {
            check_names_path(name, parse(&bytes, path()))?;
        }
    }
}

/// A count that is usually small, sometimes huge or not a count at all.
fn count() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (0u64..6).prop_map(|v| v.to_string()),
        1 => any::<u64>().prop_map(|v| v.to_string()),
        1 => Just(u64::MAX.to_string()),
        1 => Just("-1".to_owned()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Well-formed headers with hostile numbers: no count, size or shape may
    /// overflow or allocate without bound.
    #[test]
    fn hostile_header_numbers_never_panic(
        n in prop::collection::vec(count(), 8),
        pick in prop::collection::vec(0usize..4, 4),
        body in prop::collection::vec(any::<u8>(), 0..200),
    ) {
        let size = ["1", "2", "4", "8"][pick[0]];
        let kind = ["I", "U", "F", "F"][pick[1]];
        let data = ["ascii", "binary", "binary_compressed", "binary"][pick[2]];
        let pcd = format!(
            "VERSION 0.7\nFIELDS x y z w\nSIZE 4 4 4 {size}\nTYPE F F F {kind}\nCOUNT 1 1 1 {}\n\
             WIDTH {}\nHEIGHT {}\nPOINTS {}\nDATA {data}\n",
            n[0], n[1], n[2], n[3]
        );
        let format = ["ascii", "binary_little_endian", "binary_big_endian", "ascii"][pick[3]];
        let ply = format!(
            "ply\nformat {format} 1.0\nelement vertex {}\nproperty float x\nproperty float y\n\
             property float z\nelement face {}\nproperty list uint int vertex_indices\n\
             element empty {}\nend_header\n",
            n[4], n[5], n[6]
        );
        let npy = {
            let mut h = format!(
                "{{'descr': '{}', 'fortran_order': False, 'shape': ({}, {}), }}",
                ["<f4", ">f8", "<i4", "|b1"][pick[0]], n[7], n[3]
            );
            h.push('\n');
            let mut out = b"\x93NUMPY\x01\x00".to_vec();
            out.extend_from_slice(&(h.len() as u16).to_le_bytes());
            out.extend_from_slice(h.as_bytes());
            out
        };
        let obj = format!("v 0 0 0\nv 1 0 0\nvt 0 0\nf 1/{} 2/-{} -{}\n", n[0], n[1], n[2]);
        for head in [pcd.into_bytes(), ply.into_bytes(), npy, obj.into_bytes()] {
            let mut bytes = head;
            bytes.extend_from_slice(&body);
            for (name, parse) in parsers() {
                check_names_path(name, parse(&bytes, path()))?;
            }
        }
    }
}

#[test]
fn seeds_are_valid_before_mutation() {
    // Otherwise the mutation test would only ever exercise error paths.
    let seeds = seeds();
    assert_eq!(seeds.len(), 15);
    let ok = |bytes: &[u8]| {
        parsers()
            .iter()
            .any(|(_, parse)| parse(bytes, path()).is_ok())
    };
    for (i, s) in seeds.iter().enumerate() {
        assert!(ok(s), "seed {i} parses with no parser");
    }
}
