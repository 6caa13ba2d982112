//! `dexco._dexco`: the dexco library seen from Python. The pure-Python package `dexco` (python/dexco/) wraps it
//! into the public API: numpy arrays, tables, progress bars.
//!
//! Every check is the library's own (the loaders the CLI also calls, with their typed errors), so bad input
//! raises `ValueError` with the CLI's one-line message. Results cross as JSON text, exactly as the CLI writes them (floats round-trip), and
//! trajectories as bytes of native `f64`, which numpy reads without a copy.

use dexco::design::{Design, Param};
use dexco::evaluation::{Cancel, ObjectScene, Observer, Runner, Unbuilt};
use dexco::hands::HandSpec;
use dexco::metrics::{EpisodeResult, Summary};
use dexco::pipeline::{PipelineError, Request, RunObserver, RunOptions, StageProgress};
use dexco::scene::{ObjectSpec, Scene};
use dexco::settings::{ControllerKind, Preset, Settings};
use dexco::sim::Sim;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// Where the module looks for libmujoco (the checkout's `.mujoco/lib`, as built).
const MUJOCO_LIB_DIR: &str = env!("DEXCO_MUJOCO_LIB_DIR");

/// How often the waiting thread looks for Ctrl-C and reports progress.
const POLL: Duration = Duration::from_millis(100);

