//! PLY (Stanford polygon format): ascii, binary little- and big-endian, read
//! and write. Reading is our own ([`header`](self) and body modules), so every
//! error names the line or byte, the element and the property; writing goes
//! through the `ply-rs-bw` crate.
//!
//! [`parse_ply`] decodes any well-formed PLY into a [`PlyData`] that keeps every
//! element and property (as `f64`, which holds every PLY scalar type exactly).
//! [`ply_to_cloud`] and [`ply_to_mesh`] then pick out the conventional names:
//!
//! - the `vertex` element with scalar `x y z` (any numeric type; required),
//! - normals `nx ny nz` (used when all three are present),
//! - colours `red green blue` or, failing that, `diffuse_red diffuse_green
//!   diffuse_blue`: `uchar` is divided by 255, `ushort` by 65535, `float` /
//!   `double` are taken as already in `[0, 1]`; `alpha` is ignored,
//! - the `face` element with an integer list `vertex_indices` or
//!   `vertex_index`; polygons are fan-triangulated `(v0, vi, vi+1)`.
//!
//! Everything else (extra vertex properties, other elements, per-face colours)
//! is kept in [`PlyData`] but not interpreted.
//!
//! The file must hold exactly what the header declares: fewer entries, more
//! data after the last entry (ascii lines, or binary bytes beyond trailing
//! whitespace shorter than one record), or an ascii line with too few or too
//! many values is an error giving both numbers. Ascii floats may be `nan`,
//! `inf` or `-inf` (any case), as Python's plyfile writes them. CRLF headers,
//! padded header lines and leading whitespace are accepted. The ascii writer
//! still refuses non-finite values, as other readers reject them.

mod body;
mod header;
mod write;

use std::path::Path;

use nalgebra::{Point3, Vector3};

pub(crate) use write::color_to_u8;
pub use write::{write_ply_cloud, write_ply_cloud_to, write_ply_mesh, write_ply_mesh_to};

use super::{mesh_error, read_bytes};
use crate::error::{CloudError, Location, Result};
use crate::mesh::TriangleMesh;
use crate::point_cloud::{Color, PointCloud};

/// How a PLY body is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlyEncoding {
    /// `format ascii 1.0`.
    Ascii,
    /// `format binary_little_endian 1.0`.
    BinaryLittleEndian,
    /// `format binary_big_endian 1.0`.
    BinaryBigEndian,
}

/// A PLY scalar type (`char`/`int8` ... `double`/`float64`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlyScalar {
    /// `char` / `int8`.
    I8,
    /// `uchar` / `uint8`.
    U8,
    /// `short` / `int16`.
    I16,
    /// `ushort` / `uint16`.
    U16,
    /// `int` / `int32`.
    I32,
    /// `uint` / `uint32`.
    U32,
    /// `float` / `float32`.
    F32,
    /// `double` / `float64`.
    F64,
}

impl PlyScalar {
    /// Bytes per value in a binary body.
    pub fn size(self) -> usize {
        match self {
            PlyScalar::I8 | PlyScalar::U8 => 1,
            PlyScalar::I16 | PlyScalar::U16 => 2,
            PlyScalar::I32 | PlyScalar::U32 | PlyScalar::F32 => 4,
            PlyScalar::F64 => 8,
        }
    }

    /// Whether values of this type are integers (everything but `F32` and `F64`).
    pub fn is_integer(self) -> bool {
        !matches!(self, PlyScalar::F32 | PlyScalar::F64)
    }
}

/// The declared type of a property.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlyPropertyType {
    /// One value per element.
    Scalar(PlyScalar),
    /// A variable-length list of values per element (e.g. a face's vertex indices).
    List {
        /// Type of the per-row length.
        count: PlyScalar,
        /// Type of the row's values.
        item: PlyScalar,
    },
}

#[derive(Debug, Clone, PartialEq, Eq)]
/// One `property` line of an element.
pub struct PlyProperty {
    /// Property name (`x`, `nx`, `vertex_indices`, ...).
    pub name: String,
    /// Its declared type.
    pub data_type: PlyPropertyType,
}

/// The values of one list property: one variable-length row per element.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyList {
    /// `offsets[i]..offsets[i + 1]` is row `i` of `values`.
    offsets: Vec<usize>,
    values: Vec<f64>,
}

impl PlyList {
    /// Number of rows (elements).
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row `i`, or `None` past the last row.
    pub fn row(&self, i: usize) -> Option<&[f64]> {
        let (&a, &b) = (self.offsets.get(i)?, self.offsets.get(i + 1)?);
        self.values.get(a..b)
    }

    /// Every row, in element order.
    pub fn rows(&self) -> impl Iterator<Item = &[f64]> + '_ {
        self.offsets
            .windows(2)
            .map(|w| self.values.get(w[0]..w[1]).unwrap_or(&[]))
    }
}

