//! Property tests over every reader: truncations at every byte, random bit
//! flips, and header counts that lie (higher or lower than the data) never
//! panic, and a lowered count is never silently accepted: the reader fails, or
//! (binary PCD only, when the points left out are all zero bytes, as PCL's padding is) returns exactly the declared prefix.

use std::path::Path;

use cloud::io::pcd::{self, PcdData, PcdLayout};
use cloud::io::ply::{self, PlyEncoding};
use cloud::io::{FileFormat, npy, obj, parse_point_cloud_reporting, stl, xyz};
use cloud::nalgebra::Point3;
use cloud::{PointCloud, TriangleMesh};
use proptest::prelude::*;

const P: &str = "lying/counts.file";

fn bytes_of(write: impl FnOnce(&mut Vec<u8>) -> std::io::Result<()>) -> Vec<u8> {
    let mut v = Vec::new();
    write(&mut v).unwrap();
    v
}

/// A tetrahedron fan with `n` points (n ≥ 3), for the mesh formats.
fn mesh_of(points: &[Point3<f32>]) -> TriangleMesh {
    let n = points.len() as u32;
    let tris = (1..n - 1).map(|i| [0, i, i + 1]).collect();
    TriangleMesh::new(points.to_vec(), tris).unwrap()
}

/// Each format's file for `cloud`: (name, format, bytes, how to state the count `k`).
type Recount = fn(&[u8], usize, usize) -> Option<Vec<u8>>;

fn replace_text(bytes: &[u8], from: &str, to: &str) -> Option<Vec<u8>> {
    let at = bytes
        .windows(from.len())
        .position(|w| w == from.as_bytes())?;
    let mut out = bytes[..at].to_vec();
    out.extend_from_slice(to.as_bytes());
    out.extend_from_slice(&bytes[at + from.len()..]);
    Some(out)
}

fn ply_count(b: &[u8], n: usize, k: usize) -> Option<Vec<u8>> {
    replace_text(
        b,
        &format!("element vertex {n}\n"),
        &format!("element vertex {k}\n"),
    )
}

fn pcd_count(b: &[u8], n: usize, k: usize) -> Option<Vec<u8>> {
    let b = replace_text(b, &format!("WIDTH {n}\n"), &format!("WIDTH {k}\n"))?;
    replace_text(&b, &format!("POINTS {n}\n"), &format!("POINTS {k}\n"))
}

fn npy_count(b: &[u8], n: usize, k: usize) -> Option<Vec<u8>> {
    // Same length keeps the header's padding valid.
    let (from, to) = (format!("({n}, 3)"), format!("({k}, 3)"));
    (from.len() == to.len()).then(|| replace_text(b, &from, &to))?
}

fn pts_count(b: &[u8], n: usize, k: usize) -> Option<Vec<u8>> {
    let rest = b.strip_prefix(format!("{n}\n").as_bytes())?;
    Some([format!("{k}\n").as_bytes(), rest].concat())
}

fn stl_count(b: &[u8], _n: usize, k: usize) -> Option<Vec<u8>> {
    let mut out = b.to_vec();
    out[80..84].copy_from_slice(&u32::try_from(k).ok()?.to_le_bytes());
    Some(out)
}

fn files(cloud: &PointCloud) -> Vec<(&'static str, FileFormat, Vec<u8>, Option<Recount>)> {
    let layout = PcdLayout::unorganized(cloud.len());
    let mesh = mesh_of(cloud.points());
    let ascii_stl = {
        let mut s = String::from("solid a\n");
        for t in 0..mesh.triangles().len() {
            s += "facet normal 0 0 0\nouter loop\n";
            for p in mesh.triangle(t) {
                s += &format!("vertex {} {} {}\n", p.x, p.y, p.z);
            }
            s += "endloop\nendfacet\n";
        }
        s += "endsolid a\n";
        s.into_bytes()
    };
    let ply = |e| bytes_of(|w| ply::write_ply_cloud_to(w, cloud, e));
    let pcd = |d| bytes_of(|w| pcd::write_pcd_to(w, cloud, d, &layout));
    vec![
        (
            "ply ascii",
            FileFormat::Ply,
            ply(PlyEncoding::Ascii),
            Some(ply_count as Recount),
        ),
        (
            "ply le",
            FileFormat::Ply,
            ply(PlyEncoding::BinaryLittleEndian),
            Some(ply_count),
        ),
        (
            "ply be",
            FileFormat::Ply,
            ply(PlyEncoding::BinaryBigEndian),
            Some(ply_count),
        ),
        (
            "pcd ascii",
            FileFormat::Pcd,
            pcd(PcdData::Ascii),
            Some(pcd_count),
        ),
        (
            "pcd binary",
            FileFormat::Pcd,
            pcd(PcdData::Binary),
            Some(pcd_count),
        ),
        (
            "pcd lzf",
            FileFormat::Pcd,
            pcd(PcdData::BinaryCompressed),
            Some(pcd_count),
        ),
        (
            "npy",
            FileFormat::Npy,
            bytes_of(|w| npy::write_npy_to(w, cloud)),
            Some(npy_count),
        ),
        (
            "xyz",
            FileFormat::Xyz,
            bytes_of(|w| xyz::write_xyz_to(w, cloud)),
            None,
        ),
        (
            "pts",
            FileFormat::Pts,
            bytes_of(|w| xyz::write_pts_to(w, cloud)),
            Some(pts_count),
        ),
        (
            "obj",
            FileFormat::Obj,
            bytes_of(|w| obj::write_obj_to(w, &mesh)),
            None,
        ),
        ("stl ascii", FileFormat::Stl, ascii_stl, None),
        (
            "stl binary",
            FileFormat::Stl,
            bytes_of(|w| stl::write_stl_to(w, &mesh)),
            Some(stl_count),
        ),
    ]
}

