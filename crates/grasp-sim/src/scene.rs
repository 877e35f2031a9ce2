//! One trial's rapier world: a fixed table, the dynamic object and the
//! gripper (a kinematic root body moved along the trial trajectory, dynamic
//! finger bodies on motorised impulse joints).
//!
//! World frame: metres, z up, gravity −9.81 m/s², table top the plane
//! z = 0 ([`TABLE_HALF_EXTENT_M`] each way, [`TABLE_DEPTH_M`] thick so nothing
//! tunnels through it). Collision groups keep the gripper's own bodies from
//! touching each other (palm–finger and finger–finger contacts are
//! filtered); the gripper touches the object and the table. Rapier's length
//! unit is 0.1 m, so contact tolerances suit table-top objects (0.5 mm
//! allowed penetration), and it runs single-threaded: same inputs, bitwise
//! same trajectory.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::parry::query::{ShapeCastOptions, cast_shapes, distance};
use rapier3d::prelude::{
    ActiveCollisionTypes, ColliderBuilder, ColliderHandle, GenericJointBuilder, Group,
    ImpulseJointHandle, InteractionGroups, InteractionTestMode, JointAxesMask, JointAxis,
    MotorModel, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle,
};

use crate::convert::{pose_from_rapier, pose_to_rapier};
use crate::gripper::GripperModel;
use crate::object::SimObject;
use crate::trial::TrialConfig;
use crate::urdf::JointKind;

/// Half the table top's side, metres.
pub const TABLE_HALF_EXTENT_M: f32 = 0.5;
/// Thickness of the table's collider below z = 0, metres.
pub const TABLE_DEPTH_M: f32 = 0.1;
/// Rapier's length unit for these scenes, metres.
pub const RAPIER_LENGTH_UNIT_M: f32 = 0.1;
/// A contact point counts as touching when its separation is at most this,
/// metres (rapier also reports predicted contacts a little apart).
pub const TOUCH_DISTANCE_M: f32 = 0.001;

const TABLE: Group = Group::GROUP_1;
const OBJECT: Group = Group::GROUP_2;
const GRIPPER: Group = Group::GROUP_3;

pub(crate) struct Scene {
    pub world: PhysicsWorld,
    pub table_collider: ColliderHandle,
    pub object_body: RigidBodyHandle,
    pub object_collider: ColliderHandle,
    /// One per gripper body; index 0 is the kinematic root.
    pub bodies: Vec<RigidBodyHandle>,
    /// Every gripper collider and the gripper body it belongs to.
    pub colliders: Vec<(ColliderHandle, usize)>,
    pub joints: Vec<ImpulseJointHandle>,
    /// Per movable joint: parent-body frame and child-body frame of the
    /// joint, x along its axis.
    frames: Vec<(Isometry3<f32>, Isometry3<f32>)>,
    stiffness: Vec<(f32, f32)>,
    axes: Vec<JointAxis>,
    /// The motor targets last set.
    targets: Vec<f32>,
}

/// A rotation taking x onto `axis`.
fn x_to(axis: &Vector3<f32>) -> UnitQuaternion<f32> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f32::consts::PI)
    })
}

/// Joint-frame motion of a joint at value `q`.
pub(crate) fn joint_motion(kind: JointKind, axis: &Vector3<f32>, q: f32) -> Isometry3<f32> {
    match kind {
        JointKind::Revolute => Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_scaled_axis(axis * q),
        ),
        JointKind::Prismatic => {
            Isometry3::from_parts(Translation3::from(axis * q), UnitQuaternion::identity())
        }
        JointKind::Fixed => Isometry3::identity(),
    }
}

/// World poses of every gripper body with the root at `world_from_root` and
/// joints at `q`.
pub(crate) fn forward_kinematics(
    gripper: &GripperModel,
    world_from_root: &Isometry3<f32>,
    q: &[f32],
) -> Vec<Isometry3<f32>> {
    let mut poses = vec![*world_from_root; gripper.bodies.len()];
    for (j, &qj) in gripper.joints.iter().zip(q) {
        poses[j.child_body] =
            poses[j.parent_body] * j.parent_from_joint * joint_motion(j.kind, &j.axis, qj);
    }
    poses
}

