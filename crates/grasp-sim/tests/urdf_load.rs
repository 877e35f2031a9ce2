//! Loading grippers: the shipped URDFs, the real Robotiq ones, and URDFs
//! that are wrong in the ways a hand-edited file is.

mod common;

use std::path::Path;

use grasp_sim::urdf::read_urdf_file;
use grasp_sim::{BuiltinGripper, GripperModel, PackageMap, SimError};
use nalgebra::Isometry3;

#[test]
fn every_shipped_urdf_loads_without_warnings() {
    let expected_fingers = [
        (BuiltinGripper::ParallelJaw, 2, 2),
        (BuiltinGripper::ThreeFinger, 3, 9),
        (BuiltinGripper::Barrett, 3, 8),
    ];
    for (kind, fingers, joints) in expected_fingers {
        let g = GripperModel::builtin(kind).unwrap();
        assert_eq!(g.fingers.len(), fingers, "{kind:?}");
        assert_eq!(g.joints.len(), joints, "{kind:?}");
        assert!(
            g.report.warnings.is_empty(),
            "{kind:?}: {:?}",
            g.report.warnings
        );
        assert_eq!(g.bodies.len(), joints + 1);
        for b in &g.bodies {
            assert!(
                !b.shapes.is_empty() && b.mass_properties.mass() > 0.0,
                "{b:?}"
            );
        }
        assert_eq!(BuiltinGripper::from_name(kind.name()), Some(kind));
    }
    // The file on disk is the one embedded.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("urdf");
    for kind in BuiltinGripper::ALL {
        let text = std::fs::read_to_string(dir.join(kind.file_name())).unwrap();
        assert_eq!(text, kind.urdf());
    }
}

