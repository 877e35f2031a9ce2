//! PCD (Point Cloud Library format), VERSION .5 to 0.7: `DATA ascii`, `binary`
//! and `binary_compressed`, read and write. No licensed crate exists, so this
//! is our own reader and writer, following PCL's `pcd_io.cpp` conventions.
//!
//! Header: `#` comment lines; `VERSION`; `FIELDS` (or the old `COLUMNS`);
//! `SIZE`; `TYPE` (`I`, `U`, `F`); `COUNT` (optional, default 1 each);
//! `WIDTH`, `HEIGHT` (default 1), `POINTS` (default `WIDTH × HEIGHT`, and must
//! equal it); `VIEWPOINT` (optional, default `0 0 0 1 0 0 0`); `DATA` ends the
//! header. Binary data is little-endian (PCL writes host order, which is
//! little-endian on every platform it supports).
//!
//! Fields used: `x y z` (required; any numeric type, `COUNT 1`),
//! `normal_x normal_y normal_z` (when all three are present), and `rgb` or
//! `rgba` (4 bytes packed `0xAARRGGBB`, whether `TYPE F` as PCL's
//! `PointXYZRGB` writes it or `TYPE U`; alpha ignored). Any other field, of any
//! size and count, is skipped. A file without `x y z` (e.g. an image-only
//! `rgba` cloud) is `Unsupported`, naming the missing fields.
//!
//! `binary_compressed` is a u32 compressed size, a u32 uncompressed size, then
//! one LZF block holding the fields one after another (structure of arrays).
//! Bytes after the data (after the points of a `binary` body, after the LZF
//! block) are ignored, as PCL does: real files carry such padding.
//!
//! ASCII `rgb`: PCL writes a float-packed `rgb` as its `uint32` bit pattern in
//! decimal, because the float value may be NaN; older writers printed the
//! float. An integer token is therefore read as the bit pattern, any other
//! token as a float whose bits are the colour.
//!
//! The writer emits `x y z` (`F 4`), `normal_x normal_y normal_z` (`F 4`) when
//! the cloud has normals, and `rgb` (`F 4`, packed `0x00RRGGBB`, PCL/Open3D
//! style) when it has colours. Floats are printed in shortest round-trip form,
//! so all three encodings read back bit-identical (NaN as `nan`).

use std::io::{self, Write};
use std::path::Path;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::ply::color_to_u8;
use super::{read_bytes, write_file_atomically};
use crate::error::{CloudError, Location, Result};
use crate::point_cloud::{Color, PointCloud};

/// The `DATA` encoding of a PCD body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PcdData {
    Ascii,
    Binary,
    BinaryCompressed,
}

impl PcdData {
    fn keyword(self) -> &'static str {
        match self {
            PcdData::Ascii => "ascii",
            PcdData::Binary => "binary",
            PcdData::BinaryCompressed => "binary_compressed",
        }
    }
}

/// A field's `TYPE`: `I` signed integer, `U` unsigned integer, `F` float.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PcdType {
    Signed,
    Unsigned,
    Float,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PcdField {
    pub name: String,
    /// Bytes per value: 1, 2, 4 or 8.
    pub size: usize,
    pub kind: PcdType,
    /// Values per point.
    pub count: usize,
}

impl PcdField {
    fn bytes(&self) -> usize {
        self.size * self.count
    }
}

/// A parsed PCD header.
#[derive(Debug, Clone, PartialEq)]
pub struct PcdHeader {
    pub version: String,
    pub fields: Vec<PcdField>,
    pub width: usize,
    pub height: usize,
    /// Sensor origin and orientation as written: `tx ty tz qw qx qy qz`.
    /// Not applied to the points (PCL and Open3D do not either).
    pub viewpoint: [f64; 7],
    pub points: usize,
    pub data: PcdData,
}

impl PcdHeader {
    pub fn field(&self, name: &str) -> Option<&PcdField> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// Bytes per point in a `binary` body.
    pub fn point_step(&self) -> usize {
        self.fields.iter().map(PcdField::bytes).sum()
    }

