//! The shared back end: a PostgreSQL server (`--store postgresql://…`), for workers on many machines (SQLite's
//! locking is unsafe over NFS). It reconnects when the server goes away, locks proposals across processes, and
//! tells the other processes of each change on a LISTEN/NOTIFY channel.

use super::rows::{self, Column, Kind, Value};
use super::storage::{Changes, Dialect, ProposalLock, Storage};
use super::{Evaluation, Lease, StoreError};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The channel on which a store announces changes (payload: the study) — a pending row written, a result
/// stored, the study finished — so that an idle worker claims a new row, and a coordinator sees a worker's
/// result, within milliseconds rather than at its next poll.
const CHANNEL: &str = "dexco_changes";

const DIALECT: Dialect = Dialect {
    now: "extract(epoch from clock_timestamp())::double precision",
    stamp: "to_char(clock_timestamp() AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"')",
    skip_locked: "FOR UPDATE SKIP LOCKED",
    dollar: true,
};

/// A PostgreSQL store: a connection that reconnects, with back-off, when the server goes away (a restart, a
/// crash).
pub(crate) struct Postgres {
    url: String,
    /// The URL without its password, for messages.
    path: String,
    client: Mutex<Option<postgres::Client>>,
    /// How long to keep trying to reach the server before an operation fails.
    patience: Duration,
    /// Set when the store is dropped: stops its listener thread, if one was started.
    listening: Mutex<Option<Arc<AtomicBool>>>,
}

impl Drop for Postgres {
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

impl Postgres {
    /// Connects to `url`, creating the tables if needed, and refuses a store of another schema version
    /// ([`rows::SCHEMA_VERSION`]). `patience` is how long an operation keeps reconnecting while the server is
    /// away.
    pub fn connect(url: &str, patience: Duration) -> Result<Postgres, StoreError> {
        if let Err(e) = url.parse::<postgres::Config>() {
            return Err(StoreError::Refused {
                path: redact(url),
                reason: reason(&e),
            });
        }
        let pg = Postgres {
            url: url.into(),
            path: redact(url),
            client: Mutex::new(None),
            patience,
            listening: Mutex::new(None),
        };
        let schema = rows::schema("BIGSERIAL PRIMARY KEY", "DOUBLE PRECISION");
        let version = rows::SCHEMA_VERSION;
        let (recorded, columns) = pg.with(|c| {
            // Two processes creating the tables at once would race on the catalogue: serialise them.
            let mut tx = c.transaction()?;
            tx.execute("SELECT pg_advisory_xact_lock(7046710)", &[])?;
            // None: no table yet; Some(None): a table that records no version (made before versions were).
            let recorded: Option<Option<u32>> = tx
                .query_opt(
                    "SELECT obj_description(to_regclass('evaluations'), 'pg_class')
                     WHERE to_regclass('evaluations') IS NOT NULL",
                    &[],
                )?
                .map(|r| r.get::<_, Option<String>>(0).as_deref().and_then(rows::version_of_comment));
            if let Some(Some(v)) = recorded
                && v != version
            {
                // Another version's store: refused below, nothing written to it.
                tx.commit()?;
                return Ok((Some(v), Vec::new()));
            }
            tx.batch_execute(&schema)?;
            if recorded.is_none() {
                tx.batch_execute(&format!(
                    "COMMENT ON TABLE evaluations IS '{}'",
                    rows::version_comment(version)
                ))?;
            }
            let columns: Vec<String> = tx
                .query(
                    "SELECT table_name || '.' || column_name FROM information_schema.columns
                     WHERE table_schema = current_schema() AND table_name IN ('evaluations', 'meta')",
                    &[],
                )?
                .iter()
                .map(|r| r.get(0))
                .collect();
            tx.commit()?;
            Ok((recorded.unwrap_or(Some(version)), columns))
        })?;
        rows::check_version(
            &pg.path,
            recorded,
            rows::has_every_column(columns.iter().map(String::as_str)),
            "use another database, or the dexco that wrote it",
        )?;
        Ok(pg)
    }

    fn error(&self, source: postgres::Error) -> StoreError {
        StoreError::Postgres {
            path: self.path.clone(),
            source,
        }
    }

    /// Runs `f` on the connection, reconnecting with exponential back-off (0.05 s doubling to 2 s) while the
    /// server is unreachable, for up to `patience`.
    fn with<T>(
        &self,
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
                    Err(e) => return Err(self.error(e)),
                },
                None => match postgres::Client::connect(&self.url, postgres::NoTls) {
                    Ok(c) => {
                        *guard = Some(c);
                        continue;
                    }
                    Err(e) if is_permanent(&e) => {
                        return Err(StoreError::Refused {
                            path: self.path.clone(),
                            reason: reason(&e),
                        });
                    }
                    Err(e) => e,
                },
            };
            drop(guard);
            if began.elapsed() > self.patience {
                return Err(self.error(failure));
            }
            tracing::warn!(
                "run store {}: {}; retrying in {wait:?}",
                self.path,
                reason(&failure)
            );
            std::thread::sleep(wait);
            wait = (wait * 2).min(Duration::from_secs(2));
        }
    }
}

/// `params` as the driver binds them.
fn bind(params: &[Value]) -> Vec<&(dyn postgres::types::ToSql + Sync)> {
    params
        .iter()
        .map(|v| match v {
            Value::Int(i) => i as &(dyn postgres::types::ToSql + Sync),
            Value::Real(r) => r,
            Value::Text(t) => t,
        })
        .collect()
}

