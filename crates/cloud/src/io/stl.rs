//! STL meshes: ascii and binary read (our own parsers), binary write (`stl_io`).
//!
//! STL stores each triangle's three corners separately; corners with
//! bit-identical coordinates are merged (in order of first use), which is how
//! the vertices of a [`TriangleMesh`] (and of the point cloud
//! [`super::read_point_cloud`] makes from an STL) are de-duplicated. Facet
//! normals in the file are ignored (an ascii file's may even be `-nan`, as
//! Assimp writes them); the writer computes them by the right-hand rule.
//!
//! An ascii file may hold several `solid ... endsolid` blocks (trimesh's
//! `multibody.stl`); all of them are read into one mesh. Many binary headers
//! also start with the word `solid`, so a file is read as ascii only when it
//! starts with `solid` and is text, and is not exactly `84 + 50 × count`
//! bytes long. A binary file must hold exactly the triangles its header
//! declares: fewer bytes, or at least one whole 50-byte record more, is an
//! error giving both counts (a few trailing bytes are tolerated).

use std::collections::HashMap;
use std::io::{self, Write};
use std::path::Path;

use nalgebra::Point3;

use super::{mesh_error, read_bytes, write_file_atomically};
use crate::error::{CloudError, Location, Result};
use crate::mesh::TriangleMesh;

/// Reads an ascii or binary STL, merging bit-identical corners into shared vertices.
pub fn read_stl_mesh(path: &Path) -> Result<TriangleMesh> {
    parse_stl_mesh(&read_bytes(path)?, path)
}

/// Loads an STL mesh held in memory; `path` is only used in errors.
pub fn parse_stl_mesh(bytes: &[u8], path: &Path) -> Result<TriangleMesh> {
    let declared = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64);
    let exact_binary = declared.map(|n| 84 + 50 * n) == Some(bytes.len() as u64);
    let starts_solid = bytes.len() >= 5 && bytes[..5].eq_ignore_ascii_case(b"solid");
    let text = !bytes.contains(&0) && std::str::from_utf8(bytes).is_ok();
    let corners = if starts_solid && text && !exact_binary {
        ascii_corners(bytes, path)?
    } else {
        binary_corners(bytes, declared, path)?
    };
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut triangles = Vec::with_capacity(corners.len() / 3);
    for tri in corners.chunks_exact(3) {
        let mut t = [0u32; 3];
        for (slot, c) in t.iter_mut().zip(tri) {
            let key = c.map(f32::to_bits);
            let next = u32::try_from(vertices.len()).map_err(|_| CloudError::Unsupported {
                path: path.to_path_buf(),
                message: "more than 2^32 vertices".to_owned(),
            })?;
            *slot = *index.entry(key).or_insert_with(|| {
                vertices.push(Point3::from(*c));
                next
            });
        }
        triangles.push(t);
    }
    TriangleMesh::new(vertices, triangles).map_err(|e| mesh_error(path, e))
}

/// The corners of every triangle of a binary STL, three per triangle.
fn binary_corners(bytes: &[u8], declared: Option<u64>, path: &Path) -> Result<Vec<[f32; 3]>> {
    let Some(n) = declared else {
        return Err(CloudError::parse(
            path,
            Location::Byte(bytes.len() as u64),
            format!(
                "{} bytes is too short for a binary STL (84-byte header) and it does not \
                 start with \"solid\"",
                bytes.len()
            ),
        ));
    };
    let need = 84 + 50 * n;
    let len = bytes.len() as u64;
    let holds = (len - 84) / 50;
    if len < need {
        return Err(CloudError::parse(
            path,
            Location::Byte(len),
            format!(
                "binary STL declares {n} triangles ({need} bytes) but the file has {len} bytes, \
                 room for {holds} triangles (truncated file?)"
            ),
        ));
    }
    if holds > n {
        return Err(CloudError::parse(
            path,
            Location::Byte(need),
            format!(
                "binary STL declares {n} triangles but the file's {len} bytes hold {holds} \
                 triangle records; the count in the header is too low"
            ),
        ));
    }
    let mut corners = Vec::with_capacity(3 * n as usize);
    for record in bytes[84..need as usize].chunks_exact(50) {
        for v in 0..3 {
            let at = 12 + 12 * v;
            let f = |k: usize| {
                let b = &record[at + 4 * k..at + 4 * k + 4];
                f32::from_le_bytes([b[0], b[1], b[2], b[3]])
            };
            corners.push([f(0), f(1), f(2)]);
        }
    }
    Ok(corners)
}

