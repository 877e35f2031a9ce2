//! `sensor_msgs/msg/PointCloud2`: the message, its CDR (de)serialisation, and conversion to
//! and from [`PointCloud`].
//!
//! The point blob is read through the message's own layout: `fields` (name, byte offset in a
//! point, datatype, count), `point_step` (bytes per point, padding included), `row_step`
//! (bytes per row, padding included) and `is_bigendian` (byte order of the blob, independent
//! of the CDR encapsulation's). Organised clouds (`height > 1`, image-like, from depth
//! cameras) are read row by row.

use nalgebra::{Point3, Vector3};

use super::cdr::{CdrEndianness, CdrError, CdrReader, CdrResult, CdrWriter};
use crate::error::{CloudError, Result};
use crate::point_cloud::{Color, PointCloud};

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch of the recording's
/// clock (Unix time for the system clock).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
pub struct Ros2Time {
    /// Whole seconds since the epoch.
    pub sec: i32,
    /// In `[0, 1e9)` for a well-formed stamp.
    pub nanosec: u32,
}

impl Ros2Time {
    /// The stamp of `nanos` nanoseconds; an error past the year 2038 (`sec` is an `i32`).
    pub fn from_nanos(nanos: u64) -> Result<Ros2Time> {
        let sec = i32::try_from(nanos / 1_000_000_000).map_err(|_| {
            CloudError::invalid(
                "stamp",
                format!("{nanos} ns is past the range of builtin_interfaces/Time (i32 seconds)"),
            )
        })?;
        Ok(Ros2Time {
            sec,
            nanosec: (nanos % 1_000_000_000) as u32,
        })
    }

    /// Nanoseconds since the epoch (MCAP's log time); `None` before it.
    pub fn as_nanos(&self) -> Option<u64> {
        let total = i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec);
        u64::try_from(total).ok()
    }
}

/// `std_msgs/msg/Header`: when the data was taken and in which coordinate frame (a tf frame
/// name such as `camera_depth_optical_frame`).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct Ros2Header {
    /// When the data was taken.
    pub stamp: Ros2Time,
    /// The tf frame the points are in.
    pub frame_id: String,
}

/// `sensor_msgs/msg/PointField` datatype constants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum PointFieldDatatype {
    /// `INT8`.
    Int8 = 1,
    /// `UINT8`.
    Uint8 = 2,
    /// `INT16`.
    Int16 = 3,
    /// `UINT16`.
    Uint16 = 4,
    /// `INT32`.
    Int32 = 5,
    /// `UINT32`.
    Uint32 = 6,
    /// `FLOAT32`.
    Float32 = 7,
    /// `FLOAT64`.
    Float64 = 8,
}

impl PointFieldDatatype {
    /// The datatype of the wire value, if it is one of the eight ROS 2 defines.
    pub fn from_wire(value: u8) -> Option<PointFieldDatatype> {
        use PointFieldDatatype::*;
        Some(match value {
            1 => Int8,
            2 => Uint8,
            3 => Int16,
            4 => Uint16,
            5 => Int32,
            6 => Uint32,
            7 => Float32,
            8 => Float64,
            _ => return None,
        })
    }

    /// Bytes of one element.
    pub fn size(self) -> usize {
        use PointFieldDatatype::*;
        match self {
            Int8 | Uint8 => 1,
            Int16 | Uint16 => 2,
            Int32 | Uint32 | Float32 => 4,
            Float64 => 8,
        }
    }
}

/// `sensor_msgs/msg/PointField`: one channel of the point blob. `datatype` is kept as the
/// wire value so that messages with unknown datatypes still decode (their fields are
/// skipped); see [`PointFieldDatatype::from_wire`].
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct PointField {
    /// Field name (`x`, `y`, `z`, `rgb`, ...).
    pub name: String,
    /// Byte offset of the field in a point.
    pub offset: u32,
    /// Wire value of the element type (see [`PointFieldDatatype`]).
    pub datatype: u8,
    /// Elements in the field (1 for x, y, z, rgb).
    pub count: u32,
}

/// `sensor_msgs/msg/PointCloud2`, as on the wire.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct PointCloud2 {
    /// Stamp and frame of the points.
    pub header: Ros2Header,
    /// Rows: 1 for an unorganised cloud.
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The channels of each point.
    pub fields: Vec<PointField>,
    /// Byte order of `data` (not of the CDR message around it).
    pub is_bigendian: bool,
    /// Bytes per point, padding included.
    pub point_step: u32,
    /// Bytes per row, padding included.
    pub row_step: u32,
    /// The points, `row_step × height` bytes.
    pub data: Vec<u8>,
    /// True if no point has a NaN or infinite coordinate.
    pub is_dense: bool,
}