/// One element (`vertex`, `face`, or anything else) with all its values.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyElement {
    /// Element name from the header.
    pub name: String,
    /// Number of entries, as declared and read.
    pub count: usize,
    /// Properties in header order.
    pub properties: Vec<PlyProperty>,
    /// Scalar properties only, row-major (`count` rows).
    scalars: Vec<f64>,
    /// One per list property, in header order.
    lists: Vec<PlyList>,
}

impl PlyElement {
    /// The property called `name`, if any.
    pub fn property(&self, name: &str) -> Option<&PlyProperty> {
        self.properties.iter().find(|p| p.name == name)
    }

    /// The values of scalar property `name`, one per entry, or `None` if the
    /// element has no scalar property of that name.
    pub fn scalar(&self, name: &str) -> Option<impl Iterator<Item = f64> + '_> {
        let scalar_names = self
            .properties
            .iter()
            .filter(|p| matches!(p.data_type, PlyPropertyType::Scalar(_)));
        let stride = scalar_names.clone().count();
        let k = scalar_names.clone().position(|p| p.name == name)?;
        Some(self.scalars.iter().skip(k).step_by(stride).copied())
    }

    /// The rows of list property `name`.
    pub fn list(&self, name: &str) -> Option<&PlyList> {
        let k = self
            .properties
            .iter()
            .filter(|p| matches!(p.data_type, PlyPropertyType::List { .. }))
            .position(|p| p.name == name)?;
        self.lists.get(k)
    }

    fn scalar_type(&self, name: &str) -> Option<PlyScalar> {
        match self.property(name)?.data_type {
            PlyPropertyType::Scalar(s) => Some(s),
            PlyPropertyType::List { .. } => None,
        }
    }
}

/// A whole PLY file.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyData {
    /// Body encoding from the `format` line.
    pub encoding: PlyEncoding,
    /// `comment` lines of the header, in order.
    pub comments: Vec<String>,
    /// `obj_info` lines of the header, in order.
    pub obj_infos: Vec<String>,
    /// The elements, in header order.
    pub elements: Vec<PlyElement>,
}

impl PlyData {
    /// The element called `name`, if any.
    pub fn element(&self, name: &str) -> Option<&PlyElement> {
        self.elements.iter().find(|e| e.name == name)
    }
}

/// Reads and decodes a PLY file.
pub fn read_ply(path: &Path) -> Result<PlyData> {
    parse_ply(&read_bytes(path)?, path)
}

/// Reads the `vertex` element of a PLY file as a point cloud (all points,
/// non-finite ones included).
pub fn read_ply_cloud(path: &Path) -> Result<PointCloud> {
    parse_ply_cloud(&read_bytes(path)?, path)
}

/// Reads a PLY file as a triangle mesh.
pub fn read_ply_mesh(path: &Path) -> Result<TriangleMesh> {
    parse_ply_mesh(&read_bytes(path)?, path)
}

/// [`read_ply_cloud`] on bytes already in memory; `path` is only used in errors.
pub fn parse_ply_cloud(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    ply_to_cloud(&parse_ply(bytes, path)?, path)
}

/// [`read_ply_mesh`] on bytes already in memory; `path` is only used in errors.
pub fn parse_ply_mesh(bytes: &[u8], path: &Path) -> Result<TriangleMesh> {
    ply_to_mesh(&parse_ply(bytes, path)?, path)
}

/// Decodes a PLY file held in memory; `path` is only used in errors.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<PlyData> {
    let header = header::parse_header(bytes, path)?;
    let elements = body::decode_body(bytes, &header, path)?;
    Ok(PlyData {
        encoding: header.encoding,
        comments: header.comments,
        obj_infos: header.obj_infos,
        elements,
    })
}

/// The point cloud in `data`'s `vertex` element (see the module docs for the
/// property names used).
pub fn ply_to_cloud(data: &PlyData, path: &Path) -> Result<PointCloud> {
    let vertex = vertex_element(data, path)?;
    let mut cloud = PointCloud::new(positions(vertex, path)?);
    if let Some(n) = coords(vertex, ["nx", "ny", "nz"], path)? {
        cloud = cloud.with_normals(n.into_iter().map(Vector3::from).collect())?;
    }
    if let Some(c) = colors(vertex, path)? {
        cloud = cloud.with_colors(c)?;
    }
    Ok(cloud)
}

