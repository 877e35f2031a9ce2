//! "No silently wrong result": readers read everything or say why not, drop and
//! count non-finite points the same way in every format, tell XYZ normals from
//! colours, and `check_metric_extent` catches clouds that are not in metres.

use std::path::{Path, PathBuf};

use cloud::io::ply::{self, PlyEncoding};
use cloud::io::{npy, pcd, read_point_cloud, read_point_cloud_reporting, stl, xyz};
use cloud::nalgebra::{Point3, Vector3};
use cloud::{CloudError, Location, PointCloud, TriangleMesh, check_metric_extent};

fn temp(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    (dir, path)
}

fn bytes_of(write: impl FnOnce(&mut Vec<u8>) -> std::io::Result<()>) -> Vec<u8> {
    let mut v = Vec::new();
    write(&mut v).unwrap();
    v
}

/// The message of a parse error, after checking the file and location.
#[track_caller]
fn parse_message<T: std::fmt::Debug>(
    r: cloud::Result<T>,
    file: &Path,
    location: Location,
) -> String {
    match r {
        Err(CloudError::Parse {
            path,
            location: l,
            message,
        }) => {
            assert_eq!(path, file);
            assert_eq!(l, location, "{message}");
            message
        }
        other => panic!("expected a parse error at {location:?}, got {other:?}"),
    }
}

fn tetra_at(offset: f32) -> TriangleMesh {
    let v = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ]
    .map(|[x, y, z]| Point3::new(x + offset, y, z))
    .to_vec();
    TriangleMesh::new(v, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
}

fn ascii_solid(keyword: &str, name: &str, mesh: &TriangleMesh) -> String {
    let mut s = format!("{keyword} {name}\n");
    for t in 0..mesh.triangles().len() {
        s += "  facet normal 0 0 0\n    outer loop\n";
        for p in mesh.triangle(t) {
            s += &format!("      vertex {} {} {}\n", p.x, p.y, p.z);
        }
        s += "    endloop\n  endfacet\n";
    }
    s + &format!("end{keyword} {name}\n")
}

// ---------------------------------------------------------------- STL

#[test]
fn ascii_stl_with_several_solids_reads_them_all() {
    // Three disjoint tetrahedra in three solids, names in mixed case, one
    // block with upper-case keywords: 12 distinct vertices, 12 triangles.
    let text = ascii_solid("solid", "Body_One", &tetra_at(0.0))
        + &ascii_solid("solid", "bodyTWO", &tetra_at(5.0))
        + &ascii_solid("SOLID", "Third", &tetra_at(10.0));
    let mesh = stl::parse_stl_mesh(text.as_bytes(), Path::new("multi.stl")).unwrap();
    assert_eq!(mesh.vertices().len(), 12);
    assert_eq!(mesh.triangles().len(), 12);
    let xs: Vec<f32> = mesh.vertices().iter().map(|p| p.x).collect();
    assert!(xs.contains(&10.0) && xs.contains(&6.0));
    // A second solid that is cut off is an error, not the first solid alone.
    let cut = &text[..text.len() - 30];
    let err = stl::parse_stl_mesh(cut.as_bytes(), Path::new("multi.stl")).unwrap_err();
    assert!(err.to_string().contains("multi.stl"), "{err}");
}

#[test]
fn trimesh_multibody_stl_has_all_twenty_vertices_when_present() {
    // Not in the shared set today; checked when someone adds it.
    let Some(root) = std::env::var_os("TRANSSC_SHARED_DATA").map(PathBuf::from) else {
        return;
    };
    let path = root.join("formats/stl/trimesh_multibody.stl");
    if path.exists() {
        assert_eq!(stl::read_stl_mesh(&path).unwrap().vertices().len(), 20);
    }
}

