//! Progress bars on stderr for the libraries' progress callbacks (`eval::Progress`).

use std::sync::Mutex;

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

    fn end(&self) {
        let mut guard = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(bar) = guard.take() {
            bar.finish_and_clear();
        }
    }
}
