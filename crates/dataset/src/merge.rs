//! Joining the pieces of a build split across machines
//! ([`crate::build::Piece`]) into one dataset directory whose
//! `manifest.json` is byte-identical to that of an uninterrupted build with
//! the same parameters.
//!
//! Two cluster layouts work:
//!
//! - **Shared directory**: every job of the array runs with the same `--out`
//!   (each writes only its own scenes' files and its own
//!   `manifest.piece-I-of-K.json`), then [`merge_pieces`] runs on that
//!   directory with no piece directories; nothing is copied.
//! - **One directory per job** (node-local disks): [`merge_pieces`] gets the
//!   piece directories and copies each piece's shards (arrays first, the
//!   record that marks a shard complete last) and rendered frames into `out`.
//!
//! Before anything is written the pieces are checked: all name the same
//! number of pieces, each index appears exactly once, they agree on every
//! build parameter (seed, scenes, every, variants, points, thresholds,
//! schema, generator, splits, scene names, skipped models), and each holds
//! exactly the scenes its index selects, so every scene is present once.
//! The manifest is then rebuilt from the shard records, as a resumed build
//! does, after each shard's arrays are checked against the size and CRC-32 its record
//! keeps, and the pieces' parameter records ([`crate::build::BuildParams`]) against each
//! other and against any in `out`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cloud::io::write_file_atomically;

use crate::error::{DatasetError, Result};
use crate::manifest::{MANIFEST_FILE, Manifest, PieceInfo, ShardRecord, piece_manifest_name};
use crate::shards::{Half, shard_array_path, shards_dir};
use crate::skips::SkipRecord;

/// What a merge did.
#[derive(Debug, Clone, PartialEq)]
pub struct MergeReport {
    /// Piece manifests merged.
    pub pieces: usize,
    /// Shards in the merged manifest.
    pub shards: usize,
    /// Samples in the merged manifest.
    pub samples: usize,
    /// Files copied from piece directories into `out` (0 for a shared directory).
    pub files_copied: usize,
    /// Bad inputs skipped, over all pieces.
    pub skipped: Vec<SkipRecord>,
    /// The manifest written.
    pub manifest: PathBuf,
}

/// A piece manifest found on disk.
struct FoundPiece {
    dir: PathBuf,
    path: PathBuf,
    manifest: Manifest,
    info: PieceInfo,
}

/// Merges the pieces found in `piece_dirs` (each holding one or more
/// `manifest.piece-I-of-K.json`; none given: `out` itself) into
/// `out/manifest.json`, copying shards and frames into `out` where a piece
/// lives elsewhere.
pub fn merge_pieces(out: &Path, piece_dirs: &[PathBuf]) -> Result<MergeReport> {
    let dirs: Vec<PathBuf> = if piece_dirs.is_empty() {
        vec![out.to_path_buf()]
    } else {
        piece_dirs.to_vec()
    };
    let mut found = Vec::new();
    for dir in &dirs {
        let before = found.len();
        find_pieces(dir, &mut found)?;
        if found.len() == before {
            return Err(DatasetError::MissingField {
                path: dir.clone(),
                field: "manifest.piece-I-of-K.json (a piece of a build split into pieces)".into(),
            });
        }
    }
    let pieces = check_pieces(found)?;
    let first = &pieces[0];
    let names = first.info.all_scenes.clone();

    let shards_dir = shards_dir(out);
    std::fs::create_dir_all(&shards_dir).map_err(|e| DatasetError::io(&shards_dir, e))?;
    crate::build::check_merge_params(out, &dirs)?;
    let out_real = std::fs::canonicalize(out).map_err(|e| DatasetError::io(out, e))?;
    let mut files_copied = 0;
    for piece in &pieces {
        let dir_real =
            std::fs::canonicalize(&piece.dir).map_err(|e| DatasetError::io(&piece.dir, e))?;
        if dir_real == out_real {
            continue;
        }
        for shard in &piece.manifest.shards {
            files_copied += copy_shard(&piece.dir, out, shard)?;
        }
    }

    let mut records = Vec::with_capacity(names.len());
    for name in &names {
        let path = ShardRecord::path(&shards_dir, name);
        let record = ShardRecord::read(&path)?;
        if &record.shard != name {
            return Err(DatasetError::bad_field(
                &path,
                "shard",
                format!("\"{name}\""),
                format!("\"{}\"", record.shard),
            ));
        }
        if let Some(reason) =
            crate::build::shard_damage(&shards_dir, &record, first.manifest.points)
        {
            return Err(DatasetError::bad_field(
                &path,
                "files",
                "arrays matching the shard record",
                format!("{reason}; build that scene's piece again"),
            ));
        }
        records.push(record);
    }
    let model_skips: Vec<SkipRecord> = first
        .manifest
        .skipped
        .iter()
        .filter(|s| s.scene.is_none())
        .cloned()
        .collect();
    let mut manifest = first.manifest.clone();
    manifest.piece = None;
    manifest.set_contents(model_skips, records);
    // An object without a pair in every piece has none in the whole build; each piece lists
    // it, the first in catalogue order as a whole build would.
    let samples = &manifest.samples;
    manifest
        .warnings
        .retain(|w| w.kind != "no_pairs" || !samples.iter().any(|s| s.object == w.object));
    let path = out.join(MANIFEST_FILE);
    manifest.write(&path)?;
    Ok(MergeReport {
        pieces: pieces.len(),
        shards: manifest.shards.len(),
        samples: manifest.samples.len(),
        files_copied,
        skipped: manifest.skipped,
        manifest: path,
    })
}

