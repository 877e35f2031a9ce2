//! Plain-text point lists.
//!
//! XYZ (`.xyz`, `.txt`): one point per line, `x y z` or six columns,
//! separated by whitespace and/or commas; `#` starts a comment; blank lines
//! are skipped; every point line must have the same number of columns. The
//! last three of six columns are read as ([`XyzColumns::Auto`]):
//!
//! - normals when every row's triple has length within 0.9..=1.1 or is all
//!   zero (Open3D writes zero normals for unknown ones); a cloud whose every
//!   triple is a pure primary colour or black is therefore read as normals,
//! - otherwise colours when every value is in `[0, 1]` (floats), or every
//!   value is a whole number in `0..=255` (divided by 255),
//! - otherwise an error naming the lines that rule out both.
//!
//! Rows whose point is not finite are not considered (they are dropped). The
//! extensions `.xyzn` (always normals) and `.xyzrgb` (always colours, as
//! Open3D writes them: `[0, 1]` floats) say it explicitly.
//!
//! PTS (`.pts`, the Leica/Open3D convention): an optional first line holding
//! the point count, then `x y z`, `x y z intensity`, `x y z r g b` or
//! `x y z intensity r g b` lines, colours as 0–255 integers. Intensity is
//! skipped.
//!
//! Writers print `f32` in shortest round-trip form, so reading back gives the
//! same bits.

use std::io::{self, Write};
use std::path::Path;

use nalgebra::{Point3, Vector3};

use super::ply::color_to_u8;
use super::{read_bytes, write_file_atomically};
use crate::error::{CloudError, Location, Result};
use crate::point_cloud::{Color, PointCloud};

/// Reads an XYZ text file (module doc), normals or colours told by the values.
pub fn read_xyz(path: &Path) -> Result<PointCloud> {
    parse_xyz(&read_bytes(path)?, path)
}

/// Reads a PTS text file (module doc); intensity is skipped.
pub fn read_pts(path: &Path) -> Result<PointCloud> {
    parse_pts(&read_bytes(path)?, path)
}

/// What the last three of six XYZ columns hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum XyzColumns {
    /// Decided from the values (see the module docs).
    Auto,
    /// Normals (`.xyzn`); six columns required.
    Normals,
    /// Colours in `[0, 1]`, or `0..=255` whole numbers (`.xyzrgb`); six columns required.
    Colors,
}

/// Decodes XYZ text held in memory, deciding what six columns hold
/// ([`XyzColumns::Auto`]); `path` is only used in errors.
pub fn parse_xyz(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    parse_xyz_with(bytes, path, XyzColumns::Auto)
}

/// Decodes XYZ text whose extra columns hold `extra`; `path` is only used in errors.
pub fn parse_xyz_with(bytes: &[u8], path: &Path, extra: XyzColumns) -> Result<PointCloud> {
    let (points, triples, cols) = xyz_rows(bytes, path)?;
    if extra != XyzColumns::Auto && cols == Some(3) {
        return Err(CloudError::parse(
            path,
            Location::Line(triples.first().map_or(1, |t| t.0)),
            format!(
                "expected 6 values per line (x y z and {}), found 3",
                if extra == XyzColumns::Normals {
                    "nx ny nz"
                } else {
                    "r g b"
                }
            ),
        ));
    }
    let cloud = PointCloud::new(points);
    if cols != Some(6) {
        return Ok(cloud);
    }
    // Only rows with a finite point count: the others are dropped later.
    let considered: Vec<(usize, [f32; 3])> = triples
        .iter()
        .zip(cloud.points())
        .filter(|(_, p)| p.iter().all(|c| c.is_finite()))
        .map(|(t, _)| *t)
        .collect();
    let kind = match extra {
        XyzColumns::Auto => classify(&considered, path)?,
        XyzColumns::Normals => XyzColumns::Normals,
        XyzColumns::Colors => {
            if let Err(m) = colour_scale(&considered) {
                return Err(CloudError::parse(path, Location::Line(m.0), m.1));
            }
            XyzColumns::Colors
        }
    };
    let values = triples.iter().map(|t| t.1);
    if kind == XyzColumns::Normals {
        return cloud.with_normals(values.map(Vector3::from).collect());
    }
    let scale = colour_scale(&considered).unwrap_or(1.0);
    // Non-finite rows are dropped, so their colour only needs to be in range.
    cloud.with_colors(
        values
            .map(|c| c.map(|v| (v / scale).clamp(0.0, 1.0)))
            .collect(),
    )
}

