//! PLY (Stanford polygon format): ascii, binary little- and big-endian, read
//! and write, through the `ply-rs-bw` crate.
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
//! Around the crate: binary bodies are checked against the bytes that remain
//! before parsing, so a corrupt element count fails at once instead of looping,
//! and elements without properties are not handed to the parser in binary
//! files (they occupy no bytes, and a huge count would spin). CRLF headers,
//! padded header lines, leading whitespace and exponent floats are handled by
//! the crate's grammar itself. The crate's ascii grammar has no `nan`/`inf`, so
//! the ascii writer refuses non-finite values rather than write a file it
//! cannot read back.

use std::io::{self, Write};
use std::path::Path;

use nalgebra::{Point3, Vector3};
use ply_rs_bw::parser::{ParseError as PlyParseError, Parser, Reader};
use ply_rs_bw::ply::{
    self as plyrs, ElementDef, PropertyAccess, PropertyAccessResult, PropertyDef, PropertyType,
    ScalarType,
};
use ply_rs_bw::writer::Writer;

use super::{mesh_error, read_bytes, write_file_atomically};
use crate::error::{CloudError, Location, Result};
use crate::mesh::TriangleMesh;
use crate::point_cloud::{Color, PointCloud};

/// How a PLY body is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A PLY scalar type (`char`/`int8` ... `double`/`float64`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlyScalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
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

    pub fn is_integer(self) -> bool {
        !matches!(self, PlyScalar::F32 | PlyScalar::F64)
    }

    fn from_crate(t: &ScalarType) -> Self {
        match t {
            ScalarType::Char => PlyScalar::I8,
            ScalarType::UChar => PlyScalar::U8,
            ScalarType::Short => PlyScalar::I16,
            ScalarType::UShort => PlyScalar::U16,
            ScalarType::Int => PlyScalar::I32,
            ScalarType::UInt => PlyScalar::U32,
            ScalarType::Float => PlyScalar::F32,
            ScalarType::Double => PlyScalar::F64,
        }
    }
}

/// The declared type of a property.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlyPropertyType {
    Scalar(PlyScalar),
    List { count: PlyScalar, item: PlyScalar },
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlyProperty {
    pub name: String,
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

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn row(&self, i: usize) -> Option<&[f64]> {
        let (&a, &b) = (self.offsets.get(i)?, self.offsets.get(i + 1)?);
        self.values.get(a..b)
    }

    pub fn rows(&self) -> impl Iterator<Item = &[f64]> + '_ {
        self.offsets
            .windows(2)
            .map(|w| self.values.get(w[0]..w[1]).unwrap_or(&[]))
    }
}

/// One element (`vertex`, `face`, or anything else) with all its values.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyElement {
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
    pub encoding: PlyEncoding,
    pub comments: Vec<String>,
    pub obj_infos: Vec<String>,
    pub elements: Vec<PlyElement>,
}

