//! The run store: every evaluation of a study and its resolved config, on one of two back ends with the same
//! schema — an embedded SQLite file per run directory (the default, for one machine) or a PostgreSQL server
//! (`--store postgresql://…`, for workers on many machines; SQLite's locking is unsafe over NFS).
//!
//! The store owns the search loop (ask/tell): before an evaluation runs, its design is written as a `pending`
//! row. Whoever evaluates it first *claims* it: the row becomes `running` with a lease (a random token and an
//! expiry on the database's clock) that a heartbeat keeps alive. The result is written, with its metrics, in one
//! statement that succeeds only while the token still holds; a worker that lost its lease (killed, stopped,
//! partitioned) has its late result refused, and once the lease has expired another worker claims the row again.
//! So no evaluation is lost, and none is recorded twice. A run killed at any moment and started again finds its
//! completed rows and re-runs only the unfinished ones.
//!
//! [`Store`] is the facade the rest of dexco uses; underneath, `storage` is the interface a back end implements
//! (its row operations written once, in the SQL both back ends share), `rows` lists the columns and maps a row
//! to and from an [`Evaluation`], and `sqlite` and `postgres` are the back ends.

mod postgres;
mod rows;
mod sqlite;
mod storage;

use crate::design::Design;
use crate::protocol::{ControllerJob, Objective, ProtocolError, SearchId};
pub use rows::SCHEMA_VERSION;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use storage::{Changes, Rows, Storage};

/// Errors of the store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("run store {path}: {source}")]
    Sqlite {
        path: String,
        source: rusqlite::Error,
    },
    #[error("run store {path}: {}", postgres::reason(.source))]
    Postgres {
        path: String,
        source: ::postgres::Error,
    },
    /// The server refused the store for good (authentication, an unknown database or role, a bad URL): retrying
    /// cannot help, and the user can fix it.
    #[error("run store {path}: {reason}")]
    Refused { path: String, reason: String },
    #[error("run store {path}: {problem}")]
    Mismatch { path: String, problem: String },
    /// A store of another schema version ([`SCHEMA_VERSION`]) than this dexco's.
    #[error(
        "run store {path}: schema version {found}, this dexco reads version {SCHEMA_VERSION}; {advice}"
    )]
    Version {
        path: String,
        found: String,
        advice: &'static str,
    },
    /// The file is not a dexco run store: not SQLite, damaged, or another program's database.
    #[error("{path} is not a dexco run store ({problem}); use another --out directory")]
    NotAStore { path: String, problem: String },
    /// A stored row whose search, design, controller, objective or pair values this dexco cannot read.
    #[error("run store {path}: {row}")]
    Row { path: String, row: Box<CorruptRow> },
    /// A stored document (meta `key`) that is there but does not read as what dexco stores under the key.
    #[error("run store {path}: the stored `{key}` cannot be read ({problem})")]
    Meta {
        path: String,
        key: String,
        problem: String,
    },
}

/// A stored row that does not read back: where it is, as stored, and why. Boxed in [`StoreError`], which it
/// would otherwise make large.
#[derive(Debug, thiserror::Error)]
#[error(
    "corrupt row: {}search {search}, step {step} (evaluation {id}): {problem}",
    if study.is_empty() { String::new() } else { format!("study {study}, ") }
)]
pub struct CorruptRow {
    pub id: i64,
    /// Its study (empty in a SQLite run directory, which holds one study).
    pub study: String,
    /// The search column's text (itself perhaps what does not read).
    pub search: String,
    pub step: i64,
    pub problem: RowError,
}

