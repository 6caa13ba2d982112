//! The co-design pipeline: a small real run, killed with SIGKILL and resumed; the report; bad configs.

#[path = "common/tiny.rs"]
mod tiny;

use rusqlite::Connection;
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};
use tiny::{Tiny, dexco};

/// Three stage-1 parameters, two evaluations at once: long enough to be killed mid-way.
const TINY: Tiny = Tiny {
    threads: 2,
    parallel_designs: 2,
    friction_objects: &["set10:0"],
    params: &["kp", "tip_friction", "joint_damping"],
    steps: 30,
    stage3_steps: 5,
    fingertips: &[],
};

/// TINY's config with one confirmation object: on one pair a pick's 95 % interval is its one difference, so
/// every pick that beat the baseline there by δ is active — all three (checked below), a friction parameter and
/// two others.
fn tiny_toml() -> String {
    format!("{}[confirm]\nobjects = [\"set10:3\"]\n", TINY.toml())
}

/// Rows expected from TINY: 2 stage-1 baselines + 3 × 3 stage-1 + 3 stage-1 confirmations + 2 confirmation
/// baselines + 3 stage-2 + 1 stage-2 baseline + 1 stage-2 confirmation baseline + 2 confirmed candidates (the
/// quick preset's top 2) + 1 confirmed stage-1 pick + 4 grid + 3 hands under MPPI and 2 (the best and the
/// baseline) under DIAL-MPC × 1 held-out pair. Of the
/// three active parameters' picks only tip_friction's is evaluated again (its stage-1 confirmation ran on the
/// friction objects); kp's and joint_damping's stage-1 confirmation rows are the same evaluation and stand in.
const TINY_ROWS: usize = 2 + 9 + 3 + 2 + 3 + 1 + 1 + 2 + 1 + 4 + 5;

type Row = (
    i64,
    String,
    i64,
    String,
    Option<f64>,
    Option<String>,
    String,
);

fn rows(dir: &Path) -> Vec<Row> {
    let Ok(conn) = Connection::open(dir.join("runs.sqlite")) else {
        return vec![];
    };
    let Ok(mut stmt) = conn.prepare(
        "SELECT id, search, step, status, score, finished_at, design FROM evaluations ORDER BY id",
    ) else {
        return vec![];
    };
    stmt.query_map([], |r| {
        Ok((
            r.get(0)?,
            r.get(1)?,
            r.get(2)?,
            r.get(3)?,
            r.get(4)?,
            r.get(5)?,
            r.get(6)?,
        ))
    })
    .map(|it| it.filter_map(Result::ok).collect())
    .unwrap_or_default()
}

/// A row with its result (not `pending`, nor `running`: claimed and under evaluation when the run was killed).
fn finished(status: &str) -> bool {
    status != "pending" && status != "running"
}

