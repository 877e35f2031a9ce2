//! Shared helpers for the dataset crate's integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The shared real-data directory, or `None` (with a skip message) when absent
/// outside CI; in CI its absence fails the test.
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    let root = std::env::var_os("TRANSSC_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data"))
        });
    let dir = root.join(sub);
    if dir.exists() {
        return Some(dir);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "shared data {} missing in CI",
        dir.display()
    );
    eprintln!("skipping: shared data {} not found", dir.display());
    None
}