/// Why a stored row's typed columns do not read back.
#[derive(Debug, thiserror::Error)]
pub enum RowError {
    #[error(transparent)]
    Name(#[from] ProtocolError),
    #[error("stored controller: {0}")]
    Controller(#[from] serde_json::Error),
    /// The design column is not a JSON map of names to numbers.
    #[error("stored design: not a map of parameter names to numbers ({0})")]
    DesignText(serde_json::Error),
    /// The design column's map is not a valid design.
    #[error("stored design: {0}")]
    Design(#[from] crate::design::DesignError),
    /// The pair values column is not a list of per-pair values.
    #[error("stored pair values: {0}")]
    PairValues(serde_json::Error),
}

impl StoreError {
    /// Whether the error is the user's to fix (a wrong directory), rather than a failure of the machine.
    pub fn is_input(&self) -> bool {
        !matches!(
            self,
            StoreError::Sqlite { .. } | StoreError::Postgres { .. }
        )
    }
}

/// The status of an evaluation, as stored in the `status` column (lower-case text in both back ends).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EvalStatus {
    /// Chosen, not yet claimed (or claimed by a process whose lease expired).
    #[default]
    Pending,
    /// Claimed by a process that holds its lease.
    Running,
    Ok,
    Failed,
    Diverged,
}

impl EvalStatus {
    /// Every status.
    pub const ALL: [EvalStatus; 5] = [
        EvalStatus::Pending,
        EvalStatus::Running,
        EvalStatus::Ok,
        EvalStatus::Failed,
        EvalStatus::Diverged,
    ];

    /// The stored text.
    pub fn as_str(self) -> &'static str {
        match self {
            EvalStatus::Pending => "pending",
            EvalStatus::Running => "running",
            EvalStatus::Ok => "ok",
            EvalStatus::Failed => "failed",
            EvalStatus::Diverged => "diverged",
        }
    }

    /// The status a stored text names.
    pub fn parse(s: &str) -> Option<EvalStatus> {
        EvalStatus::ALL.into_iter().find(|v| v.as_str() == s)
    }

    /// Whether the evaluation has its result (ok, failed or diverged).
    pub fn is_done(self) -> bool {
        !matches!(self, EvalStatus::Pending | EvalStatus::Running)
    }
}

impl From<crate::metrics::Status> for EvalStatus {
    fn from(s: crate::metrics::Status) -> EvalStatus {
        match s {
            crate::metrics::Status::Ok => EvalStatus::Ok,
            crate::metrics::Status::Failed => EvalStatus::Failed,
            crate::metrics::Status::Diverged => EvalStatus::Diverged,
        }
    }
}

impl std::fmt::Display for EvalStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One evaluation as stored. `Default` is an empty row: a pending one sets what identifies it and leaves the
/// outcome fields `None`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Evaluation {
    pub id: i64,
    /// Which search it belongs to (stored as its text: `stage1/kp`, `stage2`, `stage3/best/dial`, …).
    pub search: SearchId,
    /// Index within the search.
    pub step: i64,
    pub stage: i64,
    /// The full design, stored as its `name → value` map ([`Design::to_map`]); a stored empty map is the
    /// baseline hand.
    pub design: Design,
    /// The optimizer's coordinates of this design.
    pub x: Vec<f64>,
    pub seeds: Vec<u64>,
    pub objects: Vec<String>,
    /// The controller and everything an evaluator needs to run it.
    pub controller: ControllerJob,
    pub status: EvalStatus,
    /// The objective this row was scored by.
    pub objective: Objective,
    /// The score the search maximises: the objective's mean over the row's (object, seed) pairs (none for a
    /// failed or diverged design; the search gives it a penalty).
    pub score: Option<f64>,
    /// Standard error of `score` over the pairs (none for fewer than two pairs).
    pub score_se: Option<f64>,
    /// Mean and standard error of the episode return over the pairs.
    pub return_mean: Option<f64>,
    pub return_se: Option<f64>,
    /// Mean and standard error of the rotation score (rad; see `evaluation::rotation_score`) over the pairs.
    pub rotation_mean: Option<f64>,
    pub rotation_se: Option<f64>,
    /// Per pair, in the order of `objects` × `seeds` (none until the row is done, and in a light read).
    pub pair_values: Option<Vec<PairValue>>,
    pub metrics: Option<serde_json::Value>,
    pub episodes: Option<serde_json::Value>,
    pub wall_s: Option<f64>,
    pub error: Option<String>,
    pub finished_at: Option<String>,
    /// How many times the row was claimed (1 for a row evaluated once; more when a lease expired).
    pub attempts: i64,
    /// Who holds or last held the row's lease (`host:pid`).
    pub worker: Option<String>,
    /// What the proposal of this design was based on, when it was proposed while others were in flight.
    pub proposal: Option<serde_json::Value>,
}

/// One (object, seed) pair's values in a stored evaluation.
///
/// The fields are declared in the alphabetical order of their keys: the order of the stored rows' JSON, which
/// was written from a sorted map before this type existed, and serde writes a struct's fields in declaration
/// order. So a row read and written again keeps its text.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairValue {
    pub object: String,
    /// The episode's return (none when it is not finite).
    #[serde(rename = "return")]
    pub return_: Option<f64>,
    /// The episode's rotation score, rad (see `evaluation::rotation_score`; none when it is not finite).
    pub rotation: Option<f64>,
    pub seed: u64,
    pub status: EvalStatus,
}

impl PairValue {
    /// The pair's value in the metric the score is named by: its rotation score when `rotation`, else its return.
    pub fn metric(&self, rotation: bool) -> Option<f64> {
        if rotation {
            self.rotation
        } else {
            self.return_
        }
    }
}