/// Bad input (a library loader's typed error, or a check of this module's) as a `ValueError` with its one line.
fn input(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn json_text(v: &impl serde::Serialize) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The evaluator a name gives (`default` or `paper`).
fn preset(name: &str) -> PyResult<Preset> {
    serde_json::from_value(serde_json::Value::String(name.into()))
        .map_err(|_| input(format!("preset '{name}': choose default or paper")))
}

fn controller(name: &str) -> PyResult<ControllerKind> {
    serde_json::from_value(serde_json::Value::String(name.into()))
        .map_err(|_| input(format!("controller '{name}': choose mppi or dial")))
}

/// A hand design: every parameter of the design space has a value.
#[pyclass(module = "dexco._dexco", frozen, eq, from_py_object)]
#[derive(Clone, PartialEq)]
struct DesignCore {
    design: Design,
}

#[pymethods]
impl DesignCore {
    /// Every parameter, `name → value` (per finger for the fingertip lengths).
    fn values(&self) -> Vec<(String, f64)> {
        self.design.to_map().into_iter().collect()
    }

    /// The parameters that differ from dexco's baseline hand.
    fn changes(&self) -> Vec<(String, f64)> {
        self.design.differences().into_iter().collect()
    }

    /// The design as a TOML design file (the parameters that differ from the baseline).
    fn to_toml(&self) -> String {
        self.design.to_toml()
    }

    /// One parameter's value by its canonical name.
    fn get(&self, name: &str) -> PyResult<f64> {
        Param::parse(name)
            .map(|p| self.design.get(p))
            .map_err(input)
    }

    /// "baseline" or the changed parameters, as the CLI prints it.
    fn label(&self) -> String {
        self.design.label()
    }
}

/// One parameter of the design space: name, lower and upper bound, unit, what it changes, baseline value, and
/// why it cannot apply to the hand (if it cannot).
type ParamRow = (String, f64, f64, String, String, f64, Option<String>);

/// A hand file with its mapping (`hand_map`, or FILE.toml beside it), or the built-in Allegro hand for `None`.
fn hand_of(hand: Option<PathBuf>, hand_map: Option<PathBuf>) -> PyResult<Arc<HandSpec>> {
    dexco::hands::load(hand.as_deref(), hand_map.as_deref()).map_err(input)
}

/// A design (of the built-in hand's joints and fingers, as Python's `Design` makes them) on `hand`, as the
/// command line carries `--design` and `--param` to `--hand`: every family the hand has keeps its value, a value
/// the hand has no parameter for is a `ValueError`, and so is a family the hand cannot take.
fn on_hand(design: &Design, hand: &HandSpec) -> PyResult<Design> {
    let design = design.onto(&hand.baseline()).map_err(input)?;
    hand.check_design(&design).map_err(input)?;
    Ok(design)
}

/// The design space, with the baseline values of the preset's hand and what cannot apply to `hand`.
#[pyfunction]
#[pyo3(signature = (preset_name, hand=None, hand_map=None))]
fn params(
    preset_name: &str,
    hand: Option<PathBuf>,
    hand_map: Option<PathBuf>,
) -> PyResult<Vec<ParamRow>> {
    let hand = hand_of(hand, hand_map)?;
    let base = preset(preset_name)?
        .hand()
        .onto(&hand.baseline())
        .map_err(input)?;
    let space = base.space();
    Ok(space
        .params()
        .into_iter()
        .chain(space.morphology_params())
        .map(|p| {
            let i = p.info();
            (
                p.name(),
                i.lo,
                i.hi,
                i.unit.to_string(),
                i.applied_to.to_string(),
                base.get(p),
                hand.why_not(p).map(String::from),
            )
        })
        .collect())
}

/// A design as `dexco evaluate --design FILE --param NAME=VALUE ... [--hand FILE]` reads it: the file (if any)
/// over the preset's hand (on `hand`'s joints and fingers), then each assignment.
#[pyfunction]
#[pyo3(signature = (file, assignments, preset_name, hand=None, hand_map=None))]
fn load(
    file: Option<PathBuf>,
    assignments: Vec<String>,
    preset_name: &str,
    hand: Option<PathBuf>,
    hand_map: Option<PathBuf>,
) -> PyResult<DesignCore> {
    let hand = hand_of(hand, hand_map)?;
    let base = preset(preset_name)?
        .hand()
        .onto(&hand.baseline())
        .map_err(input)?;
    let design = Design::load_over(file.as_deref(), &assignments, &base).map_err(input)?;
    Ok(DesignCore { design })
}

/// The objects an object name stands for: a set's members (`set10`), else the object itself, checked.
#[pyfunction]
fn objects(name: &str) -> PyResult<Vec<String>> {
    if dexco::scene::OBJECT_SETS.contains(&name) {
        let set = dexco::scene::object_set(name).map_err(input)?;
        return Ok(set.into_iter().map(|o| o.name).collect());
    }
    Ok(vec![ObjectSpec::named(name).map_err(input)?.name])
}

/// The MJCF of the scene (hand and object, settled state as keyframe `home`), as `dexco scene` writes it.
#[pyfunction]
#[pyo3(signature = (design, object, hand=None, hand_map=None))]
fn scene_xml(
    py: Python<'_>,
    design: &DesignCore,
    object: &str,
    hand: Option<PathBuf>,
    hand_map: Option<PathBuf>,
) -> PyResult<String> {
    let hand = hand_of(hand, hand_map)?;
    let object = ObjectSpec::named(object).map_err(input)?;
    let design = on_hand(&design.design, &hand)?;
    py.detach(move || Scene::build_on(hand, &design, &object).map(|s| s.to_xml()))
        .map_err(input)
}

/// Settings checked as `--set key=value` are.
#[pyfunction]
fn settings(preset_name: &str, assignments: Vec<String>) -> PyResult<String> {
    let s = preset(preset_name)?
        .settings_with(&assignments)
        .map_err(input)?;
    json_text(&s)
}

/// The world at the start and after every control step of one episode, flattened row by row.
#[derive(Default)]
struct Trajectory {
    time: Vec<f64>,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    /// The control held over each step (one row fewer than the states).
    ctrl: Vec<f64>,
    /// MuJoCo's full integration state (`mj_getState`, `mjSTATE_INTEGRATION`) at each row.
    state: Vec<f64>,
    rows: usize,
}

impl Trajectory {
    fn push(&mut self, sim: &Sim, scratch: &mut Vec<f64>) {
        self.time.push(sim.time());
        self.qpos.extend_from_slice(sim.qpos());
        self.qvel.extend_from_slice(sim.qvel());
        sim.save_state(scratch);
        self.state.extend_from_slice(scratch);
        self.rows += 1;
    }
}

/// What one episode's thread shares with the waiting thread: the steps done so far and the order to stop.
struct Shared {
    steps_done: AtomicU64,
    cancel: Cancel,
    finished: Mutex<usize>,
    finished_moved: Condvar,
}

/// Counts control steps, stops the episode when asked, and records the trajectory if wanted.
struct Watcher<'a> {
    shared: &'a Shared,
    trajectory: Option<Trajectory>,
    scratch: Vec<f64>,
}

