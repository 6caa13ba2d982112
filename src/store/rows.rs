//! The `evaluations` table, listed once: each column's name, its type in the schema, and how a row of it
//! reads into and writes from an [`Evaluation`]. The schema, every statement's column list and the mapping of a
//! row either back end returns are derived from [`COLUMNS`], so a new column is one entry here (and a field of
//! [`Evaluation`]).

use super::{CorruptRow, EvalStatus, Evaluation, RowError, StoreError};
use crate::design::Design;
use std::collections::BTreeMap;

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

/// The column of the row's study: it has no field, but a read returns it, so that a row that does not read
/// back is named by its study (a worker claims rows of every study).
const STUDY: &str = "study";

/// A [`Column`] of the table: `column!(name, type)` for one without a field, else
/// `column!(name, type, written, codec field)` (and `heavy` for one a light read leaves out), where the codec
/// says how the field converts: `int` (`i64`), `real` (`Option<f64>`), `text` (`Option<String>`), `json` (any
/// serde type, stored as JSON text, its default when unreadable), `opt_json` (`Option<serde_json::Value>`),
/// `status` ([`EvalStatus`], as its text), `named` (a type of [`crate::protocol`] stored as its `Display` and
/// read by `FromStr`), `typed_json` (a serde type stored as JSON text), `pairs` (the pair values, stored as a
/// JSON list, `NULL` for none) or `design` ([`Design`], stored as its `name → value` map); the last four are
/// errors when unreadable ([`RowError`]).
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
    (@get pairs, $v:expr) => {
        Value::Text($v.as_ref().map(|v| serde_json::to_string(v).unwrap_or_default()))
    };
    (@get design, $v:expr) => { column!(@get json, $v) };
    (@get status, $v:expr) => { Value::Text(Some($v.as_str().into())) };
    (@set int, $v:expr) => { $v.int() };
    (@set real, $v:expr) => { $v.real() };
    (@set named, $v:expr) => { $v.text().unwrap_or_default().parse()? };
    (@set typed_json, $v:expr) => { serde_json::from_str(&$v.text().unwrap_or_default())? };
    (@set pairs, $v:expr) => {
        $v.text().map(|s| serde_json::from_str(&s)).transpose().map_err(RowError::PairValues)?
    };
    (@set design, $v:expr) => { design($v.text())? };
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
    column!("design", "TEXT NOT NULL", Pending, design design),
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
    column!("pair_values", "TEXT", Result, pairs pair_values, heavy),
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

