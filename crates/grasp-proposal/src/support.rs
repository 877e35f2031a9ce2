//! The support plane (a table top) as an obstacle both proposers plan around.
//!
//! A plane `a·x + b·y + c·z + d = 0` in the cloud's or mesh's frame, its
//! normal `(a, b, c)` pointing to the free side. While a proposer generates,
//! the hand may not come within [`SupportPlane::margin_m`] of it — not at the
//! grasp, and not on the straight approach from
//! [`SupportPlane::approach_back_m`] behind it, where a trial (or a robot)
//! starts — and it approaches only from the free side: the direction the hand
//! comes from (−approach) lies within [`SupportPlane::approach_cone_rad`] of
//! the normal (π/2, the default, is the whole upper hemisphere). Candidates
//! the plane removes are counted as [`crate::Filter::Table`].
//!
//! Why during generation rather than as a filter afterwards: GPG deepens a
//! hand until the palm reaches its seed, and the antipodal sampler tries
//! approaches about a contact axis; with the table unknown they settle on
//! hands through it, and a later filter leaves only grazing edge grasps. With
//! the table an obstacle, deepening stops above it and a free approach gets
//! its turn. Metres and radians.

use std::f32::consts::FRAC_PI_2;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::collision::HandBoxes;
use crate::error::{GraspError, Result};
use crate::grasp::Grasp;
use crate::hand::HandGeometry;

/// Default clearance of every hand box from the plane, metres.
pub const DEFAULT_TABLE_MARGIN_M: f32 = 0.002;
/// Default length of the approach checked behind the grasp, metres (the
/// trial protocol's 20 cm).
pub const DEFAULT_APPROACH_BACK_M: f32 = 0.20;
/// Approach directions within this many radians of the cone's edge still
/// count as inside it, so a horizontal approach passes the default cone.
const CONE_TOLERANCE_RAD: f32 = 1e-4;

fn default_cone() -> f32 {
    FRAC_PI_2
}

/// A plane the hand may not reach: a table top in the cloud's or mesh's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportPlane {
    /// A point on the plane, metres.
    pub point_m: [f32; 3],
    /// The plane's normal, pointing to the side the hand must stay on (need
    /// not be unit length).
    pub up: [f32; 3],
    /// Checked also this far back along the approach, where a trial starts, metres.
    pub approach_back_m: f32,
    /// Least distance every hand box corner keeps from the plane, metres.
    pub margin_m: f32,
    /// Largest angle between the direction the hand comes from (−approach)
    /// and `up`, radians, in (0, π]. Default π/2: any approach from the free
    /// half-space.
    #[serde(default = "default_cone")]
    pub approach_cone_rad: f32,
}

impl SupportPlane {
    /// The plane through `point` with normal `up` (towards the free side),
    /// with the default margin, approach length and cone.
    pub fn new(point: Point3<f32>, up: Vector3<f32>) -> SupportPlane {
        SupportPlane {
            point_m: point.coords.into(),
            up: up.into(),
            approach_back_m: DEFAULT_APPROACH_BACK_M,
            margin_m: DEFAULT_TABLE_MARGIN_M,
            approach_cone_rad: FRAC_PI_2,
        }
    }

    /// A horizontal table top at height `z_m` (z up, the free side above) that the hand
    /// clears by [`DEFAULT_TABLE_MARGIN_M`] at the grasp and over its last
    /// `approach_back_m` of approach (a trial starts that far back); any approach from
    /// above.
    pub fn table(z_m: f32, approach_back_m: f32) -> SupportPlane {
        SupportPlane {
            approach_back_m,
            ..SupportPlane::new(Point3::new(0.0, 0.0, z_m), Vector3::z())
        }
    }