/// Reads every `manifest.piece-*-of-*.json` of `dir`, in name order.
fn find_pieces(dir: &Path, found: &mut Vec<FoundPiece>) -> Result<()> {
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| DatasetError::io(dir, e))? {
        let entry = entry.map_err(|e| DatasetError::io(dir, e))?;
        let name = entry.file_name();
        if let Some(name) = name.to_str()
            && name.starts_with("manifest.piece-")
            && name.ends_with(".json")
        {
            paths.push(entry.path());
        }
    }
    paths.sort();
    for path in paths {
        let manifest = Manifest::read(&path)?;
        let info = manifest
            .piece
            .clone()
            .ok_or_else(|| DatasetError::MissingField {
                path: path.clone(),
                field: "piece".into(),
            })?;
        let expected_name = piece_manifest_name(info.index, info.count);
        if path.file_name().and_then(|n| n.to_str()) != Some(expected_name.as_str()) {
            return Err(DatasetError::bad_field(
                &path,
                "piece",
                "the piece the file name names",
                format!("piece {} of {} ({expected_name})", info.index, info.count),
            ));
        }
        found.push(FoundPiece {
            dir: dir.to_path_buf(),
            path,
            manifest,
            info,
        });
    }
    Ok(())
}

/// The build parameters of a manifest as JSON fields: everything but its
/// contents and which piece it is.
fn parameters(m: &Manifest) -> Result<BTreeMap<String, serde_json::Value>> {
    let mut value =
        serde_json::to_value(m).map_err(|e| DatasetError::invalid("manifest", e.to_string()))?;
    let mut fields: BTreeMap<String, serde_json::Value> = match value.as_object_mut() {
        Some(map) => std::mem::take(map).into_iter().collect(),
        None => BTreeMap::new(),
    };
    for key in [
        "piece", "shards", "samples", "skipped", "rejected", "warnings",
    ] {
        fields.remove(key);
    }
    fields.insert(
        "piece.count".into(),
        m.piece.as_ref().map(|p| p.count).into(),
    );
    fields.insert(
        "piece.all_scenes".into(),
        serde_json::to_value(m.piece.as_ref().map(|p| &p.all_scenes))
            .map_err(|e| DatasetError::invalid("manifest", e.to_string()))?,
    );
    let models: Vec<&SkipRecord> = m.skipped.iter().filter(|s| s.scene.is_none()).collect();
    fields.insert(
        "skipped (models)".into(),
        serde_json::to_value(models)
            .map_err(|e| DatasetError::invalid("manifest", e.to_string()))?,
    );
    Ok(fields)
}

