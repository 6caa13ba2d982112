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

use rusqlite::{Connection, OptionalExtension, params};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The PostgreSQL channel on which a store announces changes (payload: the study) — a pending row written, a
/// result stored, the study finished — so that an idle worker claims a new row, and a coordinator sees a
/// worker's result, within milliseconds rather than at its next poll.
const CHANNEL: &str = "dexco_changes";

/// Errors of the store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("run store {path}: {source}")]
    Sqlite {
        path: String,
        source: rusqlite::Error,
    },
    #[error("run store {path}: {source}")]
    Postgres {
        path: String,
        source: postgres::Error,
    },
    #[error("run store {path}: {problem}")]
    Mismatch { path: String, problem: String },
    /// The file is not a dexco run store: not SQLite, damaged, or another program's database.
    #[error("{path} is not a dexco run store ({problem}); use another --out directory")]
    NotAStore { path: String, problem: String },
    /// Another process holds the run directory.
    #[error(
        "run directory {dir} is in use by another running codesign{holder}; wait for it or use another --out"
    )]
    InUse { dir: String, holder: String },
    #[error("run directory {dir}: {problem}")]
    Lock { dir: String, problem: String },
}

impl StoreError {
    /// Whether the error is the user's to fix (a wrong directory), rather than a failure of the machine.
    pub fn is_input(&self) -> bool {
        !matches!(
            self,
            StoreError::Sqlite { .. } | StoreError::Postgres { .. } | StoreError::Lock { .. }
        )
    }
}

/// An exclusive hold on a run directory for as long as it lives: an advisory lock on `DIR/.lock`, which the
/// operating system releases when the process ends in any way (`kill -9` included), so a killed run never leaves
/// a stale lock. The file holds the holder's process id, for the message another process gives.
pub struct DirLock {
    _file: std::fs::File,
}