/// Normals or colours, per the rules in the module docs.
fn classify(rows: &[(usize, [f32; 3])], path: &Path) -> Result<XyzColumns> {
    let not_normal = rows.iter().find(|(_, t)| {
        let len = Vector3::from(*t).norm();
        !(t.iter().all(|&v| v == 0.0) || (0.9..=1.1).contains(&len))
    });
    let Some(&(normal_line, n)) = not_normal else {
        return Ok(XyzColumns::Normals);
    };
    match colour_scale(rows) {
        Ok(_) => Ok(XyzColumns::Colors),
        Err((line, why)) => Err(CloudError::parse(
            path,
            Location::Line(line),
            format!(
                "the last three of six columns are neither unit normals (line {normal_line}: \
                 ({}, {}, {}) has length {}) nor colours ({why}); use x y z, x y z nx ny nz \
                 or x y z r g b, or the extension .xyzn or .xyzrgb",
                n[0],
                n[1],
                n[2],
                Vector3::from(n).norm()
            ),
        )),
    }
}

/// 1 for `[0, 1]` colours, 255 for whole numbers up to 255, else the line and why not.
fn colour_scale(rows: &[(usize, [f32; 3])]) -> std::result::Result<f32, (usize, String)> {
    let bad = rows
        .iter()
        .find(|(_, t)| t.iter().any(|v| !(0.0..=255.0).contains(v)));
    if let Some(&(line, t)) = bad {
        return Err((
            line,
            format!(
                "line {line}: ({}, {}, {}) is outside 0..=255",
                t[0], t[1], t[2]
            ),
        ));
    }
    let above_one = rows.iter().find(|(_, t)| t.iter().any(|&v| v > 1.0));
    let fractional = rows
        .iter()
        .find(|(_, t)| t.iter().any(|&v| v.fract() != 0.0));
    match (above_one, fractional) {
        (None, _) => Ok(1.0),
        (Some(_), None) => Ok(255.0),
        (Some(&(hi, _)), Some(&(fr, t))) => Err((
            fr,
            format!(
                "line {fr} has the fraction ({}, {}, {}) but line {hi} has values above 1, so \
                 they are neither 0..1 floats nor 0..255 whole numbers",
                t[0], t[1], t[2]
            ),
        )),
    }
}

/// Points, the extra triple of each six-column row with its line, and the column count.
#[allow(clippy::type_complexity)]
fn xyz_rows(
    bytes: &[u8],
    path: &Path,
) -> Result<(Vec<Point3<f32>>, Vec<(usize, [f32; 3])>, Option<usize>)> {
    let mut points = Vec::new();
    let mut triples = Vec::new();
    let mut columns = None;
    for (line_no, tokens) in data_lines(bytes, path) {
        let at = Location::Line(line_no);
        let values = numbers(&tokens?, at, path)?;
        let cols = *columns.get_or_insert(values.len());
        if values.len() != cols || !matches!(cols, 3 | 6) {
            return Err(CloudError::parse(
                path,
                at,
                format!(
                    "expected {} values (x y z, or x y z and nx ny nz or r g b), found {}",
                    if matches!(cols, 3 | 6) {
                        cols.to_string()
                    } else {
                        "3 or 6".into()
                    },
                    values.len()
                ),
            ));
        }
        points.push(Point3::new(values[0], values[1], values[2]));
        if cols == 6 {
            triples.push((line_no, [values[3], values[4], values[5]]));
        }
    }
    Ok((points, triples, columns))
}

