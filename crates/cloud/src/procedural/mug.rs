//! The mug: an open thick-walled body of revolution with a handle that is part
//! of the same closed surface. The handle is a tube swept along a half-ellipse;
//! each of its open ends is stitched to a rectangular hole cut in the outer wall,
//! so the mesh is one genus-1 surface rather than two overlapping parts.

use std::f32::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Point3, Vector3};
use rand_chacha::ChaCha8Rng;

use super::primitives::{
    MeshBuilder, Ring, RingVertices, SweepSample, bridge, lathe, ring_vertex, sweep,
};
use super::{LATHE_SEGMENTS, check, check_range, uniform};
use crate::error::Result;
use crate::mesh::TriangleMesh;

/// Samples along the handle's centreline and around its cross-section.
const HANDLE_PATH_SAMPLES: usize = 20;
const HANDLE_SEGMENTS: usize = 16;
/// The handle's holes in the wall are this much larger than its cross-section,
/// so the stitched band flares like a fillet where handle meets wall.
const HOLE_FLARE: f32 = 1.3;

/// A mug like YCB's 025 (body about 0.08 m across and 0.08 m tall). The body's
/// axis is +z through the origin; the handle lies in the xz-plane on the +x
/// side, attached at heights `handle_centre_z ± handle_span / 2`.
#[derive(Debug, Clone, PartialEq)]
pub struct MugParams {
    /// Radius of the body's outer wall, metres.
    pub outer_radius: f32,
    /// Height of the body, metres.
    pub height: f32,
    /// Side wall thickness (metres); the rim is a half-round of this width.
    pub wall_thickness: f32,
    /// Thickness of the bottom, metres.
    pub bottom_thickness: f32,
    /// Height of the midpoint between the handle's two attachments.
    pub handle_centre_z: f32,
    /// Vertical distance between the handle's two attachments (centreline).
    pub handle_span: f32,
    /// How far the handle's centreline reaches out from the outer wall.
    pub handle_reach: f32,
    /// Half-extent of the handle's elliptical cross-section across the handle
    /// (along y) and within its plane.
    pub handle_half_width: f32,
    /// Half-extent of the cross-section within the handle's plane, metres.
    pub handle_half_thickness: f32,
}

