//! Tools: the power drill and the scissors. Both are unions of separately
//! closed parts that overlap where they join (see the module documentation of
//! [`crate::procedural`]).

use std::f32::consts::{FRAC_PI_2, TAU};

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand_chacha::ChaCha8Rng;

use super::primitives::{
    MeshBuilder, Ring, SweepSample, cuboid, extrude_annulus, extrude_polygon, lathe, polygon_area2,
    sweep,
};
use super::{check, check_range, uniform};
use crate::error::Result;
use crate::mesh::{FaceDiagonal, TriangleMesh};

const DRILL_SEGMENTS: usize = 32;

/// A cordless drill like YCB's 035 standing on its battery: a battery box, a
/// grip of elliptical cross-section rising from it, a motor barrel along +x on
/// top of the grip with a domed back, a chuck in front of the barrel and a
/// trigger under it.
#[derive(Debug, Clone, PartialEq)]
pub struct DrillParams {
    /// Battery extent along x, metres.
    pub battery_length: f32,
    /// Battery extent along y, metres.
    pub battery_width: f32,
    /// Battery extent along z, metres.
    pub battery_height: f32,
    /// From the battery's top to the barrel's axis.
    pub grip_length: f32,
    /// Half-extents of the grip's cross-section along x and y.
    pub grip_half_x: f32,
    /// Half-extent of the grip's cross-section along y, metres.
    pub grip_half_y: f32,
    /// How far the grip's top is ahead (+x) of its bottom; negative leans back.
    pub grip_lean: f32,
    /// Radius of the motor barrel, metres.
    pub barrel_radius: f32,
    /// Length of the motor barrel along x, metres.
    pub barrel_length: f32,
    /// Radius of the chuck, metres.
    pub chuck_radius: f32,
    /// Length of the chuck along x, metres.
    pub chuck_length: f32,
}

