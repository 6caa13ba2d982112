//! Stopping long work from outside: the command line's Ctrl-C and a Python interrupt both set a [`Cancel`],
//! which evaluations and the pipeline look at between control steps and between evaluations.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A flag that asks running work to stop, shared by whoever asks (a signal handler, Python's interrupt check)
/// and whatever works (episodes, searches, waits for workers). Clones share one flag; once set it stays set.
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// A flag nobody has set.
    pub fn new() -> Cancel {
        Cancel::default()
    }

    /// Asks the work to stop: each evaluation keeps a checkpoint at its next control step and stops there,
    /// storing no result, so that the same run started again goes on from it.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether stopping was asked for.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}
