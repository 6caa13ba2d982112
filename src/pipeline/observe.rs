//! What a run tells its caller as it goes: each stage's progress and the lines of its account. The command line
//! prints them (a bar per stage on a terminal, lines off one); Python hands them to its callbacks.

use super::Objective;
use crate::evaluation::Cancel;
use crate::store::{Evaluation, Store};
use std::collections::HashSet;
use std::sync::Mutex;

/// Where a stage has got to.
#[derive(Debug, Clone, PartialEq)]
pub struct StageProgress {
    /// The stage: `stage 1`, `stage 2`, `grid`, `fingers`, `stage 3`.
    pub stage: &'static str,
    /// Evaluations of the stage done, of `total`.
    pub done: usize,
    pub total: usize,
    /// Of `done`, those the store held done when the stage began (a resumed run's): they cost no time now.
    pub taken_up: usize,
    /// The best score of the stage so far, by the run's objective (`objective`).
    pub best: Option<f64>,
    pub objective: Objective,
}

impl StageProgress {
    /// The text beside the count: the best score so far (empty before the first score).
    pub fn message(&self) -> String {
        self.best
            .map(|b| format!("best {} {b:.2}", self.objective.name()))
            .unwrap_or_default()
    }
}

/// Watches a codesign run. Every method does nothing by default. The pipeline calls it from one thread at a
/// time (its own threads take turns), so an observer needs no locking of its own, only to be `Send`.
pub trait RunObserver: Send {
    /// A stage of `total` evaluations begins (before any is looked up in the store).
    fn stage_began(&mut self, stage: &'static str, total: usize) {
        let _ = (stage, total);
    }
    /// One more evaluation of a stage is done (or was found done in the store).
    fn progress(&mut self, progress: &StageProgress) {
        let _ = progress;
    }
    /// A stage's evaluations are all done; its account lines follow.
    fn stage_done(&mut self, stage: &'static str) {
        let _ = stage;
    }
    /// A line of the run's account: a stage's verdicts, a race's looks, the choice, stage 3's comparisons,
    /// warnings, where the outputs are.
    fn line(&mut self, line: &str) {
        let _ = line;
    }
}

/// An observer that is told nothing.
pub struct Silent;

impl RunObserver for Silent {}

/// The observer and the cancel flag as the stages share them across their threads.
pub(super) struct Watch<'a> {
    observer: Mutex<&'a mut dyn RunObserver>,
    pub cancel: &'a Cancel,
}

impl<'a> Watch<'a> {
    pub fn new(observer: &'a mut dyn RunObserver, cancel: &'a Cancel) -> Watch<'a> {
        Watch {
            observer: Mutex::new(observer),
            cancel,
        }
    }

    /// Tells the observer `f`, one thread at a time.
    fn tell(&self, f: impl FnOnce(&mut dyn RunObserver)) {
        let mut o = self.observer.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut **o);
    }

    /// A line of the account.
    pub fn line(&self, line: impl AsRef<str>) {
        self.tell(|o| o.line(line.as_ref()));
    }
}

/// A stage's progress as its rows come in, told to the run's observer.
pub(super) struct Progress<'w, 'a> {
    watch: &'w Watch<'a>,
    /// The rows the store held done when the stage began.
    done_before: HashSet<i64>,
    state: Mutex<StageProgress>,
}

impl<'w, 'a> Progress<'w, 'a> {
    /// Stage `stage` of `total` evaluations, on the rows `store` holds now.
    pub fn new(
        watch: &'w Watch<'a>,
        store: &Store,
        stage: &'static str,
        total: usize,
        objective: Objective,
    ) -> Result<Progress<'w, 'a>, crate::store::StoreError> {
        let done_before = store
            .all_light()?
            .into_iter()
            .filter(|r| r.status.is_done())
            .map(|r| r.id)
            .collect();
        watch.tell(|o| o.stage_began(stage, total));
        Ok(Progress {
            watch,
            done_before,
            state: Mutex::new(StageProgress {
                stage,
                done: 0,
                total,
                taken_up: 0,
                best: None,
                objective,
            }),
        })
    }

    /// Row `row` of the stage is done.
    pub fn tick(&self, row: &Evaluation) {
        // Told under the stage's lock, so that the observer sees the counts in order.
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.done += 1;
        if self.done_before.contains(&row.id) {
            s.taken_up += 1;
        }
        if let Some(score) = row.score {
            s.best = Some(s.best.map_or(score, |b| b.max(score)));
        }
        self.watch.tell(|o| o.progress(&s));
    }

    /// The stage is done.
    pub fn finish(self) {
        let stage = self.state.lock().unwrap_or_else(|e| e.into_inner()).stage;
        self.watch.tell(|o| o.stage_done(stage));
    }
}
