//! The banana: a round tube swept along a circular arc lying on the table, fat
//! in the middle, tapering to a rounded tip at one end and to a stem with a
//! flat cut at the other.

use std::f32::consts::PI;

use nalgebra::{Point3, Vector3};
use rand_chacha::ChaCha8Rng;

use super::primitives::{MeshBuilder, SweepSample, sweep};
use super::{check, check_range, uniform};
use crate::error::Result;
use crate::mesh::TriangleMesh;

/// Rings along the centreline and vertices around each.
const PATH_RINGS: usize = 48;
const SEGMENTS: usize = 20;
/// Fraction of the centreline taken by the fruit; the rest is stem.
const BODY_FRACTION: f32 = 0.88;

/// A banana like YCB's 011 (about 0.19 m along its curve, 0.036 m thick).
/// The arc lies in the xy-plane, bending towards +y, with its ends lifted by
/// `end_lift` as a banana rests on its belly.
#[derive(Debug, Clone, PartialEq)]
pub struct BananaParams {
    /// Length of the centreline, metres.
    pub length: f32,
    /// Angle the centreline turns through from tip to stem, radians.
    pub bend: f32,
    /// Largest radius of the fruit's cross-section, metres.
    pub max_radius: f32,
    /// Radius of the stem, metres.
    pub stem_radius: f32,
    /// Height the ends are lifted above the belly, metres.
    pub end_lift: f32,
}

impl BananaParams {
    /// Length [0.16, 0.22] m, bend [0.7, 1.3] rad, radius [0.016, 0.021] m.
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        BananaParams {
            length: uniform(rng, 0.16, 0.22),
            bend: uniform(rng, 0.7, 1.3),
            max_radius: uniform(rng, 0.016, 0.021),
            stem_radius: uniform(rng, 0.004, 0.006),
            end_lift: uniform(rng, 0.005, 0.015),
        }
    }

    /// Checks every parameter against its range and the parts against each other;
    /// [`crate::CloudError::InvalidParameter`] names the first that fails.
    pub fn validate(&self) -> Result<()> {
        check_range("banana.length", self.length, 0.01, 2.0)?;
        check_range("banana.bend", self.bend, 0.0, PI)?;
        check_range("banana.max_radius", self.max_radius, 1e-3, 0.5)?;
        check_range("banana.stem_radius", self.stem_radius, 2e-4, 0.5)?;
        check_range("banana.end_lift", self.end_lift, 0.0, 1.0)?;
        check(
            self.stem_radius <= 0.8 * self.max_radius,
            "banana.stem_radius",
            || {
                format!(
                    "{} m must be at most 80 % of the max radius {} m",
                    self.stem_radius, self.max_radius
                )
            },
        )?;
        check(
            self.bend * self.max_radius * 1.2 < self.length,
            "banana.bend",
            || {
                format!(
                    "{} rad bends a {} m long banana tighter than its radius",
                    self.bend, self.length
                )
            },
        )?;
        check(
            self.max_radius * 4.0 < self.length,
            "banana.max_radius",
            || {
                format!(
                    "{} m is too thick for a {} m long banana",
                    self.max_radius, self.length
                )
            },
        )
    }

    /// Centreline point at arc-length fraction `s` (before resting on the table).
    fn centre(&self, s: f32) -> Point3<f32> {
        let z = self.end_lift * (2.0 * s - 1.0).powi(2);
        if self.bend < 1e-4 {
            return Point3::new(self.length * (s - 0.5), 0.0, z);
        }
        let radius = self.length / self.bend;
        let psi = (s - 0.5) * self.bend;
        Point3::new(radius * psi.sin(), radius * (1.0 - psi.cos()), z)
    }

    fn radius(&self, s: f32) -> f32 {
        let body = self.max_radius * (PI * (s / BODY_FRACTION).min(1.0)).sin().max(0.0).powf(0.6);
        if s < BODY_FRACTION / 2.0 {
            body
        } else {
            body.max(self.stem_radius)
        }
    }

    pub(crate) fn build(&self) -> Result<TriangleMesh> {
        let mut path = vec![SweepSample {
            centre: self.centre(0.0),
            a: 0.0,
            b: 0.0,
        }];
        // Denser towards the tip, where the radius grows fastest.
        path.extend((1..=PATH_RINGS).map(|k| {
            let s = (k as f32 / PATH_RINGS as f32).powf(1.4);
            let r = self.radius(s);
            SweepSample {
                centre: self.centre(s),
                a: r,
                b: r,
            }
        }));
        // A pole in the plane of the last ring: the stem's flat cut.
        path.push(SweepSample {
            centre: self.centre(1.0),
            a: 0.0,
            b: 0.0,
        });
        let mut b = MeshBuilder::new();
        sweep(&mut b, &path, SEGMENTS, Vector3::z());
        b.centre_on_base();
        b.build()
    }
}
