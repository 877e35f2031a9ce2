//! What makes resuming safe: the parameters a build's bytes depend on, recorded in
//! `build-params.json` before its first shard and compared on every later run, and the
//! check that a shard found on disk is the one its record describes.
//!
//! A run with other parameters than the recorded ones is refused, naming the parameter and
//! both values, since its shards would silently mix with the old ones (a seed-5 run would
//! keep seed 0's shards). [`BuildOptions::force`](super::BuildOptions) removes the old build
//! instead. Directories built before parameters were recorded are compared with their
//! manifest's fields where one exists, and refused when nothing records how they were built.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{BuildConfig, Source};
use crate::error::{DatasetError, Result};
use crate::manifest::{MANIFEST_FILE, Manifest, ShardFile, ShardRecord};
use crate::pairs::SCHEMA_VERSION;
use crate::shards::{FileDigest, Half, open_cloud_batch_npy, shard_array_path, shards_dir};

/// The parameter record of a dataset directory.
pub const BUILD_PARAMS_FILE: &str = "build-params.json";

const FORMAT: &str = "transsc-dataset/build-params-v1";

/// The parameters a build's bytes depend on, keyed by the flag of `cargo xtask
/// build-dataset` that sets them (or, for settings without a flag, by their library name).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuildParams {
    /// Format tag, `transsc-dataset/build-params-v1`.
    pub format: String,
    /// Each parameter's value, keyed by its flag or library name.
    pub params: BTreeMap<String, Value>,
}

impl BuildParams {
    /// The record of `config`. Not recorded: `out`, the worker count and the piece, which
    /// change no byte of a shard.
    pub fn of(config: &BuildConfig) -> BuildParams {
        let mut params = BTreeMap::new();
        let mut put = |key: &str, value: Value| {
            params.insert(key.to_string(), value);
        };
        put("source", config.source.name().into());
        match &config.source {
            Source::Procedural => {}
            Source::Models { dir } => put("--models", path_value(dir)),
            Source::YcbVideo { root } => put("--ycb-video", path_value(root)),
            Source::Bop {
                split_dir,
                models_dir,
            } => {
                put("--bop", path_value(split_dir));
                put("--bop-models", path_value(models_dir));
            }
        }
        put("--scenes", config.scenes.into());
        if !config.source.is_real() {
            put("--frames", config.scene.frames.into());
        }
        put("--every", config.every.into());
        put("--frame", variant_names(config).into());
        put("--seed", config.seed.into());
        put("--objects", config.objects.clone().into());
        put("schema_version", SCHEMA_VERSION.into());
        // Settings without a flag: a library caller may change them.
        // Spelled as `PairConfig`'s Debug was before `skip_off_image`, which gets a key of
        // its own only when set: records of earlier builds stay valid byte for byte.
        let pair = &config.pair;
        put(
            "pair settings",
            format!(
                "PairConfig {{ points: {}, outlier_nb_points: {}, outlier_radius_m: {:?}, \
                 min_visible_points: {} }}",
                pair.points, pair.outlier_nb_points, pair.outlier_radius_m, pair.min_visible_points
            )
            .into(),
        );
        if pair.skip_off_image {
            put("--skip-off-image", true.into());
        }
        let scene = super::SceneConfig {
            frames: 0,
            ..config.scene
        };
        put("scene settings", format!("{scene:?}").into());
        put("sensor model", format!("{:?}", config.sensor).into());
        BuildParams {
            format: FORMAT.into(),
            params,
        }
    }

    /// Reads a record; errors if it is not JSON of this format.
    pub fn read(path: &Path) -> Result<BuildParams> {
        let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
        let params: BuildParams = serde_json::from_str(&text).map_err(|e| {
            DatasetError::bad_field(path, "build parameters", FORMAT, e.to_string())
        })?;
        if params.format != FORMAT {
            return Err(DatasetError::bad_field(
                path,
                "format",
                FORMAT,
                params.format,
            ));
        }
        Ok(params)
    }