    /// The plane `a·x + b·y + c·z + d = 0` (normal `(a, b, c)` towards the
    /// free side), with the defaults of [`SupportPlane::new`]. Fails when a
    /// coefficient is not finite or the normal is zero.
    pub fn from_coefficients(coefficients: [f32; 4]) -> Result<SupportPlane> {
        let [a, b, c, d] = coefficients;
        let n = Vector3::new(a, b, c);
        let n2 = n.norm_squared();
        if !coefficients.iter().all(|v| v.is_finite())
            || n2.is_nan()
            || n2 <= 1e-18
            || !n2.is_finite()
        {
            return Err(GraspError::InvalidConfig {
                config: "table plane",
                field: "a,b,c,d",
                expected: "four finite numbers with (a, b, c) not zero",
                found: format!("{coefficients:?}"),
            });
        }
        // The point of the plane nearest the origin.
        Ok(SupportPlane::new(Point3::from(-n * (d / n2)), n))
    }

    /// Checks the point, normal, lengths and cone.
    pub fn validate(&self) -> Result<()> {
        let bad = |expected: &'static str| {
            Err(GraspError::InvalidConfig {
                config: "support plane",
                field: "support",
                expected,
                found: format!("{self:?}"),
            })
        };
        let finite = self.point_m.iter().chain(&self.up).all(|v| v.is_finite());
        if !finite || Vector3::from(self.up).norm() < 1e-9 {
            return bad("a finite point and a non-zero up direction");
        }
        if !(self.approach_back_m.is_finite()
            && self.approach_back_m >= 0.0
            && self.margin_m.is_finite())
        {
            return bad("approach_back_m >= 0 and a finite margin_m (metres)");
        }
        if !(self.approach_cone_rad.is_finite()
            && self.approach_cone_rad > 0.0
            && self.approach_cone_rad <= std::f32::consts::PI)
        {
            return bad("approach_cone_rad in (0, pi] radians (pi/2: the free half-space)");
        }
        Ok(())
    }

    /// The unit normal towards the free side.
    pub fn unit_up(&self) -> Vector3<f32> {
        Vector3::from(self.up).normalize()
    }

    /// Signed distance of `p` from the plane, positive on the free side, metres.
    pub fn signed_distance(&self, p: &Point3<f32>) -> f32 {
        (p - Point3::from(self.point_m)).dot(&self.unit_up())
    }

    /// Whether a hand moving along `approach` (palm → fingertips) comes from
    /// within the approach cone.
    pub fn admits_approach(&self, approach: &Vector3<f32>) -> bool {
        let Some(from) = (-approach).try_normalize(1e-12) else {
            return false;
        };
        let cos = from.dot(&self.unit_up()).clamp(-1.0, 1.0);
        cos.acos() <= self.approach_cone_rad + CONE_TOLERANCE_RAD
    }

    /// Whether `grasp` keeps its hand clear of the plane at the grasp and
    /// along the approach behind it ([`crate::collision::hand_clears_plane`]).
    pub fn hand_clears(&self, grasp: &Grasp, hand: &HandGeometry) -> bool {
        crate::collision::hand_clears_plane(
            grasp,
            hand,
            &Point3::from(self.point_m),
            &self.unit_up(),
            self.approach_back_m,
            self.margin_m,
        )
    }

    /// `points` followed by, under each point on the free side, a column of points down to
    /// the plane `step_m` apart (along −normal, while more than `step_m / 2` above it): the
    /// object's underside as an obstacle. A camera above a table never sees under an
    /// object's widest part, and a completion only guesses it; planning on the filled cloud
    /// keeps fingers from reaching under a bulge the cloud may have wrong (a lying bottle's
    /// lower half), at the price of the grasps that truly tuck under an overhang.
    ///
    /// Errors: `step_m` not a finite positive length, or an invalid plane.
    pub fn fill_below(&self, points: &[Point3<f32>], step_m: f32) -> Result<Vec<Point3<f32>>> {
        self.validate()?;
        if !(step_m.is_finite() && step_m > 0.0) {
            return Err(GraspError::InvalidConfig {
                config: "support fill",
                field: "step_m",
                expected: "a finite length > 0 (metres)",
                found: format!("{step_m}"),
            });
        }
        let down = -self.unit_up();
        let mut out = points.to_vec();
        for p in points {
            // Whole steps that stay more than half a step above the plane.
            let height = self.signed_distance(p);
            let steps = ((height - 0.5 * step_m) / step_m).ceil() as i64 - 1;
            out.extend((1..=steps.max(0)).map(|k| p + down * (k as f32 * step_m)));
        }
        Ok(out)
    }

    /// Whether the grasp passes both tests: its approach is in the cone and
    /// its hand clears the plane.
    pub fn admits(&self, grasp: &Grasp, hand: &HandGeometry) -> bool {
        self.admits_approach(&grasp.approach()) && self.hand_clears(grasp, hand)
    }
}