/// Checks that the pieces form one build and returns them by index.
fn check_pieces(found: Vec<FoundPiece>) -> Result<Vec<FoundPiece>> {
    let Some(reference) = found.first() else {
        return Err(DatasetError::invalid("pieces", "no piece directory given"));
    };
    let count = reference.info.count;
    let reference_params = parameters(&reference.manifest)?;
    let reference_path = reference.path.clone();
    let mut by_index: Vec<Option<FoundPiece>> = (0..count).map(|_| None).collect();
    for piece in found {
        let params = parameters(&piece.manifest)?;
        for (key, expected) in &reference_params {
            let value = params.get(key).unwrap_or(&serde_json::Value::Null);
            if value != expected {
                return Err(DatasetError::bad_field(
                    &piece.path,
                    key,
                    format!("{expected} (as in {})", reference_path.display()),
                    value.to_string(),
                ));
            }
        }
        let info = &piece.info;
        if info.all_scenes.len() != piece.manifest.scenes {
            return Err(DatasetError::bad_field(
                &piece.path,
                "piece.all_scenes",
                format!("{} names (scenes)", piece.manifest.scenes),
                info.all_scenes.len().to_string(),
            ));
        }
        let expected: Vec<&String> = info
            .all_scenes
            .iter()
            .enumerate()
            .filter(|(s, _)| s % info.count == info.index)
            .map(|(_, n)| n)
            .collect();
        let shards: Vec<&String> = piece.manifest.shards.iter().collect();
        if shards != expected {
            return Err(DatasetError::bad_field(
                &piece.path,
                "shards",
                format!(
                    "{expected:?} (scenes s with s % {} == {})",
                    info.count, info.index
                ),
                format!("{shards:?}"),
            ));
        }
        let slot = by_index
            .get_mut(info.index)
            .ok_or_else(|| DatasetError::invalid("pieces", "piece index out of range"))?;
        if let Some(other) = slot {
            return Err(DatasetError::bad_field(
                &piece.path,
                "piece.index",
                format!("each of 0..{count} once"),
                format!("{} again (also {})", info.index, other.path.display()),
            ));
        }
        *slot = Some(piece);
    }
    let missing: Vec<String> = by_index
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_none())
        .map(|(i, _)| piece_manifest_name(i, count))
        .collect();
    if !missing.is_empty() {
        return Err(DatasetError::bad_field(
            &reference_path,
            "piece.count",
            format!("all {count} pieces of the build"),
            format!("{} missing: {}", missing.len(), missing.join(", ")),
        ));
    }
    Ok(by_index.into_iter().flatten().collect())
}

/// Copies shard `name` (arrays, then its record) and its rendered frames, if
/// any, from piece directory `from` into `out`; returns the files copied.
fn copy_shard(from: &Path, out: &Path, name: &str) -> Result<usize> {
    let mut copied = 0;
    let (from_shards, out_shards) = (shards_dir(from), shards_dir(out));
    for half in Half::ALL {
        copy_file(
            &shard_array_path(&from_shards, name, half),
            &shard_array_path(&out_shards, name, half),
        )?;
        copied += 1;
    }
    copy_file(
        &ShardRecord::path(&from_shards, name),
        &ShardRecord::path(&out_shards, name),
    )?;
    copied += 1;
    let frames = from.join("frames").join("data").join(name);
    if frames.is_dir() {
        let to = out.join("frames").join("data").join(name);
        std::fs::create_dir_all(&to).map_err(|e| DatasetError::io(&to, e))?;
        let mut files = Vec::new();
        for entry in std::fs::read_dir(&frames).map_err(|e| DatasetError::io(&frames, e))? {
            let entry = entry.map_err(|e| DatasetError::io(&frames, e))?;
            if entry.path().is_file() {
                files.push(entry.file_name());
            }
        }
        files.sort();
        for file in files {
            copy_file(&frames.join(&file), &to.join(&file))?;
            copied += 1;
        }
    }
    Ok(copied)
}

/// Copies `from` to `to` through a temporary file beside `to`.
fn copy_file(from: &Path, to: &Path) -> Result<()> {
    let mut source = std::fs::File::open(from).map_err(|e| DatasetError::io(from, e))?;
    write_file_atomically(to, |out| std::io::copy(&mut source, out).map(|_| ()))?;
    Ok(())
}
