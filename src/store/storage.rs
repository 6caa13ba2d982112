//! The storage interface: the row operations of a run store, written once over the few primitives each back end
//! provides (run a statement, read evaluations, read a text), in the SQL both back ends share. A back end
//! gives its [`Dialect`] and overrides what only it can do (PostgreSQL: the proposal lock, the change feed,
//! the check of a result whose answer was lost).

use super::rows::{self, Column, Value};
use super::{Evaluation, Lease, StoreError};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// What differs in the text of a statement between back ends. Statements are written with `?N` placeholders,
/// `{NOW}` (the database's clock, s since the epoch: leases are timed by the server, so the workers' clocks
/// need not agree), `{STAMP}` (the same clock as ISO-8601 text) and `{SKIP_LOCKED}` (how a claim skips rows
/// another transaction holds).
pub(crate) struct Dialect {
    pub now: &'static str,
    pub stamp: &'static str,
    pub skip_locked: &'static str,
    /// Whether placeholders are written `$N` rather than `?N`.
    pub dollar: bool,
}

impl Dialect {
    /// `sql` in this dialect.
    pub fn sql(&self, sql: &str) -> String {
        let mut out = String::with_capacity(sql.len());
        let mut chars = sql.chars().peekable();
        while let Some(c) = chars.next() {
            if self.dollar && c == '?' && chars.peek().is_some_and(|d| d.is_ascii_digit()) {
                out.push('$');
            } else {
                out.push(c);
            }
        }
        out.replace("{NOW}", self.now)
            .replace("{STAMP}", self.stamp)
            .replace("{SKIP_LOCKED}", self.skip_locked)
    }
}

