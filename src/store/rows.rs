//! The `evaluations` table, listed once: each column's name, its type in the schema, and how a row of it
//! reads into and writes from an [`Evaluation`]. The schema, every statement's column list and the mapping of a
//! row either back end returns are derived from [`COLUMNS`], so a new column is one entry here (and a field of
//! [`Evaluation`]).

use super::{EvalStatus, Evaluation, RowError, StoreError};

/// A value as it crosses between an [`Evaluation`] and a back end: one of the three column types the tables
/// use. Each back end binds and reads these with its own driver.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Value {
    Int(i64),
    Real(Option<f64>),
    Text(Option<String>),
}

impl Value {
    fn int(self) -> i64 {
        match self {
            Value::Int(v) => v,
            _ => 0,
        }
    }

    fn real(self) -> Option<f64> {
        match self {
            Value::Real(v) => v,
            _ => None,
        }
    }

    fn text(self) -> Option<String> {
        match self {
            Value::Text(v) => v,
            _ => None,
        }
    }

    fn string(s: &str) -> Value {
        Value::Text(Some(s.into()))
    }
}

/// Which [`Value`] a column holds, so that a back end reads it with the right type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Int,
    Real,
    Text,
}

/// Which statement writes a column from an [`Evaluation`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Written {
    /// The insert of the pending row (what identifies the evaluation and everything an evaluator needs).
    Pending,
    /// The update that stores the result.
    Result,
    /// Neither: the key, or bookkeeping the statements write themselves (claims, the finishing time).
    Neither,
}

/// How a column maps to a field of [`Evaluation`].
pub(crate) struct Field {
    pub kind: Kind,
    written: Written,
    /// Left out of a light read ([`super::Store::search_light`]): large, and not needed to propose.
    heavy: bool,
    get: fn(&Evaluation) -> Value,
    /// Sets the field from its column, or says why the stored value is not one (the typed columns).
    set: fn(&mut Evaluation, Value) -> std::result::Result<(), RowError>,
}

/// One column of `evaluations`.
pub(crate) struct Column {
    pub name: &'static str,
    /// Its type in the schema: `{ID}` is the back end's auto-incrementing key, `{REAL}` its double.
    ty: &'static str,
    /// Its field of [`Evaluation`]; none for the study (the store's own) and the lease's token and expiry.
    pub field: Option<Field>,
}

/// A [`Column`] of the table: `column!(name, type)` for one without a field, else
/// `column!(name, type, written, codec field)` (and `heavy` for one a light read leaves out), where the codec
/// says how the field converts: `int` (`i64`), `real` (`Option<f64>`), `text` (`Option<String>`), `json` (any
/// serde type, stored as JSON text, its default when unreadable), `opt_json` (`Option<serde_json::Value>`),
/// `status` ([`EvalStatus`], as its text), `named` (a type of [`crate::protocol`] stored as its `Display` and
/// read by `FromStr`) or `typed_json` (a serde type stored as JSON text); the last two are errors when
/// unreadable ([`RowError`]).
macro_rules! column {
    ($name:literal, $ty:literal) => {
        Column { name: $name, ty: $ty, field: None }
    };
    ($name:literal, $ty:literal, $written:ident, $codec:ident $f:ident $(, $heavy:ident)?) => {
        Column {
            name: $name,
            ty: $ty,
            field: Some(Field {
                kind: column!(@kind $codec),
                written: Written::$written,
                heavy: column!(@heavy $($heavy)?),
                get: |e| column!(@get $codec, e.$f),
                set: |e, v| {
                    e.$f = column!(@set $codec, v);
                    Ok(())
                },
            }),
        }
    };
    (@heavy) => { false };
    (@heavy heavy) => { true };
    (@kind int) => { Kind::Int };
    (@kind real) => { Kind::Real };
    (@kind $other:ident) => { Kind::Text };
    (@get int, $v:expr) => { Value::Int($v) };
    (@get real, $v:expr) => { Value::Real($v) };
    (@get named, $v:expr) => { Value::Text(Some($v.to_string())) };
    (@get text, $v:expr) => { Value::Text($v.clone()) };
    (@get json, $v:expr) => { Value::Text(Some(serde_json::to_string(&$v).unwrap_or_default())) };
    (@get typed_json, $v:expr) => { column!(@get json, $v) };
    (@get opt_json, $v:expr) => { Value::Text($v.as_ref().map(|v| v.to_string())) };
    (@get status, $v:expr) => { Value::Text(Some($v.as_str().into())) };
    (@set int, $v:expr) => { $v.int() };
    (@set real, $v:expr) => { $v.real() };
    (@set named, $v:expr) => { $v.text().unwrap_or_default().parse()? };
    (@set typed_json, $v:expr) => { serde_json::from_str(&$v.text().unwrap_or_default())? };
    (@set text, $v:expr) => { $v.text() };
    (@set json, $v:expr) => { json($v.text()) };
    (@set opt_json, $v:expr) => { opt_json($v.text()) };
    // An unknown text can only come from another program writing the table: treat it as unfinished.
    (@set status, $v:expr) => {
        $v.text().and_then(|s| EvalStatus::parse(&s)).unwrap_or(EvalStatus::Pending)
    };
}

