//! Labelled grasp datasets: sampled grasps on meshes, their analytic quality
//! and PointNetGPD label, and the object points between the fingers.
//!
//! Layout of the output directory:
//! - `grasps_<index>_<name>.jsonl`, one per object (index zero-padded to 4
//!   digits, the name reduced to `[A-Za-z0-9_-]`): a header line
//!   `{"format": ..., "object": ..., "config": ...}` then one
//!   [`GraspRecord`] per line, in sampling order;
//! - `manifest.json`: the configuration and per-object counts, rewritten
//!   after every object.
//!
//! Each file is written whole through `cloud::io::write_file_atomically`, so
//! an object's file exists only when it is complete: a killed run continues
//! with the first missing object. A file whose header differs from the
//! current run's (another configuration or seed) is an error, never silently
//! mixed. All randomness derives from `config.seed` and the object index, and
//! grasps are evaluated in parallel (rayon) but written in sampling order, so
//! the same seed gives the same bytes for any thread count.
//!
//! Frames and units: grasp poses in the object (mesh) frame, metres; the
//! points of each record are in the hand frame of [`crate::crop`], metres.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use cloud::TriangleMesh;
use cloud::procedural::ProceduralObject;
use grasp_proposal::{Grasp, HandGeometry};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{QualityError, Result, check_positive};
use crate::object::ObjectForQuality;
use crate::pointnetgpd::{crop_closing_region, resample_to};
use crate::quality::{QualityConfig, evaluate_grasp};
use crate::sampler::sample_antipodal_grasps;

/// Format tag of the header line.
pub const FORMAT: &str = "transsc-grasp-quality/grasps-v1";

/// One named mesh to sample grasps on (metres, its own frame).
#[derive(Debug, Clone)]
pub struct DatasetObject {
    /// Name used for its output file and records.
    pub name: String,
    /// The mesh, metres, its own frame.
    pub mesh: TriangleMesh,
}

impl DatasetObject {
    /// A procedural object; its name is `<family>_<seed>`.
    pub fn procedural(family: ProceduralObject, seed: u64) -> DatasetObject {
        DatasetObject {
            name: format!("{}_{seed}", family.name()),
            mesh: family.generate(seed),
        }
    }
}

/// How a dataset is generated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetConfig {
    /// Grasps sampled per object (fewer when sampling runs out of attempts).
    pub grasps_per_object: usize,
    /// Sampling attempts allowed per requested grasp.
    pub attempts_per_grasp: usize,
    /// Largest angle (radians) between a sampled closing direction and the
    /// inward surface normal.
    pub max_tilt: f64,
    /// Points sampled uniformly on each object's surface for the crops.
    pub object_points: usize,
    /// Points stored per grasp (PointNetGPD: 750 or 1000).
    pub points_per_grasp: usize,
    /// Keep grasps whose open hand collides with the object (class 0).
    pub keep_colliding: bool,
    /// Run seed: all sampling derives from it and the object index.
    pub seed: u64,
    /// The hand the grasps are sampled for and scored with.
    pub hand: HandGeometry,
    /// How each grasp is scored and labelled.
    pub quality: QualityConfig,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        DatasetConfig {
            grasps_per_object: 200,
            attempts_per_grasp: 20,
            max_tilt: 0.6,
            object_points: 20_000,
            points_per_grasp: 750,
            keep_colliding: false,
            seed: 0,
            hand: HandGeometry::default(),
            quality: QualityConfig::default(),
        }
    }
}

impl DatasetConfig {
    /// Checks that every count is at least 1, `max_tilt` is positive and the hand
    /// and quality settings are valid.
    pub fn validate(&self) -> Result<()> {
        let counts = [
            ("grasps_per_object", self.grasps_per_object),
            ("attempts_per_grasp", self.attempts_per_grasp),
            ("object_points", self.object_points),
            ("points_per_grasp", self.points_per_grasp),
        ];
        for (field, n) in counts {
            if n == 0 {
                return Err(QualityError::InvalidParameter {
                    field,
                    expected: "at least 1",
                    found: "0".into(),
                });
            }
        }
        check_positive("max_tilt", self.max_tilt)?;
        self.hand.validate()?;
        self.quality.validate()
    }
}

