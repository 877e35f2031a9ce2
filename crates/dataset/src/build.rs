//! Building a dataset directory: procedural scenes → YCB-Video frames → pairs
//! (or real YCB-Video scenes → pairs) → shards + `manifest.json`, resumable.
//!
//! Layout of `out`:
//!
//! - `frames/data/NNNN/XXXXXX-{depth,label}.png`, `-meta.mat`: the rendered
//!   frames that pairs were cut from (only every `every`-th frame is
//!   rendered), read back through [`crate::ycb`] exactly as real data.
//!   Absent for [`Source::YcbVideo`], whose frames are read in place.
//! - `shards/NNNN-partial.npy`, `shards/NNNN-complete.npy`: float32
//!   `[S, points, 3]`, one shard per scene, normalised coordinates.
//! - `shards/NNNN.json`: the shard's sample records; written last, so its
//!   presence marks the shard complete (the progress record for resuming).
//! - `manifest.json`: build parameters, splits and every sample's record
//!   (`object`, `split`, `scene`, `frame`, `shard`, `index`, ...), written
//!   atomically after all shards.
//!
//! Each scene's output depends only on the build parameters and the scene
//! index (every seed is derived from them), so a build interrupted at any
//! point and run again skips the completed shards and ends with the same
//! bytes as an uninterrupted build, for any number of jobs.
//!
//! Split: scenes are shuffled with the seed; the first `round(0.8·N)` are
//! `train`, the rest `test` (the paper's 0.8/0.2, by scene so no object view
//! of a test scene is seen in training).

use std::path::{Path, PathBuf};

use cloud::io::write_file_atomically;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{DatasetError, Result};
use crate::pairs::{
    ModelLibrary, PairConfig, PairFrame, PairSample, SCHEMA_VERSION, extract_pairs, sample_seed,
};
use crate::shards::write_cloud_batch_npy;
use crate::synthetic::scene::frame_seed;
use crate::synthetic::{
    LabeledMesh, ObjectCatalog, SceneConfig, SensorModel, generate_scene_from, render_labeled,
};
use crate::ycb::YcbFrame;

/// Share of scenes in the training split.
pub const TRAIN_FRACTION: f64 = 0.8;

/// Where the frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// Procedural scenes rendered with the sensor model ([`crate::synthetic`]).
    Procedural,
    /// A YCB-Video directory: scenes `root/data/NNNN/` (the first `scenes` in
    /// name order) and models `root/models/<class name>/points.xyz`.
    YcbVideo { root: PathBuf },
    /// Scenes of mesh models, one subdirectory of `dir` per object
    /// ([`ObjectCatalog::load_dir`]), rendered like [`Source::Procedural`].
    Models { dir: PathBuf },
}

/// What to build.
#[derive(Debug, Clone)]
pub struct BuildConfig {
    pub out: PathBuf,
    pub source: Source,
    pub scenes: usize,
    /// Use every `every`-th frame of each scene's trajectory (the paper: 5).
    pub every: u32,
    pub variants: Vec<PairFrame>,
    pub seed: u64,
    pub pair: PairConfig,
    pub scene: SceneConfig,
    pub sensor: SensorModel,
    /// Worker threads (scenes built in parallel); output does not depend on it.
    pub jobs: usize,
}

/// One sample's record in a shard's JSON and the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    pub object: String,
    pub class_index: u32,
    pub split: String,
    pub scene: String,
    /// YCB-Video frame number (file `XXXXXX`).
    pub frame: u32,
    /// `canonical` or `camera`.
    pub frame_variant: String,
    /// Shard name: files `shards/<shard>-{partial,complete}.npy`.
    pub shard: String,
    /// Row in the shard arrays.
    pub index: usize,
    /// Normalisation: metres = stored · scale + center.
    pub center: [f32; 3],
    pub scale: f32,
    /// `camera_from_object`, row-major 3×4.
    pub camera_from_object: [[f64; 4]; 3],
    /// Labelled pixels / pixels the object covers with nothing in front;
    /// known for rendered scenes only (`null` for real frames).
    pub visible_fraction: Option<f64>,
    pub mask_pixels: usize,
    pub depth_points: usize,
    pub kept_points: usize,
    pub seed: u64,
    pub schema_version: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct ShardRecord {
    shard: String,
    samples: Vec<SampleRecord>,
}

#[derive(Debug, Serialize)]
struct Manifest<'a> {
    schema_version: u32,
    generator: String,
    source: &'static str,
    seed: u64,
    scenes: usize,
    /// Trajectory length of procedural scenes; `null` for real data.
    frames_per_scene: Option<u32>,
    every: u32,
    variants: Vec<&'static str>,
    points: usize,
    outlier_nb_points: usize,
    outlier_radius_m: f32,
    min_visible_points: usize,
    train_scenes: Vec<String>,
    test_scenes: Vec<String>,
    shards: Vec<&'a str>,
    samples: Vec<&'a SampleRecord>,
}