    /// An organized cloud is an image of `width × height` points, row-major.
    pub fn is_organized(&self) -> bool {
        self.height > 1
    }

    /// The viewpoint as a rigid transform, normalising the quaternion; `None`
    /// if the quaternion is zero or not finite.
    pub fn sensor_pose(&self) -> Option<Isometry3<f64>> {
        let [tx, ty, tz, qw, qx, qy, qz] = self.viewpoint;
        let q = Quaternion::new(qw, qx, qy, qz);
        let norm = q.norm();
        if !(norm.is_finite() && norm > 0.0 && [tx, ty, tz].iter().all(|t| t.is_finite())) {
            return None;
        }
        Some(Isometry3::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::new_normalize(q),
        ))
    }
}

/// Width, height and viewpoint for writing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PcdLayout {
    pub width: usize,
    pub height: usize,
    pub viewpoint: [f64; 7],
}

impl PcdLayout {
    pub const IDENTITY_VIEWPOINT: [f64; 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];

    /// One row of `n` points, identity viewpoint.
    pub fn unorganized(n: usize) -> Self {
        PcdLayout {
            width: n,
            height: 1,
            viewpoint: Self::IDENTITY_VIEWPOINT,
        }
    }
}

/// A whole PCD file: its header and every point in file order (row-major for
/// organized clouds), NaN points included.
#[derive(Debug, Clone, PartialEq)]
pub struct PcdFile {
    pub header: PcdHeader,
    pub cloud: PointCloud,
}

impl PcdFile {
    /// Points with a NaN or infinite coordinate (missing depth in organized clouds).
    pub fn non_finite_count(&self) -> usize {
        let finite = |p: &Point3<f32>| p.iter().all(|c| c.is_finite());
        self.cloud.points().iter().filter(|p| !finite(p)).count()
    }

    /// The finite points and how many were dropped.
    pub fn into_finite(self) -> (PointCloud, usize) {
        let mut cloud = self.cloud;
        let dropped = cloud.remove_non_finite();
        (cloud, dropped)
    }

    pub fn layout(&self) -> PcdLayout {
        PcdLayout {
            width: self.header.width,
            height: self.header.height,
            viewpoint: self.header.viewpoint,
        }
    }
}

pub fn read_pcd(path: &Path) -> Result<PcdFile> {
    parse_pcd(&read_bytes(path)?, path)
}

/// Decodes a PCD file held in memory; `path` is only used in errors.
pub fn parse_pcd(bytes: &[u8], path: &Path) -> Result<PcdFile> {
    let (header, body_start, header_lines) = parse_header(bytes, path)?;
    let body = bytes.get(body_start..).unwrap_or(&[]);
    let roles = Roles::find(&header, path)?;
    let cols = match header.data {
        PcdData::Ascii => decode_ascii(&header, &roles, body, header_lines, path)?,
        PcdData::Binary => {
            let need = data_len(&header, path)?;
            if body.len() < need {
                return Err(CloudError::parse(
                    path,
                    Location::Byte(body_start as u64),
                    format!(
                        "binary body has {} bytes; {} points of {} bytes need {need}",
                        body.len(),
                        header.points,
                        header.point_step()
                    ),
                ));
            }
            decode_binary(&header, &roles, &Layout::rows(&header), body)
        }
        PcdData::BinaryCompressed => {
            let data = decompress(&header, body, body_start, path)?;
            decode_binary(&header, &roles, &Layout::columns(&header), &data)
        }
    };
    Ok(PcdFile {
        header,
        cloud: cols.into_cloud()?,
    })
}

/// Writes an unorganized PCD (`WIDTH n HEIGHT 1`, identity viewpoint).
pub fn write_pcd(path: &Path, cloud: &PointCloud, data: PcdData) -> Result<()> {
    write_pcd_with_layout(path, cloud, data, &PcdLayout::unorganized(cloud.len()))
}

