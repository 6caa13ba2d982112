//! The co-design pipeline: a small real run, stopped by Ctrl-C or killed with SIGKILL and resumed; the pipeline
//! called as a library, observed and cancelled; the report; bad configs.

mod common;

use common::dexco_command;
use common::tiny::{Tiny, codesign_to_end};
use rusqlite::Connection;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// Three stage-1 parameters, two evaluations at once: long enough to be killed mid-way.
const TINY: Tiny = Tiny {
    threads: 2,
    parallel_designs: 2,
    friction_objects: &["set10:0", "set10:1"],
    params: &["kp", "tip_friction", "joint_damping"],
    steps: 30,
    stage3_steps: 5,
    fingertips: &[],
};

/// One stage-1 parameter, one evaluation at a time: the least run that reaches stage 3's DIAL-MPC check.
const ONE_PARAM: Tiny = Tiny {
    threads: 2,
    parallel_designs: 1,
    friction_objects: &["set10:0", "set10:1"],
    params: &["kp"],
    steps: 10,
    stage3_steps: 5,
    fingertips: &[],
};

fn tiny_toml() -> String {
    TINY.toml()
}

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

/// A run's evaluations as (search, step, status, score, design), in search and step order: what an interrupted
/// and an uninterrupted run of the same config must agree on (ids and finishing times may differ).
fn outcomes(dir: &Path) -> Vec<(String, i64, String, Option<f64>, String)> {
    let mut k: Vec<_> = rows(dir)
        .into_iter()
        .map(|r| (r.1, r.2, r.3, r.4, r.6))
        .collect();
    k.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
    k
}

/// A row with its result (not `pending`, nor `running`: claimed and under evaluation when the run was killed).
fn finished(status: &str) -> bool {
    status != "pending" && status != "running"
}

