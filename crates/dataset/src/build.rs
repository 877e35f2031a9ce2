//! Building a dataset directory: procedural scenes → YCB-Video frames → pairs
//! (or real YCB-Video or BOP scenes → pairs) → shards + `manifest.json`,
//! resumable.
//!
//! Layout of `out`:
//!
//! - `frames/data/NNNN/XXXXXX-{depth,label}.png`, `-meta.mat`: the rendered
//!   frames that pairs were cut from (only every `every`-th frame is
//!   rendered), read back through [`crate::ycb`] exactly as real data.
//!   Absent for [`Source::YcbVideo`] and [`Source::Bop`], whose frames are
//!   read in place.
//! - `shards/NNNN-partial.npy`, `shards/NNNN-complete.npy`: float32
//!   `[S, points, 3]`, one shard per scene, normalised coordinates.
//! - `shards/NNNN.json`: the shard's sample records, skipped inputs and
//!   rejection counts ([`ShardRecord`]); written last, so its presence marks
//!   the shard complete (the progress record for resuming).
//! - `manifest.json`: build parameters, splits, every sample's record
//!   (`object`, `split`, `scene`, `frame`, `shard`, `index`, ...), the
//!   skipped inputs and the rejection counts ([`crate::manifest`]), written
//!   atomically after all shards.
//!
//! Bad input ([`crate::skips`]): a YCB-Video frame with a missing or corrupt
//! file, a MAT file without an expected field, or mismatched image sizes is
//! skipped, as is a model that fails to load, each recorded with its file and
//! field; so is a BOP image with a missing or corrupt depth or `mask_visib`
//! PNG and a BOP scene whose JSON files do not parse or lack a field; [`SkipPolicy::Strict`] makes the first one the build's error
//! instead. Shards already written stay. Procedural frames are written by the
//! build itself, so an error reading one back is always an error.
//!
//! Splitting a build across machines ([`Piece`], `--shard-index I
//! --num-shards K`): piece `I` builds the scenes `s` with `s % K == I`
//! (interleaved, so pieces get similar work when scene size drifts with the
//! index) and writes `manifest.piece-I-of-K.json` instead of `manifest.json`;
//! splits are still computed over all scenes. [`crate::merge`] joins the
//! pieces (in one shared directory or in one directory each) into the
//! `manifest.json` an uninterrupted build would have written, byte for byte.
//!
//! Memory: each scene's pairs are streamed into its shard files as they are
//! cut ([`CloudBatchWriter`]); only sample records (a few hundred bytes each)
//! are kept until the manifest is written.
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

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::bop::load_bop_models_skipping;
use crate::error::{DatasetError, Result};
pub use crate::manifest::SampleRecord;
use crate::manifest::{
    BuildWarning, MANIFEST_FILE, Manifest, PieceInfo, ShardRecord, piece_manifest_name,
};
use crate::pairs::{ModelLibrary, PairConfig, PairFrame, PairSample, SCHEMA_VERSION, sample_seed};
use crate::shards::{CloudBatchWriter, Half, shard_array_path};
use crate::skips::{RejectedCounts, SkipPolicy, SkipRecord};
use crate::synthetic::models::ObjectSource;
use crate::synthetic::{ObjectCatalog, SceneConfig, SensorModel};

/// Share of scenes in the training split.
pub const TRAIN_FRACTION: f64 = 0.8;

mod procedural;
mod real;
mod resume;

pub use resume::{BUILD_PARAMS_FILE, BuildParams};
pub(crate) use resume::{check_merge_params, shard_damage};

use procedural::procedural_cuts;
use real::{bop_cuts, bop_scene_names, check_bop_objects, list_scenes, ycb_video_cuts};

