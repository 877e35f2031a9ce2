//! The sources read from disk: YCB-Video scenes (`root/data/NNNN`) and BOP
//! splits, each scene's frames cut into pairs with bad input handled by the
//! skip policy.

use std::collections::BTreeMap;
use std::path::Path;

use super::{BuildConfig, ShardSink};
use crate::bop::{self, BopModelInfo, BopScene, extract_bop_pairs};
use crate::error::{DatasetError, Result};
use crate::pairs::{ModelLibrary, extract_pairs};
use crate::skips::{SkipPolicy, skip_bad_input};
use crate::ycb::YcbFrame;

/// The first `count` scene directories of a YCB-Video `data` directory, in
/// name order.
pub(super) fn list_scenes(data_dir: &Path, count: usize) -> Result<Vec<String>> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(data_dir).map_err(|e| DatasetError::io(data_dir, e))? {
        let entry = entry.map_err(|e| DatasetError::io(data_dir, e))?;
        if entry.path().is_dir()
            && let Some(name) = entry.file_name().to_str()
        {
            names.push(name.to_string());
        }
    }
    names.sort();
    if names.len() < count {
        return Err(DatasetError::bad_field(
            data_dir,
            "scene directories",
            format!("at least {count} (scenes)"),
            names.len().to_string(),
        ));
    }
    names.truncate(count);
    Ok(names)
}

/// The first `count` scene directory names of a BOP split, in name order.
pub(super) fn bop_scene_names(split_dir: &Path, count: usize) -> Result<Vec<String>> {
    let mut names = Vec::new();
    for dir in bop::list_scenes(split_dir)? {
        let name = dir.file_name().and_then(|n| n.to_str()).ok_or_else(|| {
            DatasetError::bad_field(
                split_dir,
                "scene directories",
                "UTF-8 names",
                dir.display().to_string(),
            )
        })?;
        names.push(name.to_string());
    }
    if names.len() < count {
        return Err(DatasetError::bad_field(
            split_dir,
            "scene directories (holding scene_gt.json)",
            format!("at least {count} (scenes)"),
            names.len().to_string(),
        ));
    }
    names.truncate(count);
    Ok(names)
}

/// `--objects` of a BOP build must name models of `models_info.json`.
pub(super) fn check_bop_objects(
    objects: &[String],
    info: &BTreeMap<u32, BopModelInfo>,
    models_dir: &Path,
) -> Result<()> {
    let known: Vec<String> = info.keys().map(|id| format!("obj_{id:06}")).collect();
    if let Some(unknown) = objects.iter().find(|o| !known.contains(o)) {
        return Err(DatasetError::bad_field(
            &models_dir.join("models_info.json"),
            "objects",
            format!("one of {}", known.join(", ")),
            unknown.clone(),
        ));
    }
    Ok(())
}

/// Frame numbers of a YCB-Video scene directory (any of the files
/// `XXXXXX-{depth,label}.png`, `XXXXXX-meta.mat`), ascending; a frame with
/// one of its files missing is listed, so that reading it reports the file.
fn list_frames(scene_dir: &Path) -> Result<Vec<u32>> {
    let mut frames = Vec::new();
    for entry in std::fs::read_dir(scene_dir).map_err(|e| DatasetError::io(scene_dir, e))? {
        let entry = entry.map_err(|e| DatasetError::io(scene_dir, e))?;
        if let Some(n) = entry.file_name().to_str().and_then(|f| {
            ["-meta.mat", "-depth.png", "-label.png"]
                .iter()
                .find_map(|suffix| f.strip_suffix(suffix))
                .and_then(|n| n.parse::<u32>().ok())
        }) {
            frames.push(n);
        }
    }
    frames.sort_unstable();
    frames.dedup();
    if frames.is_empty() {
        return Err(DatasetError::MissingField {
            path: scene_dir.to_path_buf(),
            field: "frames (XXXXXX-meta.mat, -depth.png, -label.png)".into(),
        });
    }
    Ok(frames)
}

/// Pairs of real YCB-Video scene `name`: frames 1, 1 + every, ... present;
/// bad frames (and an unreadable scene) are handled by `policy`.
pub(super) fn ycb_video_cuts(
    config: &BuildConfig,
    policy: SkipPolicy,
    root: &Path,
    library: &ModelLibrary,
    sink: &mut ShardSink,
) -> Result<()> {
    let name = sink.name;
    let scene_dir = root.join("data").join(name);
    let Some(frames) = skip_bad_input(
        list_frames(&scene_dir),
        policy,
        Some(name),
        None,
        &mut sink.skipped,
    )?
    else {
        return Ok(());
    };
    for frame_number in frames {
        if (frame_number.saturating_sub(1)) % config.every != 0 {
            continue;
        }
        let extraction = YcbFrame::read(&scene_dir, frame_number).and_then(|frame| {
            extract_pairs(
                &frame,
                library,
                &config.pair,
                &config.variants,
                name,
                frame_number,
                config.seed,
            )
        });
        let Some(ex) = skip_bad_input(
            extraction,
            policy,
            Some(name),
            Some(frame_number),
            &mut sink.skipped,
        )?
        else {
            continue;
        };
        for (_, reason) in &ex.skipped {
            sink.rejected.count(reason);
        }
        // Real frames hold every annotated object; `--objects` keeps the chosen ones.
        for sample in ex.samples {
            if config.objects.is_empty() || config.objects.contains(&sample.object) {
                sink.push(sample, frame_number, None)?;
            }
        }
    }
    Ok(())
}

/// Pairs of BOP scene `name` of `split_dir`: image ids `ids[0]`,
/// `ids[every]`, ... of its `scene_gt.json`; bad images (and an unreadable
/// scene) are handled by `policy`.
pub(super) fn bop_cuts(
    config: &BuildConfig,
    policy: SkipPolicy,
    split_dir: &Path,
    library: &ModelLibrary,
    sink: &mut ShardSink,
) -> Result<()> {
    let name = sink.name;
    let scene_dir = split_dir.join(name);
    let opened = BopScene::open(&scene_dir).and_then(|scene| {
        // Pairs need the visible masks; a scene without them is unusable input.
        let masks = scene_dir.join("mask_visib");
        if masks.is_dir() {
            Ok(scene)
        } else {
            Err(DatasetError::io(
                &masks,
                std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "no mask_visib directory (needed for pairs)",
                ),
            ))
        }
    });
    let Some(scene) = skip_bad_input(opened, policy, Some(name), None, &mut sink.skipped)? else {
        return Ok(());
    };
    for image_id in scene.image_ids().into_iter().step_by(config.every as usize) {
        let extraction = scene.read_frame(image_id).and_then(|frame| {
            if frame.instances.len() > u8::MAX as usize {
                return Err(DatasetError::bad_field(
                    &scene_dir.join(bop::SCENE_GT),
                    &format!("\"{image_id}\""),
                    "at most 255 instances (an 8-bit label image)",
                    frame.instances.len().to_string(),
                ));
            }
            extract_bop_pairs(
                &frame,
                library,
                &config.pair,
                &config.variants,
                name,
                config.seed,
            )
        });
        let Some(ex) = skip_bad_input(
            extraction,
            policy,
            Some(name),
            Some(image_id),
            &mut sink.skipped,
        )?
        else {
            continue;
        };
        for skip in &ex.skipped {
            sink.rejected.count(&skip.reason);
        }
        for s in ex.samples {
            if config.objects.is_empty() || config.objects.contains(&s.sample.object) {
                sink.push(s.sample, image_id, s.visib_fract)?;
            }
        }
    }
    Ok(())
}
