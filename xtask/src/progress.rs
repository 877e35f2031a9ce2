//! Progress bars on stderr for the libraries' progress callbacks (`eval::Progress`,
//! `completion::train::Progress`), and the loss curve a training run ends with.

use std::path::Path;
use std::sync::Mutex;

use completion::train::{MemoryEstimate, Progress, log_path};
use indicatif::{ProgressBar, ProgressStyle};

/// Draws each stage an experiment reports as an indicatif bar, from a template per stage
/// (indicatif's syntax; `what` is the stage's name).
pub struct StageBars {
    template: Box<dyn Fn(&str) -> String + Sync + Send>,
    hidden: bool,
    bar: Mutex<Option<ProgressBar>>,
}

impl StageBars {
    /// Bars drawn from `template(stage name)`.
    pub fn new(template: impl Fn(&str) -> String + Sync + Send + 'static) -> StageBars {
        StageBars {
            template: Box::new(template),
            hidden: false,
            bar: Mutex::new(None),
        }
    }

    /// The bars of a completion evaluation: `label [bar] done/total [eta]`.
    pub fn evaluation() -> StageBars {
        StageBars::new(|what| format!("{what} {{bar:30}} {{pos}}/{{len}} [{{eta}}]"))
    }

    /// Bars that draw only when `show`.
    pub fn shown(self, show: bool) -> StageBars {
        StageBars {
            hidden: !show,
            ..self
        }
    }

    fn with_bar(&self, f: impl FnOnce(&ProgressBar)) {
        let guard = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(bar) = guard.as_ref() {
            f(bar);
        }
    }
}

impl eval::Progress for StageBars {
    fn begin(&self, what: &str, len: usize) {
        let bar = if self.hidden {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(len as u64)
        };
        let style = ProgressStyle::with_template(&(self.template)(what))
            .unwrap_or_else(|_| ProgressStyle::default_bar());
        bar.set_style(style);
        let mut guard = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(old) = guard.replace(bar) {
            old.finish_and_clear();
        }
    }

    fn item(&self, item: &str) {
        self.with_bar(|b| b.set_message(item.to_string()));
    }

    fn advance(&self, n: usize) {
        self.with_bar(|b| b.inc(n as u64));
    }

    fn note(&self, line: &str) {
        eprintln!("{line}");
    }

    fn end(&self) {
        let mut guard = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(bar) = guard.take() {
            bar.finish_and_clear();
        }
    }
}

/// Draws `run/loss.png` and `run/loss.md` from the run's log.
pub fn write_loss_curve(run: &Path) -> anyhow::Result<()> {
    Ok(eval::plot::write_loss_curve(
        &log_path(run),
        &run.join("loss.png"),
        &run.join("loss.md"),
    )?)
}

/// A training run's progress on stderr: the memory estimate, notes, and a bar of steps with
/// the loss and throughput, validations printed above it.
#[derive(Default)]
pub struct BarProgress {
    bar: Option<ProgressBar>,
}

impl Progress for BarProgress {
    fn memory_estimate(&mut self, estimate: &MemoryEstimate) {
        eprintln!("memory estimate: {estimate}");
    }

    fn note(&mut self, message: &str) {
        eprintln!("note: {message}");
    }

    fn start(&mut self, first: u64, end: u64) {
        let bar = ProgressBar::new(end);
        bar.set_style(
            ProgressStyle::with_template(
                "{bar:30} {pos}/{len} steps  {msg}  [{elapsed_precise} < {eta_precise}]",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_position(first);
        self.bar = Some(bar);
    }

    fn step(&mut self, _step: u64, loss: f64, samples_per_s: f64) {
        if let Some(bar) = &self.bar {
            bar.set_message(format!("loss {loss:.5}  {samples_per_s:.1} samples/s"));
            bar.inc(1);
        }
    }

    fn validation(&mut self, step: u64, emd: f64, cd: f64) {
        if let Some(bar) = &self.bar {
            bar.println(format!(
                "step {step}: validation EMD {emd:.5}, CD-L2 {cd:.6}"
            ));
        }
    }

    fn abandon(&mut self) {
        if let Some(bar) = &self.bar {
            bar.abandon();
        }
    }

    fn finish(&mut self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}