/// A claim on one evaluation: valid while `token` is the row's and its expiry has not passed.
#[derive(Debug, Clone, PartialEq)]
pub struct Lease {
    pub id: i64,
    pub token: String,
    /// The lease's length; a heartbeat extends it by this much.
    pub seconds: f64,
}

/// The store of one study: the row operations of its back end (SQLite or PostgreSQL), and the count of changes
/// this process has seen to the study.
pub struct Store {
    storage: Box<dyn Storage>,
    /// The study the store reads and writes (`""` for a SQLite run directory, which holds one study).
    study: String,
    changes: Arc<Changes>,
}

/// `host:pid`, to say who holds a lease.
pub fn worker_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "host".into());
    format!("{host}:{}", std::process::id())
}

/// A fresh lease token: unguessable enough that two claims never share one.
fn token() -> String {
    use rand::Rng;
    let mut rng = rand::rng();
    format!("{:016x}{:016x}", rng.random::<u64>(), rng.random::<u64>())
}

impl Store {
    fn over(storage: Box<dyn Storage>, study: &str) -> Store {
        Store {
            storage,
            study: study.into(),
            changes: Arc::default(),
        }
    }

    /// Opens (creating if needed) `runs.sqlite` in `dir`: the embedded store of a one-machine run.
    pub fn open(dir: &Path) -> Result<Store, StoreError> {
        Ok(Store::over(Box::new(sqlite::Sqlite::open(dir)?), ""))
    }

    /// Connects to a PostgreSQL store (`postgresql://user@host:port/db`), creating the tables if needed, for the
    /// study `study`. `patience` is how long an operation keeps reconnecting while the server is away.
    pub fn connect(url: &str, study: &str, patience: Duration) -> Result<Store, StoreError> {
        Ok(Store::over(
            Box::new(postgres::Postgres::connect(url, patience)?),
            study,
        ))
    }

    /// The count of changes seen so far, to pass to [`Store::wait_for_change`] after looking at the store. On
    /// PostgreSQL the first call starts a thread that listens for other processes' changes.
    pub fn changes_seen(&self) -> u64 {
        self.storage.listen(&self.study, &self.changes);
        self.changes.now()
    }

    /// Waits until something changed since [`Store::changes_seen`] returned `seen` — a row written or completed
    /// (by any process, on PostgreSQL), the study finished, [`Store::wake`] called — or `timeout` passed. The
    /// timeout is the fallback for what sends no notice: a lease that expires.
    pub fn wait_for_change(&self, seen: u64, timeout: Duration) {
        self.changes.wait(seen, timeout);
    }

    /// Counts a change of this process's own that the store does not see (an evaluation slot freed), so that a
    /// thread in [`Store::wait_for_change`] looks again.
    pub fn wake(&self) {
        self.changes.bump();
    }

    /// Counts a change here and announces it to the other processes of a shared store.
    fn announce(&self) {
        self.changes.bump();
        self.storage.notify(&self.study);
    }

    /// Whether the store is shared by processes (PostgreSQL) rather than owned by one (SQLite).
    pub fn is_shared(&self) -> bool {
        self.storage.is_shared()
    }

    /// The study this store reads and writes.
    pub fn study(&self) -> &str {
        &self.study
    }

    fn mismatch(&self, problem: String) -> StoreError {
        StoreError::Mismatch {
            path: self.storage.path().into(),
            problem,
        }
    }

    /// Stores the resolved config the first time; afterwards checks that a resumed run uses the same one.
    pub fn pin_config(&self, config_toml: &str) -> Result<(), StoreError> {
        if self
            .storage
            .insert_meta(&self.study, "config", config_toml)?
            || self.config()?.as_deref() == Some(config_toml)
        {
            return Ok(());
        }
        Err(self.mismatch(if self.study.is_empty() {
            "this run directory holds a run of another config; use a new --out directory".into()
        } else {
            format!(
                "study '{}' is a run of another config; use another --study name",
                self.study
            )
        }))
    }

    /// Replaces the pinned config (a run whose config changed where only later stages read it, which are then
    /// run again: `--redo-dial-check`).
    pub fn repin_config(&self, config_toml: &str) -> Result<(), StoreError> {
        self.storage.set_meta(&self.study, "config", config_toml)
    }

    /// Deletes search `search`: its rows, its evaluations' checkpoints and its stored dimensions; the number
    /// of rows deleted.
    pub fn delete_search(&self, search: SearchId) -> Result<usize, StoreError> {
        let n = self.storage.delete_search(
            &self.study,
            &search.to_string(),
            &search.checkpoint_prefix(),
        )?;
        self.storage
            .delete_meta(&self.study, &search.dimensions_key())?;
        self.announce();
        Ok(n)
    }

