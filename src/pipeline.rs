//! `dexco codesign`: the paper's Algorithm 1 as one resumable command.
//!
//! Stage 1 searches each design parameter alone (others at the baseline) by Bayesian optimisation; the friction
//! parameters over the friction-study objects. A parameter is active when its best score improves on the
//! baseline's by at least δ·|baseline|. Stage 2 searches the active parameters jointly. A damping × friction grid
//! gives the paper's Fig. 1. Stage 3 runs DIAL-MPC and MPPI on the best design and the baseline, on held-out
//! objects and seeds. Every evaluation goes through the [`Store`]; running the same command again resumes.

use crate::config::{ControllerKind, Settings};
use crate::control::dial::DialConfig;
use crate::control::mppi::MppiConfig;
use crate::control::spline::Interpolation;
use crate::design::{Design, Param};
use crate::episode::{EpisodeResult, Status, Summary};
use crate::scene::{ObjectSpec, Scene};
use crate::search::{self, Dimension};
use crate::store::{Evaluation, Store};
use crate::task::TaskConfig;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;

/// One search stage's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageConfig {
    /// Stage 1: the parameters searched one at a time (ignored in stage 2, which takes the active ones).
    #[serde(default)]
    pub params: Vec<String>,
    /// Evaluations per search (per parameter in stage 1).
    pub samples: usize,
    /// Random starts before expected improvement takes over.
    pub random_starts: usize,
    /// Objects each design is evaluated on.
    pub objects: Vec<String>,
    /// Controller seeds each design is evaluated with (one episode per object and seed).
    pub seeds: Vec<u64>,
    /// Episode length (control steps).
    pub steps: usize,
    pub mppi: MppiConfig,
}

/// The damping × friction grid (the paper's Fig. 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridConfig {
    /// Points per axis (0 skips the grid).
    pub points: usize,
}

/// Stage 3's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FinalConfig {
    /// Held-out objects, not seen by the search.
    pub objects: Vec<String>,
    /// Held-out seeds.
    pub seeds: Vec<u64>,
    pub steps: usize,
    pub dial: DialConfig,
    pub mppi: MppiConfig,
}

/// The whole run's resolved config, written to `config.toml` in the run directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CodesignConfig {
    /// The preset the values started from (`quick` or `paper`).
    pub preset: String,
    /// The evaluator: `default` (dexco's baseline hand, reward with a yaw goal) or `paper` (the reference hand,
    /// the paper's eq. 1). The hand it names is the baseline design of the search.
    pub evaluator: crate::config::Preset,
    /// δ: the relative improvement that makes a parameter active.
    pub delta: f64,
    /// Rollout threads in all.
    pub threads: usize,
    /// Designs evaluated at once in stage 1 (each with threads / parallel_designs rollout threads).
    pub parallel_designs: usize,
    /// Seed of the searches' random starts.
    pub seed: u64,
    /// Objects of the friction study (tip_friction and link_friction are searched over these).
    pub friction_objects: Vec<String>,
    pub reward: TaskConfig,
    pub stage1: StageConfig,
    pub stage2: StageConfig,
    pub grid: GridConfig,
    pub stage3: FinalConfig,
}

/// Why a codesign run could not run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("config {}", crate::design::printable(.0))]
    Config(String),
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error("{0}")]
    Io(String),
    /// The run directory cannot be created (bad input: the user's path).
    #[error("{0}")]
    OutDir(String),
}

fn mppi(samples: usize, horizon: usize, knots: usize) -> MppiConfig {
    MppiConfig {
        samples,
        horizon,
        knots,
        interpolation: Interpolation::Cubic,
        ..MppiConfig::default()
    }
}

/// A search stage over the 5 cm cube with controller seed 0, as both presets evaluate designs.
fn cube_stage(
    params: Vec<String>,
    samples: usize,
    random_starts: usize,
    steps: usize,
    mppi: MppiConfig,
) -> StageConfig {
    StageConfig {
        params,
        samples,
        random_starts,
        objects: vec!["cube".into()],
        seeds: vec![0],
        steps,
        mppi,
    }
}

