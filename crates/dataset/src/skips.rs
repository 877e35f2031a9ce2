//! Bad input met while building a dataset: what was skipped, why, and what
//! was rejected by the pair thresholds (which is not an error).
//!
//! A frame whose files are missing or corrupt, a MAT file without an expected
//! field, a label image whose size differs from the depth image, or an object
//! model that fails to load is *skipped* by default: the build goes on, the
//! skip is recorded as a [`SkipRecord`] (file, field, kind, full message) in
//! the shard record and `manifest.json`, and counted per [`SkipKind`]. With
//! [`SkipPolicy::Strict`] the first one is returned as the error instead.
//!
//! Objects that yield no pair because too few points survive outlier removal,
//! or because no model exists for their class, are *rejected*: the data is
//! fine, the object is just not usable. They are counted in
//! [`RejectedCounts`], never in the skips.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::DatasetError;
use crate::pairs::SkipReason;

/// What to do with bad input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SkipPolicy {
    /// Skip it, record it, go on.
    #[default]
    Skip,
    /// The first bad input ends the build with its error.
    Strict,
}

/// The kind of bad input, for counting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkipKind {
    /// A file that should be there is not.
    MissingFile,
    /// A file that could not be read for another reason (permissions, I/O).
    Unreadable,
    /// A PNG that does not decode, or has the wrong pixel format.
    CorruptImage,
    /// A MAT file that does not parse.
    CorruptMat,
    /// A required field (MAT variable) is missing.
    MissingField,
    /// A field of the wrong type, shape or value, e.g. mismatched image sizes.
    BadField,
    /// An object model that failed to load; its class yields no pairs.
    Model,
}

impl SkipKind {
    /// The snake_case name written in manifests (`missing_file`, ...).
    pub fn name(self) -> &'static str {
        match self {
            SkipKind::MissingFile => "missing_file",
            SkipKind::Unreadable => "unreadable",
            SkipKind::CorruptImage => "corrupt_image",
            SkipKind::CorruptMat => "corrupt_mat",
            SkipKind::MissingField => "missing_field",
            SkipKind::BadField => "bad_field",
            SkipKind::Model => "model",
        }
    }

    /// The kind of an error met while reading input, `None` for errors that
    /// are not about the input (bad parameters, geometry failures), which
    /// are never skipped.
    pub fn of_input_error(error: &DatasetError) -> Option<SkipKind> {
        Some(match error {
            DatasetError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
                SkipKind::MissingFile
            }
            DatasetError::Io { .. } => SkipKind::Unreadable,
            DatasetError::Png { .. } => SkipKind::CorruptImage,
            DatasetError::Mat { .. } => SkipKind::CorruptMat,
            DatasetError::MissingField { .. } => SkipKind::MissingField,
            DatasetError::BadField { .. } => SkipKind::BadField,
            DatasetError::InvalidParameter { .. }
            | DatasetError::TooFewViews { .. }
            | DatasetError::FellOffTable { .. }
            | DatasetError::Cloud(_)
            | DatasetError::ResumeMismatch { .. }
            | DatasetError::UnrecordedBuild { .. } => return None,
        })
    }
}

/// One skipped input, as recorded in shard records and `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkipRecord {
    /// Scene name; `null` for inputs shared by all scenes (object models).
    pub scene: Option<String>,
    /// YCB-Video frame number; `null` for a whole scene or a model.
    pub frame: Option<u32>,
    /// The file at fault.
    pub file: String,
    /// The field at fault, where the error names one.
    pub field: Option<String>,
    /// What kind of fault it was.
    pub kind: SkipKind,
    /// The full error message.
    pub reason: String,
}

impl SkipRecord {
    /// The record of `error` met on `scene`/`frame`, `None` when the error is
    /// not about the input and so must not be skipped.
    pub fn of_input_error(
        error: &DatasetError,
        scene: Option<&str>,
        frame: Option<u32>,
    ) -> Option<SkipRecord> {
        let kind = SkipKind::of_input_error(error)?;
        Some(SkipRecord::new(error, kind, scene, frame))
    }

    /// The record of a model that failed to load (any error of its file).
    pub fn of_model_error(error: &DatasetError, model_file: &Path) -> SkipRecord {
        let mut record = SkipRecord::new(error, SkipKind::Model, None, None);
        record.file = model_file.display().to_string();
        record
    }

