//! An evaluation stopped part-way goes on from its checkpoint to the results it would have given unstopped: in the
//! library (an episode resumed from a mid-episode checkpoint) and at the command line (`dexco evaluate --out`
//! killed with SIGKILL and run again).

mod common;
use common::dexco;
use dexco::evaluation::{Episode, EvaluationCheckpoint, Observer, Unobserved};
use dexco::metrics::{EpisodeCheckpoint, EpisodeResult};
use dexco::scene::{ObjectSpec, Scene};
use dexco::settings::{ControllerKind, Preset, Settings};
use dexco::sim::Sim;
use std::ops::ControlFlow;
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// The default evaluator, small: few samples and 40 control steps, so an episode takes seconds.
fn small(kind: ControllerKind) -> Settings {
    let mut s = Preset::Default.settings();
    for kv in [
        "episode.steps=40",
        "mppi.samples=8",
        "dial.samples=16",
        "dial.iterations_init=3",
        "threads=2",
    ] {
        s.set(kv).unwrap();
    }
    if kind == ControllerKind::Mppi {
        // Re-grasps on: their counters and the home they rewrite are controller state a checkpoint must keep.
        for kv in ["mppi.regrasp_gap=0.004", "mppi.regrasp_after=2"] {
            s.set(kv).unwrap();
        }
    }
    s
}

/// An episode's result with its wall time (the one thing a resumed episode may change) zeroed.
fn timeless(mut r: EpisodeResult) -> EpisodeResult {
    r.wall_s = 0.0;
    r
}

/// An episode of the default hand with `object`, going on from `resume` if given.
fn episode_from(
    object: &ObjectSpec,
    kind: ControllerKind,
    settings: &Settings,
    seed: u64,
    resume: Option<&EpisodeCheckpoint>,
    observer: &mut dyn Observer,
) -> EpisodeResult {
    let scene = Scene::build(&Preset::Default.hand(), object).unwrap();
    Episode::new(&scene, kind, settings, seed)
        .resume(resume)
        .run(observer)
}

/// The control steps an episode reports, and the checkpoints it offers (all of them, or only the first).
#[derive(Default)]
struct Seen {
    steps: Vec<usize>,
    checkpoints: Vec<EpisodeCheckpoint>,
    only_first: bool,
}

impl Observer for Seen {
    fn step(&mut self, steps: usize, _u: &[f64], _sim: &Sim) -> ControlFlow<()> {
        self.steps.push(steps);
        ControlFlow::Continue(())
    }
    fn checkpoint(&mut self, _done: &[EpisodeResult], make: &dyn Fn() -> EpisodeCheckpoint) {
        if !self.only_first || self.checkpoints.is_empty() {
            self.checkpoints.push(make());
        }
    }
}

fn resumes_to_the_same_result(kind: ControllerKind) {
    let settings = small(kind);
    let object = ObjectSpec::named("prism").unwrap();
    let mut seen = Seen::default();
    let straight = episode_from(&object, kind, &settings, 5, None, &mut seen);
    let checkpoints = seen.checkpoints;
    assert_eq!(straight.status, dexco::metrics::Status::Ok, "{straight:?}");
    assert_eq!(straight.steps, 40, "the episode ended early: {straight:?}");
    // A checkpoint is offered after every step but the last.
    assert_eq!(checkpoints.len(), 39);
    for at in [1, 8, 23, 38] {
        // Through JSON, as the checkpoint file carries it.
        let text = serde_json::to_string(&checkpoints[at]).unwrap();
        let checkpoint: EpisodeCheckpoint = serde_json::from_str(&text).unwrap();
        assert_eq!(checkpoint, checkpoints[at]);
        assert_eq!(checkpoint.steps, at + 1);
        let mut seen = Seen::default();
        let resumed = episode_from(&object, kind, &settings, 5, Some(&checkpoint), &mut seen);
        assert_eq!(
            seen.steps.first(),
            Some(&(at + 2)),
            "it did not go on from the checkpoint"
        );
        assert_eq!(
            timeless(resumed),
            timeless(straight.clone()),
            "{kind:?} resumed after control step {} differs from the uninterrupted episode",
            at + 1
        );
    }
}

#[test]
fn an_mppi_episode_resumed_from_a_checkpoint_ends_as_the_uninterrupted_one() {
    resumes_to_the_same_result(ControllerKind::Mppi);
}

#[test]
fn a_dial_episode_resumed_from_a_checkpoint_ends_as_the_uninterrupted_one() {
    resumes_to_the_same_result(ControllerKind::Dial);
}

