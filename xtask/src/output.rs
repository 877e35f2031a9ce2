//! Helpers shared by commands: markdown tables, atomic file output, the worker pool.

use std::path::Path;

use anyhow::Context;

/// A markdown table built row by row, printed with aligned columns.
pub struct MarkdownTable {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl MarkdownTable {
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        MarkdownTable {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    pub fn push<S: Into<String>>(&mut self, row: impl IntoIterator<Item = S>) {
        self.rows.push(row.into_iter().map(Into::into).collect());
    }

    pub fn render(&self) -> String {
        let cols = self.header.len();
        let mut widths: Vec<usize> = self.header.iter().map(|h| h.chars().count()).collect();
        for row in &self.rows {
            for (w, cell) in widths.iter_mut().zip(row) {
                *w = (*w).max(cell.chars().count());
            }
        }
        let line = |cells: &[String]| {
            let mut s = String::from("|");
            for (i, w) in widths.iter().enumerate() {
                let cell = cells.get(i).map(String::as_str).unwrap_or("");
                s.push_str(&format!(" {cell:<w$} |"));
            }
            s.push('\n');
            s
        };
        let mut out = line(&self.header);
        out.push('|');
        for w in widths.iter().take(cols) {
            out.push_str(&format!("{}|", "-".repeat(w + 2)));
        }
        out.push('\n');
        for row in &self.rows {
            out.push_str(&line(row));
        }
        out
    }
}

/// A rayon pool of `threads` workers for a command to `install` its work in (the caller has
/// checked `threads ≥ 1`: rayon would take 0 for "all cores").
pub fn worker_pool(threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the worker threads")
}

/// Writes `text` to `path` through a temporary file and a rename, so a reader never
/// sees a half-written file and an existing file survives a failed write.
pub fn write_text_atomically(path: &Path, text: &str) -> anyhow::Result<()> {
    cloud::io::write_file_atomically(path, |w| w.write_all(text.as_bytes()))
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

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