impl Observer for Watcher<'_> {
    fn start(&mut self, sim: &Sim) {
        if let Some(t) = &mut self.trajectory {
            t.push(sim, &mut self.scratch);
        }
    }

    fn step(&mut self, _steps: usize, u: &[f64], sim: &Sim) -> ControlFlow<()> {
        if let Some(t) = &mut self.trajectory {
            t.push(sim, &mut self.scratch);
            t.ctrl.extend_from_slice(u);
        }
        self.shared.steps_done.fetch_add(1, Ordering::Relaxed);
        self.shared.stopped()
    }

    fn finished(&mut self, _done: &[EpisodeResult]) -> ControlFlow<()> {
        *self
            .shared
            .finished
            .lock()
            .unwrap_or_else(|e| e.into_inner()) += 1;
        self.shared.finished_moved.notify_all();
        // Once stopped, the runner starts no further episode.
        self.shared.stopped()
    }
}

impl Shared {
    fn stopped(&self) -> ControlFlow<()> {
        if self.cancel.is_cancelled() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// One episode's outcome: its result and, if recorded, its trajectory.
type Finished = (EpisodeResult, Option<Trajectory>);

/// Runs the episodes (`objects` × `seeds`, object by object) through the library's runner, `workers` at once,
/// the GIL released; the calling thread waits, reports progress to `progress(steps_done, steps_total)` and
/// watches for Ctrl-C, which stops every episode at its next control step and waits for the runner to end
/// before `KeyboardInterrupt` is raised.
fn run_episodes(
    py: Python<'_>,
    objects: &[ObjectScene<'_>],
    pairs: &[(usize, u64)],
    (kind, settings): (ControllerKind, &Settings),
    workers: usize,
    record: bool,
    progress: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<Finished>> {
    let shared = Shared {
        steps_done: AtomicU64::new(0),
        cancel: Cancel::new(),
        finished: Mutex::new(0),
        finished_moved: Condvar::new(),
    };
    let total = pairs.len() as u64 * settings.episode.steps as u64;
    let runner = Runner {
        controller: kind,
        settings,
        workers,
    };
    let mut reported = u64::MAX;
    let ran = std::thread::scope(|s| {
        let handle = s.spawn(|| {
            let ran = runner.run_all(objects, pairs, |_| Watcher {
                shared: &shared,
                trajectory: record.then(Trajectory::default),
                scratch: Vec::new(),
            });
            // Wakes the waiting thread also when the runner ends early (stopped).
            shared.finished_moved.notify_all();
            ran
        });
        let join = |handle: std::thread::ScopedJoinHandle<'_, _>| {
            py.detach(move || handle.join())
                .map_err(|_| PyRuntimeError::new_err("an episode thread panicked"))
        };
        loop {
            let all_done = py.detach(|| {
                let finished = shared.finished.lock().unwrap_or_else(|e| e.into_inner());
                let (finished, _) = shared
                    .finished_moved
                    .wait_timeout_while(finished, POLL, |f| *f < pairs.len())
                    .unwrap_or_else(|e| e.into_inner());
                *finished >= pairs.len()
            });
            let done = shared.steps_done.load(Ordering::Relaxed);
            let mut checked = py.check_signals();
            if checked.is_ok()
                && let Some(callback) = progress
                && (done != reported || all_done)
            {
                reported = done;
                checked = callback.call1((done, total)).map(|_| ());
            }
            if let Err(e) = checked {
                shared.cancel.cancel();
                join(handle)?;
                return Err(e);
            }
            if all_done || handle.is_finished() {
                break;
            }
        }
        join(handle)
    })?;
    ran.into_iter()
        .map(|(result, watcher)| {
            result
                .map(|r| (r, watcher.trajectory))
                .ok_or_else(|| PyRuntimeError::new_err("an episode did not run"))
        })
        .collect()
}

/// What [`evaluate`] returns: the report's JSON, each object's MJCF, each episode's trajectory (if recorded).
type EvaluateOutput<'py> = (String, Vec<String>, Vec<Option<Bound<'py, PyDict>>>);

/// Closed-loop episodes as `dexco evaluate` runs them, `objects` × `seeds` (object by object, seed by seed).
///
/// Returns the JSON document `dexco evaluate --out` writes, each object's scene MJCF, and per episode (when
/// `record`) a dict of bytes of native f64: `time`, `qpos`, `qvel`, `state` (steps + 1 rows) and `ctrl` (steps
/// rows), with the row sizes.
#[pyfunction]
#[pyo3(signature = (design, objects, seeds, controller_name, assignments, preset_name, workers, record, progress=None, hand=None, hand_map=None))]
#[allow(clippy::too_many_arguments)]
fn evaluate<'py>(
    py: Python<'py>,
    design: &DesignCore,
    objects: Vec<String>,
    seeds: Vec<u64>,
    controller_name: &str,
    assignments: Vec<String>,
    preset_name: &str,
    workers: usize,
    record: bool,
    progress: Option<Bound<'py, PyAny>>,
    hand: Option<PathBuf>,
    hand_map: Option<PathBuf>,
) -> PyResult<EvaluateOutput<'py>> {
    let hand = hand_of(hand, hand_map)?;
    let on = on_hand(&design.design, &hand)?;
    let preset = preset(preset_name)?;
    let kind = controller(controller_name)?;
    let settings = preset.settings_with(&assignments).map_err(input)?;
    if seeds.is_empty() || seeds.len() > dexco::evaluation::MAX_EPISODES {
        return Err(input(format!(
            "seeds: {} episodes per object is out of range [1, {}]",
            seeds.len(),
            dexco::evaluation::MAX_EPISODES
        )));
    }
    if objects.is_empty() {
        return Err(input("objects: none given"));
    }
    let specs: Vec<ObjectSpec> = objects
        .iter()
        .map(|o| ObjectSpec::named(o).map_err(input))
        .collect::<PyResult<_>>()?;
    let d = on;
    let scenes: Vec<(ObjectSpec, Result<Scene, Unbuilt>)> = py.detach(|| {
        specs
            .into_iter()
            .map(|o| {
                let scene = Scene::build_on(hand.clone(), &d, &o).map_err(|e| Unbuilt::of(&e));
                (o, scene)
            })
            .collect()
    });
    let runnable: Vec<ObjectScene<'_>> = scenes
        .iter()
        .map(|(o, s)| ObjectScene {
            object: &o.name,
            scene: s.as_ref(),
        })
        .collect();
    let pairs: Vec<(usize, u64)> = (0..scenes.len())
        .flat_map(|o| seeds.iter().map(move |s| (o, *s)))
        .collect();
    let done = run_episodes(
        py,
        &runnable,
        &pairs,
        (kind, &settings),
        workers,
        record,
        progress.as_ref(),
    )?;
    let (results, trajectories): (Vec<EpisodeResult>, Vec<Option<Trajectory>>) =
        done.into_iter().unzip();
    let summary = Summary::of(&results);
    let report = dexco::evaluation::report_json(
        preset,
        &hand,
        &design.design,
        kind,
        &settings,
        &results,
        &summary,
    );
    let xml = scenes
        .iter()
        .map(|(_, s)| s.as_ref().map(|s| s.to_xml()).unwrap_or_default())
        .collect();
    let arrays = trajectories
        .into_iter()
        .zip(&pairs)
        .map(|(t, (o, _))| {
            let (Some(t), Ok(scene)) = (t, &scenes[*o].1) else {
                return Ok(None);
            };
            let m = &scene.model;
            let d = PyDict::new(py);
            let bytes = |v: &[f64]| {
                PyBytes::new(
                    py,
                    &v.iter().flat_map(|x| x.to_ne_bytes()).collect::<Vec<u8>>(),
                )
            };
            d.set_item("rows", t.rows)?;
            d.set_item("nq", m.nq())?;
            d.set_item("nv", m.nv())?;
            d.set_item("nu", m.nu())?;
            d.set_item("nstate", m.state_size())?;
            d.set_item("substeps", dexco::rollout::substeps_for(m.timestep()))?;
            d.set_item("time", bytes(&t.time))?;
            d.set_item("qpos", bytes(&t.qpos))?;
            d.set_item("qvel", bytes(&t.qvel))?;
            d.set_item("ctrl", bytes(&t.ctrl))?;
            d.set_item("state", bytes(&t.state))?;
            Ok(Some(d))
        })
        .collect::<PyResult<_>>()?;
    Ok((json_text(&report)?, xml, arrays))
}