/// What a build did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BuildReport {
    pub samples: usize,
    pub shards_built: usize,
    pub shards_skipped: usize,
}

fn scene_name(i: usize) -> String {
    format!("{i:04}")
}

/// `train`/`test` per scene index.
pub fn split_scenes(scenes: usize, seed: u64) -> Vec<&'static str> {
    let mut order: Vec<usize> = (0..scenes).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(sample_seed(
        seed, "split", 0, 0,
    )));
    let train = (scenes as f64 * TRAIN_FRACTION).round() as usize;
    let mut split = vec!["test"; scenes];
    for &s in &order[..train.min(scenes)] {
        split[s] = "train";
    }
    split
}

/// Builds (or resumes) the dataset; `on_shard` is called after each scene.
pub fn build_dataset(config: &BuildConfig, on_shard: &(dyn Fn() + Sync)) -> Result<BuildReport> {
    if config.scenes == 0 || config.every == 0 || config.variants.is_empty() || config.jobs == 0 {
        return Err(DatasetError::invalid(
            "config",
            "scenes, every and jobs must be ≥ 1 and at least one frame variant given",
        ));
    }
    let shards_dir = config.out.join("shards");
    std::fs::create_dir_all(&shards_dir).map_err(|e| DatasetError::io(&shards_dir, e))?;
    let catalog = match &config.source {
        Source::Models { dir } => ObjectCatalog::load_dir(dir)?,
        _ => ObjectCatalog::procedural(),
    };
    let (names, library) = match &config.source {
        Source::Procedural => ((0..config.scenes).map(scene_name).collect(), None),
        Source::Models { .. } => {
            let library = catalog.model_library(config.pair.points, config.seed)?;
            ((0..config.scenes).map(scene_name).collect(), Some(library))
        }
        Source::YcbVideo { root } => {
            let names = list_scenes(&root.join("data"), config.scenes)?;
            let library = ModelLibrary::load_ycb_video(&root.join("models"), config.pair.points)?;
            (names, Some(library))
        }
    };
    let split = split_scenes(config.scenes, config.seed);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.jobs)
        .build()
        .map_err(|e| DatasetError::invalid("jobs", e.to_string()))?;
    let results: Vec<Result<(ShardRecord, bool)>> = pool.install(|| {
        (0..config.scenes)
            .into_par_iter()
            .map(|s| {
                let r = build_scene(
                    config,
                    s,
                    &names[s],
                    split[s],
                    &shards_dir,
                    library.as_ref(),
                    &catalog,
                );
                on_shard();
                r
            })
            .collect()
    });
    let mut shards = Vec::with_capacity(results.len());
    let (mut built, mut skipped) = (0, 0);
    for r in results {
        let (shard, fresh) = r?;
        if fresh {
            built += 1;
        } else {
            skipped += 1;
        }
        shards.push(shard);
    }
    let samples: Vec<&SampleRecord> = shards.iter().flat_map(|s| &s.samples).collect();
    let scenes_in = |name: &str| -> Vec<String> {
        (0..config.scenes)
            .filter(|&s| split[s] == name)
            .map(|s| names[s].clone())
            .collect()
    };
    let manifest = Manifest {
        schema_version: SCHEMA_VERSION,
        generator: format!("transsc-dataset {}", env!("CARGO_PKG_VERSION")),
        source: match config.source {
            Source::Procedural => "procedural",
            Source::YcbVideo { .. } => "ycb_video",
            Source::Models { .. } => "models",
        },
        seed: config.seed,
        scenes: config.scenes,
        frames_per_scene: match config.source {
            Source::Procedural | Source::Models { .. } => Some(config.scene.frames),
            Source::YcbVideo { .. } => None,
        },
        every: config.every,
        variants: config.variants.iter().map(|v| v.name()).collect(),
        points: config.pair.points,
        outlier_nb_points: config.pair.outlier_nb_points,
        outlier_radius_m: config.pair.outlier_radius_m,
        min_visible_points: config.pair.min_visible_points,
        train_scenes: scenes_in("train"),
        test_scenes: scenes_in("test"),
        shards: shards.iter().map(|s| s.shard.as_str()).collect(),
        samples,
    };
    let json = serde_json::to_vec_pretty(&manifest)
        .map_err(|e| DatasetError::invalid("manifest", e.to_string()))?;
    write_file_atomically(&config.out.join("manifest.json"), |out| {
        out.write_all(&json)
    })?;
    Ok(BuildReport {
        samples: manifest.samples.len(),
        shards_built: built,
        shards_skipped: skipped,
    })
}

/// The first `count` scene directories of a YCB-Video `data` directory, in
/// name order.
fn list_scenes(data_dir: &Path, count: usize) -> Result<Vec<String>> {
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
            format!("at least {count} (--scenes)"),
            names.len().to_string(),
        ));
    }
    names.truncate(count);
    Ok(names)
}

