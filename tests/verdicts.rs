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

/// The variance components of a committed study's stage-3 best − baseline in rotation (MPPI): a two-way
/// analysis of variance of the paired differences, objects × seeds with one pair per cell, as (object, seed,
/// within) in rad², each (MS_effect − MS_within)/(the other factor's levels).
fn variance_components(study: &str) -> (f64, f64, f64) {
    let store = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("results")
        .join(study)
        .join("runs.sqlite");
    let conn =
        Connection::open_with_flags(&store, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY).unwrap();
    let pairs = |search: &str| -> std::collections::BTreeMap<(String, u64), f64> {
        let mut stmt = conn
            .prepare("SELECT pair_values FROM evaluations WHERE search = ?1 AND status = 'ok'")
            .unwrap();
        let texts: Vec<String> = stmt
            .query_map([search], |r| r.get(0))
            .unwrap()
            .map(Result::unwrap)
            .collect();
        let mut out = std::collections::BTreeMap::new();
        for t in texts {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            for p in v.as_array().unwrap() {
                out.insert(
                    (
                        p["object"].as_str().unwrap().to_string(),
                        p["seed"].as_u64().unwrap(),
                    ),
                    p["rotation"].as_f64().unwrap(),
                );
            }
        }
        out
    };
    let (best, base) = (pairs("stage3/best/mppi"), pairs("stage3/baseline/mppi"));
    let d: std::collections::BTreeMap<(String, u64), f64> =
        best.iter().map(|(k, v)| (k.clone(), v - base[k])).collect();
    let objects: std::collections::BTreeSet<&String> = d.keys().map(|k| &k.0).collect();
    let seeds: std::collections::BTreeSet<u64> = d.keys().map(|k| k.1).collect();
    let (g, s) = (objects.len() as f64, seeds.len() as f64);
    assert_eq!(
        d.len(),
        objects.len() * seeds.len(),
        "a full objects × seeds table"
    );
    let mean = d.values().sum::<f64>() / d.len() as f64;
    let object_mean = |o: &String| seeds.iter().map(|x| d[&(o.clone(), *x)]).sum::<f64>() / s;
    let seed_mean = |x: u64| objects.iter().map(|o| d[&((*o).clone(), x)]).sum::<f64>() / g;
    let ms_object = s * objects
        .iter()
        .map(|o| (object_mean(o) - mean).powi(2))
        .sum::<f64>()
        / (g - 1.0);
    let ms_seed = g * seeds
        .iter()
        .map(|x| (seed_mean(*x) - mean).powi(2))
        .sum::<f64>()
        / (s - 1.0);
    let ss_within: f64 = d
        .iter()
        .map(|((o, x), v)| (v - object_mean(o) - seed_mean(*x) + mean).powi(2))
        .sum();
    let ms_within = ss_within / ((g - 1.0) * (s - 1.0));
    (
        (ms_object - ms_within) / s,
        (ms_seed - ms_within) / g,
        ms_within,
    )
}

#[test]
fn the_variance_components_behind_the_object_level_rules_come_from_the_committed_stores() {
    // docs/statistics.md, "The object is the unit drawn"; the coverage simulation draws with study's.
    for (study, want) in [
        ("study", (0.175, -0.036, 0.630)),
        ("study-long", (0.058, 0.056, 0.497)),
    ] {
        let got = variance_components(study);
        eprintln!(
            "{study}: object {:.3}, seed {:.3}, within {:.3} rad²",
            got.0, got.1, got.2
        );
        for (g, w) in [(got.0, want.0), (got.1, want.1), (got.2, want.2)] {
            assert!((g - w).abs() < 0.0005, "{study}: {got:?} against {want:?}");
        }
    }
}
