//! The run store: one SQLite database per run directory, holding every evaluation and the resolved config.
//!
//! The store owns the search loop (ask/tell): before an evaluation runs, its design is written as a `pending`
//! row; when it finishes the row becomes `ok`, `failed` or `diverged` with its metrics, in one transaction. A run
//! killed at any moment and started again finds its completed rows and re-runs only the pending one, so no
//! completed evaluation is lost or repeated.

use rusqlite::{Connection, OptionalExtension, params};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Mutex;

/// Errors of the store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("run store {path}: {source}")]
    Sqlite {
        path: String,
        source: rusqlite::Error,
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
        !matches!(self, StoreError::Sqlite { .. } | StoreError::Lock { .. })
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
    pub controller: serde_json::Value,
    /// `pending`, `ok`, `failed` or `diverged`.
    pub status: String,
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
    /// Mean and standard error of the rotation score (rad; see `pipeline::rotation_score`) over the pairs.
    pub rotation_mean: Option<f64>,
    pub rotation_se: Option<f64>,
    /// Per pair: `{"object", "seed", "return", "rotation", "status"}`, in the order of `objects` × `seeds`.
    pub pair_values: Option<serde_json::Value>,
    pub metrics: Option<serde_json::Value>,
    pub episodes: Option<serde_json::Value>,
    pub wall_s: Option<f64>,
    pub error: Option<String>,
    pub finished_at: Option<String>,
}

/// The store of one run directory.
pub struct Store {
    conn: Mutex<Connection>,
    path: String,
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS evaluations (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    search TEXT NOT NULL,
    step INTEGER NOT NULL,
    stage INTEGER NOT NULL,
    design TEXT NOT NULL,
    x TEXT NOT NULL,
    seeds TEXT NOT NULL,
    objects TEXT NOT NULL,
    controller TEXT NOT NULL,
    status TEXT NOT NULL,
    objective TEXT NOT NULL DEFAULT '',
    score REAL,
    score_se REAL,
    return_mean REAL,
    return_se REAL,
    rotation_mean REAL,
    rotation_se REAL,
    pair_values TEXT,
    metrics TEXT,
    episodes TEXT,
    wall_s REAL,
    error TEXT,
    finished_at TEXT,
    UNIQUE (search, step)
);
";

impl Store {
    /// Opens (creating if needed) `runs.sqlite` in `dir`.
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
        conn.execute_batch(SCHEMA).map_err(wrap)?;
        // A store written before the per-pair scores existed has no such columns: say so instead of failing later.
        if conn
            .prepare("SELECT objective, score_se, pair_values FROM evaluations LIMIT 0")
            .is_err()
        {
            return Err(StoreError::Mismatch {
                path: p,
                problem: "this run store was written by an older dexco (no per-pair scores); use a new --out directory".into(),
            });
        }
        Ok(Store {
            conn: Mutex::new(conn),
            path: p,
        })
    }