#[test]
fn binary_stl_count_must_match_its_records() {
    let two = {
        let mut m = tetra_at(0.0);
        let b = tetra_at(3.0);
        let n = m.vertices().len() as u32;
        let mut v = m.vertices().to_vec();
        v.extend_from_slice(b.vertices());
        let mut t = m.triangles().to_vec();
        t.extend(b.triangles().iter().map(|t| t.map(|i| i + n)));
        m = TriangleMesh::new(v, t).unwrap();
        m
    };
    let bytes = bytes_of(|w| stl::write_stl_to(w, &two));
    assert_eq!(bytes.len(), 84 + 50 * 8);
    let file = Path::new("two.stl");
    let mut lowered = bytes.clone();
    lowered[80..84].copy_from_slice(&5u32.to_le_bytes());
    let m = parse_message(
        stl::parse_stl_mesh(&lowered, file),
        file,
        Location::Byte(84 + 50 * 5),
    );
    assert!(
        m.contains("declares 5 triangles") && m.contains("hold 8"),
        "{m}"
    );
    let mut raised = bytes.clone();
    raised[80..84].copy_from_slice(&9u32.to_le_bytes());
    let m = parse_message(
        stl::parse_stl_mesh(&raised, file),
        file,
        Location::Byte(bytes.len() as u64),
    );
    assert!(
        m.contains("declares 9 triangles") && m.contains("room for 8"),
        "{m}"
    );
    // Fewer trailing bytes than one record are tolerated.
    let mut padded = bytes.clone();
    padded.extend_from_slice(&[0; 49]);
    assert_eq!(
        stl::parse_stl_mesh(&padded, file).unwrap(),
        stl::parse_stl_mesh(&bytes, file).unwrap()
    );
}

// ---------------------------------------------------------------- PLY

fn four_points() -> PointCloud {
    PointCloud::new((0..4).map(|i| Point3::new(i as f32, 1.0, 2.0)).collect())
}

fn with_count(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    let at = bytes
        .windows(from.len())
        .position(|w| w == from.as_bytes())
        .unwrap();
    let mut out = bytes[..at].to_vec();
    out.extend_from_slice(to.as_bytes());
    out.extend_from_slice(&bytes[at + from.len()..]);
    out
}

#[test]
fn binary_ply_with_a_lowered_count_is_an_error_in_both_byte_orders() {
    let file = Path::new("low.ply");
    for enc in [
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ] {
        let bytes = bytes_of(|w| ply::write_ply_cloud_to(w, &four_points(), enc));
        let body = bytes.len() - 4 * 12;
        let low = with_count(&bytes, "element vertex 4", "element vertex 3");
        let m = parse_message(
            ply::parse_ply_cloud(&low, file),
            file,
            Location::Byte((body + 36) as u64),
        );
        assert!(
            m.contains("12 more bytes") && m.contains("room for 1 more vertex records"),
            "{m}"
        );
        // A trailing newline is not data.
        let mut nl = bytes.clone();
        nl.push(b'\n');
        assert_eq!(ply::parse_ply_cloud(&nl, file).unwrap(), four_points());
        // A lowered face count leaves a whole face unread.
        let mesh = bytes_of(|w| ply::write_ply_mesh_to(w, &tetra_at(0.0), enc));
        let low = with_count(&mesh, "element face 4", "element face 3");
        let e = ply::parse_ply_mesh(&low, file).unwrap_err();
        assert!(
            e.to_string()
                .contains("more bytes follow the last declared entry"),
            "{e}"
        );
    }
}

#[test]
fn ascii_ply_messages_name_line_element_and_properties() {
    let file = Path::new("cut.ply");
    let head = "ply\nformat ascii 1.0\nelement vertex 5200\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let mut text = head.to_owned();
    for i in 0..5108 {
        text += &format!("{i} 0 0\n");
    }
    let m = parse_message(
        ply::parse_ply_cloud(text.as_bytes(), file),
        file,
        Location::Line(7 + 5108 + 1),
    );
    assert_eq!(
        m,
        "file ends after 5108 of the 5200 vertex entries the header declares"
    );
    text += "1 2\n";
    let m = parse_message(
        ply::parse_ply_cloud(text.as_bytes(), file),
        file,
        Location::Line(7 + 5109),
    );
    assert_eq!(
        m,
        "vertex 5108 has 2 values, the header declares 3 properties (x, y, z)"
    );
    // More data lines than declared (trailing blank lines are not data).
    let short = head.replace("5200", "2") + "0 0 0\n1 1 1\n2 2 2\n3 3 3\n\n\n";
    let m = parse_message(
        ply::parse_ply_cloud(short.as_bytes(), file),
        file,
        Location::Line(10),
    );
    assert_eq!(
        m,
        "2 more data line(s) follow the last entry; the header declares 2 vertex entries \
         (is a count in the header too low?)"
    );
}

