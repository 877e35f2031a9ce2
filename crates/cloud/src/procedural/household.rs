//! Kitchen-shelf objects: box, can, bottle and bowl (all but the box are
//! bodies of revolution about +z).

use std::f32::consts::FRAC_PI_2;

use nalgebra::Point3;
use rand_chacha::ChaCha8Rng;

use super::primitives::{MeshBuilder, Ring, cuboid, lathe};
use super::{LATHE_SEGMENTS, check, check_range, uniform};
use crate::error::Result;
use crate::mesh::{FaceDiagonal, TriangleMesh};

/// A closed box resting on z = 0, centred on the z axis, sides along the axes.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxParams {
    /// Side lengths in metres.
    pub size_x: f32,
    /// Side length along y, metres.
    pub size_y: f32,
    /// Side length along z (height), metres.
    pub size_z: f32,
}

impl BoxParams {
    /// Cracker box (0.16 × 0.06 × 0.21 m) to sugar box (0.09 × 0.04 × 0.18 m)
    /// proportions: x in [0.06, 0.20], y in [0.035, 0.10], z in [0.06, 0.22] m.
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        BoxParams {
            size_x: uniform(rng, 0.06, 0.20),
            size_y: uniform(rng, 0.035, 0.10),
            size_z: uniform(rng, 0.06, 0.22),
        }
    }

    /// Checks every side against its range; [`crate::CloudError::InvalidParameter`]
    /// names the first that fails.
    pub fn validate(&self) -> Result<()> {
        check_range("box.size_x", self.size_x, 1e-3, 2.0)?;
        check_range("box.size_y", self.size_y, 1e-3, 2.0)?;
        check_range("box.size_z", self.size_z, 1e-3, 2.0)
    }

    pub(crate) fn build(&self) -> Result<TriangleMesh> {
        let (hx, hy) = (self.size_x / 2.0, self.size_y / 2.0);
        let mut b = MeshBuilder::new();
        cuboid(
            &mut b,
            Point3::new(-hx, -hy, 0.0),
            Point3::new(hx, hy, self.size_z),
            FaceDiagonal::MinMax,
        );
        b.build()
    }
}

/// A closed cylinder standing on z = 0, tessellated with [`LATHE_SEGMENTS`]
/// sides (so its volume is that of the inscribed regular prism).
#[derive(Debug, Clone, PartialEq)]
pub struct CanParams {
    /// Radius of the cylinder, metres.
    pub radius: f32,
    /// Height of the cylinder, metres.
    pub height: f32,
}

impl CanParams {
    /// Tomato soup (r 0.034, h 0.10 m) to master chef can (r 0.051, h 0.14 m):
    /// radius in [0.03, 0.05], height in [0.07, 0.14] m.
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        CanParams {
            radius: uniform(rng, 0.03, 0.05),
            height: uniform(rng, 0.07, 0.14),
        }
    }

    /// Checks both parameters against their ranges; [`crate::CloudError::InvalidParameter`]
    /// names the first that fails.
    pub fn validate(&self) -> Result<()> {
        check_range("can.radius", self.radius, 1e-3, 1.0)?;
        check_range("can.height", self.height, 1e-3, 2.0)
    }

    pub(crate) fn build(&self) -> Result<TriangleMesh> {
        let (r, h) = (self.radius, self.height);
        let mut b = MeshBuilder::new();
        lathe(
            &mut b,
            &[
                Ring::circle(0.0, 0.0),
                Ring::circle(r, 0.0),
                Ring::circle(r, h),
                Ring::circle(0.0, h),
            ],
            LATHE_SEGMENTS,
            |_, _| false,
        );
        b.build()
    }
}

/// A bottle like YCB's bleach cleanser or mustard: a body whose cross-section is
/// a superellipse (rounded rectangle) with a filleted bottom, a domed shoulder
/// narrowing to a round neck, and a wider cap with a rounded top. Heights are
/// stacked: body, shoulder, neck, cap.
#[derive(Debug, Clone, PartialEq)]
pub struct BottleParams {
    /// Body half-widths along x and y, metres.
    pub body_half_x: f32,
    /// Body half-width along y, metres.
    pub body_half_y: f32,
    /// Superellipse exponent of the body's cross-section: 2 is an ellipse,
    /// larger is boxier.
    pub body_exponent: f32,
    /// Height of the body, metres.
    pub body_height: f32,
    /// Height of the domed shoulder, metres.
    pub shoulder_height: f32,
    /// Height of the neck, metres.
    pub neck_height: f32,
    /// Radius of the neck, metres.
    pub neck_radius: f32,
    /// Height of the cap, metres.
    pub cap_height: f32,
    /// Radius of the cap, metres.
    pub cap_radius: f32,
}