/// The corners of every facet of every `solid` block of an ascii STL.
fn ascii_corners(bytes: &[u8], path: &Path) -> Result<Vec<[f32; 3]>> {
    // The caller checked that the bytes are UTF-8.
    let text = std::str::from_utf8(bytes).unwrap_or_default();
    let mut corners = Vec::new();
    let mut in_solid = false;
    let mut in_facet = None;
    let mut facet_corners = 0;
    let mut last_line = 1;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        last_line = line_no;
        let err =
            |m: String| CloudError::parse(path, Location::Line(line_no), format!("ascii STL: {m}"));
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        match keyword.to_ascii_lowercase().as_str() {
            "solid" if !in_solid => in_solid = true,
            "endsolid" if in_solid && in_facet.is_none() => in_solid = false,
            // Normals are ignored, so unparsable ones (`-nan`) do not matter.
            "facet" if in_solid && in_facet.is_none() => {
                in_facet = Some(line_no);
                facet_corners = 0;
            }
            "outer" | "endloop" if in_facet.is_some() => {}
            "vertex" if in_facet.is_some() => {
                let values: Vec<&str> = words.collect();
                let [x, y, z] = values[..] else {
                    return Err(err(format!(
                        "vertex has {} values; expected 3 (x y z)",
                        values.len()
                    )));
                };
                let mut c = [0f32; 3];
                for (slot, t) in c.iter_mut().zip([x, y, z]) {
                    *slot = t
                        .parse()
                        .map_err(|_| err(format!("vertex coordinate {t:?} is not a number")))?;
                }
                facet_corners += 1;
                if facet_corners > 3 {
                    return Err(err("a facet with more than 3 vertices".to_owned()));
                }
                corners.push(c);
            }
            "endfacet" if in_facet.is_some() => {
                if facet_corners != 3 {
                    return Err(err(format!(
                        "the facet has {facet_corners} vertices; expected 3"
                    )));
                }
                in_facet = None;
            }
            _ => {
                let expected = match (in_solid, in_facet) {
                    (false, _) => "solid (or the end of the file)",
                    (true, None) => "facet or endsolid",
                    (true, Some(_)) => "outer loop, vertex, endloop or endfacet",
                };
                return Err(err(format!(
                    "unexpected {:?}; expected {expected}",
                    keyword.chars().take(40).collect::<String>()
                )));
            }
        }
    }
    if let Some(start) = in_facet {
        return Err(CloudError::parse(
            path,
            Location::Line(last_line),
            format!("ascii STL: the file ends inside the facet that starts on line {start}"),
        ));
    }
    if in_solid {
        return Err(CloudError::parse(
            path,
            Location::Line(last_line),
            "ascii STL: the file ends without \"endsolid\"",
        ));
    }
    Ok(corners)
}

/// Writes a binary STL with facet normals by the right-hand rule (zero for
/// degenerate triangles).
pub fn write_stl(path: &Path, mesh: &TriangleMesh) -> Result<()> {
    write_file_atomically(path, |w| write_stl_to(w, mesh))
}

/// [`write_stl`] to any writer.
pub fn write_stl_to(mut out: &mut dyn Write, mesh: &TriangleMesh) -> io::Result<()> {
    if u32::try_from(mesh.triangles().len()).is_err() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "binary STL holds at most 2^32 - 1 triangles",
        ));
    }
    let triangles: Vec<stl_io::Triangle> = (0..mesh.triangles().len())
        .map(|t| {
            let n = mesh.triangle_normal(t);
            stl_io::Triangle {
                normal: stl_io::Normal::new([n.x, n.y, n.z]),
                vertices: mesh
                    .triangle(t)
                    .map(|p| stl_io::Vertex::new([p.x, p.y, p.z])),
            }
        })
        .collect();
    stl_io::write_stl(&mut out, triangles.iter())?;
    out.flush()
}
