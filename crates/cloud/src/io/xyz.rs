//! Plain-text point lists.
//!
//! XYZ (`.xyz`, `.txt`): one point per line, `x y z` or `x y z nx ny nz`,
//! separated by whitespace and/or commas; `#` starts a comment; blank lines
//! are skipped; every point line must have the same number of columns.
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

pub fn read_xyz(path: &Path) -> Result<PointCloud> {
    parse_xyz(&read_bytes(path)?, path)
}

pub fn read_pts(path: &Path) -> Result<PointCloud> {
    parse_pts(&read_bytes(path)?, path)
}

/// Decodes XYZ text held in memory; `path` is only used in errors.
pub fn parse_xyz(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    let mut points = Vec::new();
    let mut normals = Vec::new();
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
                    "expected {} values (x y z or x y z nx ny nz), found {}",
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
            normals.push(Vector3::new(values[3], values[4], values[5]));
        }
    }
    let cloud = PointCloud::new(points);
    if columns == Some(6) {
        return cloud.with_normals(normals);
    }
    Ok(cloud)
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