/// Which evaluations of a study a read returns.
pub(crate) enum Rows<'a> {
    /// All, by id.
    All,
    /// A search's, by step.
    Search(&'a str),
    /// The one at a search's step.
    Step(&'a str, i64),
}

/// A hold on a study's proposal lock, released when dropped.
pub(crate) type ProposalLock = Box<dyn std::any::Any>;

/// A count of the changes this process has seen to its study (its own writes, its freed evaluation slots, and —
/// on PostgreSQL — other processes' writes as notified), with a condition variable to wait for the next one. A
/// waiter reads the count, looks at the store, and waits only if the count has not moved since: no change
/// between the look and the wait is missed.
#[derive(Default)]
pub(crate) struct Changes {
    count: Mutex<u64>,
    moved: Condvar,
}

impl Changes {
    /// Counts a change and wakes the waiters.
    pub fn bump(&self) {
        *self.count.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        self.moved.notify_all();
    }

    /// The count so far.
    pub fn now(&self) -> u64 {
        *self.count.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Waits until the count differs from `seen`, or `timeout`.
    pub fn wait(&self, seen: u64, timeout: Duration) {
        let count = self.count.lock().unwrap_or_else(|e| e.into_inner());
        let _ = self
            .moved
            .wait_timeout_while(count, timeout, |c| *c == seen)
            .unwrap_or_else(|e| e.into_inner());
    }
}

/// A run store's back end (in the spirit of Optuna's `BaseStorage`). The required methods are the back end's
/// primitives; the provided ones are the row operations the [`super::Store`] facade offers, each statement
/// written once.
pub(crate) trait Storage: Send + Sync {
    /// Where the store is, for messages (a URL without its password).
    fn path(&self) -> &str;

    /// Whether processes share the store (PostgreSQL) rather than one owning it (SQLite).
    fn is_shared(&self) -> bool;

    /// Runs statement `sql` (shared text) with `params`; the number of rows it changed.
    fn execute(&self, sql: &str, params: &[Value]) -> Result<usize, StoreError>;

    /// Runs query `sql` (shared text) whose rows are `columns` of evaluations.
    fn evaluations(
        &self,
        sql: &str,
        params: &[Value],
        columns: &[&'static Column],
    ) -> Result<Vec<Evaluation>, StoreError>;

    /// Runs query `sql` (shared text) whose first column is text: the first row's, if any.
    fn text(&self, sql: &str, params: &[Value]) -> Result<Option<String>, StoreError>;

    /// Stores `value` under `key` unless the study has the key already; whether it was stored.
    fn insert_meta(&self, study: &str, key: &str, value: &str) -> Result<bool, StoreError> {
        let n = self.execute(
            "INSERT INTO meta (study, key, value) VALUES (?1, ?2, ?3) ON CONFLICT DO NOTHING",
            &[Value::Text(Some(study.into())), text(key), text(value)],
        )?;
        Ok(n == 1)
    }

    /// Stores `value` under `key`, replacing an older one.
    fn set_meta(&self, study: &str, key: &str, value: &str) -> Result<(), StoreError> {
        self.execute(
            "INSERT INTO meta (study, key, value) VALUES (?1, ?2, ?3)
             ON CONFLICT (study, key) DO UPDATE SET value = excluded.value",
            &[text(study), text(key), text(value)],
        )?;
        Ok(())
    }

    /// The text under `key`, if stored.
    fn meta(&self, study: &str, key: &str) -> Result<Option<String>, StoreError> {
        self.text(
            "SELECT value FROM meta WHERE study = ?1 AND key = ?2",
            &[text(study), text(key)],
        )
    }

    /// Deletes `key` of `study`, if stored.
    fn delete_meta(&self, study: &str, key: &str) -> Result<(), StoreError> {
        self.execute(
            "DELETE FROM meta WHERE study = ?1 AND key = ?2",
            &[text(study), text(key)],
        )?;
        Ok(())
    }

    /// Deletes every row of search `search` of `study` and every meta key that begins with `key_prefix`; the
    /// number of rows deleted.
    fn delete_search(
        &self,
        study: &str,
        search: &str,
        key_prefix: &str,
    ) -> Result<usize, StoreError> {
        let n = self.execute(
            "DELETE FROM evaluations WHERE study = ?1 AND search = ?2",
            &[text(study), text(search)],
        )?;
        let pattern = key_prefix
            .replace('\\', "\\\\")
            .replace('%', "\\%")
            .replace('_', "\\_")
            + "%";
        self.execute(
            "DELETE FROM meta WHERE study = ?1 AND key LIKE ?2 ESCAPE '\\'",
            &[text(study), text(&pattern)],
        )?;
        Ok(n)
    }

    /// A study of the store that has `key` in its meta, if any.
    fn study_with(&self, key: &str) -> Result<Option<String>, StoreError> {
        self.text(
            "SELECT study FROM meta WHERE key = ?1 ORDER BY study LIMIT 1",
            &[text(key)],
        )
    }

    /// Whether every study in the store is finished (and there is at least one).
    fn every_study_finished(&self) -> Result<bool, StoreError> {
        let all = self.text(
            "SELECT CASE WHEN count(*) > 0 AND count(*) = count(CASE WHEN f.value = 'true' THEN 1 END)
                 THEN 'true' ELSE 'false' END
             FROM meta m LEFT JOIN meta f ON f.study = m.study AND f.key = 'finished'
             WHERE m.key = 'config'",
            &[],
        )?;
        Ok(all.as_deref() == Some("true"))
    }

    /// The evaluations `rows` of `study`; without the heavy columns when `light`.
    fn select(&self, study: &str, rows: Rows, light: bool) -> Result<Vec<Evaluation>, StoreError> {
        let columns = rows::read_columns(light);
        let (filter, params) = match rows {
            Rows::All => ("ORDER BY id", vec![text(study)]),
            Rows::Search(s) => ("AND search = ?2 ORDER BY step", vec![text(study), text(s)]),
            Rows::Step(s, n) => (
                "AND search = ?2 AND step = ?3",
                vec![text(study), text(s), Value::Int(n)],
            ),
        };
        let sql = format!(
            "SELECT {} FROM evaluations WHERE study = ?1 {filter}",
            rows::names(&columns)
        );
        self.evaluations(&sql, &params, &columns)
    }

    /// Writes pending row `e` of `study` unless it exists; whether it was written.
    fn insert_pending(&self, study: &str, e: &Evaluation) -> Result<bool, StoreError> {
        let (sql, params) = rows::insert_pending(study, e);
        Ok(self.execute(&sql, &params)? == 1)
    }

    /// Writes done row `e` of `study`, evaluated by `worker`, unless a row of its step exists; whether it was
    /// written.
    fn insert_done(
        &self,
        study: &str,
        e: &Evaluation,
        worker: Option<&str>,
    ) -> Result<bool, StoreError> {
        let (sql, params) = rows::insert_done(study, e, worker);
        Ok(self.execute(&sql, &params)? == 1)
    }

    /// Gives row `lease.id` to `lease` (held by `who`) if nobody holds it: it is pending, or running on an
    /// expired lease — or, in a store one process owns, running at all (an interrupted run's row). Whether it
    /// was given.
    fn claim(&self, lease: &Lease, who: &str) -> Result<bool, StoreError> {
        let unheld = if self.is_shared() {
            "(status = 'pending' OR (status = 'running' AND lease_expires < {NOW}))"
        } else {
            "status IN ('pending', 'running')"
        };
        let sql = format!(
            "UPDATE evaluations SET status = 'running', lease_token = ?2,
             lease_expires = {{NOW}} + ?3, attempts = attempts + 1, worker = ?4
             WHERE id = ?1 AND {unheld}"
        );
        let params = [
            Value::Int(lease.id),
            text(&lease.token),
            Value::Real(Some(lease.seconds)),
            text(who),
        ];
        Ok(self.execute(&sql, &params)? == 1)
    }

    /// Gives the oldest row nobody holds — of `study`, or of any study when `study` is empty — to a lease of
    /// `token` for `seconds` held by `who`, and returns it. One statement on one table: in a shared store the
    /// row is locked by `{SKIP_LOCKED}`, so concurrent claimers each get a different row and none waits.
    fn claim_next(
        &self,
        study: &str,
        token: &str,
        seconds: f64,
        who: &str,
    ) -> Result<Option<Evaluation>, StoreError> {
        let columns = rows::read_columns(false);
        let sql = format!(
            "UPDATE evaluations SET status = 'running', lease_token = ?1, lease_expires = {{NOW}} + ?2,
             attempts = attempts + 1, worker = ?3
             WHERE id = (SELECT id FROM evaluations WHERE (?4 = '' OR study = ?4)
                 AND (status = 'pending' OR (status = 'running' AND lease_expires < {{NOW}}))
                 ORDER BY id {{SKIP_LOCKED}} LIMIT 1)
             RETURNING {}",
            rows::names(&columns)
        );
        let params = [
            text(token),
            Value::Real(Some(seconds)),
            text(who),
            text(study),
        ];
        Ok(self.evaluations(&sql, &params, &columns)?.pop())
    }

    /// Extends `lease` by its length; whether it still held.
    fn heartbeat(&self, lease: &Lease) -> Result<bool, StoreError> {
        let n = self.execute(
            "UPDATE evaluations SET lease_expires = {NOW} + ?3
             WHERE id = ?1 AND lease_token = ?2 AND status = 'running' AND lease_expires >= {NOW}",
            &[
                Value::Int(lease.id),
                text(&lease.token),
                Value::Real(Some(lease.seconds)),
            ],
        )?;
        Ok(n == 1)
    }

    /// Gives `lease` up: its row is pending again, free to claim at once, if the lease still held.
    fn release(&self, lease: &Lease) -> Result<(), StoreError> {
        self.execute(
            "UPDATE evaluations SET status = 'pending', lease_token = NULL, lease_expires = NULL
             WHERE id = ?1 AND lease_token = ?2 AND status = 'running'",
            &[Value::Int(lease.id), text(&lease.token)],
        )?;
        Ok(())
    }

    /// Stores `e`'s result in the row `lease` holds, in one statement that succeeds only while the lease holds;
    /// whether it was stored.
    fn complete_leased(&self, lease: &Lease, e: &Evaluation) -> Result<bool, StoreError> {
        let (sql, params) = rows::complete_leased(lease.id, &lease.token, e);
        if self.execute(&sql, &params)? == 1 {
            return Ok(true);
        }
        self.stored_anyway(lease, e)
    }

    /// Whether a result that [`Storage::complete_leased`]'s update did not report stored is stored all the same
    /// (by an update whose answer was lost with its connection).
    fn stored_anyway(&self, _lease: &Lease, _e: &Evaluation) -> Result<bool, StoreError> {
        Ok(false)
    }

    /// Gives row `id` to a 60 s lease of `token` held by `who`, whoever holds it, unless it is done.
    fn take_over(&self, id: i64, token: &str, who: &str) -> Result<bool, StoreError> {
        let n = self.execute(
            "UPDATE evaluations SET status = 'running', lease_token = ?2, lease_expires = {NOW} + 60,
             worker = ?3 WHERE id = ?1 AND status IN ('pending', 'running')",
            &[Value::Int(id), text(token), text(who)],
        )?;
        Ok(n == 1)
    }

    /// Takes `study`'s proposal lock, so that two processes never propose at once (none needed in a store one
    /// process owns).
    fn lock_proposals(&self, _study: &str) -> Result<ProposalLock, StoreError> {
        Ok(Box::new(()))
    }

    /// Tells the other processes of a shared store that `study` changed. Only saves them a poll: sent once, and
    /// failing to send it is not an error.
    fn notify(&self, _study: &str) {}

    /// Counts into `changes` the other processes' changes to `study` (any study when empty) from now on, if the
    /// back end is told of them; idempotent.
    fn listen(&self, _study: &str, _changes: &std::sync::Arc<Changes>) {}
}

fn text(s: &str) -> Value {
    Value::Text(Some(s.into()))
}