impl BottleParams {
    /// Mustard (0.095 × 0.058 × 0.19 m) to bleach cleanser (0.10 × 0.065 ×
    /// 0.25 m): total height in [0.12, 0.265] m.
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        let body_half_x = uniform(rng, 0.035, 0.05);
        let body_half_y = uniform(rng, 0.022, 0.035);
        let neck_radius = uniform(rng, 0.011, 0.017);
        BottleParams {
            body_half_x,
            body_half_y,
            body_exponent: uniform(rng, 2.0, 3.5),
            body_height: uniform(rng, 0.07, 0.16),
            shoulder_height: uniform(rng, 0.025, 0.05),
            neck_height: uniform(rng, 0.008, 0.02),
            neck_radius,
            cap_height: uniform(rng, 0.015, 0.035),
            cap_radius: neck_radius + uniform(rng, 0.002, 0.005),
        }
    }

    /// Total height: body, shoulder, neck and cap, metres.
    pub fn height(&self) -> f32 {
        self.body_height + self.shoulder_height + self.neck_height + self.cap_height
    }

    fn bottom_fillet(&self) -> f32 {
        (0.25 * self.body_half_x.min(self.body_half_y)).min(0.006)
    }

    fn cap_fillet(&self) -> f32 {
        (0.3 * self.cap_radius).min(0.4 * self.cap_height)
    }

    /// Checks every parameter against its range and the parts against each other;
    /// [`crate::CloudError::InvalidParameter`] names the first that fails.
    pub fn validate(&self) -> Result<()> {
        check_range("bottle.body_half_x", self.body_half_x, 2e-3, 1.0)?;
        check_range("bottle.body_half_y", self.body_half_y, 2e-3, 1.0)?;
        check_range("bottle.body_exponent", self.body_exponent, 2.0, 8.0)?;
        check_range("bottle.body_height", self.body_height, 2e-3, 2.0)?;
        check_range("bottle.shoulder_height", self.shoulder_height, 1e-3, 1.0)?;
        check_range("bottle.neck_height", self.neck_height, 1e-3, 1.0)?;
        check_range("bottle.neck_radius", self.neck_radius, 1e-3, 1.0)?;
        check_range("bottle.cap_height", self.cap_height, 1e-3, 1.0)?;
        check_range("bottle.cap_radius", self.cap_radius, 1e-3, 1.0)?;
        let body_min = self.body_half_x.min(self.body_half_y);
        check(
            self.neck_radius < 0.95 * body_min,
            "bottle.neck_radius",
            || {
                format!(
                    "{} m must be below 95 % of the body's smaller half-width {body_min} m",
                    self.neck_radius
                )
            },
        )?;
        check(
            self.cap_radius >= self.neck_radius + 5e-4,
            "bottle.cap_radius",
            || {
                format!(
                    "{} m must exceed the neck radius {} m by at least 0.5 mm",
                    self.cap_radius, self.neck_radius
                )
            },
        )?;
        check(
            self.body_height > 2.0 * self.bottom_fillet(),
            "bottle.body_height",
            || {
                format!(
                    "{} m leaves no straight wall above the bottom fillet",
                    self.body_height
                )
            },
        )
    }

    pub(crate) fn build(&self) -> Result<TriangleMesh> {
        let (rx, ry, e) = (self.body_half_x, self.body_half_y, self.body_exponent);
        let body = |rx: f32, ry: f32, z: f32, exponent: f32| Ring {
            rx,
            ry,
            z,
            exponent,
        };
        let f = self.bottom_fillet();
        let mut profile = vec![Ring::circle(0.0, 0.0)];
        for k in 0..=3 {
            let a = -FRAC_PI_2 + FRAC_PI_2 * k as f32 / 3.0;
            let inset = f - f * a.cos();
            profile.push(body(rx - inset, ry - inset, f + f * a.sin(), e));
        }
        profile.push(body(rx, ry, self.body_height, e));
        let rn = self.neck_radius;
        for k in 1..=8 {
            let u = FRAC_PI_2 * k as f32 / 8.0;
            let w = u.cos();
            profile.push(body(
                rn + (rx - rn) * w,
                rn + (ry - rn) * w,
                self.body_height + self.shoulder_height * u.sin(),
                2.0 + (e - 2.0) * w,
            ));
        }
        let neck_top = self.body_height + self.shoulder_height + self.neck_height;
        profile.push(Ring::circle(rn, neck_top));
        let (rc, cf, top) = (self.cap_radius, self.cap_fillet(), self.height());
        profile.push(Ring::circle(rc, neck_top));
        for k in 0..=3 {
            let a = FRAC_PI_2 * k as f32 / 3.0;
            profile.push(Ring::circle(
                rc - cf + cf * a.cos(),
                top - cf + cf * a.sin(),
            ));
        }
        profile.push(Ring::circle(0.0, top));
        let mut b = MeshBuilder::new();
        lathe(&mut b, &profile, LATHE_SEGMENTS, |_, _| false);
        b.build()
    }
}

