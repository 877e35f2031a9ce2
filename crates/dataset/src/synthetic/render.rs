//! A CPU z-buffer renderer for several meshes at once that keeps, per pixel,
//! the depth, the label of the mesh seen and the cosine of the angle between
//! the surface normal and the viewing ray (for the sensor's grazing-angle
//! dropout).
//!
//! It generalises [`cloud::partial_view::render_depth`] to labelled scenes, on the
//! same rasteriser ([`cloud::partial_view::rasterize_triangle`]), with
//! the same conventions: OpenCV camera frame, depth = camera-frame z (metres),
//! pixel centres at integer `(u, v)`, both faces drawn, triangles clipped at
//! [`cloud::partial_view::NEAR_PLANE_M`], f64 edge functions so shared edges
//! leave no cracks.

use cloud::TriangleMesh;
use cloud::camera::PinholeCamera;
use cloud::partial_view::rasterize_triangle;
use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{DatasetError, Result};

/// A mesh placed in the world with the label its pixels get.
#[derive(Debug, Clone, Copy)]
pub struct LabeledMesh<'a> {
    /// The mesh, object frame, metres.
    pub mesh: &'a TriangleMesh,
    /// Where it is placed.
    pub world_from_object: Isometry3<f32>,
    /// Label image value (0 = background, e.g. the table).
    pub label: u8,
}

/// Ideal (noise-free) render of a scene: row-major per-pixel buffers.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedView {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Camera-frame z, metres; 0 where nothing was hit.
    pub depth_m: Vec<f32>,
    /// Label of the nearest surface; 0 where nothing (or the background) was hit.
    pub label: Vec<u8>,
    /// |cos| of the angle between the surface normal and the viewing ray, in
    /// [0, 1] (1 = facing the camera); 0 where nothing was hit.
    pub cos_incidence: Vec<f32>,
}

impl RenderedView {
    /// Pixels with the given label.
    pub fn label_count(&self, label: u8) -> usize {
        self.label.iter().filter(|&&l| l == label).count()
    }
}

/// Renders `meshes` seen from `world_from_camera` with `camera`.
pub fn render_labeled(
    meshes: &[LabeledMesh<'_>],
    camera: &PinholeCamera,
    world_from_camera: &Isometry3<f32>,
) -> Result<RenderedView> {
    camera.validate()?;
    let finite = world_from_camera
        .translation
        .vector
        .iter()
        .all(|c| c.is_finite())
        && world_from_camera
            .rotation
            .coords
            .iter()
            .all(|c| c.is_finite());
    if !finite {
        return Err(DatasetError::invalid(
            "world_from_camera",
            "pose is not finite",
        ));
    }
    let n = camera.width as usize * camera.height as usize;
    let mut target = Target {
        camera,
        depth: vec![f32::INFINITY; n],
        label: vec![0; n],
        cos: vec![0.0; n],
    };
    let camera_from_world = world_from_camera.inverse();
    for m in meshes {
        let camera_from_object = camera_from_world * m.world_from_object;
        let verts: Vec<Point3<f32>> = m
            .mesh
            .vertices()
            .iter()
            .map(|p| camera_from_object * p)
            .collect();
        for t in m.mesh.triangles() {
            let corners = t.map(|i| verts[i as usize]);
            let normal = (corners[1] - corners[0]).cross(&(corners[2] - corners[0]));
            let Some(normal) = normal.try_normalize(1e-20) else {
                continue;
            };
            rasterize_triangle(camera, &corners, |u, v, z| {
                target.shade(u, v, z, &normal, m.label)
            });
        }
    }
    let depth_m = target
        .depth
        .iter()
        .map(|&d| if d.is_finite() { d } else { 0.0 })
        .collect();
    Ok(RenderedView {
        width: camera.width,
        height: camera.height,
        depth_m,
        label: target.label,
        cos_incidence: target.cos,
    })
}

struct Target<'a> {
    camera: &'a PinholeCamera,
    depth: Vec<f32>,
    label: Vec<u8>,
    cos: Vec<f32>,
}

impl Target<'_> {
    /// Depth test for one fragment; the nearest surface also sets the label and
    /// the incidence cosine the sensor model needs for grazing-angle dropout.
    fn shade(&mut self, u: usize, v: usize, z: f32, normal: &Vector3<f32>, label: u8) {
        let cam = self.camera;
        let slot = v * cam.width as usize + u;
        if z < self.depth[slot] {
            self.depth[slot] = z;
            self.label[slot] = label;
            let ray = Vector3::new(
                (u as f32 - cam.cx) / cam.fx,
                (v as f32 - cam.cy) / cam.fy,
                1.0,
            )
            .normalize();
            self.cos[slot] = normal.dot(&ray).abs().min(1.0);
        }
    }
}
