//! Reading a URDF into the links, collision shapes, inertials and joints a
//! gripper is built from.
//!
//! Parsing is urdf-rs's; everything after is ours: link and joint names are
//! resolved to indices (a joint naming a missing link is an error naming the
//! joint), there must be exactly one root link, mesh names go through our
//! [`PackageMap`], and each collision mesh becomes its convex hull (a
//! gripper link is near-convex and hulls are what rapier collides fastest).
//!
//! Mesh formats: STL (the cloud crate's reader, [`cloud::io::stl`], which
//! ignores the broken normals real gripper STLs carry), OBJ and PLY, all
//! through [`cloud::io::read_triangle_mesh`].
//! COLLADA (`.dae`) is not read: a sibling `NAME.dae.convex.stl` is used
//! when present (the Robotiq 2F-85 description ships them), else the link's
//! primitive collision shapes, else it is an error naming the file and link.
//! Mesh `scale` applies per axis. Xacro files are refused (urdf-rs reads
//! them as empty robots).
//!
//! A link without an `<inertial>` (or with zero mass) gets the mass of its
//! collision shapes at [`DEFAULT_LINK_DENSITY_KG_M3`], at least
//! [`MIN_LINK_MASS_KG`]; each such default is a warning in
//! [`UrdfRobot::warnings`], never printed. Joints without an effort limit
//! get [`DEFAULT_PRISMATIC_EFFORT_N`] / [`DEFAULT_REVOLUTE_EFFORT_NM`], also
//! with a warning. Metres, kilograms, radians, newtons.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use parry3d::mass_properties::MassProperties;
use parry3d::math::{Matrix, Vector};
use parry3d::shape::SharedShape;

use crate::convert::{pose_to_rapier, vec_to_rapier};
use crate::error::{Result, SimError};
use crate::package::PackageMap;

/// Density of links whose URDF gives no inertial (nylon/aluminium-ish).
pub const DEFAULT_LINK_DENSITY_KG_M3: f32 = 1000.0;
/// The least mass a defaulted link gets (and its inertia is that of a 1 cm
/// ball of that mass when it has no collision shape).
pub const MIN_LINK_MASS_KG: f32 = 0.01;
/// Effort limit of a prismatic joint whose URDF gives none, newtons.
pub const DEFAULT_PRISMATIC_EFFORT_N: f32 = 50.0;
/// Effort limit of a revolute joint whose URDF gives none, newton-metres.
pub const DEFAULT_REVOLUTE_EFFORT_NM: f32 = 5.0;

/// One link: collision shapes in the link frame and its mass properties.
#[derive(Clone)]
pub struct UrdfLink {
    /// Link name.
    pub name: String,
    /// Link frame → shape frame, and the shape.
    pub shapes: Vec<(Isometry3<f32>, SharedShape)>,
    /// Mass, centre of mass and inertia in the link frame.
    pub mass_properties: MassProperties,
}

impl std::fmt::Debug for UrdfLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UrdfLink")
            .field("name", &self.name)
            .field("shapes", &self.shapes.len())
            .field("mass_kg", &self.mass_properties.mass())
            .finish()
    }
}

/// The joint types a gripper may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum JointKind {
    /// Rigid: merges the child link into its parent's body.
    Fixed,
    /// Also URDF `continuous`, with limits ±π.
    Revolute,
    /// Slides along the axis; limits in metres.
    Prismatic,
}

/// `<mimic>`: this joint's value is `multiplier · q[joint] + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mimic {
    /// Index into [`UrdfRobot::joints`] of the joint followed (never itself a mimic joint).
    pub joint: usize,
    /// Factor on the followed joint's value.
    pub multiplier: f32,
    /// Added to the product, metres or radians.
    pub offset: f32,
}

/// One joint, with link indices resolved.
#[derive(Debug, Clone)]
pub struct UrdfJoint {
    /// Joint name.
    pub name: String,
    /// Fixed, revolute or prismatic.
    pub kind: JointKind,
    /// Index into [`UrdfRobot::links`] of the parent link.
    pub parent: usize,
    /// Index into [`UrdfRobot::links`] of the child link.
    pub child: usize,
    /// Parent link frame → joint frame (= child link frame at q = 0).
    pub parent_from_joint: Isometry3<f32>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f32>>,
    /// Lower limit, metres (prismatic) or radians (revolute).
    pub lower: f32,
    /// Upper limit, metres (prismatic) or radians (revolute).
    pub upper: f32,
    /// Force (N, prismatic) or torque (N·m, revolute) limit.
    pub effort: f32,
    /// The joint this one follows, if it is a mimic joint.
    pub mimic: Option<Mimic>,
}

