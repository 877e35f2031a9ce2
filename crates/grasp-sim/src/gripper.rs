//! A gripper ready to simulate: rigid bodies (links merged across fixed
//! joints), the movable joints between them, which finger each body belongs
//! to, and where the GPG hand frame sits on the root.
//!
//! Built from a URDF ([`GripperModel::from_urdf_file`]) or one of the three
//! URDFs this crate ships ([`GripperModel::builtin`], embedded, so they work
//! from any directory). Each shipped URDF's root link frame *is* the GPG hand
//! frame (origin at the palm face between the finger bases, x approach,
//! y closing, z = x × y); another URDF says where that frame is with
//! `hand_from_root`.
//!
//! Fingers: every movable joint whose parent is the root body starts a
//! finger, named after that joint's child link; bodies below it belong to
//! the same finger. Joint roles for closing are in [`crate::coupling`].
//!
//! How a [`grasp_proposal::Grasp`] maps onto the hands: the hand frame is
//! placed at the grasp pose and the hand closes along its y axis. The
//! parallel jaw's fingers slide along ±y; the 3-finger hand has one finger
//! on +y and two on −y (spaced along z); the Barrett-like hand has its thumb
//! on +y and fingers 1 and 2 on −y with the spread held at 0 (side by side,
//! opposite the thumb). Every hand starts fully open; the grasp's `width`
//! is not used (a trial closes until contact).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Unit, Vector3};
use parry3d::mass_properties::MassProperties;
use parry3d::shape::SharedShape;

use crate::convert::pose_to_rapier;
use crate::error::{Result, SimError};
use crate::package::PackageMap;
use crate::urdf::{JointKind, UrdfRobot, parse_urdf, read_urdf_file};

/// The grippers this crate ships as URDFs of primitive shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum BuiltinGripper {
    /// Robotiq 2F-85-like parallel jaw (`urdf/parallel_jaw.urdf`): opening
    /// 0.085 m, fingers 0.0255 m wide and 0.125 m deep (HandGeometry::ROBOTIQ_2F85).
    ParallelJaw,
    /// Robotiq 3F-like underactuated 3-finger gripper (`urdf/three_finger.urdf`).
    ThreeFinger,
    /// Barrett-like hand (`urdf/barrett.urdf`): thumb plus two fingers on spread joints.
    Barrett,
}

impl BuiltinGripper {
    /// Every shipped gripper.
    pub const ALL: [BuiltinGripper; 3] = [
        BuiltinGripper::ParallelJaw,
        BuiltinGripper::ThreeFinger,
        BuiltinGripper::Barrett,
    ];

    /// The shipped URDF text.
    pub fn urdf(self) -> &'static str {
        match self {
            BuiltinGripper::ParallelJaw => include_str!("../urdf/parallel_jaw.urdf"),
            BuiltinGripper::ThreeFinger => include_str!("../urdf/three_finger.urdf"),
            BuiltinGripper::Barrett => include_str!("../urdf/barrett.urdf"),
        }
    }

    /// The file name it has under `crates/grasp-sim/urdf/`.
    pub fn file_name(self) -> &'static str {
        match self {
            BuiltinGripper::ParallelJaw => "parallel_jaw.urdf",
            BuiltinGripper::ThreeFinger => "three_finger.urdf",
            BuiltinGripper::Barrett => "barrett.urdf",
        }
    }

    /// `parallel`, `three-finger` or `barrett` (the CLI names).
    pub fn name(self) -> &'static str {
        match self {
            BuiltinGripper::ParallelJaw => "parallel",
            BuiltinGripper::ThreeFinger => "three-finger",
            BuiltinGripper::Barrett => "barrett",
        }
    }

    /// The inverse of [`BuiltinGripper::name`].
    pub fn from_name(name: &str) -> Option<BuiltinGripper> {
        Self::ALL.into_iter().find(|g| g.name() == name)
    }
}

/// One rigid body of the gripper: the links joined by fixed joints.
#[derive(Clone)]
pub struct GripperBody {
    /// Names of the links merged into it; the first one's frame is the body frame.
    pub links: Vec<String>,
    /// Body frame → shape frame, and the shape.
    pub shapes: Vec<(Isometry3<f32>, SharedShape)>,
    /// In the body frame.
    pub mass_properties: MassProperties,
    /// Index into [`GripperModel::fingers`]; `None` for the root (palm).
    pub finger: Option<usize>,
}

