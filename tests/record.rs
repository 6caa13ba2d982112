//! A run is read one way: `dexco report` and `dexco compare` read the same chosen design from it, and a run whose
//! config, config version, stored choice, evaluator records, hand entries or searches' dimensions cannot be read
//! is refused by both with one line naming the run and what is wrong (exit code 2), never reported with a
//! default. The record's rows are the store's.

mod common;

use common::dexco;
use common::tiny::LEAST;
use rusqlite::Connection;
use std::path::{Path, PathBuf};

/// A copy of run `from`'s store in `to`, as a run directory.
fn copy_run(from: &Path, to: &Path) -> PathBuf {
    std::fs::create_dir_all(to).unwrap();
    std::fs::copy(from.join("runs.sqlite"), to.join("runs.sqlite")).unwrap();
    to.to_path_buf()
}

/// Runs `sql` on the store of run `dir`.
fn sql(dir: &Path, sql: &str) {
    Connection::open(dir.join("runs.sqlite"))
        .unwrap()
        .execute_batch(sql)
        .unwrap();
}

/// The `name value` assignments of a design file, `{:.4}` as `dexco compare` prints them.
fn assignments(design_toml: &str) -> Vec<String> {
    let t: toml::Table = design_toml.parse().unwrap();
    t.iter()
        .map(|(k, v)| {
            let v = v.as_float().or(v.as_integer().map(|i| i as f64)).unwrap();
            format!("{k} {v:.4}")
        })
        .collect()
}

