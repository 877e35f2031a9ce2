//! [`Progress`]: how a long experiment says where it is, without this crate drawing anything.
//! `cargo xtask` draws progress bars from these calls; a caller that wants quiet passes
//! [`Silent`].

/// What a long experiment reports while it runs, one stage at a time; every method does
/// nothing unless overridden. Called from worker threads too, hence `Sync`.
pub trait Progress: Sync {
    /// A stage of `len` units begins; `what` names it ("dataset", "grasps", a checkpoint).
    fn begin(&self, _what: &str, _len: usize) {}
    /// The stage is now working on `item` (an object's name).
    fn item(&self, _item: &str) {}
    /// `n` more units of the stage are done.
    fn advance(&self, _n: usize) {}
    /// The stage is done.
    fn end(&self) {}
    /// A remark that does not stop the work (a variant skipped, where a run goes).
    fn note(&self, _line: &str) {}
}

/// A [`Progress`] that reports nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Progress for Silent {}