impl Scene {
    pub fn new(
        object: &SimObject,
        world_from_object: &Isometry3<f32>,
        gripper: &GripperModel,
        world_from_root: &Isometry3<f32>,
        q0: &[f32],
        config: &TrialConfig,
    ) -> Scene {
        let mut world = PhysicsWorld {
            gravity: rapier3d::math::Vector::new(0.0, 0.0, -9.81),
            ..PhysicsWorld::default()
        };
        world.integration_parameters.dt = config.dt_s;
        world.integration_parameters.length_unit = RAPIER_LENGTH_UNIT_M;
        world.integration_parameters.num_solver_iterations = config.solver_iterations;
        world.integration_parameters.num_internal_pgs_iterations = config.pgs_iterations;
        world.integration_parameters.friction_in_bias_pass = config.friction_in_bias_pass;
        world.integration_parameters.friction_model = config.friction_model.to_rapier();
        // Rapier keeps a pair's contact points when the pair moved less than
        // this since its last narrow-phase update; its default (5 mm at our
        // length unit) left a finger pressed on a fixed box reading as
        // untouched (stale `dist`), so the coupling never saw it stop.
        // 0.25 mm is a quarter of `TOUCH_DISTANCE_M`.
        world
            .integration_parameters
            .normalized_contact_recycle_distance = 0.25 * TOUCH_DISTANCE_M / RAPIER_LENGTH_UNIT_M;
        // Nothing moves fast enough to tunnel (the hand at most 0.5 m/s, 2.1 mm
        // a step, against centimetre-thick bodies), so CCD would only cost time.
        world.integration_parameters.max_ccd_substeps = 0;
        let hz = config.contact_natural_frequency_hz;
        world
            .integration_parameters
            .contact_softness
            .natural_frequency = hz;
        world
            .integration_parameters
            .static_contact_softness
            .natural_frequency = hz.max(
            world
                .integration_parameters
                .static_contact_softness
                .natural_frequency,
        );
        let groups = |member: Group, filter: Group| {
            InteractionGroups::new(member, filter, InteractionTestMode::And)
        };
        let (_, table_collider) = world.insert(
            RigidBodyBuilder::fixed().translation(rapier3d::math::Vector::new(
                0.0,
                0.0,
                -TABLE_DEPTH_M / 2.0,
            )),
            ColliderBuilder::cuboid(
                TABLE_HALF_EXTENT_M,
                TABLE_HALF_EXTENT_M,
                TABLE_DEPTH_M / 2.0,
            )
            .friction(config.table_friction)
            .collision_groups(groups(TABLE, OBJECT | GRIPPER)),
        );
        let (object_body, object_collider) = world.insert(
            if config.fix_object {
                RigidBodyBuilder::fixed()
            } else {
                RigidBodyBuilder::dynamic()
            }
            .pose(pose_to_rapier(world_from_object)),
            ColliderBuilder::new(object.shape.clone())
                .density(object.density_kg_m3)
                .friction(config.object_friction)
                .collision_groups(groups(OBJECT, TABLE | GRIPPER))
                // A fixed object must still stop the (kinematic) palm's approach: rapier
                // skips kinematic–fixed pairs unless asked.
                .active_collision_types(if config.fix_object {
                    ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED
                } else {
                    ActiveCollisionTypes::default()
                }),
        );

        let poses = forward_kinematics(gripper, world_from_root, q0);
        let mut bodies = Vec::with_capacity(gripper.bodies.len());
        let mut colliders = Vec::new();
        for (i, (b, pose)) in gripper.bodies.iter().zip(&poses).enumerate() {
            let builder = if i == 0 {
                RigidBodyBuilder::kinematic_position_based()
            } else {
                RigidBodyBuilder::dynamic().additional_mass_properties(b.mass_properties)
            };
            let handle = world.insert_body(builder.pose(pose_to_rapier(pose)));
            for (p, shape) in &b.shapes {
                let c = ColliderBuilder::new(shape.clone())
                    .position(pose_to_rapier(p))
                    .density(0.0)
                    .friction(config.finger_friction)
                    .collision_groups(groups(GRIPPER, TABLE | OBJECT));
                colliders.push((world.insert_collider(c, Some(handle)), i));
            }
            bodies.push(handle);
        }
        let mut joints = Vec::with_capacity(gripper.joints.len());
        let mut frames = Vec::with_capacity(gripper.joints.len());
        let mut stiffness = Vec::with_capacity(gripper.joints.len());
        let mut axes = Vec::with_capacity(gripper.joints.len());
        for (j, &q) in gripper.joints.iter().zip(q0) {
            let r = Isometry3::from_parts(Translation3::identity(), x_to(&j.axis));
            let frame1 = j.parent_from_joint * r;
            let frame2 = r;
            let (mask, axis, gains) = match j.kind {
                JointKind::Prismatic => (
                    JointAxesMask::LOCKED_PRISMATIC_AXES,
                    JointAxis::LinX,
                    (
                        config.prismatic_stiffness_n_m,
                        config.prismatic_damping_n_s_m,
                    ),
                ),
                _ => (
                    JointAxesMask::LOCKED_REVOLUTE_AXES,
                    JointAxis::AngX,
                    (
                        config.revolute_stiffness_nm_rad,
                        config.revolute_damping_nm_s_rad,
                    ),
                ),
            };
            let gain = if matches!(j.drive, crate::gripper::JointDrive::Mimic { .. }) {
                crate::coupling::MIMIC_GAIN
            } else {
                1.0
            };
            let gains = (gains.0 * gain, gains.1 * gain);
            let joint = GenericJointBuilder::new(mask)
                .local_frame1(pose_to_rapier(&frame1))
                .local_frame2(pose_to_rapier(&frame2))
                .limits(axis, [j.lower, j.upper])
                .motor_model(axis, MotorModel::ForceBased)
                .set_motor(axis, q, 0.0, gains.0, gains.1)
                .motor_max_force(axis, j.effort * config.effort_scale * gain)
                .contacts_enabled(false);
            joints.push(world.insert_impulse_joint(
                bodies[j.parent_body],
                bodies[j.child_body],
                joint,
            ));
            frames.push((frame1, frame2));
            stiffness.push(gains);
            axes.push(axis);
        }
        Scene {
            world,
            table_collider,
            object_body,
            object_collider,
            bodies,
            colliders,
            joints,
            frames,
            stiffness,
            axes,
            targets: q0.to_vec(),
        }
    }