/// Builds a [`CloudError::Ros2Message`] without a file; the MCAP readers add it.
fn message_error(byte: Option<usize>, message: String) -> CloudError {
    CloudError::Ros2Message {
        path: None,
        topic: None,
        index: None,
        byte,
        message,
    }
}

impl From<CdrError> for CloudError {
    fn from(e: CdrError) -> CloudError {
        message_error(Some(e.byte), e.message)
    }
}

/// Smallest CDR encoding of one `PointField`: empty name (4-byte length + NUL), offset,
/// datatype, count.
const MIN_POINT_FIELD_CDR_LEN: usize = 4 + 1 + 4 + 1 + 4;

impl PointCloud2 {
    /// Decodes a CDR-serialised message (encapsulation header included), as stored in an
    /// MCAP message record. Bytes after `is_dense` (alignment padding some writers add) are
    /// ignored. Errors are [`CloudError::Ros2Message`] with the byte offset.
    pub fn from_cdr(message: &[u8]) -> Result<PointCloud2> {
        Ok(decode(message)?)
    }

    /// Serialises the message as CDR with the given byte order of the encapsulation (the
    /// blob `data` is copied as is; `is_bigendian` describes it).
    pub fn to_cdr(&self, endianness: CdrEndianness) -> Result<Vec<u8>> {
        let too_long = |what: &str, len: usize| {
            CloudError::invalid(
                "PointCloud2",
                format!("{what} has {len} entries; CDR lengths are 32-bit"),
            )
        };
        let fits = |what: &str, len: usize| -> Result<u32> {
            u32::try_from(len)
                .ok()
                .filter(|&l| l < u32::MAX)
                .ok_or_else(|| too_long(what, len))
        };
        fits("data", self.data.len())?;
        fits("fields", self.fields.len())?;
        fits("header.frame_id", self.header.frame_id.len())?;
        for f in &self.fields {
            fits("field name", f.name.len())?;
        }
        let mut w = CdrWriter::new(endianness, 64 + 24 * self.fields.len() + self.data.len());
        w.i32(self.header.stamp.sec);
        w.u32(self.header.stamp.nanosec);
        w.string(&self.header.frame_id);
        w.u32(self.height);
        w.u32(self.width);
        w.u32(self.fields.len() as u32);
        for f in &self.fields {
            w.string(&f.name);
            w.u32(f.offset);
            w.u8(f.datatype);
            w.u32(f.count);
        }
        w.bool(self.is_bigendian);
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.byte_sequence(&self.data);
        w.bool(self.is_dense);
        Ok(w.finish())
    }

    /// The first field called `name`.
    pub fn field(&self, name: &str) -> Option<&PointField> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// An unorganised (`height` 1), dense, little-endian message of `cloud`: `x y z` as
    /// FLOAT32 at offsets 0, 4, 8, then `rgb` (FLOAT32 holding `0x00RRGGBB`, PCL's and
    /// Foxglove's packed colour) if the cloud has colours, then `normal_x normal_y normal_z`
    /// if it has normals. `is_dense` is whether every coordinate is finite.
    pub fn from_point_cloud(header: Ros2Header, cloud: &PointCloud) -> Result<PointCloud2> {
        let mut fields = Vec::new();
        let mut offset = 0u32;
        let mut add = |fields: &mut Vec<PointField>, name: &str| {
            fields.push(PointField {
                name: name.to_owned(),
                offset,
                datatype: PointFieldDatatype::Float32 as u8,
                count: 1,
            });
            offset += 4;
        };
        for name in ["x", "y", "z"] {
            add(&mut fields, name);
        }
        if cloud.colors().is_some() {
            add(&mut fields, "rgb");
        }
        if cloud.normals().is_some() {
            for name in ["normal_x", "normal_y", "normal_z"] {
                add(&mut fields, name);
            }
        }
        let point_step = offset;
        let width = u32::try_from(cloud.len())
            .ok()
            .filter(|w| w.checked_mul(point_step).is_some())
            .ok_or_else(|| {
                CloudError::invalid(
                    "cloud",
                    format!(
                        "{} points of {point_step} bytes do not fit one PointCloud2 row",
                        cloud.len()
                    ),
                )
            })?;
        let mut data = Vec::with_capacity(cloud.len() * point_step as usize);
        for i in 0..cloud.len() {
            for c in cloud.points()[i].iter() {
                data.extend_from_slice(&c.to_le_bytes());
            }
            if let Some(colors) = cloud.colors() {
                data.extend_from_slice(&pack_rgb(colors[i]).to_le_bytes());
            }
            if let Some(normals) = cloud.normals() {
                for c in normals[i].iter() {
                    data.extend_from_slice(&c.to_le_bytes());
                }
            }
        }
        Ok(PointCloud2 {
            header,
            height: 1,
            width,
            fields,
            is_bigendian: false,
            point_step,
            row_step: point_step * width,
            data,
            is_dense: cloud
                .points()
                .iter()
                .all(|p| p.iter().all(|c| c.is_finite())),
        })
    }