    /// Stores a named JSON document (e.g. the stage-1 results), replacing an older one.
    pub fn set_meta(&self, key: &str, value: &serde_json::Value) -> Result<(), StoreError> {
        self.storage.set_meta(&self.study, key, &value.to_string())
    }

    /// A named JSON document, if stored: `None` when absent, an error naming the key when the stored text is
    /// not JSON (never taken as absent).
    pub fn meta(&self, key: &str) -> Result<Option<serde_json::Value>, StoreError> {
        self.meta_as(key)
    }

    /// A named document as the type dexco stores under `key`, if stored: `None` when absent, an error naming
    /// the key when the stored text does not read as that type.
    pub fn meta_as<T: serde::de::DeserializeOwned>(
        &self,
        key: &str,
    ) -> Result<Option<T>, StoreError> {
        self.storage
            .meta(&self.study, key)?
            .map(|t| {
                serde_json::from_str(&t).map_err(|e| StoreError::Meta {
                    path: self.storage.path().into(),
                    key: key.into(),
                    problem: e.to_string(),
                })
            })
            .transpose()
    }

    /// A named document's text as stored, for a reader that parses it itself (the config version).
    pub fn meta_text(&self, key: &str) -> Result<Option<String>, StoreError> {
        self.storage.meta(&self.study, key)
    }

    /// The stored config, if any.
    pub fn config(&self) -> Result<Option<String>, StoreError> {
        self.storage.meta(&self.study, "config")
    }

    /// A study of the whole store (whichever study this store reads) that has `key` in its meta, if any.
    pub fn any_study_with(&self, key: &str) -> Result<Option<String>, StoreError> {
        self.storage.study_with(key)
    }

    /// Marks the study finished (or not): workers of a finished study exit.
    pub fn set_finished(&self, finished: bool) -> Result<(), StoreError> {
        self.set_meta("finished", &serde_json::Value::Bool(finished))?;
        self.announce();
        Ok(())
    }

    /// Whether there is nothing left to wait for: the store's study is finished — or, for a store opened without
    /// a study, every study in it is (and there is at least one).
    pub fn finished(&self) -> Result<bool, StoreError> {
        if !self.study.is_empty() || !self.is_shared() {
            return Ok(self.meta("finished")? == Some(serde_json::Value::Bool(true)));
        }
        self.storage.every_study_finished()
    }

    /// The evaluation at (`search`, `step`), if stored.
    pub fn get(&self, search: SearchId, step: i64) -> Result<Option<Evaluation>, StoreError> {
        let name = search.to_string();
        Ok(self
            .storage
            .select(&self.study, Rows::Step(&name, step), false)?
            .pop())
    }

    /// Every evaluation of a search, by step.
    pub fn search(&self, search: SearchId) -> Result<Vec<Evaluation>, StoreError> {
        let name = search.to_string();
        self.storage.select(&self.study, Rows::Search(&name), false)
    }

    /// Every evaluation of a search, by step, without the large fields (`metrics`, `episodes`, `pair_values`
    /// and `proposal` are `None`): what a proposal reads, which at thousands of rows would otherwise be megabytes
    /// of per-episode JSON each time.
    pub fn search_light(&self, search: SearchId) -> Result<Vec<Evaluation>, StoreError> {
        let name = search.to_string();
        self.storage.select(&self.study, Rows::Search(&name), true)
    }

    /// Every evaluation, by id.
    pub fn all(&self) -> Result<Vec<Evaluation>, StoreError> {
        self.storage.select(&self.study, Rows::All, false)
    }

    /// Every evaluation, by id, without the large fields (as [`Store::search_light`]).
    pub fn all_light(&self) -> Result<Vec<Evaluation>, StoreError> {
        self.storage.select(&self.study, Rows::All, true)
    }

    /// Writes a pending evaluation (the design chosen, not yet run). An existing row is left as it is.
    pub fn insert_pending(&self, e: &Evaluation) -> Result<(), StoreError> {
        if self.storage.insert_pending(&self.study, e)? {
            self.announce();
        }
        Ok(())
    }

    /// Claims evaluation `id` for `seconds` if nobody holds it: it is pending, or running on an expired lease. In
    /// a SQLite store (one process) a running row is an interrupted run's and is claimed whatever its lease.
    pub fn claim(&self, id: i64, seconds: f64) -> Result<Option<Lease>, StoreError> {
        let lease = Lease {
            id,
            token: token(),
            seconds,
        };
        Ok(self.storage.claim(&lease, &worker_name())?.then_some(lease))
    }