/// Writes `cloud` with the given width, height and viewpoint (e.g. to keep an
/// organized cloud organized); `width × height` must equal the point count.
pub fn write_pcd_with_layout(
    path: &Path,
    cloud: &PointCloud,
    data: PcdData,
    layout: &PcdLayout,
) -> Result<()> {
    if layout.width.checked_mul(layout.height) != Some(cloud.len()) {
        return Err(CloudError::invalid(
            "layout",
            format!(
                "width {} × height {} does not equal the {} points of the cloud",
                layout.width,
                layout.height,
                cloud.len()
            ),
        ));
    }
    write_file_atomically(path, |w| write_pcd_to(w, cloud, data, layout))
}

/// The body of [`write_pcd_with_layout`], for any writer.
pub fn write_pcd_to(
    out: &mut dyn Write,
    cloud: &PointCloud,
    data: PcdData,
    layout: &PcdLayout,
) -> io::Result<()> {
    let columns = write_columns(cloud);
    let names: Vec<&str> = columns.iter().map(|c| c.0).collect();
    let ones = |v: &str| vec![v; names.len()].join(" ");
    let viewpoint: Vec<String> = layout.viewpoint.iter().map(|v| v.to_string()).collect();
    write!(
        out,
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {}\nSIZE {}\n\
         TYPE {}\nCOUNT {}\nWIDTH {}\nHEIGHT {}\nVIEWPOINT {}\nPOINTS {}\nDATA {}\n",
        names.join(" "),
        ones("4"),
        ones("F"),
        ones("1"),
        layout.width,
        layout.height,
        viewpoint.join(" "),
        cloud.len(),
        data.keyword()
    )?;
    let n = cloud.len();
    match data {
        PcdData::Ascii => {
            let mut line = String::new();
            for i in 0..n {
                line.clear();
                for (k, (name, col)) in columns.iter().enumerate() {
                    if k > 0 {
                        line.push(' ');
                    }
                    let v = col[i];
                    if name.starts_with("rgb") {
                        line.push_str(&v.to_bits().to_string());
                    } else if v.is_nan() {
                        line.push_str("nan");
                    } else {
                        line.push_str(&v.to_string());
                    }
                }
                line.push('\n');
                out.write_all(line.as_bytes())?;
            }
        }
        PcdData::Binary => {
            let mut buf = Vec::with_capacity(n * columns.len() * 4);
            for i in 0..n {
                for (_, col) in &columns {
                    buf.extend_from_slice(&col[i].to_le_bytes());
                }
            }
            out.write_all(&buf)?;
        }
        PcdData::BinaryCompressed => {
            let mut soa = Vec::with_capacity(n * columns.len() * 4);
            for (_, col) in &columns {
                for v in col {
                    soa.extend_from_slice(&v.to_le_bytes());
                }
            }
            let packed = lzf_compress(&soa);
            let size = |len: usize| {
                u32::try_from(len).map_err(|_| {
                    io::Error::new(
                        io::ErrorKind::InvalidInput,
                        "cloud too large for binary_compressed (over 4 GiB)",
                    )
                })
            };
            out.write_all(&size(packed.len())?.to_le_bytes())?;
            out.write_all(&size(soa.len())?.to_le_bytes())?;
            out.write_all(&packed)?;
        }
    }
    out.flush()
}

/// LZF-compresses `data`. The `lzf` crate refuses input it cannot shrink, so
/// that case falls back to a stream of literal runs, which is valid LZF.
fn lzf_compress(data: &[u8]) -> Vec<u8> {
    if let Ok(c) = lzf::compress(data) {
        return c;
    }
    let mut out = Vec::with_capacity(data.len() + data.len() / 32 + 1);
    for run in data.chunks(32) {
        out.push((run.len() - 1) as u8);
        out.extend_from_slice(run);
    }
    out
}