/// The plane seen from one hand orientation: heights of hand-frame points
/// above it in closed form, for the searches that move a hand along its own
/// axes (GPG's placements and deepening).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlaneInHandAxes {
    /// The unit normal in the (approach, closing, minor) axes.
    normal: Vector3<f32>,
    /// Height of the axes' origin above the plane, metres.
    origin_height: f32,
    /// How far back along the approach the hand must also clear the plane.
    back: f32,
    margin: f32,
}

impl PlaneInHandAxes {
    /// `plane` in the axes `(approach, closing, approach × closing)` placed at
    /// `origin` (parent frame).
    pub fn new(
        plane: &SupportPlane,
        origin: &Point3<f32>,
        approach: &Vector3<f32>,
        closing: &Vector3<f32>,
    ) -> Self {
        let up = plane.unit_up();
        let minor = approach.cross(closing);
        PlaneInHandAxes {
            normal: Vector3::new(up.dot(approach), up.dot(closing), up.dot(&minor)),
            origin_height: plane.signed_distance(origin),
            back: plane.approach_back_m,
            margin: plane.margin_m,
        }
    }

    /// Whether the hand `boxes` with its palm centre at `(bottom_x,
    /// center_y, 0)` in these axes clears the plane by the margin, at that
    /// place and `back` metres behind it along the approach.
    pub fn clears(&self, boxes: &HandBoxes, bottom_x: f32, center_y: f32) -> bool {
        let n = self.normal;
        let shift = Vector3::new(bottom_x, center_y, 0.0);
        // Going back changes every height by the same amount; the worse end counts.
        let back_drop = (-n.x * self.back).min(0.0);
        boxes.boxes().iter().all(|(centre, half)| {
            let lowest = self.origin_height + n.dot(&(centre + shift)) - n.abs().dot(half);
            lowest + back_drop >= self.margin
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_give_the_plane_and_bad_ones_are_named() {
        let t = SupportPlane::from_coefficients([0.0, 0.0, 2.0, -0.2]).unwrap();
        assert!((t.signed_distance(&Point3::new(0.3, -0.1, 0.25)) - 0.15).abs() < 1e-6);
        assert!((t.unit_up() - Vector3::z()).norm() < 1e-7);
        t.validate().unwrap();
        for bad in [[0.0, 0.0, 0.0, 1.0], [f32::NAN, 0.0, 1.0, 0.0]] {
            let e = SupportPlane::from_coefficients(bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains("a,b,c,d"), "{e}");
        }
        let zero_cone = SupportPlane {
            approach_cone_rad: 0.0,
            ..t
        };
        let e = zero_cone.validate().unwrap_err().to_string();
        assert!(e.contains("approach_cone_rad"), "{e}");
    }

    #[test]
    fn a_table_is_horizontal_at_its_height() {
        let t = SupportPlane::table(0.3, 0.1);
        assert_eq!(t.point_m, [0.0, 0.0, 0.3]);
        assert_eq!(t.up, [0.0, 0.0, 1.0]);
        assert_eq!(t.approach_back_m, 0.1);
        assert_eq!(t.margin_m, DEFAULT_TABLE_MARGIN_M);
        assert!((t.signed_distance(&Point3::new(1.0, -2.0, 0.5)) - 0.2).abs() < 1e-6);
        t.validate().unwrap();
    }

    #[test]
    fn the_cone_admits_the_free_side_only() {
        let t = SupportPlane::new(Point3::origin(), Vector3::z());
        assert!(t.admits_approach(&-Vector3::z()), "top-down");
        assert!(t.admits_approach(&Vector3::x()), "horizontal, on the edge");
        assert!(
            !t.admits_approach(&Vector3::new(1.0, 0.0, 0.1)),
            "from below"
        );
        let narrow = SupportPlane {
            approach_cone_rad: 0.5,
            ..t
        };
        assert!(narrow.admits_approach(&Vector3::new(0.4, 0.0, -1.0)));
        assert!(!narrow.admits_approach(&Vector3::new(1.0, 0.0, -1.0)));
    }

    /// Columns by brute force: walk down from each point in steps, keep while above half a
    /// step; on a tilted plane too; points below the plane get no column.
    #[test]
    fn fill_below_adds_a_column_down_to_the_plane() {
        let table = SupportPlane::table(0.0, 0.2);
        let points = [
            Point3::new(0.01, 0.02, 0.0175),
            Point3::new(0.0, 0.0, 0.003),
            Point3::new(0.0, 0.0, -0.01),
            Point3::new(0.0, 0.0, 0.008),
        ];
        let got = table.fill_below(&points, 0.004).unwrap();
        assert_eq!(&got[..4], &points);
        // 0.0175 → 0.0135, 0.0095, 0.0055 (0.0015 is under half a step); 0.008 → 0.004
        // (0.004 > 0.002; the next, 0, is not).
        let want_z = [0.0135, 0.0095, 0.0055, 0.004];
        assert_eq!(got.len(), 4 + want_z.len());
        for (q, z) in got[4..].iter().zip(want_z) {
            assert!((q.z - z).abs() < 1e-6, "{q:?}");
        }
        assert!(got[4..7].iter().all(|q| q.x == 0.01 && q.y == 0.02));
        // Tilted: a plane through the origin with normal (1, 0, 1)/√2.
        let tilted = SupportPlane::new(Point3::origin(), Vector3::new(1.0, 0.0, 1.0));
        let p = Point3::new(0.01, 0.0, 0.01);
        let column = tilted.fill_below(&[p], 0.003).unwrap();
        let mut brute = vec![p];
        let mut q = p - tilted.unit_up() * 0.003;
        while tilted.signed_distance(&q) > 0.0015 {
            brute.push(q);
            q -= tilted.unit_up() * 0.003;
        }
        assert_eq!(column.len(), brute.len());
        for (a, b) in column.iter().zip(&brute) {
            assert!((a - b).norm() < 1e-6);
        }
        for bad in [0.0, -0.004, f32::NAN] {
            let e = table.fill_below(&points, bad).unwrap_err().to_string();
            assert!(e.contains("step_m"), "{e}");
        }
    }

    /// The closed form against the corner test of `hand_clears_plane`, on
    /// random hands about a random plane.
    #[test]
    fn closed_form_equals_the_corner_test() {
        use rand::{Rng, SeedableRng};
        let hand = HandGeometry::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        fn unit(rng: &mut rand_chacha::ChaCha8Rng) -> Vector3<f32> {
            Vector3::new(
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
                rng.random_range(-1.0f32..1.0),
            )
            .normalize()
        }
        let (mut clear, mut hit) = (0, 0);
        for _ in 0..2000 {
            let up = unit(&mut rng);
            // 0.1–0.4 m below the origin along its normal: the hand (20 cm back) clears it about half the time.
            let plane = SupportPlane::new(Point3::from(-up * rng.random_range(0.1f32..0.4)), up);
            let approach = unit(&mut rng);
            let closing = unit(&mut rng);
            let closing = (closing - approach * approach.dot(&closing)).normalize();
            let origin = Point3::new(0.01, 0.02, 0.0);
            let (bx, cy, w) = (
                rng.random_range(-0.1f32..0.1),
                rng.random_range(-0.04f32..0.04),
                rng.random_range(0.01f32..0.085),
            );
            let grasp =
                Grasp::from_axes(origin + approach * bx + closing * cy, approach, closing, w)
                    .unwrap();
            let want = plane.hand_clears(&grasp, &hand);
            let axes = PlaneInHandAxes::new(&plane, &origin, &grasp.approach(), &grasp.closing());
            let got = axes.clears(&HandBoxes::new(&hand, w), bx, cy);
            assert_eq!(got, want, "{plane:?} {grasp:?}");
            if want { clear += 1 } else { hit += 1 }
        }
        assert!(clear > 100 && hit > 100, "{clear} {hit}");
    }
}