impl MugParams {
    /// Outer radius [0.037, 0.045], height [0.075, 0.10], wall [3, 5] mm,
    /// handle reaching [0.022, 0.032] m out.
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        let height = uniform(rng, 0.075, 0.10);
        MugParams {
            outer_radius: uniform(rng, 0.037, 0.045),
            height,
            wall_thickness: uniform(rng, 0.003, 0.005),
            bottom_thickness: uniform(rng, 0.005, 0.009),
            handle_centre_z: height * uniform(rng, 0.48, 0.52),
            handle_span: height * uniform(rng, 0.4, 0.5),
            handle_reach: uniform(rng, 0.022, 0.032),
            handle_half_width: uniform(rng, 0.006, 0.009),
            handle_half_thickness: uniform(rng, 0.004, 0.006),
        }
    }

    fn outer_fillet(&self) -> f32 {
        (0.5 * self.bottom_thickness).min(0.003)
    }

    fn inner_fillet(&self) -> f32 {
        (0.25 * (self.outer_radius - self.wall_thickness)).min(0.003)
    }

    /// How far the handle's ends stand off the wall; the stitched band between
    /// the hole and the tube end spans this gap.
    fn standoff(&self) -> f32 {
        0.8 * self.handle_half_thickness
    }

    /// Half-height of the holes cut for the handle.
    fn hole_half_height(&self) -> f32 {
        1.5 * self.handle_half_thickness
    }

    /// Half the number of columns of the holes cut for the handle.
    fn hole_half_columns(&self) -> usize {
        let dtheta = TAU / LATHE_SEGMENTS as f32;
        let half_width = (1.5 * self.handle_half_width / self.outer_radius).min(1.0);
        (half_width.asin() / dtheta).ceil().max(1.0) as usize
    }

    /// Checks every parameter against its range and the parts against each other;
    /// [`crate::CloudError::InvalidParameter`] names the first that fails.
    pub fn validate(&self) -> Result<()> {
        check_range("mug.outer_radius", self.outer_radius, 5e-3, 1.0)?;
        check_range("mug.height", self.height, 5e-3, 2.0)?;
        check_range("mug.wall_thickness", self.wall_thickness, 5e-4, 0.5)?;
        check_range("mug.bottom_thickness", self.bottom_thickness, 5e-4, 0.5)?;
        check_range("mug.handle_centre_z", self.handle_centre_z, 0.0, 2.0)?;
        check_range("mug.handle_span", self.handle_span, 1e-3, 2.0)?;
        check_range("mug.handle_reach", self.handle_reach, 1e-3, 1.0)?;
        check_range("mug.handle_half_width", self.handle_half_width, 5e-4, 0.5)?;
        check_range(
            "mug.handle_half_thickness",
            self.handle_half_thickness,
            5e-4,
            0.5,
        )?;
        let (r, t) = (self.outer_radius, self.wall_thickness);
        check(
            r - t - self.inner_fillet() > 1e-3,
            "mug.wall_thickness",
            || format!("{t} m leaves no opening in a {r} m radius mug"),
        )?;
        let rim_start = self.height - t / 2.0;
        check(
            self.bottom_thickness + self.inner_fillet() + 1e-3 < rim_start,
            "mug.bottom_thickness",
            || {
                format!(
                    "{} m leaves no cavity in a {} m tall mug",
                    self.bottom_thickness, self.height
                )
            },
        )?;
        check(
            self.hole_half_columns() < LATHE_SEGMENTS / 4,
            "mug.handle_half_width",
            || {
                format!(
                    "{} m is too wide for a {r} m radius body",
                    self.handle_half_width
                )
            },
        )?;
        let (hz, half_span) = (self.hole_half_height(), self.handle_span / 2.0);
        let (bottom, top) = (
            self.handle_centre_z - half_span,
            self.handle_centre_z + half_span,
        );
        check(
            bottom - hz > self.outer_fillet() + 1e-3 && top + hz < rim_start - 1e-3,
            "mug.handle_span",
            || {
                format!(
                    "attachments at {bottom} m and {top} m (± {hz} m) do not fit on the straight wall"
                )
            },
        )?;
        check(bottom + hz < top - hz - 1e-3, "mug.handle_span", || {
            format!(
                "{} m is too short for a handle {} m thick",
                self.handle_span,
                2.0 * self.handle_half_thickness
            )
        })?;
        // The tube's inner side folds over itself where the centreline bends
        // tighter than the tube is thick; the tightest bend is at the ends.
        let reach = self.handle_reach - self.standoff();
        check(
            reach > 0.0 && reach * reach / half_span > 1.2 * self.handle_half_thickness,
            "mug.handle_reach",
            || {
                format!(
                    "{} m bends the handle tighter than its thickness",
                    self.handle_reach
                )
            },
        )
    }

    pub(crate) fn build(&self) -> Result<TriangleMesh> {
        let (r, h, t) = (self.outer_radius, self.height, self.wall_thickness);
        let (fo, fi, tb) = (
            self.outer_fillet(),
            self.inner_fillet(),
            self.bottom_thickness,
        );
        let (hz, half_span) = (self.hole_half_height(), self.handle_span / 2.0);
        let (z_top, z_bottom) = (
            self.handle_centre_z + half_span,
            self.handle_centre_z - half_span,
        );

        let mut profile = vec![Ring::circle(0.0, 0.0)];
        for k in 0..=3 {
            let a = -FRAC_PI_2 + FRAC_PI_2 * k as f32 / 3.0;
            profile.push(Ring::circle(r - fo + fo * a.cos(), fo + fo * a.sin()));
        }
        let bottom_hole_ring = profile.len();
        for z in [z_bottom - hz, z_bottom + hz, z_top - hz, z_top + hz] {
            profile.push(Ring::circle(r, z));
        }
        let top_hole_ring = bottom_hole_ring + 2;
        for k in 0..=6 {
            let beta = PI * k as f32 / 6.0;
            profile.push(Ring::circle(
                r - t / 2.0 + t / 2.0 * beta.cos(),
                h - t / 2.0 + t / 2.0 * beta.sin(),
            ));
        }
        for k in 0..=3 {
            let a = -FRAC_PI_2 * k as f32 / 3.0;
            profile.push(Ring::circle(
                r - t - fi + fi * a.cos(),
                tb + fi + fi * a.sin(),
            ));
        }
        profile.push(Ring::circle(0.0, tb));

        let k = self.hole_half_columns();
        let in_hole_columns = |j: usize| j < k || j >= LATHE_SEGMENTS - k;
        let mut b = MeshBuilder::new();
        let rings = lathe(&mut b, &profile, LATHE_SEGMENTS, |i, j| {
            (i == bottom_hole_ring || i == top_hole_ring) && in_hole_columns(j)
        });

        let standoff = self.standoff();
        let reach = self.handle_reach - standoff;
        let path: Vec<SweepSample> = (0..HANDLE_PATH_SAMPLES)
            .map(|s| {
                let phi = FRAC_PI_2 - PI * s as f32 / (HANDLE_PATH_SAMPLES - 1) as f32;
                SweepSample {
                    centre: Point3::new(
                        r + standoff + reach * phi.cos(),
                        0.0,
                        self.handle_centre_z + half_span * phi.sin(),
                    ),
                    a: self.handle_half_width,
                    b: self.handle_half_thickness,
                }
            })
            .collect();
        let (top_end, bottom_end) = sweep(&mut b, &path, HANDLE_SEGMENTS, Vector3::y());
        for (ring, end, z) in [
            (top_hole_ring, &top_end, z_top),
            (bottom_hole_ring, &bottom_end, z_bottom),
        ] {
            let hole = hole_loop(&rings, ring, k);
            round_hole(
                &mut b,
                &hole,
                r,
                z,
                HOLE_FLARE * self.handle_half_width,
                HOLE_FLARE * self.handle_half_thickness,
            );
            bridge(&mut b, &hole, end, Point3::new(r, 0.0, z), Vector3::x())?;
        }
        b.build()
    }
}