/// The written fields and their values as `f32` (colours as packed bits).
fn write_columns(cloud: &PointCloud) -> Vec<(&'static str, Vec<f32>)> {
    let p = cloud.points();
    let mut cols = vec![
        ("x", p.iter().map(|p| p.x).collect()),
        ("y", p.iter().map(|p| p.y).collect()),
        ("z", p.iter().map(|p| p.z).collect()),
    ];
    if let Some(n) = cloud.normals() {
        cols.push(("normal_x", n.iter().map(|n| n.x).collect()));
        cols.push(("normal_y", n.iter().map(|n| n.y).collect()));
        cols.push(("normal_z", n.iter().map(|n| n.z).collect()));
    }
    if let Some(c) = cloud.colors() {
        let pack = |c: &Color| {
            let [r, g, b] = c.map(|v| u32::from(color_to_u8(v)));
            f32::from_bits((r << 16) | (g << 8) | b)
        };
        cols.push(("rgb", c.iter().map(pack).collect()));
    }
    cols
}

// ---------------------------------------------------------------- header

/// Parses the header; returns it, the byte offset of the body and the number
/// of header lines (for ascii line numbers).
fn parse_header(bytes: &[u8], path: &Path) -> Result<(PcdHeader, usize, usize)> {
    let mut version = String::new();
    let mut fields: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut types: Option<Vec<PcdType>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let (mut width, mut height, mut points) = (None, None, None);
    let mut viewpoint = PcdLayout::IDENTITY_VIEWPOINT;
    let mut pos = 0;
    let mut line_no = 0;
    let data = loop {
        if pos >= bytes.len() {
            return Err(CloudError::parse(
                path,
                Location::Line(line_no.max(1)),
                "header ended without a DATA line",
            ));
        }
        line_no += 1;
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| pos + i);
        let raw = &bytes[pos..end];
        pos = (end + 1).min(bytes.len());
        let at = Location::Line(line_no);
        let line = std::str::from_utf8(raw)
            .map_err(|_| CloudError::parse(path, at, "header line is not text"))?;
        let mut tokens = line.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        if keyword.starts_with('#') {
            continue;
        }
        let rest: Vec<&str> = tokens.collect();
        match keyword {
            "VERSION" => version = rest.join(" "),
            "FIELDS" | "COLUMNS" => fields = Some(rest.iter().map(|s| s.to_string()).collect()),
            "SIZE" => sizes = Some(numbers(&rest, keyword, at, path)?),
            "COUNT" => counts = Some(numbers(&rest, keyword, at, path)?),
            "TYPE" => {
                let parse = |t: &&str| match *t {
                    "I" => Ok(PcdType::Signed),
                    "U" => Ok(PcdType::Unsigned),
                    "F" => Ok(PcdType::Float),
                    other => Err(CloudError::parse(
                        path,
                        at,
                        format!("TYPE {other:?} is not I, U or F"),
                    )),
                };
                types = Some(rest.iter().map(parse).collect::<Result<_>>()?);
            }
            "WIDTH" => width = Some(single(&rest, keyword, at, path)?),
            "HEIGHT" => height = Some(single(&rest, keyword, at, path)?),
            "POINTS" => points = Some(single(&rest, keyword, at, path)?),
            "VIEWPOINT" => {
                let v: Vec<f64> = rest
                    .iter()
                    .map(|t| t.parse::<f64>())
                    .collect::<std::result::Result<_, _>>()
                    .ok()
                    .filter(|v: &Vec<f64>| v.len() == 7)
                    .ok_or_else(|| {
                        CloudError::parse(
                            path,
                            at,
                            "VIEWPOINT needs 7 numbers: tx ty tz qw qx qy qz",
                        )
                    })?;
                viewpoint.copy_from_slice(&v);
            }
            "DATA" => {
                break match rest.first().copied() {
                    Some("ascii") => PcdData::Ascii,
                    Some("binary") => PcdData::Binary,
                    Some("binary_compressed") => PcdData::BinaryCompressed,
                    other => {
                        return Err(CloudError::parse(
                            path,
                            at,
                            format!(
                                "DATA {:?} is not ascii, binary or binary_compressed",
                                other.unwrap_or("")
                            ),
                        ));
                    }
                };
            }
            other => {
                return Err(CloudError::parse(
                    path,
                    at,
                    format!("unknown header keyword {other:?}"),
                ));
            }
        }
    };
    let at = Location::Line(line_no);
    let names = fields
        .filter(|f| !f.is_empty())
        .ok_or_else(|| CloudError::parse(path, at, "header has no FIELDS"))?;
    let n = names.len();
    let check_len = |what: &str, len: Option<usize>| match len {
        Some(l) if l == n => Ok(()),
        Some(l) => Err(CloudError::parse(
            path,
            at,
            format!("{what} has {l} entries but FIELDS has {n}"),
        )),
        None => Err(CloudError::parse(path, at, format!("header has no {what}"))),
    };
    check_len("SIZE", sizes.as_ref().map(Vec::len))?;
    check_len("TYPE", types.as_ref().map(Vec::len))?;
    let counts = counts.unwrap_or_else(|| vec![1; n]);
    check_len("COUNT", Some(counts.len()))?;
    let mut out_fields = Vec::with_capacity(n);
    for (((name, size), kind), count) in names
        .into_iter()
        .zip(sizes.unwrap_or_default())
        .zip(types.unwrap_or_default())
        .zip(counts)
    {
        let ok_size = match kind {
            PcdType::Float => matches!(size, 4 | 8),
            _ => matches!(size, 1 | 2 | 4 | 8),
        };
        if !ok_size {
            return Err(CloudError::Unsupported {
                path: path.to_path_buf(),
                message: format!("field {name} has TYPE {kind:?} with SIZE {size}"),
            });
        }
        if count == 0 {
            return Err(CloudError::parse(
                path,
                at,
                format!("field {name} has COUNT 0"),
            ));
        }
        out_fields.push(PcdField {
            name,
            size,
            kind,
            count,
        });
    }
    let (width, height, points) = match (width, height.unwrap_or(1), points) {
        (Some(w), h, p) => (w, h, p.or(w.checked_mul(h))),
        (None, 1, Some(p)) => (p, 1, Some(p)),
        _ => return Err(CloudError::parse(path, at, "header has no WIDTH")),
    };
    let points = points
        .filter(|&p| width.checked_mul(height) == Some(p))
        .ok_or_else(|| {
            CloudError::parse(
                path,
                at,
                format!("WIDTH {width} × HEIGHT {height} does not equal POINTS {points:?}"),
            )
        })?;
    let header = PcdHeader {
        version,
        fields: out_fields,
        width,
        height,
        viewpoint,
        points,
        data,
    };
    Ok((header, pos, line_no))
}