/// Frame numbers of a YCB-Video scene directory (files `XXXXXX-meta.mat`),
/// ascending.
fn list_frames(scene_dir: &Path) -> Result<Vec<u32>> {
    let mut frames = Vec::new();
    for entry in std::fs::read_dir(scene_dir).map_err(|e| DatasetError::io(scene_dir, e))? {
        let entry = entry.map_err(|e| DatasetError::io(scene_dir, e))?;
        if let Some(n) = entry
            .file_name()
            .to_str()
            .and_then(|f| f.strip_suffix("-meta.mat"))
            .and_then(|n| n.parse::<u32>().ok())
        {
            frames.push(n);
        }
    }
    frames.sort_unstable();
    Ok(frames)
}

/// A sample with the frame it came from and its visible fraction.
type Cut = (PairSample, u32, Option<f64>);

/// Pairs of procedural scene `s`: frames rendered, written under
/// `out/frames/data/<name>` and read back through the YCB-Video reader.
/// Mesh models' ground truth comes from `models` (computed once per build);
/// procedural objects' from their per-scene shapes.
fn procedural_cuts(
    config: &BuildConfig,
    s: usize,
    name: &str,
    catalog: &ObjectCatalog,
    models: Option<&ModelLibrary>,
) -> Result<Vec<Cut>> {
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
    let mut cuts = Vec::new();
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
            cuts.push((sample, frame_number, Some(visible)));
        }
    }
    Ok(cuts)
}

/// Pairs of real YCB-Video scene `name`: frames 1, 1 + every, ... present.
fn ycb_video_cuts(
    config: &BuildConfig,
    root: &Path,
    name: &str,
    library: &ModelLibrary,
) -> Result<Vec<Cut>> {
    let scene_dir = root.join("data").join(name);
    let mut cuts = Vec::new();
    for frame_number in list_frames(&scene_dir)? {
        if (frame_number.saturating_sub(1)) % config.every != 0 {
            continue;
        }
        let frame = YcbFrame::read(&scene_dir, frame_number)?;
        let ex = extract_pairs(
            &frame,
            library,
            &config.pair,
            &config.variants,
            name,
            frame_number,
            config.seed,
        )?;
        cuts.extend(ex.samples.into_iter().map(|s| (s, frame_number, None)));
    }
    Ok(cuts)
}

/// Builds one scene's shard, or reads it back when its record exists (`false`).
fn build_scene(
    config: &BuildConfig,
    s: usize,
    name: &str,
    split: &str,
    shards_dir: &Path,
    library: Option<&ModelLibrary>,
    catalog: &ObjectCatalog,
) -> Result<(ShardRecord, bool)> {
    let record_path = shards_dir.join(format!("{name}.json"));
    if record_path.exists() {
        let bytes = std::fs::read(&record_path).map_err(|e| DatasetError::io(&record_path, e))?;
        let record: ShardRecord = serde_json::from_slice(&bytes).map_err(|e| {
            DatasetError::bad_field(
                &record_path,
                "shard record",
                "the JSON this builder writes",
                e.to_string(),
            )
        })?;
        return Ok((record, false));
    }
    let cuts = match (&config.source, library) {
        (Source::YcbVideo { root }, Some(library)) => ycb_video_cuts(config, root, name, library)?,
        _ => procedural_cuts(config, s, name, catalog, library)?,
    };
    let mut samples = Vec::new();
    let mut partials = Vec::new();
    let mut completes = Vec::new();
    for (sample, frame_number, visible_fraction) in cuts {
        let n = sample.normalization;
        samples.push(SampleRecord {
            object: sample.object,
            class_index: sample.class_index,
            split: split.to_string(),
            scene: name.to_string(),
            frame: frame_number,
            frame_variant: sample.frame.name().to_string(),
            shard: name.to_string(),
            index: samples.len(),
            center: [n.center.x, n.center.y, n.center.z],
            scale: n.scale,
            camera_from_object: sample.camera_from_object,
            visible_fraction,
            mask_pixels: sample.mask_pixels,
            depth_points: sample.depth_points,
            kept_points: sample.kept_points,
            seed: sample.seed,
            schema_version: SCHEMA_VERSION,
        });
        partials.push(sample.partial);
        completes.push(sample.complete);
    }
    let p: Vec<&[_]> = partials.iter().map(|c| c.as_slice()).collect();
    let c: Vec<&[_]> = completes.iter().map(|c| c.as_slice()).collect();
    write_cloud_batch_npy(&shards_dir.join(format!("{name}-partial.npy")), &p)?;
    write_cloud_batch_npy(&shards_dir.join(format!("{name}-complete.npy")), &c)?;
    let record = ShardRecord {
        shard: name.to_string(),
        samples,
    };
    let json = serde_json::to_vec_pretty(&record)
        .map_err(|e| DatasetError::invalid("shard record", e.to_string()))?;
    write_file_atomically(&record_path, |out| out.write_all(&json))?;
    Ok((record, true))
}