impl CodesignConfig {
    /// A preset: `paper` (the paper's budgets) or `quick` (every stage, small, in minutes).
    pub fn preset(name: &str) -> Result<CodesignConfig, PipelineError> {
        let threads = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1);
        let all: Vec<String> = Param::all().into_iter().map(|p| p.name()).collect();
        match name {
            "paper" => Ok(CodesignConfig {
                preset: name.into(),
                evaluator: crate::config::Preset::Default,
                delta: 0.1,
                threads,
                parallel_designs: 1,
                seed: 0,
                friction_objects: (0..10).map(|i| format!("set10:{i}")).collect(),
                reward: TaskConfig::default(),
                stage1: cube_stage(all, 50, 5, 200, mppi(30, 40, 6)),
                stage2: cube_stage(vec![], 100, 10, 200, mppi(20, 60, 6)),
                grid: GridConfig { points: 8 },
                stage3: FinalConfig {
                    objects: vec![
                        "heldout10:0".into(),
                        "heldout10:1".into(),
                        "heldout10:2".into(),
                    ],
                    seeds: vec![1000],
                    steps: 200,
                    dial: DialConfig::default(),
                    mppi: mppi(20, 60, 6),
                },
            }),
            "quick" => Ok(CodesignConfig {
                preset: name.into(),
                evaluator: crate::config::Preset::Default,
                delta: 0.1,
                threads,
                parallel_designs: threads,
                seed: 0,
                friction_objects: vec!["set10:0".into(), "set10:1".into()],
                reward: TaskConfig::default(),
                stage1: cube_stage(
                    [
                        "joint_damping",
                        "kp",
                        "tip_friction",
                        "tip_solref_timeconst",
                        "mass_scale",
                        "tip_length_scale",
                    ]
                    .map(String::from)
                    .to_vec(),
                    5,
                    2,
                    100,
                    mppi(10, 20, 4),
                ),
                stage2: cube_stage(vec![], 12, 4, 100, mppi(10, 20, 4)),
                grid: GridConfig { points: 4 },
                stage3: FinalConfig {
                    objects: vec!["heldout10:0".into(), "heldout10:1".into()],
                    seeds: vec![1000],
                    steps: 100,
                    dial: DialConfig {
                        samples: 128,
                        ..DialConfig::default()
                    },
                    mppi: mppi(10, 20, 4),
                },
            }),
            other => Err(PipelineError::Config(format!(
                "preset '{other}': choose quick or paper"
            ))),
        }
    }

    /// The preset with a user's TOML file merged over it (tables merge key by key; unknown keys are errors).
    pub fn load(preset: &str, file: Option<&Path>) -> Result<CodesignConfig, PipelineError> {
        let Some(path) = file else {
            return CodesignConfig::preset(preset);
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| PipelineError::Config(format!("{}: {e}", path.display())))?;
        CodesignConfig::from_toml_over(preset, &text, &path.display().to_string())
    }

    /// The preset with TOML `text` merged over it; `source` names the text in errors (a file's path).
    pub fn from_toml_over(
        preset: &str,
        text: &str,
        source: &str,
    ) -> Result<CodesignConfig, PipelineError> {
        let base = CodesignConfig::preset(preset)?;
        let path = std::path::Path::new(source);
        let user: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            PipelineError::Config(format!(
                "{}: not valid TOML: {}",
                path.display(),
                e.message().lines().next().unwrap_or("")
            ))
        })?;
        let mut merged =
            toml::Table::try_from(&base).map_err(|e| PipelineError::Config(e.to_string()))?;
        merge(&mut merged, user);
        // serde_path_to_error names the key a wrong type or value sits at (`stage1.samples: invalid value …`).
        let cfg: CodesignConfig = serde_path_to_error::deserialize(toml::Value::Table(merged))
            .map_err(|e: serde_path_to_error::Error<toml::de::Error>| {
                let at = e.path().to_string();
                let problem = e.into_inner().message().trim().to_string();
                PipelineError::Config(if at.is_empty() || at == "." {
                    format!("{}: {problem}", path.display())
                } else {
                    format!("{}: '{at}': {problem}", path.display())
                })
            })?;
        cfg.check()
            .map_err(|e| PipelineError::Config(format!("{}: {e}", path.display())))?;
        Ok(cfg)
    }

    /// Checks names and counts.
    pub fn check(&self) -> Result<(), String> {
        for p in &self.stage1.params {
            Param::parse(p).map_err(|e| e.to_string())?;
        }
        for o in self
            .stage1
            .objects
            .iter()
            .chain(&self.stage2.objects)
            .chain(&self.stage3.objects)
            .chain(&self.friction_objects)
        {
            ObjectSpec::named(o).map_err(|e| e.to_string())?;
        }
        let count = |key: &str, v: usize, lo: usize, hi: usize| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!("'{key}' = {v} is out of range [{lo}, {hi}]"))
            }
        };
        let nonempty = |key: &str, n: usize| {
            if n == 0 {
                Err(format!("'{key}' is empty"))
            } else {
                Ok(())
            }
        };
        for (name, s) in [("stage1", &self.stage1), ("stage2", &self.stage2)] {
            count(&format!("{name}.samples"), s.samples, 1, 100_000)?;
            count(
                &format!("{name}.random_starts"),
                s.random_starts,
                1,
                100_000,
            )?;
            count(&format!("{name}.steps"), s.steps, 1, 1_000_000)?;
            nonempty(&format!("{name}.objects"), s.objects.len())?;
            nonempty(&format!("{name}.seeds"), s.seeds.len())?;
            crate::config::check_mppi(&s.mppi, &format!("{name}.mppi"))
                .map_err(|e| e.to_string())?;
        }
        nonempty("friction_objects", self.friction_objects.len())?;
        nonempty("stage3.objects", self.stage3.objects.len())?;
        nonempty("stage3.seeds", self.stage3.seeds.len())?;
        count("stage3.steps", self.stage3.steps, 1, 1_000_000)?;
        count("grid.points", self.grid.points, 0, 100)?;
        count("threads", self.threads, 1, 256)?;
        count("parallel_designs", self.parallel_designs, 1, 256)?;
        crate::config::check_mppi(&self.stage3.mppi, "stage3.mppi").map_err(|e| e.to_string())?;
        crate::config::check_dial(&self.stage3.dial, "stage3.dial").map_err(|e| e.to_string())?;
        crate::config::check_reward(&self.reward, "reward").map_err(|e| e.to_string())?;
        if !(0.0..=10.0).contains(&self.delta) {
            return Err(format!("'delta' = {} is out of range [0, 10]", self.delta));
        }
        Ok(())
    }

    /// The config as TOML (what `config.toml` holds).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }
}

