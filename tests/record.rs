//! A run is read one way: `dexco report` and `dexco compare` read the same chosen design from it, and a run whose
//! config, config version or stored choice cannot be read is refused by both with one line naming the run and
//! what is wrong (exit code 2), never reported with a default.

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
    let cases: [(&str, &str, &[&str]); 6] = [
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
