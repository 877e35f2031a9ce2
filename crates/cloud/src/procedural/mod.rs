//! Procedural YCB-like objects, so the project has its own shape data on a
//! machine with no downloads.
//!
//! Each [`ProceduralObject`] draws its shape parameters from a seed
//! ([`ProceduralObject::sample_params`]) within metre ranges taken from the YCB
//! objects it imitates, and [`generate_with`] turns parameters into a mesh.
//!
//! Frame and units, as YCB's google_16k scans: metres, z up, the object resting
//! on the plane z = 0 (its lowest point is at z = 0), and the origin at the
//! centre of its base: the axis for bodies of revolution (the mug's handle sticks
//! out along +x), otherwise the centre of the xy bounding box.
//!
//! Meshes are closed (every undirected edge is shared by exactly two triangles),
//! consistently oriented with outward counter-clockwise triangles (positive
//! [`TriangleMesh::signed_volume`]), free of degenerate triangles, and at most a
//! few thousand triangles. The drill and the scissors are unions of separately
//! closed parts that overlap where they touch: right for surface sampling and
//! rendering, but their signed volume counts the overlaps twice and a uniform
//! surface sample puts a few percent of its points on the buried part surfaces.
//! The mug is a single genus-1 surface: its handle is stitched into holes in
//! the body wall.

mod banana;
mod household;
mod mug;
pub(crate) mod primitives;
mod tools;

use std::str::FromStr;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{CloudError, Result};
use crate::mesh::TriangleMesh;

pub use banana::BananaParams;
pub use household::{BottleParams, BowlParams, BoxParams, CanParams};
pub use mug::MugParams;
pub use tools::{DrillParams, ScissorsParams};

/// Angular resolution of the bodies of revolution (can, bottle, mug, bowl):
/// enough that a cylinder's cross-section is within 0.3 % of its circle's area.
pub const LATHE_SEGMENTS: usize = 48;

/// The object families, each imitating YCB objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ProceduralObject {
    /// A closed cardboard box: cracker, sugar, pudding box.
    Box,
    /// A closed cylinder: tomato soup, master chef, tuna can.
    Can,
    /// A bottle with a (super)elliptical body, shoulder, neck and cap: bleach
    /// cleanser, mustard.
    Bottle,
    /// An open thick-walled cylinder with a handle.
    Mug,
    /// An open thick-walled bowl with a rounded rim.
    Bowl,
    /// A curved, tapered tube with a stem.
    Banana,
    /// A power drill: battery, grip, motor barrel, chuck and trigger.
    Drill,
    /// Closed scissors lying flat: two crossed blades, two finger loops, a pivot.
    Scissors,
}

impl ProceduralObject {
    /// Every family, in declaration order.
    pub const ALL: [ProceduralObject; 8] = [
        ProceduralObject::Box,
        ProceduralObject::Can,
        ProceduralObject::Bottle,
        ProceduralObject::Mug,
        ProceduralObject::Bowl,
        ProceduralObject::Banana,
        ProceduralObject::Drill,
        ProceduralObject::Scissors,
    ];

    /// Lower-case name, as accepted (in any case) by [`FromStr`].
    pub fn name(&self) -> &'static str {
        match self {
            ProceduralObject::Box => "box",
            ProceduralObject::Can => "can",
            ProceduralObject::Bottle => "bottle",
            ProceduralObject::Mug => "mug",
            ProceduralObject::Bowl => "bowl",
            ProceduralObject::Banana => "banana",
            ProceduralObject::Drill => "drill",
            ProceduralObject::Scissors => "scissors",
        }
    }

    /// Shape parameters drawn from this family's YCB-like ranges; the same seed
    /// gives the same parameters.
    pub fn sample_params(&self, seed: u64) -> ObjectParams {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        match self {
            ProceduralObject::Box => ObjectParams::Box(BoxParams::sample(&mut rng)),
            ProceduralObject::Can => ObjectParams::Can(CanParams::sample(&mut rng)),
            ProceduralObject::Bottle => ObjectParams::Bottle(BottleParams::sample(&mut rng)),
            ProceduralObject::Mug => ObjectParams::Mug(MugParams::sample(&mut rng)),
            ProceduralObject::Bowl => ObjectParams::Bowl(BowlParams::sample(&mut rng)),
            ProceduralObject::Banana => ObjectParams::Banana(BananaParams::sample(&mut rng)),
            ProceduralObject::Drill => ObjectParams::Drill(DrillParams::sample(&mut rng)),
            ProceduralObject::Scissors => ObjectParams::Scissors(ScissorsParams::sample(&mut rng)),
        }
    }

    /// The mesh for `seed`: deterministic (same seed ⇒ identical vertices and
    /// triangles), metres, in the frame described in the module documentation.
    pub fn generate(&self, seed: u64) -> TriangleMesh {
        generate_with(&self.sample_params(seed))
            .expect("sampled parameters lie inside the validated ranges")
    }
}

