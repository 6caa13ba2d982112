//! `dexco worker`: claims the pending rows of a study one at a time and evaluates each under its lease
//! ([`crate::evaluation::run_leased`], what the coordinator runs for its own rows too). A stored row carries
//! everything needed to evaluate it, so a worker needs nothing but the store.

use crate::evaluation::{Cancel, EvaluationError, run_leased};
use crate::store::{EvalStatus, Evaluation, Store, StoreError};
use std::time::{Duration, Instant};

/// Why a worker stopped before the study was done.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Evaluation(#[from] EvaluationError),
    /// The store refused a benchmark row's result although its lease held.
    #[error("benchmark row refused")]
    Refused,
}

/// What a worker does.
#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// Rollout threads per evaluation.
    pub threads: usize,
    /// The lease's length, s: a worker that stops heart-beating loses its evaluation after this long.
    pub lease_s: f64,
    /// How often to look for work when there is none and no notice of any arrives, s. On PostgreSQL a new
    /// pending row is announced (LISTEN/NOTIFY) and claimed within milliseconds; the poll is the fallback for
    /// what sends no notice — another worker's lease expiring.
    pub poll_s: f64,
    /// Stop after this many evaluations (for tests and benchmarks; `None`: until the study is done).
    pub max_evaluations: Option<usize>,
    /// Seconds of an evaluation's work between two of its checkpoints in the store (0: after every control
    /// step).
    pub checkpoint_every_s: f64,
    /// The hand the study's designs are built on.
    pub hand: std::sync::Arc<crate::hands::HandSpec>,
    /// Set to stop: the evaluation under way keeps a checkpoint at its next control step and gives its lease
    /// back, so that any worker claims it at once and goes on from there; the worker then returns
    /// [`EvaluationError::Cancelled`].
    pub cancel: Cancel,
}

impl Default for WorkerOptions {
    fn default() -> Self {
        WorkerOptions {
            threads: 1,
            lease_s: 60.0,
            poll_s: 0.5,
            max_evaluations: None,
            checkpoint_every_s: crate::evaluation::CHECKPOINT_EVERY_S,
            hand: crate::hands::HandSpec::allegro(),
            cancel: Cancel::new(),
        }
    }
}

/// What a worker did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WorkerReport {
    /// Evaluations whose results were stored.
    pub completed: usize,
    /// Evaluations whose results were refused (the lease was lost).
    pub refused: usize,
}

/// Claims and evaluates pending rows one at a time until the study is done (or `max_evaluations`, or
/// `opts.cancel`).
pub fn run(store: &Store, opts: &WorkerOptions) -> Result<WorkerReport, WorkerError> {
    let mut report = WorkerReport::default();
    loop {
        if opts.cancel.is_cancelled() {
            return Err(EvaluationError::Cancelled.into());
        }
        if opts
            .max_evaluations
            .is_some_and(|m| report.completed + report.refused >= m)
        {
            return Ok(report);
        }
        // Read before looking, so that a row written between the look and the wait is not waited past.
        let seen = store.changes_seen();
        match store.claim_next(opts.lease_s)? {
            Some((row, lease)) => {
                tracing::info!(
                    "evaluating {}#{} (attempt {})",
                    row.search,
                    row.step,
                    row.attempts
                );
                if run_leased(
                    store,
                    &lease,
                    &row,
                    &opts.hand,
                    opts.threads,
                    opts.checkpoint_every_s,
                    &opts.cancel,
                )? {
                    report.completed += 1;
                } else {
                    eprintln!(
                        "evaluation {}#{}: lease lost, result refused",
                        row.search, row.step
                    );
                    report.refused += 1;
                }
            }
            None => {
                if store.finished()? {
                    return Ok(report);
                }
                store.wait_for_change(seen, Duration::from_secs_f64(opts.poll_s.max(0.01)));
            }
        }
    }
}

/// Times `n` claim-and-complete round trips on `store` (its study should be one of its own): `n` trivial rows
/// are written pending, then each is claimed with [`Store::claim_next`] and completed with
/// [`Store::complete_leased`], the two statements a worker adds to an evaluation. Returns each round trip's
/// seconds; the study is marked finished afterwards.
pub fn bench_round_trip(store: &Store, n: usize) -> Result<Vec<f64>, WorkerError> {
    store.pin_config("store round-trip benchmark")?;
    for step in 0..n as i64 {
        store.insert_pending(&Evaluation {
            search: crate::protocol::SearchId::Bench,
            step,
            ..Evaluation::default()
        })?;
    }
    let mut times = Vec::with_capacity(n);
    loop {
        let began = Instant::now();
        let Some((row, lease)) = store.claim_next(60.0)? else {
            break;
        };
        let done = Evaluation {
            status: EvalStatus::Ok,
            score: Some(0.0),
            wall_s: Some(0.0),
            ..row
        };
        if !store.complete_leased(&lease, &done)? {
            return Err(WorkerError::Refused);
        }
        times.push(began.elapsed().as_secs_f64());
    }
    store.set_finished(true)?;
    Ok(times)
}
