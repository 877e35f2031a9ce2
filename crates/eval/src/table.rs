//! [`MarkdownTable`]: the tables every report and command prints, and the text files they go
//! in ([`write_text_atomically`]).

use std::path::Path;

use crate::error::{Context, Result};

/// A markdown table built row by row, printed with aligned columns.
pub struct MarkdownTable {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl MarkdownTable {
    /// A table with these column headers.
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        MarkdownTable {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row (missing cells print empty, extra cells are dropped).
    pub fn push<S: Into<String>>(&mut self, row: impl IntoIterator<Item = S>) {
        self.rows.push(row.into_iter().map(Into::into).collect());
    }

    /// The table as markdown, every column padded to its widest cell.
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

/// Writes `text` to `path` atomically (a temporary file beside it, renamed over it): a
/// reader never sees half a report, and a failed write leaves the old file.
pub fn write_text_atomically(path: &Path, text: &str) -> Result<()> {
    cloud::io::write_file_atomically(path, |w| w.write_all(text.as_bytes()))
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_are_padded_to_the_widest_cell() {
        let mut t = MarkdownTable::new(["object", "EMD"]);
        t.push(["mug", "12.5"]);
        t.push(["bowl"]);
        assert_eq!(
            t.render(),
            "| object | EMD  |\n|--------|------|\n| mug    | 12.5 |\n| bowl   |      |\n"
        );
    }
}