    /// The points of the message (metres if the producer followed REP 103), in the message's
    /// frame, row by row. `x`, `y`, `z` must be FLOAT32 or FLOAT64. Points with a NaN or
    /// infinite coordinate (no return, in organised clouds) are dropped, as
    /// [`crate::io::read_point_cloud`] does. A field `rgb` or `rgba` (FLOAT32 or UINT32,
    /// packed `0x00RRGGBB`) becomes the colours; `normal_x`/`normal_y`/`normal_z` (FLOAT32 or
    /// FLOAT64) the normals, unless a kept point has a non-finite normal (then the cloud has
    /// none). Every other field (intensity, ring, time, ...) is skipped.
    pub fn to_point_cloud(&self) -> Result<PointCloud> {
        let layout = Layout::of(self)?;
        let x = self.coordinate_field("x")?;
        let y = self.coordinate_field("y")?;
        let z = self.coordinate_field("z")?;
        let rgb = self.rgb_field()?;
        let normal = match (
            self.float_field("normal_x", false)?,
            self.float_field("normal_y", false)?,
            self.float_field("normal_z", false)?,
        ) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            _ => None,
        };
        let big = self.is_bigendian;
        let mut points = Vec::new();
        let mut colors = Vec::new();
        let mut normals = Vec::new();
        for row in 0..layout.height {
            for col in 0..layout.width {
                let start = row * layout.row_step + col * layout.point_step;
                // Layout::of checked that every point lies inside `data`.
                let point = &self.data[start..start + layout.point_step];
                let p = Point3::new(x.read(point, big), y.read(point, big), z.read(point, big));
                if !p.iter().all(|c| c.is_finite()) {
                    continue;
                }
                points.push(p);
                if let Some(f) = &rgb {
                    colors.push(unpack_rgb(f.read_u32(point, big)));
                }
                if let Some([a, b, c]) = &normal {
                    normals.push(Vector3::new(
                        a.read(point, big),
                        b.read(point, big),
                        c.read(point, big),
                    ));
                }
            }
        }
        let mut cloud = PointCloud::new(points);
        if rgb.is_some() {
            cloud = cloud.with_colors(colors)?;
        }
        if normal.is_some() && normals.iter().all(|n| n.iter().all(|c| c.is_finite())) {
            cloud = cloud.with_normals(normals)?;
        }
        Ok(cloud)
    }

    fn field_names(&self) -> String {
        let names: Vec<&str> = self.fields.iter().map(|f| f.name.as_str()).collect();
        if names.is_empty() {
            "none".into()
        } else {
            names.join(", ")
        }
    }

    /// The accessor of `x`, `y` or `z`, which must exist and be FLOAT32 or FLOAT64.
    fn coordinate_field(&self, name: &str) -> Result<FieldReader> {
        self.float_field(name, true)?.ok_or_else(|| {
            message_error(
                None,
                format!(
                    "PointCloud2 field `{name}` missing (fields: {})",
                    self.field_names()
                ),
            )
        })
    }

    /// The accessor of a FLOAT32/FLOAT64 field; `Ok(None)` if absent, or if of another
    /// datatype and not `required`.
    fn float_field(&self, name: &str, required: bool) -> Result<Option<FieldReader>> {
        let Some(f) = self.field(name) else {
            return Ok(None);
        };
        let datatype = PointFieldDatatype::from_wire(f.datatype);
        match datatype {
            Some(d @ (PointFieldDatatype::Float32 | PointFieldDatatype::Float64)) => {
                self.reader(f, d).map(Some)
            }
            _ if !required => Ok(None),
            _ => Err(message_error(
                None,
                format!(
                    "PointCloud2 field `{name}` has datatype {} ({}); expected FLOAT32 (7) or \
                     FLOAT64 (8)",
                    datatype.map_or("unknown".into(), |d| format!("{d:?}").to_uppercase()),
                    f.datatype
                ),
            )),
        }
    }

    /// The packed-colour field, if there is a 4-byte `rgb` or `rgba`.
    fn rgb_field(&self) -> Result<Option<FieldReader>> {
        let Some(f) = self.field("rgb").or_else(|| self.field("rgba")) else {
            return Ok(None);
        };
        match PointFieldDatatype::from_wire(f.datatype) {
            Some(
                d @ (PointFieldDatatype::Float32
                | PointFieldDatatype::Uint32
                | PointFieldDatatype::Int32),
            ) => self.reader(f, d).map(Some),
            _ => Ok(None),
        }
    }

    fn reader(&self, f: &PointField, datatype: PointFieldDatatype) -> Result<FieldReader> {
        let offset = f.offset as usize;
        if offset + datatype.size() > self.point_step as usize {
            return Err(message_error(
                None,
                format!(
                    "PointCloud2 field `{}` at offset {} ({} bytes) runs past point_step {}",
                    f.name,
                    f.offset,
                    datatype.size(),
                    self.point_step
                ),
            ));
        }
        Ok(FieldReader { offset, datatype })
    }
}