// ---------------------------------------------------------------- non-finite

/// Six points, three with a non-finite coordinate (NaN, +inf, -inf).
fn mixed() -> PointCloud {
    PointCloud::new(vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(f32::NAN, 1.0, 1.0),
        Point3::new(0.1, 0.2, 0.3),
        Point3::new(1.0, f32::INFINITY, 1.0),
        Point3::new(0.4, 0.5, 0.6),
        Point3::new(1.0, 1.0, f32::NEG_INFINITY),
    ])
}

fn finite_of_mixed() -> Vec<Point3<f32>> {
    vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.1, 0.2, 0.3),
        Point3::new(0.4, 0.5, 0.6),
    ]
}

#[test]
fn every_format_drops_and_counts_non_finite_points() {
    let cloud = mixed();
    let layout = pcd::PcdLayout::unorganized(cloud.len());
    // Written the way other tools write them: plyfile's lower-case `nan`/`inf`.
    let plyfile = "ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\nnan 1 1\n0.1 0.2 0.3\n1 inf 1\n0.4 0.5 0.6\n1 1 -inf\n";
    let files: Vec<(&str, Vec<u8>)> = vec![
        ("ascii.ply", plyfile.as_bytes().to_vec()),
        (
            "upper.ply",
            plyfile
                .replace("nan", "NaN")
                .replace("inf", "Inf")
                .into_bytes(),
        ),
        (
            "le.ply",
            bytes_of(|w| ply::write_ply_cloud_to(w, &cloud, PlyEncoding::BinaryLittleEndian)),
        ),
        (
            "be.ply",
            bytes_of(|w| ply::write_ply_cloud_to(w, &cloud, PlyEncoding::BinaryBigEndian)),
        ),
        (
            "ascii.pcd",
            bytes_of(|w| pcd::write_pcd_to(w, &cloud, pcd::PcdData::Ascii, &layout)),
        ),
        (
            "binary.pcd",
            bytes_of(|w| pcd::write_pcd_to(w, &cloud, pcd::PcdData::Binary, &layout)),
        ),
        ("c.npy", bytes_of(|w| npy::write_npy_to(w, &cloud))),
        ("c.xyz", bytes_of(|w| xyz::write_xyz_to(w, &cloud))),
        ("c.pts", bytes_of(|w| xyz::write_pts_to(w, &cloud))),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in files {
        let path = dir.path().join(name);
        std::fs::write(&path, &bytes).unwrap();
        let report = read_point_cloud_reporting(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(report.non_finite_dropped, 3, "{name}");
        assert_eq!(report.cloud.points(), finite_of_mixed(), "{name}");
        assert_eq!(read_point_cloud(&path).unwrap(), report.cloud, "{name}");
    }
    // The raw PLY keeps them.
    let raw = ply::parse_ply_cloud(plyfile.as_bytes(), Path::new("a.ply")).unwrap();
    assert_eq!(raw.len(), 6);
    assert!(raw.points()[3].y.is_infinite());
}

// ---------------------------------------------------------------- XYZ

#[test]
fn xyz_six_columns_are_normals_or_colours_by_their_values() {
    let file = Path::new("six.xyz");
    let parse = |t: &str| xyz::parse_xyz(t.as_bytes(), file);
    // Unit (and all-zero) triples: normals.
    let c = parse("0 0 0 0 0 1\n1 0 0 0.6 0.8 0\n2 0 0 0 0 0\n").unwrap();
    assert_eq!(c.normals().unwrap()[1], Vector3::new(0.6, 0.8, 0.0));
    assert!(c.colors().is_none());
    // Values in [0, 1] that are not unit: colours as they are.
    let c = parse("0 0 0 0.5 0.5 0.5\n1 0 0 0 0 1\n").unwrap();
    assert_eq!(c.colors().unwrap(), &[[0.5, 0.5, 0.5], [0.0, 0.0, 1.0]]);
    assert!(c.normals().is_none());
    // Whole numbers up to 255: 8-bit colours.
    let c = parse("0 0 0 255 0 51\n1 0 0 0 102 0\n").unwrap();
    assert_eq!(c.colors().unwrap(), &[[1.0, 0.0, 0.2], [0.0, 0.4, 0.0]]);
    // Neither: an error naming the lines.
    let m = parse_message(
        parse("0 0 0 0 0 1\n1 0 0 0.5 2 3.5\n"),
        file,
        Location::Line(2),
    );
    assert!(
        m.contains("neither unit normals (line 2") && m.contains("line 2 has the fraction"),
        "{m}"
    );
    let m = parse_message(
        parse("0 0 0 0 0 1\n\n1 0 0 300 2 3\n"),
        file,
        Location::Line(3),
    );
    assert!(m.contains("outside 0..=255"), "{m}");
    // Explicit extensions.
    let (_dir, path) = temp("c.xyzrgb");
    let colored = PointCloud::new(vec![Point3::new(1.0, 2.0, 3.0); 2])
        .with_colors(vec![[1.0, 0.0, 0.0], [0.25, 0.5, 0.75]])
        .unwrap();
    cloud::io::write_point_cloud(&path, &colored).unwrap();
    assert_eq!(read_point_cloud(&path).unwrap(), colored);
    let n = path.with_extension("xyzn");
    std::fs::write(&n, "0 0 0 0.5 0.5 0.5\n").unwrap();
    assert_eq!(
        read_point_cloud(&n).unwrap().normals().unwrap(),
        &[Vector3::new(0.5, 0.5, 0.5)]
    );
    std::fs::write(&n, "0 0 0\n").unwrap();
    assert!(matches!(
        read_point_cloud(&n),
        Err(CloudError::Parse { .. })
    ));
    assert!(matches!(
        cloud::io::write_point_cloud(&n, &colored),
        Err(CloudError::InvalidParameter { .. })
    ));
}

// ---------------------------------------------------------------- metric extent

#[test]
fn metric_extent_catches_outliers_units_and_nan() {
    let src = Path::new("cloud.npy");
    let ring = |scale: f32, n: usize| -> Vec<Point3<f32>> {
        (0..n)
            .map(|i| {
                let a = i as f32 * 0.01;
                Point3::new(scale * a.cos(), scale * a.sin(), 0.0)
            })
            .collect()
    };
    // A 0.2 m object passes (diagonal of a 0.2 m ring's box is about 0.28 m).
    check_metric_extent(&PointCloud::new(ring(0.1, 2000)), src).unwrap();
    // One 1e30 outlier among 2000 points is named.
    let mut pts = ring(0.1, 2000);
    pts[17] = Point3::new(1e30, 0.0, 0.0);
    let e = check_metric_extent(&PointCloud::new(pts), src).unwrap_err();
    let CloudError::OutOfRange { value, .. } = &e else {
        panic!("{e:?}")
    };
    assert!((*value / 1e30 - 1.0).abs() < 1e-3, "{value}");
    let text = e.to_string();
    assert!(
        text.starts_with("cloud.npy: point 17 at (1e30, 0, 0) m makes the cloud 1.000e30 m wide"),
        "{text}"
    );
    assert!(text.contains("between 1 mm and 100 m"), "{text}");
    // 0.5 µm across.
    let e = check_metric_extent(&PointCloud::new(ring(2.5e-7, 2000)), src).unwrap_err();
    assert!(
        matches!(e, CloudError::OutOfRange { value, .. } if value < 1e-6),
        "{e}"
    );
    // 150 m across: a millimetre file of a 15 cm object.
    let e = check_metric_extent(&PointCloud::new(ring(75.0, 2000)), src).unwrap_err();
    assert!(e.to_string().contains("millimetres"), "{e}");
    // NaN is named by its index.
    let mut pts = ring(0.1, 10);
    pts[4].y = f32::NAN;
    let e = check_metric_extent(&PointCloud::new(pts), src).unwrap_err();
    assert!(
        e.to_string().contains("point 4 at (") && e.to_string().contains("not finite"),
        "{e}"
    );
    assert!(matches!(
        check_metric_extent(&PointCloud::default(), src),
        Err(CloudError::Empty { .. })
    ));
}