#[test]
fn a_checkpoint_of_another_episode_is_refused() {
    let settings = small(ControllerKind::Dial);
    let cube = ObjectSpec::cube();
    let mut first = Seen {
        only_first: true,
        ..Seen::default()
    };
    episode_from(&cube, ControllerKind::Dial, &settings, 1, None, &mut first);
    let checkpoint = first.checkpoints.remove(0);
    // The checkpoint taken up by another episode: it fails, and says why.
    let refusal = |kind, seed| {
        let r = episode_from(
            &cube,
            kind,
            &settings,
            seed,
            Some(&checkpoint),
            &mut Unobserved,
        );
        assert_eq!(r.status, dexco::metrics::Status::Failed, "{r:?}");
        r.error.unwrap_or_default()
    };
    let other_seed = refusal(ControllerKind::Dial, 2);
    assert!(other_seed.contains("not of this episode"), "{other_seed}");
    // An MPPI episode cannot take up DIAL-MPC's state.
    let other_controller = refusal(ControllerKind::Mppi, 1);
    assert!(
        other_controller.contains("mppi state"),
        "{other_controller}"
    );
}

const EVALUATE: &[&str] = &[
    "evaluate",
    "--controller",
    "dial",
    "--object",
    "cube",
    "--episodes",
    "2",
    "--seed",
    "3",
    "--set",
    "episode.steps=60",
    "--set",
    "dial.samples=16",
    "--set",
    "dial.iterations_init=3",
];

fn episodes_of(out: &Path) -> Vec<serde_json::Value> {
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap();
    let mut episodes = doc["episodes"].as_array().unwrap().clone();
    for e in &mut episodes {
        e["wall_s"] = 0.0.into();
    }
    episodes
}

fn current_steps(checkpoint: &Path) -> Option<(usize, u64)> {
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(checkpoint).ok()?).ok()?;
    let done = doc["done"].as_array()?.len();
    Some((done, doc["current"]["steps"].as_u64().unwrap_or(0)))
}

#[test]
fn a_killed_evaluation_resumes_to_the_results_of_an_uninterrupted_one() {
    let tmp = tempfile::tempdir().unwrap();
    let straight = tmp.path().join("straight.json");
    let (code, _, err) = dexco(&[EVALUATE, &["--out", straight.to_str().unwrap()]].concat());
    assert_eq!(code, 0, "{err}");
    assert!(
        !dexco::evaluation::checkpoint_path(&straight).exists(),
        "a finished evaluation left its checkpoint"
    );

    let killed = tmp.path().join("killed.json");
    let checkpoint = dexco::evaluation::checkpoint_path(&killed);
    let mut child = common::dexco_command()
        .args(EVALUATE)
        .args(["--out", killed.to_str().unwrap(), "--checkpoint-every", "0"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Killed in the second episode, part-way: the first is finished, the second under way.
    let began = Instant::now();
    loop {
        if let Some((1, steps)) = current_steps(&checkpoint)
            && steps >= 10
        {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the evaluation ended before it could be killed"
        );
        assert!(began.elapsed() < Duration::from_secs(300), "no checkpoint");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let (done, at) = current_steps(&checkpoint).unwrap();
    assert!(
        done == 1 && (10..60).contains(&at),
        "killed at {done} done, step {at}"
    );
    // Only a finished evaluation writes `--out`, so a file there means finished, not a stub from the start.
    assert!(!killed.exists(), "a killed evaluation left its --out file");

    let (code, stdout, err) = dexco(&[EVALUATE, &["--out", killed.to_str().unwrap()]].concat());
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains("resuming from") && stdout.contains("1 of 2 episodes done"),
        "{stdout}"
    );
    assert_eq!(episodes_of(&killed), episodes_of(&straight));
    assert!(
        !checkpoint.exists(),
        "the resumed evaluation left its checkpoint"
    );
}

#[test]
fn a_checkpoint_that_does_not_fit_is_refused_in_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("e.json");
    let checkpoint = dexco::evaluation::checkpoint_path(&out);
    let out_s = out.to_str().unwrap();
    std::fs::write(&checkpoint, "{\"request\": 1, \"done\": [").unwrap();
    let (code, _, err) = dexco(&[EVALUATE, &["--out", out_s]].concat());
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("is not one dexco wrote") && err.contains("e.checkpoint.json"),
        "{err}"
    );

    // A checkpoint of the same command with another sample count: the setting is named, the file kept.
    let mut settings = Preset::Default.settings();
    for kv in [
        "episode.steps=60",
        "dial.samples=32",
        "dial.iterations_init=3",
    ] {
        settings.set(kv).unwrap();
    }
    let request = dexco::evaluation::request_json(
        Preset::Default,
        &dexco::hands::HandSpec::allegro(),
        &Preset::Default.hand(),
        ControllerKind::Dial,
        &settings,
        &[ObjectSpec::cube()],
        (2, 3),
    );
    let other = EvaluationCheckpoint {
        request,
        done: Vec::new(),
        current: None,
    };
    other.write(&checkpoint).unwrap();
    let (code, _, err) = dexco(&[EVALUATE, &["--out", out_s]].concat());
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("of another evaluation") && err.contains("controller"),
        "{err}"
    );
    assert!(
        checkpoint.exists(),
        "a checkpoint that was refused was deleted"
    );

    let (code, _, err) = dexco(&[EVALUATE, &["--out", out_s, "--checkpoint-every", "-1"]].concat());
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--checkpoint-every"), "{err}");
}