    /// The object's centre of mass, world frame.
    pub fn object_com(&self) -> Vector3<f32> {
        crate::convert::vec_from_rapier(self.world.bodies[self.object_body].center_of_mass())
    }

    pub fn body_pose(&self, body: usize) -> Isometry3<f32> {
        pose_from_rapier(self.world.bodies[self.bodies[body]].position())
    }

    /// Where the kinematic root goes at the next step.
    pub fn move_root(&mut self, world_from_root: &Isometry3<f32>) {
        if let Some(b) = self.world.bodies.get_mut(self.bodies[0]) {
            b.set_next_kinematic_position(pose_to_rapier(world_from_root));
        }
    }

    /// Current value of every movable joint (radians or metres), measured
    /// from the bodies' poses.
    pub fn joint_values(&self, gripper: &GripperModel) -> Vec<f32> {
        gripper
            .joints
            .iter()
            .zip(&self.frames)
            .map(|(j, (f1, f2))| {
                let a = self.body_pose(j.parent_body) * f1;
                let b = self.body_pose(j.child_body) * f2;
                let rel = a.inverse() * b;
                match j.kind {
                    JointKind::Prismatic => rel.translation.vector.x,
                    _ => {
                        let q = rel.rotation.quaternion();
                        let mut angle = 2.0 * q.i.atan2(q.w);
                        if angle > std::f32::consts::PI {
                            angle -= std::f32::consts::TAU;
                        } else if angle < -std::f32::consts::PI {
                            angle += std::f32::consts::TAU;
                        }
                        angle
                    }
                }
            })
            .collect()
    }

    /// Sets the motor targets that changed (touching a joint makes rapier
    /// rebuild its constraint, so unchanged ones are left alone).
    pub fn set_joint_targets(&mut self, targets: &[f32]) {
        for (i, &t) in targets.iter().enumerate() {
            if self.targets.get(i) == Some(&t) {
                continue;
            }
            let (k, d) = self.stiffness[i];
            if let Some(j) = self.world.impulse_joints.get_mut(self.joints[i], true) {
                j.data.set_motor(self.axes[i], t, 0.0, k, d);
            }
            if let Some(slot) = self.targets.get_mut(i) {
                *slot = t;
            }
        }
    }

    /// Touching contact points between the object and each gripper body.
    pub fn object_contacts_per_body(&self, n_bodies: usize) -> Vec<u32> {
        let mut counts = vec![0u32; n_bodies];
        for pair in self
            .world
            .narrow_phase
            .contact_pairs_with(self.object_collider)
        {
            let other = if pair.collider1 == self.object_collider {
                pair.collider2
            } else {
                pair.collider1
            };
            let Some(&(_, body)) = self.colliders.iter().find(|(c, _)| *c == other) else {
                continue;
            };
            let n = pair
                .manifolds()
                .iter()
                .flat_map(|m| m.points.iter())
                .filter(|p| p.dist <= TOUCH_DISTANCE_M)
                .count();
            counts[body] += n as u32;
        }
        counts
    }

    /// How many fingers have a touching contact point with the object.
    pub fn fingers_touching_object(&self, gripper: &GripperModel) -> u32 {
        fingers_touching(
            gripper,
            &self.object_contacts_per_body(gripper.bodies.len()),
        )
    }

    /// Height of the object collider's lowest point above the table top
    /// (world z), metres: exact for convex pieces (their support point
    /// straight down), where a rotated piece's world AABB would sit lower.
    pub fn object_lowest_z(&self) -> f32 {
        let Some(c) = self.world.colliders.get(self.object_collider) else {
            return f32::NAN;
        };
        lowest_z(c.shape(), c.position())
    }

