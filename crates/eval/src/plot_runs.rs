//! Validation curves of several training runs on one linear axis (`cargo xtask compare-runs`):
//! a learning-speed comparison or a learning-curve study. As in [`crate::plot`], no fonts: the
//! PNG has axes and ticks, and the markdown beside it the ranges, the colours and the numbers.

use std::path::Path;

use crate::error::{Context, EvalError, Result};

use cloud::raster::{RgbImage, WHITE};

use crate::plot::AXIS_COLOR;

/// Colours of the runs, in order, with the names the markdown uses for them.
pub const RUN_COLORS: [([u8; 3], &str); 6] = [
    ([31, 119, 180], "blue"),
    ([214, 39, 40], "red"),
    ([44, 160, 44], "green"),
    ([148, 103, 189], "purple"),
    ([255, 127, 14], "orange"),
    ([23, 190, 207], "cyan"),
];

/// One run's validation EMD per step, from its `log.jsonl`.
pub struct RunCurve {
    /// The run's name in the legend and the table.
    pub name: String,
    /// (step, validation EMD), in step order.
    pub points: Vec<(u64, f64)>,
}

impl RunCurve {
    /// Reads the `{step, val_emd}` lines of `log` (ours or tools/train_pytorch.py's). When a
    /// step was validated twice (an epoch end on an interval) the later line counts.
    pub fn read(name: &str, log: &Path) -> Result<RunCurve> {
        let text = std::fs::read_to_string(log).map_err(|e| EvalError::io(log, e))?;
        let mut points: Vec<(u64, f64)> = Vec::new();
        for (k, line) in text.lines().enumerate() {
            let v: serde_json::Value = serde_json::from_str(line)
                .with_context(|| format!("{}: line {} is not JSON", log.display(), k + 1))?;
            if let (Some(step), Some(emd)) = (v["step"].as_u64(), v["val_emd"].as_f64()) {
                if !emd.is_finite() {
                    return Err(EvalError::Invalid(format!(
                        "{}: line {}: val_emd is {emd}",
                        log.display(),
                        k + 1
                    )));
                }
                match points.last_mut() {
                    Some(last) if last.0 == step => last.1 = emd,
                    _ => points.push((step, emd)),
                }
            }
        }
        if points.is_empty() {
            return Err(EvalError::Invalid(format!(
                "{} has no validation line ({{\"step\", \"val_emd\"}})",
                log.display()
            )));
        }
        Ok(RunCurve {
            name: name.to_string(),
            points,
        })
    }

    /// The validation EMD at `step`, if the run validated there.
    pub fn at(&self, step: u64) -> Option<f64> {
        self.points.iter().find(|p| p.0 == step).map(|p| p.1)
    }
}

