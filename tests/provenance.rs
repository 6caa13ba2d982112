//! A committed run made on an older evaluator is flagged stale by `dexco report`: on the terminal, in
//! `summary.md` and on `index.html`; the committed study is made on today's evaluator (when a default changes,
//! rerun it or move it aside as stale, as `results/study-2026-12-15` is).

mod common;
use common::dexco_command;

use std::path::Path;

/// A committed run (`results/<name>`) copied into a temporary run directory, so that the report does not
/// rewrite the committed one.
fn committed_run(name: &str) -> tempfile::TempDir {
    let src = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("results")
        .join(name);
    let dir = tempfile::tempdir().unwrap();
    for file in ["runs.sqlite", "config.toml", "best_design.toml"] {
        std::fs::copy(src.join(file), dir.path().join(file)).unwrap();
    }
    dir
}

#[test]
fn the_study_of_2026_12_15_is_reported_stale_with_the_settings_that_changed() {
    // Made on an older default: centre weight 100, ω_target 0.5 rad/s.
    let dir = committed_run("study-2026-12-15");
    let out = dexco_command()
        .arg("report")
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("STALE"))
        .unwrap_or_else(|| panic!("no STALE line: {stderr}"));
    assert!(
        line.contains("reward.w_center: 100.0 → 100000.0")
            && line.contains("reward.omega_target: [0.0,0.0,0.5] → [0.0,0.0,0.7]"),
        "{line}"
    );
    let summary = std::fs::read_to_string(dir.path().join("report/summary.md")).unwrap();
    assert!(summary.contains(line), "{summary}");
    let page = std::fs::read_to_string(dir.path().join("report/index.html")).unwrap();
    assert!(
        page.contains("<p class=\"note\">STALE: this run was made on an older"),
        "{page}"
    );
}

/// The committed study and both morphology runs, whose verdicts the README quotes, are on today's evaluator: a
/// change of its defaults fails here until they are rerun or marked stale.
#[test]
fn the_committed_study_and_morphology_runs_are_made_on_todays_evaluator() {
    for name in ["study", "morphology", "morphology-long"] {
        let dir = committed_run(name);
        let out = dexco_command()
            .arg("report")
            .arg(dir.path())
            .output()
            .unwrap();
        let (stdout, stderr) = (
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr),
        );
        assert!(out.status.success(), "{name}: {stderr}");
        assert!(!stderr.contains("STALE"), "{name}: {stderr}");
        assert!(
            stdout.contains("Evaluator: today's `default` evaluator"),
            "{name}: {stdout}"
        );
    }
}

/// Whether every key of `part` is in `whole` with the same value (nested objects likewise).
fn is_within(part: &serde_json::Value, whole: &serde_json::Value) -> bool {
    match (part, whole) {
        (serde_json::Value::Object(p), serde_json::Value::Object(w)) => p
            .iter()
            .all(|(k, v)| w.get(k).is_some_and(|x| is_within(v, x))),
        _ => part == whole,
    }
}

/// Every row of every committed run reads back typed (its search, design, controller, objective and pair
/// values), and the typed columns written again are the stored text, byte for byte — except that a run made on an older evaluator
/// (`study-2026-12-15`) reads settings it did not have yet at today's defaults, so its controller text gains
/// those keys and keeps every one it had.
#[test]
fn every_committed_runs_rows_read_back_typed_and_store_the_same_text() {
    for (name, current) in [
        ("study", true),
        ("study-long", true),
        ("study-return", true),
        ("morphology", true),
        ("morphology-long", true),
        ("study-2026-12-15", false),
    ] {
        let dir = committed_run(name);
        let rows = dexco::store::Store::open(dir.path())
            .unwrap()
            .all()
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let conn = rusqlite::Connection::open(dir.path().join("runs.sqlite")).unwrap();
        let mut stmt = conn
            .prepare(
                "SELECT id, search, controller, objective, design, pair_values FROM evaluations ORDER BY id",
            )
            .unwrap();
        type Stored = (i64, String, String, String, String, Option<String>);
        let stored: Vec<Stored> = stmt
            .query_map([], |r| {
                Ok((
                    r.get(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                ))
            })
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(rows.len(), stored.len(), "{name}");
        assert!(rows.len() > 100, "{name}: {}", rows.len());
        for (row, (id, search, controller, objective, design, pairs)) in rows.iter().zip(&stored) {
            assert_eq!(row.id, *id);
            assert_eq!(&row.search.to_string(), search, "{name} #{id}");
            assert_eq!(row.objective.name(), objective, "{name} #{id}");
            assert_eq!(
                &serde_json::to_string(&row.design).unwrap(),
                design,
                "{name} #{id}"
            );
            let written = row
                .pair_values
                .as_ref()
                .map(|p| serde_json::to_string(p).unwrap());
            assert_eq!(&written, pairs, "{name} #{id}");
            let written = serde_json::to_string(&row.controller).unwrap();
            if current {
                assert_eq!(&written, controller, "{name} #{id}");
            } else {
                let (old, new) = (
                    serde_json::from_str(controller).unwrap(),
                    serde_json::from_str(&written).unwrap(),
                );
                assert!(
                    is_within(&old, &new),
                    "{name} #{id}: {controller} → {written}"
                );
            }
        }
    }
}