fn merge(base: &mut toml::Table, user: toml::Table) {
    for (k, v) in user {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(u)) => merge(b, u),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// What evaluating one design returned.
pub struct Outcome {
    pub status: Status,
    pub score: Option<f64>,
    pub summary: Summary,
    pub episodes: Vec<EpisodeResult>,
    pub wall_s: f64,
    pub error: Option<String>,
}

/// Evaluates a design: one episode per object and seed; the score is the mean return. Any failed episode makes
/// the design failed, any diverged one diverged (score: none; the search gives it a penalty).
pub fn evaluate_design(
    design: &Design,
    objects: &[String],
    seeds: &[u64],
    kind: ControllerKind,
    settings: &Settings,
) -> Outcome {
    let began = Instant::now();
    let mut episodes = Vec::new();
    for name in objects {
        let object = match ObjectSpec::named(name) {
            Ok(o) => o,
            Err(e) => {
                episodes.push(EpisodeResult::failed(name, 0, e.to_string()));
                continue;
            }
        };
        match Scene::build(design, &object) {
            Ok(scene) => {
                for &seed in seeds {
                    episodes.push(crate::evaluate::episode_on(
                        &scene,
                        kind,
                        settings,
                        seed,
                        &mut |_| {},
                    ));
                }
            }
            Err(e) => {
                for &seed in seeds {
                    let mut r = EpisodeResult::failed(name, seed, e.to_string());
                    if matches!(e, crate::scene::SceneError::Diverged { .. }) {
                        r.status = Status::Diverged;
                    }
                    episodes.push(r);
                }
            }
        }
    }
    let summary = Summary::of(&episodes);
    let status = if episodes.iter().any(|e| e.status == Status::Failed) {
        Status::Failed
    } else if episodes.iter().any(|e| e.status == Status::Diverged) {
        Status::Diverged
    } else {
        Status::Ok
    };
    let error = episodes.iter().find_map(|e| e.error.clone());
    Outcome {
        status,
        score: (status == Status::Ok).then_some(summary.return_.mean),
        summary,
        episodes,
        wall_s: began.elapsed().as_secs_f64(),
        error,
    }
}

/// A search (stage-1 parameter, stage 2, the grid, a stage-3 cell) as the store sees it.
struct SearchSpec<'a> {
    name: String,
    stage: i64,
    dims: Vec<Dimension>,
    objects: &'a [String],
    seeds: &'a [u64],
    kind: ControllerKind,
    settings: Settings,
}