/// An open bowl like YCB's (024, 0.16 m across, 0.055 m tall): a flat foot of
/// `foot_radius`, a quarter-elliptic wall of constant thickness out to
/// `rim_radius`, and a half-round rim whose top is at `height`.
#[derive(Debug, Clone, PartialEq)]
pub struct BowlParams {
    /// Outer radius at the rim, metres.
    pub rim_radius: f32,
    /// Radius of the flat foot, metres.
    pub foot_radius: f32,
    /// Height of the rim's top above z = 0, metres.
    pub height: f32,
    /// Thickness of the wall, metres.
    pub wall_thickness: f32,
}

impl BowlParams {
    /// Rim radius in [0.065, 0.085] m, foot 40–55 % of it, height [0.045,
    /// 0.065] m, wall [3, 6] mm.
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        let rim_radius = uniform(rng, 0.065, 0.085);
        BowlParams {
            rim_radius,
            foot_radius: rim_radius * uniform(rng, 0.4, 0.55),
            height: uniform(rng, 0.045, 0.065),
            wall_thickness: uniform(rng, 0.003, 0.006),
        }
    }

    /// Checks every parameter against its range and the parts against each other;
    /// [`crate::CloudError::InvalidParameter`] names the first that fails.
    pub fn validate(&self) -> Result<()> {
        check_range("bowl.rim_radius", self.rim_radius, 5e-3, 1.0)?;
        check_range("bowl.foot_radius", self.foot_radius, 1e-3, 1.0)?;
        check_range("bowl.height", self.height, 2e-3, 1.0)?;
        check_range("bowl.wall_thickness", self.wall_thickness, 5e-4, 0.2)?;
        let t = self.wall_thickness;
        check(
            self.foot_radius + 2.0 * t < self.rim_radius,
            "bowl.foot_radius",
            || {
                format!(
                    "{} m must be at least two walls ({t} m each) inside the rim radius {} m",
                    self.foot_radius, self.rim_radius
                )
            },
        )?;
        // The inner wall is the outer one offset by the thickness: it only
        // stays a simple curve while the wall is thinner than the outer curve's
        // tightest radius of curvature.
        let (a, b) = (self.rim_radius - self.foot_radius, self.height - t / 2.0);
        check(
            b > 2.0 * t && 2.0 * t < (a * a / b).min(b * b / a),
            "bowl.wall_thickness",
            || format!("{t} m is too thick for a {a} m wide, {b} m tall wall curve"),
        )
    }

    pub(crate) fn build(&self) -> Result<TriangleMesh> {
        const CURVE: usize = 12;
        const RIM: usize = 6;
        let t = self.wall_thickness;
        let (foot, a, b) = (
            self.foot_radius,
            self.rim_radius - self.foot_radius,
            self.height - t / 2.0,
        );
        let outer = |phi: f32| (foot + a * phi.sin(), b * (1.0 - phi.cos()));
        let inner = |phi: f32| {
            let (r, z) = outer(phi);
            let (dr, dz) = (a * phi.cos(), b * phi.sin());
            let len = (dr * dr + dz * dz).sqrt();
            (r - t * dz / len, z + t * dr / len)
        };
        let phi = |k: usize| FRAC_PI_2 * k as f32 / CURVE as f32;
        let mut profile = vec![Ring::circle(0.0, 0.0)];
        profile.extend((0..=CURVE).map(|k| {
            let (r, z) = outer(phi(k));
            Ring::circle(r, z)
        }));
        let (rim_c, rim_r) = (self.rim_radius - t / 2.0, t / 2.0);
        profile.extend((1..=RIM).map(|k| {
            let beta = std::f32::consts::PI * k as f32 / RIM as f32;
            Ring::circle(rim_c + rim_r * beta.cos(), b + rim_r * beta.sin())
        }));
        profile.extend((0..CURVE).rev().map(|k| {
            let (r, z) = inner(phi(k));
            Ring::circle(r, z)
        }));
        profile.push(Ring::circle(0.0, t));
        let mut bld = MeshBuilder::new();
        lathe(&mut bld, &profile, LATHE_SEGMENTS, |_, _| false);
        bld.build()
    }
}
