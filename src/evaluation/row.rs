//! Evaluating a stored row under a lease: what the coordinator does for its own rows and `dexco worker` for
//! anyone's.
//!
//! A stored row carries everything needed to evaluate it (design, objects, seeds, controller with its full
//! settings, objective), so an evaluator needs nothing but the store. While an evaluation runs, a heartbeat
//! thread extends its lease every third of the lease's length; the result is written only while the lease holds.

use super::files::EvaluationCheckpoint;
use super::job::{Job, Outcome};
use super::observer::Observer;
use super::{Cancel, EvaluationError};
use crate::metrics::{EpisodeCheckpoint, EpisodeResult};
use crate::run::Objective;
use crate::settings::{ControllerKind, Settings};
use crate::store::{Evaluation, Lease, Store};
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How often an evaluation under way keeps its progress in the store, by default (s): a kill loses at most this
/// much of an evaluation's work, and a checkpoint costs one small write.
pub const CHECKPOINT_EVERY_S: f64 = 30.0;

/// The controller, settings (with `threads`) and objective a stored row is evaluated with.
pub fn job_of(row: &Evaluation, threads: usize) -> (ControllerKind, Settings, Objective) {
    let mut settings = row.controller.settings.clone();
    settings.threads = threads.max(1);
    (row.controller.kind, settings, row.objective)
}

/// Copies an outcome into a row's result fields.
pub fn apply_outcome(row: &mut Evaluation, out: Outcome) {
    row.status = out.status.into();
    row.score = out.score;
    row.score_se = out.score_se;
    (row.return_mean, row.return_se) = out.return_;
    (row.rotation_mean, row.rotation_se) = out.rotation;
    row.pair_values = Some(out.pair_values);
    row.metrics = serde_json::to_value(&out.summary).ok();
    row.episodes = serde_json::to_value(&out.episodes).ok();
    row.wall_s = Some(out.wall_s);
    row.error = out.error;
}

/// Evaluates a claimed row with `threads` rollout threads while a heartbeat keeps `lease` alive, keeping its
/// progress in the store at most every `checkpoint_every_s` seconds, and stores the result if the lease still
/// holds. Returns whether it was stored; once the heartbeat finds the lease lost (the row is someone else's now),
/// the evaluation stops at its next control step and returns false. When `cancel` is set before the evaluation ends, it keeps a checkpoint
/// at its next control step, stores no result, gives its lease up (the row is free to claim at once) and
/// returns [`EvaluationError::Cancelled`].
pub fn run_leased(
    store: &Store,
    lease: &Lease,
    row: &Evaluation,
    hand: &std::sync::Arc<crate::hands::HandSpec>,
    threads: usize,
    checkpoint_every_s: f64,
    cancel: &Cancel,
) -> Result<bool, EvaluationError> {
    let mut done = row.clone();
    let lost = AtomicBool::new(false);
    let mut journal = StoreJournal::of(store, row, checkpoint_every_s, cancel, &lost);
    // The store read the design (a row whose design is not one does not read back).
    let (controller, settings, objective) = job_of(row, threads);
    let stop = AtomicBool::new(false);
    let out = std::thread::scope(|s| {
        s.spawn(|| heartbeat(store, lease, &stop, &lost));
        let out = Job {
            hand,
            design: &row.design,
            objects: &row.objects,
            seeds: &row.seeds,
            controller,
            settings: &settings,
            objective,
        }
        .run(&mut journal);
        stop.store(true, Ordering::Relaxed);
        out
    });
    if journal.lease_lost() {
        return Ok(false);
    }
    if journal.stopped {
        store.release(lease)?;
        return Err(EvaluationError::Cancelled);
    }
    apply_outcome(&mut done, out);
    let stored = store.complete_leased(lease, &done)?;
    if stored {
        journal.clear();
    }
    Ok(stored)
}

/// An evaluation's progress kept in the store's meta table under its row's key, so that whoever claims the row
/// next (this process after a restart, or another worker) goes on from it. The progress is tagged with the row's
/// design, pairs, controller and objective, and taken up only by the same evaluation. A checkpoint is written
/// at most every `every_s` seconds of an episode, and after an episode once the evaluation has
/// run that long; and at once when `cancel` is set, which then stops the evaluation.
struct StoreJournal<'a> {
    store: &'a Store,
    cancel: &'a Cancel,
    /// Set by the heartbeat when the lease is lost: the result would be refused, and the progress is the new
    /// holder's to keep.
    lost: &'a AtomicBool,
    /// Stopped by `cancel`, its progress kept: the outcome is not a result.
    stopped: bool,
    key: String,
    tag: serde_json::Value,
    written: bool,
    every_s: f64,
    began: Instant,
    last: Instant,
}