fn numbers(tokens: &[&str], keyword: &str, at: Location, path: &Path) -> Result<Vec<usize>> {
    tokens
        .iter()
        .map(|t| {
            t.parse::<usize>().map_err(|_| {
                CloudError::parse(path, at, format!("{keyword} value {t:?} is not a count"))
            })
        })
        .collect()
}

fn single(tokens: &[&str], keyword: &str, at: Location, path: &Path) -> Result<usize> {
    match numbers(tokens, keyword, at, path)?.as_slice() {
        [v] => Ok(*v),
        _ => Err(CloudError::parse(
            path,
            at,
            format!("{keyword} needs exactly one number"),
        )),
    }
}

fn data_len(header: &PcdHeader, path: &Path) -> Result<usize> {
    header
        .points
        .checked_mul(header.point_step())
        .ok_or_else(|| CloudError::parse(path, Location::File, "POINTS × point size overflows"))
}

// ---------------------------------------------------------------- body

/// Indices of the fields we interpret.
struct Roles {
    xyz: [usize; 3],
    normals: Option<[usize; 3]>,
    rgb: Option<usize>,
}

impl Roles {
    fn find(header: &PcdHeader, path: &Path) -> Result<Roles> {
        let index = |name: &str| header.fields.iter().position(|f| f.name == name);
        let triple = |names: [&str; 3]| -> Option<[usize; 3]> {
            Some([index(names[0])?, index(names[1])?, index(names[2])?])
        };
        let unsupported = |message: String| CloudError::Unsupported {
            path: path.to_path_buf(),
            message,
        };
        let xyz = triple(["x", "y", "z"]).ok_or_else(|| {
            let missing: Vec<&str> = ["x", "y", "z"]
                .into_iter()
                .filter(|n| index(n).is_none())
                .collect();
            let present: Vec<&str> = header.fields.iter().map(|f| f.name.as_str()).collect();
            unsupported(format!(
                "no {} field{} (fields: {}); a point cloud needs x, y and z",
                missing.join(", "),
                if missing.len() > 1 { "s" } else { "" },
                present.join(" ")
            ))
        })?;
        let normals = triple(["normal_x", "normal_y", "normal_z"]);
        for &i in xyz.iter().chain(normals.iter().flatten()) {
            let f = &header.fields[i];
            if f.count != 1 {
                return Err(unsupported(format!(
                    "field {} has COUNT {}; expected 1",
                    f.name, f.count
                )));
            }
        }
        let rgb = index("rgb").or_else(|| index("rgba"));
        if let Some(i) = rgb {
            let f = &header.fields[i];
            if f.size != 4 || f.count != 1 {
                return Err(unsupported(format!(
                    "colour field {} has SIZE {} COUNT {}; expected a packed SIZE 4 COUNT 1",
                    f.name, f.size, f.count
                )));
            }
        }
        Ok(Roles { xyz, normals, rgb })
    }
}