/// A parsed, checked URDF.
#[derive(Debug, Clone)]
pub struct UrdfRobot {
    /// The robot name.
    pub name: String,
    /// The file it came from (or the name given for an embedded one).
    pub source: PathBuf,
    /// Every link; joints refer to them by index.
    pub links: Vec<UrdfLink>,
    /// In an order where every joint's parent link is the root or the child
    /// of an earlier joint.
    pub joints: Vec<UrdfJoint>,
    /// Index into [`UrdfRobot::links`] of the root link (the one no joint leads to).
    pub root: usize,
    /// Defaults applied and meshes replaced, one sentence each.
    pub warnings: Vec<String>,
}

/// Reads and checks the URDF at `path`; mesh names resolve through `packages`
/// or relative to the file's directory.
pub fn read_urdf_file(path: &Path, packages: &PackageMap) -> Result<UrdfRobot> {
    let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    parse_urdf(&text, path, base, packages)
}

/// A xacro file: named `.xacro`, or using xacro elements outside comments
/// (expanded URDFs often keep the `xmlns:xacro` declaration and commented-out
/// macros, and are fine).
fn is_xacro(text: &str, source: &Path) -> bool {
    let ext = source.extension().and_then(|e| e.to_str()).unwrap_or("");
    if ext.eq_ignore_ascii_case("xacro") {
        return true;
    }
    let mut rest = text;
    while let Some(start) = rest.find("<xacro:") {
        let before = &rest[..start];
        let open = before.rfind("<!--");
        let close = before.rfind("-->");
        let in_comment = match (open, close) {
            (Some(o), Some(c)) => o > c,
            (Some(_), None) => true,
            _ => false,
        };
        if !in_comment {
            return true;
        }
        rest = &rest[start + 7..];
    }
    false
}