impl<'a> StoreJournal<'a> {
    fn of(
        store: &'a Store,
        row: &Evaluation,
        every_s: f64,
        cancel: &'a Cancel,
        lost: &'a AtomicBool,
    ) -> StoreJournal<'a> {
        StoreJournal {
            store,
            cancel,
            lost,
            stopped: false,
            key: row.search.checkpoint_key(row.step),
            tag: serde_json::json!({
                "design": row.design,
                "objects": row.objects,
                "seeds": row.seeds,
                "controller": row.controller,
                "objective": row.objective,
            }),
            written: false,
            every_s: every_s.max(0.0),
            began: Instant::now(),
            last: Instant::now(),
        }
    }

    /// Keeps `done` and `current` in place of what was kept before.
    fn keep(&mut self, done: &[EpisodeResult], current: Option<EpisodeCheckpoint>) {
        let tagged = EvaluationCheckpoint {
            request: self.tag.clone(),
            done: done.to_vec(),
            current,
        };
        match serde_json::to_value(&tagged) {
            // A checkpoint that cannot be written costs only the work since the last one, should this run die.
            Ok(v) => match self.store.set_meta(&self.key, &v) {
                Ok(()) => self.written = true,
                Err(e) => tracing::warn!("cannot write the checkpoint {}: {e}", self.key),
            },
            Err(e) => tracing::warn!("cannot encode the checkpoint {}: {e}", self.key),
        }
    }

    /// Whether the heartbeat found the lease lost.
    fn lease_lost(&self) -> bool {
        self.lost.load(Ordering::Relaxed)
    }

    /// Whether the evaluation goes no further: stopped by the cancel, or its lease lost.
    fn halted(&self) -> bool {
        self.stopped || self.lease_lost()
    }

    /// Forgets the progress once the result is stored (a finished row is never evaluated again).
    fn clear(&self) {
        if self.written
            && let Err(e) = self.store.set_meta(&self.key, &serde_json::Value::Null)
        {
            tracing::warn!("cannot clear the checkpoint {}: {e}", self.key);
        }
    }
}

impl Observer for StoreJournal<'_> {
    fn load(&mut self) -> Option<EvaluationCheckpoint> {
        let text = self.store.meta_text(&self.key).ok()??;
        // Something is kept under the key, so it is to be cleared at the end whatever this run writes.
        self.written = true;
        // A checkpoint that does not read is progress lost, not a fault: the evaluation starts from its first
        // episode.
        let kept: EvaluationCheckpoint = serde_json::from_str(&text).ok()?;
        (kept.request == self.tag).then_some(kept)
    }

    fn episode(&mut self, _index: usize, _object: &str, _seed: u64, _from_step: usize) {
        self.last = Instant::now();
    }

    fn step(&mut self, _steps: usize, _u: &[f64], _sim: &crate::sim::Sim) -> ControlFlow<()> {
        // The checkpoint of the step before was kept when the cancel was seen: this one is not a result.
        if self.halted() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }

    fn checkpoint(&mut self, done: &[EpisodeResult], current: &dyn Fn() -> EpisodeCheckpoint) {
        if self.halted() {
            return;
        }
        if self.cancel.is_cancelled() {
            self.keep(done, Some(current()));
            self.stopped = true;
            return;
        }
        if self.last.elapsed().as_secs_f64() >= self.every_s {
            self.keep(done, Some(current()));
            self.last = Instant::now();
        }
    }

    fn finished(&mut self, done: &[EpisodeResult]) -> ControlFlow<()> {
        // An episode stopped by the cancel is not among the finished ones: the checkpoint before it stands.
        if self.halted() {
            return ControlFlow::Break(());
        }
        if self.cancel.is_cancelled() {
            self.keep(done, None);
            self.stopped = true;
            return ControlFlow::Break(());
        }
        if self.began.elapsed().as_secs_f64() >= self.every_s {
            self.keep(done, None);
        }
        ControlFlow::Continue(())
    }
}

/// Extends `lease` every third of its length until `stop`; once the lease is lost, sets `lost` and gives up.
fn heartbeat(store: &Store, lease: &Lease, stop: &AtomicBool, lost: &AtomicBool) {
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
                tracing::warn!("lease of evaluation {} lost; stopping it", lease.id);
                lost.store(true, Ordering::Relaxed);
                return;
            }
            // The store could not be reached for its whole patience: the lease will expire; nothing to do.
            Err(e) => tracing::warn!("heartbeat: {e}"),
        }
    }
}
