//! The command line's wording of library errors that a flag answers. The libraries name
//! their own fields (`seed`, `views`, a run directory); a user of `cargo xtask` types
//! `--seed`, `--views`, `--out`, so [`crate::output::error_text`] says those instead.

use std::error::Error;

use completion::train::TrainError;
use dataset::DatasetError;
use eval::EvalError;
use grasp_quality::QualityError;
use grasp_quality::pointnetgpd::PointNetGpdError;

/// `cause`'s text as the command line says it, or `None` where its own text already reads
/// right there.
pub fn cli_text(cause: &(dyn Error + 'static)) -> Option<String> {
    // Boxed causes (a `source: Box<E>` field) reach the chain as the box.
    macro_rules! try_as {
        ($ty:ty, $f:ident) => {
            if let Some(e) = cause.downcast_ref::<$ty>() {
                return $f(e);
            }
            if let Some(e) = cause.downcast_ref::<Box<$ty>>() {
                return $f(e);
            }
        };
    }
    try_as!(DatasetError, dataset_text);
    try_as!(TrainError, train_text);
    try_as!(QualityError, quality_text);
    try_as!(PointNetGpdError, pointnetgpd_text);
    try_as!(EvalError, eval_text);
    None
}

fn dataset_text(e: &DatasetError) -> Option<String> {
    match e {
        // The record's keys are build-dataset's flags.
        DatasetError::ResumeMismatch {
            dir,
            key,
            recorded,
            requested,
            ..
        } => Some(format!(
            "{}: holds a build with {key} {recorded}, but this run has {key} {requested}; its \
             shards would mix with this run's. Rebuild it from scratch with --force, or choose \
             another --out",
            dir.display()
        )),
        DatasetError::UnrecordedBuild { dir } => Some(format!(
            "{}: holds shards but no build-params.json or manifest saying how they were built \
             (an older version's interrupted build?), so they cannot be resumed safely; rebuild \
             with --force, or choose another --out",
            dir.display()
        )),
        _ => None,
    }
}

fn train_text(e: &TrainError) -> Option<String> {
    match e {
        TrainError::RunExists { run } => Some(format!(
            "{} already holds a run (checkpoint.safetensors); pass --resume to continue it or \
             choose another --out",
            run.display()
        )),
        _ => None,
    }
}

fn quality_text(e: &QualityError) -> Option<String> {
    match e {
        QualityError::ResumeMismatch {
            path,
            parameter,
            recorded,
            requested,
        } => Some(format!(
            "{}: written with {} = {recorded}, but this run has {requested}; rerun with --force \
             to start afresh, or choose another --out",
            path.display(),
            with_flag(parameter)
        )),
        QualityError::PointNetGpd(e) => pointnetgpd_text(e),
        _ => None,
    }
}

fn pointnetgpd_text(e: &PointNetGpdError) -> Option<String> {
    match e {
        PointNetGpdError::ResumeMismatch {
            path,
            parameter,
            recorded,
            requested,
        } => Some(format!(
            "checkpoint {}: was written with {} = {recorded}, but this run has {requested}; \
             rerun with --force to start afresh, or choose another --out",
            path.display(),
            with_flag(parameter)
        )),
        _ => None,
    }
}

fn eval_text(e: &EvalError) -> Option<String> {
    match e {
        EvalError::ZeroCount { setting } => Some(format!("--{setting} must be at least 1")),
        EvalError::CheckpointNotFound { path } => Some(format!(
            "checkpoint {} not found; give --checkpoint FILE (train one with `cargo xtask \
             train`, see README)",
            path.display()
        )),
        EvalError::NoShippedCheckpoint { path } => Some(format!(
            "no --checkpoint given and the shipped checkpoint {} is missing ({}); pass \
             --checkpoint RUN/checkpoint.safetensors (train one with `cargo xtask train \
             --config configs/cpu.toml`)",
            eval::shipped::SHIPPED_CHECKPOINT,
            path.display()
        )),
        EvalError::NameCount { names, checkpoints } => Some(format!(
            "--name gives {names} names for {checkpoints} checkpoints"
        )),
        EvalError::DuplicateName { name } => Some(format!(
            "two models are named {name:?}; give --name for each checkpoint"
        )),
        // Transparent wrappers: their text is the inner error's.
        EvalError::Dataset(e) => dataset_text(e),
        EvalError::Train(e) => train_text(e),
        EvalError::Quality(e) => quality_text(e),
        _ => None,
    }
}

/// `field` (a grasp dataset's or classifier's setting, as a dotted path) with the flag that
/// sets it, where one does: `seed (--seed)`.
fn with_flag(field: &str) -> String {
    let flag = match field {
        "seed" | "config.seed" => Some("--seed"),
        "grasps_per_object" | "config.grasps_per_object" => Some("--grasps-per-object"),
        "points_per_grasp" | "config.points_per_grasp" => Some("--points"),
        f if f.starts_with("hand") || f.starts_with("config.hand") => Some("--hand"),
        f if f.starts_with("quality.classes") || f.starts_with("config.quality.classes") => {
            Some("--classes")
        }
        "object" | "objects" => Some("--procedural/--per-family/--models"),
        "batch_size" => Some("--batch"),
        "val_fraction" => Some("--val-fraction"),
        f if f.starts_with("model") => Some("--size"),
        "samples" | "samples_fnv1a" => Some("--data"),
        _ => None,
    };
    match flag {
        Some(flag) => format!("{field} ({flag})"),
        None => field.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn library_errors_get_their_flags() {
        assert_eq!(with_flag("config.seed"), "config.seed (--seed)");
        assert_eq!(with_flag("max_tilt"), "max_tilt");
        let e = DatasetError::ResumeMismatch {
            dir: "out".into(),
            parameter: "seed".into(),
            key: "--seed".into(),
            recorded: "0".into(),
            requested: "5".into(),
        };
        let text = cli_text(&e).unwrap();
        assert!(text.starts_with("out: holds a build with --seed 0, but this run has --seed 5;"));
        assert!(
            text.ends_with("with --force, or choose another --out"),
            "{text}"
        );
        let wrapped = EvalError::Dataset(e);
        assert_eq!(cli_text(&wrapped), Some(text));
        let zero = EvalError::ZeroCount { setting: "views" };
        assert_eq!(cli_text(&zero).unwrap(), "--views must be at least 1");
        assert_eq!(cli_text(&EvalError::Invalid("x".into())), None);
    }
}