fn status_text(s: Status) -> &'static str {
    match s {
        Status::Ok => "ok",
        Status::Failed => "failed",
        Status::Diverged => "diverged",
    }
}

/// Runs (or resumes) evaluation `step` of a search at coordinates chosen by `choose` (called only when the store
/// has no row for the step yet). Returns the stored row.
fn run_step(
    store: &Store,
    spec: &SearchSpec,
    base: &Design,
    step: i64,
    choose: &mut dyn FnMut() -> Vec<f64>,
) -> Result<Evaluation, PipelineError> {
    if let Some(row) = store.get(&spec.name, step)? {
        if row.status != "pending" {
            return Ok(row);
        }
    } else {
        let x = choose();
        let design = search::design_at(base, &spec.dims, &x)
            .map_err(|e| PipelineError::Config(e.to_string()))?;
        let controller = match spec.kind {
            ControllerKind::Mppi => {
                serde_json::json!({"name": "mppi", "settings": spec.settings.mppi, "steps": spec.settings.episode.steps, "plan": spec.settings.plan})
            }
            ControllerKind::Dial => {
                serde_json::json!({"name": "dial", "settings": spec.settings.dial, "steps": spec.settings.episode.steps, "plan": spec.settings.plan})
            }
        };
        store.insert_pending(&Evaluation {
            search: spec.name.clone(),
            step,
            stage: spec.stage,
            design: serde_json::to_value(design.to_map()).unwrap_or_default(),
            x,
            seeds: spec.seeds.to_vec(),
            objects: spec.objects.to_vec(),
            controller,
            status: "pending".into(),
            ..Evaluation::default()
        })?;
    }
    let mut row = store
        .get(&spec.name, step)?
        .ok_or_else(|| PipelineError::Io("pending row vanished".into()))?;
    let design = try_design_from_row(&row).map_err(|e| PipelineError::Config(e.to_string()))?;
    let out = evaluate_design(&design, spec.objects, spec.seeds, spec.kind, &spec.settings);
    row.status = status_text(out.status).into();
    row.score = out.score;
    row.metrics = serde_json::to_value(&out.summary).ok();
    row.episodes = serde_json::to_value(&out.episodes).ok();
    row.wall_s = Some(out.wall_s);
    row.error = out.error;
    store.complete(&row)?;
    Ok(store.get(&spec.name, step)?.unwrap_or(row))
}