impl DrillParams {
    /// Battery 0.07–0.09 × 0.055–0.07 × 0.025–0.035 m, grip 0.08–0.11 m long,
    /// barrel r 0.027–0.033 m × 0.13–0.17 m, chuck r 0.012–0.017 m.
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        DrillParams {
            battery_length: uniform(rng, 0.07, 0.09),
            battery_width: uniform(rng, 0.055, 0.07),
            battery_height: uniform(rng, 0.025, 0.035),
            grip_length: uniform(rng, 0.08, 0.11),
            grip_half_x: uniform(rng, 0.018, 0.023),
            grip_half_y: uniform(rng, 0.013, 0.017),
            grip_lean: uniform(rng, -0.02, 0.0),
            barrel_radius: uniform(rng, 0.027, 0.033),
            barrel_length: uniform(rng, 0.13, 0.17),
            chuck_radius: uniform(rng, 0.012, 0.017),
            chuck_length: uniform(rng, 0.035, 0.055),
        }
    }

    /// Checks every parameter against its range and the parts against each other;
    /// [`crate::CloudError::InvalidParameter`] names the first that fails.
    pub fn validate(&self) -> Result<()> {
        check_range("drill.battery_length", self.battery_length, 5e-3, 1.0)?;
        check_range("drill.battery_width", self.battery_width, 5e-3, 1.0)?;
        check_range("drill.battery_height", self.battery_height, 2e-3, 1.0)?;
        check_range("drill.grip_length", self.grip_length, 5e-3, 1.0)?;
        check_range("drill.grip_half_x", self.grip_half_x, 1e-3, 0.5)?;
        check_range("drill.grip_half_y", self.grip_half_y, 1e-3, 0.5)?;
        check_range("drill.grip_lean", self.grip_lean, -1.0, 1.0)?;
        check_range("drill.barrel_radius", self.barrel_radius, 2e-3, 0.5)?;
        check_range("drill.barrel_length", self.barrel_length, 1e-2, 2.0)?;
        check_range("drill.chuck_radius", self.chuck_radius, 1e-3, 0.5)?;
        check_range("drill.chuck_length", self.chuck_length, 5e-3, 1.0)?;
        // The grip's ends must be buried in the battery and the barrel, or the
        // union shows the grip's caps.
        check(
            self.grip_half_x < 0.5 * self.battery_length - 1e-3
                && self.grip_half_y < 0.5 * self.battery_width - 1e-3
                && self.grip_lean.abs() < 0.5 * self.grip_length,
            "drill.grip_half_x",
            || "the grip does not fit on the battery".to_string(),
        )?;
        check(
            self.grip_half_x.max(self.grip_half_y) < 0.9 * self.barrel_radius
                && self.grip_half_x < 0.25 * self.barrel_length,
            "drill.barrel_radius",
            || {
                format!(
                    "{} m is too thin for the grip to end inside the barrel",
                    self.barrel_radius
                )
            },
        )?;
        check(
            self.chuck_radius < 0.7 * self.barrel_radius,
            "drill.chuck_radius",
            || {
                format!(
                    "{} m must be under 70 % of the barrel radius {} m",
                    self.chuck_radius, self.barrel_radius
                )
            },
        )
    }

    pub(crate) fn build(&self) -> Result<TriangleMesh> {
        let mut b = MeshBuilder::new();
        let (bl, bw, bh) = (self.battery_length, self.battery_width, self.battery_height);
        cuboid(
            &mut b,
            Point3::new(-bl / 2.0, -bw / 2.0, 0.0),
            Point3::new(bl / 2.0, bw / 2.0, bh),
            FaceDiagonal::MinMax,
        );

        let axis_z = bh + self.grip_length;
        let (grip_bottom, grip_top) = (
            Point3::new(0.0, 0.0, 0.5 * bh),
            Point3::new(self.grip_lean, 0.0, axis_z),
        );
        let grip = |c: Point3<f32>, r: f32| SweepSample {
            centre: c,
            a: r * self.grip_half_x,
            b: r * self.grip_half_y,
        };
        sweep(
            &mut b,
            &[
                grip(grip_bottom, 0.0),
                grip(grip_bottom, 1.0),
                grip(grip_top, 1.0),
                grip(grip_top, 0.0),
            ],
            DRILL_SEGMENTS,
            Vector3::x(),
        );

        // Lathes are built along +z and turned onto +x (z → x, x → -z).
        let along_x = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2);
        let (rb, lb) = (self.barrel_radius, self.barrel_length);
        let barrel_back = self.grip_lean - 0.35 * lb;
        let dome = 0.6 * rb;
        let taper = 0.15 * lb;
        let barrel_ring = |r: f32, z: f32| Ring {
            rx: r,
            ry: 0.9 * r,
            z,
            exponent: 2.0,
        };
        let mut profile = vec![barrel_ring(0.0, 0.0)];
        profile.extend((1..=4).map(|k| {
            let a = -FRAC_PI_2 + FRAC_PI_2 * k as f32 / 4.0;
            barrel_ring(rb * a.cos(), dome + dome * a.sin())
        }));
        profile.push(barrel_ring(rb, lb - taper));
        profile.push(barrel_ring(0.8 * rb, lb));
        profile.push(barrel_ring(0.0, lb));
        let first = b.vertex_count();
        lathe(&mut b, &profile, DRILL_SEGMENTS, |_, _| false);
        b.transform_from(
            first,
            &Isometry3::from_parts(Translation3::new(barrel_back, 0.0, axis_z), along_x),
        );

        let (rc, lc) = (self.chuck_radius, self.chuck_length);
        let first = b.vertex_count();
        lathe(
            &mut b,
            &[
                Ring::circle(0.0, 0.0),
                Ring::circle(rc, 0.0),
                Ring::circle(rc, 0.6 * lc),
                Ring::circle(0.7 * rc, 0.8 * lc),
                Ring::circle(0.45 * rc, lc),
                Ring::circle(0.0, lc),
            ],
            DRILL_SEGMENTS,
            |_, _| false,
        );
        // The chuck starts a few millimetres inside the barrel's front face.
        let chuck_start = barrel_back + lb - (0.1 * lc).min(0.004);
        b.transform_from(
            first,
            &Isometry3::from_parts(Translation3::new(chuck_start, 0.0, axis_z), along_x),
        );

        let trigger_back = self.grip_lean + 0.6 * self.grip_half_x;
        let trigger_z = axis_z - 0.9 * rb;
        cuboid(
            &mut b,
            Point3::new(trigger_back, -0.005, trigger_z - 0.022),
            Point3::new(
                trigger_back + 0.4 * self.grip_half_x + 0.012,
                0.005,
                trigger_z + 0.004,
            ),
            FaceDiagonal::MinMax,
        );
        b.centre_on_base();
        b.build()
    }
}

