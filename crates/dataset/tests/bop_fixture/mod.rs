//! A rendered BOP fixture shared by the BOP tests: two box models, and
//! frames rendered with the instances' masks, depth and infos.

#![allow(dead_code)]

use cloud::TriangleMesh;
use cloud::camera::PinholeCamera;
use dataset::bop::{BopCamera, BopFrame, BopGtInfo, BopInstance};
use dataset::synthetic::{LabeledMesh, render_labeled};
use dataset::ycb::{GrayImage, isometry_to_pose};
use nalgebra::{Isometry3, Vector3};

pub const W: u32 = 160;
pub const H: u32 = 120;
/// Millimetres per depth unit, as in BOP's YCB-V and T-LESS.
pub const DEPTH_SCALE: f64 = 0.1;

pub fn camera() -> PinholeCamera {
    PinholeCamera {
        fx: 200.0,
        fy: 200.0,
        cx: 79.5,
        cy: 59.5,
        width: W,
        height: H,
    }
}

pub fn cam_k() -> [[f64; 3]; 3] {
    [[200.0, 0.0, 79.5], [0.0, 200.0, 59.5], [0.0, 0.0, 1.0]]
}

/// An axis-aligned box centred on the origin, outward-facing triangles.
pub fn cuboid(hx: f32, hy: f32, hz: f32) -> TriangleMesh {
    TriangleMesh::cuboid([2.0 * hx, 2.0 * hy, 2.0 * hz]).unwrap()
}

/// Renders instances `(obj_id, mesh, camera_from_object)` into a BOP frame
/// with the camera at the world origin; depth quantised to `DEPTH_SCALE` mm.
pub fn render_frame(image_id: u32, objects: &[(u32, &TriangleMesh, Isometry3<f32>)]) -> BopFrame {
    let labeled: Vec<LabeledMesh> = objects
        .iter()
        .enumerate()
        .map(|(k, (_, mesh, pose))| LabeledMesh {
            mesh,
            world_from_object: *pose,
            label: k as u8 + 1,
        })
        .collect();
    let view = render_labeled(&labeled, &camera(), &Isometry3::identity()).unwrap();
    let depth = view
        .depth_m
        .iter()
        .map(|&d| (d as f64 * 1000.0 / DEPTH_SCALE).round() as u16)
        .collect();
    let instances = objects
        .iter()
        .enumerate()
        .map(|(k, (obj_id, _, pose))| {
            let data: Vec<u8> = view
                .label
                .iter()
                .map(|&l| if l == k as u8 + 1 { 255 } else { 0 })
                .collect();
            let visib = data.iter().filter(|&&m| m != 0).count() as u64;
            BopInstance {
                obj_id: *obj_id,
                camera_from_object: isometry_to_pose(pose),
                info: Some(BopGtInfo {
                    bbox_obj: [1, 2, 30, 40],
                    bbox_visib: [3, 4, 20, 25],
                    px_count_all: visib + 7,
                    px_count_valid: visib + 3,
                    px_count_visib: visib,
                    visib_fract: visib as f64 / (visib + 7) as f64,
                }),
                mask_visib: Some(GrayImage {
                    width: W,
                    height: H,
                    data,
                }),
            }
        })
        .collect();
    BopFrame {
        image_id,
        camera: BopCamera {
            cam_k: cam_k(),
            depth_scale: DEPTH_SCALE,
            camera_from_world: Some(isometry_to_pose(&Isometry3::new(
                Vector3::new(0.01, -0.2, 0.9),
                Vector3::new(0.1, 0.2, -0.3),
            ))),
        },
        depth: GrayImage {
            width: W,
            height: H,
            data: depth,
        },
        instances,
    }
}

pub fn pose(x: f32, y: f32, z: f32, axis_angle: Vector3<f32>) -> Isometry3<f32> {
    Isometry3::new(Vector3::new(x, y, z), axis_angle)
}

/// Two frames, two objects; frame 0 shows object 1 twice.
pub fn fixture(cube: &TriangleMesh, slab: &TriangleMesh) -> Vec<BopFrame> {
    vec![
        render_frame(
            0,
            &[
                (1, cube, pose(-0.12, 0.0, 0.6, Vector3::new(0.3, 0.4, 0.0))),
                (2, slab, pose(0.1, 0.02, 0.7, Vector3::new(0.0, 0.5, 0.2))),
                (
                    1,
                    cube,
                    pose(0.02, -0.09, 0.55, Vector3::new(-0.2, 0.1, 0.7)),
                ),
            ],
        ),
        render_frame(
            7,
            &[
                (2, slab, pose(0.0, 0.0, 0.65, Vector3::new(0.4, 0.0, 0.0))),
                (1, cube, pose(0.1, 0.05, 0.5, Vector3::new(0.0, 0.9, 0.1))),
            ],
        ),
    ]
}

pub fn meshes() -> (TriangleMesh, TriangleMesh) {
    (cuboid(0.05, 0.05, 0.05), cuboid(0.08, 0.04, 0.02))
}
