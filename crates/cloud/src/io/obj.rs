//! Wavefront OBJ meshes through the `tobj` crate.
//!
//! Meshes are loaded triangulated (polygons as fans), every model (`o`/`g`)
//! merged into one, points and lines ignored, and materials NOT loaded: YCB's
//! `.mtl` files name textures that are not shipped, and geometry needs none.
//! Positions are indexed as the file indexes them (tobj's `single_index` is
//! off), so texture seams do not split vertices. tobj renumbers each model's
//! vertices in order of first use by a face: a vertex no face uses is dropped,
//! and one shared by two models appears once per model. The triangles' corners
//! are always exactly the file's.
//!
//! As a point cloud, an OBJ is every `v` record in file order, used by faces
//! or not (point-only OBJ files exist).
//!
//! Around the crate: tobj resolves face indices with unchecked arithmetic
//! (a huge or very negative index can overflow) and reports errors without a
//! line. A light pre-scan therefore checks every `f`/`l`/`p` index against the
//! `v`/`vt`/`vn` records seen so far and reports the line; tobj's own errors
//! are located by counting the lines it consumed.

use std::io::{self, BufRead, Read, Write};
use std::path::Path;

use nalgebra::Point3;

use super::{mesh_error, read_bytes, write_file_atomically};
use crate::error::{CloudError, Location, Result};
use crate::mesh::TriangleMesh;
use crate::point_cloud::PointCloud;

/// Reads an OBJ as one triangulated mesh (see the module doc).
pub fn read_obj_mesh(path: &Path) -> Result<TriangleMesh> {
    parse_obj_mesh(&read_bytes(path)?, path)
}

/// Reads every `v` record of an OBJ, in file order, as a point cloud.
pub fn read_obj_vertices(path: &Path) -> Result<PointCloud> {
    parse_obj_vertices(&read_bytes(path)?, path)
}

/// Loads an OBJ mesh held in memory; `path` is only used in errors.
pub fn parse_obj_mesh(bytes: &[u8], path: &Path) -> Result<TriangleMesh> {
    scan(bytes, path)?;
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = LineCounter {
        data: bytes,
        pos: 0,
    };
    let (models, _) = tobj::load_obj_buf(&mut reader, &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| CloudError::parse(path, Location::Line(reader.line()), tobj_words(&e)))?;
    let mut vertices: Vec<Point3<f32>> = Vec::new();
    let mut triangles = Vec::new();
    for model in models {
        let mesh = model.mesh;
        let offset = u32::try_from(vertices.len()).map_err(|_| too_large(path))?;
        vertices.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|p| Point3::new(p[0], p[1], p[2])),
        );
        for t in mesh.indices.chunks_exact(3) {
            let shifted = [t[0], t[1], t[2]].map(|i| i.checked_add(offset));
            let [Some(a), Some(b), Some(c)] = shifted else {
                return Err(too_large(path));
            };
            triangles.push([a, b, c]);
        }
    }
    TriangleMesh::new(vertices, triangles).map_err(|e| mesh_error(path, e))
}

/// Every `v` record of an OBJ held in memory, as a point cloud.
pub fn parse_obj_vertices(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    Ok(PointCloud::new(scan(bytes, path)?))
}

/// Writes `v` and (1-based) `f` records.
pub fn write_obj(path: &Path, mesh: &TriangleMesh) -> Result<()> {
    write_file_atomically(path, |w| write_obj_to(w, mesh))
}

/// [`write_obj`] to any writer.
pub fn write_obj_to(out: &mut dyn Write, mesh: &TriangleMesh) -> io::Result<()> {
    writeln!(out, "# written by transsc-cloud")?;
    for v in mesh.vertices() {
        writeln!(out, "v {} {} {}", v.x, v.y, v.z)?;
    }
    for [a, b, c] in mesh.triangles() {
        writeln!(
            out,
            "f {} {} {}",
            u64::from(*a) + 1,
            u64::from(*b) + 1,
            u64::from(*c) + 1
        )?;
    }
    out.flush()
}

fn too_large(path: &Path) -> CloudError {
    CloudError::Unsupported {
        path: path.to_path_buf(),
        message: "more than 2^32 vertices".to_owned(),
    }
}