    /// Writes the record as pretty JSON, atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| DatasetError::invalid("build parameters", e.to_string()))?;
        cloud::io::write_file_atomically(path, |w| w.write_all(format!("{text}\n").as_bytes()))?;
        Ok(())
    }

    /// The first parameter (in key order) whose value differs between `recorded` and
    /// `self`, as (name, recorded value, requested value); keys only one side has are
    /// compared against `null`. `only` limits the comparison to those keys.
    fn first_difference(
        &self,
        recorded: &BTreeMap<String, Value>,
        only: Option<&[&str]>,
    ) -> Option<(String, Value, Value)> {
        let keys: std::collections::BTreeSet<&String> =
            self.params.keys().chain(recorded.keys()).collect();
        keys.into_iter()
            .filter(|k| only.is_none_or(|only| only.contains(&k.as_str())))
            .find_map(|k| {
                let mine = self.params.get(k).cloned().unwrap_or(Value::Null);
                let theirs = recorded.get(k).cloned().unwrap_or(Value::Null);
                (mine != theirs).then(|| (k.clone(), theirs, mine))
            })
    }
}

/// The [`BuildConfig`] field a record key stands for: the keys are the CLI's flags, and a
/// library caller knows the fields.
fn config_field(key: &str) -> &str {
    match key {
        "--models" => "source.dir",
        "--ycb-video" => "source.root",
        "--bop" => "source.split_dir",
        "--bop-models" => "source.models_dir",
        "--frames" => "scene.frames",
        "--frame" => "variants",
        other => other.strip_prefix("--").unwrap_or(other),
    }
}

fn path_value(path: &Path) -> Value {
    // Canonical, so that `../data/ycb` and its absolute spelling are one parameter.
    let path = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    path.to_string_lossy().into_owned().into()
}

fn variant_names(config: &BuildConfig) -> Vec<String> {
    config
        .variants
        .iter()
        .map(|v| v.name().to_string())
        .collect()
}

/// The parameters of a directory built before `build-params.json` existed, from its
/// manifest (or a piece manifest): the keys it records.
fn legacy_params(manifest: &Manifest) -> BTreeMap<String, Value> {
    let mut params = BTreeMap::new();
    params.insert("source".into(), manifest.source.clone().into());
    params.insert("--scenes".into(), manifest.scenes.into());
    if let Some(frames) = manifest.frames_per_scene {
        params.insert("--frames".into(), frames.into());
    }
    params.insert("--every".into(), manifest.every.into());
    params.insert("--frame".into(), manifest.variants.clone().into());
    params.insert("--seed".into(), manifest.seed.into());
    params.insert("--objects".into(), manifest.objects.clone().into());
    params.insert("schema_version".into(), manifest.schema_version.into());
    params
}

const LEGACY_KEYS: &[&str] = &[
    "source",
    "--scenes",
    "--frames",
    "--every",
    "--frame",
    "--seed",
    "--objects",
    "schema_version",
];

/// Makes `config.out` safe to build into: refuses a directory holding a build of other
/// parameters, removes the old build first under `force`, and records the parameters of
/// this one if no record exists yet.
pub(super) fn prepare_out_dir(config: &BuildConfig, force: bool) -> Result<()> {
    let out = &config.out;
    let params_path = out.join(BUILD_PARAMS_FILE);
    let requested = BuildParams::of(config);
    if force {
        remove_build(out)?;
    } else if params_path.exists() {
        let recorded = BuildParams::read(&params_path)?;
        if let Some((name, was, now)) = requested.first_difference(&recorded.params, None) {
            return Err(mismatch(out, &name, &was, &now));
        }
        return Ok(());
    } else if let Some(manifest) = any_manifest(out)? {
        let recorded = legacy_params(&manifest);
        if let Some((name, was, now)) = requested.first_difference(&recorded, Some(LEGACY_KEYS)) {
            return Err(mismatch(out, &name, &was, &now));
        }
    } else if has_shard_records(out)? {
        return Err(DatasetError::UnrecordedBuild { dir: out.clone() });
    }
    std::fs::create_dir_all(out).map_err(|e| DatasetError::io(out, e))?;
    requested.write(&params_path)
}

/// Checks that the pieces being merged into `out` were built with one set of parameters
/// (their `build-params.json`, where they have one) and that `out` holds no build of other
/// parameters; records them in `out` if it has no record yet.
pub(crate) fn check_merge_params(out: &Path, piece_dirs: &[PathBuf]) -> Result<()> {
    let mut reference: Option<(PathBuf, BuildParams)> = None;
    let out_path = out.join(BUILD_PARAMS_FILE);
    let mut paths: Vec<PathBuf> = piece_dirs
        .iter()
        .map(|d| d.join(BUILD_PARAMS_FILE))
        .collect();
    paths.push(out_path.clone());
    for path in paths {
        if !path.exists() {
            continue;
        }
        let params = BuildParams::read(&path)?;
        match &reference {
            None => reference = Some((path, params)),
            Some((first, expected)) => {
                if let Some((name, was, now)) = params.first_difference(&expected.params, None) {
                    return Err(DatasetError::bad_field(
                        &path,
                        config_field(&name),
                        format!("{was} (as in {})", first.display()),
                        now.to_string(),
                    ));
                }
            }
        }
    }
    match reference {
        Some((_, params)) if !out_path.exists() => params.write(&out_path),
        _ => Ok(()),
    }
}