/// The columns of `evaluations`, in the order of the table on disk (which existing run stores have, so new
/// columns go at the end).
pub(crate) const COLUMNS: &[Column] = &[
    column!("id", "{ID}", Neither, int id),
    column!("study", "TEXT NOT NULL"),
    column!("search", "TEXT NOT NULL", Pending, named search),
    column!("step", "BIGINT NOT NULL", Pending, int step),
    column!("stage", "BIGINT NOT NULL", Pending, int stage),
    column!("design", "TEXT NOT NULL", Pending, json design),
    column!("x", "TEXT NOT NULL", Pending, json x),
    column!("seeds", "TEXT NOT NULL", Pending, json seeds),
    column!("objects", "TEXT NOT NULL", Pending, json objects),
    column!("controller", "TEXT NOT NULL", Pending, typed_json controller),
    // Written `pending` by the insert whatever the row's (see [`insert_pending`]).
    column!("status", "TEXT NOT NULL", Result, status status),
    column!("objective", "TEXT NOT NULL DEFAULT ''", Pending, named objective),
    column!("score", "{REAL}", Result, real score),
    column!("score_se", "{REAL}", Result, real score_se),
    column!("return_mean", "{REAL}", Result, real return_mean),
    column!("return_se", "{REAL}", Result, real return_se),
    column!("rotation_mean", "{REAL}", Result, real rotation_mean),
    column!("rotation_se", "{REAL}", Result, real rotation_se),
    column!("pair_values", "TEXT", Result, opt_json pair_values, heavy),
    column!("metrics", "TEXT", Result, opt_json metrics, heavy),
    column!("episodes", "TEXT", Result, opt_json episodes, heavy),
    column!("wall_s", "{REAL}", Result, real wall_s),
    column!("error", "TEXT", Result, text error),
    column!("finished_at", "TEXT", Neither, text finished_at),
    column!("attempts", "BIGINT NOT NULL DEFAULT 0", Neither, int attempts),
    column!("worker", "TEXT", Neither, text worker),
    column!("lease_token", "TEXT"),
    column!("lease_expires", "{REAL}"),
    column!("proposal", "TEXT", Pending, opt_json proposal, heavy),
];