/// Reads the `v` positions (divided by `w` when given, as tobj does) and
/// checks every face index; see the module docs.
fn scan(bytes: &[u8], path: &Path) -> Result<Vec<Point3<f32>>> {
    let mut positions = Vec::new();
    let (mut n_vt, mut n_vn) = (0usize, 0usize);
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        let at = Location::Line(i + 1);
        let line = std::str::from_utf8(raw)
            .map_err(|_| CloudError::parse(path, at, "line is not UTF-8 text"))?;
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let values: Vec<f32> = words
                    .map(|w| {
                        w.parse::<f32>().map_err(|_| {
                            CloudError::parse(
                                path,
                                at,
                                format!("vertex value {w:?} is not a number"),
                            )
                        })
                    })
                    .collect::<Result<_>>()?;
                let [x, y, z] = match values.as_slice() {
                    [x, y, z] | [x, y, z, _, _, _] => [*x, *y, *z],
                    [x, y, z, w] if *w != 0.0 => [x / w, y / w, z / w],
                    [_, _, _, _] => {
                        return Err(CloudError::parse(path, at, "vertex has weight w = 0"));
                    }
                    _ => {
                        return Err(CloudError::parse(
                            path,
                            at,
                            format!(
                                "vertex has {} values; expected x y z [w] or x y z r g b",
                                values.len()
                            ),
                        ));
                    }
                };
                positions.push(Point3::new(x, y, z));
            }
            Some("vt") => n_vt += 1,
            Some("vn") => n_vn += 1,
            Some("f" | "l" | "p") => {
                for corner in words {
                    for (k, part) in corner.split('/').enumerate() {
                        let (kind, n) = match k {
                            0 => ("vertex", positions.len()),
                            1 => ("texture coordinate", n_vt),
                            2 => ("normal", n_vn),
                            _ => {
                                return Err(CloudError::parse(
                                    path,
                                    at,
                                    format!("face corner {corner:?} has more than 3 indices"),
                                ));
                            }
                        };
                        if part.is_empty() && k > 0 {
                            continue;
                        }
                        let ok = part
                            .parse::<i64>()
                            .ok()
                            .filter(|&x| x != 0 && x.unsigned_abs() <= n as u64);
                        if ok.is_none() {
                            return Err(CloudError::parse(
                                path,
                                at,
                                format!(
                                    "face corner {corner:?}: {kind} index {part:?} is not in \
                                     1..={n} or -{n}..=-1 ({n} defined so far)"
                                ),
                            ));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Ok(positions)
}

/// A `BufRead` over bytes that knows how far tobj has read, to name the line
/// of a tobj error.
struct LineCounter<'a> {
    data: &'a [u8],
    pos: usize,
}

impl LineCounter<'_> {
    /// 1-based number of the line tobj was reading (the last one it consumed).
    fn line(&self) -> usize {
        let read = &self.data[..self.pos.min(self.data.len())];
        let newlines = read.iter().filter(|&&b| b == b'\n').count();
        if read.last() == Some(&b'\n') {
            newlines.max(1)
        } else {
            newlines + 1
        }
    }
}

impl Read for LineCounter<'_> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let rest = self.fill_buf()?;
        let n = rest.len().min(buf.len());
        buf[..n].copy_from_slice(&rest[..n]);
        self.consume(n);
        Ok(n)
    }
}

impl BufRead for LineCounter<'_> {
    fn fill_buf(&mut self) -> io::Result<&[u8]> {
        Ok(self.data.get(self.pos..).unwrap_or(&[]))
    }

    fn consume(&mut self, amount: usize) {
        self.pos = (self.pos + amount).min(self.data.len());
    }
}

/// tobj's error in words a user can act on (tobj's own text is terse).
fn tobj_words(e: &tobj::LoadError) -> String {
    use tobj::LoadError as E;
    let what = match e {
        E::PositionParseError => "a `v` record (vertex position) is not 3 or 4 numbers (x y z [w])",
        E::NormalParseError => "a `vn` record (normal) is not 3 numbers",
        E::TexcoordParseError => "a `vt` record (texture coordinate) is not 1 to 3 numbers",
        E::ColorParseError => "a vertex colour is not 3 numbers",
        E::FaceParseError => "an `f` record is not a list of v, v/vt, v//vn or v/vt/vn corners",
        E::InvalidPolygon => "a face has fewer than 3 corners",
        E::FaceVertexOutOfBounds => "a face refers to a vertex that does not exist",
        E::FaceTexCoordOutOfBounds => "a face refers to a texture coordinate that does not exist",
        E::FaceNormalOutOfBounds => "a face refers to a normal that does not exist",
        E::FaceColorOutOfBounds => "a face refers to a vertex colour that does not exist",
        E::InvalidObjectName => "an `o` or `g` record has no name",
        E::UnrecognizedCharacter => "the line holds a character OBJ does not allow",
        E::ReadError | E::OpenFileFailed => "the file could not be read as text",
        _ => return format!("the OBJ reader failed ({e})"),
    };
    format!("OBJ: {what}")
}