/// Decoded columns before assembly into a [`PointCloud`].
struct Columns {
    points: Vec<Point3<f32>>,
    normals: Option<Vec<Vector3<f32>>>,
    colors: Option<Vec<Color>>,
}

impl Columns {
    fn with_capacity(n: usize, roles: &Roles) -> Self {
        Columns {
            points: Vec::with_capacity(n),
            normals: roles.normals.map(|_| Vec::with_capacity(n)),
            colors: roles.rgb.map(|_| Vec::with_capacity(n)),
        }
    }

    fn into_cloud(self) -> Result<PointCloud> {
        let mut cloud = PointCloud::new(self.points);
        if let Some(n) = self.normals {
            cloud = cloud.with_normals(n)?;
        }
        if let Some(c) = self.colors {
            cloud = cloud.with_colors(c)?;
        }
        Ok(cloud)
    }
}

fn unpack_rgb(bits: u32) -> Color {
    [(bits >> 16) & 0xff, (bits >> 8) & 0xff, bits & 0xff].map(|c| c as f32 / 255.0)
}

/// Where value `c` of field `f` of point `i` lies in a decoded binary body.
enum Layout {
    /// `binary`: point after point.
    Rows { step: usize, offsets: Vec<usize> },
    /// `binary_compressed`: field after field.
    Columns { starts: Vec<usize> },
}

impl Layout {
    fn rows(h: &PcdHeader) -> Layout {
        Layout::Rows {
            step: h.point_step(),
            offsets: prefix_sums(h.fields.iter().map(PcdField::bytes)),
        }
    }

    fn columns(h: &PcdHeader) -> Layout {
        Layout::Columns {
            starts: prefix_sums(h.fields.iter().map(|f| f.bytes() * h.points)),
        }
    }

    fn offset(&self, fields: &[PcdField], i: usize, f: usize) -> usize {
        match self {
            Layout::Rows { step, offsets } => i * step + offsets[f],
            Layout::Columns { starts } => starts[f] + i * fields[f].bytes(),
        }
    }
}

fn prefix_sums(sizes: impl Iterator<Item = usize>) -> Vec<usize> {
    sizes
        .scan(0, |acc, s| {
            let start = *acc;
            *acc += s;
            Some(start)
        })
        .collect()
}

/// Decodes points from a body already checked to hold `points × step` bytes.
fn decode_binary(h: &PcdHeader, roles: &Roles, layout: &Layout, body: &[u8]) -> Columns {
    let mut cols = Columns::with_capacity(h.points, roles);
    let value = |i: usize, f: usize| {
        let field = &h.fields[f];
        let at = layout.offset(&h.fields, i, f);
        binary_value(field, &body[at..at + field.size])
    };
    for i in 0..h.points {
        let [x, y, z] = roles.xyz.map(|f| value(i, f) as f32);
        cols.points.push(Point3::new(x, y, z));
        if let (Some(n), Some(fs)) = (cols.normals.as_mut(), roles.normals) {
            let [a, b, c] = fs.map(|f| value(i, f) as f32);
            n.push(Vector3::new(a, b, c));
        }
        if let (Some(c), Some(f)) = (cols.colors.as_mut(), roles.rgb) {
            let at = layout.offset(&h.fields, i, f);
            let bits = u32::from_le_bytes([body[at], body[at + 1], body[at + 2], body[at + 3]]);
            c.push(unpack_rgb(bits));
        }
    }
    cols
}