fn read(r: &postgres::Row, i: usize, kind: Kind) -> Result<Value, postgres::Error> {
    Ok(match kind {
        Kind::Int => Value::Int(r.try_get(i)?),
        Kind::Real => Value::Real(r.try_get(i)?),
        Kind::Text => Value::Text(r.try_get(i)?),
    })
}

/// A session-level advisory lock on a connection of its own (the proposer's queries use the shared one
/// meanwhile), released when dropped.
struct AdvisoryLock {
    client: postgres::Client,
    key: i64,
}

impl Drop for AdvisoryLock {
    fn drop(&mut self) {
        // Ending the session would release the lock too; unlocking first does not wait for the socket to close.
        let _ = self
            .client
            .execute("SELECT pg_advisory_unlock($1)", &[&self.key]);
    }
}

impl Storage for Postgres {
    fn path(&self) -> &str {
        &self.path
    }

    fn is_shared(&self) -> bool {
        true
    }

    fn execute(&self, sql: &str, params: &[Value]) -> Result<usize, StoreError> {
        let sql = DIALECT.sql(sql);
        let n = self.with(|c| c.execute(&sql, &bind(params)))?;
        Ok(n as usize)
    }

    fn evaluations(
        &self,
        sql: &str,
        params: &[Value],
        columns: &[&'static Column],
    ) -> Result<Vec<Evaluation>, StoreError> {
        let sql = DIALECT.sql(sql);
        let rows = self.with(|c| {
            c.query(&sql, &bind(params))?
                .iter()
                .map(|r| rows::evaluation(columns, |i, kind| read(r, i, kind)))
                .collect()
        })?;
        rows::typed(self.path(), rows)
    }

    fn text(&self, sql: &str, params: &[Value]) -> Result<Option<String>, StoreError> {
        let sql = DIALECT.sql(sql);
        self.with(|c| {
            c.query_opt(&sql, &bind(params))?
                .map(|r| r.try_get(0))
                .transpose()
        })
    }

    fn stored_anyway(&self, lease: &Lease, e: &Evaluation) -> Result<bool, StoreError> {
        // The update may have committed on a connection that broke before its answer arrived; then the row is
        // done, by this very result, and nothing was refused.
        let status = e.status.as_str();
        let who = super::worker_name();
        self.with(|c| {
            Ok(c.query_opt(
                "SELECT 1 FROM evaluations WHERE id = $1 AND status = $2 AND finished_at IS NOT NULL
                 AND wall_s IS NOT DISTINCT FROM $3 AND worker = $4",
                &[&lease.id, &status, &e.wall_s, &who],
            )?
            .is_some())
        })
    }

    fn lock_proposals(&self, study: &str) -> Result<ProposalLock, StoreError> {
        let key = fnv(study) as i64;
        let mut client =
            postgres::Client::connect(&self.url, postgres::NoTls).map_err(|e| self.error(e))?;
        client
            .execute("SELECT pg_advisory_lock($1)", &[&key])
            .map_err(|e| self.error(e))?;
        Ok(Box::new(AdvisoryLock { client, key }))
    }

    fn notify(&self, study: &str) {
        let mut guard = self.client.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(c) = guard.as_mut() {
            let _ = c.execute("SELECT pg_notify($1, $2)", &[&CHANNEL, &study]);
        }
    }

    fn listen(&self, study: &str, changes: &Arc<Changes>) {
        let mut listening = self.listening.lock().unwrap_or_else(|e| e.into_inner());
        if listening.is_none() {
            let stop = Arc::new(AtomicBool::new(false));
            let (url, study, changes, flag) = (
                self.url.clone(),
                study.to_string(),
                changes.clone(),
                stop.clone(),
            );
            std::thread::spawn(move || listen(url, study, changes, flag));
            *listening = Some(stop);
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

/// Whether a connection attempt failed for good: the server refused the credentials, the database or the role
/// (SQLSTATE class 28, invalid authorization; 3D000, unknown database), or demanded TLS, which dexco does not
/// speak. A lost or refused connection and a server starting up stay transient.
fn is_permanent(e: &postgres::Error) -> bool {
    match e.code() {
        Some(c) => c.code().starts_with("28") || c.code() == "3D000",
        None => {
            let text = reason(e);
            text.contains("TLS") || text.contains("SSL") || text.contains("invalid configuration")
        }
    }
}

/// A PostgreSQL error as one line: the server's own message and SQLSTATE when it sent one (the driver's display
/// says only "db error"), else the driver's words with their cause.
pub(super) fn reason(e: &postgres::Error) -> String {
    if let Some(db) = e.as_db_error() {
        return format!("{} (SQLSTATE {})", db.message(), db.code().code());
    }
    let mut text = e.to_string();
    let mut cause = std::error::Error::source(e);
    while let Some(c) = cause {
        text.push_str(&format!(": {c}"));
        cause = c.source();
    }
    text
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

    #[test]
    fn a_url_loses_its_password_and_placeholders_their_question_marks() {
        assert_eq!(
            redact("postgresql://u:secret@h:5/db"),
            "postgresql://u:***@h:5/db"
        );
        assert_eq!(DIALECT.sql("a = ?1 AND b = ?12 ?"), "a = $1 AND b = $12 ?");
    }
}