/// Row and point strides, checked against the blob.
struct Layout {
    height: usize,
    width: usize,
    point_step: usize,
    row_step: usize,
}

impl Layout {
    fn of(m: &PointCloud2) -> Result<Layout> {
        let (h, w, ps, rs) = (
            u64::from(m.height),
            u64::from(m.width),
            u64::from(m.point_step),
            u64::from(m.row_step),
        );
        if w > 0 && rs < w * ps {
            return Err(message_error(
                None,
                format!(
                    "PointCloud2 row_step {rs} < width·point_step {} ({w}·{ps})",
                    w * ps
                ),
            ));
        }
        let need = h * rs;
        if (m.data.len() as u64) < need {
            return Err(message_error(
                None,
                format!(
                    "PointCloud2 data length {} < row_step·height {need} ({rs}·{h})",
                    m.data.len()
                ),
            ));
        }
        // `need` fits in the data length, a usize, so every product below does too.
        Ok(Layout {
            height: m.height as usize,
            width: if h == 0 { 0 } else { m.width as usize },
            point_step: m.point_step as usize,
            row_step: m.row_step as usize,
        })
    }
}

/// Reads one numeric field of a point's bytes (bounds checked by [`PointCloud2::reader`]).
struct FieldReader {
    offset: usize,
    datatype: PointFieldDatatype,
}

impl FieldReader {
    fn bytes<const N: usize>(&self, point: &[u8], big: bool) -> [u8; N] {
        let mut b = [0u8; N];
        b.copy_from_slice(&point[self.offset..self.offset + N]);
        if big {
            b.reverse();
        }
        b
    }

    fn read(&self, point: &[u8], big: bool) -> f32 {
        match self.datatype {
            PointFieldDatatype::Float64 => f64::from_le_bytes(self.bytes(point, big)) as f32,
            _ => f32::from_le_bytes(self.bytes(point, big)),
        }
    }

    fn read_u32(&self, point: &[u8], big: bool) -> u32 {
        u32::from_le_bytes(self.bytes(point, big))
    }
}

fn pack_rgb(c: Color) -> u32 {
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u32;
    (q(c[0]) << 16) | (q(c[1]) << 8) | q(c[2])
}

fn unpack_rgb(v: u32) -> Color {
    let c = |shift: u32| ((v >> shift) & 0xff) as f32 / 255.0;
    [c(16), c(8), c(0)]
}

fn decode(message: &[u8]) -> CdrResult<PointCloud2> {
    let mut r = CdrReader::new(message)?;
    let sec = r.i32("header.stamp.sec")?;
    let nanosec = r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    let n_fields = r.sequence_len("fields length", MIN_POINT_FIELD_CDR_LEN)?;
    let mut fields = Vec::with_capacity(n_fields);
    for i in 0..n_fields {
        fields.push(PointField {
            name: r.string(&format!("fields[{i}].name"))?,
            offset: r.u32(&format!("fields[{i}].offset"))?,
            datatype: r.u8(&format!("fields[{i}].datatype"))?,
            count: r.u32(&format!("fields[{i}].count"))?,
        });
    }
    let is_bigendian = r.bool("is_bigendian")?;
    let point_step = r.u32("point_step")?;
    let row_step = r.u32("row_step")?;
    let data = r.byte_sequence("data")?.to_vec();
    let is_dense = r.bool("is_dense")?;
    Ok(PointCloud2 {
        header: Ros2Header {
            stamp: Ros2Time { sec, nanosec },
            frame_id,
        },
        height,
        width,
        fields,
        is_bigendian,
        point_step,
        row_step,
        data,
        is_dense,
    })
}