impl DirLock {
    /// Takes the lock on `dir` (which must exist), or says which process holds it.
    pub fn take(dir: &Path) -> Result<DirLock, StoreError> {
        use std::io::{Read, Seek, Write};
        let path = dir.join(".lock");
        let d = dir.display().to_string();
        let io = |e: std::io::Error| StoreError::Lock {
            dir: d.clone(),
            problem: format!("cannot use {}: {e}", path.display()),
        };
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut pid = String::new();
                let _ = file.read_to_string(&mut pid);
                let pid = pid.trim();
                return Err(StoreError::InUse {
                    dir: d,
                    holder: if pid.is_empty() {
                        String::new()
                    } else {
                        format!(" (process {pid})")
                    },
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        write!(file, "{}", std::process::id()).map_err(io)?;
        file.flush().map_err(io)?;
        Ok(DirLock { _file: file })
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

impl From<crate::episode::Status> for EvalStatus {
    fn from(s: crate::episode::Status) -> EvalStatus {
        match s {
            crate::episode::Status::Ok => EvalStatus::Ok,
            crate::episode::Status::Failed => EvalStatus::Failed,
            crate::episode::Status::Diverged => EvalStatus::Diverged,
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
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub id: i64,
    /// Which search it belongs to: `stage1/kp`, `stage1/baseline`, `stage2`, `fig1`, `stage3/best/dial`, …
    pub search: String,
    /// Index within the search.
    pub step: i64,
    pub stage: i64,
    /// The full design, name → value.
    pub design: serde_json::Value,
    /// The optimizer's coordinates of this design.
    pub x: Vec<f64>,
    pub seeds: Vec<u64>,
    pub objects: Vec<String>,
    /// The controller (`name`) and everything an evaluator needs to run it (`full`: the settings).
    pub controller: serde_json::Value,
    pub status: EvalStatus,
    /// The objective this row was scored by (`return` or `rotation`).
    pub objective: String,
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
    /// Per pair: `{"object", "seed", "return", "rotation", "status"}`, in the order of `objects` × `seeds`.
    pub pair_values: Option<serde_json::Value>,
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

/// A claim on one evaluation: valid while `token` is the row's and its expiry has not passed.
#[derive(Debug, Clone, PartialEq)]
pub struct Lease {
    pub id: i64,
    pub token: String,
    /// The lease's length; a heartbeat extends it by this much.
    pub seconds: f64,
}

/// The store of one study.
pub struct Store {
    backend: Backend,
    /// The study the store reads and writes (`""` for a SQLite run directory, which holds one study).
    study: String,
    path: String,
    /// This process's share of the evaluating (see [`Store::set_local`]).
    local: Local,
    /// Set when the store is dropped: stops its listener thread (PostgreSQL), if one was started.
    listening: Mutex<Option<Arc<AtomicBool>>>,
}

/// How many evaluations this process runs at once, and how long its leases are.
struct Local {
    free: Mutex<usize>,
    lease_s: f64,
    in_flight: usize,
    /// Seconds of work between two checkpoints of an evaluation under way.
    checkpoint_every_s: f64,
    changes: Arc<Changes>,
}

/// How often an evaluation under way keeps its progress in the store, by default (s): a kill loses at most this
/// much of an evaluation's work, and a checkpoint costs one small write.
pub const CHECKPOINT_EVERY_S: f64 = 30.0;

impl Default for Local {
    fn default() -> Self {
        Local {
            free: Mutex::new(usize::MAX),
            lease_s: 60.0,
            in_flight: 1,
            checkpoint_every_s: CHECKPOINT_EVERY_S,
            changes: Arc::default(),
        }
    }
}

/// A count of the changes this process has seen to its study (its own writes, its freed slots, and — on
/// PostgreSQL — other processes' writes as notified on [`CHANNEL`]), with a condition variable to wait for the
/// next one. A waiter reads the count, looks at the store, and waits only if the count has not moved since: no
/// change between the look and the wait is missed.
#[derive(Default)]
struct Changes {
    count: Mutex<u64>,
    moved: Condvar,
}

impl Changes {
    fn bump(&self) {
        *self.count.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        self.moved.notify_all();
    }

    fn now(&self) -> u64 {
        *self.count.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Waits until the count differs from `seen`, or `timeout`.
    fn wait(&self, seen: u64, timeout: Duration) {
        let count = self.count.lock().unwrap_or_else(|e| e.into_inner());
        let _ = self
            .moved
            .wait_timeout_while(count, timeout, |c| *c == seen)
            .unwrap_or_else(|e| e.into_inner());
    }
}

/// One of this process's evaluation slots, given back when dropped (which counts as a change: a thread waiting
/// for a slot wakes).
pub struct Slot<'a>(&'a Local);

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        *self.0.free.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        self.0.changes.bump();
    }
}

impl Drop for Store {
    fn drop(&mut self) {
        if let Some(stop) = self
            .listening
            .get_mut()
            .unwrap_or_else(|e| e.into_inner())
            .take()
        {
            stop.store(true, Ordering::Relaxed);
        }
    }
}

/// Listens on [`CHANNEL`] on a connection of its own and counts every notification for `study` (any study when
/// `study` is empty) into `changes`, until `stop`. Reconnects with back-off when the server goes away and counts
/// a change after each reconnection (notifications sent meanwhile are lost; waiters look again).
fn listen(url: String, study: String, changes: Arc<Changes>, stop: Arc<AtomicBool>) {
    use postgres::fallible_iterator::FallibleIterator;
    let mut wait = Duration::from_millis(50);
    while !stop.load(Ordering::Relaxed) {
        let mut client = match postgres::Client::connect(&url, postgres::NoTls)
            .and_then(|mut c| c.batch_execute(&format!("LISTEN {CHANNEL}")).map(|_| c))
        {
            Ok(c) => c,
            Err(e) => {
                tracing::debug!("store listener: {e}; retrying in {wait:?}");
                std::thread::sleep(wait);
                wait = (wait * 2).min(Duration::from_secs(2));
                continue;
            }
        };
        wait = Duration::from_millis(50);
        changes.bump();
        'connected: while !stop.load(Ordering::Relaxed) {
            // Wakes at least every 200 ms to see `stop`.
            {
                let mut notices = client.notifications();
                let mut batch = notices.timeout_iter(Duration::from_millis(200));
                loop {
                    match batch.next() {
                        Ok(Some(n)) if study.is_empty() || n.payload() == study => changes.bump(),
                        Ok(Some(_)) => {}
                        Ok(None) => break,
                        Err(_) => break 'connected,
                    }
                }
            }
            if client.is_closed() {
                break;
            }
        }
    }
}

enum Backend {
    Sqlite(Mutex<Connection>),
    // Boxed: the client is large and there is one per store.
    Postgres(Box<Pg>),
}

/// A PostgreSQL connection that reconnects, with back-off, when the server goes away (a restart, a crash).
struct Pg {
    url: String,
    client: Mutex<Option<postgres::Client>>,
    /// How long to keep trying to reach the server before an operation fails.
    patience: Duration,
}

/// The schema, written once for both back ends: `{ID}` is the auto-incrementing key, `{REAL}` a double.
const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS meta (study TEXT NOT NULL, key TEXT NOT NULL, value TEXT NOT NULL,
    PRIMARY KEY (study, key));
CREATE TABLE IF NOT EXISTS evaluations (
    id {ID},
    study TEXT NOT NULL,
    search TEXT NOT NULL,
    step BIGINT NOT NULL,
    stage BIGINT NOT NULL,
    design TEXT NOT NULL,
    x TEXT NOT NULL,
    seeds TEXT NOT NULL,
    objects TEXT NOT NULL,
    controller TEXT NOT NULL,
    status TEXT NOT NULL,
    objective TEXT NOT NULL DEFAULT '',
    score {REAL},
    score_se {REAL},
    return_mean {REAL},
    return_se {REAL},
    rotation_mean {REAL},
    rotation_se {REAL},
    pair_values TEXT,
    metrics TEXT,
    episodes TEXT,
    wall_s {REAL},
    error TEXT,
    finished_at TEXT,
    attempts BIGINT NOT NULL DEFAULT 0,
    worker TEXT,
    lease_token TEXT,
    lease_expires {REAL},
    proposal TEXT,
    UNIQUE (study, search, step)
);
CREATE INDEX IF NOT EXISTS evaluations_claimable ON evaluations (status, study);
";

/// The database's clock in seconds since the epoch, per back end: leases are timed by the server, so the
/// workers' clocks need not agree.
const SQLITE_NOW: &str = "((julianday('now') - 2440587.5) * 86400.0)";
const PG_NOW: &str = "extract(epoch from clock_timestamp())::double precision";
const SQLITE_STAMP: &str = "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')";
const PG_STAMP: &str =
    "to_char(clock_timestamp() AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"')";

const COLUMNS: &str = "id, search, step, stage, design, x, seeds, objects, controller, status, score, metrics,
    episodes, wall_s, error, finished_at, objective, score_se, return_mean, return_se, rotation_mean,
    rotation_se, pair_values, attempts, worker, proposal";

/// [`COLUMNS`] without the large ones (per-episode JSON, metrics, per-pair values, the proposal record), read as
/// NULL: what a proposal needs of every earlier row of its search.
const LIGHT_COLUMNS: &str = "id, search, step, stage, design, x, seeds, objects, controller, status, score,
    CAST(NULL AS TEXT), CAST(NULL AS TEXT), wall_s, error, finished_at, objective, score_se, return_mean,
    return_se, rotation_mean, rotation_se, CAST(NULL AS TEXT), attempts, worker, CAST(NULL AS TEXT)";

const UPDATE_RESULT: &str =
    "status = ?3, score = ?4, metrics = ?5, episodes = ?6, wall_s = ?7, error = ?8,
    score_se = ?9, return_mean = ?10, return_se = ?11, rotation_mean = ?12, rotation_se = ?13,
    pair_values = ?14, finished_at = {STAMP}, lease_token = NULL, lease_expires = NULL";

/// `?N` placeholders (SQLite) as `$N` (PostgreSQL), and the clock for the back end.
fn for_pg(sql: &str) -> String {
    let mut out = String::with_capacity(sql.len());
    let mut chars = sql.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '?' && chars.peek().is_some_and(|d| d.is_ascii_digit()) {
            out.push('$');
        } else {
            out.push(c);
        }
    }
    out.replace("{NOW}", PG_NOW).replace("{STAMP}", PG_STAMP)
}

fn for_sqlite(sql: &str) -> String {
    sql.replace("{NOW}", SQLITE_NOW)
        .replace("{STAMP}", SQLITE_STAMP)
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

/// Whether a PostgreSQL error means the connection is gone (or the server is restarting), so that the operation
/// is worth retrying on a new connection.
fn is_transient(e: &postgres::Error) -> bool {
    if e.is_closed() {
        return true;
    }
    match e.code() {
        // Class 08 (connection exception), 57P01–57P03 (shutdown, crash shutdown, cannot connect now).
        Some(c) => c.code().starts_with("08") || c.code().starts_with("57P"),
        // No SQLSTATE: an I/O error on the socket.
        None => e.as_db_error().is_none(),
    }
}

impl Pg {
    /// Runs `f` on the connection, reconnecting with exponential back-off (0.05 s doubling to 2 s) while the
    /// server is unreachable, for up to `patience`.
    fn with<T>(
        &self,
        path: &str,
        mut f: impl FnMut(&mut postgres::Client) -> Result<T, postgres::Error>,
    ) -> Result<T, StoreError> {
        let began = Instant::now();
        let mut wait = Duration::from_millis(50);
        loop {
            let mut guard = self.client.lock().unwrap_or_else(|e| e.into_inner());
            let failure = match guard.as_mut() {
                Some(client) => match f(client) {
                    Ok(v) => return Ok(v),
                    Err(e) if is_transient(&e) => {
                        *guard = None;
                        e
                    }
                    Err(e) => {
                        return Err(StoreError::Postgres {
                            path: path.into(),
                            source: e,
                        });
                    }
                },
                None => match postgres::Client::connect(&self.url, postgres::NoTls) {
                    Ok(c) => {
                        *guard = Some(c);
                        continue;
                    }
                    Err(e) => e,
                },
            };
            drop(guard);
            if began.elapsed() > self.patience {
                return Err(StoreError::Postgres {
                    path: path.into(),
                    source: failure,
                });
            }
            tracing::warn!("run store {path}: {failure}; retrying in {wait:?}");
            std::thread::sleep(wait);
            wait = (wait * 2).min(Duration::from_secs(2));
        }
    }
}

/// The columns of a row in [`COLUMNS`]' order, read from either back end.
macro_rules! read_row {
    ($r:expr, $status:expr $(, $q:tt)?) => {
        Evaluation {
            id: $r.get(0)$($q)?,
            search: $r.get(1)$($q)?,
            step: $r.get(2)$($q)?,
            stage: $r.get(3)$($q)?,
            design: json($r.get(4)$($q)?),
            x: json($r.get(5)$($q)?),
            seeds: json($r.get(6)$($q)?),
            objects: json($r.get(7)$($q)?),
            controller: json($r.get(8)$($q)?),
            status: $status,
            score: $r.get(10)$($q)?,
            metrics: opt_json($r.get(11)$($q)?),
            episodes: opt_json($r.get(12)$($q)?),
            wall_s: $r.get(13)$($q)?,
            error: $r.get(14)$($q)?,
            finished_at: $r.get(15)$($q)?,
            objective: $r.get(16)$($q)?,
            score_se: $r.get(17)$($q)?,
            return_mean: $r.get(18)$($q)?,
            return_se: $r.get(19)$($q)?,
            rotation_mean: $r.get(20)$($q)?,
            rotation_se: $r.get(21)$($q)?,
            pair_values: opt_json($r.get(22)$($q)?),
            attempts: $r.get(23)$($q)?,
            worker: $r.get(24)$($q)?,
            proposal: opt_json($r.get(25)$($q)?),
        }
    };
}

fn json<T: serde::de::DeserializeOwned + Default>(s: Option<String>) -> T {
    s.and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

fn opt_json(s: Option<String>) -> Option<serde_json::Value> {
    s.and_then(|s| serde_json::from_str(&s).ok())
}

fn status_of(s: &str) -> EvalStatus {
    // An unknown text can only come from another program writing the table: treat it as unfinished.
    EvalStatus::parse(s).unwrap_or(EvalStatus::Pending)
}

fn sqlite_row(r: &rusqlite::Row) -> rusqlite::Result<Evaluation> {
    let status: String = r.get(9)?;
    Ok(read_row!(r, status_of(&status), ?))
}

fn pg_row(r: &postgres::Row) -> Evaluation {
    let status: String = r.get(9);
    read_row!(r, status_of(&status))
}

/// The outcome columns of a completed row, as parameters ?3 … ?14 of [`UPDATE_RESULT`].
struct ResultParams {
    status: String,
    metrics: Option<String>,
    episodes: Option<String>,
    pair_values: Option<String>,
}

impl ResultParams {
    fn of(e: &Evaluation) -> ResultParams {
        ResultParams {
            status: e.status.as_str().into(),
            metrics: e.metrics.as_ref().map(|m| m.to_string()),
            episodes: e.episodes.as_ref().map(|m| m.to_string()),
            pair_values: e.pair_values.as_ref().map(|m| m.to_string()),
        }
    }
}

impl Store {
    /// Opens (creating if needed) `runs.sqlite` in `dir`: the embedded store of a one-machine run.
    pub fn open(dir: &Path) -> Result<Store, StoreError> {
        let path = dir.join("runs.sqlite");
        let p = path.display().to_string();
        let wrap = |source| StoreError::Sqlite {
            path: p.clone(),
            source,
        };
        let conn = Connection::open(&path).map_err(wrap)?;
        // A file that is not SQLite, a damaged one or another program's database is refused with one line before
        // anything is written to it (SQLite reads the header at the first statement).
        let not_a_store = |problem: String| StoreError::NotAStore {
            path: p.clone(),
            problem,
        };
        let tables: Vec<String> = conn
            .prepare(
                "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'",
            )
            .and_then(|mut st| st.query_map([], |r| r.get(0))?.collect())
            .map_err(|e| not_a_store(e.to_string()))?;
        let ours = ["meta", "evaluations"];
        if let Some(other) = tables.iter().find(|t| !ours.contains(&t.as_str())) {
            return Err(not_a_store(format!("it holds a table '{other}'")));
        }
        if !tables.is_empty() {
            let check: String = conn
                .query_row("PRAGMA quick_check", [], |r| r.get(0))
                .map_err(|e| not_a_store(e.to_string()))?;
            if check != "ok" {
                let first = check
                    .lines()
                    .map(str::trim)
                    .find(|l| !l.is_empty() && !l.starts_with("***"));
                return Err(not_a_store(format!(
                    "damaged: {}",
                    first.unwrap_or("quick_check failed")
                )));
            }
        }
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(wrap)?;
        conn.pragma_update(None, "synchronous", "FULL")
            .map_err(wrap)?;
        conn.busy_timeout(std::time::Duration::from_secs(30))
            .map_err(wrap)?;
        let schema = SCHEMA
            .replace("{ID}", "INTEGER PRIMARY KEY AUTOINCREMENT")
            .replace("{REAL}", "REAL");
        conn.execute_batch(&schema).map_err(wrap)?;
        // A store written by an older dexco lacks columns: say so instead of failing later.
        if conn
            .prepare(&format!("SELECT {COLUMNS}, study FROM evaluations LIMIT 0"))
            .is_err()
            || conn.prepare("SELECT study FROM meta LIMIT 0").is_err()
        {
            return Err(StoreError::Mismatch {
                path: p,
                problem: "this run store was written by an older dexco (no per-pair scores or leases); use a new --out directory".into(),
            });
        }
        Ok(Store {
            backend: Backend::Sqlite(Mutex::new(conn)),
            study: String::new(),
            path: p,
            local: Local::default(),
            listening: Mutex::new(None),
        })
    }

    /// Connects to a PostgreSQL store (`postgresql://user@host:port/db`), creating the tables if needed, for the
    /// study `study`. `patience` is how long an operation keeps reconnecting while the server is away.
    pub fn connect(url: &str, study: &str, patience: Duration) -> Result<Store, StoreError> {
        let pg = Pg {
            url: url.into(),
            client: Mutex::new(None),
            patience,
        };
        let path = redact(url);
        let schema = SCHEMA
            .replace("{ID}", "BIGSERIAL PRIMARY KEY")
            .replace("{REAL}", "DOUBLE PRECISION");
        pg.with(&path, |c| {
            // Two processes creating the tables at once would race on the catalogue: serialise them.
            let mut tx = c.transaction()?;
            tx.execute("SELECT pg_advisory_xact_lock(7046710)", &[])?;
            tx.batch_execute(&schema)?;
            tx.commit()
        })?;
        Ok(Store {
            backend: Backend::Postgres(Box::new(pg)),
            study: study.into(),
            path,
            local: Local::default(),
            listening: Mutex::new(None),
        })
    }

    /// Sets how many evaluations this process runs at once (its other threads wait for workers meanwhile), the
    /// length of its leases, and how many evaluations of one search may be in flight at once.
    pub fn set_local(&mut self, evaluators: usize, lease_s: f64, in_flight: usize) {
        self.local = Local {
            free: Mutex::new(evaluators.max(1)),
            lease_s: lease_s.max(0.1),
            in_flight: in_flight.max(1),
            checkpoint_every_s: self.local.checkpoint_every_s,
            changes: self.local.changes.clone(),
        };
    }

    /// Sets how many seconds of an evaluation's work pass between two of its checkpoints (0: after every control
    /// step).
    pub fn set_checkpoint_every(&mut self, seconds: f64) {
        self.local.checkpoint_every_s = seconds.max(0.0);
    }

    /// Seconds of an evaluation's work between two of its checkpoints.
    pub fn checkpoint_every(&self) -> f64 {
        self.local.checkpoint_every_s
    }

    /// The meta key under which the evaluation `search#step` keeps its progress while it runs.
    pub fn checkpoint_key(search: &str, step: i64) -> String {
        format!("checkpoint {search}#{step}")
    }

    /// The count of changes seen so far, to pass to [`Store::wait_for_change`] after looking at the store. On
    /// PostgreSQL the first call starts a thread that listens for other processes' changes.
    pub fn changes_seen(&self) -> u64 {
        if let Backend::Postgres(pg) = &self.backend {
            let mut listening = self.listening.lock().unwrap_or_else(|e| e.into_inner());
            if listening.is_none() {
                let stop = Arc::new(AtomicBool::new(false));
                let (url, study, changes) = (
                    pg.url.clone(),
                    self.study.clone(),
                    self.local.changes.clone(),
                );
                let flag = stop.clone();
                std::thread::spawn(move || listen(url, study, changes, flag));
                *listening = Some(stop);
            }
        }
        self.local.changes.now()
    }

    /// Waits until something changed since [`Store::changes_seen`] returned `seen` — a row written or completed
    /// (by any process, on PostgreSQL), the study finished, one of this process's slots freed — or `timeout`
    /// passed. The timeout is the fallback for what sends no notice: a lease that expires.
    pub fn wait_for_change(&self, seen: u64, timeout: Duration) {
        self.local.changes.wait(seen, timeout);
    }

    /// Counts a change here and announces it to the other processes of a shared store. The notice only saves
    /// them a poll, so it is sent once, and failing to send it is not an error.
    fn announce(&self) {
        self.local.changes.bump();
        if let Backend::Postgres(pg) = &self.backend {
            let mut guard = pg.client.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(c) = guard.as_mut() {
                let _ = c.execute("SELECT pg_notify($1, $2)", &[&CHANNEL, &self.study]);
            }
        }
    }

    /// How many evaluations of one search may be in flight at once (1: sequential proposals).
    pub fn in_flight(&self) -> usize {
        self.local.in_flight
    }

    /// A free evaluation slot of this process, if any.
    pub fn local_slot(&self) -> Option<Slot<'_>> {
        let mut free = self.local.free.lock().unwrap_or_else(|e| e.into_inner());
        (*free > 0).then(|| {
            *free -= 1;
            Slot(&self.local)
        })
    }

    /// The length of this process's leases, s.
    pub fn lease_seconds(&self) -> f64 {
        self.local.lease_s
    }

    /// Whether the store is shared by processes (PostgreSQL) rather than owned by one (SQLite).
    pub fn is_shared(&self) -> bool {
        matches!(self.backend, Backend::Postgres(_))
    }

    /// The study this store reads and writes.
    pub fn study(&self) -> &str {
        &self.study
    }

    fn sqlite_err(&self, source: rusqlite::Error) -> StoreError {
        StoreError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    fn lite<T>(
        &self,
        conn: &Mutex<Connection>,
        f: impl FnOnce(&mut Connection) -> rusqlite::Result<T>,
    ) -> Result<T, StoreError> {
        let mut c = conn.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut c).map_err(|e| self.sqlite_err(e))
    }

    /// Stores the resolved config the first time; afterwards checks that a resumed run uses the same one.
    pub fn pin_config(&self, config_toml: &str) -> Result<(), StoreError> {
        let inserted = match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                c.execute(
                    "INSERT OR IGNORE INTO meta (study, key, value) VALUES (?1, 'config', ?2)",
                    params![self.study, config_toml],
                )
            })?,
            Backend::Postgres(pg) => pg.with(&self.path, |c| {
                c.execute(
                    "INSERT INTO meta (study, key, value) VALUES ($1, 'config', $2)
                     ON CONFLICT DO NOTHING",
                    &[&self.study, &config_toml],
                )
            })? as usize,
        };
        if inserted == 1 || self.config()?.as_deref() == Some(config_toml) {
            return Ok(());
        }
        Err(StoreError::Mismatch {
            path: self.path.clone(),
            problem: if self.study.is_empty() {
                "this run directory holds a run of another config; use a new --out directory".into()
            } else {
                format!(
                    "study '{}' is a run of another config; use another --study name",
                    self.study
                )
            },
        })
    }

    /// Stores a named JSON document (e.g. the stage-1 results), replacing an older one.
    pub fn set_meta(&self, key: &str, value: &serde_json::Value) -> Result<(), StoreError> {
        let text = value.to_string();
        match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                c.execute(
                    "INSERT OR REPLACE INTO meta (study, key, value) VALUES (?1, ?2, ?3)",
                    params![self.study, key, text],
                )
            })?,
            Backend::Postgres(pg) => pg.with(&self.path, |c| {
                c.execute(
                    "INSERT INTO meta (study, key, value) VALUES ($1, $2, $3)
                     ON CONFLICT (study, key) DO UPDATE SET value = EXCLUDED.value",
                    &[&self.study, &key, &text],
                )
            })? as usize,
        };
        Ok(())
    }

    fn meta_text(&self, key: &str) -> Result<Option<String>, StoreError> {
        match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                c.query_row(
                    "SELECT value FROM meta WHERE study = ?1 AND key = ?2",
                    params![self.study, key],
                    |r| r.get(0),
                )
                .optional()
            }),
            Backend::Postgres(pg) => pg.with(&self.path, |c| {
                Ok(c.query_opt(
                    "SELECT value FROM meta WHERE study = $1 AND key = $2",
                    &[&self.study, &key],
                )?
                .map(|r| r.get(0)))
            }),
        }
    }

    /// A named JSON document, if stored.
    pub fn meta(&self, key: &str) -> Result<Option<serde_json::Value>, StoreError> {
        Ok(self
            .meta_text(key)?
            .and_then(|t| serde_json::from_str(&t).ok()))
    }

    /// The stored config, if any.
    pub fn config(&self) -> Result<Option<String>, StoreError> {
        self.meta_text("config")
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
        let Backend::Postgres(pg) = &self.backend else {
            unreachable!("checked above")
        };
        pg.with(&self.path, |c| {
            let r = c.query_one(
                "SELECT count(*), count(*) FILTER (WHERE f.value = 'true') FROM meta m
                 LEFT JOIN meta f ON f.study = m.study AND f.key = 'finished' WHERE m.key = 'config'",
                &[],
            )?;
            let (all, done): (i64, i64) = (r.get(0), r.get(1));
            Ok(all > 0 && all == done)
        })
    }

    fn select(&self, filter: &str, args: SelectArgs) -> Result<Vec<Evaluation>, StoreError> {
        self.select_columns(COLUMNS, filter, args)
    }

    fn select_columns(
        &self,
        columns: &str,
        filter: &str,
        args: SelectArgs,
    ) -> Result<Vec<Evaluation>, StoreError> {
        let sql = format!("SELECT {columns} FROM evaluations WHERE study = ?1 {filter}");
        match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                let mut stmt = c.prepare_cached(&sql)?;
                let rows = match &args {
                    SelectArgs::None => stmt.query_map(params![self.study], sqlite_row)?,
                    SelectArgs::Search(s) => stmt.query_map(params![self.study, s], sqlite_row)?,
                    SelectArgs::Step(s, n) => {
                        stmt.query_map(params![self.study, s, n], sqlite_row)?
                    }
                };
                rows.collect()
            }),
            Backend::Postgres(pg) => {
                let sql = for_pg(&sql);
                pg.with(&self.path, |c| {
                    let rows = match &args {
                        SelectArgs::None => c.query(&sql, &[&self.study])?,
                        SelectArgs::Search(s) => c.query(&sql, &[&self.study, s])?,
                        SelectArgs::Step(s, n) => c.query(&sql, &[&self.study, s, n])?,
                    };
                    Ok(rows.iter().map(pg_row).collect())
                })
            }
        }
    }

    /// The evaluation at (`search`, `step`), if stored.
    pub fn get(&self, search: &str, step: i64) -> Result<Option<Evaluation>, StoreError> {
        Ok(self
            .select(
                "AND search = ?2 AND step = ?3",
                SelectArgs::Step(search.into(), step),
            )?
            .pop())
    }

    /// Every evaluation of a search, by step.
    pub fn search(&self, search: &str) -> Result<Vec<Evaluation>, StoreError> {
        self.select(
            "AND search = ?2 ORDER BY step",
            SelectArgs::Search(search.into()),
        )
    }

    /// Every evaluation of a search, by step, without the large fields (`metrics`, `episodes`, `pair_values`
    /// and `proposal` are `None`): what a proposal reads, which at thousands of rows would otherwise be megabytes
    /// of per-episode JSON each time.
    pub fn search_light(&self, search: &str) -> Result<Vec<Evaluation>, StoreError> {
        self.select_columns(
            LIGHT_COLUMNS,
            "AND search = ?2 ORDER BY step",
            SelectArgs::Search(search.into()),
        )
    }

    /// Every evaluation, by id.
    pub fn all(&self) -> Result<Vec<Evaluation>, StoreError> {
        self.select("ORDER BY id", SelectArgs::None)
    }

    /// Writes a pending evaluation (the design chosen, not yet run). An existing row is left as it is.
    pub fn insert_pending(&self, e: &Evaluation) -> Result<(), StoreError> {
        let sql = "INSERT INTO evaluations (study, search, step, stage, design, x, seeds, objects, controller,
             status, objective, proposal) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, 'pending', ?10, ?11)
             ON CONFLICT DO NOTHING";
        let text = [
            e.design.to_string(),
            serde_json::to_string(&e.x).unwrap_or_default(),
            serde_json::to_string(&e.seeds).unwrap_or_default(),
            serde_json::to_string(&e.objects).unwrap_or_default(),
            e.controller.to_string(),
        ];
        let proposal = e.proposal.as_ref().map(|p| p.to_string());
        let inserted = match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                c.execute(
                    sql,
                    params![
                        self.study,
                        e.search,
                        e.step,
                        e.stage,
                        text[0],
                        text[1],
                        text[2],
                        text[3],
                        text[4],
                        e.objective,
                        proposal
                    ],
                )
            })?,
            Backend::Postgres(pg) => {
                let sql = for_pg(sql);
                pg.with(&self.path, |c| {
                    c.execute(
                        &sql,
                        &[
                            &self.study,
                            &e.search,
                            &e.step,
                            &e.stage,
                            &text[0],
                            &text[1],
                            &text[2],
                            &text[3],
                            &text[4],
                            &e.objective,
                            &proposal,
                        ],
                    )
                })? as usize
            }
        };
        if inserted == 1 {
            self.announce();
        }
        Ok(())
    }

    /// Claims evaluation `id` for `seconds` if nobody holds it: it is pending, or running on an expired lease. In
    /// a SQLite store (one process) a running row is an interrupted run's and is claimed whatever its lease.
    pub fn claim(&self, id: i64, seconds: f64) -> Result<Option<Lease>, StoreError> {
        let tok = token();
        let who = worker_name();
        let n = match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                c.execute(
                    &for_sqlite(
                        "UPDATE evaluations SET status = 'running', lease_token = ?2,
                         lease_expires = {NOW} + ?3, attempts = attempts + 1, worker = ?4
                         WHERE id = ?1 AND status IN ('pending', 'running')",
                    ),
                    params![id, tok, seconds, who],
                )
            })?,
            Backend::Postgres(pg) => pg.with(&self.path, |c| {
                c.execute(
                    &for_pg(
                        "UPDATE evaluations SET status = 'running', lease_token = ?2,
                         lease_expires = {NOW} + ?3, attempts = attempts + 1, worker = ?4
                         WHERE id = ?1 AND (status = 'pending'
                             OR (status = 'running' AND lease_expires < {NOW}))",
                    ),
                    &[&id, &tok, &seconds, &who],
                )
            })? as usize,
        };
        Ok((n == 1).then_some(Lease {
            id,
            token: tok,
            seconds,
        }))
    }

    /// Claims the oldest evaluation nobody holds — of the store's study, or of any study when the store was
    /// opened without one — for `seconds`. One statement on one table: the row is locked by `FOR UPDATE SKIP
    /// LOCKED`, so concurrent claimers each get a different row and none waits for another.
    pub fn claim_next(&self, seconds: f64) -> Result<Option<(Evaluation, Lease)>, StoreError> {
        let tok = token();
        let who = worker_name();
        let sql = format!(
            "UPDATE evaluations SET status = 'running', lease_token = ?1, lease_expires = {{NOW}} + ?2,
             attempts = attempts + 1, worker = ?3
             WHERE id = (SELECT id FROM evaluations WHERE (?4 = '' OR study = ?4)
                 AND (status = 'pending' OR (status = 'running' AND lease_expires < {{NOW}}))
                 ORDER BY id {lock} LIMIT 1)
             RETURNING {COLUMNS}",
            lock = if self.is_shared() {
                "FOR UPDATE SKIP LOCKED"
            } else {
                ""
            }
        );
        let row = match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                c.query_row(
                    &for_sqlite(&sql),
                    params![tok, seconds, who, self.study],
                    sqlite_row,
                )
                .optional()
            })?,
            Backend::Postgres(pg) => {
                let sql = for_pg(&sql);
                pg.with(&self.path, |c| {
                    Ok(c.query_opt(&sql, &[&tok, &seconds, &who, &self.study])?
                        .map(|r| pg_row(&r)))
                })?
            }
        };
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
        let sql = "UPDATE evaluations SET lease_expires = {NOW} + ?3
             WHERE id = ?1 AND lease_token = ?2 AND status = 'running' AND lease_expires >= {NOW}";
        let n = match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                c.execute(
                    &for_sqlite(sql),
                    params![lease.id, lease.token, lease.seconds],
                )
            })?,
            Backend::Postgres(pg) => {
                let sql = for_pg(sql);
                pg.with(&self.path, |c| {
                    c.execute(&sql, &[&lease.id, &lease.token, &lease.seconds])
                })? as usize
            }
        };
        Ok(n == 1)
    }

    /// Records the result of a claimed evaluation, in one statement that succeeds only while `lease` holds.
    /// Returns false when the result was refused (the lease was lost: the row is someone else's now).
    pub fn complete_leased(&self, lease: &Lease, e: &Evaluation) -> Result<bool, StoreError> {
        let sql = format!(
            "UPDATE evaluations SET {UPDATE_RESULT}
             WHERE id = ?1 AND lease_token = ?2 AND status = 'running' AND lease_expires >= {{NOW}}"
        );
        let p = ResultParams::of(e);
        let n = match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                c.execute(
                    &for_sqlite(&sql),
                    params![
                        lease.id,
                        lease.token,
                        p.status,
                        e.score,
                        p.metrics,
                        p.episodes,
                        e.wall_s,
                        e.error,
                        e.score_se,
                        e.return_mean,
                        e.return_se,
                        e.rotation_mean,
                        e.rotation_se,
                        p.pair_values
                    ],
                )
            })?,
            Backend::Postgres(pg) => {
                let sql = for_pg(&sql);
                let done = pg.with(&self.path, |c| {
                    c.execute(
                        &sql,
                        &[
                            &lease.id,
                            &lease.token,
                            &p.status,
                            &e.score,
                            &p.metrics,
                            &p.episodes,
                            &e.wall_s,
                            &e.error,
                            &e.score_se,
                            &e.return_mean,
                            &e.return_se,
                            &e.rotation_mean,
                            &e.rotation_se,
                            &p.pair_values,
                        ],
                    )
                })?;
                if done == 0 {
                    // The update may have committed on a connection that broke before its answer arrived; then
                    // the row is done, by this very result, and nothing was refused.
                    let same = pg.with(&self.path, |c| {
                        Ok(c.query_opt(
                            "SELECT 1 FROM evaluations WHERE id = $1 AND status = $2 AND finished_at IS NOT NULL
                             AND wall_s IS NOT DISTINCT FROM $3 AND worker = $4",
                            &[&lease.id, &p.status, &e.wall_s, &worker_name()],
                        )?
                        .is_some())
                    })?;
                    usize::from(same)
                } else {
                    done as usize
                }
            }
        };
        if n == 1 {
            self.announce();
        }
        Ok(n == 1)
    }

    /// Records the result of an evaluation that is not done yet, without a lease (one-process use: tests and
    /// tools). An error when the row is already done.
    pub fn complete(&self, e: &Evaluation) -> Result<(), StoreError> {
        let row = self.get(&e.search, e.step)?;
        let lease = match row {
            Some(r) if !r.status.is_done() => self.claim_any_holder(r.id)?,
            _ => None,
        };
        match lease {
            Some(l) if self.complete_leased(&l, e)? => Ok(()),
            _ => Err(StoreError::Mismatch {
                path: self.path.clone(),
                problem: format!("no pending evaluation {}#{} to complete", e.search, e.step),
            }),
        }
    }

    /// Stores done row `row` again as the same step of search `search` and returns the stored copy: the very
    /// evaluation under a second name, so that a deterministic evaluation is not run twice. A no-op when that
    /// row is already done.
    pub fn copy_done(&self, row: &Evaluation, search: &str) -> Result<Evaluation, StoreError> {
        if let Some(done) = self.get(search, row.step)?.filter(|r| r.status.is_done()) {
            return Ok(done);
        }
        let mut copy = row.clone();
        copy.search = search.into();
        self.insert_pending(&copy)?;
        self.complete(&copy)?;
        self.get(search, row.step)?
            .ok_or_else(|| StoreError::Mismatch {
                path: self.path.clone(),
                problem: format!("copy {search}#{} not stored", row.step),
            })
    }

    /// Takes row `id` whoever holds it (for [`Store::complete`]).
    fn claim_any_holder(&self, id: i64) -> Result<Option<Lease>, StoreError> {
        let tok = token();
        let sql = "UPDATE evaluations SET status = 'running', lease_token = ?2, lease_expires = {NOW} + 60,
             worker = ?3 WHERE id = ?1 AND status IN ('pending', 'running')";
        let n = match &self.backend {
            Backend::Sqlite(c) => self.lite(c, |c| {
                c.execute(&for_sqlite(sql), params![id, tok, worker_name()])
            })?,
            Backend::Postgres(pg) => {
                let sql = for_pg(sql);
                pg.with(&self.path, |c| {
                    c.execute(&sql, &[&id, &tok, &worker_name()])
                })? as usize
            }
        };
        Ok((n == 1).then_some(Lease {
            id,
            token: tok,
            seconds: 60.0,
        }))
    }

    /// Runs `f` while holding the study's proposal lock, so that two processes never propose at once
    /// (PostgreSQL: a transaction-scoped advisory lock keyed by the study; SQLite: one process, no lock needed).
    pub fn with_proposal_lock<T>(&self, f: impl FnOnce() -> T) -> Result<T, StoreError> {
        let Backend::Postgres(pg) = &self.backend else {
            return Ok(f());
        };
        let key = fnv(&self.study) as i64;
        let wrap = |source| StoreError::Postgres {
            path: self.path.clone(),
            source,
        };
        // A session-level lock on a connection of its own: the proposer's queries use the shared one meanwhile.
        let mut lock = postgres::Client::connect(&pg.url, postgres::NoTls).map_err(wrap)?;
        lock.execute("SELECT pg_advisory_lock($1)", &[&key])
            .map_err(wrap)?;
        let out = f();
        // Ending the session would release the lock too; unlocking first does not wait for the socket to close.
        let _ = lock.execute("SELECT pg_advisory_unlock($1)", &[&key]);
        Ok(out)
    }
}

