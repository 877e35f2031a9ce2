//! Single-channel PNGs of the YCB-Video layout: 16-bit depth and 8-bit labels.
//!
//! Pixels are row-major, `data[v * width + u]` for column `u`, row `v`. Writers
//! use a fixed encoder configuration (default compression, adaptive filter) so
//! the same pixels always give the same bytes.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use cloud::io::write_file_atomically;

use crate::error::{DatasetError, Result};

/// A decoded single-channel image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayImage<T> {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major pixels.
    pub data: Vec<T>,
}

impl<T: Copy> GrayImage<T> {
    /// The pixel at column `u`, row `v`, or `None` outside the image.
    pub fn get(&self, u: u32, v: u32) -> Option<T> {
        if u >= self.width || v >= self.height {
            return None;
        }
        self.data
            .get(v as usize * self.width as usize + u as usize)
            .copied()
    }
}

impl GrayImage<u16> {
    /// Depth at pixel `(u, v)` in metres of a raw depth image holding
    /// `units_per_metre` units per metre (YCB-Video's `factor_depth`; BOP's
    /// `1000 / depth_scale`): value / `units_per_metre`, computed in f64.
    /// `None` outside the image or where the sensor returned nothing (value 0).
    pub fn depth_m(&self, u: u32, v: u32, units_per_metre: f64) -> Option<f32> {
        match self.get(u, v)? {
            0 => None,
            d => Some((d as f64 / units_per_metre) as f32),
        }
    }
}

fn png_err(path: &Path, message: impl std::fmt::Display) -> DatasetError {
    DatasetError::Png {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// Decodes `path`, checking it is single-channel grey of the given bit depth.
fn read_gray(path: &Path, bits: png::BitDepth) -> Result<(u32, u32, Vec<u8>)> {
    let file = File::open(path).map_err(|e| DatasetError::io(path, e))?;
    let decoder = png::Decoder::new(BufReader::new(file));
    let mut reader = decoder.read_info().map_err(|e| png_err(path, e))?;
    let info = reader.info();
    let (width, height) = (info.width, info.height);
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != bits {
        return Err(png_err(
            path,
            format!(
                "expected {}-bit greyscale, found {:?} at {} bits per sample",
                bits as u8, info.color_type, info.bit_depth as u8
            ),
        ));
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| png_err(path, "image too large"))?;
    let mut buf = vec![0u8; size];
    let out = reader.next_frame(&mut buf).map_err(|e| png_err(path, e))?;
    buf.truncate(out.buffer_size());
    Ok((width, height, buf))
}

/// Reads a 16-bit greyscale PNG (YCB-Video's `-depth.png`).
pub fn read_u16_png(path: &Path) -> Result<GrayImage<u16>> {
    let (width, height, bytes) = read_gray(path, png::BitDepth::Sixteen)?;
    // PNG stores 16-bit samples big-endian.
    let data: Vec<u16> = bytes
        .chunks_exact(2)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect();
    check_len(path, width, height, data.len())?;
    Ok(GrayImage {
        width,
        height,
        data,
    })
}

/// Reads an 8-bit greyscale PNG (YCB-Video's `-label.png`).
pub fn read_u8_png(path: &Path) -> Result<GrayImage<u8>> {
    let (width, height, data) = read_gray(path, png::BitDepth::Eight)?;
    check_len(path, width, height, data.len())?;
    Ok(GrayImage {
        width,
        height,
        data,
    })
}

fn check_len(path: &Path, width: u32, height: u32, len: usize) -> Result<()> {
    let expected = width as usize * height as usize;
    if len != expected {
        return Err(png_err(
            path,
            format!("{width}×{height} image decoded to {len} pixels"),
        ));
    }
    Ok(())
}

fn write_gray(path: &Path, width: u32, height: u32, bits: png::BitDepth, raw: &[u8]) -> Result<()> {
    let mut encoded = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut encoded, width, height);
        encoder.set_color(png::ColorType::Grayscale);
        encoder.set_depth(bits);
        // fdeflate's PNG-tuned mode: several times faster than the default
        // level on depth images, for files a little larger; dataset builds
        // write every rendered frame.
        encoder.set_compression(png::Compression::Fast);
        let mut writer = encoder.write_header().map_err(|e| png_err(path, e))?;
        writer.write_image_data(raw).map_err(|e| png_err(path, e))?;
        writer.finish().map_err(|e| png_err(path, e))?;
    }
    write_file_atomically(path, |out| out.write_all(&encoded))?;
    Ok(())
}

/// Writes a 16-bit greyscale PNG atomically.
pub fn write_u16_png(path: &Path, image: &GrayImage<u16>) -> Result<()> {
    check_len(path, image.width, image.height, image.data.len())?;
    let raw: Vec<u8> = image.data.iter().flat_map(|d| d.to_be_bytes()).collect();
    write_gray(
        path,
        image.width,
        image.height,
        png::BitDepth::Sixteen,
        &raw,
    )
}

/// Writes an 8-bit greyscale PNG atomically.
pub fn write_u8_png(path: &Path, image: &GrayImage<u8>) -> Result<()> {
    check_len(path, image.width, image.height, image.data.len())?;
    write_gray(
        path,
        image.width,
        image.height,
        png::BitDepth::Eight,
        &image.data,
    )
}
