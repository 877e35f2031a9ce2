//! PNG of a cloud with its top grasps drawn as parallel-jaw outlines, in two orthographic
//! views side by side: front (x right, z up, looking along +y) and top (x right, y up, looking
//! down −z). Both views share one scale so lengths compare; the best grasp is drawn last, in
//! red, lower ranks fade to yellow.

use std::path::Path;

use crate::error::Result;

use cloud::raster::{RgbImage, WHITE};
use grasp_proposal::{Grasp, HandGeometry};
use nalgebra::{Point3, Vector3};

use crate::plot::AXIS_COLOR;

const CLOUD_COLOR: [u8; 3] = [120, 120, 120];

/// Colour of the grasp at `rank` of `count` (0 = best).
fn rank_color(rank: usize, count: usize) -> [u8; 3] {
    let t = if count > 1 {
        rank as f32 / (count - 1) as f32
    } else {
        0.0
    };
    [214, (40.0 + t * 170.0) as u8, 40]
}

/// The hand's outline in its own frame (metres): palm bar, two fingers, a stem behind the palm.
fn hand_segments(width: f32, hand: &HandGeometry) -> Vec<(Vector3<f32>, Vector3<f32>)> {
    let y = 0.5 * width + 0.5 * hand.finger_width;
    let d = hand.hand_depth;
    vec![
        (Vector3::new(0.0, -y, 0.0), Vector3::new(0.0, y, 0.0)),
        (Vector3::new(0.0, -y, 0.0), Vector3::new(d, -y, 0.0)),
        (Vector3::new(0.0, y, 0.0), Vector3::new(d, y, 0.0)),
        (Vector3::new(-0.5 * d, 0.0, 0.0), Vector3::zeros()),
    ]
}

/// Draws `points` and `grasps` (best first) into `path`, each view `size` pixels square.
pub fn render_grasps(
    path: &Path,
    points: &[Point3<f32>],
    grasps: &[Grasp],
    hand: &HandGeometry,
    size: usize,
) -> Result<()> {
    Ok(draw_grasps(points, grasps, hand, size).write_png(path)?)
}

pub(crate) fn draw_grasps(
    points: &[Point3<f32>],
    grasps: &[Grasp],
    hand: &HandGeometry,
    size: usize,
) -> RgbImage {
    let mut canvas = RgbImage::new(2 * size as u32, size as u32, WHITE);
    let segments: Vec<Vec<(Point3<f32>, Point3<f32>)>> = grasps
        .iter()
        .map(|g| {
            hand_segments(g.width, hand)
                .into_iter()
                .map(|(a, b)| (g.pose * Point3::from(a), g.pose * Point3::from(b)))
                .collect()
        })
        .collect();
    // One bounding box over cloud and hands, so no outline leaves the picture.
    let mut lo = Vector3::repeat(f32::INFINITY);
    let mut hi = Vector3::repeat(f32::NEG_INFINITY);
    let all = points
        .iter()
        .copied()
        .chain(segments.iter().flatten().flat_map(|&(a, b)| [a, b]))
        .filter(|p| p.coords.iter().all(|c| c.is_finite()));
    for p in all {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    if lo.x > hi.x {
        return canvas;
    }
    let centre = 0.5 * (lo + hi);
    let extent = (hi - lo).max().max(1e-6);
    let scale = 0.9 * size as f32 / extent;
    let half = 0.5 * size as f32;
    // View 0: (x, z); view 1: (x, y).
    let to_px = |p: &Point3<f32>, view: usize| -> (i64, i64) {
        let d = p.coords - centre;
        let v = if view == 0 { d.z } else { d.y };
        let x = (view * size) as f32 + half + d.x * scale;
        let y = half - v * scale;
        (x.round() as i64, y.round() as i64)
    };
    for view in 0..2 {
        for p in points {
            let (x, y) = to_px(p, view);
            canvas.dot(x, y, 1, CLOUD_COLOR);
        }
        for (rank, segs) in segments.iter().enumerate().rev() {
            let color = rank_color(rank, segments.len());
            for (a, b) in segs {
                canvas.line(to_px(a, view), to_px(b, view), color);
            }
        }
    }
    canvas.line((size as i64, 0), (size as i64, size as i64 - 1), AXIS_COLOR);
    canvas
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_grasp_is_drawn_where_its_fingers_are() {
        // A cloud in the unit cube's x-z square, a grasp approaching along −z from above,
        // closing along x: in the front view its palm bar is a horizontal red line above
        // the cloud.
        let points: Vec<Point3<f32>> = (0..100)
            .map(|i| Point3::new((i % 10) as f32 * 0.01, 0.0, (i / 10) as f32 * 0.01))
            .collect();
        let hand = HandGeometry::default();
        let g = Grasp::from_axes(
            Point3::new(0.045, 0.0, 0.2),
            -Vector3::z(),
            Vector3::x(),
            0.06,
        )
        .unwrap();
        let size = 200;
        let canvas = draw_grasps(&points, &[g], &hand, size);
        // Bounding box: x in [-0.0128, 0.1028], z in [0, 0.2 + 0.0625], so extent is z's.
        let lo_z = 0.0f32;
        let hi_z = 0.2 + 0.5 * hand.hand_depth;
        let extent = hi_z - lo_z;
        let scale = 0.9 * size as f32 / extent;
        let row = (0.5 * size as f32 - (0.2 - 0.5 * (lo_z + hi_z)) * scale).round() as usize;
        let red = [214u8, 40, 40];
        let reds = (0..size)
            .filter(|&x| canvas.get(x as u32, row as u32) == Some(red))
            .count();
        let bar_px = ((0.06 + hand.finger_width) * scale).round() as usize;
        assert!(
            reds.abs_diff(bar_px) <= 2,
            "palm bar {reds} px, expected {bar_px}"
        );
        // Nothing red below the fingertips' row.
        let tip_row =
            (0.5 * size as f32 - (0.2 - hand.hand_depth - 0.5 * (lo_z + hi_z)) * scale) as usize;
        for y in (tip_row + 3)..size {
            for x in 0..size {
                assert_ne!(
                    canvas.get(x as u32, y as u32),
                    Some(red),
                    "red at ({x}, {y})"
                );
            }
        }
    }
}