enum SelectArgs {
    None,
    Search(String),
    Step(String, i64),
}

/// FNV-1a of a string: a stable advisory-lock key per study.
fn fnv(s: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// A store URL without its password, for messages.
fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let cred = &url[s + 3..at];
            match cred.find(':') {
                Some(c) => format!("{}{}:***{}", &url[..s + 3], &cred[..c], &url[at..]),
                None => url.into(),
            }
        }
        _ => url.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pending(step: i64) -> Evaluation {
        Evaluation {
            search: "stage2".into(),
            step,
            stage: 2,
            design: serde_json::json!({"kp": 12.0}),
            x: vec![0.5],
            seeds: vec![1, 2],
            objects: vec!["cube".into()],
            controller: serde_json::json!({"name": "mppi"}),
            objective: "rotation".into(),
            ..Evaluation::default()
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
        done.pair_values = Some(
            serde_json::json!([{"object": "cube", "seed": 1, "rotation": -3.0},
            {"object": "cube", "seed": 2, "rotation": -4.0}]),
        );
        store.complete(&done).unwrap();
        assert!(
            store.complete(&done).is_err(),
            "a completed row is not completed twice"
        );
        store.insert_pending(&pending(0)).unwrap();
        drop(store);
        let store = Store::open(dir.path()).unwrap();
        let row = store.get("stage2", 0).unwrap().unwrap();
        assert_eq!(
            (row.status, row.score, row.x.clone()),
            (EvalStatus::Ok, Some(-3.5), vec![0.5])
        );
        // The per-pair values and the standard error come back as written, with the objective of the pending row.
        assert_eq!(
            (row.score_se, row.objective.as_str()),
            (Some(0.5), "rotation")
        );
        // A proposal's read: the same row without its large fields.
        assert_eq!(
            store.search_light("stage2").unwrap(),
            vec![Evaluation {
                metrics: None,
                episodes: None,
                pair_values: None,
                proposal: None,
                ..row.clone()
            }]
        );
        assert_eq!(row.pair_values.unwrap()[1]["rotation"], -4.0);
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
        done.pair_values =
            Some(serde_json::json!([{"object": "cube", "seed": 1, "rotation": 1.25}]));
        store.complete(&done).unwrap();
        let original = store.get("stage2", 3).unwrap().unwrap();
        let copy = store.copy_done(&original, "stage3/best/mppi").unwrap();
        assert_eq!(
            (copy.search.as_str(), copy.step, copy.status, copy.score),
            ("stage3/best/mppi", 3, EvalStatus::Ok, Some(1.25))
        );
        assert_eq!(copy.pair_values, original.pair_values);
        assert_ne!(copy.id, original.id, "a row of its own");
        // Again (a resumed run): the stored copy, not a second row.
        let again = store.copy_done(&original, "stage3/best/mppi").unwrap();
        assert_eq!(again.id, copy.id);
        assert_eq!(store.search("stage3/best/mppi").unwrap().len(), 1);
    }

    #[test]
    fn a_lost_lease_refuses_the_late_result() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store.insert_pending(&pending(0)).unwrap();
        let id = store.get("stage2", 0).unwrap().unwrap().id;
        let first = store.claim(id, 60.0).unwrap().unwrap();
        assert!(store.heartbeat(&first).unwrap());
        // A second claim (SQLite: an interrupted run's row is taken over) invalidates the first token.
        let second = store.claim(id, 60.0).unwrap().unwrap();
        assert!(
            store.claim_next(60.0).unwrap().is_none(),
            "a held row is not handed out"
        );
        let row = store.get("stage2", 0).unwrap().unwrap();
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
        let row = store.get("stage2", 0).unwrap().unwrap();
        assert_eq!(
            (row.status, row.score, row.attempts),
            (EvalStatus::Ok, Some(1.0), 2)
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
        assert_eq!(
            redact("postgresql://u:secret@h:5/db"),
            "postgresql://u:***@h:5/db"
        );
        assert_eq!(for_pg("a = ?1 AND b = ?12 ?"), "a = $1 AND b = $12 ?");
    }
}