/// Runs a Bayesian-optimisation search of `samples` steps, resuming from the store.
fn run_search(
    store: &Store,
    spec: &SearchSpec,
    base: &Design,
    samples: usize,
    random_starts: usize,
    seed: u64,
    tick: &dyn Fn(&Evaluation),
) -> Result<Vec<Evaluation>, PipelineError> {
    let mut rows: Vec<Evaluation> = Vec::new();
    for step in 0..samples as i64 {
        let (xs, scores) = training_data(&rows);
        let dim = spec.dims.len();
        let row = run_step(store, spec, base, step, &mut || {
            search::suggest(dim, &xs, &scores, random_starts, seed)
        })?;
        tick(&row);
        rows.push(row);
    }
    Ok(rows)
}

/// The optimiser's data: coordinates and scores, failed designs at the penalty.
fn training_data(rows: &[Evaluation]) -> (Vec<Vec<f64>>, Vec<f64>) {
    let ok: Vec<f64> = rows.iter().filter_map(|r| r.score).collect();
    let pen = search::penalty(&ok);
    (
        rows.iter().map(|r| r.x.clone()).collect(),
        rows.iter().map(|r| r.score.unwrap_or(pen)).collect(),
    )
}

fn settings_for(cfg: &CodesignConfig, mppi: &MppiConfig, steps: usize, threads: usize) -> Settings {
    let mut s = Settings {
        mppi: mppi.clone(),
        ..Settings::default()
    };
    s.episode.steps = steps;
    s.reward = cfg.reward.clone();
    s.threads = threads.max(1);
    s
}

/// Whether a parameter is studied over the friction objects.
pub fn is_friction(p: Param) -> bool {
    matches!(p, Param::TipFriction | Param::LinkFriction)
}

/// One stage-1 parameter's result.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ParamResult {
    pub param: String,
    pub baseline_score: f64,
    pub best_score: Option<f64>,
    pub best_value: Option<f64>,
    /// (best − baseline) / |baseline|.
    pub improvement: Option<f64>,
    pub active: bool,
}

