//! PCD decoding: the header, then `ascii`, `binary` or `binary_compressed`
//! bodies (see the parent module for the conventions followed).

use std::path::Path;

use nalgebra::{Point3, Vector3};

use super::{PcdData, PcdField, PcdHeader, PcdLayout, PcdType};
use crate::error::{CloudError, Location, Result};
use crate::point_cloud::{Color, PointCloud};

/// The header and every point of a PCD file held in memory.
pub(super) fn decode(bytes: &[u8], path: &Path) -> Result<(PcdHeader, PointCloud)> {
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
            let extra = &body[need..];
            // PCL pads binary files with zeros (to a page); anything else after the declared
            // points is data a lowered WIDTH/POINTS would silently leave out.
            if extra.len() >= header.point_step() && extra.iter().any(|&b| b != 0) {
                return Err(CloudError::parse(
                    path,
                    Location::Byte((body_start + need) as u64),
                    format!(
                        "{} bytes follow the {} points the header declares and they are not \
                         PCL's zero padding: room for {} more points of {} bytes (are WIDTH \
                         and POINTS too low?)",
                        extra.len(),
                        header.points,
                        extra.len() / header.point_step(),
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
    Ok((header, cols.into_cloud()?))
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
    // Later code multiplies sizes, counts and POINTS freely once these hold.
    let step = out_fields.iter().try_fold(0usize, |acc, f| {
        f.size.checked_mul(f.count)?.checked_add(acc)
    });
    if step.is_none() {
        return Err(CloudError::parse(path, at, "SIZE × COUNT overflows"));
    }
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
    let mut tokens = Vec::new();
    for raw in body.split(|&b| b == b'\n') {
        line_no += 1;
        let at = Location::Line(line_no);
        let line = std::str::from_utf8(raw)
            .map_err(|_| CloudError::parse(path, at, "data line is not text"))?;
        tokens.clear();
        tokens.extend(line.split_whitespace());
        if tokens.is_empty() {
            continue;
        }
        if cols.points.len() == h.points {
            // A POINTS count lower than the data would silently drop points.
            let extra = body
                .split(|&b| b == b'\n')
                .skip(line_no - header_lines - 1)
                .filter(|l| l.iter().any(|b| !b.is_ascii_whitespace()))
                .count();
            return Err(CloudError::parse(
                path,
                at,
                format!(
                    "the header declares {} points but {extra} more data line(s) follow the \
                     last one (is POINTS too low?)",
                    h.points
                ),
            ));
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
