//! Helpers shared by the cloud crate's integration tests.

use std::path::PathBuf;

/// The folder of real third-party files: `$TRANSSC_SHARED_DATA`, else
/// `../shared/data` beside the workspace. `None` (after saying so) when it is
/// absent on a developer's machine; a panic when `CI` is set, because there the
/// data must be present and a silent skip would hide a broken test.
pub fn shared_data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("TRANSSC_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data").into());
    if dir.join("formats").is_dir() {
        Some(dir)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "shared data folder {} is missing but CI is set",
            dir.display()
        );
    } else {
        eprintln!("skipping: shared data folder {} not found", dir.display());
        None
    }
}