fn bar(total: usize, stage: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(total as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{stage} [{{bar:25}}] {{pos}}/{{len}} evaluations, {{msg}}, {{per_sec}}, ETA {{eta}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    b
}

/// Runs the whole pipeline in `dir` (resuming whatever the store already holds) and writes the outputs.
pub fn run(cfg: &CodesignConfig, dir: &Path) -> Result<(), PipelineError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| PipelineError::OutDir(format!("cannot create {}: {e}", dir.display())))?;
    let _lock = crate::store::DirLock::take(dir)?;
    let store = Store::open(dir)?;
    let toml_text = cfg.to_toml();
    store.pin_config(&toml_text)?;
    std::fs::write(dir.join("config.toml"), &toml_text)
        .map_err(|e| PipelineError::Io(e.to_string()))?;
    let began = Instant::now();
    let base = cfg.evaluator.hand();

    // Stage 1.
    let params: Vec<Param> = cfg
        .stage1
        .params
        .iter()
        .map(|p| Param::parse(p))
        .collect::<Result<_, _>>()
        .map_err(|e| PipelineError::Config(e.to_string()))?;
    let per_worker = (cfg.threads / cfg.parallel_designs).max(1);
    let s1 = settings_for(cfg, &cfg.stage1.mppi, cfg.stage1.steps, per_worker);
    let total1 = params.len() * cfg.stage1.samples + 2;
    let b1 = bar(total1, "stage 1");
    let best1 = Mutex::new(f64::NEG_INFINITY);
    let tick = |row: &Evaluation| {
        if let Some(s) = row.score {
            let mut b = best1.lock().unwrap_or_else(|e| e.into_inner());
            *b = b.max(s);
            b1.set_message(format!("best {:.1}", *b));
        }
        b1.inc(1);
    };
    let objects1: &[String] = &cfg.stage1.objects;
    let objects_f: &[String] = &cfg.friction_objects;
    let base_row = run_step(
        &store,
        &baseline_spec(cfg, "stage1/baseline", objects1),
        &base,
        0,
        &mut Vec::new,
    )?;
    tick(&base_row);
    let base_f_row = run_step(
        &store,
        &baseline_spec(cfg, "stage1/baseline-friction", objects_f),
        &base,
        0,
        &mut Vec::new,
    )?;
    tick(&base_f_row);
    let queue = Mutex::new(params.iter().copied().collect::<VecDeque<_>>());
    let failure: Mutex<Option<PipelineError>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..cfg.parallel_designs.min(params.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let Some(p) = queue.lock().unwrap_or_else(|e| e.into_inner()).pop_front()
                    else {
                        break;
                    };
                    let spec = SearchSpec {
                        name: format!("stage1/{}", p.name()),
                        stage: 1,
                        dims: vec![Dimension::full(p)],
                        objects: if is_friction(p) { objects_f } else { objects1 },
                        seeds: &cfg.stage1.seeds,
                        kind: ControllerKind::Mppi,
                        settings: s1.clone(),
                    };
                    let seed = cfg.seed ^ fxhash(&spec.name);
                    if let Err(e) = run_search(
                        &store,
                        &spec,
                        &base,
                        cfg.stage1.samples,
                        cfg.stage1.random_starts,
                        seed,
                        &tick,
                    ) {
                        *failure.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                        break;
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().unwrap_or(None) {
        return Err(e);
    }
    b1.finish_and_clear();
    let results = stage1_results(&store, cfg)?;
    // The active set and each parameter's improvement, kept with the run.
    store.set_meta(
        "stage1_results",
        &serde_json::to_value(&results).unwrap_or_default(),
    )?;
    let active: Vec<Param> = results
        .iter()
        .filter(|r| r.active)
        .filter_map(|r| Param::parse(&r.param).ok())
        .collect();
    println!(
        "stage 1: {} evaluations; active parameters (δ = {}): {}",
        store.all()?.iter().filter(|e| e.stage == 1).count(),
        cfg.delta,
        if active.is_empty() {
            "none".to_string()
        } else {
            active
                .iter()
                .map(|p| p.name())
                .collect::<Vec<_>>()
                .join(", ")
        }
    );

    // Stage 2: the active parameters jointly (if none passed δ, the two that improved most).
    let mut dims: Vec<Dimension> = active.iter().map(|p| Dimension::full(*p)).collect();
    if dims.is_empty() {
        let mut ranked: Vec<&ParamResult> =
            results.iter().filter(|r| r.improvement.is_some()).collect();
        ranked.sort_by(|a, b| {
            b.improvement
                .partial_cmp(&a.improvement)
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        dims = ranked
            .iter()
            .take(2)
            .filter_map(|r| Param::parse(&r.param).ok())
            .map(Dimension::full)
            .collect();
    }
    let s2 = settings_for(cfg, &cfg.stage2.mppi, cfg.stage2.steps, cfg.threads);
    let b2 = bar(cfg.stage2.samples, "stage 2");
    let best2 = Mutex::new(f64::NEG_INFINITY);
    let tick2 = |row: &Evaluation| {
        if let Some(s) = row.score {
            let mut b = best2.lock().unwrap_or_else(|e| e.into_inner());
            *b = b.max(s);
            b2.set_message(format!("best {:.1}", *b));
        }
        b2.inc(1);
    };
    let spec2 = SearchSpec {
        name: "stage2".into(),
        stage: 2,
        dims: dims.clone(),
        objects: &cfg.stage2.objects,
        seeds: &cfg.stage2.seeds,
        kind: ControllerKind::Mppi,
        settings: s2.clone(),
    };
    let rows2 = if dims.is_empty() {
        vec![]
    } else {
        run_search(
            &store,
            &spec2,
            &base,
            cfg.stage2.samples,
            cfg.stage2.random_starts,
            cfg.seed ^ 2,
            &tick2,
        )?
    };
    b2.finish_and_clear();
    let stage2_base = run_step(
        &store,
        &SearchSpec {
            name: "stage2/baseline".into(),
            dims: vec![],
            ..spec2
        },
        &base,
        0,
        &mut Vec::new,
    )?;
    let best_row = rows2.iter().filter(|r| r.score.is_some()).max_by(|a, b| {
        a.score
            .partial_cmp(&b.score)
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let best = match best_row {
        Some(r) => design_from_row(r),
        None => base.clone(),
    };
    println!(
        "stage 2: {} evaluations over {}; best score {} (baseline {})",
        rows2.len(),
        dims.iter()
            .map(|d| d.param.name())
            .collect::<Vec<_>>()
            .join(", "),
        best_row
            .and_then(|r| r.score)
            .map(|s| format!("{s:.1}"))
            .unwrap_or_else(|| "n/a".into()),
        stage2_base
            .score
            .map(|s| format!("{s:.1}"))
            .unwrap_or_else(|| "n/a".into())
    );

    // The damping × friction grid (paper Fig. 1).
    let n = cfg.grid.points;
    if n > 0 {
        let bg = bar(n * n, "grid   ");
        let spec = SearchSpec {
            name: "grid/damping-friction".into(),
            stage: 4,
            dims: vec![
                Dimension::full(Param::JointDamping),
                Dimension::full(Param::TipFriction),
            ],
            objects: &cfg.stage1.objects,
            seeds: &cfg.stage1.seeds,
            kind: ControllerKind::Mppi,
            settings: settings_for(cfg, &cfg.stage1.mppi, cfg.stage1.steps, cfg.threads),
        };
        for i in 0..n {
            for j in 0..n {
                let at = |k: usize| {
                    if n == 1 {
                        0.5
                    } else {
                        k as f64 / (n - 1) as f64
                    }
                };
                run_step(&store, &spec, &base, (i * n + j) as i64, &mut || {
                    vec![at(i), at(j)]
                })?;
                bg.inc(1);
            }
        }
        bg.finish_and_clear();
    }

    // Stage 3: DIAL-MPC and MPPI on the best design and the baseline, held-out objects and seeds.
    let f = &cfg.stage3;
    let cells = [
        ("best", &best, ControllerKind::Dial),
        ("baseline", &base, ControllerKind::Dial),
        ("best", &best, ControllerKind::Mppi),
        ("baseline", &base, ControllerKind::Mppi),
    ];
    let b3 = bar(cells.len() * f.objects.len() * f.seeds.len(), "stage 3");
    for (label, design, kind) in cells {
        let mut settings = settings_for(cfg, &f.mppi, f.steps, cfg.threads);
        settings.dial = f.dial.clone();
        let name = format!(
            "stage3/{label}/{}",
            if kind == ControllerKind::Dial {
                "dial"
            } else {
                "mppi"
            }
        );
        let dims = fixed_dims(design);
        let x: Vec<f64> = dims
            .iter()
            .map(|d| {
                if d.hi > d.lo {
                    (design.get(d.param) - d.lo) / (d.hi - d.lo)
                } else {
                    0.0
                }
            })
            .collect();
        let mut step = 0;
        for o in &f.objects {
            for s in &f.seeds {
                let objects = std::slice::from_ref(o);
                let seeds = std::slice::from_ref(s);
                let spec = SearchSpec {
                    name: name.clone(),
                    stage: 3,
                    dims: dims.clone(),
                    objects,
                    seeds,
                    kind,
                    settings: settings.clone(),
                };
                run_step(&store, &spec, &base, step, &mut || x.clone())?;
                step += 1;
                b3.inc(1);
            }
        }
    }
    b3.finish_and_clear();

    write_outputs(&store, cfg, dir)?;
    println!(
        "codesign finished in {:.1} s; outputs in {}",
        began.elapsed().as_secs_f64(),
        dir.display()
    );
    Ok(())
}

/// The baseline design's evaluation at the stage-1 settings, on `objects`.
fn baseline_spec<'a>(cfg: &'a CodesignConfig, name: &str, objects: &'a [String]) -> SearchSpec<'a> {
    SearchSpec {
        name: name.into(),
        stage: 1,
        dims: vec![],
        objects,
        seeds: &cfg.stage1.seeds,
        kind: ControllerKind::Mppi,
        settings: settings_for(cfg, &cfg.stage1.mppi, cfg.stage1.steps, cfg.threads),
    }
}

/// Dimensions that pin every changed parameter of a design (so a stored row reproduces the design exactly).
fn fixed_dims(design: &Design) -> Vec<Dimension> {
    design
        .differences()
        .keys()
        .filter_map(|k| Param::parse(k).ok())
        .map(Dimension::full)
        .collect()
}

/// The design a stored row holds.
pub fn design_from_row(row: &Evaluation) -> Design {
    try_design_from_row(row).unwrap_or_else(|_| Design::baseline())
}

/// The design a stored row holds, or why its stored values are not a valid design.
pub fn try_design_from_row(row: &Evaluation) -> Result<Design, crate::design::DesignError> {
    let values: BTreeMap<String, f64> =
        serde_json::from_value(row.design.clone()).unwrap_or_default();
    let mut d = Design::baseline();
    d.apply_assignments(&values)?;
    Ok(d)
}

/// Each stage-1 parameter against its baseline.
pub fn stage1_results(
    store: &Store,
    cfg: &CodesignConfig,
) -> Result<Vec<ParamResult>, PipelineError> {
    let score = |name: &str| -> Result<f64, PipelineError> {
        Ok(store
            .get(name, 0)?
            .and_then(|r| r.score)
            .unwrap_or(f64::NAN))
    };
    let (base, base_f) = (
        score("stage1/baseline")?,
        score("stage1/baseline-friction")?,
    );
    let mut out = Vec::new();
    for name in &cfg.stage1.params {
        let Ok(p) = Param::parse(name) else { continue };
        let rows = store.search(&format!("stage1/{name}"))?;
        let b = if is_friction(p) { base_f } else { base };
        let best = rows.iter().filter(|r| r.score.is_some()).max_by(|a, c| {
            a.score
                .partial_cmp(&c.score)
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        let best_score = best.and_then(|r| r.score);
        let improvement = best_score.map(|s| (s - b) / b.abs().max(1e-9));
        out.push(ParamResult {
            param: name.clone(),
            baseline_score: b,
            best_score,
            best_value: best.map(|r| design_from_row(r).get(p)),
            improvement,
            active: improvement.is_some_and(|i| i >= cfg.delta),
        });
    }
    Ok(out)
}

fn fxhash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

/// `best_design.toml`, `best_scene.xml`, `report/` (figures, `summary.md`).
pub fn write_outputs(store: &Store, cfg: &CodesignConfig, dir: &Path) -> Result<(), PipelineError> {
    let rows2 = store.search("stage2")?;
    let best = rows2
        .iter()
        .filter(|r| r.score.is_some())
        .max_by(|a, b| {
            a.score
                .partial_cmp(&b.score)
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .map(design_from_row)
        .unwrap_or_else(Design::baseline);
    let io = |e: std::io::Error| PipelineError::Io(e.to_string());
    std::fs::write(dir.join("best_design.toml"), best.to_toml()).map_err(io)?;
    match Scene::build(&best, &ObjectSpec::cube()) {
        Ok(scene) => std::fs::write(dir.join("best_scene.xml"), scene.to_xml()).map_err(io)?,
        Err(e) => eprintln!("dexco: the best design's scene could not be built: {e}"),
    }
    crate::report::write(store, cfg, dir, &best).map_err(PipelineError::Io)
}