/// One labelled grasp, as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspRecord {
    /// Name of the object the grasp is on.
    pub object: String,
    /// Position of the grasp in its object's file, from 0.
    pub grasp_index: usize,
    /// Palm centre (hand frame origin), object frame, metres.
    pub bottom: [f32; 3],
    /// Hand → object rotation as `[w, x, y, z]`.
    pub rotation_wxyz: [f32; 4],
    /// Unit approach direction (hand x axis), object frame.
    pub approach: [f32; 3],
    /// Unit closing direction (hand y axis), object frame.
    pub closing: [f32; 3],
    /// Opening, metres.
    pub width: f32,
    /// Fingers that touched (0, 1 or 2).
    pub contacts: usize,
    /// See [`crate::quality::GraspQuality::collides`].
    pub collides: Option<bool>,
    /// See [`crate::quality::GraspQuality::force_closure_mu`].
    pub force_closure_mu: Option<f32>,
    /// See [`crate::quality::GraspQuality::ferrari_canny`].
    pub ferrari_canny: f64,
    /// See [`crate::quality::GraspQuality::label_score`].
    pub label_score: Option<f64>,
    /// See [`crate::quality::GraspQuality::class`].
    pub class: u8,
    /// Object points inside the closing region before resampling.
    pub points_in_region: usize,
    /// `points_per_grasp` points in the hand frame (empty when none were in
    /// the region).
    pub points: Vec<[f32; 3]>,
}

#[derive(Serialize, Deserialize, PartialEq)]
struct Header {
    format: String,
    object: String,
    config: DatasetConfig,
}

/// Reported after each object.
#[derive(Debug, Clone)]
pub struct DatasetProgress {
    /// Objects finished so far, this one included.
    pub objects_done: usize,
    /// Objects in the run.
    pub objects_total: usize,
    /// Name of the object just finished.
    pub object: String,
    /// Grasps stored for it.
    pub grasps: usize,
    /// The object's file was already complete and was kept.
    pub resumed: bool,
}

/// What a run produced.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// Objects labelled in this run.
    pub objects_written: usize,
    /// Objects whose complete files were kept from an earlier run.
    pub objects_resumed: usize,
    /// Grasps in all object files.
    pub grasps: usize,
    /// Grasps per class (index = class).
    pub class_counts: Vec<usize>,
}

#[derive(Serialize)]
struct Manifest<'a> {
    format: &'static str,
    config: &'a DatasetConfig,
    objects: &'a [ManifestObject],
}

#[derive(Serialize, Clone)]
struct ManifestObject {
    name: String,
    file: String,
    grasps: usize,
}

/// The file name of object `index`.
pub fn object_file_name(index: usize, name: &str) -> String {
    let clean: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("grasps_{index:04}_{clean}.jsonl")
}