#[test]
fn real_robotiq_grippers_load() {
    let Some(dir) = common::shared_grippers_dir() else {
        return;
    };
    let packages = PackageMap::new()
        .with(
            "robotiq_2f_85_gripper_visualization",
            dir.join("robotiq_2f85/robotiq_2f_85_gripper_visualization"),
        )
        .with(
            "robotiq_3f_gripper_visualization",
            dir.join("robotiq_3f/robotiq_3f_gripper_visualization"),
        );
    let two = GripperModel::from_urdf_file(
        &dir.join("robotiq_2f85/robotiq_2f85.urdf"),
        &packages,
        Isometry3::identity(),
    )
    .unwrap();
    // 6 movable joints (finger_joint and its 5 mimics); the pads are fixed.
    assert_eq!(two.joints.len(), 6);
    assert_eq!(two.fingers.len(), 4, "{:?}", two.fingers);
    // Links whose inertial is commented out got defaults, reported not printed.
    assert!(
        two.report
            .warnings
            .iter()
            .any(|w| w.contains("left_outer_knuckle") && w.contains("no inertial")),
        "{:?}",
        two.report.warnings
    );
    // The .dae collision meshes were replaced by their .convex.stl siblings,
    // in millimetres scaled by 0.001: a knuckle is centimetres, not metres.
    let knuckle = two
        .bodies
        .iter()
        .find(|b| b.links[0] == "left_outer_knuckle")
        .unwrap();
    let aabb = knuckle.shapes[0].1.compute_local_aabb();
    let extent = (aabb.maxs - aabb.mins).max_element();
    assert!(extent > 0.01 && extent < 0.1, "{extent}");

    let three = GripperModel::from_urdf_file(
        &dir.join("robotiq_3f/robotiq_3f_articulated.urdf"),
        &packages,
        Isometry3::identity(),
    )
    .unwrap();
    assert_eq!(
        three.joints.len(),
        11,
        "{:?}",
        three.joints.iter().map(|j| &j.name).collect::<Vec<_>>()
    );
    assert_eq!(three.fingers.len(), 3, "{:?}", three.fingers);
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const LINK: &str = r#"<link name="base"><collision><geometry><box size="0.1 0.1 0.02"/></geometry></collision></link>"#;

fn finger_joint(child: &str) -> String {
    format!(
        r#"<joint name="slide" type="prismatic"><parent link="base"/><child link="{child}"/>
           <axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="1"/></joint>"#
    )
}

#[test]
fn joint_naming_a_missing_link_is_an_error_naming_file_and_joint() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(r#"<robot name="r">{LINK}{}</robot>"#, finger_joint("ghost"));
    let p = write(dir.path(), "missing_link.urdf", &text);
    let e = read_urdf_file(&p, &PackageMap::new()).unwrap_err();
    assert!(matches!(e, SimError::Urdf { .. }), "{e:?}");
    let s = e.to_string();
    assert!(
        s.contains("missing_link.urdf") && s.contains("joint `slide`") && s.contains("ghost"),
        "{s}"
    );
}

#[test]
fn missing_and_empty_meshes_are_errors_naming_file_and_link() {
    let dir = tempfile::tempdir().unwrap();
    let finger = |mesh: &str| {
        format!(
            r#"<robot name="r">{LINK}<link name="finger"><collision><geometry>
               <mesh filename="{mesh}"/></geometry></collision></link>{}</robot>"#,
            finger_joint("finger")
        )
    };
    let p = write(
        dir.path(),
        "missing_mesh.urdf",
        &finger("package://pkg/meshes/nowhere.stl"),
    );
    let packages = PackageMap::new().with("pkg", dir.path());
    let s = read_urdf_file(&p, &packages).unwrap_err().to_string();
    assert!(
        s.contains("missing_mesh.urdf") && s.contains("link `finger`") && s.contains("nowhere.stl"),
        "{s}"
    );
    assert!(s.contains("not found"), "{s}");

    // An unmapped package is named.
    let s = read_urdf_file(&p, &PackageMap::new())
        .unwrap_err()
        .to_string();
    assert!(s.contains("package `pkg`"), "{s}");

    // An OBJ with vertices and no faces.
    write(dir.path(), "empty.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
    let p = write(dir.path(), "empty_mesh.urdf", &finger("empty.obj"));
    let s = read_urdf_file(&p, &packages).unwrap_err().to_string();
    assert!(
        s.contains("empty_mesh.urdf") && s.contains("link `finger`") && s.contains("empty.obj"),
        "{s}"
    );

    // COLLADA with no convex sibling and no primitive shape.
    write(dir.path(), "finger.dae", "<COLLADA/>");
    let p = write(dir.path(), "dae.urdf", &finger("finger.dae"));
    let s = read_urdf_file(&p, &packages).unwrap_err().to_string();
    assert!(
        s.contains("link `finger`") && s.contains("finger.dae") && s.contains("COLLADA"),
        "{s}"
    );

    // A mesh that does load: a tetrahedron in millimetres, scaled.
    write(
        dir.path(),
        "tet.obj",
        "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    );
    let text =
        finger("tet.obj").replace(r#"tet.obj"/>"#, r#"tet.obj" scale="0.001 0.001 0.001"/>"#);
    let p = write(dir.path(), "tet.urdf", &text);
    let robot = read_urdf_file(&p, &packages).unwrap();
    let finger = robot.links.iter().find(|l| l.name == "finger").unwrap();
    let aabb = finger.shapes[0].1.compute_local_aabb();
    assert!(((aabb.maxs - aabb.mins).max_element() - 0.01).abs() < 1e-6);
    assert!(
        robot
            .warnings
            .iter()
            .any(|w| w.contains("link `finger`") && w.contains("no inertial"))
    );
}

#[test]
fn xacro_two_roots_and_bad_xml_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "hand.urdf.xacro",
        r#"<robot name="r" xmlns:xacro="http://ros.org/wiki/xacro"><xacro:include filename="x"/></robot>"#,
    );
    let e = read_urdf_file(&p, &PackageMap::new()).unwrap_err();
    assert!(matches!(e, SimError::Xacro { .. }), "{e:?}");
    assert!(e.to_string().contains("hand.urdf.xacro"));

    let two_roots = format!(r#"<robot name="r">{LINK}<link name="loose"/></robot>"#);
    let p = write(dir.path(), "two_roots.urdf", &two_roots);
    let s = read_urdf_file(&p, &PackageMap::new())
        .unwrap_err()
        .to_string();
    assert!(
        s.contains("two_roots.urdf") && s.contains("2 root links"),
        "{s}"
    );

    let p = write(
        dir.path(),
        "broken.urdf",
        "<robot name=\"r\"><link name=\"a\">",
    );
    let e = read_urdf_file(&p, &PackageMap::new()).unwrap_err();
    assert!(matches!(e, SimError::UrdfParse { .. }), "{e:?}");

    let no_joint = format!(r#"<robot name="r">{LINK}</robot>"#);
    let p = write(dir.path(), "rigid.urdf", &no_joint);
    let s = GripperModel::from_urdf_file(&p, &PackageMap::new(), Isometry3::identity())
        .unwrap_err()
        .to_string();
    assert!(s.contains("no movable joint"), "{s}");
}