/// Where the frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// Procedural scenes rendered with the sensor model ([`crate::synthetic`]).
    Procedural,
    /// A YCB-Video directory: scenes `root/data/NNNN/` (the first `scenes` in
    /// name order) and models `root/models/<class name>/points.xyz`.
    YcbVideo {
        /// The YCB-Video root directory.
        root: PathBuf,
    },
    /// Scenes of mesh models, one subdirectory of `dir` per object
    /// ([`ObjectCatalog::load_dir`]), rendered like [`Source::Procedural`].
    Models {
        /// Directory of one subdirectory per object.
        dir: PathBuf,
    },
    /// A BOP split directory such as `ycbv/test` ([`crate::bop`]): its first
    /// `scenes` scene directories in name order, every `every`-th annotated
    /// image id of each (ids ascending, starting with the first), and the
    /// models `models_dir/obj_XXXXXX.ply` (BOP's layout: `split_dir/../models`).
    /// Samples are named `obj_XXXXXX` with class index = `obj_id`, one per
    /// annotated instance, and carry BOP's `visib_fract` (when the scene has
    /// a `scene_gt_info.json`) as their `visible_fraction`.
    Bop {
        /// The split directory, e.g. `ycbv/test`.
        split_dir: PathBuf,
        /// Directory of the `obj_XXXXXX.ply` models.
        models_dir: PathBuf,
    },
}

impl Source {
    /// The manifest's `source`.
    pub fn name(&self) -> &'static str {
        match self {
            Source::Procedural => "procedural",
            Source::YcbVideo { .. } => "ycb_video",
            Source::Models { .. } => "models",
            Source::Bop { .. } => "bop",
        }
    }

    /// Sources whose frames are read, not rendered.
    fn is_real(&self) -> bool {
        matches!(self, Source::YcbVideo { .. } | Source::Bop { .. })
    }
}

/// What to build.
#[derive(Debug, Clone)]
pub struct BuildConfig {
    /// Output directory of the dataset.
    pub out: PathBuf,
    /// Where the frames come from.
    pub source: Source,
    /// Number of scenes: rendered, or the first ones in name order for read sources.
    pub scenes: usize,
    /// Use every `every`-th frame of each scene's trajectory (the paper: 5).
    pub every: u32,
    /// Frames to store each pair in; one sample per variant.
    pub variants: Vec<PairFrame>,
    /// Dataset seed: scenes and resampling derive from it.
    pub seed: u64,
    /// How each pair is cut (points, outlier removal, visibility).
    pub pair: PairConfig,
    /// How synthetic scenes are laid out.
    pub scene: SceneConfig,
    /// The depth-sensor model of rendered frames.
    pub sensor: SensorModel,
    /// Object names to build pairs of (`--objects`; empty: every object). Synthetic scenes
    /// draw only these; real frames keep only their pairs.
    pub objects: Vec<String>,
    /// Worker threads (scenes built in parallel); output does not depend on it.
    pub jobs: usize,
}

/// How a run executes; unlike [`BuildConfig`] it never changes the bytes
/// of a shard or of the merged manifest.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BuildOptions {
    /// Skip bad input (default) or stop at the first.
    pub skip_policy: SkipPolicy,
    /// Build only one piece of the scenes; `None`: all of them.
    pub piece: Option<Piece>,
    /// Remove a build of other parameters found in `out` (its shards, frames, manifests and
    /// parameter record) instead of refusing to resume it ([`resume`]).
    pub force: bool,
}

/// Piece `index` of `count` of a build split across machines: the scenes
/// `s` with `s % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Piece {
    /// This piece, in `0..count`.
    pub index: usize,
    /// Number of pieces.
    pub count: usize,
}

impl Piece {
    /// Errors unless `index < count`.
    pub fn new(index: usize, count: usize) -> Result<Piece> {
        if index >= count {
            return Err(DatasetError::invalid(
                "piece",
                format!("piece {index} of {count}: the index must be below the count"),
            ));
        }
        Ok(Piece { index, count })
    }

    /// Whether scene `scene` belongs to this piece.
    pub fn contains(&self, scene: usize) -> bool {
        scene % self.count == self.index
    }
}