/// Samples, evaluates and writes grasps for every object into `out_dir`
/// (created if missing), skipping objects whose file is already complete.
///
/// Errors: an invalid config, a mesh that cannot be evaluated (empty, no
/// area), an unreadable or foreign existing file, an I/O failure, and
/// [`QualityError::ResumeMismatch`] when `out_dir` holds a run of other settings or
/// objects ([`remove_grasp_dataset`] clears it).
pub fn generate_grasp_dataset(
    objects: &[DatasetObject],
    out_dir: &Path,
    config: &DatasetConfig,
    progress: &mut dyn FnMut(&DatasetProgress),
) -> Result<DatasetSummary> {
    config.validate()?;
    let recorded_counts = check_manifest(out_dir, config, objects)?;
    std::fs::create_dir_all(out_dir).map_err(|source| QualityError::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut summary = DatasetSummary {
        class_counts: vec![0; config.quality.classes.class_count()],
        ..Default::default()
    };
    let mut manifest = Vec::with_capacity(objects.len());
    for (index, object) in objects.iter().enumerate() {
        let file = object_file_name(index, &object.name);
        let path = out_dir.join(&file);
        let header = serde_json::to_string(&Header {
            format: FORMAT.into(),
            object: object.name.clone(),
            config: config.clone(),
        })
        .map_err(|e| invalid_json(&path, e))?;
        let (records, resumed) = match read_existing(&path, &header)? {
            Some(records) => {
                if let Some(&n) = recorded_counts.get(&file)
                    && n != records.len()
                {
                    return Err(QualityError::Corrupt {
                        path: path.clone(),
                        line: records.len() + 1,
                        message: format!(
                            "holds {} grasps, manifest.json recorded {n} when it was written: \
                             it was cut short or changed since; remove it to label the object \
                             again",
                            records.len()
                        ),
                    });
                }
                (records, true)
            }
            None => {
                let records = label_object(object, index, config)?;
                write_records(&path, &header, &records)?;
                (records, false)
            }
        };
        for r in &records {
            if let Some(c) = summary.class_counts.get_mut(r.class as usize) {
                *c += 1;
            }
        }
        summary.grasps += records.len();
        if resumed {
            summary.objects_resumed += 1;
        } else {
            summary.objects_written += 1;
        }
        manifest.push(ManifestObject {
            name: object.name.clone(),
            file,
            grasps: records.len(),
        });
        write_manifest(out_dir, config, &manifest)?;
        progress(&DatasetProgress {
            objects_done: index + 1,
            objects_total: objects.len(),
            object: object.name.clone(),
            grasps: records.len(),
            resumed,
        });
    }
    Ok(summary)
}

/// Seed of object `index`: distinct streams per object from one run seed.
fn object_seed(seed: u64, index: usize) -> u64 {
    seed ^ (index as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

fn label_object(
    object: &DatasetObject,
    index: usize,
    config: &DatasetConfig,
) -> Result<Vec<GraspRecord>> {
    let seed = object_seed(config.seed, index);
    let prepared = ObjectForQuality::new(&object.mesh).map_err(|e| QualityError::InvalidInput {
        what: format!("object {index} ({})", object.name),
        message: e.to_string(),
    })?;
    let surface =
        cloud::sampling::sample_points_uniformly(&object.mesh, config.object_points, seed)?;
    let grasps = sample_antipodal_grasps(
        &prepared,
        &surface,
        &config.hand,
        config.grasps_per_object,
        config.attempts_per_grasp,
        config.max_tilt,
        config.keep_colliding,
        seed.wrapping_add(1),
    );
    let records: Vec<Option<GraspRecord>> = grasps
        .par_iter()
        .enumerate()
        .map(|(i, g)| label_grasp(&prepared, surface.points(), object, i, g, seed, config))
        .collect::<Result<_>>()?;
    let mut kept: Vec<GraspRecord> = records.into_iter().flatten().collect();
    for (i, r) in kept.iter_mut().enumerate() {
        r.grasp_index = i;
    }
    Ok(kept)
}

fn label_grasp(
    prepared: &ObjectForQuality,
    surface: &[nalgebra::Point3<f32>],
    object: &DatasetObject,
    i: usize,
    grasp: &Grasp,
    seed: u64,
    config: &DatasetConfig,
) -> Result<Option<GraspRecord>> {
    let q = evaluate_grasp(prepared, grasp, &config.hand, &config.quality)?;
    if q.collides == Some(true) && !config.keep_colliding {
        return Ok(None);
    }
    let region = crop_closing_region(surface, grasp, &config.hand);
    let crop_seed = seed ^ (i as u64 + 1).wrapping_mul(0xD1B5_4A32_D192_ED03);
    // An empty region stores no points (the record still carries its label).
    let points = if region.is_empty() {
        Vec::new()
    } else {
        resample_to(&region, config.points_per_grasp, crop_seed)?
    };
    let b = grasp.bottom();
    let (a, c) = (grasp.approach(), grasp.closing());
    Ok(Some(GraspRecord {
        object: object.name.clone(),
        grasp_index: i,
        bottom: [b.x, b.y, b.z],
        rotation_wxyz: grasp.rotation_wxyz(),
        approach: [a.x, a.y, a.z],
        closing: [c.x, c.y, c.z],
        width: grasp.width,
        contacts: q.contacts.count(),
        collides: q.collides,
        force_closure_mu: q.force_closure_mu,
        ferrari_canny: q.ferrari_canny,
        label_score: q.label_score,
        class: q.class,
        points_in_region: region.len(),
        points: points.iter().map(|p| [p.x, p.y, p.z]).collect(),
    }))
}

fn invalid_json(path: &Path, e: serde_json::Error) -> QualityError {
    QualityError::Corrupt {
        path: path.to_path_buf(),
        line: e.line(),
        message: e.to_string(),
    }
}

fn write_records(path: &Path, header: &str, records: &[GraspRecord]) -> Result<()> {
    let mut lines = Vec::with_capacity(records.len());
    for r in records {
        lines.push(serde_json::to_string(r).map_err(|e| invalid_json(path, e))?);
    }
    cloud::io::write_file_atomically(path, |w: &mut dyn Write| {
        writeln!(w, "{header}")?;
        for l in &lines {
            writeln!(w, "{l}")?;
        }
        Ok(())
    })?;
    Ok(())
}

/// The records of a complete earlier file, None when there is none.
fn read_existing(path: &Path, header: &str) -> Result<Option<Vec<GraspRecord>>> {
    let file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(QualityError::Io {
                path: path.to_path_buf(),
                source,
            });
        }
    };
    read_records(path, BufReader::new(file), Some(header)).map(Some)
}

/// Reads a file written by [`generate_grasp_dataset`].
///
/// Errors: I/O, a missing or malformed header, a line that is not a record.
pub fn read_grasp_file(path: &Path) -> Result<Vec<GraspRecord>> {
    let file = std::fs::File::open(path).map_err(|source| QualityError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_records(path, BufReader::new(file), None)
}

fn read_records(
    path: &Path,
    reader: impl BufRead,
    expected_header: Option<&str>,
) -> Result<Vec<GraspRecord>> {
    let corrupt = |line: usize, message: String| QualityError::Corrupt {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut records = Vec::new();
    for (n, line) in reader.lines().enumerate() {
        let line = line.map_err(|source| QualityError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        if n == 0 {
            let header: Header = serde_json::from_str(&line)
                .map_err(|e| corrupt(1, format!("expected a {FORMAT} header: {e}")))?;
            if header.format != FORMAT {
                return Err(corrupt(
                    1,
                    format!("format {:?}, expected {FORMAT}", header.format),
                ));
            }
            if let Some(expected) = expected_header
                && line != expected
            {
                return Err(header_mismatch(path, &line, expected));
            }
            continue;
        }
        records.push(
            serde_json::from_str(&line)
                .map_err(|e| corrupt(n + 1, format!("not a grasp record: {e}")))?,
        );
    }
    if records.is_empty() && expected_header.is_some() {
        // An empty object is legitimate only with a header, which the loop
        // above has checked; a zero-length file has no header at all.
        let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        if len == 0 {
            return Err(corrupt(1, "empty file, expected a header line".into()));
        }
    }
    Ok(records)
}

/// Names the first field where an existing file's header differs from this run's.
fn header_mismatch(path: &Path, found: &str, expected: &str) -> QualityError {
    let parse = |t: &str| serde_json::from_str::<serde_json::Value>(t).unwrap_or_default();
    let (field, recorded, requested) =
        crate::resume::first_difference(&parse(found), &parse(expected))
            .unwrap_or_else(|| ("header".into(), found.into(), expected.into()));
    QualityError::ResumeMismatch {
        path: path.to_path_buf(),
        parameter: field,
        recorded: recorded.to_string(),
        requested: requested.to_string(),
    }
}

/// Refuses to resume into `out_dir` when its `manifest.json` records other settings or other
/// objects (fewer, more or others at the same index) than this run: `train-grasp` reads the
/// objects the manifest lists, so a mix would go unnoticed.
/// Returns the grasp count the manifest records for each object file, so a resumed file
/// that holds fewer lines than were written (cut short since) is not taken as complete.
fn check_manifest(
    out_dir: &Path,
    config: &DatasetConfig,
    objects: &[DatasetObject],
) -> Result<std::collections::HashMap<String, usize>> {
    let path = out_dir.join("manifest.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Default::default()),
        Err(source) => return Err(QualityError::Io { path, source }),
    };
    let recorded: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| invalid_json(&path, e))?;
    // Through text, as the recorded side came: f32 fields then compare equal.
    let requested: serde_json::Value = serde_json::to_string(config)
        .and_then(|t| serde_json::from_str(&t))
        .map_err(|e| invalid_json(&path, e))?;
    let mismatch =
        |parameter: String, recorded: String, requested: String| QualityError::ResumeMismatch {
            path: path.clone(),
            parameter,
            recorded,
            requested,
        };
    if let Some((field, was, now)) =
        crate::resume::first_difference(&recorded["config"], &requested)
    {
        return Err(mismatch(field, was.to_string(), now.to_string()));
    }
    let names: Vec<&str> = recorded["objects"]
        .as_array()
        .map(|a| a.iter().filter_map(|o| o["name"].as_str()).collect())
        .unwrap_or_default();
    let wanted: Vec<&str> = objects.iter().map(|o| o.name.as_str()).collect();
    // A killed run has recorded a prefix of its objects.
    if names.len() > wanted.len() || names[..] != wanted[..names.len()] {
        let show = |v: &[&str]| {
            let head: Vec<&str> = v.iter().take(4).copied().collect();
            format!(
                "{} objects ({}{})",
                v.len(),
                head.join(", "),
                if v.len() > 4 { ", ..." } else { "" }
            )
        };
        return Err(mismatch("objects".into(), show(&names), show(&wanted)));
    }
    Ok(recorded["objects"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|o| {
                    Some((
                        o["file"].as_str()?.to_owned(),
                        o["grasps"].as_u64()? as usize,
                    ))
                })
                .collect()
        })
        .unwrap_or_default())
}

/// Removes what [`generate_grasp_dataset`] writes into `out_dir` (every `grasps_*.jsonl` and
/// `manifest.json`; nothing else), so a run with other settings can start afresh. Returns
/// the number of files removed.
pub fn remove_grasp_dataset(out_dir: &Path) -> Result<usize> {
    let io = |path: &Path, source| QualityError::Io {
        path: path.to_path_buf(),
        source,
    };
    let entries = match std::fs::read_dir(out_dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(io(out_dir, e)),
    };
    let mut removed = 0;
    for entry in entries {
        let path = entry.map_err(|e| io(out_dir, e))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name == "manifest.json" || (name.starts_with("grasps_") && name.ends_with(".jsonl")) {
            std::fs::remove_file(&path).map_err(|e| io(&path, e))?;
            removed += 1;
        }
    }
    Ok(removed)
}

fn write_manifest(
    out_dir: &Path,
    config: &DatasetConfig,
    objects: &[ManifestObject],
) -> Result<()> {
    let path: PathBuf = out_dir.join("manifest.json");
    let text = serde_json::to_string_pretty(&Manifest {
        format: FORMAT,
        config,
        objects,
    })
    .map_err(|e| invalid_json(&path, e))?;
    cloud::io::write_file_atomically(&path, |w: &mut dyn Write| w.write_all(text.as_bytes()))?;
    Ok(())
}