fn run_to_end(config: &Path, out: &Path) {
    let o = dexco()
        .args(["codesign", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The kept progress of the DIAL-MPC stage-3 evaluations under way: (meta key, control step of the episode under
/// way).
fn dial_checkpoints(dir: &Path) -> Vec<(String, u64)> {
    let Ok(conn) = Connection::open(dir.join("runs.sqlite")) else {
        return vec![];
    };
    let Ok(mut stmt) =
        conn.prepare("SELECT key, value FROM meta WHERE key LIKE 'checkpoint stage3/%/dial#%'")
    else {
        return vec![];
    };
    stmt.query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?)))
        .map(|it| {
            it.filter_map(Result::ok)
                .filter_map(|(k, v)| {
                    let v: serde_json::Value = serde_json::from_str(&v).ok()?;
                    Some((k, v["current"]["steps"].as_u64()?))
                })
                .collect()
        })
        .unwrap_or_default()
}

/// A run killed inside a DIAL-MPC episode of stage 3 goes on from that episode's last checkpoint in the store
/// and ends with the rows of an uninterrupted run; the checkpoint is cleared once the row is stored.
#[test]
fn a_run_killed_inside_a_dial_episode_goes_on_from_it() {
    let tiny = Tiny {
        threads: 2,
        parallel_designs: 1,
        friction_objects: &["set10:0"],
        params: &["kp"],
        steps: 10,
        stage3_steps: 60,
        fingertips: &[],
    };
    let toml = tiny.toml().replace(
        "samples = 8, iterations_init = 2",
        "samples = 48, iterations_init = 2",
    );
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("dial.toml");
    std::fs::write(&config, toml).unwrap();
    let killed = tmp.path().join("killed");
    let mut child = dexco()
        .args(["codesign", "--checkpoint-every", "0", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&killed)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let began = Instant::now();
    let (key, at) = loop {
        if let Some(c) = dial_checkpoints(&killed).into_iter().find(|c| c.1 >= 5) {
            break c;
        }
        assert!(
            began.elapsed() < Duration::from_secs(300),
            "no DIAL-MPC checkpoint appeared"
        );
        if child.try_wait().unwrap().is_some() {
            panic!("the run finished before its DIAL-MPC episode could be killed; make it longer");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let row = key.trim_start_matches("checkpoint ").to_string();
    assert!(
        !rows(&killed)
            .iter()
            .any(|r| format!("{}#{}", r.1, r.2) == row && finished(&r.3)),
        "{row} was stored before the kill (killed at control step {at})"
    );

    run_to_end(&config, &killed);
    assert!(
        dial_checkpoints(&killed).is_empty(),
        "a finished row's checkpoint was left in the store"
    );
    let straight = tmp.path().join("straight");
    run_to_end(&config, &straight);
    let key = |v: Vec<Row>| -> Vec<(String, i64, String, Option<f64>, String)> {
        let mut k: Vec<_> = v.into_iter().map(|r| (r.1, r.2, r.3, r.4, r.6)).collect();
        k.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
        k
    };
    assert_eq!(key(rows(&killed)), key(rows(&straight)));
    // The resumed row's episodes match the uninterrupted one's to the bit, but for the wall time.
    let episodes = |dir: &Path| -> serde_json::Value {
        let conn = Connection::open(dir.join("runs.sqlite")).unwrap();
        let (search, step) = row.split_once('#').unwrap();
        let text: String = conn
            .query_row(
                "SELECT episodes FROM evaluations WHERE search = ?1 AND step = ?2",
                rusqlite::params![search, step.parse::<i64>().unwrap()],
                |r| r.get(0),
            )
            .unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        for e in v.as_array_mut().unwrap() {
            e["wall_s"] = 0.into();
        }
        v
    };
    assert_eq!(episodes(&killed), episodes(&straight));
}

#[test]
fn a_killed_run_resumes_without_losing_or_repeating_an_evaluation() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("tiny.toml");
    std::fs::write(&config, tiny_toml()).unwrap();
    let killed = tmp.path().join("killed");
    let mut child = dexco()
        .args(["codesign", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&killed)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let began = Instant::now();
    loop {
        let done = rows(&killed).iter().filter(|r| finished(&r.3)).count();
        if done >= 4 {
            break;
        }
        assert!(
            began.elapsed() < Duration::from_secs(120),
            "the run made no progress"
        );
        if child.try_wait().unwrap().is_some() {
            panic!("the run finished before it could be killed; make TINY longer");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let before: Vec<Row> = rows(&killed)
        .into_iter()
        .filter(|r| finished(&r.3))
        .collect();
    assert!(
        before.len() >= 4 && before.len() < TINY_ROWS,
        "killed after {} evaluations",
        before.len()
    );

    run_to_end(&config, &killed);
    let after = rows(&killed);
    assert_eq!(after.len(), TINY_ROWS, "every evaluation once");
    assert!(after.iter().all(|r| finished(&r.3)));
    for r in &before {
        assert!(
            after.contains(r),
            "completed evaluation {}#{} was changed or re-run",
            r.1,
            r.2
        );
    }

    // An uninterrupted run of the same config gives the same evaluations.
    let straight = tmp.path().join("straight");
    run_to_end(&config, &straight);
    let key = |v: Vec<Row>| -> Vec<(String, i64, String, Option<f64>, String)> {
        let mut k: Vec<_> = v.into_iter().map(|r| (r.1, r.2, r.3, r.4, r.6)).collect();
        k.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
        k
    };
    assert_eq!(key(rows(&killed)), key(rows(&straight)));

    // The outputs, and a report remade from the store alone.
    for f in [
        "config.toml",
        "best_design.toml",
        "best_scene.xml",
        "report/summary.md",
    ] {
        assert!(killed.join(f).is_file(), "{f} missing");
    }
    std::fs::remove_dir_all(killed.join("report")).unwrap();
    let o = dexco().arg("report").arg(&killed).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["stage1", "convergence", "damping_friction", "stage3"] {
        let png = std::fs::read(killed.join(format!("report/{f}.png"))).unwrap();
        assert_eq!(&png[..4], b"\x89PNG", "{f}.png is not a PNG");
        let svg = std::fs::read_to_string(killed.join(format!("report/{f}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{f}.svg");
    }
    let summary = std::fs::read_to_string(killed.join("report/summary.md")).unwrap();
    assert!(
        summary.contains("Stage 3") && summary.contains("DIAL best"),
        "{summary}"
    );
    // Stage 3 as a test: per controller, best and the paper's hand against the baseline, with interval,
    // Wilcoxon p and verdict; the choice of the best by posterior mean and its confirmed mean.
    for needle in [
        "| MPPI | best − baseline | rotation (rad) |",
        "| DIAL | paper − baseline | return |",
        "Wilcoxon p",
        "confirmed mean ± SE",
        "confirmed improvement [95 % CI]",
    ] {
        assert!(summary.contains(needle), "{needle} missing from\n{summary}");
    }
    // The stage-1 results are stored with the run: each parameter's improvement and whether it is active.
    let conn = Connection::open(killed.join("runs.sqlite")).unwrap();
    let stage1: String = conn
        .query_row(
            "SELECT value FROM meta WHERE key = 'stage1_results'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    let stage1: serde_json::Value = serde_json::from_str(&stage1).unwrap();
    assert_eq!(stage1.as_array().unwrap().len(), 3);
    let active: Vec<&str> = stage1
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["active"] == true)
        .map(|r| r["param"].as_str().unwrap())
        .collect();
    assert_eq!(
        active,
        ["kp", "tip_friction", "joint_damping"],
        "TINY_ROWS counts these active parameters"
    );
    // The active parameter's stage-1 pick was confirmed beside stage 2's top designs, as a candidate.
    let choice: String = conn
        .query_row("SELECT value FROM meta WHERE key = 'choice'", [], |r| {
            r.get(0)
        })
        .unwrap();
    let choice: serde_json::Value = serde_json::from_str(&choice).unwrap();
    let sources: Vec<&str> = choice["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|c| c["source"].as_str())
        .collect();
    let expected: Vec<String> = active.iter().map(|p| format!("stage1/{p}")).collect();
    assert_eq!(sources, expected, "{choice}");
    // Each pick's confirmed mean is a stored evaluation on the confirmation pair: tip_friction's own
    // `confirm2/stage1-pick` row, the others' `confirm1/<param>` rows (not run again).
    let stored = |search: &str, step: usize| -> Option<(f64, String)> {
        conn.query_row(
            "SELECT score, objects FROM evaluations WHERE search = ?1 AND step = ?2",
            rusqlite::params![search, step as i64],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .ok()
    };
    let picks = &choice["candidates"].as_array().unwrap()[2..];
    for (k, (pick, param)) in picks.iter().zip(&active).enumerate() {
        let own = stored("confirm2/stage1-pick", k);
        let (mean, objects) = if *param == "tip_friction" {
            own.expect("the friction pick is evaluated on the confirmation pairs")
        } else {
            assert_eq!(own, None, "{param}'s pick was evaluated again");
            stored(&format!("confirm1/{param}"), 0).unwrap()
        };
        assert_eq!(pick["confirmed_mean"].as_f64(), Some(mean), "{choice}");
        assert_eq!(objects, r#"["set10:3"]"#);
    }
    assert!(stage1[0].get("improvement").is_some() && stage1[0].get("active").is_some());
    assert!(stage1[0]["confirmed"]["ci_lo"].is_number(), "{stage1}");
    // Every completed evaluation keeps its per-pair values (both objectives), mean and standard error: a
    // stage-1 design runs on the quick preset's two search objects, each pair with its return and rotation.
    let (objective, pairs, score, se, rot): (String, String, f64, Option<f64>, f64) = conn
        .query_row(
            "SELECT objective, pair_values, score, score_se, rotation_mean FROM evaluations WHERE search = 'stage1/kp' AND step = 0",
            [],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?)),
        )
        .unwrap();
    let pairs: serde_json::Value = serde_json::from_str(&pairs).unwrap();
    let pairs = pairs.as_array().unwrap();
    assert_eq!(objective, "rotation");
    assert_eq!(pairs.len(), 2);
    assert!(
        pairs
            .iter()
            .all(|p| p["return"].is_number() && p["rotation"].is_number())
    );
    let mean = pairs
        .iter()
        .map(|p| p["rotation"].as_f64().unwrap())
        .sum::<f64>()
        / 2.0;
    assert!((mean - score).abs() < 1e-12 && (rot - score).abs() < 1e-12);
    assert!(se.is_some_and(|s| s >= 0.0));
    // The stage-1 and stage-3 rows of the baseline ran on the same pairs as the designs they are compared with.
    let (a, b): (String, String) = conn
        .query_row(
            "SELECT (SELECT objects || seeds FROM evaluations WHERE search = 'stage1/kp' AND step = 0),
                    (SELECT objects || seeds FROM evaluations WHERE search = 'stage1/baseline')",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    assert_eq!(a, b);
    // The best scene loads in MuJoCo.
    dexco::sim::Model::from_xml(&std::fs::read_to_string(killed.join("best_scene.xml")).unwrap())
        .unwrap();
}

#[test]
fn bad_configs_and_directories_get_one_line_and_exit_code_2() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        ("[stage1]\nsampels = 3\n", "sampels"),
        ("[stage1]\nparams = [\"kq\"]\n", "kq"),
        ("delta = = 1\n", "not valid TOML"),
        ("friction_objects = [\"ball\"]\n", "ball"),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let config = tmp.path().join(format!("c{i}.toml"));
        std::fs::write(&config, text).unwrap();
        let o = dexco()
            .args(["codesign", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(tmp.path().join("o"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{text}: {err}");
        assert!(
            err.contains(needle) && err.trim().lines().count() == 1,
            "{text}: {err}"
        );
    }
    let o = dexco()
        .args(["codesign", "--preset", "huge", "--out"])
        .arg(tmp.path().join("o"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = dexco().arg("report").arg(tmp.path()).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
}
