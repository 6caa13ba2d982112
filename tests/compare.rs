//! `dexco compare A B`: two runs' chosen hands paired on the held-out pairs both judged them on, and the runs it
//! refuses to pair.

mod common;

use common::dexco_command;
use common::tiny::{Tiny, run_config_in};
use rusqlite::Connection;
use std::path::Path;

const TINY: Tiny = Tiny {
    threads: 2,
    parallel_designs: 2,
    friction_objects: &["set10:0", "set10:1"],
    params: &["tip_friction"],
    steps: 20,
    stage3_steps: 10,
    fingertips: &[],
};

/// `dexco compare a b`: (exit code, stdout, stderr).
fn compare(a: &Path, b: &Path) -> (i32, String, String) {
    let out = dexco_command()
        .arg("compare")
        .arg(a)
        .arg(b)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// Runs `sql` on the store of run `dir` with `f` mapping each (id, text) row it selects to an update.
fn edit_rows(dir: &Path, select: &str, update: &str, f: impl Fn(&str) -> String) {
    let c = Connection::open(dir.join("runs.sqlite")).unwrap();
    let rows: Vec<(i64, String)> = c
        .prepare(select)
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert!(!rows.is_empty(), "{select}");
    for (id, text) in rows {
        c.execute(update, rusqlite::params![f(&text), id]).unwrap();
    }
}

#[test]
fn compare_pairs_two_runs_by_held_out_pair_and_refuses_runs_judged_differently() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, _) = TINY.run_in(tmp.path());

    // A run against itself: every row a zero difference over stage 3's one held-out pair.
    let (code, stdout, stderr) = compare(&a, &a);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("searched by rotation"), "{stdout}");
    let lines: Vec<&str> = stdout.lines().filter(|l| l.contains(" A − B, ")).collect();
    // MPPI and DIAL-MPC, each in rotation, return and the other drop rule.
    assert_eq!(lines.len(), 6, "{stdout}");
    for l in &lines {
        assert!(l.contains(": +0.000 over 1 pairs"), "{l}");
    }

    // B: the same run with its chosen hand's MPPI rotation raised by 0.5 rad on every pair. A − B is −0.5: the
    // values are paired and the sign is A's minus B's.
    let b = tmp.path().join("b");
    std::fs::create_dir(&b).unwrap();
    std::fs::copy(a.join("runs.sqlite"), b.join("runs.sqlite")).unwrap();
    edit_rows(
        &b,
        "SELECT id, pair_values FROM evaluations WHERE search = 'stage3/best/mppi'",
        "UPDATE evaluations SET pair_values = ?1 WHERE id = ?2",
        |text| {
            let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
            for p in v.as_array_mut().unwrap() {
                let r = p["rotation"].as_f64().unwrap();
                p["rotation"] = serde_json::json!(r + 0.5);
            }
            v.to_string()
        },
    );
    let (code, stdout, stderr) = compare(&a, &b);
    assert_eq!(code, 0, "{stderr}");
    let rotation = stdout
        .lines()
        .find(|l| l.starts_with("mppi A − B, rotation (rad):"))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(rotation.contains(": -0.500 over 1 pairs"), "{rotation}");

    // B judged with other MPPI settings: refused, one line, exit 2.
    edit_rows(
        &b,
        "SELECT id, controller FROM evaluations WHERE search = 'stage3/best/mppi'",
        "UPDATE evaluations SET controller = ?1 WHERE id = ?2",
        |text| {
            let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
            // The settings a row runs with are its `full` settings (`settings` is a copy for the reader).
            v["full"]["mppi"]["samples"] = serde_json::json!(99);
            v["settings"]["samples"] = serde_json::json!(99);
            v.to_string()
        },
    );
    let (code, _, stderr) = compare(&a, &b);
    assert_eq!(code, 2, "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("cannot be compared") && stderr.contains("different settings"),
        "{stderr}"
    );

    // Not a run directory.
    let (code, _, stderr) = compare(&a, tmp.path());
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("is not a codesign run directory"),
        "{stderr}"
    );
    // C: the same config without the DIAL-MPC check. It finishes with its report, and A − C pairs MPPI's rows
    // only (rotation, return, the other drop rule).
    let no_dial = TINY
        .toml()
        .replace("[stage3]\n", "[stage3]\ndial_check = false\n");
    let (c, _) = run_config_in(&no_dial, &tmp.path().join("c.toml"), &tmp.path().join("c"));
    assert!(c.join("report/index.html").is_file());
    let store = Connection::open(c.join("runs.sqlite")).unwrap();
    let dial_rows: i64 = store
        .query_row(
            "SELECT count(*) FROM evaluations WHERE search LIKE 'stage3/%/dial'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(dial_rows, 0);
    let (code, stdout, stderr) = compare(&a, &c);
    assert_eq!(code, 0, "{stderr}");
    let lines: Vec<&str> = stdout.lines().filter(|l| l.contains(" A − B, ")).collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    assert!(lines.iter().all(|l| l.starts_with("mppi ")), "{stdout}");
}