/// Parses URDF `text`; `source` names it in errors, `base_dir` anchors
/// relative mesh names.
pub fn parse_urdf(
    text: &str,
    source: &Path,
    base_dir: &Path,
    packages: &PackageMap,
) -> Result<UrdfRobot> {
    if is_xacro(text, source) {
        return Err(SimError::Xacro {
            path: source.to_path_buf(),
        });
    }
    let robot = urdf_rs::read_from_string(text).map_err(|e| SimError::UrdfParse {
        path: source.to_path_buf(),
        message: e.to_string(),
    })?;
    let err = |element: String, message: String| SimError::Urdf {
        path: source.to_path_buf(),
        element,
        message,
    };
    if robot.links.is_empty() {
        return Err(err(
            format!("robot `{}`", robot.name),
            "has no <link>".into(),
        ));
    }
    let mut warnings = Vec::new();
    let mut links = Vec::with_capacity(robot.links.len());
    for link in &robot.links {
        if links.iter().any(|l: &UrdfLink| l.name == link.name) {
            return Err(err(
                format!("link `{}`", link.name),
                "is defined twice".into(),
            ));
        }
        links.push(read_link(link, source, base_dir, packages, &mut warnings)?);
    }
    let link_index = |name: &str| links.iter().position(|l| l.name == name);

    let mut joints = Vec::with_capacity(robot.joints.len());
    let mut parent_of: Vec<Option<usize>> = vec![None; links.len()];
    for j in &robot.joints {
        let element = format!("joint `{}`", j.name);
        let parent = link_index(&j.parent.link).ok_or_else(|| {
            err(
                element.clone(),
                format!("parent link `{}` is not defined", j.parent.link),
            )
        })?;
        let child = link_index(&j.child.link).ok_or_else(|| {
            err(
                element.clone(),
                format!("child link `{}` is not defined", j.child.link),
            )
        })?;
        if let Some(other) = parent_of[child] {
            let other: &UrdfJoint = &joints[other];
            return Err(err(
                element,
                format!(
                    "link `{}` already has a parent joint (`{}`)",
                    j.child.link, other.name
                ),
            ));
        }
        parent_of[child] = Some(joints.len());
        let kind = match j.joint_type {
            urdf_rs::JointType::Fixed => JointKind::Fixed,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            ref other => {
                return Err(err(
                    element,
                    format!(
                        "type {other:?} is not supported (fixed, revolute, continuous, prismatic)"
                    ),
                ));
            }
        };
        let axis = Vector3::from(j.axis.xyz.0.map(|v| v as f32));
        let axis = Unit::try_new(axis, 1e-9)
            .filter(|a| a.iter().all(|c| c.is_finite()))
            .ok_or_else(|| err(element.clone(), format!("axis {axis:?} has no direction")))?;
        let (mut lower, mut upper) = (j.limit.lower as f32, j.limit.upper as f32);
        if j.joint_type == urdf_rs::JointType::Continuous {
            (lower, upper) = (-std::f32::consts::PI, std::f32::consts::PI);
        }
        if kind != JointKind::Fixed && !(lower.is_finite() && upper.is_finite() && lower <= upper) {
            return Err(err(
                element,
                format!("limits [{lower}, {upper}] must be finite with lower ≤ upper"),
            ));
        }
        let mut effort = j.limit.effort as f32;
        if kind != JointKind::Fixed && !(effort.is_finite() && effort > 0.0) {
            let default = if kind == JointKind::Prismatic {
                DEFAULT_PRISMATIC_EFFORT_N
            } else {
                DEFAULT_REVOLUTE_EFFORT_NM
            };
            warnings.push(format!(
                "{element}: effort {effort} is not a positive limit; using {default}"
            ));
            effort = default;
        }
        joints.push(UrdfJoint {
            name: j.name.clone(),
            kind,
            parent,
            child,
            parent_from_joint: pose_from_urdf(&j.origin, source, &element)?,
            axis,
            lower,
            upper,
            effort,
            mimic: None,
        });
    }
    // Mimic references need every joint's name, so resolve them second.
    for (i, j) in robot.joints.iter().enumerate() {
        let Some(m) = &j.mimic else { continue };
        let element = format!("joint `{}` mimic", j.name);
        let target = joints
            .iter()
            .position(|o| o.name == m.joint)
            .ok_or_else(|| {
                err(
                    element.clone(),
                    format!("joint `{}` is not defined", m.joint),
                )
            })?;
        if robot.joints[target].mimic.is_some() || target == i {
            return Err(err(
                element,
                format!(
                    "follows `{}`, itself a mimic joint (chains are not supported)",
                    m.joint
                ),
            ));
        }
        let (multiplier, offset) = (
            m.multiplier.unwrap_or(1.0) as f32,
            m.offset.unwrap_or(0.0) as f32,
        );
        if !(multiplier.is_finite() && offset.is_finite()) {
            return Err(err(element, "multiplier and offset must be finite".into()));
        }
        joints[i].mimic = Some(Mimic {
            joint: target,
            multiplier,
            offset,
        });
    }

    let roots: Vec<usize> = (0..links.len())
        .filter(|&l| parent_of[l].is_none())
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(err(
                format!("robot `{}`", robot.name),
                "has no root link (the joints form a loop)".into(),
            ));
        }
        many => {
            let names: Vec<&str> = many.iter().map(|&l| links[l].name.as_str()).collect();
            return Err(err(
                format!("robot `{}`", robot.name),
                format!(
                    "has {} root links ({}); a gripper is one tree",
                    many.len(),
                    names.join(", ")
                ),
            ));
        }
    };
    let joints = order_from_root(joints, root, links.len()).map_err(|name| {
        err(
            format!("joint `{name}`"),
            "is not connected to the root link (the joints form a loop)".into(),
        )
    })?;
    Ok(UrdfRobot {
        name: robot.name.clone(),
        source: source.to_path_buf(),
        links,
        joints,
        root,
        warnings,
    })
}

/// Joints sorted so that parents come first; mimic indices follow the sort.
/// Errors with the name of a joint not reachable from the root.
fn order_from_root(
    joints: Vec<UrdfJoint>,
    root: usize,
    n_links: usize,
) -> std::result::Result<Vec<UrdfJoint>, String> {
    let mut reached = vec![false; n_links];
    reached[root] = true;
    let mut order = Vec::with_capacity(joints.len());
    let mut placed = vec![false; joints.len()];
    loop {
        let mut progress = false;
        for (i, j) in joints.iter().enumerate() {
            if !placed[i] && reached[j.parent] {
                placed[i] = true;
                reached[j.child] = true;
                order.push(i);
                progress = true;
            }
        }
        if !progress {
            break;
        }
    }
    if let Some(i) = placed.iter().position(|p| !p) {
        return Err(joints[i].name.clone());
    }
    let mut new_index = vec![0; joints.len()];
    for (new, &old) in order.iter().enumerate() {
        new_index[old] = new;
    }
    let mut sorted: Vec<UrdfJoint> = order.iter().map(|&i| joints[i].clone()).collect();
    for j in &mut sorted {
        if let Some(m) = &mut j.mimic {
            m.joint = new_index[m.joint];
        }
    }
    Ok(sorted)
}

