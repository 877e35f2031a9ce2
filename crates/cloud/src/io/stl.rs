//! STL meshes through the `stl_io` crate: ascii and binary read, binary write.
//!
//! STL stores each triangle's three corners separately; `stl_io` merges
//! corners with bit-identical coordinates, which is how the vertices of a
//! [`TriangleMesh`] (and of the point cloud [`super::read_point_cloud`] makes
//! from an STL) are de-duplicated. Facet normals in the file are ignored (an
//! ascii file's may even be `-nan`, as Assimp writes them);
//! the writer computes them by the right-hand rule.
//!
//! Around the crate: `stl_io` treats any file starting with `solid ` as ascii,
//! but many binary STL headers start with that word too. A file whose size is
//! exactly `84 + 50 × triangle count` is therefore read as binary (with the
//! header word masked). A binary file too short for its triangle count is
//! rejected up front with the sizes involved.

use std::io::{self, Cursor, Write};
use std::path::Path;

use nalgebra::Point3;

use super::{mesh_error, read_bytes, write_file_atomically};
use crate::error::{CloudError, Location, Result};
use crate::mesh::TriangleMesh;

pub fn read_stl_mesh(path: &Path) -> Result<TriangleMesh> {
    parse_stl_mesh(&read_bytes(path)?, path)
}

/// Loads an STL mesh held in memory; `path` is only used in errors.
pub fn parse_stl_mesh(bytes: &[u8], path: &Path) -> Result<TriangleMesh> {
    let declared = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64);
    let binary_size = declared.map(|n| 84 + 50 * n);
    let exact_binary = binary_size == Some(bytes.len() as u64);
    let ascii = bytes.starts_with(b"solid ") && !exact_binary;
    let indexed = if ascii {
        stl_io::read_stl(&mut Cursor::new(blank_facet_normals(bytes)))
            .map_err(|e| CloudError::parse(path, Location::File, format!("ascii STL: {e}")))?
    } else {
        let (Some(n), Some(need)) = (declared, binary_size) else {
            return Err(CloudError::parse(
                path,
                Location::Byte(bytes.len() as u64),
                format!(
                    "{} bytes is too short for a binary STL (84-byte header) and it does not \
                     start with \"solid \"",
                    bytes.len()
                ),
            ));
        };
        if (bytes.len() as u64) < need {
            return Err(CloudError::parse(
                path,
                Location::Byte(bytes.len() as u64),
                format!(
                    "binary STL declares {n} triangles ({need} bytes) but the file has {} bytes",
                    bytes.len()
                ),
            ));
        }
        let mut owned;
        let mut data = bytes;
        if bytes.starts_with(b"solid ") {
            owned = bytes.to_vec();
            owned[..6].fill(0);
            data = &owned;
        }
        stl_io::read_stl(&mut Cursor::new(data))
            .map_err(|e| CloudError::parse(path, Location::File, format!("binary STL: {e}")))?
    };
    let vertices: Vec<Point3<f32>> = indexed
        .vertices
        .iter()
        .map(|v| Point3::new(v.0[0], v.0[1], v.0[2]))
        .collect();
    let mut triangles = Vec::with_capacity(indexed.faces.len());
    for face in &indexed.faces {
        let [a, b, c] = face.vertices.map(u32::try_from);
        let (Ok(a), Ok(b), Ok(c)) = (a, b, c) else {
            return Err(CloudError::Unsupported {
                path: path.to_path_buf(),
                message: "more than 2^32 vertices".to_owned(),
            });
        };
        triangles.push([a, b, c]);
    }
    TriangleMesh::new(vertices, triangles).map_err(|e| mesh_error(path, e))
}

/// The ascii text with every `facet normal` line's numbers replaced by `0 0 0`. The normals
/// are ignored anyway, and real files carry unparsable ones: Assimp writes
/// `facet normal -nan -nan -nan` for degenerate facets (e.g. the Robotiq 2F-85's convex
/// collision meshes), which `stl_io` rejects.
fn blank_facet_normals(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    for line in bytes.split_inclusive(|&b| b == b'\n') {
        let start = line.iter().position(|b| !b.is_ascii_whitespace());
        match start {
            Some(i) if line[i..].starts_with(b"facet normal") => {
                out.extend_from_slice(&line[..i]);
                out.extend_from_slice(b"facet normal 0 0 0\n");
            }
            _ => out.extend_from_slice(line),
        }
    }
    out
}

/// Writes a binary STL with facet normals by the right-hand rule (zero for
/// degenerate triangles).
pub fn write_stl(path: &Path, mesh: &TriangleMesh) -> Result<()> {
    write_file_atomically(path, |w| write_stl_to(w, mesh))
}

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
