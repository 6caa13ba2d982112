//! The run store on a real PostgreSQL server, with `dexco worker` processes under faults: a worker killed with
//! SIGKILL, a worker stopped past its lease, four concurrent claimers, a server crash and restart mid-run, and
//! the coordinator killed and restarted. Each test starts its own server (tests/common/postgres.rs).

mod common;

use common::dexco_command;
use common::pg_server::PgServer;
use common::tiny::Tiny;
use dexco::protocol::{SearchId, Stage1Of};
use dexco::settings::Settings;
use dexco::store::{EvalStatus, Evaluation, Store};
use std::collections::HashSet;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn connect(url: &str, study: &str) -> Store {
    Store::connect(url, study, Duration::from_secs(60)).unwrap()
}

/// `n` pending evaluations of the baseline hand, one MPPI episode of `steps` control steps each (seed = step),
/// in study `study`.
fn seed_study(store: &Store, n: i64, steps: usize) {
    store.pin_config("test study").unwrap();
    let mut settings = Settings::default();
    settings.mppi.samples = 16;
    settings.mppi.horizon = 12;
    settings.episode.steps = steps;
    for step in 0..n {
        store
            .insert_pending(&common::pending_cube_row(step, step as u64, &settings))
            .unwrap();
    }
}

fn worker(url: &str, study: &str, lease: f64) -> Child {
    worker_with(url, study, lease, &[])
}

