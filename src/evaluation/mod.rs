//! Evaluation: a job in (a design, its objects and seeds, the controller's settings, the objective), an outcome
//! out (scores, per-pair values, metrics, the episodes, a status), and an observer that sees the progress and
//! keeps the checkpoints. `dexco evaluate`, the pipeline, `dexco worker`, `dexco render` and the Python package
//! all evaluate through it; it sits below `pipeline` and `worker`, which import it and not each other.
//!
//! [`Episode::run`] (`closed_loop.rs`) is the only code that runs an episode; [`Runner`] (`runner.rs`) runs
//! (object, seed) pairs through it, one after another or several at once, for `dexco evaluate`, the workers,
//! `dexco render` and Python; [`Job::run`] (`job.rs`) runs a design's pairs through the runner, resuming from a
//! checkpoint; [`Observer`] (`observer.rs`) is the one way to watch any of them; `row.rs` evaluates a stored row under its lease and writes the outcome back;
//! `files.rs` holds the JSON report, the checkpoint an evaluation keeps and the journal that keeps it in a file.

mod cancel;
mod closed_loop;

/// The most episodes per object one evaluation request (`dexco evaluate`, Python's `evaluate`) runs.
pub const MAX_EPISODES: usize = 10_000;

mod files;
mod job;
mod observer;
mod row;
mod runner;

pub use cancel::Cancel;
pub use closed_loop::{Episode, make_controller};
pub use files::{
    EvaluationCheckpoint, FileJournal, checkpoint_path, report_json, request_json, temporary_path,
    write_whole,
};
pub use job::{Job, Outcome, rotation_score};
pub use observer::{Observer, Unobserved};
pub use row::{CHECKPOINT_EVERY_S, apply_outcome, job_of, run_leased};
pub use runner::{ObjectScene, Ran, Runner, Unbuilt};

use std::path::PathBuf;

/// Why an evaluation could not run or keep its result.
#[derive(Debug, thiserror::Error)]
pub enum EvaluationError {
    /// The store refused or could not be reached.
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    /// A checkpoint file exists but cannot be read.
    #[error("cannot read the checkpoint {}: {source}", path.display())]
    CheckpointUnreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A checkpoint file is not one dexco wrote.
    #[error("the checkpoint {} is not one dexco wrote ({source}); delete it to start over", path.display())]
    CheckpointForeign {
        path: PathBuf,
        source: serde_json::Error,
    },
    /// A checkpoint file is of another request: `key` is its first top-level setting that differs.
    #[error("the checkpoint {} is of another evaluation (its {key} differs); delete it to start over", path.display())]
    CheckpointOfAnotherRequest { path: PathBuf, key: String },
    /// A checkpoint file's finished episodes are not the first pairs of the evaluation, in its order.
    #[error("the checkpoint {} lists episodes this evaluation does not run in that order; delete it to start over", path.display())]
    CheckpointOutOfOrder { path: PathBuf },
    /// A checkpoint file cannot be written: the evaluation stops rather than run on unprotected.
    #[error("cannot write the checkpoint {}: {source}", path.display())]
    CheckpointUnwritable {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The work was cancelled ([`Cancel`]) before the evaluation ended; its progress is kept for the resume.
    #[error("interrupted")]
    Cancelled,
}

impl EvaluationError {
    /// Whether the input caused it: a checkpoint file at the path the user gave, or a store's bad input (not a
    /// store that cannot be reached).
    pub fn is_input(&self) -> bool {
        match self {
            EvaluationError::Store(s) => s.is_input(),
            EvaluationError::CheckpointUnreadable { .. }
            | EvaluationError::CheckpointForeign { .. }
            | EvaluationError::CheckpointOfAnotherRequest { .. }
            | EvaluationError::CheckpointOutOfOrder { .. }
            | EvaluationError::CheckpointUnwritable { .. } => true,
            EvaluationError::Cancelled => false,
        }
    }
}