    /// Claims the oldest evaluation nobody holds — of the store's study, or of any study when the store was
    /// opened without one — for `seconds`. One statement on one table: the row is locked by `FOR UPDATE SKIP
    /// LOCKED`, so concurrent claimers each get a different row and none waits for another.
    pub fn claim_next(&self, seconds: f64) -> Result<Option<(Evaluation, Lease)>, StoreError> {
        let tok = token();
        let row = self
            .storage
            .claim_next(&self.study, &tok, seconds, &worker_name())?;
        Ok(row.map(|r| {
            let lease = Lease {
                id: r.id,
                token: tok,
                seconds,
            };
            (r, lease)
        }))
    }

    /// Extends a lease by its length; false when it no longer holds (another process took the row, or it
    /// expired first).
    pub fn heartbeat(&self, lease: &Lease) -> Result<bool, StoreError> {
        self.storage.heartbeat(lease)
    }

    /// Gives `lease` up without a result (the evaluation was cancelled): the row is pending again, and this
    /// process or a worker may claim it at once.
    pub fn release(&self, lease: &Lease) -> Result<(), StoreError> {
        self.storage.release(lease)?;
        self.announce();
        Ok(())
    }

    /// Records the result of a claimed evaluation, in one statement that succeeds only while `lease` holds.
    /// Returns false when the result was refused (the lease was lost: the row is someone else's now).
    pub fn complete_leased(&self, lease: &Lease, e: &Evaluation) -> Result<bool, StoreError> {
        let stored = self.storage.complete_leased(lease, e)?;
        if stored {
            self.announce();
        }
        Ok(stored)
    }

    /// Records the result of an evaluation that is not done yet, without a lease (one-process use: tests and
    /// tools). An error when the row is already done.
    pub fn complete(&self, e: &Evaluation) -> Result<(), StoreError> {
        let row = self.get(e.search, e.step)?;
        let lease = match row {
            Some(r) if !r.status.is_done() => self.claim_any_holder(r.id)?,
            _ => None,
        };
        match lease {
            Some(l) if self.complete_leased(&l, e)? => Ok(()),
            _ => Err(self.mismatch(format!(
                "no pending evaluation {}#{} to complete",
                e.search, e.step
            ))),
        }
    }

    /// Stores done row `row` again as the same step of search `search` and returns the stored copy: the very
    /// evaluation under a second name, so that a deterministic evaluation is not run twice. A no-op when that
    /// row is already done. The copy is stored done in one statement, so no worker is offered it (stored
    /// pending first, one was claimed between the two statements and run in vain); a pending row of that step
    /// is completed with it.
    pub fn copy_done(&self, row: &Evaluation, search: SearchId) -> Result<Evaluation, StoreError> {
        if let Some(done) = self.get(search, row.step)?.filter(|r| r.status.is_done()) {
            return Ok(done);
        }
        let mut copy = row.clone();
        copy.search = search;
        if self
            .storage
            .insert_done(&self.study, &copy, row.worker.as_deref())?
        {
            self.announce();
        } else {
            self.complete(&copy)?;
        }
        self.get(search, row.step)?
            .ok_or_else(|| self.mismatch(format!("copy {search}#{} not stored", row.step)))
    }

    /// Takes row `id` whoever holds it (for [`Store::complete`]).
    fn claim_any_holder(&self, id: i64) -> Result<Option<Lease>, StoreError> {
        let tok = token();
        let taken = self.storage.take_over(id, &tok, &worker_name())?;
        Ok(taken.then_some(Lease {
            id,
            token: tok,
            seconds: 60.0,
        }))
    }

