//! How long work reports its progress: the twin's map runs and the
//! calibration's iterations. The command line draws a bar; a service or a
//! test passes [`Quiet`]. Pure: a trait, no terminal.

/// A sink for the progress of one task at a time.
pub trait Progress: Send + Sync {
    /// A task of `len` steps (at most `len`, for an iteration) begins.
    fn start(&self, what: &str, len: u64);
    /// One step done.
    fn tick(&self);
    /// A line of state (for example chi^2 and the damping of a fit).
    fn note(&self, _message: &str) {}
    /// The task is over.
    fn finish(&self);
}

/// Reports nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Quiet;

impl Progress for Quiet {
    fn start(&self, _: &str, _: u64) {}
    fn tick(&self) {}
    fn finish(&self) {}
}
