//! What the repository ships: the completion model and the simplified validation scans the
//! demo runs on, found from this crate's place in the workspace.

use std::path::{Path, PathBuf};

use crate::error::{EvalError, Result};

/// The shipped checkpoint, relative to the workspace root.
pub const SHIPPED_CHECKPOINT: &str = "models/transsc-cpu.safetensors";

/// The workspace this crate was built in (two folders above its manifest).
pub fn workspace_root() -> PathBuf {
    // Parents, not "../..": a path with `crates/eval/../..` in it would show in every report.
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .parent()
        .and_then(Path::parent)
        .unwrap_or(manifest)
        .to_path_buf()
}

/// The shipped checkpoint, `models/transsc-cpu.safetensors` in the workspace.
pub fn shipped_checkpoint() -> PathBuf {
    workspace_root().join(SHIPPED_CHECKPOINT)
}

/// The simplified real scans the repository ships (`datasets/ycb-val`), the demo's default
/// objects.
pub fn shipped_scans() -> PathBuf {
    workspace_root().join("datasets/ycb-val")
}

/// `checkpoint`, or the shipped one when none is given; an error saying how to get one when
/// the shipped file is missing.
pub fn checkpoint_or_shipped(checkpoint: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = checkpoint {
        return Ok(p.to_path_buf());
    }
    let p = shipped_checkpoint();
    if !p.is_file() {
        return Err(EvalError::NoShippedCheckpoint { path: p });
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_files_are_where_the_workspace_keeps_them() {
        assert!(workspace_root().join("Cargo.toml").is_file());
        assert!(
            shipped_checkpoint().is_file(),
            "{}",
            shipped_checkpoint().display()
        );
        assert!(shipped_scans().is_dir());
        assert!(!shipped_checkpoint().to_string_lossy().contains(".."));
        let given = Path::new("/nowhere/model.safetensors");
        assert_eq!(checkpoint_or_shipped(Some(given)).unwrap(), given);
        assert_eq!(checkpoint_or_shipped(None).unwrap(), shipped_checkpoint());
    }
}
