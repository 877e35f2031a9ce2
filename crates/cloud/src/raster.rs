//! [`RgbImage`]: an 8-bit RGB raster with the few drawing operations the
//! project's figures and dataset previews need (pixels, dots, filled
//! rectangles, lines), written as PNG.
//!
//! No text and no anti-aliasing: captions and numbers belong beside the
//! images. Deterministic: the same drawing calls give the same PNG bytes
//! (fixed encoder settings).

use std::io;
use std::path::Path;

use crate::error::Result;
use crate::io::write_file_atomically;

/// One 8-bit RGB pixel.
pub type Rgb = [u8; 3];

/// Black.
pub const BLACK: Rgb = [0, 0, 0];
/// White.
pub const WHITE: Rgb = [255, 255, 255];

/// An 8-bit RGB image, row-major; column `u` grows to the right, row `v` down.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width × height` pixels, row-major.
    pub data: Vec<Rgb>,
}

impl RgbImage {
    /// A `width × height` image filled with `fill`.
    pub fn new(width: u32, height: u32, fill: Rgb) -> Self {
        RgbImage {
            width,
            height,
            data: vec![fill; width as usize * height as usize],
        }
    }

    /// The pixel at column `u`, row `v`, or `None` outside the image.
    pub fn get(&self, u: u32, v: u32) -> Option<Rgb> {
        (u < self.width && v < self.height)
            .then(|| self.data[v as usize * self.width as usize + u as usize])
    }

    /// Sets a pixel; outside the image nothing happens.
    pub fn put(&mut self, u: i64, v: i64, c: Rgb) {
        if (0..self.width as i64).contains(&u) && (0..self.height as i64).contains(&v) {
            self.data[v as usize * self.width as usize + u as usize] = c;
        }
    }

    /// A filled disc of `radius` pixels centred on `(u, v)` (every pixel with
    /// `du² + dv² ≤ radius²`), clipped to the image.
    pub fn dot(&mut self, u: i64, v: i64, radius: i64, c: Rgb) {
        for dv in -radius..=radius {
            for du in -radius..=radius {
                if du * du + dv * dv <= radius * radius {
                    self.put(u + du, v + dv, c);
                }
            }
        }
    }

    /// A filled axis-aligned rectangle between two corners `(u, v)`
    /// (inclusive), clipped to the image.
    pub fn fill_rect(&mut self, a: (i64, i64), b: (i64, i64), c: Rgb) {
        for v in a.1.min(b.1)..=a.1.max(b.1) {
            for u in a.0.min(b.0)..=a.0.max(b.0) {
                self.put(u, v, c);
            }
        }
    }

    /// A straight line (Bresenham) from `a` to `b`, both ends included,
    /// clipped to the image.
    pub fn line(&mut self, a: (i64, i64), b: (i64, i64), c: Rgb) {
        let (mut u, mut v) = a;
        let (du, dv) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
        let (su, sv) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
        let mut err = du + dv;
        loop {
            self.put(u, v, c);
            if (u, v) == b {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dv {
                err += dv;
                u += su;
            }
            if e2 <= du {
                err += du;
                v += sv;
            }
        }
    }

    /// The image as 8-bit RGB PNG bytes (the png crate's default compression
    /// and filter).
    pub fn encode_png(&self, out: &mut dyn io::Write) -> io::Result<()> {
        let as_io = |e: png::EncodingError| match e {
            png::EncodingError::IoError(e) => e,
            other => io::Error::other(other),
        };
        let mut encoder = png::Encoder::new(out, self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(as_io)?;
        writer
            .write_image_data(self.data.as_flattened())
            .map_err(as_io)?;
        writer.finish().map_err(as_io)
    }

    /// Writes the image as an 8-bit RGB PNG ([`RgbImage::encode_png`]),
    /// atomically.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        write_file_atomically(path, |out| self.encode_png(out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawing_clips_to_the_image() {
        let mut image = RgbImage::new(4, 3, WHITE);
        image.put(-1, 0, BLACK);
        image.put(4, 0, BLACK);
        image.dot(0, 0, 1, BLACK);
        assert_eq!(image.get(0, 0), Some(BLACK));
        assert_eq!(image.get(1, 0), Some(BLACK));
        assert_eq!(image.get(1, 1), Some(WHITE));
        assert_eq!(image.get(4, 0), None);
        image.line((0, 2), (3, 2), BLACK);
        assert!((0..4).all(|u| image.get(u, 2) == Some(BLACK)));
        image.fill_rect((3, 1), (2, 0), [1, 2, 3]);
        assert_eq!(image.get(2, 1), Some([1, 2, 3]));
        assert_eq!(image.get(3, 0), Some([1, 2, 3]));
    }

    #[test]
    fn png_round_trips_through_the_decoder() {
        let mut image = RgbImage::new(5, 2, WHITE);
        image.put(3, 1, [10, 20, 30]);
        let mut bytes = Vec::new();
        image.encode_png(&mut bytes).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (5, 2));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(&buf[(5 + 3) * 3..(5 + 4) * 3], &[10, 20, 30]);
    }
}
