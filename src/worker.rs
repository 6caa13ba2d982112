//! Evaluating stored rows under a lease: what the coordinator does for its own rows and what `dexco worker` does
//! for anyone's.
//!
//! A stored row carries everything needed to evaluate it (design, objects, seeds, controller with its full
//! settings, objective), so a worker needs nothing but the store. While an evaluation runs, a heartbeat thread
//! extends its lease every third of the lease's length; the result is written only while the lease holds.

use crate::evaluate::EvaluationCheckpoint;
use crate::pipeline::{self, Journal, PipelineError};
use crate::run::Objective;
use crate::settings::{ControllerKind, Settings};
use crate::store::{EvalStatus, Evaluation, Lease, Store};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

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
}

impl Default for WorkerOptions {
    fn default() -> Self {
        WorkerOptions {
            threads: 1,
            lease_s: 60.0,
            poll_s: 0.5,
            max_evaluations: None,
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

/// The controller description stored with a row: its name and the full settings (threads excluded: they do not
/// change results).
pub fn controller_json(kind: ControllerKind, settings: &Settings) -> serde_json::Value {
    let mut full = serde_json::to_value(settings).unwrap_or_default();
    if let Some(m) = full.as_object_mut() {
        m.remove("threads");
    }
    let name = match kind {
        ControllerKind::Mppi => "mppi",
        ControllerKind::Dial => "dial",
    };
    let own = match kind {
        ControllerKind::Mppi => serde_json::to_value(&settings.mppi),
        ControllerKind::Dial => serde_json::to_value(&settings.dial),
    }
    .unwrap_or_default();
    serde_json::json!({"name": name, "settings": own, "steps": settings.episode.steps, "plan": settings.plan,
        "full": full})
}

/// The controller, settings (with `threads`) and objective a stored row is evaluated with.
pub fn job_of(
    row: &Evaluation,
    threads: usize,
) -> Result<(ControllerKind, Settings, Objective), String> {
    let kind = match row.controller["name"].as_str() {
        Some("mppi") => ControllerKind::Mppi,
        Some("dial") => ControllerKind::Dial,
        other => return Err(format!("unknown controller {other:?}")),
    };
    let mut full = row.controller["full"].clone();
    if let Some(m) = full.as_object_mut() {
        m.insert("threads".into(), threads.max(1).into());
    }
    let settings: Settings =
        serde_json::from_value(full).map_err(|e| format!("stored settings: {e}"))?;
    let objective = Objective::from_name(&row.objective)?;
    Ok((kind, settings, objective))
}

/// Evaluates a claimed row with `threads` rollout threads while a heartbeat keeps `lease` alive, and stores the
/// result if the lease still holds. Returns whether it was stored.
pub fn run_leased(
    store: &Store,
    lease: &Lease,
    row: &Evaluation,
    threads: usize,
) -> Result<bool, PipelineError> {
    let mut done = row.clone();
    let journal = StoreJournal::of(store, row);
    match (crate::run::try_design_from_row(row), job_of(row, threads)) {
        (Ok(design), Ok((kind, settings, objective))) => {
            let stop = AtomicBool::new(false);
            let out = std::thread::scope(|s| {
                s.spawn(|| heartbeat(store, lease, &stop));
                let out = pipeline::evaluate_design(
                    &design,
                    &row.objects,
                    &row.seeds,
                    kind,
                    &settings,
                    objective,
                    &journal,
                );
                stop.store(true, Ordering::Relaxed);
                out
            });
            pipeline::apply_outcome(&mut done, out);
        }
        // A row that cannot be evaluated is recorded as failed, with the reason, rather than retried forever.
        (Err(e), _) => fail(&mut done, format!("stored design: {e}")),
        (_, Err(e)) => fail(&mut done, e),
    }
    let stored = store.complete_leased(lease, &done)?;
    if stored {
        journal.clear();
    }
    Ok(stored)
}

/// An evaluation's progress kept in the store's meta table under its row's key, so that whoever claims the row
/// next (this process after a restart, or another worker) goes on from it. The progress is tagged with the row's
/// design, pairs, controller and objective, and taken up only by the same evaluation.
struct StoreJournal<'a> {
    store: &'a Store,
    key: String,
    tag: serde_json::Value,
    written: std::cell::Cell<bool>,
}

impl<'a> StoreJournal<'a> {
    fn of(store: &'a Store, row: &Evaluation) -> StoreJournal<'a> {
        StoreJournal {
            store,
            key: Store::checkpoint_key(&row.search, row.step),
            tag: serde_json::json!({
                "design": row.design,
                "objects": row.objects,
                "seeds": row.seeds,
                "controller": row.controller,
                "objective": row.objective,
            }),
            written: std::cell::Cell::new(false),
        }
    }

    /// Forgets the progress once the result is stored (a finished row is never evaluated again).
    fn clear(&self) {
        if self.written.get()
            && let Err(e) = self.store.set_meta(&self.key, &serde_json::Value::Null)
        {
            tracing::warn!("cannot clear the checkpoint {}: {e}", self.key);
        }
    }
}

impl Journal for StoreJournal<'_> {
    fn progress(&self) -> Option<EvaluationCheckpoint> {
        let value = self.store.meta(&self.key).ok()??;
        // Something is kept under the key, so it is to be cleared at the end whatever this run writes.
        self.written.set(true);
        let kept: EvaluationCheckpoint = serde_json::from_value(value).ok()?;
        (kept.request == self.tag).then_some(kept)
    }

    fn keep(&self, progress: &EvaluationCheckpoint) {
        let tagged = EvaluationCheckpoint {
            request: self.tag.clone(),
            ..progress.clone()
        };
        match serde_json::to_value(&tagged) {
            // A checkpoint that cannot be written costs only the work since the last one, should this run die.
            Ok(v) => match self.store.set_meta(&self.key, &v) {
                Ok(()) => self.written.set(true),
                Err(e) => tracing::warn!("cannot write the checkpoint {}: {e}", self.key),
            },
            Err(e) => tracing::warn!("cannot encode the checkpoint {}: {e}", self.key),
        }
    }

    fn every_s(&self) -> f64 {
        self.store.checkpoint_every()
    }
}

fn fail(row: &mut Evaluation, error: String) {
    row.status = EvalStatus::Failed;
    row.error = Some(error);
}

/// Extends `lease` every third of its length until `stop`; gives up once the lease is lost.
fn heartbeat(store: &Store, lease: &Lease, stop: &AtomicBool) {
    let every = Duration::from_secs_f64((lease.seconds / 3.0).max(0.05));
    let mut last = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
        if last.elapsed() < every {
            continue;
        }
        last = Instant::now();
        match store.heartbeat(lease) {
            Ok(true) => {}
            Ok(false) => {
                tracing::warn!("lease of evaluation {} lost", lease.id);
                return;
            }
            // The store could not be reached for its whole patience: the lease will expire; nothing to do.
            Err(e) => tracing::warn!("heartbeat: {e}"),
        }
    }
}

/// Claims and evaluates pending rows one at a time until the study is done (or `max_evaluations`).
pub fn run(store: &Store, opts: &WorkerOptions) -> Result<WorkerReport, PipelineError> {
    let mut report = WorkerReport::default();
    loop {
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
                if run_leased(store, &lease, &row, opts.threads)? {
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
pub fn bench_round_trip(store: &Store, n: usize) -> Result<Vec<f64>, PipelineError> {
    store.pin_config("store round-trip benchmark")?;
    for step in 0..n as i64 {
        store.insert_pending(&Evaluation {
            search: "bench".into(),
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
            return Err(PipelineError::Io("benchmark row refused".into()));
        }
        times.push(began.elapsed().as_secs_f64());
    }
    store.set_finished(true)?;
    Ok(times)
}