/// Draws every run's validation EMD (lines through dots, one colour each) against the step,
/// the y axis linear from 0, and writes `md`: ranges, colours and a table of every step
/// validated, one column per run.
pub fn write_run_comparison(runs: &[RunCurve], png: &Path, md: &Path) -> Result<()> {
    if runs.is_empty() || runs.len() > RUN_COLORS.len() {
        return Err(EvalError::Invalid(format!(
            "compare 1 to {} runs, not {}",
            RUN_COLORS.len(),
            runs.len()
        )));
    }
    let (w, h, margin) = (800i64, 480i64, 40i64);
    let x_max = runs
        .iter()
        .flat_map(|r| r.points.iter().map(|p| p.0))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let y_top = runs
        .iter()
        .flat_map(|r| r.points.iter().map(|p| p.1))
        .fold(0.0f64, f64::max);
    // Up to the next tenth, ticks every 0.05: EMDs in normalised units lie in [0, 1].
    let y_max = ((y_top * 10.0).ceil() / 10.0).max(0.1);
    let mut canvas = RgbImage::new(w as u32, h as u32, WHITE);
    let (left, bottom, pw, ph) = (margin, h - margin, w - 2 * margin, h - 2 * margin);
    canvas.line((left, bottom), (left + pw, bottom), AXIS_COLOR);
    canvas.line((left, bottom), (left, bottom - ph), AXIS_COLOR);
    for k in 0..=10 {
        let x = left + pw * k / 10;
        canvas.line((x, bottom), (x, bottom + 6), AXIS_COLOR);
    }
    let y_ticks = (y_max / 0.05).round() as i64;
    for k in 0..=y_ticks {
        let y = bottom - ph * k / y_ticks;
        canvas.line((left - 6, y), (left, y), AXIS_COLOR);
    }
    let to_px = |step: u64, v: f64| {
        (
            left + (step as f64 / x_max * pw as f64).round() as i64,
            bottom - (v / y_max * ph as f64).round() as i64,
        )
    };
    for (run, (color, _)) in runs.iter().zip(RUN_COLORS) {
        for pair in run.points.windows(2) {
            canvas.line(
                to_px(pair[0].0, pair[0].1),
                to_px(pair[1].0, pair[1].1),
                color,
            );
        }
        for &(s, v) in &run.points {
            let (x, y) = to_px(s, v);
            canvas.dot(x, y, 3, color);
        }
    }
    canvas.write_png(png)?;

    let mut text = format!(
        "Validation EMD against the step (`{}`)\n\n\
         - x axis: step, 0 to {x_max}; ticks every {}\n\
         - y axis: validation EMD (normalised units), 0 to {y_max:.1}; ticks every 0.05\n",
        png.file_name()
            .map(|f| f.to_string_lossy())
            .unwrap_or_default(),
        x_max / 10.0,
    );
    for (run, (_, color)) in runs.iter().zip(RUN_COLORS) {
        text.push_str(&format!("- {color}: {}\n", run.name));
    }
    let mut steps: Vec<u64> = runs
        .iter()
        .flat_map(|r| r.points.iter().map(|p| p.0))
        .collect();
    steps.sort_unstable();
    steps.dedup();
    text.push_str("\n| step |");
    for run in runs {
        text.push_str(&format!(" {} |", run.name));
    }
    text.push_str("\n|---|");
    text.push_str(&"---|".repeat(runs.len()));
    text.push('\n');
    for step in steps {
        text.push_str(&format!("| {step} |"));
        for run in runs {
            match run.at(step) {
                Some(v) => text.push_str(&format!(" {v:.4} |")),
                None => text.push_str(" |"),
            }
        }
        text.push('\n');
    }
    text.push_str("| best |");
    for run in runs {
        let best = run.points.iter().min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((s, v)) = best {
            text.push_str(&format!(" {v:.4} (step {s}) |"));
        }
    }
    text.push('\n');
    crate::table::write_text_atomically(md, &text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(dir: &Path, name: &str, lines: &[&str]) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, lines.join("\n")).unwrap();
        p
    }

    #[test]
    fn curves_read_the_validation_lines_and_the_table_lists_every_step() {
        let dir = tempfile::tempdir().unwrap();
        let a = log(
            dir.path(),
            "a.jsonl",
            &[
                r#"{"step":1,"loss":0.5}"#,
                r#"{"step":2,"val_emd":0.40,"val_cd":0.1}"#,
                r#"{"step":4,"val_emd":0.30,"val_cd":0.1}"#,
                r#"{"step":4,"val_emd":0.25,"val_cd":0.1}"#,
            ],
        );
        let b = log(dir.path(), "b.jsonl", &[r#"{"step":3,"val_emd":0.35}"#]);
        let runs = [
            RunCurve::read("ours", &a).unwrap(),
            RunCurve::read("ref", &b).unwrap(),
        ];
        assert_eq!(runs[0].points, vec![(2, 0.40), (4, 0.25)]);
        let (png, md) = (dir.path().join("c.png"), dir.path().join("c.md"));
        write_run_comparison(&runs, &png, &md).unwrap();
        let text = std::fs::read_to_string(&md).unwrap();
        assert!(text.contains("| 3 | | 0.3500 |"), "{text}");
        assert!(
            text.contains("| best | 0.2500 (step 4) | 0.3500 (step 3) |"),
            "{text}"
        );
        assert!(
            text.contains("- blue: ours") && text.contains("- red: ref"),
            "{text}"
        );
        // The second run's one dot is drawn in its colour at (step 3 of 4, 0.35 of 0.4).
        let decoded =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
        let mut reader = decoded.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut buf).unwrap();
        let (x, y) = (
            40 + 720 * 3 / 4,
            440 - (0.35 / 0.4 * 400.0f64).round() as usize,
        );
        let i = (y * 800 + x) * 3;
        assert_eq!(&buf[i..i + 3], &RUN_COLORS[1].0);
    }

    #[test]
    fn a_log_without_validation_or_with_a_broken_line_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let none = log(dir.path(), "none.jsonl", &[r#"{"step":1,"loss":0.5}"#]);
        let err = RunCurve::read("x", &none).err().unwrap().to_string();
        assert!(
            err.contains("none.jsonl") && err.contains("no validation"),
            "{err}"
        );
        let broken = log(dir.path(), "broken.jsonl", &[r#"{"step":1,"#]);
        let err = RunCurve::read("x", &broken).err().unwrap().to_string();
        assert!(
            err.contains("broken.jsonl") && err.contains("line 1"),
            "{err}"
        );
    }
}