    fn new(
        error: &DatasetError,
        kind: SkipKind,
        scene: Option<&str>,
        frame: Option<u32>,
    ) -> SkipRecord {
        let (file, field) = match error {
            DatasetError::Io { path, .. }
            | DatasetError::Png { path, .. }
            | DatasetError::Mat { path, .. } => (path.display().to_string(), None),
            DatasetError::MissingField { path, field }
            | DatasetError::BadField { path, field, .. } => {
                (path.display().to_string(), Some(field.clone()))
            }
            DatasetError::InvalidParameter { name, .. } => (String::new(), Some(name.to_string())),
            DatasetError::TooFewViews { .. } => (String::new(), Some("views".to_string())),
            DatasetError::FellOffTable { .. } => (String::new(), Some("table_size_m".to_string())),
            DatasetError::Cloud(_) => (String::new(), None),
            DatasetError::ResumeMismatch { dir, parameter, .. } => {
                (dir.display().to_string(), Some(parameter.clone()))
            }
            DatasetError::UnrecordedBuild { dir } => (dir.display().to_string(), None),
        };
        SkipRecord {
            scene: scene.map(str::to_string),
            frame,
            file,
            field,
            kind,
            reason: error.to_string(),
        }
    }

    /// `scene 0003 frame 000011: <reason>`, for summaries.
    pub fn describe(&self) -> String {
        match (&self.scene, self.frame) {
            (Some(s), Some(f)) => format!("scene {s} frame {f:06}: {}", self.reason),
            (Some(s), None) => format!("scene {s}: {}", self.reason),
            _ if self.reason.contains(&self.file) => self.reason.clone(),
            _ => format!("{}: {}", self.file, self.reason),
        }
    }
}

/// Applies `policy` to the result of reading one input: `Ok(Some(v))` on
/// success, `Ok(None)` with the skip pushed to `skips` for bad input under
/// [`SkipPolicy::Skip`], the error otherwise.
pub fn skip_bad_input<T>(
    result: Result<T, DatasetError>,
    policy: SkipPolicy,
    scene: Option<&str>,
    frame: Option<u32>,
    skips: &mut Vec<SkipRecord>,
) -> Result<Option<T>, DatasetError> {
    match result {
        Ok(v) => Ok(Some(v)),
        Err(e) if policy == SkipPolicy::Strict => Err(e),
        Err(e) => match SkipRecord::of_input_error(&e, scene, frame) {
            Some(record) => {
                skips.push(record);
                Ok(None)
            }
            None => Err(e),
        },
    }
}

/// Skips per kind.
pub fn count_by_kind(skips: &[SkipRecord]) -> BTreeMap<SkipKind, usize> {
    let mut counts = BTreeMap::new();
    for s in skips {
        *counts.entry(s.kind).or_insert(0) += 1;
    }
    counts
}

/// Objects that gave no pair although their input was fine (counted once
/// per object and frame, whatever the number of frame variants).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RejectedCounts {
    /// Fewer points than `min_visible_points` after outlier removal.
    pub too_few_points: usize,
    /// No model for the object's class.
    pub no_model: usize,
    /// Running off the image (`PairConfig::skip_off_image`); absent from manifests built
    /// without that rule, which stay byte for byte as they were.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub off_image: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl RejectedCounts {
    /// Counts one rejection for `reason`.
    pub fn count(&mut self, reason: &SkipReason) {
        match reason {
            SkipReason::TooFewPoints { .. } => self.too_few_points += 1,
            SkipReason::NoModel => self.no_model += 1,
            SkipReason::OffImage { .. } => self.off_image += 1,
        }
    }

    /// Adds `other`'s counts to these.
    pub fn add(&mut self, other: &RejectedCounts) {
        self.too_few_points += other.too_few_points;
        self.no_model += other.no_model;
        self.off_image += other.off_image;
    }

    /// All rejections.
    pub fn total(&self) -> usize {
        self.too_few_points + self.no_model + self.off_image
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_errors_are_skipped_and_others_are_not() {
        let missing = DatasetError::MissingField {
            path: "a/000001-meta.mat".into(),
            field: "poses".into(),
        };
        let mut skips = Vec::new();
        let r = skip_bad_input::<()>(
            Err(missing),
            SkipPolicy::Skip,
            Some("0000"),
            Some(1),
            &mut skips,
        );
        assert!(matches!(r, Ok(None)));
        assert_eq!(skips.len(), 1);
        assert_eq!(skips[0].kind, SkipKind::MissingField);
        assert_eq!(skips[0].file, "a/000001-meta.mat");
        assert_eq!(skips[0].field.as_deref(), Some("poses"));
        assert!(skips[0].describe().starts_with("scene 0000 frame 000001: "));

        let not_found = DatasetError::Io {
            path: "x.png".into(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        };
        assert_eq!(
            SkipKind::of_input_error(&not_found),
            Some(SkipKind::MissingFile)
        );
        // Strict returns the error itself.
        let r = skip_bad_input::<()>(Err(not_found), SkipPolicy::Strict, None, None, &mut skips);
        assert!(r.unwrap_err().to_string().contains("x.png"));
        // A bad parameter is never input to skip.
        let r = skip_bad_input::<()>(
            Err(DatasetError::invalid("points", "0")),
            SkipPolicy::Skip,
            None,
            None,
            &mut skips,
        );
        assert_err!(r, crate::DatasetError::InvalidParameter { .. });
        assert_eq!(skips.len(), 1);
        assert_eq!(count_by_kind(&skips)[&SkipKind::MissingField], 1);
    }
}
