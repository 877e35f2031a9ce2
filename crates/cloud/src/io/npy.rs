//! NumPy `.npy` point arrays through the `npyz` crate: N×3 (`x y z`) or N×6
//! (`x y z nx ny nz`) arrays of `f4` or `f8`, C or Fortran order, either byte
//! order. Written as N×3 little-endian `f4` in C order (what
//! `np.save(path, points.astype(np.float32))` produces).
//!
//! Around the crate: `npyz` multiplies the shape without overflow checks,
//! allocates the header length it reads, and preallocates from the shape when
//! collecting. So before handing bytes to it we check the preamble, the header
//! length against the file, the nesting depth of the header literal (its
//! parser recurses), the shape product, and that the data fits in the file.

use std::io::{self, Write};
use std::path::Path;

use nalgebra::{Point3, Vector3};
use npyz::{DType, NpyFile, Order, TypeChar, WriterBuilder};

use super::{read_bytes, write_file_atomically};
use crate::error::{CloudError, Location, Result};
use crate::point_cloud::PointCloud;

/// Headers nest a dict, a shape tuple and at most a few record levels.
const MAX_HEADER_DEPTH: usize = 16;

/// Reads an N×3 (points) or N×6 (points and normals) `.npy` array of `f4` or `f8`.
pub fn read_npy_cloud(path: &Path) -> Result<PointCloud> {
    parse_npy_cloud(&read_bytes(path)?, path)
}

/// Decodes an N×3 or N×6 float array held in memory; `path` is only used in errors.
pub fn parse_npy_cloud(bytes: &[u8], path: &Path) -> Result<PointCloud> {
    let data_start = check_before_npyz(bytes, path)?;
    let npy = NpyFile::new(bytes).map_err(|e| {
        CloudError::parse(
            path,
            Location::File,
            format!(
                "the NPY header is not a valid dictionary like \
                     {{'descr': '<f4', 'fortran_order': False, 'shape': (N, 3), }} ({e})"
            ),
        )
    })?;
    let shape = npy.shape().to_vec();
    let shape_text = format!(
        "({})",
        shape
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    );
    let unsupported = |message: String| CloudError::Unsupported {
        path: path.to_path_buf(),
        message,
    };
    let (n, cols) = match shape.as_slice() {
        &[n, c @ (3 | 6)] => (n, c),
        _ => {
            return Err(unsupported(format!(
                "array has shape {shape_text}; expected (N, 3) or (N, 6)"
            )));
        }
    };
    let dtype = npy.dtype();
    let size = match &dtype {
        DType::Plain(t) if t.type_char() == TypeChar::Float && matches!(t.size_field(), 4 | 8) => {
            t.size_field()
        }
        other => {
            return Err(unsupported(format!(
                "array of shape {shape_text} has dtype {}; expected float32 or float64",
                other.descr()
            )));
        }
    };
    let available = (bytes.len() - data_start) as u64;
    let need = n.checked_mul(cols).and_then(|v| v.checked_mul(size));
    if need.is_none_or(|need| need > available) {
        return Err(CloudError::parse(
            path,
            Location::Byte(data_start as u64),
            match need {
                Some(need) => format!(
                    "shape {shape_text} needs {need} data bytes but the file has {available} \
                     (truncated file?)"
                ),
                None => format!("shape {shape_text} is too large to address"),
            },
        ));
    }
    // A shape smaller than the data would silently drop rows.
    if let Some(need) = need
        && need < available
    {
        let row = cols * size;
        return Err(CloudError::parse(
            path,
            Location::Byte(data_start as u64 + need),
            format!(
                "shape {shape_text} needs {need} data bytes but the file has {available}: \
                 {} more bytes ({} more rows of {row} bytes) than the shape declares",
                available - need,
                (available - need) / row
            ),
        ));
    }
    let order = npy.order();
    let values = if size == 4 {
        collect::<f32>(npy, path, data_start)?
    } else {
        collect::<f64>(npy, path, data_start)?
    };
    let (n, cols) = (n as usize, cols as usize);
    let at = |i: usize, j: usize| match order {
        Order::C => values[i * cols + j],
        Order::Fortran => values[j * n + i],
    } as f32;
    let points = (0..n)
        .map(|i| Point3::new(at(i, 0), at(i, 1), at(i, 2)))
        .collect();
    let cloud = PointCloud::new(points);
    if cols == 6 {
        let normals = (0..n)
            .map(|i| Vector3::new(at(i, 3), at(i, 4), at(i, 5)))
            .collect();
        return cloud.with_normals(normals);
    }
    Ok(cloud)
}

/// Writes the points as an N×3 little-endian float32 array (normals and
/// colours are not written).
pub fn write_npy(path: &Path, cloud: &PointCloud) -> Result<()> {
    write_file_atomically(path, |w| write_npy_to(w, cloud))
}

/// [`write_npy`] to any writer.
pub fn write_npy_to(out: &mut dyn Write, cloud: &PointCloud) -> io::Result<()> {
    let mut writer = npyz::WriteOptions::<f32>::new()
        .default_dtype()
        .shape(&[cloud.len() as u64, 3])
        .writer(out)
        .begin_nd()?;
    writer.extend(cloud.to_flat())?;
    writer.finish()
}

