//! The verdicts of stage 3: it judges the search's own best beside the chosen hand, and an
//! old run's report is remade under the object-level rules, the row it cannot have marked as not run.

mod common;

use common::dexco_command;
use common::tiny::LEAST as TINY;
use rusqlite::Connection;
use std::path::Path;

fn count(conn: &Connection, search: &str) -> i64 {
    conn.query_row(
        "SELECT count(*) FROM evaluations WHERE search = ?1 AND status = 'ok'",
        [search],
        |r| r.get(0),
    )
    .unwrap()
}

#[test]
fn a_tiny_run_judges_the_searchs_own_best_against_the_papers_hand() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, _) = TINY.run_in(tmp.path());
    let conn = Connection::open(run.join("runs.sqlite")).unwrap();
    let choice: String = conn
        .query_row("SELECT value FROM meta WHERE key = 'choice'", [], |r| {
            r.get(0)
        })
        .unwrap();
    let choice: serde_json::Value = serde_json::from_str(&choice).unwrap();
    // The search's best is a candidate of the search's own, not a known design.
    let k = choice["search_best"].as_u64().expect("a search's best") as usize;
    let source = &choice["candidates"][k]["source"];
    assert!(
        !source.as_str().is_some_and(|s| s.starts_with("known/")),
        "{choice}"
    );
    // It ran (or, when it is the chosen hand, took the chosen hand's rows) on every held-out pair.
    assert_eq!(
        count(&conn, "stage3/search-best/mppi"),
        count(&conn, "stage3/best/mppi")
    );
    let summary = std::fs::read_to_string(run.join("report/summary.md")).unwrap();
    let row = summary
        .lines()
        .find(|l| l.starts_with("| MPPI | search best − paper | rotation (rad) |"))
        .unwrap_or_else(|| panic!("no search best − paper row in\n{summary}"));
    assert!(!row.contains("not run"), "{row}");
    for needle in [
        "The race chose",
        "The search's own best",
        "detectable at 80 % power",
        "one-sided 95 % upper bound",
    ] {
        assert!(summary.contains(needle), "{needle} missing from\n{summary}");
    }
    let page = std::fs::read_to_string(run.join("report/index.html")).unwrap();
    assert!(page.contains("search best − paper"));
}

#[test]
fn an_old_runs_report_is_remade_under_the_new_rules_with_the_searchs_best_marked_not_run() {
    let tmp = tempfile::tempdir().unwrap();
    let study = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/study");
    for f in [
        "config.toml",
        "runs.sqlite",
        "best_design.toml",
        "best_scene.xml",
    ] {
        std::fs::copy(study.join(f), tmp.path().join(f)).unwrap();
    }
    let rows = |dir: &Path| -> i64 {
        Connection::open(dir.join("runs.sqlite"))
            .unwrap()
            .query_row("SELECT count(*) FROM evaluations", [], |r| r.get(0))
            .unwrap()
    };
    let before = rows(tmp.path());
    let o = dexco_command()
        .arg("report")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(rows(tmp.path()), before, "the report evaluated something");
    let summary = std::fs::read_to_string(tmp.path().join("report/summary.md")).unwrap();
    // The verdict by object: 40 pairs on 10 objects, the study's best − baseline with its detectable effect.
    let best = summary
        .lines()
        .find(|l| l.starts_with("| MPPI | best − baseline | rotation (rad) | 40 (10) | +0.568 |"))
        .unwrap_or_else(|| panic!("no object-level best − baseline row in\n{summary}"));
    assert_eq!(best.split('|').count(), 15, "{best}");
    // The chosen hand is the paper's: best − paper would be zero by construction and is no row; the search's
    // best was not run in this store, and the row says so.
    assert!(!summary.contains("| best − paper |"), "{summary}");
    let missing = summary
        .lines()
        .find(|l| l.starts_with("| MPPI | search best − paper |"))
        .unwrap_or_else(|| panic!("no search best − paper row in\n{summary}"));
    assert!(missing.contains("not run"), "{missing}");
    assert!(
        summary.contains("**The race chose the paper's published hand** by the incumbent rule")
    );
}