impl PlyData {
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
    let mut reader = Reader::new(bytes);
    let parser = Parser::<Row>::new();
    let header = parser
        .read_header(&mut reader)
        .map_err(|e| crate_error(path, &e, Location::Line(reader.line())))?;
    let encoding = match header.encoding {
        plyrs::Encoding::Ascii => PlyEncoding::Ascii,
        plyrs::Encoding::BinaryLittleEndian => PlyEncoding::BinaryLittleEndian,
        plyrs::Encoding::BinaryBigEndian => PlyEncoding::BinaryBigEndian,
    };
    let mut elements = Vec::with_capacity(header.elements.len());
    for def in header.elements.values() {
        let properties: Vec<PlyProperty> = def.properties.values().map(property_of).collect();
        let binary = encoding != PlyEncoding::Ascii;
        let rows = if binary && properties.is_empty() {
            Vec::new()
        } else {
            if binary {
                check_binary_room(path, bytes.len(), reader.get_ref().len(), def, &properties)?;
            }
            let start_line = reader.line();
            parser
                .read_payload_for_element(&mut reader, def, &header)
                .map_err(|e| {
                    let line = e.line().unwrap_or(reader.line());
                    let location = if binary {
                        Location::Element(line.saturating_sub(start_line.max(1)))
                    } else {
                        Location::Line(line)
                    };
                    crate_error(path, &e, location)
                })?
        };
        elements.push(flatten(path, def, properties, rows)?);
    }
    Ok(PlyData {
        encoding,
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

/// Writes `cloud` as a PLY file: `float x y z`, `float nx ny nz` when the cloud
/// has normals, `uchar red green blue` when it has colours (rounded to 8 bits).
pub fn write_ply_cloud(path: &Path, cloud: &PointCloud, encoding: PlyEncoding) -> Result<()> {
    if encoding == PlyEncoding::Ascii {
        cloud.check_finite()?;
    }
    write_file_atomically(path, |w| write_ply_cloud_to(w, cloud, encoding))
}

/// Writes `mesh` as a PLY file with `vertex` (float x y z) and `face`
/// (`list uchar uint vertex_indices`) elements.
pub fn write_ply_mesh(path: &Path, mesh: &TriangleMesh, encoding: PlyEncoding) -> Result<()> {
    write_file_atomically(path, |w| write_ply_mesh_to(w, mesh, encoding))
}

/// The body of [`write_ply_cloud`], for any writer. Does not check finiteness.
pub fn write_ply_cloud_to(
    mut out: &mut dyn Write,
    cloud: &PointCloud,
    encoding: PlyEncoding,
) -> io::Result<()> {
    let vertex_def = vertex_def(
        cloud.len(),
        cloud.normals().is_some(),
        cloud.colors().is_some(),
    );
    let header = header_of(encoding, vec![vertex_def.clone()]);
    let writer = Writer::<VertexOut>::new();
    writer.write_header(&mut out, &header)?;
    let rows: Vec<VertexOut> = (0..cloud.len())
        .map(|i| VertexOut {
            p: cloud.points()[i],
            n: cloud.normals().map(|n| n[i]),
            c: cloud.colors().map(|c| c[i].map(color_to_u8)),
        })
        .collect();
    writer.write_payload_of_element(&mut out, &rows, &vertex_def, &header)?;
    out.flush()
}

/// The body of [`write_ply_mesh`], for any writer.
pub fn write_ply_mesh_to(
    mut out: &mut dyn Write,
    mesh: &TriangleMesh,
    encoding: PlyEncoding,
) -> io::Result<()> {
    let vertex_def = vertex_def(mesh.vertices().len(), false, false);
    let mut face_def = ElementDef::new("face".to_owned());
    face_def.count = mesh.triangles().len();
    add_property(
        &mut face_def,
        "vertex_indices",
        PropertyType::List(ScalarType::UChar, ScalarType::UInt),
    );
    let header = header_of(encoding, vec![vertex_def.clone(), face_def.clone()]);
    let vertex_writer = Writer::<VertexOut>::new();
    vertex_writer.write_header(&mut out, &header)?;
    let rows: Vec<VertexOut> = mesh
        .vertices()
        .iter()
        .map(|&p| VertexOut {
            p,
            n: None,
            c: None,
        })
        .collect();
    vertex_writer.write_payload_of_element(&mut out, &rows, &vertex_def, &header)?;
    let faces: Vec<FaceOut> = mesh.triangles().iter().map(|&t| FaceOut(t)).collect();
    Writer::<FaceOut>::new().write_payload_of_element(&mut out, &faces, &face_def, &header)?;
    out.flush()
}

/// Quantises a `[0, 1]` channel to 8 bits (clamped; NaN becomes 0).
pub(crate) fn color_to_u8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

// ---------------------------------------------------------------- reading

/// One parsed entry of any element. The crate calls exactly one setter per
/// property, in header order, so values can be pushed without their names.
#[derive(Default)]
struct Row {
    scalars: Vec<f64>,
    lists: Vec<Vec<f64>>,
}

macro_rules! row_setters {
    ($($scalar:ident, $list:ident: $t:ty);* $(;)?) => {
        $(
            fn $scalar(&mut self, _: &str, v: $t) -> PropertyAccessResult {
                self.scalars.push(f64::from(v));
                PropertyAccessResult::Set
            }
            fn $list(&mut self, _: &str, v: Vec<$t>) -> PropertyAccessResult {
                self.lists.push(v.into_iter().map(f64::from).collect());
                PropertyAccessResult::Set
            }
        )*
    };
}

impl PropertyAccess for Row {
    fn new() -> Self {
        Row::default()
    }

    row_setters! {
        set_char, set_list_char: i8;
        set_uchar, set_list_uchar: u8;
        set_short, set_list_short: i16;
        set_ushort, set_list_ushort: u16;
        set_int, set_list_int: i32;
        set_uint, set_list_uint: u32;
        set_float, set_list_float: f32;
        set_double, set_list_double: f64;
    }
}

fn property_of(p: &PropertyDef) -> PlyProperty {
    let data_type = match &p.data_type {
        PropertyType::Scalar(s) => PlyPropertyType::Scalar(PlyScalar::from_crate(s)),
        PropertyType::List(c, i) => PlyPropertyType::List {
            count: PlyScalar::from_crate(c),
            item: PlyScalar::from_crate(i),
        },
    };
    PlyProperty {
        name: p.name.clone(),
        data_type,
    }
}

/// Fails fast when a binary element cannot fit in the bytes left.
fn check_binary_room(
    path: &Path,
    total: usize,
    remaining: usize,
    def: &ElementDef,
    properties: &[PlyProperty],
) -> Result<()> {
    let min_entry: usize = properties
        .iter()
        .map(|p| match p.data_type {
            PlyPropertyType::Scalar(s) => s.size(),
            PlyPropertyType::List { count, .. } => count.size(),
        })
        .sum();
    match def.count.checked_mul(min_entry) {
        Some(need) if need <= remaining => Ok(()),
        _ => Err(CloudError::parse(
            path,
            Location::Byte((total - remaining) as u64),
            format!(
                "element '{}' declares {} entries of at least {min_entry} bytes each, \
                 but only {remaining} bytes remain (truncated file or wrong count)",
                def.name, def.count
            ),
        )),
    }
}

fn flatten(
    path: &Path,
    def: &ElementDef,
    properties: Vec<PlyProperty>,
    rows: Vec<Row>,
) -> Result<PlyElement> {
    let n_lists = properties
        .iter()
        .filter(|p| matches!(p.data_type, PlyPropertyType::List { .. }))
        .count();
    let n_scalars = properties.len() - n_lists;
    let mut scalars = Vec::with_capacity(rows.len() * n_scalars);
    let mut lists = vec![
        PlyList {
            offsets: vec![0],
            values: Vec::new()
        };
        n_lists
    ];
    for (i, row) in rows.into_iter().enumerate() {
        if row.scalars.len() != n_scalars || row.lists.len() != n_lists {
            return Err(CloudError::parse(
                path,
                Location::Element(i),
                format!(
                    "element '{}' entry {i} does not match its declaration",
                    def.name
                ),
            ));
        }
        scalars.extend_from_slice(&row.scalars);
        for (list, values) in lists.iter_mut().zip(row.lists) {
            list.values.extend_from_slice(&values);
            list.offsets.push(list.values.len());
        }
    }
    Ok(PlyElement {
        name: def.name.clone(),
        count: def.count,
        properties,
        scalars,
        lists,
    })
}

/// The crate's error text without its own "Line N:" prefix (we report the
/// location ourselves) and on one line.
fn crate_error(path: &Path, e: &PlyParseError, fallback: Location) -> CloudError {
    let text = e.to_string();
    let text = match (e.line(), text.split_once(": ")) {
        (Some(_), Some((prefix, rest))) if prefix.starts_with("Line ") => rest.to_owned(),
        _ => text,
    };
    let location = match (fallback, e.line()) {
        (Location::Line(_), Some(l)) => Location::Line(l),
        (l, _) => l,
    };
    let message = text
        .split(['\n', '\t'])
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join("; ");
    CloudError::parse(path, location, message)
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

// ---------------------------------------------------------------- writing

struct VertexOut {
    p: Point3<f32>,
    n: Option<Vector3<f32>>,
    c: Option<[u8; 3]>,
}

impl PropertyAccess for VertexOut {
    fn new() -> Self {
        VertexOut {
            p: Point3::origin(),
            n: None,
            c: None,
        }
    }

    fn get_float(&self, name: &str) -> Option<f32> {
        match name {
            "x" => Some(self.p.x),
            "y" => Some(self.p.y),
            "z" => Some(self.p.z),
            "nx" => self.n.map(|n| n.x),
            "ny" => self.n.map(|n| n.y),
            "nz" => self.n.map(|n| n.z),
            _ => None,
        }
    }

    fn get_uchar(&self, name: &str) -> Option<u8> {
        match name {
            "red" => self.c.map(|c| c[0]),
            "green" => self.c.map(|c| c[1]),
            "blue" => self.c.map(|c| c[2]),
            _ => None,
        }
    }
}

struct FaceOut([u32; 3]);

impl PropertyAccess for FaceOut {
    fn new() -> Self {
        FaceOut([0; 3])
    }

    fn get_list_uint(&self, name: &str) -> Option<&[u32]> {
        (name == "vertex_indices").then_some(&self.0[..])
    }
}

fn add_property(def: &mut ElementDef, name: &str, data_type: PropertyType) {
    def.properties.insert(
        name.to_owned(),
        PropertyDef::new(name.to_owned(), data_type),
    );
}

fn vertex_def(count: usize, normals: bool, colors: bool) -> ElementDef {
    let mut def = ElementDef::new("vertex".to_owned());
    def.count = count;
    let float = || PropertyType::Scalar(ScalarType::Float);
    for n in ["x", "y", "z"] {
        add_property(&mut def, n, float());
    }
    if normals {
        for n in ["nx", "ny", "nz"] {
            add_property(&mut def, n, float());
        }
    }
    if colors {
        for n in ["red", "green", "blue"] {
            add_property(&mut def, n, PropertyType::Scalar(ScalarType::UChar));
        }
    }
    def
}

fn header_of(encoding: PlyEncoding, elements: Vec<ElementDef>) -> plyrs::Header {
    let mut header = plyrs::Header::new();
    header.encoding = match encoding {
        PlyEncoding::Ascii => plyrs::Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => plyrs::Encoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian => plyrs::Encoding::BinaryBigEndian,
    };
    header.comments.push("written by transsc-cloud".to_owned());
    for e in elements {
        header.elements.insert(e.name.clone(), e);
    }
    header
}
