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
            let mut options = OpenOptions::new();
            options.write(true).create_new(true);
            // The same mode as `fs::write` (0o666 less the umask), which is
            // already std's default; spelled out so it cannot drift, and
            // unlike tempfile's 0o600.
            #[cfg(unix)]
            std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o666);
            match options.open(&temp) {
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

/// Removes, in `dir` only (not below it), the temporary files that writers
/// killed mid-write left behind; returns how many it removed.
///
/// Two name patterns count as temporary: ours, `.<name>.<pid>.<n>.tmp`, and
/// the `tempfile` crate's `.tmp` plus six letters or digits (what earlier
/// versions of the dataset writer used). One of ours is removed only when its
/// process is gone: on Linux when `/proc/<pid>` does not exist (so a
/// concurrent writer's file is never touched), elsewhere when it is also older
/// than [`STALE_TEMP_AGE`]. A `tempfile` name carries no pid, so it is removed
/// only when older than [`STALE_TEMP_AGE`]. Nothing else is touched; a file
/// that vanishes meanwhile is not an error.
pub fn remove_stale_temp_files(dir: &Path) -> Result<usize> {
    let entries = fs::read_dir(dir).map_err(|e| CloudError::io(dir, e))?;
    let mut removed = 0;
    for entry in entries {
        let entry = entry.map_err(|e| CloudError::io(dir, e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else {
            continue;
        };
        let stale = match temp_kind(name) {
            Some(TempKind::Ours { pid }) => !process_alive(pid) && old_enough(&entry, !LINUX),
            Some(TempKind::Legacy) => old_enough(&entry, true),
            None => false,
        };
        // Only plain files: never a directory that happens to match.
        if stale && entry.file_type().is_ok_and(|t| t.is_file()) {
            match fs::remove_file(entry.path()) {
                Ok(()) => removed += 1,
                Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                Err(e) => return Err(CloudError::io(entry.path(), e)),
            }
        }
    }
    Ok(removed)
}

/// How old a temporary file without a checkable pid must be before
/// [`remove_stale_temp_files`] removes it: no write takes a day.
pub const STALE_TEMP_AGE: std::time::Duration = std::time::Duration::from_secs(24 * 3600);

const LINUX: bool = cfg!(target_os = "linux");

#[derive(Debug, PartialEq, Eq)]
enum TempKind {
    Ours { pid: u64 },
    Legacy,
}

fn temp_kind(name: &str) -> Option<TempKind> {
    if let Some(suffix) = name.strip_prefix(".tmp")
        && suffix.len() == 6
        && suffix.bytes().all(|b| b.is_ascii_alphanumeric())
    {
        return Some(TempKind::Legacy);
    }
    // `.<name>.<pid>.<n>.tmp`, where <name> may itself contain dots.
    let inner = name.strip_prefix('.')?.strip_suffix(".tmp")?;
    let mut parts = inner.rsplitn(3, '.');
    let n = parts.next()?;
    let pid = parts.next()?;
    let target = parts.next()?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if target.is_empty() || !digits(n) || !digits(pid) {
        return None;
    }
    Some(TempKind::Ours {
        pid: pid.parse().ok()?,
    })
}

fn process_alive(pid: u64) -> bool {
    if u64::from(std::process::id()) == pid {
        return true;
    }
    if LINUX {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        // No portable liveness check: the caller then requires the age.
        false
    }
}

/// Whether the file's age (by modification time) passes [`STALE_TEMP_AGE`];
/// `true` without looking when `check` is false.
fn old_enough(entry: &fs::DirEntry, check: bool) -> bool {
    if !check {
        return true;
    }
    entry
        .metadata()
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
        .is_some_and(|age| age >= STALE_TEMP_AGE)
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
        assert_eq!(
            TempFileBeside::create(Path::new("/"))
                .map(|_| ())
                .unwrap_err()
                .kind(),
            io::ErrorKind::InvalidInput
        );
    }

    #[cfg(unix)]
    #[test]
    fn temp_files_get_the_mode_of_fs_write() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain");
        fs::write(&plain, b"x").unwrap();
        let target = dir.path().join("atomic");
        write_file_atomically(&target, |w| w.write_all(b"x")).unwrap();
        let (_f, temp) = TempFileBeside::create(&target).unwrap();
        let mode = |p: &Path| fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&target), mode(&plain));
        assert_eq!(mode(temp.path()), mode(&plain));
        // tempfile's 0o600 would differ from 0o666 & !umask for any usual umask.
        assert_ne!(mode(&plain) & 0o044, 0, "umask hides group/other read");
    }

    #[test]
    fn stale_temp_files_are_removed_and_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let day_ago = std::time::SystemTime::now() - 2 * STALE_TEMP_AGE;
        let make = |name: &str, old: bool| {
            let p = d.join(name);
            let f = File::create(&p).unwrap();
            if old {
                f.set_modified(day_ago).unwrap();
            }
            p
        };
        // A pid no process can have (Linux pids stop at 2^22).
        let dead = make(&format!(".shard.bin.{}.3.tmp", u32::MAX), true);
        let dead_dotted = make(".a.b.c.ply.4194305.0.tmp", true);
        let live = make(&format!(".shard.bin.{}.7.tmp", std::process::id()), true);
        let legacy_old = make(".tmpAbC123", true);
        let legacy_new = make(".tmpXyZ789", false);
        let normal = make("shard.bin", true);
        let lookalikes = [
            make(".tmpAbC12", true),
            make(".shard.bin.12x.3.tmp", true),
            make(".shard.bin.5.tmp", true),
            make("shard.bin.4194305.0.tmp", true),
        ];
        fs::create_dir(d.join(".tmpDir123")).unwrap();
        assert_eq!(remove_stale_temp_files(d).unwrap(), 3);
        assert!(!dead.exists() && !dead_dotted.exists() && !legacy_old.exists());
        assert!(live.exists() && legacy_new.exists() && normal.exists());
        assert!(lookalikes.iter().all(|p| p.exists()));
        assert!(d.join(".tmpDir123").is_dir());
        assert_eq!(remove_stale_temp_files(d).unwrap(), 0);
        assert!(matches!(
            remove_stale_temp_files(&d.join("missing")),
            Err(CloudError::Io { .. })
        ));
    }

    #[test]
    fn temp_names_are_recognised_exactly() {
        assert_eq!(
            temp_kind(".x.ply.12.0.tmp"),
            Some(TempKind::Ours { pid: 12 })
        );
        assert_eq!(temp_kind(".tmp0a9ZzQ"), Some(TempKind::Legacy));
        for other in [
            "x.tmp",
            ".x.ply.tmp",
            "..1.2.tmp",
            ".tmp12345",
            ".tmp1234567",
            ".x.-1.2.tmp",
        ] {
            assert_eq!(temp_kind(other), None, "{other}");
        }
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
        let panic = result.unwrap_err();
        assert_eq!(panic.downcast_ref::<&str>(), Some(&"writer panicked"));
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