#[test]
fn report_and_compare_read_one_chosen_design_and_refuse_a_run_they_cannot_read() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, _) = LEAST.run_in(tmp.path());
    let dir = run.display().to_string();

    // The chosen design: the one `best_design.toml` holds after a redraw, the one `dexco compare` names, and the
    // one the summary's table shows against the baseline.
    let (code, _, stderr) = dexco(&["report", &dir]);
    assert_eq!(code, 0, "{stderr}");
    let best = std::fs::read_to_string(run.join("best_design.toml")).unwrap();
    let chosen = assignments(&best);
    let (code, stdout, stderr) = dexco(&["compare", &dir, &dir]);
    assert_eq!(code, 0, "{stderr}");
    let named = if chosen.is_empty() {
        "the baseline".to_string()
    } else {
        chosen.join(", ")
    };
    assert!(
        stdout.contains(&format!(
            "A = {dir} (searched by rotation): chosen hand {named}"
        )),
        "{stdout}\nbest_design.toml:\n{best}"
    );
    let summary = std::fs::read_to_string(run.join("report/summary.md")).unwrap();
    let table: Vec<&str> = summary
        .split("## Best design against the baseline")
        .nth(1)
        .unwrap()
        .lines()
        .skip_while(|l| !l.starts_with("| parameter"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .collect();
    if chosen.is_empty() {
        assert_eq!(
            table,
            ["| (none: the baseline stayed best) | | |"],
            "{summary}"
        );
    } else {
        let shown: Vec<String> = table
            .iter()
            .map(|l| {
                let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
                format!("{} {}", cells[0], cells[2])
            })
            .collect();
        assert_eq!(shown, chosen, "{summary}");
    }

    // Each damage, and what the one line must name. `dexco report` and `dexco compare` refuse it alike.
    let cases: [(&str, &str, &[&str]); 10] = [
        (
            "unknown-key",
            "UPDATE meta SET value = 'warp = 9' || char(10) || value WHERE key = 'config'",
            &["the run's stored config does not parse", "warp"],
        ),
        (
            "no-config",
            "DELETE FROM meta WHERE key = 'config'",
            &["the run store has no config"],
        ),
        (
            "newer-config",
            "INSERT OR REPLACE INTO meta (study, key, value) SELECT study, 'config_version', '99' FROM meta WHERE key = 'config'",
            &["config version 99 (a newer dexco wrote it)"],
        ),
        (
            "bad-choice",
            "UPDATE meta SET value = '{\"candidates\": 3}' WHERE key = 'choice'",
            &["the stored `choice` cannot be read"],
        ),
        (
            "chosen-out-of-range",
            "UPDATE meta SET value = json_set(value, '$.chosen', 99) WHERE key = 'choice'",
            &["the stored `choice` cannot be read (`chosen` is candidate 99 of"],
        ),
        (
            "bad-stage1",
            "UPDATE meta SET value = '[{\"param\": 1}]' WHERE key = 'stage1_results'",
            &["the stored `stage1_results` cannot be read"],
        ),
        (
            "bad-evaluators",
            "UPDATE meta SET value = '[{\"evaluator\": 1}]' WHERE key = 'evaluators'",
            &["the stored `evaluators` cannot be read"],
        ),
        (
            "evaluators-not-json",
            "UPDATE meta SET value = 'evaluators' WHERE key = 'evaluators'",
            &["the stored `evaluators` cannot be read"],
        ),
        (
            "bad-hand-entry",
            "INSERT INTO meta (study, key, value) SELECT study, 'hand_sha256', '7' FROM meta WHERE key = 'config'",
            &["the stored `hand_sha256` cannot be read"],
        ),
        (
            "bad-dimensions",
            "UPDATE meta SET value = '[{\"param\": \"warp\"}]' WHERE key = 'dimensions stage2'",
            &["the stored `dimensions stage2` cannot be read"],
        ),
    ];
    for (name, damage, says) in cases {
        let copy = copy_run(&run, &tmp.path().join(name));
        sql(&copy, damage);
        let c = copy.display().to_string();
        for args in [vec!["report", c.as_str()], vec!["compare", &c, &dir]] {
            let (code, _, stderr) = dexco(&args);
            assert_eq!(code, 2, "{name}: {args:?}: {stderr}");
            let line = stderr.trim();
            assert_eq!(line.lines().count(), 1, "{name}: {args:?}: {stderr}");
            assert!(
                line.contains(&c),
                "{name}: {args:?} names the run: {stderr}"
            );
            for s in says {
                assert!(line.contains(s), "{name}: {args:?} says {s:?}: {stderr}");
            }
        }
        assert!(
            !copy.join("report").exists(),
            "{name}: no report is drawn from a run that cannot be read"
        );
    }

    // A run stopped before the race has chosen nothing: compare says so rather than compare its baseline, and
    // the report says so rather than call the baseline best.
    let copy = copy_run(&run, &tmp.path().join("before-the-race"));
    sql(&copy, "DELETE FROM meta WHERE key = 'choice'");
    let c = copy.display().to_string();
    let (code, _, stderr) = dexco(&["compare", &c, &dir]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains(&format!("{c}: the run has not chosen a hand yet")),
        "{stderr}"
    );
    let (code, _, stderr) = dexco(&["report", &c]);
    assert_eq!(code, 0, "{stderr}");
    let summary = std::fs::read_to_string(copy.join("report/summary.md")).unwrap();
    assert!(
        summary.contains("| (none chosen yet: the run stopped before the race;"),
        "{summary}"
    );
    assert!(!summary.contains("## Choosing the best"), "{summary}");
}

#[test]
fn the_records_rows_are_the_stores_and_each_search_keeps_the_dimensions_it_was_stored_with() {
    use dexco::protocol::SearchId;
    use dexco::run::{RunRecord, SearchDimensions, searched_params};
    use dexco::store::Store;
    let tmp = tempfile::tempdir().unwrap();
    let (run, _) = LEAST.run_in(tmp.path());
    let store = Store::open(&run).unwrap();
    let record = RunRecord::open(&run, &store).unwrap();
    let all = store.all().unwrap();
    assert!(!all.is_empty());
    let read: Vec<_> = record.rows().all().into_iter().cloned().collect();
    assert_eq!(read, all, "every row, by id");
    let mut searches: Vec<SearchId> = all.iter().map(|r| r.search).collect();
    searches.dedup();
    for s in &searches {
        assert_eq!(record.rows().search(*s), store.search(*s).unwrap(), "{s}");
    }
    // Stage 2's dimensions as stored with it: those its rows' coordinates read back to.
    let stage2 = store.search(SearchId::Stage2).unwrap();
    let SearchDimensions::Stored(dims) = record.rows().dimensions(SearchId::Stage2) else {
        panic!("stage 2's dimensions are stored with it")
    };
    assert!(!dims.is_empty());
    let stored: Vec<_> = dims.iter().map(|d| Some(d.param)).collect();
    assert_eq!(stored, searched_params(&stage2));
    for d in &dims {
        let i = d.param.info();
        assert_eq!((d.lo, d.hi), (i.lo, i.hi), "a whole-range dimension");
    }
    // A run stored before searches kept their dimensions: they are read back from the rows.
    let copy = copy_run(&run, &tmp.path().join("before-dimensions"));
    sql(&copy, "DELETE FROM meta WHERE key LIKE 'dimensions %'");
    let old = Store::open(&copy).unwrap();
    let record = RunRecord::open(&copy, &old).unwrap();
    assert_eq!(
        record.rows().dimensions(SearchId::Stage2),
        SearchDimensions::ReadBack(searched_params(&stage2))
    );
    let (code, _, stderr) = dexco(&["report", &copy.display().to_string()]);
    assert_eq!(code, 0, "{stderr}");
}
