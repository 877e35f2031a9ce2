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
//! Zero bytes after the points of a `binary` body are PCL's padding (its writer
//! pads to a page) and are ignored; any other bytes there, a whole point or
//! more, are an error, since they mean WIDTH and POINTS were set too low.
//! Bytes after the LZF block of `binary_compressed` are ignored.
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

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

mod decode;

use super::ply::color_to_u8;
use super::{read_bytes, write_file_atomically};
use crate::error::{CloudError, Result};
use crate::point_cloud::{Color, PointCloud};

/// The `DATA` encoding of a PCD body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PcdData {
    /// `DATA ascii`: one text line per point.
    Ascii,
    /// `DATA binary`: packed binary records, one per point.
    Binary,
    /// `DATA binary_compressed`: LZF-compressed, field by field.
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
    /// `I`: signed integer.
    Signed,
    /// `U`: unsigned integer.
    Unsigned,
    /// `F`: floating point.
    Float,
}

#[derive(Debug, Clone, PartialEq, Eq)]
/// One `FIELDS` entry of a PCD header, with its `SIZE`, `TYPE` and `COUNT`.
pub struct PcdField {
    /// Field name (`x`, `normal_x`, `rgb`, ...).
    pub name: String,
    /// Bytes per value: 1, 2, 4 or 8.
    pub size: usize,
    /// Value type.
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
    /// `VERSION` as written (e.g. `0.7`).
    pub version: String,
    /// The fields, in record order.
    pub fields: Vec<PcdField>,
    /// `WIDTH`: points per row.
    pub width: usize,
    /// `HEIGHT`: rows; 1 for an unorganized cloud.
    pub height: usize,
    /// Sensor origin and orientation as written: `tx ty tz qw qx qy qz`.
    /// Not applied to the points (PCL and Open3D do not either).
    pub viewpoint: [f64; 7],
    /// `POINTS`: total point count.
    pub points: usize,
    /// Encoding of the body.
    pub data: PcdData,
}

impl PcdHeader {
    /// The field called `name`, if any.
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
    /// `WIDTH`: points per row.
    pub width: usize,
    /// `HEIGHT`: rows; 1 for an unorganized cloud.
    pub height: usize,
    /// `VIEWPOINT`: `tx ty tz qw qx qy qz`, metres.
    pub viewpoint: [f64; 7],
}

impl PcdLayout {
    /// `0 0 0 1 0 0 0`: no translation, identity rotation.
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
    /// The parsed header.
    pub header: PcdHeader,
    /// Every point, in file order.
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

    /// The file's width, height and viewpoint, to write it back alike.
    pub fn layout(&self) -> PcdLayout {
        PcdLayout {
            width: self.header.width,
            height: self.header.height,
            viewpoint: self.header.viewpoint,
        }
    }
}

/// Reads a PCD file (any `DATA` encoding); non-finite points are kept.
pub fn read_pcd(path: &Path) -> Result<PcdFile> {
    parse_pcd(&read_bytes(path)?, path)
}

/// Decodes a PCD file held in memory; `path` is only used in errors.
pub fn parse_pcd(bytes: &[u8], path: &Path) -> Result<PcdFile> {
    let (header, cloud) = decode::decode(bytes, path)?;
    Ok(PcdFile { header, cloud })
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