/// The triangle mesh in `data`: `vertex` positions and `face` polygons, fan
/// triangulated. A file without a `face` element gives a mesh with no triangles.
pub fn ply_to_mesh(data: &PlyData, path: &Path) -> Result<TriangleMesh> {
    let vertices = positions(vertex_element(data, path)?, path)?;
    let mut triangles = Vec::new();
    if let Some(face) = data.element("face") {
        let list_name = ["vertex_indices", "vertex_index"]
            .into_iter()
            .find(|n| face.list(n).is_some())
            .ok_or_else(|| {
                unsupported(
                    path,
                    format!(
                        "the face element has no list vertex_indices or vertex_index (it has: {})",
                        names(&face.properties)
                    ),
                )
            })?;
        if let Some(PlyPropertyType::List { item, .. }) =
            face.property(list_name).map(|p| p.data_type)
            && !item.is_integer()
        {
            return Err(unsupported(
                path,
                format!("face list {list_name} holds {item:?} values; expected integers"),
            ));
        }
        let rows = face
            .list(list_name)
            .map(PlyList::rows)
            .into_iter()
            .flatten();
        for (f, polygon) in rows.enumerate() {
            let index = |v: f64| {
                u32::try_from(v as i64).map_err(|_| {
                    CloudError::parse(
                        path,
                        Location::Element(f),
                        format!("face {f} has vertex index {v}, which is negative or too large"),
                    )
                })
            };
            if polygon.len() < 3 {
                return Err(CloudError::parse(
                    path,
                    Location::Element(f),
                    format!("face {f} has {} vertices; need at least 3", polygon.len()),
                ));
            }
            let v0 = index(polygon[0])?;
            for pair in polygon[1..].windows(2) {
                triangles.push([v0, index(pair[0])?, index(pair[1])?]);
            }
        }
    }
    TriangleMesh::new(vertices, triangles).map_err(|e| mesh_error(path, e))
}

fn vertex_element<'a>(data: &'a PlyData, path: &Path) -> Result<&'a PlyElement> {
    data.element("vertex").ok_or_else(|| {
        let found: Vec<&str> = data.elements.iter().map(|e| e.name.as_str()).collect();
        unsupported(
            path,
            format!(
                "no 'vertex' element (elements: {})",
                if found.is_empty() {
                    "none".to_owned()
                } else {
                    found.join(", ")
                }
            ),
        )
    })
}

fn positions(vertex: &PlyElement, path: &Path) -> Result<Vec<Point3<f32>>> {
    let xyz = coords(vertex, ["x", "y", "z"], path)?.ok_or_else(|| {
        unsupported(
            path,
            format!(
                "the vertex element lacks scalar x, y and z (it has: {})",
                names(&vertex.properties)
            ),
        )
    })?;
    Ok(xyz.into_iter().map(Point3::from).collect())
}

/// Three scalar properties as `f32` triples, or `None` if any is missing.
fn coords(e: &PlyElement, names: [&str; 3], path: &Path) -> Result<Option<Vec<[f32; 3]>>> {
    let (Some(a), Some(b), Some(c)) = (e.scalar(names[0]), e.scalar(names[1]), e.scalar(names[2]))
    else {
        for n in names {
            if e.property(n).is_some() && e.scalar(n).is_none() {
                return Err(unsupported(
                    path,
                    format!("vertex property {n} is a list; expected a scalar"),
                ));
            }
        }
        return Ok(None);
    };
    Ok(Some(
        a.zip(b)
            .zip(c)
            .map(|((x, y), z)| [x as f32, y as f32, z as f32])
            .collect(),
    ))
}

fn colors(vertex: &PlyElement, path: &Path) -> Result<Option<Vec<Color>>> {
    for names in [
        ["red", "green", "blue"],
        ["diffuse_red", "diffuse_green", "diffuse_blue"],
    ] {
        let Some(raw) = coords(vertex, names, path)? else {
            continue;
        };
        let mut scales = [1.0f32; 3];
        for (scale, n) in scales.iter_mut().zip(names) {
            *scale = match vertex.scalar_type(n) {
                Some(PlyScalar::U8) => 255.0,
                Some(PlyScalar::U16) => 65535.0,
                Some(PlyScalar::F32 | PlyScalar::F64) => 1.0,
                other => {
                    return Err(unsupported(
                        path,
                        format!(
                            "colour property {n} has type {other:?}; expected uchar, ushort, \
                             float or double"
                        ),
                    ));
                }
            };
        }
        return Ok(Some(
            raw.into_iter()
                .map(|c| [c[0] / scales[0], c[1] / scales[1], c[2] / scales[2]])
                .collect(),
        ));
    }
    Ok(None)
}

fn names(properties: &[PlyProperty]) -> String {
    if properties.is_empty() {
        return "no properties".to_owned();
    }
    properties
        .iter()
        .map(|p| p.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn unsupported(path: &Path, message: String) -> CloudError {
    CloudError::Unsupported {
        path: path.to_path_buf(),
        message,
    }
}