    /// How far the whole gripper can move along the unit world `direction`,
    /// up to `max` metres, before any of its colliders comes within
    /// `clearance` metres of the object or the table, or within half its
    /// present gap where that is under twice `clearance` (a finger 5 mm over
    /// the table while the hand moves level with it). 0 when a collider
    /// already touches, or when parry cannot cast or measure a pair.
    pub fn free_travel(&self, direction: &Vector3<f32>, max: f32, clearance: f32) -> f32 {
        let colliders = &self.world.colliders;
        let velocity = crate::convert::vec_to_rapier(direction);
        let mut free = max;
        for &(c, _) in &self.colliders {
            let Some(hand) = colliders.get(c) else {
                return 0.0;
            };
            for other in [self.object_collider, self.table_collider] {
                let Some(other) = colliders.get(other) else {
                    return 0.0;
                };
                let Ok(gap) = distance(
                    hand.position(),
                    hand.shape(),
                    other.position(),
                    other.shape(),
                )
                .map(|d| d.distance) else {
                    return 0.0;
                };
                if gap <= TOUCH_DISTANCE_M {
                    return 0.0;
                }
                let options = ShapeCastOptions {
                    max_time_of_impact: max,
                    target_distance: clearance.min(0.5 * gap),
                    stop_at_penetration: true,
                    compute_impact_geometry_on_penetration: false,
                };
                match cast_shapes(
                    hand.position(),
                    velocity,
                    hand.shape(),
                    other.position(),
                    rapier3d::math::Vector::ZERO,
                    other.shape(),
                    options,
                ) {
                    Ok(Some(hit)) => free = free.min(hit.time_of_impact),
                    Ok(None) => {}
                    Err(_) => return 0.0,
                }
            }
        }
        free.max(0.0)
    }

    /// Moves every gripper body by `offset` (world, metres) at once, and
    /// gives the finger bodies `velocity` (the root's, m/s): the state they
    /// would have reached flying there with the root.
    pub fn translate_gripper(&mut self, offset: &Vector3<f32>, velocity: &Vector3<f32>) {
        let v = crate::convert::vec_to_rapier(velocity);
        for (i, &h) in self.bodies.iter().enumerate() {
            let Some(b) = self.world.bodies.get_mut(h) else {
                continue;
            };
            let pose = Translation3::from(*offset) * pose_from_rapier(b.position());
            b.set_position(pose_to_rapier(&pose), true);
            if i > 0 {
                b.set_linvel(v, true);
                b.set_angvel(rapier3d::math::Vector::ZERO, true);
            }
        }
    }

    /// Whether any gripper collider has a contact point (within rapier's
    /// prediction distance, so one step ahead) with the object or the table.
    pub fn gripper_near_anything(&self) -> bool {
        self.colliders.iter().any(|&(c, _)| {
            self.world
                .narrow_phase
                .contact_pairs_with(c)
                .any(|pair| pair.manifolds().iter().any(|m| !m.points.is_empty()))
        })
    }

    /// Solver iterations of the next step.
    pub fn set_solver_iterations(&mut self, iterations: usize) {
        self.world.integration_parameters.num_solver_iterations = iterations;
    }

    /// Whether any gripper collider touches the object or the table.
    pub fn gripper_touches_anything(&self) -> bool {
        self.colliders.iter().any(|&(c, _)| {
            self.world.narrow_phase.contact_pairs_with(c).any(|pair| {
                pair.manifolds()
                    .iter()
                    .flat_map(|m| m.points.iter())
                    .any(|p| p.dist <= TOUCH_DISTANCE_M)
            })
        })
    }
}

/// How many of `gripper`'s fingers have a body with a touching contact, from the
/// per-body counts of [`Scene::object_contacts_per_body`].
pub(crate) fn fingers_touching(gripper: &GripperModel, per_body: &[u32]) -> u32 {
    let mut fingers = vec![false; gripper.fingers.len()];
    for (b, &n) in gripper.bodies.iter().zip(per_body) {
        if let (Some(f), true) = (b.finger, n > 0) {
            fingers[f] = true;
        }
    }
    fingers.iter().filter(|&&t| t).count() as u32
}

/// Lowest world z of `shape` at `pose`: each convex piece's support point
/// along −z, else its world AABB's bottom.
fn lowest_z(shape: &dyn rapier3d::parry::shape::Shape, pose: &rapier3d::math::Pose) -> f32 {
    if let Some(compound) = shape.as_compound() {
        return compound
            .shapes()
            .iter()
            .map(|(p, s)| lowest_z(s.as_ref(), &(*pose * *p)))
            .fold(f32::INFINITY, f32::min);
    }
    match shape.as_support_map() {
        Some(m) => m.support_point(pose, -rapier3d::math::Vector::Z).z,
        None => shape.compute_aabb(pose).mins.z,
    }
}
