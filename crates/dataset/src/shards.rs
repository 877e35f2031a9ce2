//! Shard files: `.npy` arrays of float32 `[S, N, 3]` (little-endian, C order,
//! NumPy format 1.0), readable with `numpy.load`. Written atomically and
//! byte-deterministically (fixed header layout).

use std::path::Path;

use cloud::io::write_file_atomically;
use nalgebra::Point3;

use crate::error::{DatasetError, Result};

/// Writes `clouds` (each `n` points) as a float32 `[clouds.len(), n, 3]` array.
/// Errors when the clouds differ in length.
pub fn write_cloud_batch_npy(path: &Path, clouds: &[&[Point3<f32>]]) -> Result<()> {
    let n = clouds.first().map_or(0, |c| c.len());
    if let Some(bad) = clouds.iter().position(|c| c.len() != n) {
        return Err(DatasetError::invalid(
            "clouds",
            format!(
                "cloud {bad} has {} points, cloud 0 has {n}",
                clouds[bad].len()
            ),
        ));
    }
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {n}, 3), }}",
        clouds.len()
    );
    // Magic (6) + version (2) + header length (2) + header + '\n' is a
    // multiple of 64, as NumPy writes it.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    header.push('\n');
    let header_len = u16::try_from(header.len())
        .map_err(|_| DatasetError::invalid("clouds", "npy header too long"))?;
    write_file_atomically(path, |out| {
        out.write_all(b"\x93NUMPY\x01\x00")?;
        out.write_all(&header_len.to_le_bytes())?;
        out.write_all(header.as_bytes())?;
        for cloud in clouds {
            for p in cloud.iter() {
                for c in p.coords.iter() {
                    out.write_all(&c.to_le_bytes())?;
                }
            }
        }
        Ok(())
    })?;
    Ok(())
}