fn collect<T: npyz::Deserialize + Into<f64>>(
    npy: NpyFile<&[u8]>,
    path: &Path,
    data_start: usize,
) -> Result<Vec<f64>> {
    let len = npy.len() as usize;
    let reader = npy.data::<T>().map_err(|e| {
        CloudError::parse(
            path,
            Location::File,
            format!("the NPY dtype cannot be read as float ({e})"),
        )
    })?;
    let mut values = Vec::with_capacity(len);
    for v in reader {
        let v = v.map_err(|e| {
            CloudError::parse(
                path,
                Location::Byte(data_start as u64),
                format!("the NPY data cannot be read ({e})"),
            )
        })?;
        values.push(v.into());
    }
    if values.len() != len {
        return Err(CloudError::parse(
            path,
            Location::File,
            "NPY data ended early",
        ));
    }
    Ok(values)
}

/// Validates what `npyz` would trust; returns where the data starts.
fn check_before_npyz(bytes: &[u8], path: &Path) -> Result<usize> {
    let err = |at: usize, m: String| CloudError::parse(path, Location::Byte(at as u64), m);
    if bytes.get(..6) != Some(b"\x93NUMPY") {
        return Err(err(0, "not an NPY file (no \\x93NUMPY magic)".into()));
    }
    let word = |range: std::ops::Range<usize>| bytes.get(range);
    let (text_start, header_len) = match (bytes.get(6), bytes.get(7)) {
        (Some(1), Some(0)) => (
            10,
            word(8..10).map(|b| u16::from_le_bytes([b[0], b[1]]) as usize),
        ),
        (Some(2 | 3), Some(0)) => (
            12,
            word(8..12).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize),
        ),
        (Some(major), Some(minor)) => {
            return Err(err(6, format!("unsupported NPY version {major}.{minor}")));
        }
        _ => return Err(err(6, "file ends inside the NPY preamble".into())),
    };
    let header_len =
        header_len.ok_or_else(|| err(8, "file ends inside the NPY preamble".into()))?;
    let text = bytes
        .get(text_start..text_start + header_len)
        .ok_or_else(|| {
            err(
                8,
                format!(
                    "header length {header_len} runs past the end of the file ({} bytes)",
                    bytes.len()
                ),
            )
        })?;
    let text = String::from_utf8_lossy(text);
    if nesting_depth(&text) > MAX_HEADER_DEPTH {
        return Err(err(text_start, "NPY header is nested too deeply".into()));
    }
    if let Some(dims) = shape_dims(&text) {
        let nonzero = dims.iter().filter(|&&d| d != 0);
        if nonzero
            .clone()
            .try_fold(1u64, |acc, &d| acc.checked_mul(d))
            .is_none()
        {
            return Err(err(
                text_start,
                format!("NPY shape {dims:?} has more elements than fit in 64 bits"),
            ));
        }
    }
    Ok(text_start + header_len)
}

/// Deepest bracket nesting outside string literals.
fn nesting_depth(text: &str) -> usize {
    let (mut depth, mut max, mut quote) = (0usize, 0usize, None);
    let mut escaped = false;
    for c in text.chars() {
        match quote {
            Some(q) => {
                if escaped {
                    escaped = false;
                } else if c == '\\' {
                    escaped = true;
                } else if c == q {
                    quote = None;
                }
            }
            None => match c {
                '\'' | '"' => quote = Some(c),
                '(' | '[' | '{' => {
                    depth += 1;
                    max = max.max(depth);
                }
                ')' | ']' | '}' => depth = depth.saturating_sub(1),
                _ => {}
            },
        }
    }
    max
}

/// The integers of the `'shape': (...)` entry, when they can be read simply.
/// Anything unusual is left for `npyz` to reject.
fn shape_dims(text: &str) -> Option<Vec<u64>> {
    let key = text.find("'shape'").or_else(|| text.find("\"shape\""))?;
    let rest = text
        .get(key + 7..)?
        .trim_start()
        .strip_prefix(':')?
        .trim_start();
    let close = match rest.chars().next()? {
        '(' => ')',
        '[' => ']',
        _ => return None,
    };
    let inner = &rest[1..rest.find(close)?];
    inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.trim_end_matches('L').parse::<u64>().ok())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shape_scan_reads_tuples_and_lists() {
        assert_eq!(
            shape_dims("{'descr': '<f4', 'fortran_order': False, 'shape': (10, 3), }"),
            Some(vec![10, 3])
        );
        assert_eq!(shape_dims("{\"shape\": [4,]}"), Some(vec![4]));
        assert_eq!(shape_dims("{'shape': ()}"), Some(vec![]));
        assert_eq!(shape_dims("{'descr': '<f4'}"), None);
    }

    #[test]
    fn nesting_ignores_brackets_in_strings() {
        assert_eq!(nesting_depth("{'a': '((((('}"), 1);
        assert_eq!(nesting_depth("{'shape': ((1,),)}"), 3);
    }
}