/// Polls `found` until it gives a value, then kills `child` with SIGKILL, waits for it and returns the value;
/// panics with `stuck` once `limit` has passed, and with `ended` if the child exits first.
fn kill_when<T>(
    child: &mut Child,
    limit: Duration,
    stuck: &str,
    ended: &str,
    mut found: impl FnMut() -> Option<T>,
) -> T {
    let began = Instant::now();
    let value = loop {
        if let Some(v) = found() {
            break v;
        }
        assert!(began.elapsed() < limit, "{stuck}");
        if child.try_wait().unwrap().is_some() {
            panic!("{ended}");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    value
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
        stage3_steps: 60,
        ..ONE_PARAM
    };
    let toml = tiny.toml().replace(
        "samples = 8, iterations_init = 2",
        "samples = 48, iterations_init = 2",
    );
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("dial.toml");
    std::fs::write(&config, toml).unwrap();
    let killed = tmp.path().join("killed");
    let mut child = dexco_command()
        .args(["codesign", "--checkpoint-every", "0", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&killed)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let (key, at) = kill_when(
        &mut child,
        Duration::from_secs(300),
        "no DIAL-MPC checkpoint appeared",
        "the run finished before its DIAL-MPC episode could be killed; make it longer",
        || dial_checkpoints(&killed).into_iter().find(|c| c.1 >= 5),
    );
    let row = key.trim_start_matches("checkpoint ").to_string();
    assert!(
        !rows(&killed)
            .iter()
            .any(|r| format!("{}#{}", r.1, r.2) == row && finished(&r.3)),
        "{row} was stored before the kill (killed at control step {at})"
    );

    codesign_to_end(&config, &killed);
    assert!(
        dial_checkpoints(&killed).is_empty(),
        "a finished row's checkpoint was left in the store"
    );
    let straight = tmp.path().join("straight");
    codesign_to_end(&config, &straight);
    assert_eq!(outcomes(&killed), outcomes(&straight));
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

/// A config whose DIAL-MPC check settings (`stage3.dial`) changed is refused on a run with one line naming
/// `--redo-dial-check`; with it, the check runs again on the new settings and every row before it is kept.
#[test]
fn a_changed_dial_setting_reruns_only_the_dial_check() {
    let tiny = ONE_PARAM;
    let tmp = tempfile::tempdir().unwrap();
    let (run, _) = tiny.run_in(tmp.path());
    let before = rows(&run);
    let is_dial = |r: &&Row| r.1.starts_with("stage3/") && r.1.ends_with("/dial");
    let dial_rows = before.iter().filter(is_dial).count();
    assert!(dial_rows > 0, "{before:?}");
    let changed = tmp.path().join("changed.toml");
    std::fs::write(
        &changed,
        tiny.toml().replace(
            "samples = 8, iterations_init = 2",
            "samples = 12, iterations_init = 2",
        ),
    )
    .unwrap();
    let codesign = |extra: &[&str]| {
        dexco_command()
            .args(["codesign", "--config"])
            .arg(&changed)
            .arg("--out")
            .arg(&run)
            .args(extra)
            .output()
            .unwrap()
    };
    let refused = codesign(&[]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{err}");
    assert!(
        err.contains("stage3.dial")
            && err.contains("--redo-dial-check")
            && err.trim().lines().count() == 1,
        "{err}"
    );
    assert_eq!(rows(&run), before, "a refused resume changed the store");

    let redone = codesign(&["--redo-dial-check"]);
    assert!(
        redone.status.success(),
        "{}",
        String::from_utf8_lossy(&redone.stderr)
    );
    let after = rows(&run);
    let kept =
        |rows: &[Row]| -> Vec<Row> { rows.iter().filter(|r| !is_dial(r)).cloned().collect() };
    assert_eq!(
        kept(&after),
        kept(&before),
        "a row before the DIAL-MPC check changed"
    );
    let last_before = before.iter().map(|r| r.0).max().unwrap();
    let new: Vec<&Row> = after.iter().filter(is_dial).collect();
    assert_eq!(new.len(), dial_rows);
    assert!(
        new.iter().all(|r| r.0 > last_before && finished(&r.3)),
        "{new:?}"
    );
    let conn = Connection::open(run.join("runs.sqlite")).unwrap();
    let samples: Vec<i64> = conn
        .prepare("SELECT controller FROM evaluations WHERE search LIKE 'stage3/%/dial'")
        .unwrap()
        .query_map([], |r| r.get::<_, String>(0))
        .unwrap()
        .map(|c| {
            serde_json::from_str::<serde_json::Value>(&c.unwrap()).unwrap()["settings"]["samples"]
                .as_i64()
                .unwrap()
        })
        .collect();
    assert_eq!(samples, vec![12; dial_rows]);
    // The evaluator line names the tiny run's own reward as ever, and no DIAL-MPC setting.
    let summary = std::fs::read_to_string(run.join("report/summary.md")).unwrap();
    let evaluator = summary.lines().find(|l| l.contains("evaluator")).unwrap();
    assert!(
        evaluator.contains("reward.w_center") && !evaluator.contains("dial"),
        "{evaluator}"
    );
}

/// Stored progress of the evaluations under way: the meta keys of their checkpoints.
fn checkpoint_keys(dir: &Path) -> Vec<String> {
    let conn = Connection::open(dir.join("runs.sqlite")).unwrap();
    let mut stmt = conn
        .prepare("SELECT key FROM meta WHERE key LIKE 'checkpoint %' AND value != 'null'")
        .unwrap();
    stmt.query_map([], |r| r.get(0))
        .unwrap()
        .map(Result::unwrap)
        .collect()
}

/// Ctrl-C stops a run within seconds, in one line and with exit code 130, every evaluation under way keeping
/// its progress and giving its row up; the same command resumes it, taking up what was done.
fn ctrl_c_when_under_way(config: &Path, run: &Path) {
    let mut child = dexco_command()
        .args(["codesign", "--config"])
        .arg(config)
        .arg("--out")
        .arg(run)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let began = Instant::now();
    // Two evaluations done and another claimed: Ctrl-C then lands inside an evaluation, which keeps its progress.
    let under_way = |rows: Vec<Row>| {
        rows.iter().filter(|r| finished(&r.3)).count() >= 2 && rows.iter().any(|r| r.3 == "running")
    };
    while !under_way(rows(run)) {
        assert!(
            began.elapsed() < Duration::from_secs(120),
            "the run made no progress"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before Ctrl-C"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let signalled = Instant::now();
    let sent = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let out = child.wait_with_output().unwrap();
    let took = signalled.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(
        took < Duration::from_secs(20),
        "Ctrl-C took {took:?} to stop the run"
    );
    assert_eq!(
        stderr.lines().last(),
        Some("dexco: error: interrupted; the same command resumes the run"),
        "{stderr}"
    );
    assert!(
        rows(run).iter().all(|r| r.3 != "running"),
        "a stopped evaluation kept its row"
    );
    assert!(
        !checkpoint_keys(run).is_empty(),
        "no evaluation kept its progress at Ctrl-C"
    );
}

#[test]
fn a_run_stopped_by_ctrl_c_or_killed_resumes_without_losing_or_repeating_an_evaluation() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("tiny.toml");
    std::fs::write(&config, tiny_toml()).unwrap();
    let killed = tmp.path().join("killed");
    ctrl_c_when_under_way(&config, &killed);
    let mut child = dexco_command()
        .args(["codesign", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&killed)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The resumed run's progress says what it took up from the store: its rate and ETA count only new work.
    let mut resumed_lines = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    std::io::BufRead::read_line(&mut resumed_lines, &mut first).unwrap();
    assert!(
        first.starts_with("stage 1: 1/") && first.contains("(1 taken up from the store)"),
        "{first}"
    );
    kill_when(
        &mut child,
        Duration::from_secs(120),
        "the run made no progress",
        "the run finished before it could be killed; make TINY longer",
        || (rows(&killed).iter().filter(|r| finished(&r.3)).count() >= 4).then_some(()),
    );
    let before: Vec<Row> = rows(&killed)
        .into_iter()
        .filter(|r| finished(&r.3))
        .collect();
    assert!(
        before.len() >= 4,
        "killed after {} evaluations",
        before.len()
    );

    codesign_to_end(&config, &killed);
    let after = rows(&killed);
    assert!(after.len() > before.len(), "the run went on");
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
    codesign_to_end(&config, &straight);
    // Every evaluation once: the same rows as the uninterrupted run, no more.
    assert_eq!(after.len(), rows(&straight).len(), "every evaluation once");
    assert_eq!(outcomes(&killed), outcomes(&straight));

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
    let o = dexco_command().arg("report").arg(&killed).output().unwrap();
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
    // Wilcoxon p and verdict; the race that chose the best; stage 1's Holm-corrected test and power.
    for needle in [
        "| MPPI | best − baseline | rotation (rad) |",
        "| DIAL | best − baseline | return |",
        "DIAL-MPC against MPPI on the same held-out pairs",
        "Wilcoxon p",
        "race mean ± SE",
        "confirmed improvement [95 % CI]",
        "Holm p",
        "objects needed (pairs)",
    ] {
        assert!(summary.contains(needle), "{needle} missing from\n{summary}");
    }
    // The stage-1 results are stored with the run: each parameter's improvement, Holm-adjusted p and whether
    // it is active.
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
    assert!(
        stage1
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["p_holm"].is_number() && r.get("detectable").is_some()),
        "{stage1}"
    );
    // Each pick raced the baseline on the first pairs of the confirmation list, one row per pair, the
    // friction parameter's on the friction objects.
    let searched = |search: &str| -> Vec<String> {
        let mut stmt = conn
            .prepare("SELECT objects || seeds FROM evaluations WHERE search = ?1 ORDER BY step")
            .unwrap();
        stmt.query_map([search], |r| r.get(0))
            .unwrap()
            .filter_map(Result::ok)
            .collect()
    };
    let base = searched("confirm1/baseline");
    let kp = searched("confirm1/kp");
    assert!(
        kp.len() >= 2 && kp[..] == base[..kp.len()],
        "{kp:?} {base:?}"
    );
    assert_eq!(kp[0], r#"["set10:3"][500]"#);
    assert_eq!(searched("confirm1/tip_friction")[0], r#"["set10:0"][500]"#);
    // The choice: the search's candidates, then the paper's hand, every candidate with its pairs and how its
    // race ended, and its race mean is the mean of its rows.
    let choice: String = conn
        .query_row("SELECT value FROM meta WHERE key = 'choice'", [], |r| {
            r.get(0)
        })
        .unwrap();
    let choice: serde_json::Value = serde_json::from_str(&choice).unwrap();
    let all = choice["candidates"].as_array().unwrap();
    let at = all
        .iter()
        .position(|c| c["source"] == "known/paper")
        .expect("the paper's hand raced");
    assert!(
        all[..at]
            .iter()
            .all(|c| c.get("source").is_none()
                || !c["source"].as_str().unwrap().starts_with("known/")),
        "{choice}"
    );
    let candidates = &all[at..];
    assert!(
        candidates
            .iter()
            .all(|c| c["pairs"].as_u64().unwrap() >= 2 && c["ending"].is_string()),
        "{choice}"
    );
    let paper: Vec<f64> = {
        let mut stmt = conn
            .prepare("SELECT score FROM evaluations WHERE search = 'race2/paper'")
            .unwrap();
        stmt.query_map([], |r| r.get(0))
            .unwrap()
            .filter_map(Result::ok)
            .collect()
    };
    let mean = paper.iter().sum::<f64>() / paper.len() as f64;
    assert_eq!(paper.len() as u64, candidates[0]["pairs"].as_u64().unwrap());
    assert!((candidates[0]["confirmed_mean"].as_f64().unwrap() - mean).abs() < 1e-12);
    assert!(stage1[0].get("improvement").is_some() && stage1[0].get("active").is_some());
    // Two objects give no finite interval (stored as null).
    assert!(stage1[0]["confirmed"].get("ci_lo").is_some(), "{stage1}");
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
        (
            "[confirm]\nrace = { looks = [2, 4, 64] }\n",
            "confirm.race.looks",
        ),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let config = tmp.path().join(format!("c{i}.toml"));
        std::fs::write(&config, text).unwrap();
        let o = dexco_command()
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
    let o = dexco_command()
        .args(["codesign", "--preset", "huge", "--out"])
        .arg(tmp.path().join("o"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = dexco_command()
        .arg("report")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    // A --start design that is not there, or not a design.
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "kq = 1\n").unwrap();
    for (file, needle) in [(tmp.path().join("none.toml"), "none.toml"), (bad, "kq")] {
        let o = dexco_command()
            .args(["codesign", "--start"])
            .arg(&file)
            .arg("--out")
            .arg(tmp.path().join("o"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("--start") && err.contains(needle) && err.trim().lines().count() == 1,
            "{err}"
        );
    }
}

/// Records what a run tells it, and cancels the run at the `cancel_at`-th progress event.
struct Recorder {
    progress: Vec<dexco::pipeline::StageProgress>,
    lines: Vec<String>,
    cancel: dexco::pipeline::Cancel,
    cancel_at: Option<usize>,
}

impl dexco::pipeline::RunObserver for Recorder {
    fn progress(&mut self, p: &dexco::pipeline::StageProgress) {
        self.progress.push(p.clone());
        if Some(self.progress.len()) == self.cancel_at {
            self.cancel.cancel();
        }
    }

    fn line(&mut self, line: &str) {
        self.lines.push(line.to_owned());
    }
}

#[test]
fn the_pipeline_as_a_library_tells_its_observer_and_a_cancelled_run_resumes() {
    use dexco::pipeline::{Cancel, PipelineError, Request, RunOptions};
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("least.toml");
    std::fs::write(&config, common::tiny::LEAST.toml()).unwrap();
    let request = Request {
        preset: "quick".into(),
        config: Some(config.clone()),
        ..Request::default()
    };
    let (cfg, notes) = request.config().unwrap();
    assert!(notes.is_empty(), "{notes:?}");
    let dir = tmp.path().join("run");
    let cancel = Cancel::new();
    let mut first = Recorder {
        progress: vec![],
        lines: vec![],
        cancel: cancel.clone(),
        cancel_at: Some(1),
    };
    let stopped = dexco::pipeline::run(&cfg, &dir, &RunOptions::default(), &mut first, &cancel);
    assert!(
        matches!(stopped, Err(PipelineError::Cancelled)),
        "{stopped:?}"
    );
    assert_eq!(first.progress.len(), 1, "the run went on after its cancel");
    assert_eq!(first.progress[0].stage, "stage 1");
    assert_eq!(first.progress[0].taken_up, 0);

    let cancel = Cancel::new();
    let mut second = Recorder {
        progress: vec![],
        lines: vec![],
        cancel: cancel.clone(),
        cancel_at: None,
    };
    dexco::pipeline::run(&cfg, &dir, &RunOptions::default(), &mut second, &cancel).unwrap();
    let p = &second.progress[0];
    assert_eq!((p.stage, p.done, p.taken_up), ("stage 1", 1, 1), "{p:?}");
    for stage in ["stage 1", "stage 2", "grid", "stage 3"] {
        let last = second.progress.iter().rfind(|p| p.stage == stage).unwrap();
        assert_eq!(last.done, last.total, "{stage}: {last:?}");
    }
    assert!(
        second.lines.iter().any(|l| l.starts_with("choice: ")),
        "{:?}",
        second.lines
    );
    assert!(
        second
            .lines
            .last()
            .unwrap()
            .starts_with("codesign finished in "),
        "{:?}",
        second.lines
    );
    // Every evaluation as an uncut run makes it.
    let straight = tmp.path().join("straight");
    codesign_to_end(&config, &straight);
    assert_eq!(outcomes(&dir), outcomes(&straight));
}