impl std::fmt::Debug for GripperBody {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GripperBody")
            .field("links", &self.links)
            .field("shapes", &self.shapes.len())
            .field("mass_kg", &self.mass_properties.mass())
            .field("finger", &self.finger)
            .finish()
    }
}

/// How a movable joint's target follows the closing command `c` ∈ [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointDrive {
    /// `lower + c · (upper − lower)`: every joint closes towards its upper limit.
    Command,
    /// `multiplier · q[joint](c) + offset` (URDF `<mimic>`).
    Mimic {
        /// Index into [`GripperModel::joints`] of the joint followed.
        joint: usize,
        /// Factor on the followed joint's value.
        multiplier: f32,
        /// Added to the product, metres or radians.
        offset: f32,
    },
    /// Held at a fixed value (e.g. the Barrett spread).
    Held(f32),
}

/// A movable joint between two gripper bodies.
#[derive(Debug, Clone)]
pub struct GripperJoint {
    /// Joint name from the URDF.
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Index into [`GripperModel::bodies`] of the parent body.
    pub parent_body: usize,
    /// Index into [`GripperModel::bodies`] of the child body.
    pub child_body: usize,
    /// Parent body frame → joint frame (child body frame at q = 0).
    pub parent_from_joint: Isometry3<f32>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f32>>,
    /// Lower limit, metres (prismatic) or radians (revolute).
    pub lower: f32,
    /// Upper limit, metres (prismatic) or radians (revolute).
    pub upper: f32,
    /// N (prismatic) or N·m (revolute).
    pub effort: f32,
    /// How the joint's target follows the closing command.
    pub drive: JointDrive,
    /// A revolute joint with another movable joint right after it on the
    /// same finger: it stops when its link touches the object
    /// ([`crate::coupling`]).
    pub proximal: bool,
}

/// What loading a gripper did besides succeeding: defaults applied, meshes
/// replaced. Never printed by this crate.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LoadReport {
    /// Links in the URDF.
    pub links: usize,
    /// Movable (non-fixed) joints kept.
    pub movable_joints: usize,
    /// Rigid bodies after merging links joined by fixed joints.
    pub bodies: usize,
    /// Defaults applied and meshes replaced, one sentence each.
    pub warnings: Vec<String>,
}

/// A gripper ready for [`crate::simulate_grasp`].
#[derive(Debug, Clone)]
pub struct GripperModel {
    /// The robot name from the URDF.
    pub name: String,
    /// The URDF file it came from (`<embedded>/…` for a shipped one).
    pub source: PathBuf,
    /// Root body frame → GPG hand frame.
    pub root_from_hand: Isometry3<f32>,
    /// Body 0 is the root (palm); every other body has exactly one joint
    /// leading to it, from a body of lower index.
    pub bodies: Vec<GripperBody>,
    /// Movable joints; every body but the root is the child of exactly one.
    pub joints: Vec<GripperJoint>,
    /// Finger names (the first link of each finger).
    pub fingers: Vec<String>,
    /// What loading did besides succeeding.
    pub report: LoadReport,
}

impl GripperModel {
    /// One of the shipped grippers; the Barrett spread is held at 0.
    pub fn builtin(kind: BuiltinGripper) -> Result<GripperModel> {
        let source = PathBuf::from(format!("<embedded>/{}", kind.file_name()));
        let robot = parse_urdf(kind.urdf(), &source, Path::new("."), &PackageMap::new())?;
        let mut model = GripperModel::from_robot(&robot, Isometry3::identity())?;
        if kind == BuiltinGripper::Barrett {
            model.hold_joint("finger_1_spread_joint", 0.0)?;
            model.hold_joint("finger_2_spread_joint", 0.0)?;
        }
        Ok(model)
    }

    /// A gripper from a URDF file; `root_from_hand` places the GPG hand frame
    /// on the root link.
    pub fn from_urdf_file(
        path: &Path,
        packages: &PackageMap,
        root_from_hand: Isometry3<f32>,
    ) -> Result<GripperModel> {
        GripperModel::from_robot(&read_urdf_file(path, packages)?, root_from_hand)
    }