/// What a build did.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildReport {
    /// Samples in the written manifest.
    pub samples: usize,
    /// Of those, samples cut by this run (not read back from complete shards).
    pub samples_built: usize,
    /// Shards (one per scene) written by this run.
    pub shards_built: usize,
    /// Shards found complete and kept (resumption), not bad input.
    pub shards_skipped: usize,
    /// Shards whose record existed but whose arrays did not match it (cut short or damaged
    /// after they were written); built again, and counted in `shards_built`.
    pub repaired: Vec<RepairedShard>,
    /// Objects without a pair although their input was fine.
    pub rejected: RejectedCounts,
    /// Bad inputs skipped (empty under [`SkipPolicy::Strict`]).
    pub skipped: Vec<SkipRecord>,
    /// Models used with a caveat (also in the manifest's `warnings`).
    pub warnings: Vec<BuildWarning>,
    /// The manifest written: `manifest.json` or the piece's manifest.
    pub manifest: PathBuf,
}

/// A shard found damaged on resume and built again.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RepairedShard {
    /// The shard's name.
    pub shard: String,
    /// What did not match its record.
    pub reason: String,
}

/// How a scene's shard came to be.
enum ShardOutcome {
    Built,
    Kept,
    Repaired(String),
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
/// Bad input is skipped and recorded; see [`build_dataset_with`].
pub fn build_dataset(config: &BuildConfig, on_shard: &(dyn Fn() + Sync)) -> Result<BuildReport> {
    build_dataset_with(config, &BuildOptions::default(), on_shard)
}

/// Builds (or resumes) the dataset, or one piece of it, with `options`;
/// `on_shard` is called after each scene built or found complete.
pub fn build_dataset_with(
    config: &BuildConfig,
    options: &BuildOptions,
    on_shard: &(dyn Fn() + Sync),
) -> Result<BuildReport> {
    if config.scenes == 0 || config.every == 0 || config.variants.is_empty() || config.jobs == 0 {
        return Err(DatasetError::invalid(
            "config",
            "scenes, every and jobs must be ≥ 1 and at least one frame variant given",
        ));
    }
    let piece = match options.piece {
        Some(p) => Some(Piece::new(p.index, p.count)?).filter(|p| p.count > 1),
        None => None,
    };
    let policy = options.skip_policy;
    let shards_dir = crate::shards::shards_dir(&config.out);
    let mut model_skips = Vec::new();
    let catalog = match &config.source {
        Source::Models { dir } if policy == SkipPolicy::Strict => ObjectCatalog::load_dir(dir)?,
        Source::Models { dir } => {
            let (catalog, failures) = ObjectCatalog::load_dir_skipping_failures(dir)?;
            for e in &failures {
                model_skips.push(SkipRecord::of_model_error(e, dir));
            }
            catalog
        }
        _ => ObjectCatalog::procedural(),
    };
    let catalog = if config.objects.is_empty() || config.source.is_real() {
        catalog
    } else {
        catalog.select(&config.objects)?
    };
    let (names, library) = match &config.source {
        Source::Procedural => ((0..config.scenes).map(scene_name).collect(), None),
        Source::Models { .. } => {
            let library = catalog.model_library(config.pair.points, config.seed)?;
            ((0..config.scenes).map(scene_name).collect(), Some(library))
        }
        Source::YcbVideo { root } => {
            let names = list_scenes(&root.join("data"), config.scenes)?;
            let library = ModelLibrary::load_ycb_video_skipping(
                &root.join("models"),
                config.pair.points,
                policy,
                &mut model_skips,
            )?;
            (names, Some(library))
        }
        Source::Bop {
            split_dir,
            models_dir,
        } => {
            let names = bop_scene_names(split_dir, config.scenes)?;
            let (library, info) = load_bop_models_skipping(
                models_dir,
                config.pair.points,
                config.seed,
                policy,
                &mut model_skips,
            )?;
            check_bop_objects(&config.objects, &info, models_dir)?;
            (names, Some(library))
        }
    };
    // After the inputs are checked (an unknown object or too many scenes is the better
    // error), before anything is written.
    resume::prepare_out_dir(config, options.force)?;
    std::fs::create_dir_all(&shards_dir).map_err(|e| DatasetError::io(&shards_dir, e))?;
    // Temporary files of a killed run (manifests are written here); a live run's are kept.
    cloud::io::remove_stale_temp_files(&config.out)?;
    let split = split_scenes(config.scenes, config.seed);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.jobs)
        .build()
        .map_err(|e| DatasetError::invalid("jobs", e.to_string()))?;
    let mine: Vec<usize> = (0..config.scenes)
        .filter(|&s| piece.is_none_or(|p| p.contains(s)))
        .collect();
    let results: Vec<Result<(ShardRecord, ShardOutcome)>> = pool.install(|| {
        mine.par_iter()
            .map(|&s| {
                let r = build_scene(
                    config,
                    policy,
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
    let (mut built, mut skipped, mut samples_built) = (0, 0, 0);
    let mut repaired = Vec::new();
    for r in results {
        let (shard, outcome) = r?;
        match outcome {
            ShardOutcome::Kept => skipped += 1,
            ShardOutcome::Built | ShardOutcome::Repaired(_) => {
                built += 1;
                samples_built += shard.samples.len();
            }
        }
        if let ShardOutcome::Repaired(reason) = outcome {
            repaired.push(RepairedShard {
                shard: shard.shard.clone(),
                reason,
            });
        }
        shards.push(shard);
    }
    let scenes_in = |name: &str| -> Vec<String> {
        (0..config.scenes)
            .filter(|&s| split[s] == name)
            .map(|s| names[s].clone())
            .collect()
    };
    let mut manifest = Manifest {
        schema_version: SCHEMA_VERSION,
        generator: format!("transsc-dataset {}", env!("CARGO_PKG_VERSION")),
        source: config.source.name().to_string(),
        objects: config.objects.clone(),
        seed: config.seed,
        scenes: config.scenes,
        frames_per_scene: match config.source {
            Source::Procedural | Source::Models { .. } => Some(config.scene.frames),
            Source::YcbVideo { .. } | Source::Bop { .. } => None,
        },
        every: config.every,
        variants: config
            .variants
            .iter()
            .map(|v| v.name().to_string())
            .collect(),
        points: config.pair.points,
        outlier_nb_points: config.pair.outlier_nb_points,
        outlier_radius_m: config.pair.outlier_radius_m,
        min_visible_points: config.pair.min_visible_points,
        skip_off_image: config.pair.skip_off_image,
        train_scenes: scenes_in("train"),
        test_scenes: scenes_in("test"),
        piece: piece.map(|p| PieceInfo {
            index: p.index,
            count: p.count,
            all_scenes: names.clone(),
        }),
        shards: Vec::new(),
        rejected: RejectedCounts::default(),
        skipped: Vec::new(),
        warnings: Vec::new(),
        samples: Vec::new(),
    };
    manifest.set_contents(model_skips, shards);
    manifest.warnings = model_warnings(&catalog, &manifest.samples, config);
    let path = config.out.join(match piece {
        Some(p) => piece_manifest_name(p.index, p.count),
        None => MANIFEST_FILE.to_string(),
    });
    manifest.write(&path)?;
    Ok(BuildReport {
        samples: manifest.samples.len(),
        samples_built,
        shards_built: built,
        shards_skipped: skipped,
        repaired,
        rejected: manifest.rejected,
        skipped: manifest.skipped,
        warnings: manifest.warnings,
        manifest: path,
    })
}

/// The caveats of a models build: each render mesh that is not a closed surface (its ground
/// truth has the scan's holes) and each object no view of which kept enough points for a
/// pair (too small, or always hidden), in catalogue order. A piece lists the objects without
/// a pair among its own samples; [`crate::merge`] keeps those without one in any piece.
fn model_warnings(
    catalog: &ObjectCatalog,
    samples: &[SampleRecord],
    config: &BuildConfig,
) -> Vec<BuildWarning> {
    let mut warnings = Vec::new();
    for entry in catalog.entries() {
        let ObjectSource::Mesh(model) = &entry.source else {
            continue;
        };
        let d = model.defects;
        if !d.is_closed() {
            warnings.push(BuildWarning {
                object: entry.name.clone(),
                file: model.mesh_path.clone(),
                kind: "open_surface".into(),
                message: format!(
                    "not a closed surface ({} boundary edges, {} edges of more than two \
                     triangles): its ground truth has the scan's holes",
                    d.boundary_edges, d.non_manifold_edges
                ),
            });
        }
        if !samples.iter().any(|s| s.object == entry.name) {
            warnings.push(BuildWarning {
                object: entry.name.clone(),
                file: model.mesh_path.clone(),
                kind: "no_pairs".into(),
                message: format!(
                    "no pair in any view: every view of it kept fewer than {} points \
                     (too small for the camera at this distance, or always hidden)",
                    config.pair.min_visible_points
                ),
            });
        }
    }
    warnings
}

/// One scene's shard being written: its arrays stream to disk, its records
/// stay in memory.
struct ShardSink<'a> {
    name: &'a str,
    split: &'a str,
    partial: CloudBatchWriter,
    complete: CloudBatchWriter,
    samples: Vec<SampleRecord>,
    rejected: RejectedCounts,
    skipped: Vec<SkipRecord>,
}

impl ShardSink<'_> {
    fn push(
        &mut self,
        sample: PairSample,
        frame_number: u32,
        visible_fraction: Option<f64>,
    ) -> Result<()> {
        self.partial.push(&sample.partial)?;
        self.complete.push(&sample.complete)?;
        let n = sample.normalization;
        self.samples.push(SampleRecord {
            object: sample.object,
            class_index: sample.class_index,
            split: self.split.to_string(),
            scene: self.name.to_string(),
            frame: frame_number,
            frame_variant: sample.frame.name().to_string(),
            shard: self.name.to_string(),
            index: self.samples.len(),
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
        Ok(())
    }
}

/// Builds one scene's shard, or reads it back when its record exists and its arrays match
/// the record. Under [`SkipPolicy::Strict`] a complete shard that recorded skips is built
/// again, so that the skipped input is reported as the error.
// The scene's identity (index, name, split) and the build-wide inputs are all
// needed; a struct for one private call site would only rename them.
#[allow(clippy::too_many_arguments)]
fn build_scene(
    config: &BuildConfig,
    policy: SkipPolicy,
    s: usize,
    name: &str,
    split: &str,
    shards_dir: &Path,
    library: Option<&ModelLibrary>,
    catalog: &ObjectCatalog,
) -> Result<(ShardRecord, ShardOutcome)> {
    let record_path = ShardRecord::path(shards_dir, name);
    let mut outcome = ShardOutcome::Built;
    if record_path.exists() {
        let record = ShardRecord::read(&record_path)?;
        match resume::shard_damage(shards_dir, &record, config.pair.points) {
            Some(reason) => outcome = ShardOutcome::Repaired(reason),
            None if policy != SkipPolicy::Strict || record.skipped.is_empty() => {
                return Ok((record, ShardOutcome::Kept));
            }
            None => {}
        }
    }
    // A run killed while writing this scene may have left its temporary files.
    let frames_dir = config.out.join("frames").join("data").join(name);
    for dir in [shards_dir, frames_dir.as_path()] {
        if dir.is_dir() {
            cloud::io::remove_stale_temp_files(dir)?;
        }
    }
    let mut sink = ShardSink {
        name,
        split,
        partial: CloudBatchWriter::create(
            &shard_array_path(shards_dir, name, Half::Partial),
            config.pair.points,
        )?,
        complete: CloudBatchWriter::create(
            &shard_array_path(shards_dir, name, Half::Complete),
            config.pair.points,
        )?,
        samples: Vec::new(),
        rejected: RejectedCounts::default(),
        skipped: Vec::new(),
    };
    match (&config.source, library) {
        (Source::YcbVideo { root }, Some(library)) => {
            ycb_video_cuts(config, policy, root, library, &mut sink)?
        }
        (Source::Bop { split_dir, .. }, Some(library)) => {
            bop_cuts(config, policy, split_dir, library, &mut sink)?
        }
        _ => procedural_cuts(config, s, catalog, library, &mut sink)?,
    }
    let partial_path = sink.partial.path().to_path_buf();
    let complete_path = sink.complete.path().to_path_buf();
    let partial = sink.partial.finish()?;
    let complete = sink.complete.finish()?;
    let record = ShardRecord {
        shard: name.to_string(),
        samples: sink.samples,
        rejected: sink.rejected,
        skipped: sink.skipped,
        files: vec![
            resume::shard_file(&partial_path, partial),
            resume::shard_file(&complete_path, complete),
        ],
    };
    record.write(&record_path)?;
    Ok((record, outcome))
}
