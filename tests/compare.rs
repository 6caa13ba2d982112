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

/// `dexco compare` with `args` before the run directories: (exit code, stdout, stderr).
fn compare_with(args: &[&str], runs: &[&Path]) -> (i32, String, String) {
    let out = dexco_command()
        .arg("compare")
        .args(args)
        .args(runs)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// A copy of run `from` in `to` whose stage-3 pairs are renamed: each object through `object`, every seed to
/// `seed` (the same episodes, as if drawn on other pairs).
fn renamed_copy(from: &Path, to: &Path, object: impl Fn(&str) -> String, seed: u64) {
    std::fs::create_dir(to).unwrap();
    std::fs::copy(from.join("runs.sqlite"), to.join("runs.sqlite")).unwrap();
    let rename = |text: &str| -> String {
        let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
        for p in v.as_array_mut().unwrap() {
            let o = p["object"].as_str().unwrap().to_string();
            p["object"] = serde_json::json!(object(&o));
            p["seed"] = serde_json::json!(seed);
        }
        v.to_string()
    };
    for column in ["pair_values", "episodes"] {
        edit_rows(
            to,
            &format!("SELECT id, {column} FROM evaluations WHERE search LIKE 'stage3/%'"),
            &format!("UPDATE evaluations SET {column} = ?1 WHERE id = ?2"),
            rename,
        );
    }
    edit_rows(
        to,
        "SELECT id, objects FROM evaluations WHERE search LIKE 'stage3/%'",
        "UPDATE evaluations SET objects = ?1 WHERE id = ?2",
        |text| {
            let v: Vec<String> = serde_json::from_str(text).unwrap();
            serde_json::to_string(&v.iter().map(|o| object(o)).collect::<Vec<_>>()).unwrap()
        },
    );
    edit_rows(
        to,
        "SELECT id, seeds FROM evaluations WHERE search LIKE 'stage3/%'",
        "UPDATE evaluations SET seeds = ?1 WHERE id = ?2",
        |_| format!("[{seed}]"),
    );
}

/// The pooled line of MPPI's first rotation comparison (X − baseline) in `stdout`.
fn pooled_rotation(stdout: &str) -> &str {
    stdout
        .lines()
        .find(|l| l.starts_with("mppi ") && l.contains("baseline, rotation (rad): runs "))
        .unwrap_or_else(|| panic!("no pooled rotation row in\n{stdout}"))
}

#[test]
fn compare_pool_pools_replications_and_refuses_runs_that_share_pairs() {
    let tmp = tempfile::tempdir().unwrap();
    // Three held-out objects × one seed, MPPI only: a standard error from three objects.
    let toml = TINY
        .toml()
        .replace(
            "[stage3]\nobjects = [\"heldout10:0\"]\n",
            "[stage3]\ndial_check = false\nobjects = [\"heldout10:0\", \"heldout10:1\", \"heldout10:2\"]\n",
        );
    assert!(toml.contains("heldout10:2"), "{toml}");
    let (a, _) = run_config_in(&toml, &tmp.path().join("a.toml"), &tmp.path().join("a"));

    // R: a real replication, the same config on fresh pairs (three replica10 objects, seed 2000). The paper's
    // hand and the baseline are the same designs in both runs, so their comparison pools.
    let replica = toml
        .replace("heldout10:", "replica10:")
        .replace("seeds = [1000]", "seeds = [2000]");
    assert!(replica.contains("seeds = [2000]"), "{replica}");
    let (r, _) = run_config_in(&replica, &tmp.path().join("r.toml"), &tmp.path().join("r"));
    let (code, stdout, stderr) = compare_with(&["--pool"], &[&a, &r]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("held-out objects replica10:0, replica10:1, replica10:2; seeds [2000]"),
        "{stdout}"
    );
    let line = pooled_rotation(&stdout);
    assert!(
        line.contains("3 objects), ") && line.contains(" I² "),
        "{line}"
    );

    // B: the same episodes on fresh pairs (replica10 objects, seed 2000): two identical replications, Q = 0.
    let b = tmp.path().join("b");
    renamed_copy(&a, &b, |o| o.replace("heldout10:", "replica10:"), 2000);
    let (code, stdout, stderr) = compare_with(&["--pool"], &[&a, &b]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("run 2 = ") && stdout.contains("replica10:0"),
        "{stdout}"
    );
    let line = pooled_rotation(&stdout);
    assert!(
        line.contains("Q 0.00 on 1 df (p 1.000), I² 0%") && line.contains("between-run sd τ 0.000"),
        "{line}"
    );
    assert!(line.contains("verdict by the common effect"), "{line}");
    // The pooled mean is each run's mean.
    let run_mean = line
        .split("runs ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .unwrap();
    assert!(
        line.contains(&format!("common effect {run_mean} ")),
        "{line}"
    );

    // C: B's pairs renamed again (replica10, seed 2001) with the baseline's MPPI rotation 2 rad lower on every
    // pair: every hand − baseline is 2 rad higher there, and A and C disagree.
    let c = tmp.path().join("c");
    renamed_copy(&a, &c, |o| o.replace("heldout10:", "replica10:"), 2001);
    edit_rows(
        &c,
        "SELECT id, pair_values FROM evaluations WHERE search = 'stage3/baseline/mppi'",
        "UPDATE evaluations SET pair_values = ?1 WHERE id = ?2",
        |text| {
            let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
            for p in v.as_array_mut().unwrap() {
                let r = p["rotation"].as_f64().unwrap();
                p["rotation"] = serde_json::json!(r - 2.0);
            }
            v.to_string()
        },
    );
    let (code, stdout, stderr) = compare_with(&["--pool"], &[&a, &c]);
    assert_eq!(code, 0, "{stderr}");
    let line = pooled_rotation(&stdout);
    let q: f64 = line
        .split("Q ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    assert!(q > 10.0, "{line}");
    assert!(
        line.contains("verdict by random effects (the runs disagree)"),
        "{line}"
    );

    // Not replications: a run with itself shares every object; renamed objects but the same seed share it.
    let (code, _, stderr) = compare_with(&["--pool"], &[&a, &a]);
    assert_eq!(code, 2, "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("cannot be pooled")
            && stderr.contains("share the held-out object heldout10:0"),
        "{stderr}"
    );
    let d = tmp.path().join("d");
    renamed_copy(&a, &d, |o| o.replace("heldout10:", "replica10:"), 1000);
    let (code, _, stderr) = compare_with(&["--pool"], &[&a, &d]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("share the held-out seed 1000"), "{stderr}");
    // A set member renamed as the custom object it is, is still the same object.
    let e = tmp.path().join("e");
    let spec = |o: &str| -> String {
        let s = dexco::scene::ObjectSpec::named(o).unwrap();
        match s.shape {
            dexco::scene::Shape::Cube { edge } => {
                format!("cube:edge={edge},friction={},mass={}", s.friction, s.mass)
            }
            _ => o.replace("heldout10:", "replica10:"),
        }
    };
    renamed_copy(&a, &e, spec, 2002);
    let (code, _, stderr) = compare_with(&["--pool"], &[&a, &e]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("share the held-out object heldout10:0 (as cube:edge="),
        "{stderr}"
    );

    // Three runs need --pool; --pool needs two.
    let (code, _, stderr) = compare_with(&[], &[&a, &b, &c]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--pool"), "{stderr}");
    let (code, _, stderr) = compare_with(&["--pool"], &[&a]);
    assert_eq!(code, 2, "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
}

/// A committed run's store copied into a temporary directory (the committed one stays as it is).
fn committed(name: &str, tmp: &Path) -> std::path::PathBuf {
    let dir = tmp.join(name);
    std::fs::create_dir(&dir).unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("results")
        .join(name);
    std::fs::copy(src.join("runs.sqlite"), dir.join("runs.sqlite")).unwrap();
    dir
}

#[test]
fn the_committed_studies_compare_and_are_no_replications_of_each_other() {
    let tmp = tempfile::tempdir().unwrap();
    let (study, long, ret) = (
        committed("study", tmp.path()),
        committed("study-long", tmp.path()),
        committed("study-return", tmp.path()),
    );
    // The objective comparison of docs/codesign-study.md: the rotation search's hand − the return search's.
    let (code, stdout, stderr) = compare(&study, &ret);
    assert_eq!(code, 0, "{stderr}");
    let rotation = stdout
        .lines()
        .find(|l| l.starts_with("mppi A − B, rotation (rad):"))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(rotation.contains(": +0.415 over 40 pairs"), "{rotation}");
    // study-long held out study's objects with other seeds: not a replication.
    let (code, _, stderr) = compare_with(&["--pool"], &[&study, &long]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("runs 1 and 2 share the held-out object heldout10:0"),
        "{stderr}"
    );
}
