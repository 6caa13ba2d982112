//! The embedded back end: `runs.sqlite` in a run directory, owned by the one process that holds the directory.

use super::rows::{self, Column, Kind, Value};
use super::storage::{Dialect, Storage};
use super::{Evaluation, StoreError};
use rusqlite::{Connection, OptionalExtension};
use std::path::Path;
use std::sync::Mutex;

const DIALECT: Dialect = Dialect {
    now: "((julianday('now') - 2440587.5) * 86400.0)",
    stamp: "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')",
    skip_locked: "",
    dollar: false,
};

/// A SQLite run store.
pub(crate) struct Sqlite {
    conn: Mutex<Connection>,
    path: String,
}

impl Sqlite {
    /// Opens (creating if needed) `runs.sqlite` in `dir`.
    pub fn open(dir: &Path) -> Result<Sqlite, StoreError> {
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
        // The version a store records (0: none, as in the stores made before versions were recorded); a store of
        // another version is refused before anything is written to it.
        let recorded: u32 = conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(|e| not_a_store(e.to_string()))?;
        const ADVICE: &str = "use a new --out directory";
        if recorded != 0 {
            rows::check_version(&p, Some(recorded), true, ADVICE)?;
        }
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(wrap)?;
        conn.pragma_update(None, "synchronous", "FULL")
            .map_err(wrap)?;
        conn.busy_timeout(std::time::Duration::from_secs(30))
            .map_err(wrap)?;
        let mut schema = rows::schema("INTEGER PRIMARY KEY AUTOINCREMENT", "REAL");
        if tables.is_empty() {
            schema += &format!("PRAGMA user_version = {};\n", rows::SCHEMA_VERSION);
        }
        conn.execute_batch(&schema).map_err(wrap)?;
        // A store written by an older dexco, before versions were recorded, lacks columns: say so instead of
        // failing later.
        let columns: Vec<String> = conn
            .prepare(
                "SELECT m.name || '.' || c.name FROM sqlite_master m, pragma_table_info(m.name) c
                 WHERE m.type = 'table'",
            )
            .and_then(|mut st| st.query_map([], |r| r.get(0))?.collect())
            .map_err(wrap)?;
        let recorded = if tables.is_empty() {
            Some(rows::SCHEMA_VERSION)
        } else {
            (recorded != 0).then_some(recorded)
        };
        rows::check_version(
            &p,
            recorded,
            rows::has_every_column(columns.iter().map(String::as_str)),
            ADVICE,
        )?;
        Ok(Sqlite {
            conn: Mutex::new(conn),
            path: p,
        })
    }

    fn with<T>(
        &self,
        f: impl FnOnce(&mut Connection) -> rusqlite::Result<T>,
    ) -> Result<T, StoreError> {
        let mut c = self.conn.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut c).map_err(|source| StoreError::Sqlite {
            path: self.path.clone(),
            source,
        })
    }
}

/// `params` as the driver binds them.
fn bind(params: &[Value]) -> Vec<&dyn rusqlite::ToSql> {
    params
        .iter()
        .map(|v| match v {
            Value::Int(i) => i as &dyn rusqlite::ToSql,
            Value::Real(r) => r,
            Value::Text(t) => t,
        })
        .collect()
}

fn read(r: &rusqlite::Row, i: usize, kind: Kind) -> rusqlite::Result<Value> {
    Ok(match kind {
        Kind::Int => Value::Int(r.get(i)?),
        Kind::Real => Value::Real(r.get(i)?),
        Kind::Text => Value::Text(r.get(i)?),
    })
}

impl Storage for Sqlite {
    fn path(&self) -> &str {
        &self.path
    }

    fn is_shared(&self) -> bool {
        false
    }

    fn execute(&self, sql: &str, params: &[Value]) -> Result<usize, StoreError> {
        self.with(|c| c.execute(&DIALECT.sql(sql), &bind(params)[..]))
    }

    fn evaluations(
        &self,
        sql: &str,
        params: &[Value],
        columns: &[&'static Column],
    ) -> Result<Vec<Evaluation>, StoreError> {
        let rows = self.with(|c| {
            let mut stmt = c.prepare_cached(&DIALECT.sql(sql))?;
            let rows = stmt.query_map(&bind(params)[..], |r| {
                rows::evaluation(columns, |i, kind| read(r, i, kind))
            })?;
            rows.collect()
        })?;
        rows::typed(&self.path, rows)
    }

    fn text(&self, sql: &str, params: &[Value]) -> Result<Option<String>, StoreError> {
        self.with(|c| {
            c.query_row(&DIALECT.sql(sql), &bind(params)[..], |r| r.get(0))
                .optional()
        })
    }
}