fn json<T: serde::de::DeserializeOwned + Default>(s: Option<String>) -> T {
    s.and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

fn opt_json(s: Option<String>) -> Option<serde_json::Value> {
    s.and_then(|s| serde_json::from_str(&s).ok())
}

/// The version of the store's layout (the tables and columns of [`schema`]) this dexco writes and reads; raised
/// whenever a column is added, removed or changes meaning. A store records it when its tables are made (SQLite:
/// `PRAGMA user_version`; PostgreSQL: the comment on the `evaluations` table). A store made before versions
/// were recorded is version 1 when it has every column, and older otherwise.
pub const SCHEMA_VERSION: u32 = 1;

/// The text of the comment on PostgreSQL's `evaluations` table that records the schema version.
pub(crate) fn version_comment(version: u32) -> String {
    format!("dexco run store, schema version {version}")
}

/// The schema version a comment written by [`version_comment`] records, if it is one.
pub(crate) fn version_of_comment(comment: &str) -> Option<u32> {
    comment
        .strip_prefix("dexco run store, schema version ")?
        .parse()
        .ok()
}

/// Refuses a store of another schema version than [`SCHEMA_VERSION`]: `recorded` is the version the store
/// records (`None` when it records none), `every_column` whether it has every column this dexco reads, and
/// `advice` what the user can do instead.
pub(crate) fn check_version(
    path: &str,
    recorded: Option<u32>,
    every_column: bool,
    advice: &'static str,
) -> std::result::Result<(), StoreError> {
    let found = match recorded {
        Some(v) if v > SCHEMA_VERSION => format!("{v} (a newer dexco wrote it)"),
        Some(v) if v < SCHEMA_VERSION => v.to_string(),
        Some(_) | None if every_column => return Ok(()),
        Some(v) => format!("{v}, but it lacks columns"),
        None => format!("older than {SCHEMA_VERSION} (an older dexco wrote it: it lacks columns)"),
    };
    Err(StoreError::Version {
        path: path.into(),
        found,
        advice,
    })
}

/// Whether `have` (a back end's column names, `table.column`) holds every column this dexco reads.
pub(crate) fn has_every_column<'a>(have: impl IntoIterator<Item = &'a str>) -> bool {
    let have: std::collections::HashSet<&str> = have.into_iter().collect();
    have.contains("meta.study")
        && COLUMNS
            .iter()
            .all(|c| have.contains(format!("evaluations.{}", c.name).as_str()))
}

/// The schema, for a back end whose key type is `id` and whose double is `real`.
pub(crate) fn schema(id: &str, real: &str) -> String {
    let columns: String = COLUMNS
        .iter()
        .map(|c| format!("    {} {},\n", c.name, c.ty))
        .collect();
    format!(
        "
CREATE TABLE IF NOT EXISTS meta (study TEXT NOT NULL, key TEXT NOT NULL, value TEXT NOT NULL,
    PRIMARY KEY (study, key));
CREATE TABLE IF NOT EXISTS evaluations (
{columns}    UNIQUE (study, search, step)
);
CREATE INDEX IF NOT EXISTS evaluations_claimable ON evaluations (status, study);
"
    )
    .replace("{ID}", id)
    .replace("{REAL}", real)
}

/// The columns a read returns, each with its field: all of them, or (`light`) all but the heavy ones.
pub(crate) fn read_columns(light: bool) -> Vec<&'static Column> {
    COLUMNS
        .iter()
        .filter(|c| c.field.as_ref().is_some_and(|f| !(light && f.heavy)))
        .collect()
}