/// The design a stored `name → value` map holds: on the joints and fingers its names hold (the hand it was
/// evaluated on), or the baseline hand for an empty map or JSON `null` (what rows without a design, such as
/// the store benchmark's, were written with before the design had a type).
fn design(s: Option<String>) -> std::result::Result<Design, RowError> {
    let values: Option<BTreeMap<String, f64>> =
        serde_json::from_str(&s.unwrap_or_default()).map_err(RowError::DesignText)?;
    match values {
        Some(v) if !v.is_empty() => Ok(Design::from_map(&v)?),
        _ => Ok(Design::baseline()),
    }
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

/// The columns a read returns: the study, and those with a field — all of them, or (`light`) all but the heavy
/// ones.
pub(crate) fn read_columns(light: bool) -> Vec<&'static Column> {
    COLUMNS
        .iter()
        .filter(|c| c.name == STUDY || c.field.as_ref().is_some_and(|f| !(light && f.heavy)))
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

/// A row as read: its evaluation, or why it does not read back.
pub(crate) type Read = std::result::Result<Evaluation, Box<CorruptRow>>;

/// The evaluation a row holds, its columns (`columns`, in order, from [`read_columns`]) read by
/// `read(index, kind)`; the fields of columns not read keep their defaults. A row is read whole even once one
/// of its columns does not read back, so that the error names the row by its study, search and step, whichever
/// column it is.
pub(crate) fn evaluation<E>(
    columns: &[&Column],
    mut read: impl FnMut(usize, Kind) -> std::result::Result<Value, E>,
) -> std::result::Result<Read, E> {
    let mut e = Evaluation::default();
    let (mut study, mut search) = (String::new(), String::new());
    let mut problem = None;
    for (i, c) in columns.iter().enumerate() {
        let Some(f) = &c.field else {
            if c.name == STUDY {
                study = read(i, Kind::Text)?.text().unwrap_or_default();
            }
            continue;
        };
        let value = read(i, f.kind)?;
        if c.name == "search" {
            search = value.clone().text().unwrap_or_default();
        }
        if let Err(p) = (f.set)(&mut e, value) {
            problem.get_or_insert(p);
        }
    }
    Ok(match problem {
        None => Ok(e),
        Some(problem) => Err(Box::new(CorruptRow {
            id: e.id,
            study,
            search,
            step: e.step,
            problem,
        })),
    })
}

/// The rows a back end read from store `path`, or the error of the first whose typed columns do not read back.
pub(crate) fn typed(
    path: &str,
    rows: Vec<Read>,
) -> std::result::Result<Vec<Evaluation>, StoreError> {
    rows.into_iter()
        .map(|r| {
            r.map_err(|row| StoreError::Row {
                path: path.into(),
                row,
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
    insert(study, e, &[Written::Pending], None, ("status", "'pending'"))
}

/// The insert of done row `e` of study `study`, its result with it and `worker` as who evaluated it, leaving an
/// existing row as it is: a row stored done in one statement, never pending, so no worker can claim it.
pub(crate) fn insert_done(
    study: &str,
    e: &Evaluation,
    worker: Option<&str>,
) -> (String, Vec<Value>) {
    let worker = ("worker", Value::Text(worker.map(str::to_string)));
    insert(
        study,
        e,
        &[Written::Pending, Written::Result],
        Some(worker),
        ("finished_at", "{STAMP}"),
    )
}

/// `INSERT … ON CONFLICT DO NOTHING` of row `e` of study `study`: the columns the statements `sets` write, then
/// `extra` (a column and its parameter), then `last` (a column and its SQL).
fn insert(
    study: &str,
    e: &Evaluation,
    sets: &[Written],
    extra: Option<(&str, Value)>,
    last: (&str, &str),
) -> (String, Vec<Value>) {
    let (mut names, mut values): (Vec<&str>, Vec<Value>) = sets
        .iter()
        .flat_map(|w| written(*w))
        .map(|(n, f)| (n, (f.get)(e)))
        .unzip();
    names.insert(0, "study");
    values.insert(0, Value::string(study));
    if let Some((name, value)) = extra {
        names.push(name);
        values.push(value);
    }
    let marks: Vec<String> = (1..=values.len()).map(|i| format!("?{i}")).collect();
    let sql = format!(
        "INSERT INTO evaluations ({}, {}) VALUES ({}, {}) ON CONFLICT DO NOTHING",
        names.join(", "),
        last.0,
        marks.join(", "),
        last.1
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
            design: Design::baseline()
                .with(crate::design::Param::Kp, 12.0)
                .unwrap(),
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
            pair_values: Some(vec![super::super::PairValue {
                object: "cube".into(),
                return_: Some(3.0),
                rotation: None,
                seed: 1,
                status: EvalStatus::Diverged,
            }]),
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
            .map(|c| match &c.field {
                Some(f) => (f.get)(&e),
                None => Value::string("a study"),
            })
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

    /// The column of `name`'s field.
    fn field(name: &str) -> &'static Field {
        COLUMNS
            .iter()
            .find(|c| c.name == name)
            .and_then(|c| c.field.as_ref())
            .unwrap()
    }

    /// The text the column of `name` stores for `e`.
    fn stored(name: &str, e: &Evaluation) -> String {
        (field(name).get)(e).text().unwrap()
    }

    /// `text` read into the field of column `name` of an empty row.
    fn read_back(name: &str, text: &str) -> std::result::Result<Evaluation, RowError> {
        let mut e = Evaluation::default();
        (field(name).set)(&mut e, Value::string(text))?;
        Ok(e)
    }

    #[test]
    fn pair_values_are_stored_as_the_text_the_untyped_values_were() {
        // The per-pair values as dexco wrote them before they had a type: a `json!` object per pair (a map, so
        // its keys sorted), a non-finite value as null.
        let finite = |x: f64| x.is_finite().then_some(x);
        let old = serde_json::Value::Array(vec![
            serde_json::json!({
                "object": "set10:0",
                "seed": 0u64,
                "return": finite(-8400.00755209667),
                "rotation": finite(0.9808485247782295),
                "status": EvalStatus::Ok.as_str(),
            }),
            serde_json::json!({
                "object": "cube:edge=0.05",
                "seed": 4001u64,
                "return": finite(f64::NAN),
                "rotation": finite(1e-7),
                "status": EvalStatus::Diverged.as_str(),
            }),
        ])
        .to_string();
        // As a committed run's store holds them.
        assert_eq!(
            old,
            r#"[{"object":"set10:0","return":-8400.00755209667,"rotation":0.9808485247782295,"seed":0,"status":"ok"},{"object":"cube:edge=0.05","return":null,"rotation":1e-7,"seed":4001,"status":"diverged"}]"#
        );
        let e = read_back("pair_values", &old).unwrap();
        let pairs = e.pair_values.as_ref().unwrap();
        assert_eq!(
            (pairs[1].return_, pairs[1].rotation, pairs[1].status),
            (None, Some(1e-7), EvalStatus::Diverged)
        );
        assert_eq!(stored("pair_values", &e), old);
        // None is NULL, as before.
        assert_eq!(
            (field("pair_values").get)(&Evaluation::default()),
            Value::Text(None)
        );
    }

    #[test]
    fn a_design_is_stored_as_the_text_of_its_map_and_reads_back_the_same() {
        // A baseline row of a committed run, as stored.
        let text = r#"{"armature":0.003,"frictionloss":0.0,"joint_damping":0.3,"kp":10.0,"kv":0.0,"link_friction":0.5,"mass_scale":1.0,"range_expand.ffj0":0.0,"range_expand.ffj1":0.0,"range_expand.ffj2":0.0,"range_expand.ffj3":0.0,"range_expand.mfj0":0.0,"range_expand.mfj1":0.0,"range_expand.mfj2":0.0,"range_expand.mfj3":0.0,"range_expand.rfj0":0.0,"range_expand.rfj1":0.0,"range_expand.rfj2":0.0,"range_expand.rfj3":0.0,"range_expand.thj0":0.0,"range_expand.thj1":0.0,"range_expand.thj2":0.0,"range_expand.thj3":0.0,"tip_friction":0.5,"tip_length_scale.ff":1.0,"tip_length_scale.mf":1.0,"tip_length_scale.rf":1.0,"tip_length_scale.th":1.0,"tip_solimp":0.9,"tip_solref_dampratio":1.0,"tip_solref_timeconst":0.02}"#;
        let e = read_back("design", text).unwrap();
        assert_eq!(e.design, Design::baseline());
        assert_eq!(stored("design", &e), text);
        // What the store wrote before the design had a type: the map as a JSON value.
        let old = |d: &Design| serde_json::to_value(d.to_map()).unwrap().to_string();
        // A design away from the baseline, per finger and in a morphology family, comes back whole, as the
        // same text.
        let p = |name: &str| crate::design::Param::parse(name).unwrap();
        let d = Design::baseline()
            .with(p("tip_length_scale.th"), 1.7)
            .unwrap()
            .with(p("tip_friction"), 0.123456789)
            .unwrap()
            .with(p("palm_width_scale"), 1.2)
            .unwrap();
        let e = Evaluation {
            design: d.clone(),
            ..Evaluation::default()
        };
        let text = stored("design", &e);
        assert_eq!(text, old(&d));
        let back = read_back("design", &text).unwrap();
        assert_eq!(back.design, d);
        assert_eq!(stored("design", &back), text);
        // An empty map, or none, is the baseline hand, as it always was.
        for none in ["{}", "null"] {
            assert_eq!(
                read_back("design", none).unwrap().design,
                Design::baseline()
            );
        }
    }

    #[test]
    fn a_design_that_is_not_one_is_an_error_not_the_baseline() {
        for (text, says) in [
            (r#"{"foo": 1.0}"#, "unknown design parameter 'foo'"),
            (r#"{"kp": 900.0}"#, "out of range"),
            (
                r#"{"kp": "high"}"#,
                "not a map of parameter names to numbers",
            ),
            ("[]", "not a map of parameter names to numbers"),
            ("{", "not a map of parameter names to numbers"),
        ] {
            let err = read_back("design", text).unwrap_err();
            assert!(
                err.to_string().starts_with("stored design: "),
                "{text}: {err}"
            );
            assert!(err.to_string().contains(says), "{text}: {err}");
        }
        let err = read_back("pair_values", r#"[{"object": "cube"}]"#).unwrap_err();
        assert!(
            matches!(err, RowError::PairValues(_)),
            "pair values without a seed: {err}"
        );
    }
}