fn pose_from_urdf(p: &urdf_rs::Pose, source: &Path, element: &str) -> Result<Isometry3<f32>> {
    let [x, y, z] = p.xyz.0.map(|v| v as f32);
    let [roll, pitch, yaw] = p.rpy.0.map(|v| v as f32);
    if ![x, y, z, roll, pitch, yaw].iter().all(|v| v.is_finite()) {
        return Err(SimError::Urdf {
            path: source.to_path_buf(),
            element: element.to_string(),
            message: "origin is not finite".into(),
        });
    }
    // URDF rpy: fixed-axis roll about x, then pitch about y, then yaw about z,
    // which is nalgebra's from_euler_angles convention.
    Ok(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    ))
}

fn read_link(
    link: &urdf_rs::Link,
    source: &Path,
    base_dir: &Path,
    packages: &PackageMap,
    warnings: &mut Vec<String>,
) -> Result<UrdfLink> {
    let has_primitive = link
        .collision
        .iter()
        .any(|c| !matches!(c.geometry, urdf_rs::Geometry::Mesh { .. }));
    let mut shapes = Vec::new();
    for (k, c) in link.collision.iter().enumerate() {
        let element = format!("link `{}` collision {k}", link.name);
        let pose = pose_from_urdf(&c.origin, source, &element)?;
        let err = |message: String| SimError::Urdf {
            path: source.to_path_buf(),
            element: element.clone(),
            message,
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let shape = match &c.geometry {
            urdf_rs::Geometry::Box { size } => {
                if !size.0.iter().all(|&v| positive(v)) {
                    return Err(err(format!("box size {:?} must be positive", size.0)));
                }
                let [a, b, cz] = size.0.map(|v| v as f32 / 2.0);
                (pose, SharedShape::cuboid(a, b, cz))
            }
            urdf_rs::Geometry::Sphere { radius } => {
                if !positive(*radius) {
                    return Err(err(format!("sphere radius {radius} must be positive")));
                }
                (pose, SharedShape::ball(*radius as f32))
            }
            urdf_rs::Geometry::Cylinder { radius, length }
            | urdf_rs::Geometry::Capsule { radius, length } => {
                if !(positive(*radius) && positive(*length)) {
                    return Err(err(format!(
                        "radius {radius} and length {length} must be positive"
                    )));
                }
                let (r, h) = (*radius as f32, *length as f32 / 2.0);
                // URDF cylinders and capsules run along z; parry's along y.
                let y_to_z = UnitQuaternion::from_axis_angle(
                    &Vector3::x_axis(),
                    std::f32::consts::FRAC_PI_2,
                );
                let shape = if matches!(c.geometry, urdf_rs::Geometry::Cylinder { .. }) {
                    SharedShape::cylinder(h, r)
                } else {
                    SharedShape::capsule_y(h, r)
                };
                (pose * y_to_z, shape)
            }
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let scale = scale.map(|s| s.0.map(|v| v as f32)).unwrap_or([1.0; 3]);
                match read_mesh_hull(filename, scale, source, base_dir, packages, &element)? {
                    MeshHull::Hull(shape) => (pose, shape),
                    MeshHull::Collada(path) if has_primitive => {
                        warnings.push(format!(
                            "{element}: COLLADA mesh {} is not read and has no .convex.stl sibling; \
                             the link's primitive collision shapes stand in",
                            path.display()
                        ));
                        continue;
                    }
                    MeshHull::Collada(path) => {
                        return Err(SimError::Mesh {
                            urdf: source.to_path_buf(),
                            element,
                            mesh: path,
                            message: "COLLADA (.dae) is not read, and there is neither a sibling \
                                      `.dae.convex.stl` nor a primitive collision shape"
                                .into(),
                        });
                    }
                }
            }
        };
        shapes.push(shape);
    }
    let mass_properties = link_mass_properties(link, &shapes, source, warnings)?;
    Ok(UrdfLink {
        name: link.name.clone(),
        shapes,
        mass_properties,
    })
}

enum MeshHull {
    Hull(SharedShape),
    /// A `.dae` without a convex STL beside it.
    Collada(PathBuf),
}