    /// Runs `f` while holding the study's proposal lock, so that two processes never propose at once
    /// (PostgreSQL: a session-level advisory lock keyed by the study, on a connection of its own; SQLite: one
    /// process, no lock needed).
    pub fn with_proposal_lock<T>(&self, f: impl FnOnce() -> T) -> Result<T, StoreError> {
        let held = self.storage.lock_proposals(&self.study)?;
        let out = f();
        drop(held);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Stage3Hand;
    use crate::settings::ControllerKind;

    const BEST_MPPI: SearchId = SearchId::Stage3 {
        hand: Stage3Hand::Best,
        controller: ControllerKind::Mppi,
    };

    fn pending(step: i64) -> Evaluation {
        Evaluation {
            search: SearchId::Stage2,
            step,
            stage: 2,
            design: Design::baseline()
                .with(crate::design::Param::Kp, 12.0)
                .unwrap(),
            x: vec![0.5],
            seeds: vec![1, 2],
            objects: vec!["cube".into()],
            objective: Objective::Rotation,
            ..Evaluation::default()
        }
    }

    /// The row a store error says does not read back.
    fn corrupt(err: &StoreError) -> &CorruptRow {
        match err {
            StoreError::Row { row, .. } => row,
            other => panic!("not a corrupt row: {other}"),
        }
    }

    /// The values of pair (cube, `seed`) that turned it `rotation` rad.
    fn pair(seed: u64, rotation: f64) -> PairValue {
        PairValue {
            object: "cube".into(),
            return_: Some(-1.0),
            rotation: Some(rotation),
            seed,
            status: EvalStatus::Ok,
        }
    }

    #[test]
    fn rows_survive_reopening_and_complete_once() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store.pin_config("a = 1").unwrap();
        store.insert_pending(&pending(0)).unwrap();
        let mut done = pending(0);
        done.status = EvalStatus::Ok;
        done.score = Some(-3.5);
        done.score_se = Some(0.5);
        done.rotation_mean = Some(-3.5);
        done.pair_values = Some(vec![pair(1, -3.0), pair(2, -4.0)]);
        store.complete(&done).unwrap();
        assert!(
            store.complete(&done).is_err(),
            "a completed row is not completed twice"
        );
        store.insert_pending(&pending(0)).unwrap();
        drop(store);
        let store = Store::open(dir.path()).unwrap();
        let row = store.get(SearchId::Stage2, 0).unwrap().unwrap();
        assert_eq!(
            (row.status, row.score, row.x.clone()),
            (EvalStatus::Ok, Some(-3.5), vec![0.5])
        );
        // The per-pair values and the standard error come back as written, with the objective of the pending row.
        assert_eq!(
            (row.score_se, row.objective),
            (Some(0.5), Objective::Rotation)
        );
        // A proposal's read: the same row without its large fields.
        assert_eq!(
            store.search_light(SearchId::Stage2).unwrap(),
            vec![Evaluation {
                metrics: None,
                episodes: None,
                pair_values: None,
                proposal: None,
                ..row.clone()
            }]
        );
        assert_eq!(row.pair_values.unwrap()[1].rotation, Some(-4.0));
        assert!(store.pin_config("a = 2").is_err());
        store.pin_config("a = 1").unwrap();
    }