impl std::fmt::Display for ProceduralObject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ProceduralObject {
    type Err = CloudError;

    fn from_str(s: &str) -> Result<Self> {
        ProceduralObject::ALL
            .into_iter()
            .find(|o| o.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| {
                let names: Vec<&str> = ProceduralObject::ALL.iter().map(|o| o.name()).collect();
                CloudError::invalid(
                    "procedural object",
                    format!("{s:?} is not one of {}", names.join(", ")),
                )
            })
    }
}

/// The shape parameters of one object, in metres and radians.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectParams {
    /// Parameters of a [`ProceduralObject::Box`].
    Box(BoxParams),
    /// Parameters of a [`ProceduralObject::Can`].
    Can(CanParams),
    /// Parameters of a [`ProceduralObject::Bottle`].
    Bottle(BottleParams),
    /// Parameters of a [`ProceduralObject::Mug`].
    Mug(MugParams),
    /// Parameters of a [`ProceduralObject::Bowl`].
    Bowl(BowlParams),
    /// Parameters of a [`ProceduralObject::Banana`].
    Banana(BananaParams),
    /// Parameters of a [`ProceduralObject::Drill`].
    Drill(DrillParams),
    /// Parameters of a [`ProceduralObject::Scissors`].
    Scissors(ScissorsParams),
}

impl ObjectParams {
    /// The family these parameters belong to.
    pub fn object(&self) -> ProceduralObject {
        match self {
            ObjectParams::Box(_) => ProceduralObject::Box,
            ObjectParams::Can(_) => ProceduralObject::Can,
            ObjectParams::Bottle(_) => ProceduralObject::Bottle,
            ObjectParams::Mug(_) => ProceduralObject::Mug,
            ObjectParams::Bowl(_) => ProceduralObject::Bowl,
            ObjectParams::Banana(_) => ProceduralObject::Banana,
            ObjectParams::Drill(_) => ProceduralObject::Drill,
            ObjectParams::Scissors(_) => ProceduralObject::Scissors,
        }
    }

    /// Checks every field is finite and the parts fit together (a wall thinner
    /// than its radius, a handle that fits on the wall, ...).
    pub fn validate(&self) -> Result<()> {
        match self {
            ObjectParams::Box(p) => p.validate(),
            ObjectParams::Can(p) => p.validate(),
            ObjectParams::Bottle(p) => p.validate(),
            ObjectParams::Mug(p) => p.validate(),
            ObjectParams::Bowl(p) => p.validate(),
            ObjectParams::Banana(p) => p.validate(),
            ObjectParams::Drill(p) => p.validate(),
            ObjectParams::Scissors(p) => p.validate(),
        }
    }
}

/// The mesh for explicit parameters; an error names the first field that is out
/// of range or inconsistent with the others.
pub fn generate_with(params: &ObjectParams) -> Result<TriangleMesh> {
    params.validate()?;
    match params {
        ObjectParams::Box(p) => p.build(),
        ObjectParams::Can(p) => p.build(),
        ObjectParams::Bottle(p) => p.build(),
        ObjectParams::Mug(p) => p.build(),
        ObjectParams::Bowl(p) => p.build(),
        ObjectParams::Banana(p) => p.build(),
        ObjectParams::Drill(p) => p.build(),
        ObjectParams::Scissors(p) => p.build(),
    }
}

/// Uniform in `[lo, hi)`; written out so an empty range cannot panic.
pub(crate) fn uniform(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * rng.random::<f32>()
}

/// `value` must be finite and in `[lo, hi]`.
pub(crate) fn check_range(name: &'static str, value: f32, lo: f32, hi: f32) -> Result<()> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(CloudError::invalid(
            name,
            format!("{value} is outside [{lo}, {hi}]"),
        ))
    }
}

/// `ok` or an error explaining the violated relation.
pub(crate) fn check(ok: bool, name: &'static str, message: impl FnOnce() -> String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(CloudError::invalid(name, message()))
    }
}