fn binary_value(field: &PcdField, b: &[u8]) -> f64 {
    let mut le = [0u8; 8];
    le[..b.len()].copy_from_slice(b);
    let u = u64::from_le_bytes(le);
    match (field.kind, field.size) {
        (PcdType::Float, 4) => f64::from(f32::from_bits(u as u32)),
        (PcdType::Float, _) => f64::from_bits(u),
        (PcdType::Unsigned, _) => u as f64,
        (PcdType::Signed, 1) => f64::from(u as u8 as i8),
        (PcdType::Signed, 2) => f64::from(u as u16 as i16),
        (PcdType::Signed, 4) => f64::from(u as u32 as i32),
        (PcdType::Signed, _) => u as i64 as f64,
    }
}

fn decompress(h: &PcdHeader, body: &[u8], body_start: usize, path: &Path) -> Result<Vec<u8>> {
    let err = |offset: usize, message: String| {
        CloudError::parse(path, Location::Byte((body_start + offset) as u64), message)
    };
    let word = |at: usize| -> Option<usize> {
        let b = body.get(at..at + 4)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    };
    let (Some(packed), Some(unpacked)) = (word(0), word(4)) else {
        return Err(err(
            0,
            "binary_compressed body lacks its two size words".into(),
        ));
    };
    let need = data_len(h, path)?;
    if unpacked != need {
        return Err(err(
            4,
            format!(
                "uncompressed size is {unpacked} bytes but POINTS {} × point size {} = {need}",
                h.points,
                h.point_step()
            ),
        ));
    }
    let block = body.get(8..8 + packed).ok_or_else(|| {
        err(
            0,
            format!(
                "compressed block of {packed} bytes but only {} follow",
                body.len().saturating_sub(8)
            ),
        )
    })?;
    if need == 0 {
        return Ok(Vec::new());
    }
    // One LZF back-reference (3 bytes) expands to at most 264 bytes; a larger
    // claim is corrupt, and believing it would allocate without bound.
    if packed.checked_mul(88).is_some_and(|most| need > most) {
        return Err(err(
            4,
            format!("{packed} compressed bytes cannot expand to {need}"),
        ));
    }
    match lzf::decompress(block, need) {
        Ok(data) if data.len() == need => Ok(data),
        Ok(data) => Err(err(
            8,
            format!("LZF block expands to {} bytes, expected {need}", data.len()),
        )),
        Err(e) => Err(err(8, format!("LZF block is corrupt: {e}"))),
    }
}

