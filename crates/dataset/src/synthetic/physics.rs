//! Settling scene objects on the table with the rapier rigid-body engine, so
//! objects lie, lean and stack as dropped things do.
//!
//! World frame as in [`crate::synthetic::scene`]: metres, z up, gravity
//! −9.81 m/s² along z, table top the plane z = 0. The table is a fixed cuboid
//! of the table top's extent whose collider reaches
//! [`TABLE_COLLIDER_DEPTH_M`] below the top (thicker than the rendered table,
//! so a fast object cannot tunnel through it in one step). Each object is one
//! dynamic body whose frame is the object frame, with the object's collider
//! (convex hull or convex decomposition, see [`crate::synthetic::models`]);
//! rapier derives mass, centre of mass and inertia from it at uniform
//! density, so the object frame's origin may be anywhere.
//!
//! Parameters ([`PhysicsConfig::default`]):
//!
//! | parameter | value | why |
//! | --- | --- | --- |
//! | time step `dt` | 1/240 s | rapier stacks of light bodies jitter above it |
//! | length unit | 0.1 m ([`RAPIER_LENGTH_UNIT_M`]) | penetration tolerance 0.5 mm, not 5 mm |
//! | friction | 0.7 (both surfaces, averaged) | cardboard, plastic, wood |
//! | restitution | 0.05 | household objects barely bounce |
//! | density | 500 kg/m³ | only mass ratios matter for settling |
//! | angular damping | 2 /s | rolling resistance, which rapier lacks: round objects would roll and wobble for ever |
//! | linear damping | 0.5 /s | air drag, rolling resistance |
//! | rest: mean linear speed | < 0.01 m/s | 2 mm net motion per 0.2 s window |
//! | rest: mean angular speed | < 0.1 rad/s | 1.1° net turn per window |
//! | rest window | 48 steps (0.2 s) | |
//! | step cap | 2400 (10 s simulated) | then the poses are taken as they are |
//!
//! Rest is judged on net motion over consecutive windows, not on
//! instantaneous velocity: rapier keeps a body standing on a large polygonal
//! face (the 48-gon base of a lathed can or bowl) jittering at some 0.5 rad/s
//! and ±1° for ever, so instantaneous speeds never fall below any useful
//! threshold, while the pose only jitters by that degree and drifts by a
//! few mm/s (a re-run from settled poses moves a rim vertex by under
//! 1.5 cm, which the tests check). The scene is at rest after
//! the first window in which every body on the table moved its centre of
//! mass by less than `mean linear speed × window` and turned by less than
//! `mean angular speed × window`, or when rapier has put every body to sleep.
//! The reported final speeds ([`Settled::max_linear_speed_m_s`]) can
//! therefore exceed the thresholds. An object whose centre of mass
//! ends below the table top or outside its rectangle fell off and is
//! dropped ([`Settled::poses`] is `None` for it); it no longer counts for rest.
//! Rapier runs single-threaded (its `parallel` feature is off), so the same
//! inputs give bitwise the same poses.

use cloud::parry_interop::vector_to_parry;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d::math::{Pose, Rotation, Vector};
use parry3d::shape::SharedShape;
use rapier3d::prelude::{ColliderBuilder, PhysicsWorld, RigidBodyBuilder};

use crate::error::{DatasetError, Result};

/// Rapier's length unit: its contact tolerances scale with it (allowed
/// penetration 0.005 units = 0.5 mm, contact prediction 2 mm), sized for
/// table-top objects of some 10 cm rather than rapier's default 1 m.
pub const RAPIER_LENGTH_UNIT_M: f32 = 0.1;

/// Depth of the table's collider below the table top, metres.
pub const TABLE_COLLIDER_DEPTH_M: f32 = 0.2;