/// Opens a run's store as `dexco report` does: `runs.sqlite` in `dir`, or a PostgreSQL store (`url`, study).
fn open_store(
    dir: &Path,
    url: Option<String>,
    study: Option<String>,
) -> PyResult<dexco::store::Store> {
    if let Some(u) = &url
        && !(u.starts_with("postgresql://") || u.starts_with("postgres://"))
    {
        return Err(input(format!(
            "--store {u}: not a PostgreSQL URL (postgresql://user@host:port/db)"
        )));
    }
    if url.is_none() && !dir.join("runs.sqlite").is_file() {
        return Err(input(format!(
            "{} is not a codesign run directory (no runs.sqlite)",
            dir.display()
        )));
    }
    let opts = dexco::pipeline::RunOptions {
        store_url: url,
        study,
        ..Default::default()
    };
    dexco::pipeline::open_store(dir, &opts).map_err(|e| match &e {
        dexco::pipeline::PipelineError::Store(s) if s.is_input() => input(e),
        _ => PyRuntimeError::new_err(e.to_string()),
    })
}

/// A run read whole ([`dexco::run::RunRecord`], as `dexco report` and `dexco compare` read it), as JSON: `config`
/// (the resolved config as TOML text, and as a table), `evaluations` (every stored row), `stage1` (each
/// parameter's verdict as the pipeline stored it), `stage3` (the paired tests of the best and the paper's hand
/// against the baseline), `chosen` (the chosen design's values, `null` before the race has chosen one),
/// `finished`.
#[pyfunction]
#[pyo3(signature = (dir, url=None, study=None))]
fn read_run(
    py: Python<'_>,
    dir: PathBuf,
    url: Option<String>,
    study: Option<String>,
) -> PyResult<String> {
    let doc = py.detach(move || -> PyResult<serde_json::Value> {
        let store = open_store(&dir, url, study)?;
        let record = dexco::run::RunRecord::open(&dir, &store).map_err(|e| {
            if e.is_input() {
                input(e)
            } else {
                PyRuntimeError::new_err(e.to_string())
            }
        })?;
        let table: toml::Table = toml::from_str(record.config_text())
            .map_err(|e| input(format!("the run's stored config: {}", e.message().trim())))?;
        let chosen = record.chosen().map(|d| d.to_map());
        Ok(serde_json::json!({
            "config_toml": record.config_text(),
            "config": table,
            "evaluations": record.rows().all(),
            "stage1": record.stage1(),
            "stage3": record.stage3(),
            "chosen": chosen,
            "finished": record.finished(),
        }))
    })?;
    json_text(&doc)
}