/// Decodes PTS text held in memory; `path` is only used in errors.
pub fn parse_pts(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    let mut points = Vec::new();
    let mut colors: Vec<Color> = Vec::new();
    let mut columns = None;
    let mut declared = None;
    let mut last_line = 0;
    for (line_no, tokens) in data_lines(bytes, path) {
        let tokens = tokens?;
        last_line = line_no;
        let at = Location::Line(line_no);
        if columns.is_none() && declared.is_none() && tokens.len() == 1 {
            let count = tokens[0].parse::<usize>().map_err(|_| {
                CloudError::parse(
                    path,
                    at,
                    format!("point count {:?} is not a whole number", tokens[0]),
                )
            })?;
            declared = Some(count);
            continue;
        }
        let values = numbers(&tokens, at, path)?;
        let cols = *columns.get_or_insert(values.len());
        if values.len() != cols || !matches!(cols, 3 | 4 | 6 | 7) {
            return Err(CloudError::parse(
                path,
                at,
                format!(
                    "expected {} values (x y z [intensity] [r g b]), found {}",
                    if matches!(cols, 3 | 4 | 6 | 7) {
                        cols.to_string()
                    } else {
                        "3, 4, 6 or 7".into()
                    },
                    values.len()
                ),
            ));
        }
        points.push(Point3::new(values[0], values[1], values[2]));
        if cols >= 6 {
            let rgb = &values[cols - 3..];
            if rgb.iter().any(|c| !(0.0..=255.0).contains(c)) {
                return Err(CloudError::parse(
                    path,
                    at,
                    format!("colour {rgb:?} is outside 0..=255"),
                ));
            }
            colors.push([rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0]);
        }
    }
    if let Some(n) = declared
        && n != points.len()
    {
        return Err(CloudError::parse(
            path,
            Location::Line(last_line.max(1)),
            format!("count line declares {n} points but {} follow", points.len()),
        ));
    }
    let cloud = PointCloud::new(points);
    if matches!(columns, Some(6 | 7)) {
        return cloud.with_colors(colors);
    }
    Ok(cloud)
}

/// Writes `x y z` lines, or `x y z nx ny nz` when the cloud has normals.
pub fn write_xyz(path: &Path, cloud: &PointCloud) -> Result<()> {
    write_file_atomically(path, |w| write_xyz_to(w, cloud))
}

/// Writes a count line then `x y z` lines, or `x y z r g b` with colours.
pub fn write_pts(path: &Path, cloud: &PointCloud) -> Result<()> {
    write_file_atomically(path, |w| write_pts_to(w, cloud))
}

/// [`write_xyz`] to any writer.
pub fn write_xyz_to(out: &mut dyn Write, cloud: &PointCloud) -> io::Result<()> {
    for (i, p) in cloud.points().iter().enumerate() {
        write!(out, "{} {} {}", p.x, p.y, p.z)?;
        if let Some(n) = cloud.normals() {
            write!(out, " {} {} {}", n[i].x, n[i].y, n[i].z)?;
        }
        writeln!(out)?;
    }
    out.flush()
}

/// Writes `x y z r g b` lines, colours as `[0, 1]` floats (Open3D's `.xyzrgb`).
pub fn write_xyzrgb_to(out: &mut dyn Write, cloud: &PointCloud) -> io::Result<()> {
    let Some(colors) = cloud.colors() else {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "an .xyzrgb file needs a cloud with colours",
        ));
    };
    for (p, c) in cloud.points().iter().zip(colors) {
        writeln!(out, "{} {} {} {} {} {}", p.x, p.y, p.z, c[0], c[1], c[2])?;
    }
    out.flush()
}

/// [`write_pts`] to any writer.
pub fn write_pts_to(out: &mut dyn Write, cloud: &PointCloud) -> io::Result<()> {
    writeln!(out, "{}", cloud.len())?;
    for (i, p) in cloud.points().iter().enumerate() {
        write!(out, "{} {} {}", p.x, p.y, p.z)?;
        if let Some(c) = cloud.colors() {
            let [r, g, b] = c[i].map(color_to_u8);
            write!(out, " {r} {g} {b}")?;
        }
        writeln!(out)?;
    }
    out.flush()
}

fn numbers(tokens: &[&str], at: Location, path: &Path) -> Result<Vec<f32>> {
    tokens
        .iter()
        .map(|t| {
            t.parse::<f32>()
                .map_err(|_| CloudError::parse(path, at, format!("{t:?} is not a number")))
        })
        .collect()
}

/// `(1-based line number, tokens)` for each line holding data.
fn data_lines<'a>(
    bytes: &'a [u8],
    path: &'a Path,
) -> impl Iterator<Item = (usize, Result<Vec<&'a str>>)> + 'a {
    bytes
        .split(|&b| b == b'\n')
        .enumerate()
        .filter_map(move |(i, raw)| {
            let line_no = i + 1;
            let at = Location::Line(line_no);
            let Ok(line) = std::str::from_utf8(raw) else {
                return Some((
                    line_no,
                    Err(CloudError::parse(path, at, "line is not UTF-8 text")),
                ));
            };
            let data = line.split('#').next().unwrap_or("");
            let tokens: Vec<&str> = data
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|t| !t.is_empty())
                .collect();
            (!tokens.is_empty()).then_some((line_no, Ok(tokens)))
        })
}