    #[test]
    fn a_done_row_copied_under_another_search_keeps_its_results_and_is_copied_once() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store.insert_pending(&pending(3)).unwrap();
        let mut done = pending(3);
        done.status = EvalStatus::Ok;
        done.score = Some(1.25);
        done.pair_values = Some(vec![pair(1, 1.25)]);
        store.complete(&done).unwrap();
        let original = store.get(SearchId::Stage2, 3).unwrap().unwrap();
        let copy = store.copy_done(&original, BEST_MPPI).unwrap();
        assert_eq!(
            (copy.search, copy.step, copy.status, copy.score),
            (BEST_MPPI, 3, EvalStatus::Ok, Some(1.25))
        );
        assert_eq!(copy.pair_values, original.pair_values);
        assert_ne!(copy.id, original.id, "a row of its own");
        // Again (a resumed run): the stored copy, not a second row.
        let again = store.copy_done(&original, BEST_MPPI).unwrap();
        assert_eq!(again.id, copy.id);
        assert_eq!(store.search(BEST_MPPI).unwrap().len(), 1);
    }

    #[test]
    fn a_lost_lease_refuses_the_late_result() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store.insert_pending(&pending(0)).unwrap();
        let id = store.get(SearchId::Stage2, 0).unwrap().unwrap().id;
        let first = store.claim(id, 60.0).unwrap().unwrap();
        assert!(store.heartbeat(&first).unwrap());
        // A second claim (SQLite: an interrupted run's row is taken over) invalidates the first token.
        let second = store.claim(id, 60.0).unwrap().unwrap();
        assert!(
            store.claim_next(60.0).unwrap().is_none(),
            "a held row is not handed out"
        );
        let row = store.get(SearchId::Stage2, 0).unwrap().unwrap();
        assert_eq!((row.attempts, row.status), (2, EvalStatus::Running));
        let mut done = pending(0);
        done.status = EvalStatus::Ok;
        done.score = Some(1.0);
        assert!(!store.heartbeat(&first).unwrap());
        assert!(
            !store.complete_leased(&first, &done).unwrap(),
            "late result refused"
        );
        assert!(store.complete_leased(&second, &done).unwrap());
        assert!(!store.complete_leased(&second, &done).unwrap(), "done once");
        assert!(store.claim_next(60.0).unwrap().is_none());
        let row = store.get(SearchId::Stage2, 0).unwrap().unwrap();
        assert_eq!(
            (row.status, row.score, row.attempts),
            (EvalStatus::Ok, Some(1.0), 2)
        );
    }

    /// The schema a new store creates is, to the byte, the one of the committed study's store, which opens and
    /// reads back every row.
    #[test]
    fn a_store_written_before_opens_with_the_schema_a_new_one_gets() {
        let schema = |p: &Path| -> Vec<Option<String>> {
            let c = rusqlite::Connection::open(p.join("runs.sqlite")).unwrap();
            let mut st = c
                .prepare("SELECT sql FROM sqlite_master ORDER BY name")
                .unwrap();
            st.query_map([], |r| r.get(0))
                .unwrap()
                .collect::<Result<_, _>>()
                .unwrap()
        };
        let old = tempfile::tempdir().unwrap();
        std::fs::copy(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("results/study/runs.sqlite"),
            old.path().join("runs.sqlite"),
        )
        .unwrap();
        let rows: i64 = rusqlite::Connection::open(old.path().join("runs.sqlite"))
            .unwrap()
            .query_row("SELECT count(*) FROM evaluations", [], |r| r.get(0))
            .unwrap();
        let store = Store::open(old.path()).unwrap();
        let all = store.all().unwrap();
        assert_eq!(all.len() as i64, rows);
        assert!(
            all.iter()
                .all(|r| r.status.is_done() && r.score.is_some() == (r.status == EvalStatus::Ok))
        );
        assert!(store.config().unwrap().is_some());
        let new = tempfile::tempdir().unwrap();
        drop(Store::open(new.path()).unwrap());
        assert_eq!(schema(new.path()), schema(old.path()));
    }

    /// A new store records this dexco's schema version; one that records another, or (recording none) lacks
    /// columns, is refused with one line naming the store and both versions, as bad input, and is not written.
    #[test]
    fn a_store_of_another_schema_version_is_refused_naming_both_versions() {
        let user_version = |dir: &Path| -> u32 {
            rusqlite::Connection::open(dir.join("runs.sqlite"))
                .unwrap()
                .query_row("PRAGMA user_version", [], |r| r.get(0))
                .unwrap()
        };
        let refusal = |dir: &Path| -> String {
            let e = Store::open(dir).err().expect("refused");
            assert!(
                matches!(e, StoreError::Version { .. }) && e.is_input(),
                "{e:?}"
            );
            let text = e.to_string();
            assert_eq!(text.lines().count(), 1, "{text}");
            assert!(
                text.contains(&dir.join("runs.sqlite").display().to_string()),
                "{text}"
            );
            assert!(
                text.contains(&format!("this dexco reads version {SCHEMA_VERSION}")),
                "{text}"
            );
            text
        };
        let dir = tempfile::tempdir().unwrap();
        drop(Store::open(dir.path()).unwrap());
        assert_eq!(user_version(dir.path()), SCHEMA_VERSION);
        assert!(Store::open(dir.path()).is_ok(), "its own version opens");

        let newer = SCHEMA_VERSION + 98;
        let c = rusqlite::Connection::open(dir.path().join("runs.sqlite")).unwrap();
        c.pragma_update(None, "user_version", newer).unwrap();
        let text = refusal(dir.path());
        assert!(
            text.contains(&format!("schema version {newer} (a newer dexco wrote it)")),
            "{text}"
        );
        assert_eq!(
            user_version(dir.path()),
            newer,
            "a refused store is not written"
        );

        // Recording no version (as stores made before versions were) and lacking a column: an older dexco's.
        c.pragma_update(None, "user_version", 0).unwrap();
        c.execute_batch("ALTER TABLE evaluations DROP COLUMN lease_token")
            .unwrap();
        let text = refusal(dir.path());
        assert!(
            text.contains(&format!("schema version older than {SCHEMA_VERSION}")),
            "{text}"
        );
    }

    #[test]
    fn a_stored_row_whose_search_controller_or_objective_is_unknown_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store.insert_pending(&pending(0)).unwrap();
        store.insert_pending(&pending(1)).unwrap();
        // Another program writing the table.
        let other = rusqlite::Connection::open(dir.path().join("runs.sqlite")).unwrap();
        let set = |sql: &str| {
            other.execute(sql, []).unwrap();
        };
        set("UPDATE evaluations SET search = 'fig1' WHERE step = 1");
        let err = store.all().unwrap_err();
        assert!(
            matches!(&corrupt(&err).problem, RowError::Name(ProtocolError::Search(s)) if s == "fig1"),
            "{err}"
        );
        assert!(err.to_string().contains("unknown search 'fig1'"), "{err}");
        assert!(err.is_input());
        assert!(
            store.get(SearchId::Stage2, 0).unwrap().is_some(),
            "the other rows read"
        );
        set("UPDATE evaluations SET search = 'stage2', objective = 'speed' WHERE step = 1");
        let err = store.search(SearchId::Stage2).unwrap_err();
        assert!(
            err.to_string().contains("unknown objective 'speed'"),
            "{err}"
        );
        set(
            r#"UPDATE evaluations SET objective = 'rotation', controller = '{"name": "pid"}' WHERE step = 1"#,
        );
        assert!(matches!(
            corrupt(&store.get(SearchId::Stage2, 1).unwrap_err()),
            CorruptRow {
                id: 2,
                problem: RowError::Controller(_),
                ..
            }
        ));
    }

    #[test]
    fn a_stored_row_whose_design_or_pair_values_do_not_read_is_an_error_naming_the_row() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        for step in 0..3 {
            store.insert_pending(&pending(step)).unwrap();
        }
        let mut done = pending(2);
        done.status = EvalStatus::Ok;
        done.pair_values = Some(vec![pair(1, 0.5)]);
        store.complete(&done).unwrap();
        // Another program writing the table: a design that names no parameter of dexco's, on step 1.
        let other = rusqlite::Connection::open(dir.path().join("runs.sqlite")).unwrap();
        other
            .execute(
                r#"UPDATE evaluations SET design = '{"kp": 12.0, "foo": 1.0}' WHERE step = 1"#,
                [],
            )
            .unwrap();
        for err in [
            store.all().unwrap_err(),
            store.search(SearchId::Stage2).unwrap_err(),
            store.search_light(SearchId::Stage2).unwrap_err(),
            store.get(SearchId::Stage2, 1).unwrap_err(),
        ] {
            assert!(
                matches!(
                    corrupt(&err),
                    CorruptRow {
                        id: 2,
                        step: 1,
                        problem: RowError::Design(
                            crate::design::DesignError::UnknownParameter { .. }
                        ),
                        ..
                    }
                ),
                "{err}"
            );
            let text = err.to_string();
            assert!(
                text.contains("corrupt row: search stage2, step 1 (evaluation 2): stored design: unknown design parameter 'foo'"),
                "{text}"
            );
            assert!(err.is_input());
        }
        assert_eq!(
            store.get(SearchId::Stage2, 0).unwrap().unwrap().design,
            pending(0).design,
            "the other rows read"
        );
        // Never the baseline: a design that is not a map of numbers either.
        other
            .execute(
                r#"UPDATE evaluations SET design = '["kp"]' WHERE step = 1"#,
                [],
            )
            .unwrap();
        let err = store.get(SearchId::Stage2, 1).unwrap_err();
        assert!(
            matches!(
                corrupt(&err),
                CorruptRow {
                    problem: RowError::DesignText(_),
                    ..
                }
            ),
            "{err}"
        );
        // Pair values that are not a list of pairs are the same, but not in a light read, which leaves them out.
        other
            .execute(
                r#"UPDATE evaluations SET design = (SELECT design FROM evaluations WHERE step = 0) WHERE step = 1"#,
                [],
            )
            .unwrap();
        other
            .execute(
                r#"UPDATE evaluations SET pair_values = '{"rotation": 1}' WHERE step = 2"#,
                [],
            )
            .unwrap();
        let err = store.search(SearchId::Stage2).unwrap_err();
        assert!(
            matches!(
                corrupt(&err),
                CorruptRow {
                    step: 2,
                    problem: RowError::PairValues(_),
                    ..
                }
            ),
            "{err}"
        );
        assert!(
            err.to_string().contains(
                "corrupt row: search stage2, step 2 (evaluation 3): stored pair values: "
            ),
            "{err}"
        );
        assert_eq!(store.search_light(SearchId::Stage2).unwrap().len(), 3);
    }

    #[test]
    fn a_row_of_a_shared_store_is_named_by_its_study_too() {
        let err = StoreError::Row {
            path: "postgresql://db".into(),
            row: Box::new(CorruptRow {
                id: 9,
                study: "S".into(),
                search: "stage2/joint".into(),
                step: 3,
                problem: RowError::Design(crate::design::DesignError::UnknownParameter {
                    name: "foo".into(),
                    hint: None,
                }),
            }),
        };
        assert!(
            err.to_string().starts_with(
                "run store postgresql://db: corrupt row: study S, search stage2/joint, step 3 (evaluation 9): stored design: unknown design parameter 'foo'"
            ),
            "{err}"
        );
    }

    #[test]
    fn statuses_round_trip_through_their_text() {
        for s in EvalStatus::ALL {
            assert_eq!(EvalStatus::parse(s.as_str()), Some(s));
            // The JSON of a row (serde) and the status column hold the same text.
            assert_eq!(serde_json::to_value(s).unwrap(), s.as_str());
        }
        assert_eq!(EvalStatus::parse("done"), None);
    }
}