    /// A gripper from an already parsed URDF.
    pub fn from_robot(robot: &UrdfRobot, root_from_hand: Isometry3<f32>) -> Result<GripperModel> {
        let n = robot.links.len();
        let mut body_of = vec![usize::MAX; n];
        let mut body_from_link = vec![Isometry3::identity(); n];
        let mut bodies = vec![new_body(&robot.links[robot.root].name)];
        body_of[robot.root] = 0;
        let mut joint_of_urdf = vec![None; robot.joints.len()];
        let mut joints: Vec<GripperJoint> = Vec::new();
        let mut fingers = Vec::new();
        // `robot.joints` lists parents before children.
        for (ji, j) in robot.joints.iter().enumerate() {
            let pb = body_of[j.parent];
            let parent_from_joint = body_from_link[j.parent] * j.parent_from_joint;
            if j.kind == JointKind::Fixed {
                body_of[j.child] = pb;
                body_from_link[j.child] = parent_from_joint;
                bodies[pb].links.push(robot.links[j.child].name.clone());
                continue;
            }
            let cb = bodies.len();
            let finger = match bodies[pb].finger {
                Some(f) => f,
                None => {
                    fingers.push(robot.links[j.child].name.clone());
                    fingers.len() - 1
                }
            };
            let mut body = new_body(&robot.links[j.child].name);
            body.finger = Some(finger);
            bodies.push(body);
            body_of[j.child] = cb;
            joint_of_urdf[ji] = Some(joints.len());
            joints.push(GripperJoint {
                name: j.name.clone(),
                kind: j.kind,
                parent_body: pb,
                child_body: cb,
                parent_from_joint,
                axis: j.axis,
                lower: j.lower,
                upper: j.upper,
                effort: j.effort,
                drive: JointDrive::Command,
                proximal: false,
            });
        }
        for (ji, j) in robot.joints.iter().enumerate() {
            let (Some(gi), Some(m)) = (joint_of_urdf[ji], j.mimic) else {
                continue;
            };
            let target = joint_of_urdf[m.joint].ok_or_else(|| SimError::Urdf {
                path: robot.source.clone(),
                element: format!("joint `{}` mimic", j.name),
                message: format!("follows `{}`, a fixed joint", robot.joints[m.joint].name),
            })?;
            joints[gi].drive = JointDrive::Mimic {
                joint: target,
                multiplier: m.multiplier,
                offset: m.offset,
            };
        }
        for i in 0..joints.len() {
            let child = joints[i].child_body;
            joints[i].proximal = joints[i].kind == JointKind::Revolute
                && joints.iter().any(|o| o.parent_body == child);
        }
        for (l, link) in robot.links.iter().enumerate() {
            let b = &mut bodies[body_of[l]];
            let pose = body_from_link[l];
            for (p, s) in &link.shapes {
                b.shapes.push((pose * p, s.clone()));
            }
            b.mass_properties += link.mass_properties.transform_by(&pose_to_rapier(&pose));
        }
        if joints.is_empty() {
            return Err(SimError::Urdf {
                path: robot.source.clone(),
                element: format!("robot `{}`", robot.name),
                message: "has no movable joint: nothing can close".into(),
            });
        }
        let report = LoadReport {
            links: n,
            movable_joints: joints.len(),
            bodies: bodies.len(),
            warnings: robot.warnings.clone(),
        };
        Ok(GripperModel {
            name: robot.name.clone(),
            source: robot.source.clone(),
            root_from_hand,
            bodies,
            joints,
            fingers,
            report,
        })
    }

    /// Holds joint `name` at `value` (radians or metres, clamped to its
    /// limits) instead of closing it.
    pub fn hold_joint(&mut self, name: &str, value: f32) -> Result<()> {
        let j = self
            .joints
            .iter_mut()
            .find(|j| j.name == name)
            .ok_or_else(|| SimError::invalid("hold_joint", format!("no movable joint `{name}`")))?;
        if !value.is_finite() {
            return Err(SimError::invalid(
                "hold_joint",
                format!("value {value} is not finite"),
            ));
        }
        j.drive = JointDrive::Held(value.clamp(j.lower, j.upper));
        Ok(())
    }

    /// Index of the movable joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
}

fn new_body(link: &str) -> GripperBody {
    GripperBody {
        links: vec![link.to_string()],
        shapes: Vec::new(),
        mass_properties: MassProperties::default(),
        finger: None,
    }
}