#[test]
fn off_a_terminal_progress_lines_go_to_stderr_as_often_as_checkpoints() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("e.json");
    let args = [
        "evaluate",
        "--object",
        "cube",
        "--set",
        "episode.steps=5",
        "--set",
        "mppi.samples=4",
        "--checkpoint-every",
        "0",
        "--out",
        out.to_str().unwrap(),
    ];
    let (code, _, err) = dexco(&args);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("control step")).collect();
    assert_eq!(
        lines,
        (1..=5)
            .map(|t| format!("cube seed 0: control step {t}/5 (episode 1 of 1)"))
            .collect::<Vec<_>>(),
        "{err}"
    );
    // At the default pace a short run prints none.
    let (code, _, err) = dexco(
        &args[..args.len() - 4]
            .iter()
            .chain(&args[args.len() - 2..])
            .copied()
            .collect::<Vec<_>>(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("control step"), "{err}");
}

/// Progress in memory: what a killed evaluation left (`kept`), and every checkpoint this run offers.
struct Memory {
    kept: Option<EvaluationCheckpoint>,
    offered: Vec<EvaluationCheckpoint>,
}

impl Memory {
    fn of(kept: Option<EvaluationCheckpoint>) -> Memory {
        Memory {
            kept,
            offered: Vec::new(),
        }
    }
}

impl dexco::evaluation::Observer for Memory {
    fn load(&mut self) -> Option<EvaluationCheckpoint> {
        self.kept.clone()
    }
    fn checkpoint(&mut self, done: &[EpisodeResult], current: &dyn Fn() -> EpisodeCheckpoint) {
        self.offered.push(EvaluationCheckpoint {
            request: serde_json::Value::Null,
            done: done.to_vec(),
            current: Some(current()),
        });
    }
    fn finished(&mut self, done: &[EpisodeResult]) -> ControlFlow<()> {
        self.offered.push(EvaluationCheckpoint {
            request: serde_json::Value::Null,
            done: done.to_vec(),
            current: None,
        });
        ControlFlow::Continue(())
    }
}

/// A stored evaluation (a design on two pairs, as a codesign row runs it) taken up from a checkpoint in its second
/// episode ends as the uninterrupted one; and it does go on from the checkpoint rather than start over: a
/// checkpoint whose return so far is doctored by +1000 ends exactly 1000 higher.
#[test]
fn a_codesign_evaluation_goes_on_from_its_journal_inside_an_episode() {
    use dexco::evaluation::{Job, Observer, Unobserved};
    use dexco::run::Objective;
    let settings = small(ControllerKind::Dial);
    let design = Preset::Default.hand();
    let (objects, seeds) = (vec!["cube".to_string()], vec![3, 4]);
    let hand = dexco::hands::HandSpec::allegro();
    let run = |observer: &mut dyn Observer| {
        Job {
            hand: &hand,
            design: &design,
            objects: &objects,
            seeds: &seeds,
            controller: ControllerKind::Dial,
            settings: &settings,
            objective: Objective::Rotation,
        }
        .run(observer)
    };
    let straight = run(&mut Unobserved);
    let mut record = Memory::of(None);
    let recorded = run(&mut record);
    let timeless_all = |v: &[EpisodeResult]| v.iter().cloned().map(timeless).collect::<Vec<_>>();
    assert_eq!(
        timeless_all(&recorded.episodes),
        timeless_all(&straight.episodes)
    );
    let offered = record.offered;
    // Inside the second episode, after its 10th control step: one finished episode and one under way.
    let mid = offered
        .iter()
        .find(|c| c.done.len() == 1 && c.current.as_ref().is_some_and(|e| e.steps == 10))
        .expect("no checkpoint inside the second episode")
        .clone();
    let resumed = run(&mut Memory::of(Some(mid.clone())));
    assert_eq!(
        timeless_all(&resumed.episodes),
        timeless_all(&straight.episodes)
    );
    assert_eq!(resumed.score, straight.score);
    // The return so far feeds nothing back into the episode (the rotation so far paces the goal), so a doctored
    // one shows through unchanged.
    let mut doctored = mid;
    doctored.current.as_mut().unwrap().total += 1000.0;
    let went_on = run(&mut Memory::of(Some(doctored)));
    assert_eq!(
        timeless(went_on.episodes[0].clone()),
        timeless(straight.episodes[0].clone())
    );
    assert_eq!(
        went_on.episodes[1].rotation_z_rad,
        straight.episodes[1].rotation_z_rad
    );
    let gap = went_on.episodes[1].return_ - straight.episodes[1].return_;
    assert!(
        (gap - 1000.0).abs() < 1e-6,
        "return gap {gap}: the checkpoint was not taken up"
    );
    // Progress of other pairs is not this evaluation's: it starts over.
    let mut foreign = offered[offered.len() / 2].clone();
    for e in &mut foreign.done {
        e.seed += 100;
    }
    let fresh = run(&mut Memory::of(Some(foreign)));
    assert_eq!(
        timeless_all(&fresh.episodes),
        timeless_all(&straight.episodes)
    );
}