/// A worker with extra arguments (before the subcommand's own, e.g. `--verbose`).
fn worker_with(url: &str, study: &str, lease: f64, extra: &[&str]) -> Child {
    dexco_command()
        .args(extra)
        .args(["worker", "--store", url, "--study", study, "--lease"])
        .arg(lease.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn host_pid(child: &Child) -> String {
    format!(
        "{}:{}",
        dexco::store::worker_name().rsplit_once(':').unwrap().0,
        child.id()
    )
}

/// Polls `cond` every 50 ms for up to `secs`.
fn wait_for(secs: u64, what: &str, mut cond: impl FnMut() -> bool) {
    let began = Instant::now();
    while !cond() {
        assert!(
            began.elapsed() < Duration::from_secs(secs),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits for worker `name` to hold the study's only row.
fn wait_for_claim(store: &Store, name: &str) {
    wait_for(60, "the worker to claim", || {
        store
            .get(SearchId::Stage2, 0)
            .unwrap()
            .unwrap()
            .worker
            .as_deref()
            == Some(name)
    });
}

fn all_done(store: &Store) -> bool {
    store.all().unwrap().iter().all(|r| r.status.is_done())
}

/// Waits for a child to exit by itself and returns its stdout.
fn finish(child: Child, secs: u64) -> String {
    finish_with_log(child, secs).0
}

/// Waits for a child to exit by itself and returns its stdout and stderr.
fn finish_with_log(mut child: Child, secs: u64) -> (String, String) {
    let began = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let out = child.wait_with_output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr).to_string();
            assert!(status.success(), "worker failed: {err}");
            return (String::from_utf8_lossy(&out.stdout).into(), err);
        }
        if began.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("worker did not exit after the study finished");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn signal(child: &Child, sig: &str) {
    assert!(
        Command::new("kill")
            .args([sig, &child.id().to_string()])
            .status()
            .unwrap()
            .success()
    );
}

#[test]
fn a_killed_workers_evaluation_is_rerun_once_by_another() {
    let pg = PgServer::start();
    let url = pg.url();
    let store = connect(&url, "kill");
    seed_study(&store, 3, 120);
    let mut a = worker(&url, "kill", 2.0);
    let a_name = host_pid(&a);
    let mut victim = None;
    wait_for(60, "worker A to claim", || {
        victim = store
            .all()
            .unwrap()
            .into_iter()
            .find(|r| r.status == EvalStatus::Running && r.worker.as_deref() == Some(&a_name));
        victim.is_some()
    });
    a.kill().unwrap(); // SIGKILL, mid-evaluation
    a.wait().unwrap();
    let victim = victim.unwrap();
    let b = worker_with(&url, "kill", 2.0, &["--verbose"]);
    wait_for(120, "every evaluation to finish", || all_done(&store));
    store.set_finished(true).unwrap();
    let (_, log) = finish_with_log(b, 30);
    // `--verbose` logs each claim, and the rerun shows as the victim's second attempt.
    let rerun = format!("evaluating {}#{} (attempt 2)", victim.search, victim.step);
    assert!(
        log.contains(&rerun),
        "no {rerun:?} in worker B's log:\n{log}"
    );
    for r in store.all().unwrap() {
        assert_eq!(
            r.status,
            EvalStatus::Ok,
            "{}#{}: {:?}",
            r.search,
            r.step,
            r.error
        );
        let expected = if r.id == victim.id { 2 } else { 1 };
        assert_eq!(
            r.attempts, expected,
            "{}#{} claimed {} times",
            r.search, r.step, r.attempts
        );
    }
}

/// Stage 3 stores a hand's rows again under a twin cell's name when the two are the same evaluation. Each copy
/// is stored done: a worker claiming as fast as it can beside 100 copies never gets one to run.
#[test]
fn a_copied_row_is_never_offered_to_a_worker() {
    use dexco::protocol::Stage3Hand;
    use dexco::settings::ControllerKind;
    let pg = PgServer::start();
    let url = pg.url();
    let store = connect(&url, "copies");
    store.pin_config("test study").unwrap();
    let settings = Settings::default();
    let mut originals = Vec::new();
    for step in 0..100 {
        let mut row = common::pending_cube_row(step, step as u64, &settings);
        store.insert_pending(&row).unwrap();
        row.status = EvalStatus::Ok;
        row.score = Some(step as f64);
        store.complete(&row).unwrap();
        originals.push(store.get(SearchId::Stage2, step).unwrap().unwrap());
    }
    let stop = std::sync::atomic::AtomicBool::new(false);
    let claimed = std::thread::scope(|s| {
        let claimer = s.spawn(|| {
            let claimer = connect(&url, "copies");
            let mut claimed = Vec::new();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                if let Some((row, _)) = claimer.claim_next(60.0).unwrap() {
                    claimed.push(format!("{}#{}", row.search, row.step));
                }
            }
            claimed
        });
        let twin = SearchId::stage3(Stage3Hand::SearchBest, ControllerKind::Mppi);
        for original in &originals {
            let copy = store.copy_done(original, twin).unwrap();
            assert_eq!((copy.status, copy.score), (EvalStatus::Ok, original.score));
            assert_eq!(copy.worker, original.worker, "who evaluated it");
        }
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        claimer.join().unwrap()
    });
    assert!(
        claimed.is_empty(),
        "a worker was offered copies: {claimed:?}"
    );
}

/// A worker whose evaluation someone else stored (the coordinator storing a copy of the same design's result)
/// stops it at its next heartbeat instead of running it to its end for a result the store would refuse.
#[test]
fn a_worker_stops_an_evaluation_whose_lease_it_lost() {
    let pg = PgServer::start();
    let url = pg.url();
    let store = connect(&url, "lost");
    // An episode of minutes: run to its end, it would outlast the wait below many times over.
    seed_study(&store, 1, 20_000);
    let a = worker_with(&url, "lost", 1.0, &["--verbose"]);
    let a_name = host_pid(&a);
    wait_for_claim(&store, &a_name);
    let mut done = store.get(SearchId::Stage2, 0).unwrap().unwrap();
    done.status = EvalStatus::Ok;
    done.score = Some(0.0);
    store.complete(&done).unwrap();
    store.set_finished(true).unwrap();
    let (out, log) = finish_with_log(a, 20);
    assert!(out.contains("0 evaluations stored, 1 refused"), "A: {out}");
    assert!(log.contains("lost; stopping it"), "A: {log}");
    let row = store.get(SearchId::Stage2, 0).unwrap().unwrap();
    assert_eq!((row.status, row.score), (EvalStatus::Ok, Some(0.0)));
}

/// Ctrl-C stops a worker at its next control step: it exits with code 130 at once, its evaluation is pending
/// again with its progress in the store rather than held for the rest of a 10-minute lease, and another worker
/// goes on from that progress to the result of an evaluation never interrupted, to the bit.
#[test]
fn a_worker_stopped_by_ctrl_c_gives_its_evaluation_back_with_its_progress() {
    let pg = PgServer::start();
    let url = pg.url();
    let store = connect(&url, "ctrl-c");
    seed_study(&store, 1, 400);
    let start = |study: &str| {
        dexco_command()
            .args([
                "worker", "--store", &url, "--study", study, "--lease", "600",
            ])
            .args(["--checkpoint-every", "0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut a = start("ctrl-c");
    let key = SearchId::Stage2.checkpoint_key(0);
    let steps_kept = || {
        store
            .meta(&key)
            .unwrap()
            .and_then(|v| v["current"]["steps"].as_u64())
    };
    wait_for(120, "worker A's first checkpoints", || {
        steps_kept().is_some_and(|s| s >= 5)
    });
    signal(&a, "-INT");
    let began = Instant::now();
    let status = loop {
        if let Some(status) = a.try_wait().unwrap() {
            break status;
        }
        assert!(
            began.elapsed() < Duration::from_secs(30),
            "worker A did not stop on Ctrl-C"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let log = String::from_utf8_lossy(&a.wait_with_output().unwrap().stderr).to_string();
    assert_eq!(status.code(), Some(130), "{log}");
    assert!(log.contains("given back with its progress"), "{log}");
    let row = store.all().unwrap().remove(0);
    assert_eq!(
        row.status,
        EvalStatus::Pending,
        "the lease was not given back"
    );
    let kept = steps_kept().expect("the progress was not kept");
    assert!((5..400).contains(&kept), "{kept} steps kept");

    let b = start("ctrl-c");
    wait_for(120, "worker B to finish the evaluation", || {
        all_done(&store)
    });
    store.set_finished(true).unwrap();
    finish(b, 30);
    assert!(
        steps_kept().is_none(),
        "the stored row's checkpoint was left"
    );
    let straight = connect(&url, "straight");
    seed_study(&straight, 1, 400);
    let c = start("straight");
    wait_for(120, "the uninterrupted evaluation", || all_done(&straight));
    straight.set_finished(true).unwrap();
    finish(c, 30);
    let (resumed, whole) = (
        store.all().unwrap().remove(0),
        straight.all().unwrap().remove(0),
    );
    assert_eq!(resumed.status, EvalStatus::Ok, "{:?}", resumed.error);
    assert_eq!(resumed.attempts, 2);
    assert_eq!(
        resumed.score.map(f64::to_bits),
        whole.score.map(f64::to_bits)
    );
    assert_eq!(resumed.pair_values, whole.pair_values);
}

#[test]
fn a_worker_stopped_past_its_lease_has_its_late_result_refused() {
    let pg = PgServer::start();
    let url = pg.url();
    let store = connect(&url, "stop");
    seed_study(&store, 1, 120);
    let a = worker(&url, "stop", 1.0);
    let a_name = host_pid(&a);
    wait_for_claim(&store, &a_name);
    signal(&a, "-STOP");
    std::thread::sleep(Duration::from_millis(2500)); // well past the 1 s lease
    let b = worker(&url, "stop", 10.0);
    let b_name = host_pid(&b);
    wait_for(120, "worker B to finish the evaluation", || {
        all_done(&store)
    });
    signal(&a, "-CONT");
    store.set_finished(true).unwrap();
    let a_out = finish(a, 60);
    let b_out = finish(b, 30);
    let row = store.get(SearchId::Stage2, 0).unwrap().unwrap();
    assert_eq!((row.status, row.attempts), (EvalStatus::Ok, 2));
    assert_eq!(
        row.worker.as_deref(),
        Some(b_name.as_str()),
        "B's result stands"
    );
    assert!(
        a_out.contains("0 evaluations stored, 1 refused"),
        "A: {a_out}"
    );
    assert!(
        b_out.contains("1 evaluations stored, 0 refused"),
        "B: {b_out}"
    );
}

/// A store opened without a study (a worker for any study) is finished only once every study in it is: none
/// while the store is empty, nor while one of two studies runs.
#[test]
fn a_store_without_a_study_is_finished_once_every_study_is() {
    let pg = PgServer::start();
    let url = pg.url();
    let any = connect(&url, "");
    assert!(
        !any.finished().unwrap(),
        "an empty store has nothing finished"
    );
    let (a, b) = (connect(&url, "a"), connect(&url, "b"));
    a.pin_config("a").unwrap();
    b.pin_config("b").unwrap();
    a.set_finished(true).unwrap();
    assert!(!any.finished().unwrap(), "study b still runs");
    b.set_finished(false).unwrap();
    assert!(!any.finished().unwrap(), "study b still runs");
    b.set_finished(true).unwrap();
    assert!(any.finished().unwrap());
    assert!(a.finished().unwrap() && b.finished().unwrap());
}

#[test]
fn four_concurrent_claimers_never_share_an_evaluation() {
    let pg = PgServer::start();
    let url = pg.url();
    let store = connect(&url, "claims");
    store.pin_config("claims").unwrap();
    for step in 0..400 {
        store
            .insert_pending(&Evaluation {
                search: SearchId::Stage2,
                step,
                ..Evaluation::default()
            })
            .unwrap();
    }
    let claimed: Vec<Vec<i64>> = std::thread::scope(|s| {
        let hands: Vec<_> = (0..4)
            .map(|_| {
                s.spawn(|| {
                    let mine = connect(&url, "claims");
                    let mut ids = Vec::new();
                    while let Some((row, lease)) = mine.claim_next(60.0).unwrap() {
                        let done = Evaluation {
                            status: EvalStatus::Ok,
                            score: Some(row.step as f64),
                            ..row.clone()
                        };
                        assert!(mine.complete_leased(&lease, &done).unwrap());
                        ids.push(row.id);
                    }
                    ids
                })
            })
            .collect();
        hands.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let all: Vec<i64> = claimed.iter().flatten().copied().collect();
    let unique: HashSet<i64> = all.iter().copied().collect();
    assert_eq!(
        (all.len(), unique.len()),
        (400, 400),
        "no evaluation claimed twice, none left"
    );
    assert!(
        claimed.iter().all(|c| !c.is_empty()),
        "every claimer got work: {:?}",
        claimed.iter().map(Vec::len).collect::<Vec<_>>()
    );
    assert!(
        store
            .all()
            .unwrap()
            .iter()
            .all(|r| r.attempts == 1 && r.status == EvalStatus::Ok)
    );
}

#[test]
fn workers_ride_out_a_server_crash_and_restart() {
    let pg = PgServer::start();
    let url = pg.url();
    let store = connect(&url, "crash");
    seed_study(&store, 6, 60);
    let a = worker(&url, "crash", 10.0);
    let b = worker(&url, "crash", 10.0);
    wait_for(120, "a first result", || {
        store.all().unwrap().iter().any(|r| r.status.is_done())
    });
    pg.crash_restart();
    wait_for(180, "every evaluation to finish", || all_done(&store));
    store.set_finished(true).unwrap();
    let outs = [finish(a, 60), finish(b, 60)];
    let rows = store.all().unwrap();
    assert_eq!(rows.len(), 6, "nothing lost");
    for r in &rows {
        assert_eq!(r.status, EvalStatus::Ok, "{}#{}", r.search, r.step);
        assert!(
            r.attempts <= 2,
            "{}#{} claimed {} times",
            r.search,
            r.step,
            r.attempts
        );
    }
    assert!(
        outs.iter().all(|o| o.contains(" 0 refused")),
        "no worker lost a lease over a 1-s outage: {outs:?}"
    );
}

const TINY: Tiny = Tiny {
    threads: 1,
    parallel_designs: 2,
    friction_objects: &["set10:0", "set10:1"],
    params: &["kp", "tip_friction"],
    steps: 20,
    stage3_steps: 5,
    fingertips: &[],
};

/// (search, step, status, score, design) of every row, in (search, step) order: what a run computed.
fn results(store: &Store) -> Vec<(String, i64, String, Option<f64>, String)> {
    let mut v: Vec<_> = store
        .all()
        .unwrap()
        .into_iter()
        .map(|r| {
            (
                r.search.to_string(),
                r.step,
                r.status.to_string(),
                r.score,
                serde_json::to_string(&r.design).unwrap(),
            )
        })
        .collect();
    v.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
    v
}

#[test]
fn a_killed_coordinator_resumes_with_a_worker_and_matches_the_sqlite_run() {
    killed_coordinator_resumes_and_matches_sqlite(&TINY);
}

/// A run over the hand's shape (the morphology families, the finger count among them, beside a paper lever)
/// takes the same path: killed, resumed with a worker, the rows the SQLite run's.
#[test]
fn a_killed_morphology_coordinator_resumes_with_a_worker_and_matches_the_sqlite_run() {
    killed_coordinator_resumes_and_matches_sqlite(&Tiny {
        params: &["palm_width_scale", "finger_count", "tip_friction"],
        ..TINY
    });
}

/// A coordinator on PostgreSQL killed with SIGKILL after four results and started again, with a worker beside
/// it, finishes the run with exactly the rows the same config computes on SQLite in one process.
fn killed_coordinator_resumes_and_matches_sqlite(tiny: &Tiny) {
    let pg = PgServer::start();
    let url = pg.url();
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("tiny.toml");
    std::fs::write(&config, tiny.toml()).unwrap();
    let coordinator = || {
        dexco_command()
            .args(["codesign", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(tmp.path().join("pg"))
            .args([
                "--store",
                &url,
                "--study",
                "tiny",
                "--lease",
                "3",
                "--evaluators",
                "1",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let store = connect(&url, "tiny");
    let mut c = coordinator();
    let w = worker(&url, "tiny", 3.0);
    let w_name = host_pid(&w);
    wait_for(300, "four results", || {
        store
            .all()
            .map(|r| r.iter().filter(|r| r.status.is_done()).count() >= 4)
            .unwrap_or(false)
    });
    c.kill().unwrap();
    c.wait().unwrap();
    let o = coordinator().wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    finish(w, 30);
    // The same study on SQLite in one process: the distributed run computed exactly the same.
    let o = dexco_command()
        .args(["codesign", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(tmp.path().join("lite"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lite = Store::open(&tmp.path().join("lite")).unwrap();
    let rows = store.all().unwrap();
    assert!(rows.iter().all(|r| r.status.is_done() && r.attempts <= 2));
    assert!(
        rows.iter()
            .any(|r| r.worker.as_deref() == Some(w_name.as_str())),
        "the worker evaluated some rows"
    );
    assert_eq!(results(&store), results(&lite));
    assert!(tmp.path().join("pg/report/summary.md").is_file());
}

/// A stage 1 of 28 evaluations (2 baselines and 4 parameters × 4 steps on two pairs each; each parameter's pick
/// and the baseline raced on 2 confirmation pairs, one row per pair: 4 × 2 + 2) at `steps` control steps with
/// MPPI `samples` × `horizon` (no friction parameter, two friction objects), so that two processes can share it
/// evenly.
fn stage1(steps: usize, samples: usize, horizon: usize) -> String {
    format!(
        r#"
threads = 1
friction_objects = ["set10:0", "set10:1"]
[stage1]
params = ["kp", "joint_damping", "armature", "mass_scale"]
samples = 4
random_starts = 2
steps = {steps}
mppi = {{ samples = {samples}, horizon = {horizon}, knots = 4 }}
[confirm]
race = {{ looks = [2], min_accept = 2, alpha = 0.6 }}
"#
    )
}

/// Each process's stage-1 evaluations of `study` — who (`host:pid`), and when, on the database's clock: start
/// (finish − wall time) and finish, s.
fn stage1_intervals(url: &str, study: &str) -> Vec<(String, f64, f64)> {
    let mut c = ::postgres::Client::connect(url, ::postgres::NoTls).unwrap();
    c.query(
        "SELECT worker, extract(epoch FROM finished_at::timestamptz)::double precision - wall_s,
             extract(epoch FROM finished_at::timestamptz)::double precision
         FROM evaluations WHERE study = $1 AND finished_at IS NOT NULL
             AND (search LIKE 'stage1/%' OR search LIKE 'confirm1/%')",
        &[&study],
    )
    .unwrap()
    .iter()
    .map(|r| (r.get(0), r.get(1), r.get(2)))
    .collect()
}

/// Evaluation seconds summed over all rows, divided by the time at least one evaluation ran: 1 when the
/// processes took turns, 2 when two evaluated side by side throughout.
fn parallelism(rows: &[(String, f64, f64)]) -> f64 {
    let mut spans: Vec<(f64, f64)> = rows.iter().map(|r| (r.1, r.2)).collect();
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut union, mut reach) = (0.0, f64::NEG_INFINITY);
    for (a, b) in &spans {
        if *b > reach {
            union += b - a.max(reach);
            reach = *b;
        }
    }
    spans.iter().map(|(a, b)| b - a).sum::<f64>() / union
}

/// Rows per process, most first.
fn shares(rows: &[(String, f64, f64)]) -> Vec<usize> {
    let mut by: std::collections::BTreeMap<&str, usize> = Default::default();
    for r in rows {
        *by.entry(r.0.as_str()).or_default() += 1;
    }
    let mut v: Vec<usize> = by.into_values().collect();
    v.sort_by(|a, b| b.cmp(a));
    v
}

/// Starts a coordinator (two designs at once, one of them evaluated here) and a `dexco worker` on study `study`
/// of `config`, and returns the seconds until the coordinator's stage-1 line (both are stopped then).
fn two_processes_to_stage1(
    url: &str,
    config: &std::path::Path,
    out: &std::path::Path,
    study: &str,
) -> f64 {
    let mut c = dexco_command();
    c.args(["codesign", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(["--store", url, "--study", study, "--evaluators", "1"]);
    let mut w = dexco_command()
        .args(["worker", "--store", url, "--study", study, "--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = time_to_stage1(c);
    let _ = w.kill();
    let _ = w.wait();
    t
}

/// What the two-process speed-up rests on, checked from the store rather than timed: with a coordinator that
/// runs two designs at once but evaluates one, and one worker, each process evaluates a fair share of stage 1
/// and the two evaluate side by side. A worker that notices pending rows late (polling) or a stage that puts one
/// design in flight at a time leaves the processes taking turns (parallelism near 1).
#[test]
fn a_coordinator_and_a_worker_evaluate_stage1_side_by_side() {
    let pg = PgServer::start();
    let url = pg.url();
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("s1.toml");
    std::fs::write(
        &config,
        format!("parallel_designs = 2\n{}", stage1(40, 8, 8)),
    )
    .unwrap();
    two_processes_to_stage1(&url, &config, &tmp.path().join("out"), "pair");
    let rows = stage1_intervals(&url, "pair");
    let (par, share) = (parallelism(&rows), shares(&rows));
    eprintln!(
        "stage 1: {} rows, per process {share:?}, parallelism {par:.2}",
        rows.len()
    );
    assert_eq!(rows.len(), 28);
    assert!(
        share.len() == 2 && share[1] >= 6,
        "each process evaluated at least a quarter: {share:?}"
    );
    // Taking turns gives ≈ 1.0, side by side ≈ 2. Measured on two cores: 1.85–1.86 with the load average at
    // 7.5–8.5, 1.49 at worst on a loaded machine; 1.25 lies halfway between taking turns and that worst case.
    assert!(
        par >= 1.25,
        "the two processes mostly took turns: parallelism {par:.2}"
    );
}

/// `--in-flight 3`: a search proposes its next step while earlier ones run, with a worker evaluating beside the
/// coordinator. The stage finishes, and the rows proposed while others ran record what they were based on.
#[test]
fn proposals_with_steps_in_flight_record_what_they_were_based_on() {
    let pg = PgServer::start();
    let url = pg.url();
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("s1.toml");
    let cfg = stage1(40, 8, 8).replace("samples = 4\n", "samples = 6\n");
    std::fs::write(&config, format!("parallel_designs = 1\n{cfg}")).unwrap();
    let mut c = dexco_command();
    c.args(["codesign", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(tmp.path().join("out"))
        .args([
            "--store",
            &url,
            "--study",
            "q",
            "--evaluators",
            "1",
            "--in-flight",
            "3",
        ]);
    let mut w = worker(&url, "q", 10.0);
    time_to_stage1(c);
    let _ = w.kill();
    let _ = w.wait();
    let rows: Vec<Evaluation> = connect(&url, "q")
        .all()
        .unwrap()
        .into_iter()
        .filter(|r| matches!(r.search, SearchId::Stage1(Stage1Of::Param(_))))
        .collect();
    assert_eq!(rows.len(), 4 * 6, "four searches of six steps");
    assert!(rows.iter().all(|r| r.status.is_done()));
    let with_flight: Vec<&Evaluation> = rows
        .iter()
        .filter(|r| {
            r.proposal
                .as_ref()
                .is_some_and(|p| p["in_flight"].as_array().is_some_and(|a| !a.is_empty()))
        })
        .collect();
    assert!(
        !with_flight.is_empty(),
        "no proposal was made with a step in flight"
    );
    for r in &with_flight {
        let p = r.proposal.as_ref().unwrap();
        let (done, flying) = (
            p["done"].as_array().unwrap(),
            p["in_flight"].as_array().unwrap(),
        );
        assert!(
            done.iter()
                .chain(flying)
                .all(|s| s.as_i64().unwrap() < r.step),
            "{}#{} was based on later steps: {p}",
            r.search,
            r.step
        );
        assert!(flying.len() <= 2, "at most two others in flight: {p}");
        assert!(
            ["kriging_believer", "constant_liar_minimum"]
                .contains(&p["pending_strategy"].as_str().unwrap()),
            "{p}"
        );
    }
}

/// Seconds from start until `cmd` prints its stage-1 summary line, "stage 1: N evaluations; active parameters
/// …" (then it is killed). Not the progress lines "stage 1: k/N done" before it (a bench that stopped at the
/// first of those timed the first evaluation, which both set-ups run alone).
fn time_to_stage1(mut cmd: Command) -> f64 {
    use std::io::BufRead;
    let began = Instant::now();
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut at = None;
    for line in out.lines() {
        let line = line.unwrap();
        if line.starts_with("stage 1:") && line.contains("active parameters") {
            at = Some(began.elapsed().as_secs_f64());
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    at.expect("no stage-1 line")
}

/// The scale budget (two processes ≤ 0.6× one): two worker processes (the coordinator evaluating one design at a time, one
/// `dexco worker`, one rollout thread each) against one process with one thread, on the same stage 1 (28
/// evaluations of 100 steps, MPPI 16 × 16 on two pairs: ~2 s each, over 30 s for one process, so that
/// evaluation, not start-up, dominates), alternating, three runs each. Prints the times, the ratio of medians,
/// and, per two-process run, each process's rows and the parallelism read from the store; asserts nothing about
/// time (the machine is shared: run it on an idle one).
/// `cargo test --release --test distributed -- --ignored --nocapture stage1`
#[test]
#[ignore]
fn bench_stage1_two_processes_against_one() {
    let pg = PgServer::start();
    let url = pg.url();
    let tmp = tempfile::tempdir().unwrap();
    let one = tmp.path().join("one.toml");
    std::fs::write(
        &one,
        format!("parallel_designs = 1\n{}", stage1(100, 16, 16)),
    )
    .unwrap();
    let two = tmp.path().join("two.toml");
    std::fs::write(
        &two,
        format!("parallel_designs = 2\n{}", stage1(100, 16, 16)),
    )
    .unwrap();
    let (mut t1, mut t2) = (vec![], vec![]);
    for rep in 0..3 {
        let mut c = dexco_command();
        c.args(["codesign", "--config"])
            .arg(&one)
            .arg("--out")
            .arg(tmp.path().join(format!("one{rep}")));
        t1.push(time_to_stage1(c));
        let study = format!("two{rep}");
        t2.push(two_processes_to_stage1(
            &url,
            &two,
            &tmp.path().join(&study),
            &study,
        ));
        let rows = stage1_intervals(&url, &study);
        let share = shares(&rows);
        println!(
            "two processes, run {rep}: rows per process {share:?}, parallelism {:.2}",
            parallelism(&rows)
        );
        // What the timing compares must hold: all of stage 1, shared between the two processes.
        assert_eq!(rows.len(), 28, "run {rep}");
        assert!(share.len() == 2 && share[1] >= 6, "run {rep}: {share:?}");
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (m1, m2) = (median(&t1), median(&t2));
    println!(
        "stage 1 (28 evaluations): one process {t1:.1?} s, two processes {t2:.1?} s; ratio of medians {:.2}",
        m2 / m1
    );
}

/// The two commands that open a store, on study `s` of `url`: a worker for one evaluation, and the quick
/// co-design into `out`.
fn store_commands<'a>(url: &'a str, out: &'a str) -> [Vec<&'a str>; 2] {
    [
        vec![
            "worker",
            "--store",
            url,
            "--study",
            "s",
            "--max-evaluations",
            "1",
        ],
        vec![
            "codesign", "--preset", "quick", "--store", url, "--study", "s", "--out", out,
        ],
    ]
}

/// A store the server refuses for good — a wrong password, an unknown database or role — is bad input: one line
/// with the server's reason and the URL without its password, exit code 2, in seconds and without retrying; the
/// right password still connects.
#[test]
fn a_wrong_password_or_an_unknown_database_is_refused_at_once() {
    let pg = common::pg_server::PgServer::start_with_password("s3cret");
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        (
            pg.url_of("dexco:wrong", "postgres"),
            "password authentication failed",
        ),
        (
            pg.url_of("dexco:s3cret", "nosuchdb"),
            "database \"nosuchdb\" does not exist",
        ),
        (
            pg.url_of("nobody:wrong", "postgres"),
            "password authentication failed",
        ),
        (
            "postgresql://dexco:s3cret@127.0.0.1:notaport/postgres".to_string(),
            "invalid",
        ),
    ];
    let out = tmp.path().join("run");
    for (url, says) in &cases {
        for args in store_commands(url, out.to_str().unwrap()) {
            let began = std::time::Instant::now();
            let (code, _, err) = common::dexco(&args);
            let took = began.elapsed().as_secs_f64();
            eprintln!("{} {url}: {} ({took:.2} s)", args[0], err.trim());
            assert_eq!(code, 2, "{}: {err}", args[0]);
            assert_eq!(err.trim().lines().count(), 1, "{err}");
            assert!(err.contains(says), "{err} does not say {says}");
            assert!(!err.contains("s3cret") && !err.contains("wrong"), "{err}");
            assert!(!err.contains("retrying"), "{err}");
            // Well within the 121 s a retried refusal took; a few seconds at most on a loaded machine.
            assert!(took < 30.0, "{} took {took} s", args[0]);
        }
    }
    let store = dexco::store::Store::connect(
        &pg.url_of("dexco:s3cret", "postgres"),
        "s",
        std::time::Duration::from_secs(30),
    );
    assert!(store.is_ok(), "{:?}", store.err());
}

/// A PostgreSQL store records the schema version it was made with; one that records another, or (recording
/// none, as the stores made before versions were) lacks columns, is refused by `dexco worker` and `dexco codesign`
/// at once: one line naming the store and both versions, exit code 2. The store's own version opens.
#[test]
fn a_store_of_another_schema_version_is_refused_naming_both_versions() {
    let pg = PgServer::start();
    let url = pg.url();
    drop(connect(&url, "s"));
    let mut admin = postgres::Client::connect(&url, postgres::NoTls).unwrap();
    let comment = |c: &mut postgres::Client| -> Option<String> {
        c.query_one(
            "SELECT obj_description('evaluations'::regclass, 'pg_class')",
            &[],
        )
        .unwrap()
        .get(0)
    };
    let current = dexco::store::SCHEMA_VERSION;
    assert_eq!(
        comment(&mut admin).as_deref(),
        Some(format!("dexco run store, schema version {current}").as_str())
    );
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let refused = |says: &str| {
        for args in store_commands(&url, out.to_str().unwrap()) {
            let began = Instant::now();
            let (code, _, err) = common::dexco(&args);
            eprintln!("{}: {}", args[0], err.trim());
            assert_eq!(code, 2, "{}: {err}", args[0]);
            assert_eq!(err.trim().lines().count(), 1, "{err}");
            assert!(err.contains(&format!("run store {url}")), "{err}");
            assert!(err.contains(says), "{err} does not say {says}");
            assert!(
                err.contains(&format!("this dexco reads version {current}")),
                "{err}"
            );
            assert!(!err.contains("retrying"), "{err}");
            assert!(began.elapsed() < Duration::from_secs(30), "{}", args[0]);
        }
    };

    let newer = current + 98;
    admin
        .batch_execute(&format!(
            "COMMENT ON TABLE evaluations IS 'dexco run store, schema version {newer}'"
        ))
        .unwrap();
    refused(&format!("schema version {newer} (a newer dexco wrote it)"));
    assert_eq!(
        comment(&mut admin).as_deref(),
        Some(format!("dexco run store, schema version {newer}").as_str()),
        "a refused store is not written"
    );

    admin
        .batch_execute(
            "COMMENT ON TABLE evaluations IS NULL; ALTER TABLE evaluations DROP COLUMN lease_token",
        )
        .unwrap();
    refused(&format!("schema version older than {current}"));

    // A store that records no version but has every column (made before versions were recorded) opens.
    admin
        .batch_execute("ALTER TABLE evaluations ADD COLUMN lease_token TEXT")
        .unwrap();
    assert!(Store::connect(&url, "s", Duration::from_secs(30)).is_ok());
}

/// A row another program wrote into a shared store with a design that is not one: the worker that claims it stops
/// with one line naming the row by its study, search and step, exit code 2, and never evaluates the baseline hand
/// in its place.
#[test]
fn a_worker_that_claims_a_corrupt_row_names_it_and_exits_2() {
    let pg = PgServer::start();
    let url = pg.url();
    let store = connect(&url, "s");
    seed_study(&store, 1, 5);
    let mut admin = postgres::Client::connect(&url, postgres::NoTls).unwrap();
    let changed = admin
        .execute(
            r#"UPDATE evaluations SET design = '{"foo": 1.0}' WHERE study = 's' AND step = 0"#,
            &[],
        )
        .unwrap();
    assert_eq!(changed, 1);
    let (code, _, err) = common::dexco(&["worker", "--store", &url, "--max-evaluations", "1"]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains(
            "corrupt row: study s, search stage2, step 0 (evaluation 1): stored design: unknown design parameter 'foo'"
        ),
        "{err}"
    );
    let status: String = admin
        .query_one("SELECT status FROM evaluations WHERE study = 's'", &[])
        .unwrap()
        .get(0);
    assert_ne!(status, "ok", "the row was not evaluated");
}
