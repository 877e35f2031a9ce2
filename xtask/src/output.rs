//! Helpers shared by commands: atomic file output, the worker pool, thread and path checks
//! (markdown tables come from `eval::table`).

use std::path::Path;

use anyhow::Context;

pub use eval::table::MarkdownTable;

/// A rayon pool of `threads` workers for a command to `install` its work in (the caller has
/// checked `threads ≥ 1`: rayon would take 0 for "all cores").
pub fn worker_pool(threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    check_threads(threads)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the worker threads")
}

/// `err` and its causes joined by `: `, as `{:#}` does, but without a cause whose text an
/// outer message already quotes: the libraries' errors print their source (`file: No such
/// file or directory`), and repeating it read as "…(os error 2): No such file…(os error 2)".
/// A library error that a flag answers is worded with the flag ([`crate::flag_errors`]).
pub fn error_text(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain() {
        let message = crate::flag_errors::cli_text(cause).unwrap_or_else(|| cause.to_string());
        if text.contains(&message) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&message);
    }
    text
}

/// The most worker threads a command starts: far above any core count this runs on, far
/// below what exhausts a process's threads.
pub const MAX_THREADS: usize = 256;

/// Errors unless `1 ≤ threads ≤ MAX_THREADS`.
pub fn check_threads(threads: usize) -> anyhow::Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if threads == 0 || threads > MAX_THREADS {
        anyhow::bail!(
            "--threads {threads}: expected 1 to {MAX_THREADS} worker threads (this machine has \
             {cores} cores)"
        );
    }
    Ok(())
}

/// Errors when `output` names the same file as `input` (through any spelling or link):
/// writing it would destroy the input the command is reading.
/// Whether `path` names an MCAP file (extension `.mcap`, any case).
pub fn is_mcap(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

pub fn refuse_overwriting_input(input: &Path, output: &Path) -> anyhow::Result<()> {
    let canonical = |p: &Path| -> Option<std::path::PathBuf> {
        if let Ok(c) = std::fs::canonicalize(p) {
            return Some(c);
        }
        // An output that does not exist yet is the same file only if its folder and name are.
        let parent = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        Some(std::fs::canonicalize(parent).ok()?.join(p.file_name()?))
    };
    if let (Some(a), Some(b)) = (canonical(input), canonical(output))
        && a == b
    {
        anyhow::bail!(
            "--output {} is the input file {}: writing it would destroy the input; choose \
             another output",
            output.display(),
            input.display()
        );
    }
    Ok(())
}

/// Writes `text` to `path` through a temporary file and a rename, so a reader never
/// sees a half-written file and an existing file survives a failed write.
pub fn write_text_atomically(path: &Path, text: &str) -> anyhow::Result<()> {
    cloud::io::write_file_atomically(path, |w| w.write_all(text.as_bytes()))
        .with_context(|| format!("writing {}", path.display()))
}

/// Peak resident set size of this process (the kernel's VmHWM, Linux), MiB.
pub fn vm_hwm_mb() -> anyhow::Result<f64> {
    let status =
        std::fs::read_to_string("/proc/self/status").context("reading /proc/self/status")?;
    let line = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .context("/proc/self/status has no VmHWM line")?;
    let kib: f64 = line
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .with_context(|| format!("VmHWM line {line:?} holds no number"))?;
    Ok(kib / 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_text_drops_causes_already_quoted() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let lib = cloud::CloudError::Io {
            path: "a.ply".into(),
            source: io,
        };
        let err = anyhow::Error::from(lib).context("reading a.ply");
        assert_eq!(error_text(&err), "reading a.ply: a.ply: No such file");
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(error_text(&plain), "outer: inner");
    }

    #[test]
    fn table_aligns_columns() {
        let mut t = MarkdownTable::new(["object", "emd"]);
        t.push(["mug", "0.5"]);
        t.push(["scissors", "12.25"]);
        let s = t.render();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines[0], "| object   | emd   |");
        assert_eq!(lines[1], "|----------|-------|");
        assert_eq!(lines[3], "| scissors | 12.25 |");
    }
}
