//! The `evaluations` table, listed once: each column's name, its type in the schema, and how a row of it
//! reads into and writes from an [`Evaluation`]. The schema, every statement's column list and the mapping of a
//! row either back end returns are derived from [`COLUMNS`], so a new column is one entry here (and a field of
//! [`Evaluation`]).

use super::{EvalStatus, Evaluation};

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

    fn json<T: serde::Serialize + ?Sized>(v: &T) -> Value {
        Value::Text(Some(serde_json::to_string(v).unwrap_or_default()))
    }

    fn opt_json(v: &Option<serde_json::Value>) -> Value {
        Value::Text(v.as_ref().map(|v| v.to_string()))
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
    set: fn(&mut Evaluation, Value),
}

/// One column of `evaluations`.
pub(crate) struct Column {
    pub name: &'static str,
    /// Its type in the schema: `{ID}` is the back end's auto-incrementing key, `{REAL}` its double.
    ty: &'static str,
    /// Its field of [`Evaluation`]; none for the study (the store's own) and the lease's token and expiry.
    pub field: Option<Field>,
}

const fn field(
    kind: Kind,
    written: Written,
    get: fn(&Evaluation) -> Value,
    set: fn(&mut Evaluation, Value),
) -> Option<Field> {
    Some(Field {
        kind,
        written,
        heavy: false,
        get,
        set,
    })
}

const fn heavy(get: fn(&Evaluation) -> Value, set: fn(&mut Evaluation, Value)) -> Option<Field> {
    Some(Field {
        kind: Kind::Text,
        written: Written::Result,
        heavy: true,
        get,
        set,
    })
}

use Kind::{Int, Real, Text};
use Written::{Neither, Pending, Result};

/// The columns of `evaluations`, in the order of the table on disk (which existing run stores have, so new
/// columns go at the end).
pub(crate) const COLUMNS: &[Column] = &[
    Column {
        name: "id",
        ty: "{ID}",
        field: field(Int, Neither, |e| Value::Int(e.id), |e, v| e.id = v.int()),
    },
    Column {
        name: "study",
        ty: "TEXT NOT NULL",
        field: None,
    },
    Column {
        name: "search",
        ty: "TEXT NOT NULL",
        field: field(
            Text,
            Pending,
            |e| Value::string(&e.search),
            |e, v| e.search = v.text().unwrap_or_default(),
        ),
    },
    Column {
        name: "step",
        ty: "BIGINT NOT NULL",
        field: field(
            Int,
            Pending,
            |e| Value::Int(e.step),
            |e, v| e.step = v.int(),
        ),
    },
    Column {
        name: "stage",
        ty: "BIGINT NOT NULL",
        field: field(
            Int,
            Pending,
            |e| Value::Int(e.stage),
            |e, v| e.stage = v.int(),
        ),
    },
    Column {
        name: "design",
        ty: "TEXT NOT NULL",
        field: field(
            Text,
            Pending,
            |e| Value::json(&e.design),
            |e, v| e.design = json(v.text()),
        ),
    },
    Column {
        name: "x",
        ty: "TEXT NOT NULL",
        field: field(
            Text,
            Pending,
            |e| Value::json(&e.x),
            |e, v| e.x = json(v.text()),
        ),
    },
    Column {
        name: "seeds",
        ty: "TEXT NOT NULL",
        field: field(
            Text,
            Pending,
            |e| Value::json(&e.seeds),
            |e, v| e.seeds = json(v.text()),
        ),
    },
    Column {
        name: "objects",
        ty: "TEXT NOT NULL",
        field: field(
            Text,
            Pending,
            |e| Value::json(&e.objects),
            |e, v| e.objects = json(v.text()),
        ),
    },
    Column {
        name: "controller",
        ty: "TEXT NOT NULL",
        field: field(
            Text,
            Pending,
            |e| Value::json(&e.controller),
            |e, v| e.controller = json(v.text()),
        ),
    },
    Column {
        name: "status",
        ty: "TEXT NOT NULL",
        field: field(
            Text,
            Result,
            |e| Value::string(e.status.as_str()),
            // An unknown text can only come from another program writing the table: treat it as unfinished.
            |e, v| {
                e.status = v
                    .text()
                    .and_then(|s| EvalStatus::parse(&s))
                    .unwrap_or(EvalStatus::Pending)
            },
        ),
    },
    Column {
        name: "objective",
        ty: "TEXT NOT NULL DEFAULT ''",
        field: field(
            Text,
            Pending,
            |e| Value::string(&e.objective),
            |e, v| e.objective = v.text().unwrap_or_default(),
        ),
    },
    Column {
        name: "score",
        ty: "{REAL}",
        field: field(
            Real,
            Result,
            |e| Value::Real(e.score),
            |e, v| e.score = v.real(),
        ),
    },
    Column {
        name: "score_se",
        ty: "{REAL}",
        field: field(
            Real,
            Result,
            |e| Value::Real(e.score_se),
            |e, v| e.score_se = v.real(),
        ),
    },
    Column {
        name: "return_mean",
        ty: "{REAL}",
        field: field(
            Real,
            Result,
            |e| Value::Real(e.return_mean),
            |e, v| e.return_mean = v.real(),
        ),
    },
    Column {
        name: "return_se",
        ty: "{REAL}",
        field: field(
            Real,
            Result,
            |e| Value::Real(e.return_se),
            |e, v| e.return_se = v.real(),
        ),
    },
    Column {
        name: "rotation_mean",
        ty: "{REAL}",
        field: field(
            Real,
            Result,
            |e| Value::Real(e.rotation_mean),
            |e, v| e.rotation_mean = v.real(),
        ),
    },
    Column {
        name: "rotation_se",
        ty: "{REAL}",
        field: field(
            Real,
            Result,
            |e| Value::Real(e.rotation_se),
            |e, v| e.rotation_se = v.real(),
        ),
    },
    Column {
        name: "pair_values",
        ty: "TEXT",
        field: heavy(
            |e| Value::opt_json(&e.pair_values),
            |e, v| e.pair_values = opt_json(v.text()),
        ),
    },
    Column {
        name: "metrics",
        ty: "TEXT",
        field: heavy(
            |e| Value::opt_json(&e.metrics),
            |e, v| e.metrics = opt_json(v.text()),
        ),
    },
    Column {
        name: "episodes",
        ty: "TEXT",
        field: heavy(
            |e| Value::opt_json(&e.episodes),
            |e, v| e.episodes = opt_json(v.text()),
        ),
    },
    Column {
        name: "wall_s",
        ty: "{REAL}",
        field: field(
            Real,
            Result,
            |e| Value::Real(e.wall_s),
            |e, v| e.wall_s = v.real(),
        ),
    },
    Column {
        name: "error",
        ty: "TEXT",
        field: field(
            Text,
            Result,
            |e| Value::Text(e.error.clone()),
            |e, v| e.error = v.text(),
        ),
    },
    Column {
        name: "finished_at",
        ty: "TEXT",
        field: field(
            Text,
            Neither,
            |e| Value::Text(e.finished_at.clone()),
            |e, v| e.finished_at = v.text(),
        ),
    },
    Column {
        name: "attempts",
        ty: "BIGINT NOT NULL DEFAULT 0",
        field: field(
            Int,
            Neither,
            |e| Value::Int(e.attempts),
            |e, v| e.attempts = v.int(),
        ),
    },
    Column {
        name: "worker",
        ty: "TEXT",
        field: field(
            Text,
            Neither,
            |e| Value::Text(e.worker.clone()),
            |e, v| e.worker = v.text(),
        ),
    },
    Column {
        name: "lease_token",
        ty: "TEXT",
        field: None,
    },
    Column {
        name: "lease_expires",
        ty: "{REAL}",
        field: None,
    },
    Column {
        name: "proposal",
        ty: "TEXT",
        field: Some(Field {
            kind: Text,
            written: Pending,
            heavy: true,
            get: |e| Value::opt_json(&e.proposal),
            set: |e, v| e.proposal = opt_json(v.text()),
        }),
    },
];