/// The names of `columns`, comma-separated, for a SELECT or RETURNING list.
pub(crate) fn names(columns: &[&Column]) -> String {
    columns
        .iter()
        .map(|c| c.name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// A row as read: its evaluation, or the row's id and why its typed columns do not read back.
pub(crate) type Read = std::result::Result<Evaluation, (i64, RowError)>;

/// The evaluation a row holds, its columns (`columns`, in order, the id first) read by `read(index, kind)`; the
/// fields of columns not read keep their defaults.
pub(crate) fn evaluation<E>(
    columns: &[&Column],
    mut read: impl FnMut(usize, Kind) -> std::result::Result<Value, E>,
) -> std::result::Result<Read, E> {
    let mut e = Evaluation::default();
    for (i, c) in columns.iter().enumerate() {
        if let Some(f) = &c.field
            && let Err(problem) = (f.set)(&mut e, read(i, f.kind)?)
        {
            return Ok(Err((e.id, problem)));
        }
    }
    Ok(Ok(e))
}

/// The rows a back end read from store `path`, or the error of the first whose typed columns do not read back.
pub(crate) fn typed(
    path: &str,
    rows: Vec<Read>,
) -> std::result::Result<Vec<Evaluation>, StoreError> {
    rows.into_iter()
        .map(|r| {
            r.map_err(|(id, problem)| StoreError::Row {
                path: path.into(),
                id,
                problem,
            })
        })
        .collect()
}

fn written(w: Written) -> impl Iterator<Item = (&'static str, &'static Field)> {
    COLUMNS.iter().filter_map(move |c| {
        c.field
            .as_ref()
            .filter(|f| f.written == w)
            .map(|f| (c.name, f))
    })
}

/// The insert of pending row `e` of study `study` (its status `pending`, whatever `e`'s), leaving an existing
/// row as it is.
pub(crate) fn insert_pending(study: &str, e: &Evaluation) -> (String, Vec<Value>) {
    let (names, mut values): (Vec<&str>, Vec<Value>) = written(Written::Pending)
        .map(|(n, f)| (n, (f.get)(e)))
        .unzip();
    values.insert(0, Value::string(study));
    let marks: String = (2..=values.len()).map(|i| format!(", ?{i}")).collect();
    let sql = format!(
        "INSERT INTO evaluations (study, {}, status) VALUES (?1{marks}, 'pending') ON CONFLICT DO NOTHING",
        names.join(", ")
    );
    (sql, values)
}

/// The update that stores `e`'s result in the row `lease` holds, only while the lease holds: parameters 1 and 2
/// are the lease's row and token, then the result's columns.
pub(crate) fn complete_leased(id: i64, token: &str, e: &Evaluation) -> (String, Vec<Value>) {
    let mut values = vec![Value::Int(id), Value::string(token)];
    let mut set = String::new();
    for (name, f) in written(Written::Result) {
        values.push((f.get)(e));
        set.push_str(&format!("{name} = ?{}, ", values.len()));
    }
    let sql = format!(
        "UPDATE evaluations SET {set}finished_at = {{STAMP}}, lease_token = NULL, lease_expires = NULL
         WHERE id = ?1 AND lease_token = ?2 AND status = 'running' AND lease_expires >= {{NOW}}"
    );
    (sql, values)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_written_and_read_through_the_columns_comes_back_whole() {
        let e = Evaluation {
            id: 7,
            search: crate::protocol::SearchId::Stage2,
            step: 3,
            stage: 2,
            design: serde_json::json!({"kp": 12.0}),
            x: vec![0.5],
            seeds: vec![1, 2],
            objects: vec!["cube".into()],
            controller: Default::default(),
            status: EvalStatus::Diverged,
            objective: crate::protocol::Objective::Return,
            score: Some(1.0),
            score_se: Some(2.0),
            return_mean: Some(3.0),
            return_se: Some(4.0),
            rotation_mean: Some(5.0),
            rotation_se: Some(6.0),
            pair_values: Some(serde_json::json!([1])),
            metrics: Some(serde_json::json!({"m": 1})),
            episodes: Some(serde_json::json!([2])),
            wall_s: Some(7.0),
            error: Some("e".into()),
            finished_at: Some("t".into()),
            attempts: 2,
            worker: Some("h:1".into()),
            proposal: Some(serde_json::json!({"p": 1})),
        };
        // Every field has its column: a field added to `Evaluation` without one fails here.
        let all = read_columns(false);
        let row: Vec<Value> = all
            .iter()
            .map(|c| (c.field.as_ref().unwrap().get)(&e))
            .collect();
        let back = evaluation(&all, |i, _| Ok::<_, ()>(row[i].clone()))
            .unwrap()
            .unwrap();
        assert_eq!(back, e);
        let light = read_columns(true);
        let names: Vec<&str> = light.iter().map(|c| c.name).collect();
        for big in ["metrics", "episodes", "pair_values", "proposal"] {
            assert!(!names.contains(&big), "{big} is read light");
        }
    }
}
