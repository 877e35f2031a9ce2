//! Procedural and mesh-model scenes: settled, rendered, written as YCB-Video
//! frames, read back and cut into pairs, each with its visible fraction.

use super::{BuildConfig, ShardSink};
use crate::error::{DatasetError, Result};
use crate::pairs::{ModelLibrary, extract_pairs, sample_seed};
use crate::synthetic::scene::frame_seed;
use crate::synthetic::{ObjectCatalog, generate_scene_from};
use crate::ycb::YcbFrame;
use cloud::TriangleMesh;
use cloud::camera::PinholeCamera;
use cloud::partial_view::rasterize_triangle;
use nalgebra::{Isometry3, Point3};

/// Pairs of procedural scene `s`: frames rendered, written under
/// `out/frames/data/<name>` and read back through the YCB-Video reader.
/// Mesh models' ground truth comes from `models` (computed once per build);
/// procedural objects' from their per-scene shapes.
pub(super) fn procedural_cuts(
    config: &BuildConfig,
    s: usize,
    catalog: &ObjectCatalog,
    models: Option<&ModelLibrary>,
    sink: &mut ShardSink,
) -> Result<()> {
    let name = sink.name;
    let scene_seed = sample_seed(config.seed, "scene", s as u32, 0);
    let scene = generate_scene_from(catalog, &config.scene, scene_seed)?;
    let mut library = models.cloned().unwrap_or_default();
    for o in scene.objects.iter().filter(|o| o.family.is_some()) {
        library.insert_mesh(
            o.class_index,
            &o.name,
            &o.mesh,
            config.pair.points,
            o.shape_seed,
        )?;
    }
    let frames_dir = config.out.join("frames").join("data").join(name);
    std::fs::create_dir_all(&frames_dir).map_err(|e| DatasetError::io(&frames_dir, e))?;
    for i in (0..scene.trajectory.len()).step_by(config.every as usize) {
        let frame_number = i as u32 + 1;
        let frame = scene.frame(i, &config.sensor, frame_seed(scene_seed, i))?;
        frame.write(&frames_dir, frame_number)?;
        // Pairs come from the files, as they would for real data.
        let frame = YcbFrame::read(&frames_dir, frame_number)?;
        let ex = extract_pairs(
            &frame,
            &library,
            &config.pair,
            &config.variants,
            name,
            frame_number,
            config.seed,
        )?;
        for (_, reason) in &ex.skipped {
            sink.rejected.count(reason);
        }
        // Each object's unoccluded pixel count, once per frame (not per variant).
        let mut alone: Vec<(u32, usize)> = Vec::new();
        for sample in ex.samples {
            let count = match alone.iter().find(|(c, _)| *c == sample.class_index) {
                Some(&(_, n)) => n,
                None => {
                    let object = scene
                        .objects
                        .iter()
                        .find(|o| o.class_index == sample.class_index)
                        .ok_or_else(|| {
                            DatasetError::invalid("scene", "sample of an unknown object")
                        })?;
                    let n = unoccluded_pixel_count(
                        &object.mesh,
                        &object.world_from_object,
                        &scene.camera,
                        &scene.trajectory[i],
                    );
                    alone.push((sample.class_index, n));
                    n
                }
            };
            let visible = if count == 0 {
                0.0
            } else {
                sample.mask_pixels as f64 / count as f64
            };
            sink.push(sample, frame_number, Some(visible))?;
        }
    }
    Ok(())
}

/// Pixels `mesh` covers when rendered alone: exactly
/// `render_labeled(&[LabeledMesh { mesh, world_from_object, label: 1 }],
/// camera, world_from_camera)?.label_count(1)`, the denominator of the
/// visible fraction, without that render's per-pixel depth, label and
/// incidence buffers. The same vertex transform, degenerate-triangle test
/// and rasteriser are used, and a pixel counts when a fragment passes
/// `z < ∞` (the render's first depth test), so the count is the same
/// number, not an approximation. `camera` and the pose must be valid (the
/// scene's render of the same view checked them).
fn unoccluded_pixel_count(
    mesh: &TriangleMesh,
    world_from_object: &Isometry3<f32>,
    camera: &PinholeCamera,
    world_from_camera: &Isometry3<f32>,
) -> usize {
    let camera_from_object = world_from_camera.inverse() * world_from_object;
    let verts: Vec<Point3<f32>> = mesh
        .vertices()
        .iter()
        .map(|p| camera_from_object * p)
        .collect();
    let width = camera.width as usize;
    let mut covered = vec![false; width * camera.height as usize];
    let mut count = 0;
    for t in mesh.triangles() {
        let corners = t.map(|i| verts[i as usize]);
        let normal = (corners[1] - corners[0]).cross(&(corners[2] - corners[0]));
        if normal.try_normalize(1e-20).is_none() {
            continue;
        }
        rasterize_triangle(camera, &corners, |u, v, z| {
            let slot = v * width + u;
            if z < f32::INFINITY && !covered[slot] {
                covered[slot] = true;
                count += 1;
            }
        });
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{LabeledMesh, SceneConfig, generate_scene, render_labeled};

    /// The count equals the full render's on every object and frame of a
    /// few settled scenes (partly outside the image, some occluded).
    #[test]
    fn unoccluded_count_equals_the_full_render() {
        let config = SceneConfig {
            frames: 4,
            ..SceneConfig::default()
        };
        let mut checked = 0;
        for seed in [1, 2, 3] {
            let scene = generate_scene(&config, seed).unwrap();
            for (i, world_from_camera) in scene.trajectory.iter().enumerate() {
                for o in &scene.objects {
                    let full = render_labeled(
                        &[LabeledMesh {
                            mesh: &o.mesh,
                            world_from_object: o.world_from_object,
                            label: 1,
                        }],
                        &scene.camera,
                        world_from_camera,
                    )
                    .unwrap()
                    .label_count(1);
                    let fast = unoccluded_pixel_count(
                        &o.mesh,
                        &o.world_from_object,
                        &scene.camera,
                        world_from_camera,
                    );
                    assert_eq!(fast, full, "scene {seed} frame {i} object {}", o.name);
                    checked += usize::from(full > 0);
                }
            }
        }
        assert!(checked >= 20, "only {checked} visible objects checked");
    }
}