fn json<T: serde::de::DeserializeOwned + Default>(s: Option<String>) -> T {
    s.and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default()
}

fn opt_json(s: Option<String>) -> Option<serde_json::Value> {
    s.and_then(|s| serde_json::from_str(&s).ok())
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

/// Every column's name, comma-separated: what a store must have to be one of this dexco's.
pub(crate) fn all_names() -> String {
    names(&COLUMNS.iter().collect::<Vec<_>>())
}

/// The evaluation a row holds, its columns (`columns`, in order) read by `read(index, kind)`; the fields of
/// columns not read keep their defaults.
pub(crate) fn evaluation<E>(
    columns: &[&Column],
    mut read: impl FnMut(usize, Kind) -> std::result::Result<Value, E>,
) -> std::result::Result<Evaluation, E> {
    let mut e = Evaluation::default();
    for (i, c) in columns.iter().enumerate() {
        if let Some(f) = &c.field {
            (f.set)(&mut e, read(i, f.kind)?);
        }
    }
    Ok(e)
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
    let (names, mut values): (Vec<&str>, Vec<Value>) =
        written(Pending).map(|(n, f)| (n, (f.get)(e))).unzip();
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
    for (name, f) in written(Result) {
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
            search: "stage2".into(),
            step: 3,
            stage: 2,
            design: serde_json::json!({"kp": 12.0}),
            x: vec![0.5],
            seeds: vec![1, 2],
            objects: vec!["cube".into()],
            controller: serde_json::json!({"name": "mppi"}),
            status: EvalStatus::Diverged,
            objective: "rotation".into(),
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
        let back = evaluation(&all, |i, _| Ok::<_, ()>(row[i].clone())).unwrap();
        assert_eq!(back, e);
        let light = read_columns(true);
        let names: Vec<&str> = light.iter().map(|c| c.name).collect();
        for big in ["metrics", "episodes", "pair_values", "proposal"] {
            assert!(!names.contains(&big), "{big} is read light");
        }
    }
}