fn parse(format: FileFormat, bytes: &[u8]) -> cloud::Result<PointCloud> {
    parse_point_cloud_reporting(bytes, Path::new(P), format).map(|r| r.cloud)
}

fn clouds() -> impl Strategy<Value = PointCloud> {
    prop::collection::vec((-1e3f32..1e3, -1e3f32..1e3, -1e3f32..1e3), 3..12).prop_map(|v| {
        // Distinct points, so STL's de-duplication keeps the count.
        PointCloud::new(
            v.into_iter()
                .enumerate()
                .map(|(i, (x, y, z))| Point3::new(x + i as f32 * 4096.0, y, z))
                .collect(),
        )
    })
}

/// Truncated files: fail, or give what the whole file gives (only whitespace cut).
#[test]
fn truncation_at_every_byte_is_caught() {
    let cloud = PointCloud::new((0..5).map(|i| Point3::new(i as f32, 0.5, -0.25)).collect());
    for (name, format, bytes, _) in files(&cloud) {
        let whole = parse(format, &bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        let counted = !matches!(name, "xyz" | "obj");
        for cut in 0..bytes.len() {
            let result = parse(format, &bytes[..cut]);
            if !counted || (name == "pts" && cut == 0) {
                // A file cut at a line end is a shorter valid file, and an
                // empty PTS (its count line is optional) an empty cloud.
                continue;
            }
            let Ok(c) = result else { continue };
            let dropped = &bytes[cut..];
            let binary = matches!(
                name,
                "ply le" | "ply be" | "pcd binary" | "pcd lzf" | "npy" | "stl binary"
            );
            if binary {
                assert!(
                    dropped.iter().all(u8::is_ascii_whitespace) && c == whole,
                    "{name} cut at {cut} of {} read {} points",
                    bytes.len(),
                    c.len()
                );
            } else {
                // Text cut inside the last number still parses (`-0.2` of
                // `-0.25`); no point may go missing, and only the last may change.
                assert_eq!(c.len(), whole.len(), "{name} cut at {cut}");
                assert_eq!(
                    c.points()[..c.len() - 1],
                    whole.points()[..c.len() - 1],
                    "{name}"
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn lying_counts_are_never_silently_accepted(cloud in clouds(), delta in 1usize..3) {
        let n = cloud.len();
        for (name, format, bytes, recount) in files(&cloud) {
            let whole = parse(format, &bytes).unwrap();
            prop_assert_eq!(whole.len(), n, "{}", name);
            let Some(recount) = recount else { continue };
            let (count_of, low) = if format == FileFormat::Stl {
                (whole.len() - 2, (whole.len() - 2).saturating_sub(delta))
            } else {
                (n, n - delta)
            };
            for k in [low, count_of + delta] {
                let Some(lying) = recount(&bytes, count_of, k) else { continue };
                match parse(format, &lying) {
                    Err(_) => {}
                    // Points left out that are all zero bytes read as PCL's padding.
                    Ok(c) if name == "pcd binary"
                        && k < count_of
                        && whole.points()[k..].iter().all(|p| p.coords.iter().all(|v| v.to_bits() == 0)) =>
                    {
                        prop_assert_eq!(c.points(), &whole.points()[..k], "{}", name);
                    }
                    Ok(c) => prop_assert!(
                        false,
                        "{} with count {} instead of {} read {} points", name, k, count_of, c.len()
                    ),
                }
            }
        }
    }

    #[test]
    fn bit_flips_never_panic(cloud in clouds(), flips in prop::collection::vec((any::<usize>(), 0u8..8), 1..4)) {
        for (_, format, mut bytes, _) in files(&cloud) {
            for &(i, bit) in &flips {
                let k = i % bytes.len();
                bytes[k] ^= 1 << bit;
            }
            let _ = parse(format, &bytes);
        }
    }
}