    fn err(&self, source: rusqlite::Error) -> StoreError {
        StoreError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Connection> {
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Stores the resolved config the first time; afterwards checks that a resumed run uses the same one.
    pub fn pin_config(&self, config_toml: &str) -> Result<(), StoreError> {
        let conn = self.lock();
        let old: Option<String> = conn
            .query_row("SELECT value FROM meta WHERE key = 'config'", [], |r| {
                r.get(0)
            })
            .optional()
            .map_err(|e| self.err(e))?;
        match old {
            None => {
                conn.execute(
                    "INSERT INTO meta (key, value) VALUES ('config', ?1)",
                    [config_toml],
                )
                .map_err(|e| self.err(e))?;
                Ok(())
            }
            Some(old) if old == config_toml => Ok(()),
            Some(_) => Err(StoreError::Mismatch {
                path: self.path.clone(),
                problem:
                    "this run directory holds a run of another config; use a new --out directory"
                        .into(),
            }),
        }
    }

    /// Stores a named JSON document (e.g. the stage-1 results), replacing an older one.
    pub fn set_meta(&self, key: &str, value: &serde_json::Value) -> Result<(), StoreError> {
        self.lock()
            .execute(
                "INSERT OR REPLACE INTO meta (key, value) VALUES (?1, ?2)",
                params![key, value.to_string()],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// A named JSON document, if stored.
    pub fn meta(&self, key: &str) -> Result<Option<serde_json::Value>, StoreError> {
        let text: Option<String> = self
            .lock()
            .query_row("SELECT value FROM meta WHERE key = ?1", [key], |r| r.get(0))
            .optional()
            .map_err(|e| self.err(e))?;
        Ok(text.and_then(|t| serde_json::from_str(&t).ok()))
    }

    /// The stored config, if any.
    pub fn config(&self) -> Result<Option<String>, StoreError> {
        self.lock()
            .query_row("SELECT value FROM meta WHERE key = 'config'", [], |r| {
                r.get(0)
            })
            .optional()
            .map_err(|e| self.err(e))
    }

    /// The evaluation at (`search`, `step`), if stored.
    pub fn get(&self, search: &str, step: i64) -> Result<Option<Evaluation>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn
            .prepare_cached(&format!("{SELECT} WHERE search = ?1 AND step = ?2"))
            .map_err(|e| self.err(e))?;
        stmt.query_row(params![search, step], row_to_eval)
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Every evaluation of a search, by step.
    pub fn search(&self, search: &str) -> Result<Vec<Evaluation>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn
            .prepare_cached(&format!("{SELECT} WHERE search = ?1 ORDER BY step"))
            .map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map([search], row_to_eval)
            .map_err(|e| self.err(e))?;
        rows.collect::<Result<Vec<_>, _>>().map_err(|e| self.err(e))
    }

    /// Every evaluation, by id.
    pub fn all(&self) -> Result<Vec<Evaluation>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn
            .prepare_cached(&format!("{SELECT} ORDER BY id"))
            .map_err(|e| self.err(e))?;
        let rows = stmt.query_map([], row_to_eval).map_err(|e| self.err(e))?;
        rows.collect::<Result<Vec<_>, _>>().map_err(|e| self.err(e))
    }

    /// Writes a pending evaluation (the design chosen, not yet run). An existing row is left as it is.
    pub fn insert_pending(&self, e: &Evaluation) -> Result<(), StoreError> {
        let conn = self.lock();
        conn.execute(
            "INSERT OR IGNORE INTO evaluations (search, step, stage, design, x, seeds, objects, controller, status,
             objective) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, 'pending', ?9)",
            params![
                e.search,
                e.step,
                e.stage,
                e.design.to_string(),
                serde_json::to_string(&e.x).unwrap_or_default(),
                serde_json::to_string(&e.seeds).unwrap_or_default(),
                serde_json::to_string(&e.objects).unwrap_or_default(),
                e.controller.to_string(),
                e.objective,
            ],
        )
        .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Records the result of a pending evaluation, in one transaction.
    pub fn complete(&self, e: &Evaluation) -> Result<(), StoreError> {
        let mut conn = self.lock();
        let tx = conn.transaction().map_err(|e| self.err(e))?;
        let n = tx
            .execute(
                "UPDATE evaluations SET status = ?3, score = ?4, metrics = ?5, episodes = ?6, wall_s = ?7, error = ?8,
                 score_se = ?9, return_mean = ?10, return_se = ?11, rotation_mean = ?12, rotation_se = ?13,
                 pair_values = ?14, finished_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
                 WHERE search = ?1 AND step = ?2 AND status = 'pending'",
                params![
                    e.search,
                    e.step,
                    e.status,
                    e.score,
                    e.metrics.as_ref().map(|m| m.to_string()),
                    e.episodes.as_ref().map(|m| m.to_string()),
                    e.wall_s,
                    e.error,
                    e.score_se,
                    e.return_mean,
                    e.return_se,
                    e.rotation_mean,
                    e.rotation_se,
                    e.pair_values.as_ref().map(|m| m.to_string()),
                ],
            )
            .map_err(|e| self.err(e))?;
        if n != 1 {
            return Err(StoreError::Mismatch {
                path: self.path.clone(),
                problem: format!("no pending evaluation {}#{} to complete", e.search, e.step),
            });
        }
        tx.commit().map_err(|e| self.err(e))
    }
}

const SELECT: &str =
    "SELECT id, search, step, stage, design, x, seeds, objects, controller, status, score, metrics,
    episodes, wall_s, error, finished_at, objective, score_se, return_mean, return_se, rotation_mean,
    rotation_se, pair_values FROM evaluations";

fn json<T: serde::de::DeserializeOwned + Default>(s: Option<String>) -> T {
    s.and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

fn row_to_eval(r: &rusqlite::Row) -> rusqlite::Result<Evaluation> {
    Ok(Evaluation {
        id: r.get(0)?,
        search: r.get(1)?,
        step: r.get(2)?,
        stage: r.get(3)?,
        design: json(r.get(4)?),
        x: json(r.get(5)?),
        seeds: json(r.get(6)?),
        objects: json(r.get(7)?),
        controller: json(r.get(8)?),
        status: r.get(9)?,
        score: r.get(10)?,
        metrics: r
            .get::<_, Option<String>>(11)?
            .and_then(|s| serde_json::from_str(&s).ok()),
        episodes: r
            .get::<_, Option<String>>(12)?
            .and_then(|s| serde_json::from_str(&s).ok()),
        wall_s: r.get(13)?,
        error: r.get(14)?,
        finished_at: r.get(15)?,
        objective: r.get(16)?,
        score_se: r.get(17)?,
        return_mean: r.get(18)?,
        return_se: r.get(19)?,
        rotation_mean: r.get(20)?,
        rotation_se: r.get(21)?,
        pair_values: r
            .get::<_, Option<String>>(22)?
            .and_then(|s| serde_json::from_str(&s).ok()),
    })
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
            status: "pending".into(),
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
        done.status = "ok".into();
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
            (row.status.as_str(), row.score, row.x.clone()),
            ("ok", Some(-3.5), vec![0.5])
        );
        // The per-pair values and the standard error come back as written, with the objective of the pending row.
        assert_eq!(
            (row.score_se, row.objective.as_str()),
            (Some(0.5), "rotation")
        );
        assert_eq!(row.pair_values.unwrap()[1]["rotation"], -4.0);
        assert!(store.pin_config("a = 2").is_err());
        store.pin_config("a = 1").unwrap();
    }
}