/// Vertices around the finger loops.
const RING_SEGMENTS: usize = 24;
/// Samples along a blade's curved back.
const BLADE_SAMPLES: usize = 10;
const PIVOT_RADIUS: f32 = 0.003;
/// Clearance between the two halves, bridged by the pivot screw.
const HALF_GAP: f32 = 4e-4;

/// Closed scissors like YCB's 037 lying flat: two halves stacked in z, each a
/// blade (pointing +x from the pivot), a shank and a finger loop (towards -x),
/// mirrored across the x axis, held by a pivot screw through both.
#[derive(Debug, Clone, PartialEq)]
pub struct ScissorsParams {
    /// Pivot to tip, metres.
    pub blade_length: f32,
    /// Blade height at the pivot.
    pub blade_width: f32,
    /// Pivot to the finger loops' centres, along -x.
    pub handle_length: f32,
    /// Distance of each loop's centre from the x axis.
    pub loop_offset: f32,
    /// Inner radii of the lower half's and the upper half's loop.
    pub loop_inner_radius: [f32; 2],
    /// Radial width of the loops' band.
    pub loop_band: f32,
    /// Thickness of each half.
    pub thickness: f32,
}

impl ScissorsParams {
    /// Blades 0.08–0.11 m, loops r 9–13 mm, halves 2–3 mm thick.
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        ScissorsParams {
            blade_length: uniform(rng, 0.08, 0.11),
            blade_width: uniform(rng, 0.012, 0.018),
            handle_length: uniform(rng, 0.055, 0.075),
            loop_offset: uniform(rng, 0.02, 0.028),
            loop_inner_radius: [uniform(rng, 0.009, 0.013), uniform(rng, 0.009, 0.013)],
            loop_band: uniform(rng, 0.0035, 0.005),
            thickness: uniform(rng, 0.002, 0.003),
        }
    }

    /// How far a blade reaches behind the pivot.
    fn blade_back(&self) -> f32 {
        0.8 * self.blade_width
    }

    /// Checks every parameter against its range and the parts against each other;
    /// [`crate::CloudError::InvalidParameter`] names the first that fails.
    pub fn validate(&self) -> Result<()> {
        check_range("scissors.blade_length", self.blade_length, 5e-3, 1.0)?;
        check_range("scissors.blade_width", self.blade_width, 2e-3, 0.5)?;
        check_range("scissors.handle_length", self.handle_length, 5e-3, 1.0)?;
        check_range("scissors.loop_offset", self.loop_offset, 0.0, 1.0)?;
        check_range(
            "scissors.loop_inner_radius[0]",
            self.loop_inner_radius[0],
            1e-3,
            0.5,
        )?;
        check_range(
            "scissors.loop_inner_radius[1]",
            self.loop_inner_radius[1],
            1e-3,
            0.5,
        )?;
        check_range("scissors.loop_band", self.loop_band, 5e-4, 0.5)?;
        check_range("scissors.thickness", self.thickness, 5e-4, 0.05)?;
        // The screw must sit inside both blades.
        check(
            self.blade_width > 3.0 * PIVOT_RADIUS,
            "scissors.blade_width",
            || {
                format!(
                    "{} m is too narrow for the {PIVOT_RADIUS} m pivot",
                    self.blade_width
                )
            },
        )?;
        let outer = |i: usize| self.loop_inner_radius[i] + self.loop_band;
        check(
            2.0 * self.loop_offset > outer(0) + outer(1) + 1e-3,
            "scissors.loop_offset",
            || {
                format!(
                    "{} m puts the two finger loops into each other",
                    self.loop_offset
                )
            },
        )?;
        let to_pivot = self.handle_length.hypot(self.loop_offset);
        check(
            to_pivot > outer(0).max(outer(1)) + self.blade_back() + 1e-3,
            "scissors.handle_length",
            || format!("{} m puts a finger loop over the pivot", self.handle_length),
        )
    }

    /// The lower half's outlines, counter-clockwise: blade, shank, and the
    /// loop's outer and inner circles. The upper half is their mirror image.
    fn half_outlines(&self, loop_inner: f32) -> [Vec<Point2<f32>>; 4] {
        let (len, w, back) = (self.blade_length, self.blade_width, self.blade_back());
        let drop = 0.4 * w;
        let mut blade = vec![Point2::new(-back, -drop), Point2::new(len, 0.0)];
        blade.extend((1..=BLADE_SAMPLES).map(|k| {
            let u = 1.0 - k as f32 / BLADE_SAMPLES as f32;
            Point2::new(-back + (len + back) * u, w * (1.0 - u.powf(1.6)))
        }));

        let centre = Point2::new(-self.handle_length, -self.loop_offset);
        let (ri, ro) = (loop_inner, loop_inner + self.loop_band);
        let mid = 0.5 * (ri + ro);
        let towards_pivot = (-centre.coords).normalize();
        let across = Vector2::new(-towards_pivot.y, towards_pivot.x);
        let attach = centre + towards_pivot * mid;
        // The shank's end stays on the loop's band, clear of the finger hole.
        let end_half = (0.9 * (ro * ro - mid * mid).sqrt()).min(0.004);
        let start_half = 0.55 * w;
        let shank = vec![
            Point2::origin() - across * start_half,
            Point2::origin() + across * start_half,
            attach + across * end_half,
            attach - across * end_half,
        ];
        let shank = ccw(shank);
        let circle = |r: f32| -> Vec<Point2<f32>> {
            (0..RING_SEGMENTS)
                .map(|j| {
                    let (s, c) = (TAU * j as f32 / RING_SEGMENTS as f32).sin_cos();
                    centre + Vector2::new(c, s) * r
                })
                .collect()
        };
        [blade, shank, circle(ro), circle(ri)]
    }

    pub(crate) fn build(&self) -> Result<TriangleMesh> {
        let t = self.thickness;
        let mut b = MeshBuilder::new();
        for (half, z0) in [(0usize, 0.0f32), (1, t + HALF_GAP)] {
            let [blade, shank, outer, inner] = self.half_outlines(self.loop_inner_radius[half]);
            let mirror = |p: Vec<Point2<f32>>| -> Vec<Point2<f32>> {
                if half == 0 {
                    p
                } else {
                    ccw(p.into_iter().map(|q| Point2::new(q.x, -q.y)).collect())
                }
            };
            extrude_polygon(&mut b, &mirror(blade), z0, z0 + t)?;
            extrude_polygon(&mut b, &mirror(shank), z0, z0 + t)?;
            extrude_annulus(&mut b, &mirror(outer), &mirror(inner), z0, z0 + t);
        }
        lathe(
            &mut b,
            &[
                Ring::circle(0.0, 0.5 * t),
                Ring::circle(PIVOT_RADIUS, 0.5 * t),
                Ring::circle(PIVOT_RADIUS, 2.0 * t + HALF_GAP + 8e-4),
                Ring::circle(0.0, 2.0 * t + HALF_GAP + 8e-4),
            ],
            RING_SEGMENTS,
            |_, _| false,
        );
        b.centre_on_base();
        b.build()
    }
}

/// The polygon in counter-clockwise order (mirroring reverses it).
fn ccw(mut p: Vec<Point2<f32>>) -> Vec<Point2<f32>> {
    if polygon_area2(&p) < 0.0 {
        p.reverse();
    }
    p
}
