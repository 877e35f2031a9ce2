//! PNG previews of a dataset, for eyeballing what a build produced: a depth
//! frame through the viridis colour map, a label image with one colour per
//! label, and partial/complete pairs as orthographic scatter plots.
//!
//! Plain rasterisation into 8-bit RGB (no text: captions belong beside the
//! images, e.g. in a README). Deterministic: the same inputs give the same
//! bytes (fixed PNG encoder settings, fixed draw order).

use nalgebra::Point3;

use crate::ycb::{GrayImage, YcbFrame};

pub use cloud::raster::{BLACK, Rgb, RgbImage};

/// Colour of partial points in pair previews (orange).
pub const PARTIAL_COLOR: Rgb = [255, 127, 14];
/// Colour of complete (ground-truth) points in pair previews (blue).
pub const COMPLETE_COLOR: Rgb = [31, 119, 180];
/// Background of pair previews (white) and separator between views (grey).
pub const PAIR_BACKGROUND: Rgb = [255, 255, 255];
/// Grey separator between the views of a preview.
pub const SEPARATOR: Rgb = [160, 160, 160];
/// Half-width of the square of normalised coordinates a pair view shows: the
/// complete cloud fills the unit ball, with a margin for the partial.
pub const PAIR_VIEW_HALF_WIDTH: f32 = 1.1;

/// Viridis anchors at t = 0, 1/8, ..., 1 (matplotlib's map, 9 samples).
const VIRIDIS: [Rgb; 9] = [
    [0x44, 0x01, 0x54],
    [0x47, 0x2d, 0x7b],
    [0x3b, 0x52, 0x8b],
    [0x2c, 0x72, 0x8e],
    [0x21, 0x90, 0x8c],
    [0x27, 0xad, 0x81],
    [0x5d, 0xc8, 0x63],
    [0xaa, 0xdc, 0x32],
    [0xfd, 0xe7, 0x25],
];

/// Viridis at `t` in [0, 1] (clamped; NaN gives black), piecewise linear
/// between 9 samples of matplotlib's map: dark purple → yellow, luminance
/// increasing.
pub fn viridis(t: f32) -> Rgb {
    if t.is_nan() {
        return BLACK;
    }
    let x = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f32;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    std::array::from_fn(|c| (a[c] as f32 + f * (b[c] as f32 - a[c] as f32)).round() as u8)
}