/// The boundary of the hole left between rings `i` and `i + 1` over columns
/// `-k..k`, as one loop of vertices.
fn hole_loop(rings: &[RingVertices], i: usize, k: usize) -> Vec<u32> {
    let k = k as isize;
    let (lo, hi) = (&rings[i], &rings[i + 1]);
    let mut out: Vec<u32> = (-k..k).map(|c| ring_vertex(lo, c)).collect();
    out.push(ring_vertex(lo, k));
    out.extend((-k + 1..=k).rev().map(|c| ring_vertex(hi, c)));
    out.push(ring_vertex(hi, -k));
    out
}

/// Moves the vertices of a rectangular hole's boundary (on the cylinder of
/// radius `r`) onto the ellipse of half-axes `half_width` (around the wall) and
/// `half_height` centred at height `z` on the +x side: the stitched band then
/// joins two similar ellipses instead of a rectangle and an ellipse. The
/// rectangle encloses the ellipse, so vertices only move into the hole and the
/// wall's quads around it stay unfolded.
fn round_hole(
    b: &mut MeshBuilder,
    hole: &[u32],
    r: f32,
    z: f32,
    half_width: f32,
    half_height: f32,
) {
    for &v in hole {
        let p = b.position(v);
        let (s, dz) = (r * p.y.atan2(p.x), p.z - z);
        let scale = 1.0 / ((s / half_width).powi(2) + (dz / half_height).powi(2)).sqrt();
        let theta = s * scale / r;
        b.set_position(
            v,
            Point3::new(r * theta.cos(), r * theta.sin(), z + dz * scale),
        );
    }
}