fn mismatch(out: &Path, key: &str, was: &Value, now: &Value) -> DatasetError {
    DatasetError::ResumeMismatch {
        dir: out.to_path_buf(),
        parameter: config_field(key).to_string(),
        key: key.to_string(),
        recorded: was.to_string(),
        requested: now.to_string(),
    }
}

fn any_manifest(out: &Path) -> Result<Option<Manifest>> {
    let whole = out.join(MANIFEST_FILE);
    if whole.exists() {
        return Manifest::read(&whole).map(Some);
    }
    for path in files_in(out)? {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with("manifest.piece-") && name.ends_with(".json") {
            return Manifest::read(&path).map(Some);
        }
    }
    Ok(None)
}

fn has_shard_records(out: &Path) -> Result<bool> {
    Ok(files_in(&shards_dir(out))?
        .iter()
        .any(|p| p.extension().is_some_and(|e| e == "json")))
}

/// The files of `dir` in name order; none if it does not exist.
fn files_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(DatasetError::io(dir, e)),
    };
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| DatasetError::io(dir, e))?;
        files.push(entry.path());
    }
    files.sort();
    Ok(files)
}

/// Removes what a build writes into `out` (shards, rendered frames, manifests, the
/// parameter record) and nothing else.
fn remove_build(out: &Path) -> Result<()> {
    for path in [shards_dir(out), out.join("frames")] {
        match std::fs::remove_dir_all(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(DatasetError::io(&path, e)),
        }
    }
    for path in files_in(out)? {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let ours = name == MANIFEST_FILE
            || name == BUILD_PARAMS_FILE
            || (name.starts_with("manifest.piece-") && name.ends_with(".json"));
        if ours {
            std::fs::remove_file(&path).map_err(|e| DatasetError::io(&path, e))?;
        }
    }
    Ok(())
}

/// The record of an array file just written.
pub(super) fn shard_file(path: &Path, digest: FileDigest) -> ShardFile {
    ShardFile {
        file: path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        bytes: digest.bytes,
        crc32: format!("{:08x}", digest.crc32),
    }
}

/// Why the arrays of a complete-looking shard cannot be trusted, if they cannot: a file
/// missing, of another size or checksum than recorded, or (records without checksums)
/// shorter or longer than its header and sample count imply.
pub(crate) fn shard_damage(
    shards_dir: &Path,
    record: &ShardRecord,
    points: usize,
) -> Option<String> {
    if record.files.is_empty() {
        for half in Half::ALL {
            let path = shard_array_path(shards_dir, &record.shard, half);
            if record.samples.is_empty() && !path.exists() {
                continue;
            }
            let found = match open_cloud_batch_npy(&path) {
                Ok((file, header)) => (file.metadata().map(|m| m.len()).ok(), header),
                Err(e) => return Some(e.to_string()),
            };
            let (len, header) = found;
            let expected = header.data_start + (record.samples.len() * points * 12) as u64;
            if header.rows != record.samples.len() || header.points != points {
                return Some(format!(
                    "{} holds [{}, {}, 3], the record lists {} samples of {points} points",
                    path.display(),
                    header.rows,
                    header.points,
                    record.samples.len()
                ));
            }
            if len != Some(expected) {
                return Some(format!(
                    "{} is {} bytes, its header implies {expected}",
                    path.display(),
                    len.unwrap_or(0)
                ));
            }
        }
        return None;
    }
    for recorded in &record.files {
        let path = shards_dir.join(&recorded.file);
        let digest = match FileDigest::of_file(&path) {
            Ok(d) => d,
            Err(e) => return Some(e.to_string()),
        };
        let crc = format!("{:08x}", digest.crc32);
        if digest.bytes != recorded.bytes || crc != recorded.crc32 {
            return Some(format!(
                "{} is {} bytes with CRC-32 {crc}, its record says {} bytes with CRC-32 {}",
                path.display(),
                digest.bytes,
                recorded.bytes,
                recorded.crc32
            ));
        }
    }
    None
}
