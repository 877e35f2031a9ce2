//! Procedural and mesh-model scenes: settled, rendered, written as YCB-Video
//! frames, read back and cut into pairs, each with its visible fraction.

use super::{BuildConfig, ShardSink};
use crate::error::{DatasetError, Result};
use crate::pairs::{ModelLibrary, extract_pairs, sample_seed};
use crate::synthetic::scene::frame_seed;
use crate::synthetic::{LabeledMesh, ObjectCatalog, generate_scene_from, render_labeled};
use crate::ycb::YcbFrame;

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
        for sample in ex.samples {
            let object = scene
                .objects
                .iter()
                .find(|o| o.class_index == sample.class_index)
                .ok_or_else(|| DatasetError::invalid("scene", "sample of an unknown object"))?;
            let alone = render_labeled(
                &[LabeledMesh {
                    mesh: &object.mesh,
                    world_from_object: object.world_from_object,
                    label: 1,
                }],
                &scene.camera,
                &scene.trajectory[i],
            )?
            .label_count(1);
            let visible = if alone == 0 {
                0.0
            } else {
                sample.mask_pixels as f64 / alone as f64
            };
            sink.push(sample, frame_number, Some(visible))?;
        }
    }
    Ok(())
}
