//! Crash-safe file replacement: every writer in this crate goes through
//! [`write_file_atomically`], so a reader never sees a half-written file and a
//! failed write never destroys the previous version.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{CloudError, Result};

/// Writes `path` by calling `write` on a temporary file in the same directory,
/// flushing and fsyncing it, then renaming it over `path`.
///
/// The temporary file lives beside the target because `rename` is only atomic
/// within one file system. If `write`, the flush, the fsync or the rename fails
/// (or `write` panics), the temporary file is removed and whatever was at `path`
/// before is left untouched. The new file gets default permissions; those of a
/// replaced file are not copied, and a symbolic link at `path` is replaced by
/// the file rather than followed.
///
/// The writer handed to `write` is buffered; it need not buffer again.
pub fn write_file_atomically(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<()> {
    let (file, temp) = create_temp_beside(path)?;
    let guard = RemoveOnDrop(Some(temp));
    let temp_path = guard.path().to_path_buf();

    let mut out = BufWriter::new(file);
    write(&mut out).map_err(|e| CloudError::io(path, e))?;
    let file = out
        .into_inner()
        .map_err(|e| CloudError::io(path, e.into_error()))?;
    file.sync_all().map_err(|e| CloudError::io(path, e))?;
    drop(file);

    fs::rename(&temp_path, path).map_err(|e| CloudError::io(path, e))?;
    guard.disarm();
    sync_parent_dir(path);
    Ok(())
}

/// Creates `.<name>.<pid>.<n>.tmp` beside `path`, retrying on name clashes
/// (another process, or a stale file from a crash).
fn create_temp_beside(path: &Path) -> Result<(File, PathBuf)> {
    let (file, mut temp) = TempFileBeside::create(path).map_err(|e| CloudError::io(path, e))?;
    let temp_path = temp.path.take().unwrap_or_default();
    Ok((file, temp_path))
}

/// A temporary file beside its target for writers that stream into it
/// themselves (an MCAP writer that owns its `File`); removed on drop unless
/// [`TempFileBeside::persist`] renamed it over the target. Same naming and
/// clash rules as [`write_file_atomically`]; errors are plain `io::Error`s
/// for the caller to name the file in its own error type.
#[derive(Debug)]
pub struct TempFileBeside {
    path: Option<PathBuf>,
}

impl TempFileBeside {
    /// Creates `.<name>.<pid>.<n>.tmp` in `target`'s directory.
    pub fn create(target: &Path) -> io::Result<(File, TempFileBeside)> {
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let name = target
            .file_name()
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "path has no file name"))?;
        let dir = parent_dir(target);
        let mut last_err = None;
        for _ in 0..64 {
            let n = COUNTER.fetch_add(1, Ordering::Relaxed);
            let mut temp_name = std::ffi::OsString::from(".");
            temp_name.push(name);
            temp_name.push(format!(".{}.{n}.tmp", std::process::id()));
            let temp = dir.join(temp_name);
            match OpenOptions::new().write(true).create_new(true).open(&temp) {
                Ok(f) => return Ok((f, TempFileBeside { path: Some(temp) })),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => last_err = Some(e),
                Err(e) => return Err(e),
            }
        }
        Err(last_err.unwrap_or_else(|| io::Error::other("could not create a temporary file")))
    }

    /// Where the temporary file is (empty once persisted).
    pub fn path(&self) -> &Path {
        self.path.as_deref().unwrap_or(Path::new(""))
    }

    /// Renames the temporary file over `target` (the caller has flushed and
    /// synced it) and syncs the directory.
    pub fn persist(mut self, target: &Path) -> io::Result<()> {
        if let Some(temp) = &self.path {
            fs::rename(temp, target)?;
            self.path = None;
            sync_parent_dir(target);
        }
        Ok(())
    }
}

impl Drop for TempFileBeside {
    fn drop(&mut self) {
        if let Some(p) = self.path.take() {
            let _ = fs::remove_file(p);
        }
    }
}

fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Makes the rename itself durable. Best effort: some platforms and file
/// systems cannot open or sync a directory, and the data is already safe.
fn sync_parent_dir(path: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(parent_dir(path)) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = path;
}

struct RemoveOnDrop(Option<PathBuf>);

impl RemoveOnDrop {
    fn path(&self) -> &Path {
        self.0.as_deref().unwrap_or(Path::new(""))
    }

    fn disarm(mut self) {
        self.0 = None;
    }
}

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = fs::remove_file(p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_streamed_temp_file_replaces_its_target_when_persisted_and_vanishes_when_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("rec.mcap");
        fs::write(&target, b"old").unwrap();
        let (mut f, temp) = TempFileBeside::create(&target).unwrap();
        assert_eq!(temp.path().parent(), Some(dir.path()));
        f.write_all(b"new").unwrap();
        drop(f);
        temp.persist(&target).unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"new");
        let (_, temp) = TempFileBeside::create(&target).unwrap();
        let temp_path = temp.path().to_path_buf();
        assert!(temp_path.exists());
        drop(temp);
        assert!(!temp_path.exists());
        assert_eq!(fs::read(&target).unwrap(), b"new");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
        assert!(TempFileBeside::create(Path::new("/")).is_err());
    }

    #[test]
    fn replaces_file_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        fs::write(&path, "old").unwrap();
        write_file_atomically(&path, |w| w.write_all(b"new")).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "new");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn failed_write_keeps_old_file_and_removes_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        fs::write(&path, "old").unwrap();
        let err = write_file_atomically(&path, |w| {
            w.write_all(b"partial")?;
            Err(io::Error::other("boom"))
        })
        .unwrap_err();
        assert!(matches!(&err, CloudError::Io { path: p, .. } if p == &path));
        assert_eq!(fs::read_to_string(&path).unwrap(), "old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn panicking_writer_removes_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        let result = std::panic::catch_unwind(|| {
            let _ = write_file_atomically(&path, |_| panic!("writer panicked"));
        });
        assert!(result.is_err());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn missing_directory_is_an_io_error_naming_the_target() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no/such/dir/out.txt");
        let err = write_file_atomically(&path, |w| w.write_all(b"x")).unwrap_err();
        assert!(matches!(&err, CloudError::Io { path: p, .. } if p == &path));
    }
}