/// What the pipeline's thread tells the waiting thread.
enum RunEvent {
    Progress(StageProgress),
    Line(String),
}

/// Sends the run's progress and account lines to the waiting thread, which hands them to Python.
struct Relay(std::sync::mpsc::Sender<RunEvent>);

impl RunObserver for Relay {
    fn progress(&mut self, progress: &StageProgress) {
        let _ = self.0.send(RunEvent::Progress(progress.clone()));
    }

    fn line(&mut self, line: &str) {
        let _ = self.0.send(RunEvent::Line(line.to_owned()));
    }
}

/// A pipeline's error as a Python exception: bad input a `ValueError`, anything else a `RuntimeError`.
fn pipeline_error(e: PipelineError) -> PyErr {
    if e.is_input() {
        PyValueError::new_err(e.to_string())
    } else {
        PyRuntimeError::new_err(e.to_string())
    }
}

/// `dexco codesign`: the whole pipeline in `out`, started or resumed, on a thread of its own with the GIL
/// released. The calling thread hands each stage's progress to `progress(stage, done, total, taken_up, best)`
/// and each line of the run's account to `line(text)`, and watches for Ctrl-C: an interrupt (or an exception in
/// a callback) cancels the run, which keeps every evaluation's progress at its next control step, and is raised
/// once the run has stopped. The same call again resumes.
#[pyfunction]
#[pyo3(signature = (preset_name, config, out, url=None, study=None, hand=None, hand_map=None, start=None, progress=None, line=None))]
#[allow(clippy::too_many_arguments)]
fn codesign(
    py: Python<'_>,
    preset_name: String,
    config: Option<PathBuf>,
    out: PathBuf,
    url: Option<String>,
    study: Option<String>,
    hand: Option<PathBuf>,
    hand_map: Option<PathBuf>,
    start: Option<PathBuf>,
    progress: Option<Bound<'_, PyAny>>,
    line: Option<Bound<'_, PyAny>>,
) -> PyResult<()> {
    let request = Request {
        preset: preset_name,
        config,
        hand,
        hand_map,
        start,
    };
    let (cfg, notes) = request.config().map_err(pipeline_error)?;
    let say = |text: &str| -> PyResult<()> {
        match &line {
            Some(f) => f.call1((text,)).map(|_| ()),
            None => Ok(()),
        }
    };
    for note in &notes {
        say(note)?;
    }
    let opts = RunOptions {
        store_url: url,
        study,
        ..RunOptions::default()
    };
    let cancel = Cancel::new();
    let (tx, rx) = std::sync::mpsc::channel();
    let worker = {
        let cancel = cancel.clone();
        std::thread::spawn(move || dexco::pipeline::run(&cfg, &out, &opts, &mut Relay(tx), &cancel))
    };
    // The first interrupt or callback error; the run is cancelled and waited for before it is raised.
    let mut raised: Option<PyErr> = None;
    // The receiver is not `Sync`: it crosses into the GIL-free closure by value and back.
    let mut rx = rx;
    loop {
        let (back, event) = py.detach(move || {
            let event = rx.recv_timeout(POLL);
            (rx, event)
        });
        rx = back;
        let told = match event {
            Ok(RunEvent::Progress(p)) => match (&progress, &raised) {
                (Some(f), None) => f
                    .call1((p.stage, p.done, p.total, p.taken_up, p.message()))
                    .map(|_| ()),
                _ => Ok(()),
            },
            Ok(RunEvent::Line(text)) if raised.is_none() => say(&text),
            Ok(RunEvent::Line(_)) | Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Ok(()),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        };
        if raised.is_none()
            && let Err(e) = told.and_then(|()| py.check_signals())
        {
            cancel.cancel();
            raised = Some(e);
        }
    }
    let result = py
        .detach(move || worker.join())
        .map_err(|_| PyRuntimeError::new_err("the codesign thread panicked"))?;
    match (raised, result) {
        (Some(e), _) => Err(e),
        (None, r) => r.map_err(pipeline_error),
    }
}

/// The directory of the libmujoco this module was built against.
#[pyfunction]
fn mujoco_lib_dir() -> &'static str {
    MUJOCO_LIB_DIR
}

#[pymodule]
fn _dexco(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<DesignCore>()?;
    m.add_function(wrap_pyfunction!(params, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(objects, m)?)?;
    m.add_function(wrap_pyfunction!(scene_xml, m)?)?;
    m.add_function(wrap_pyfunction!(settings, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(read_run, m)?)?;
    m.add_function(wrap_pyfunction!(codesign, m)?)?;
    m.add_function(wrap_pyfunction!(mujoco_lib_dir, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