/// Parameters of settling; [`Default`] gives the documented values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicsConfig {
    /// Integration step, seconds.
    pub dt_s: f32,
    /// Friction coefficient of objects and table.
    pub friction: f32,
    /// Restitution (bounciness) of objects and table, 0 to 1.
    pub restitution: f32,
    /// Angular damping, 1/s: stands in for rolling resistance, which rapier
    /// lacks (without it a bowl on its rim or a can on its side rolls and
    /// wobbles on the table for ever).
    pub angular_damping_per_s: f32,
    /// Linear damping, 1/s (air drag and rolling resistance of sliding bodies).
    pub linear_damping_per_s: f32,
    /// Uniform density of every object, kg/m³.
    pub density_kg_m3: f32,
    /// Rest: largest mean linear speed of a centre of mass over a window, m/s.
    pub rest_linear_speed_m_s: f32,
    /// Rest: largest mean angular speed over a window, rad/s.
    pub rest_angular_speed_rad_s: f32,
    /// Steps per rest window.
    pub rest_steps: u32,
    /// Steps simulated at most.
    pub max_steps: u32,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            dt_s: 1.0 / 240.0,
            friction: 0.7,
            restitution: 0.05,
            angular_damping_per_s: 2.0,
            linear_damping_per_s: 0.5,
            density_kg_m3: 500.0,
            rest_linear_speed_m_s: 0.01,
            rest_angular_speed_rad_s: 0.1,
            rest_steps: 48,
            max_steps: 2400,
        }
    }
}

impl PhysicsConfig {
    fn validate(&self) -> Result<()> {
        for (name, x) in [
            ("dt_s", self.dt_s),
            ("density_kg_m3", self.density_kg_m3),
            ("rest_linear_speed_m_s", self.rest_linear_speed_m_s),
            ("rest_angular_speed_rad_s", self.rest_angular_speed_rad_s),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(DatasetError::invalid(name, format!("{x} is not positive")));
            }
        }
        for (name, x) in [
            ("friction", self.friction),
            ("restitution", self.restitution),
            ("angular_damping_per_s", self.angular_damping_per_s),
            ("linear_damping_per_s", self.linear_damping_per_s),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(DatasetError::invalid(name, format!("{x} is not ≥ 0")));
            }
        }
        if self.max_steps == 0 {
            return Err(DatasetError::invalid("max_steps", "must be at least 1"));
        }
        Ok(())
    }
}

/// An object to drop: its collider and its pose at release.
#[derive(Debug, Clone)]
pub struct DropObject {
    /// Its collider, object frame.
    pub collider: SharedShape,
    /// Its pose at release, metres.
    pub world_from_object: Isometry3<f32>,
}

/// The outcome of [`settle_on_table`].
#[derive(Debug, Clone)]
pub struct Settled {
    /// Final `world_from_object` per input object; `None` if it fell off.
    pub poses: Vec<Option<Isometry3<f32>>>,
    /// Steps simulated.
    pub steps: u32,
    /// Whether the rest criterion was met (rather than the step cap).
    pub at_rest: bool,
    /// Largest linear (m/s) and angular (rad/s) speed of a kept object at the end.
    pub max_linear_speed_m_s: f32,
    /// Largest angular speed of a kept object at the end, rad/s.
    pub max_angular_speed_rad_s: f32,
}

/// A nalgebra pose as a rapier (glam) pose.
pub fn pose_to_rapier(p: &Isometry3<f32>) -> Pose {
    let q = p.rotation.quaternion();
    Pose::from_parts(
        vector_to_parry(&p.translation.vector),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w).normalize(),
    )
}

