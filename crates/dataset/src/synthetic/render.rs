//! A CPU z-buffer renderer for several meshes at once that keeps, per pixel,
//! the depth, the label of the mesh seen and the cosine of the angle between
//! the surface normal and the viewing ray (for the sensor's grazing-angle
//! dropout).
//!
//! It generalises [`cloud::partial_view::render_depth`] to labelled scenes with
//! the same conventions: OpenCV camera frame, depth = camera-frame z (metres),
//! pixel centres at integer `(u, v)`, both faces drawn, triangles clipped at
//! [`cloud::partial_view::NEAR_PLANE_M`], f64 edge functions so shared edges
//! leave no cracks.

use cloud::TriangleMesh;
use cloud::camera::PinholeCamera;
use cloud::partial_view::NEAR_PLANE_M;
use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{DatasetError, Result};

/// A mesh placed in the world with the label its pixels get.
#[derive(Debug, Clone, Copy)]
pub struct LabeledMesh<'a> {
    pub mesh: &'a TriangleMesh,
    pub world_from_object: Isometry3<f32>,
    /// Label image value (0 = background, e.g. the table).
    pub label: u8,
}

/// Ideal (noise-free) render of a scene: row-major per-pixel buffers.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedView {
    pub width: u32,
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
            let (clipped, k) = clip_near(&corners);
            for j in 1..k.saturating_sub(1) {
                target.rasterise([clipped[0], clipped[j], clipped[j + 1]], &normal, m.label);
            }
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

/// Sutherland–Hodgman against z ≥ near: a triangle becomes at most a quad.
fn clip_near(tri: &[Point3<f32>; 3]) -> ([Point3<f32>; 4], usize) {
    let mut out = [Point3::origin(); 4];
    let mut n = 0;
    for i in 0..3 {
        let (p, q) = (tri[i], tri[(i + 1) % 3]);
        let (p_in, q_in) = (p.z >= NEAR_PLANE_M, q.z >= NEAR_PLANE_M);
        if p_in {
            out[n] = p;
            n += 1;
        }
        if p_in != q_in {
            let s = (NEAR_PLANE_M - p.z) / (q.z - p.z);
            out[n] = p + (q - p) * s;
            n += 1;
        }
    }
    (out, n)
}

struct Target<'a> {
    camera: &'a PinholeCamera,
    depth: Vec<f32>,
    label: Vec<u8>,
    cos: Vec<f32>,
}

impl Target<'_> {
    fn rasterise(&mut self, tri: [Point3<f32>; 3], normal: &Vector3<f32>, label: u8) {
        let cam = self.camera;
        let screen = tri.map(|p| {
            let iz = 1.0 / p.z as f64;
            (
                cam.fx as f64 * p.x as f64 * iz + cam.cx as f64,
                cam.fy as f64 * p.y as f64 * iz + cam.cy as f64,
                iz,
            )
        });
        let [(x0, y0, iz0), (x1, y1, iz1), (x2, y2, iz2)] = screen;
        let area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0);
        if !area.is_finite() || area.abs() < 1e-12 {
            return;
        }
        let (w, h) = (cam.width as f64, cam.height as f64);
        let lo_u = x0.min(x1).min(x2).ceil().max(0.0);
        let hi_u = x0.max(x1).max(x2).floor().min(w - 1.0);
        let lo_v = y0.min(y1).min(y2).ceil().max(0.0);
        let hi_v = y0.max(y1).max(y2).floor().min(h - 1.0);
        if lo_u > hi_u || lo_v > hi_v {
            return;
        }
        const EDGE_SLACK: f64 = -1e-9;
        let inv_area = 1.0 / area;
        for v in lo_v as usize..=hi_v as usize {
            let py = v as f64;
            for u in lo_u as usize..=hi_u as usize {
                let px = u as f64;
                let b0 = ((x1 - px) * (y2 - py) - (y1 - py) * (x2 - px)) * inv_area;
                let b1 = ((x2 - px) * (y0 - py) - (y2 - py) * (x0 - px)) * inv_area;
                let b2 = 1.0 - b0 - b1;
                if b0 < EDGE_SLACK || b1 < EDGE_SLACK || b2 < EDGE_SLACK {
                    continue;
                }
                let z = (1.0 / (b0 * iz0 + b1 * iz1 + b2 * iz2)) as f32;
                let slot = v * cam.width as usize + u;
                if z < self.depth[slot] {
                    self.depth[slot] = z;
                    self.label[slot] = label;
                    let ray = Vector3::new(
                        (px as f32 - cam.cx) / cam.fx,
                        (py as f32 - cam.cy) / cam.fy,
                        1.0,
                    )
                    .normalize();
                    self.cos[slot] = normal.dot(&ray).abs().min(1.0);
                }
            }
        }
    }
}