/// A colour per label: 0 (background) is black; others walk the hue circle
/// by the golden angle (so neighbouring labels differ strongly), at two
/// brightness levels for odd and even labels.
pub fn label_color(label: u8) -> Rgb {
    if label == 0 {
        return BLACK;
    }
    let h = (label as f32 * 0.618_034).fract() * 6.0;
    let v = if label % 2 == 1 { 1.0 } else { 0.7 };
    let s = 0.85;
    let c = v * s;
    let x = c * (1.0 - (h % 2.0 - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|ch| ((ch + m) * 255.0).round() as u8)
}

/// A frame's depth through [`viridis`], near = dark, far = bright, scaled to
/// the frame's valid depth range; pixels without depth are black. Returns
/// the image and that range in metres (`None` when no pixel has depth).
pub fn depth_preview(frame: &YcbFrame) -> (RgbImage, Option<(f32, f32)>) {
    let (w, h) = (frame.depth.width, frame.depth.height);
    let depth: Vec<Option<f32>> = (0..h)
        .flat_map(|v| (0..w).map(move |u| (u, v)))
        .map(|(u, v)| frame.depth_m(u, v))
        .collect();
    let range = depth
        .iter()
        .flatten()
        .fold(None, |r: Option<(f32, f32)>, &d| {
            Some(r.map_or((d, d), |(lo, hi)| (lo.min(d), hi.max(d))))
        });
    let mut image = RgbImage::new(w, h, BLACK);
    if let Some((lo, hi)) = range {
        let span = (hi - lo).max(f32::EPSILON);
        for (px, d) in image.data.iter_mut().zip(&depth) {
            if let Some(d) = d {
                *px = viridis((d - lo) / span);
            }
        }
    }
    (image, range)
}

/// A label image through [`label_color`].
pub fn label_preview(label: &GrayImage<u8>) -> RgbImage {
    RgbImage {
        width: label.width,
        height: label.height,
        data: label.data.iter().map(|&l| label_color(l)).collect(),
    }
}

/// The two orthographic views of a pair preview: looking along +z (x right,
/// y down, as the OpenCV camera) and along −x after it (z right, y down).
pub const PAIR_VIEWS: [&str; 2] = ["x right, y down", "z right, y down"];

/// A partial/complete pair as two `cell`×`cell` orthographic views side by
/// side ([`PAIR_VIEWS`]), separated by a grey column: complete points in
/// [`COMPLETE_COLOR`], partial points drawn over them in [`PARTIAL_COLOR`],
/// each a 2×2 dot. Normalised coordinates in ±[`PAIR_VIEW_HALF_WIDTH`] fill
/// the cell; points beyond it are clipped. Image size `(2·cell + 1) × cell`.
pub fn pair_preview(partial: &[Point3<f32>], complete: &[Point3<f32>], cell: u32) -> RgbImage {
    let mut image = RgbImage::new(2 * cell + 1, cell, PAIR_BACKGROUND);
    for v in 0..cell {
        image.put(cell as i64, v as i64, SEPARATOR);
    }
    let to_px = |c: f32| {
        ((c + PAIR_VIEW_HALF_WIDTH) / (2.0 * PAIR_VIEW_HALF_WIDTH) * cell as f32).floor() as i64
    };
    for (points, color) in [(complete, COMPLETE_COLOR), (partial, PARTIAL_COLOR)] {
        for p in points {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                continue;
            }
            for (view, (a, b)) in [(p.x, p.y), (p.z, p.y)].into_iter().enumerate() {
                let (u, v) = (to_px(a), to_px(b));
                if !(0..cell as i64).contains(&u) || !(0..cell as i64).contains(&v) {
                    continue;
                }
                let u0 = u + view as i64 * (cell as i64 + 1);
                let max_u = (view as i64 + 1) * (cell as i64 + 1) - 2;
                for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    if u0 + du <= max_u && v + dv < cell as i64 {
                        image.put(u0 + du, v + dv, color);
                    }
                }
            }
        }
    }
    image
}

#[cfg(test)]
mod tests {
    use super::*;

    fn luminance(c: Rgb) -> f32 {
        0.2126 * c[0] as f32 + 0.7152 * c[1] as f32 + 0.0722 * c[2] as f32
    }

    #[test]
    fn viridis_hits_its_anchors_and_brightens_monotonically() {
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        assert_eq!(viridis(1.0), VIRIDIS[8]);
        assert_eq!(viridis(0.5), VIRIDIS[4]);
        assert_eq!(viridis(-3.0), VIRIDIS[0]);
        assert_eq!(viridis(f32::NAN), BLACK);
        let mut last = -1.0;
        for i in 0..=100 {
            let l = luminance(viridis(i as f32 / 100.0));
            assert!(l >= last, "luminance drops at {i}");
            last = l;
        }
    }

    #[test]
    fn labels_get_distinct_colours_and_background_black() {
        assert_eq!(label_color(0), BLACK);
        let colours: std::collections::HashSet<Rgb> = (1..=255).map(label_color).collect();
        assert_eq!(colours.len(), 255);
        assert!(!colours.contains(&BLACK));
    }

    #[test]
    fn pair_views_place_points_where_the_projection_says() {
        let cell = 100;
        // x = 0.55·1.1 → column 77 of view 0; z = −0.55·1.1 → column 22 of view 1.
        let p = Point3::new(0.605, 0.0, -0.605);
        let image = pair_preview(&[p], &[Point3::new(5.0, 0.0, 0.0)], cell);
        assert_eq!((image.width, image.height), (201, 100));
        assert_eq!(image.get(77, 50), Some(PARTIAL_COLOR));
        assert_eq!(image.get(101 + 22, 50), Some(PARTIAL_COLOR));
        assert_eq!(image.get(100, 50), Some(SEPARATOR));
        // The complete point at x = 5 is clipped in view 0 but seen in view 1
        // at z = 0 (column 50).
        assert_eq!(image.get(101 + 50, 50), Some(COMPLETE_COLOR));
        let coloured = |c: Rgb| image.data.iter().filter(|&&x| x == c).count();
        assert_eq!(coloured(PARTIAL_COLOR), 8);
        assert_eq!(coloured(COMPLETE_COLOR), 4);
    }
}