/// A rapier (glam) pose as a nalgebra pose.
pub fn pose_from_rapier(p: &Pose) -> Isometry3<f32> {
    let (t, r) = (p.translation, p.rotation);
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_normalize(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// Drops `objects` onto a table top of `table_size_m` (x, y extent, top at
/// z = 0, centred on the origin) and simulates until they are at rest or
/// the step cap (see the module doc).
pub fn settle_on_table(
    table_size_m: (f32, f32),
    objects: &[DropObject],
    config: &PhysicsConfig,
) -> Result<Settled> {
    config.validate()?;
    let (hx, hy) = (table_size_m.0 / 2.0, table_size_m.1 / 2.0);
    if !(hx.is_finite() && hy.is_finite() && hx > 0.0 && hy > 0.0) {
        return Err(DatasetError::invalid(
            "table_size_m",
            format!("{table_size_m:?} must be positive"),
        ));
    }
    let mut world = PhysicsWorld {
        gravity: Vector::new(0.0, 0.0, -9.81),
        ..PhysicsWorld::default()
    };
    world.integration_parameters.dt = config.dt_s;
    world.integration_parameters.length_unit = RAPIER_LENGTH_UNIT_M;
    let half_depth = TABLE_COLLIDER_DEPTH_M / 2.0;
    world.insert(
        RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -half_depth)),
        ColliderBuilder::cuboid(hx, hy, half_depth)
            .friction(config.friction)
            .restitution(config.restitution),
    );
    let mut handles = Vec::with_capacity(objects.len());
    for (i, o) in objects.iter().enumerate() {
        let finite = o
            .world_from_object
            .translation
            .vector
            .iter()
            .all(|c| c.is_finite())
            && o.world_from_object
                .rotation
                .coords
                .iter()
                .all(|c| c.is_finite());
        if !finite {
            return Err(DatasetError::invalid(
                "world_from_object",
                format!("drop pose of object {i} is not finite"),
            ));
        }
        let (body, _) = world.insert(
            RigidBodyBuilder::dynamic()
                .pose(pose_to_rapier(&o.world_from_object))
                .linear_damping(config.linear_damping_per_s),
            ColliderBuilder::new(o.collider.clone())
                .density(config.density_kg_m3)
                .friction(config.friction)
                .restitution(config.restitution),
        );
        handles.push(body);
    }

    let on_table = |c: Vector| c.z > -0.01 && c.x.abs() <= hx && c.y.abs() <= hy;
    let (mut steps, mut at_rest) = (0, false);
    let (mut max_lin, mut max_ang) = (0.0f32, 0.0f32);
    // Poses at the start of the current rest window.
    let mut window_start: Vec<Pose> = handles
        .iter()
        .map(|&h| *world.bodies[h].position())
        .collect();
    let mut window_steps = 0;
    while steps < config.max_steps {
        world.step();
        steps += 1;
        window_steps += 1;
        let (mut lin, mut ang) = (0.0f32, 0.0f32);
        let mut all_asleep = true;
        for &h in &handles {
            let b = &world.bodies[h];
            // A body below the table top has fallen off and keeps falling.
            if b.center_of_mass().z < -TABLE_COLLIDER_DEPTH_M {
                continue;
            }
            lin = lin.max(b.linvel().length());
            ang = ang.max(b.angvel().length());
            all_asleep &= b.is_sleeping();
        }
        (max_lin, max_ang) = (lin, ang);
        if all_asleep {
            at_rest = true;
            break;
        }
        if window_steps < config.rest_steps {
            continue;
        }
        let window_s = window_steps as f32 * config.dt_s;
        let still = handles.iter().zip(&window_start).all(|(&h, start)| {
            let b = &world.bodies[h];
            if b.center_of_mass().z < -TABLE_COLLIDER_DEPTH_M {
                return true;
            }
            let now = b.position();
            let moved =
                (*now * b.local_center_of_mass() - *start * b.local_center_of_mass()).length();
            let turned = now.rotation.angle_between(start.rotation);
            moved < config.rest_linear_speed_m_s * window_s
                && turned < config.rest_angular_speed_rad_s * window_s
        });
        if still {
            at_rest = true;
            break;
        }
        window_start = handles
            .iter()
            .map(|&h| *world.bodies[h].position())
            .collect();
        window_steps = 0;
    }
    let poses = handles
        .iter()
        .map(|&h| {
            let b = &world.bodies[h];
            on_table(b.center_of_mass()).then(|| pose_from_rapier(b.position()))
        })
        .collect();
    Ok(Settled {
        poses,
        steps,
        at_rest,
        max_linear_speed_m_s: max_lin,
        max_angular_speed_rad_s: max_ang,
    })
}

/// A uniformly distributed random rotation from three uniform numbers in
/// [0, 1) (Shoemake's method).
pub fn uniform_rotation(u: [f32; 3]) -> UnitQuaternion<f32> {
    use std::f32::consts::TAU;
    let (a, b) = ((1.0 - u[0]).sqrt(), u[0].sqrt());
    let (t1, t2) = (TAU * u[1], TAU * u[2]);
    UnitQuaternion::new_normalize(Quaternion::new(
        b * t2.cos(),
        a * t1.sin(),
        a * t1.cos(),
        b * t2.sin(),
    ))
}

/// The centre (object frame) and radius of a bounding sphere of `collider`.
pub fn bounding_sphere(collider: &SharedShape) -> (Vector3<f32>, f32) {
    let s = collider.compute_local_bounding_sphere();
    let c = s.center();
    (Vector3::new(c.x, c.y, c.z), s.radius())
}