fn read_mesh_hull(
    filename: &str,
    scale: [f32; 3],
    source: &Path,
    base_dir: &Path,
    packages: &PackageMap,
    element: &str,
) -> Result<MeshHull> {
    let mesh_err = |mesh: PathBuf, message: String| SimError::Mesh {
        urdf: source.to_path_buf(),
        element: element.to_string(),
        mesh,
        message,
    };
    let path = packages
        .resolve(filename, base_dir)
        .map_err(|e| mesh_err(PathBuf::from(filename), e.to_string()))?;
    if !scale.iter().all(|s| s.is_finite() && *s != 0.0) {
        return Err(mesh_err(
            path,
            format!("scale {scale:?} must be finite and non-zero"),
        ));
    }
    let is_dae = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("dae"));
    let file = if is_dae {
        let mut sibling = path.clone().into_os_string();
        sibling.push(".convex.stl");
        let sibling = PathBuf::from(sibling);
        if !sibling.is_file() {
            return Ok(MeshHull::Collada(path));
        }
        sibling
    } else {
        path
    };
    if !file.is_file() {
        return Err(mesh_err(file, "file not found".into()));
    }
    let mesh =
        cloud::io::read_triangle_mesh(&file).map_err(|e| mesh_err(file.clone(), e.to_string()))?;
    if mesh.triangles().is_empty() {
        return Err(mesh_err(file, "the mesh has no triangles".into()));
    }
    let raw: Vec<Vector> = mesh
        .vertices()
        .iter()
        .map(|p| Vector::new(p.x, p.y, p.z))
        .collect();
    if raw.is_empty() {
        return Err(mesh_err(file, "the mesh has no triangles".into()));
    }
    let points: Vec<Vector> = raw
        .iter()
        .map(|p| Vector::new(p.x * scale[0], p.y * scale[1], p.z * scale[2]))
        .collect();
    SharedShape::convex_hull(&points)
        .map(MeshHull::Hull)
        .ok_or_else(|| {
            mesh_err(
                file,
                format!("the convex hull of its {} vertices is flat", points.len()),
            )
        })
}

fn link_mass_properties(
    link: &urdf_rs::Link,
    shapes: &[(Isometry3<f32>, SharedShape)],
    source: &Path,
    warnings: &mut Vec<String>,
) -> Result<MassProperties> {
    let element = format!("link `{}` inertial", link.name);
    let inertial = &link.inertial;
    let mass = inertial.mass.value as f32;
    if mass.is_finite() && mass > 0.0 {
        let i = &inertial.inertia;
        let m = Matrix3::new(
            i.ixx, i.ixy, i.ixz, //
            i.ixy, i.iyy, i.iyz, //
            i.ixz, i.iyz, i.izz,
        )
        .map(|v| v as f32);
        if !m.iter().all(|v| v.is_finite()) || m.diagonal().iter().any(|&d| d < 0.0) {
            return Err(SimError::Urdf {
                path: source.to_path_buf(),
                element,
                message: "inertia must be finite with a non-negative diagonal".into(),
            });
        }
        let origin = pose_from_urdf(&inertial.origin, source, &element)?;
        let r = origin.rotation.to_rotation_matrix();
        let world = r.matrix() * m * r.matrix().transpose();
        let cols = |c: usize| Vector::new(world[(0, c)], world[(1, c)], world[(2, c)]);
        return Ok(MassProperties::with_inertia_matrix(
            vec_to_rapier(&origin.translation.vector),
            mass,
            Matrix::from_cols(cols(0), cols(1), cols(2)),
        ));
    }
    let from_shapes = shapes
        .iter()
        .map(|(pose, s)| {
            s.mass_properties(DEFAULT_LINK_DENSITY_KG_M3)
                .transform_by(&pose_to_rapier(pose))
        })
        .fold(MassProperties::default(), |a, b| a + b);
    let props = if from_shapes.mass() >= MIN_LINK_MASS_KG {
        from_shapes
    } else {
        let r = 0.01f32;
        MassProperties::new(
            from_shapes.local_com,
            MIN_LINK_MASS_KG,
            Vector::splat(0.4 * MIN_LINK_MASS_KG * r * r),
        )
    };
    warnings.push(format!(
        "link `{}`: no inertial; using {:.4} kg from its collision shapes at {} kg/m³ (at least {} kg)",
        link.name,
        props.mass(),
        DEFAULT_LINK_DENSITY_KG_M3,
        MIN_LINK_MASS_KG
    ));
    Ok(props)
}