fn decode_ascii(
    h: &PcdHeader,
    roles: &Roles,
    body: &[u8],
    header_lines: usize,
    path: &Path,
) -> Result<Columns> {
    let starts = prefix_sums(h.fields.iter().map(|f| f.count));
    let total: usize = h.fields.iter().map(|f| f.count).sum();
    let mut cols = Columns::with_capacity(h.points.min(body.len() / 2), roles);
    let mut line_no = header_lines;
    let mut last_data_line = header_lines;
    let mut tokens = Vec::with_capacity(total);
    for raw in body.split(|&b| b == b'\n') {
        if cols.points.len() == h.points {
            break;
        }
        line_no += 1;
        let at = Location::Line(line_no);
        let line = std::str::from_utf8(raw)
            .map_err(|_| CloudError::parse(path, at, "data line is not text"))?;
        tokens.clear();
        tokens.extend(line.split_whitespace());
        if tokens.is_empty() {
            continue;
        }
        last_data_line = line_no;
        if tokens.len() != total {
            return Err(CloudError::parse(
                path,
                at,
                format!("expected {total} values per point, found {}", tokens.len()),
            ));
        }
        for (f, field) in h.fields.iter().enumerate() {
            for t in &tokens[starts[f]..starts[f] + field.count] {
                ascii_value(field, t).map_err(|m| CloudError::parse(path, at, m))?;
            }
        }
        let value = |f: usize| ascii_value(&h.fields[f], tokens[starts[f]]).unwrap_or(f64::NAN);
        let [x, y, z] = roles.xyz.map(|f| value(f) as f32);
        cols.points.push(Point3::new(x, y, z));
        if let (Some(n), Some(fs)) = (cols.normals.as_mut(), roles.normals) {
            let [a, b, c] = fs.map(|f| value(f) as f32);
            n.push(Vector3::new(a, b, c));
        }
        if let (Some(c), Some(f)) = (cols.colors.as_mut(), roles.rgb) {
            let bits = ascii_rgb_bits(&h.fields[f], tokens[starts[f]])
                .ok_or_else(|| CloudError::parse(path, at, "bad packed colour"))?;
            c.push(unpack_rgb(bits));
        }
    }
    if cols.points.len() != h.points {
        return Err(CloudError::parse(
            path,
            Location::Line(last_data_line.max(header_lines + 1)),
            format!(
                "header declares {} points but the data has {} (it ends after line \
                 {last_data_line})",
                h.points,
                cols.points.len()
            ),
        ));
    }
    Ok(cols)
}

/// One ascii value of `field`, checked against its type and size.
fn ascii_value(field: &PcdField, token: &str) -> std::result::Result<f64, String> {
    let bad = || {
        format!(
            "field {}: {token:?} is not a {:?} value of {} bytes",
            field.name, field.kind, field.size
        )
    };
    let bits = 8 * field.size as u32;
    match field.kind {
        // Parsing F 4 as f32 directly avoids double rounding through f64.
        PcdType::Float if field.size == 4 => token.parse::<f32>().map(f64::from).map_err(|_| bad()),
        PcdType::Float => token.parse::<f64>().map_err(|_| bad()),
        PcdType::Unsigned => match token.parse::<u64>() {
            Ok(v) if bits == 64 || v >> bits == 0 => Ok(v as f64),
            _ => Err(bad()),
        },
        PcdType::Signed => match token.parse::<i64>() {
            Ok(v) if bits == 64 || (v >> (bits - 1) == 0 || v >> (bits - 1) == -1) => Ok(v as f64),
            _ => Err(bad()),
        },
    }
}

fn ascii_rgb_bits(field: &PcdField, token: &str) -> Option<u32> {
    if let Ok(v) = token.parse::<u32>() {
        return Some(v);
    }
    match field.kind {
        PcdType::Float => token.parse::<f32>().ok().map(f32::to_bits),
        PcdType::Signed => token.parse::<i32>().ok().map(|v| v as u32),
        PcdType::Unsigned => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lzf_fallback_is_valid_lzf_for_incompressible_data() {
        let mut state = 0x9e3779b97f4a7c15u64;
        let data: Vec<u8> = (0..1000)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state as u8
            })
            .collect();
        assert!(
            lzf::compress(&data).is_err(),
            "test data should be incompressible"
        );
        let packed = lzf_compress(&data);
        assert_eq!(lzf::decompress(&packed, data.len()).unwrap(), data);
    }

    #[test]
    fn sensor_pose_normalises_and_rejects_zero_quaternion() {
        let mut h = PcdHeader {
            version: "0.7".into(),
            fields: vec![],
            width: 0,
            height: 1,
            viewpoint: [1.0, 2.0, 3.0, 0.0, 2.0, 0.0, 0.0],
            points: 0,
            data: PcdData::Ascii,
        };
        let pose = h.sensor_pose().unwrap();
        let p = pose * nalgebra::Point3::new(0.0, 1.0, 0.0);
        // 180° about x maps +y to -y.
        assert!((p - nalgebra::Point3::new(1.0, 1.0, 3.0)).norm() < 1e-12);
        h.viewpoint = [0.0; 7];
        assert!(h.sensor_pose().is_none());
    }
}
