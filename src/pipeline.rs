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
use crate::store::{EvalStatus, Evaluation, Store};
use crate::task::TaskConfig;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;
// One definition of a run's row helpers, in run.rs (the report reads runs without the pipeline).
pub use crate::run::{design_from_row, is_friction, try_design_from_row};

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
    /// Objects each design is evaluated on. The stage's (object, seed) pairs are `objects` × `seeds`: every
    /// design of the stage and its baseline run on the same pairs (common random numbers).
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

/// Confirmation: fresh (object, seed) pairs, never used by a search, on which each stage-1 pick and the top
/// stage-2 designs are re-evaluated against the baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfirmConfig {
    /// Objects of the confirmation pairs (the friction parameters use `friction_objects` with these seeds).
    pub objects: Vec<String>,
    /// Seeds of the confirmation pairs: disjoint from every search seed.
    pub seeds: Vec<u64>,
    /// Stage-2 designs (best posterior means) re-evaluated; the best confirmed mean wins.
    pub top: usize,
}

/// Stage 3's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FinalConfig {
    /// Held-out objects, disjoint from every search and confirmation object.
    pub objects: Vec<String>,
    /// Held-out seeds, disjoint from every search and confirmation seed.
    pub seeds: Vec<u64>,
    pub steps: usize,
    pub dial: DialConfig,
    pub mppi: MppiConfig,
    /// Also test the paper's reported best hand (a reference row).
    #[serde(default = "yes")]
    pub paper_reference: bool,
    /// DIAL-MPC runs on the first this many held-out pairs only (0: all): at its reference scale one episode
    /// takes minutes, so its check is smaller than MPPI's.
    #[serde(default)]
    pub dial_pairs: usize,
}

fn yes() -> bool {
    true
}

fn cores() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// The whole run's resolved config, written to `config.toml` in the run directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CodesignConfig {
    /// The preset the values started from (`quick`, `study` or `paper`).
    pub preset: String,
    /// The evaluator: `default` (dexco's baseline hand, reward with a yaw goal) or `paper` (the reference hand
    /// and the paper's eq. 1 reward). The hand it names is the baseline design of the search; its reward is the
    /// run's reward unless the config sets `[reward]` keys.
    pub evaluator: crate::config::Preset,
    /// What the searches maximise: `rotation` (the rotation score, rad) or `return`. Both are stored.
    pub objective: Objective,
    /// δ: the relative improvement (of |baseline|, confirmed on fresh pairs) that makes a parameter active.
    pub delta: f64,
    /// Rollout threads in all (default: all cores). Not part of the pinned config: results do not depend on it,
    /// so a run resumes on a machine with another core count.
    #[serde(default = "cores")]
    pub threads: usize,
    /// Designs evaluated at once in stage 1 (each with threads / parallel_designs rollout threads); not pinned.
    #[serde(default = "cores")]
    pub parallel_designs: usize,
    /// Seed of the searches' random starts.
    pub seed: u64,
    /// Objects of the friction study (tip_friction and link_friction are searched over these).
    pub friction_objects: Vec<String>,
    pub reward: TaskConfig,
    pub stage1: StageConfig,
    pub stage2: StageConfig,
    pub confirm: ConfirmConfig,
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

fn names(prefix: &str, range: std::ops::Range<usize>) -> Vec<String> {
    range.map(|i| format!("{prefix}:{i}")).collect()
}

/// A search stage over `objects` × `seeds`.
fn stage(
    params: Vec<String>,
    (samples, random_starts): (usize, usize),
    objects: Vec<String>,
    seeds: Vec<u64>,
    steps: usize,
    mppi: MppiConfig,
) -> StageConfig {
    StageConfig {
        params,
        samples,
        random_starts,
        objects,
        seeds,
        steps,
        mppi,
    }
}

impl CodesignConfig {
    /// A preset: `paper` (the paper's budgets), `study` (a co-design whose verdict is meant to hold, ≤ 60 min
    /// on two cores without DIAL-MPC) or `quick` (every stage, small, in minutes).
    ///
    /// Pairs: searches use set10 members of all three shapes (cube, cylinder, prism: set10:0, :1, :2) with
    /// seeds 0, 1, …; confirmations use other set10 members with seeds from 500; stage 3 uses heldout10 objects
    /// with seeds from 1000, disjoint from both.
    pub fn preset(name: &str) -> Result<CodesignConfig, PipelineError> {
        let threads = cores();
        let all: Vec<String> = Param::all().into_iter().map(|p| p.name()).collect();
        let search_objects = names("set10", 0..3);
        match name {
            "paper" => Ok(CodesignConfig {
                preset: name.into(),
                evaluator: crate::config::Preset::Default,
                objective: Objective::Rotation,
                delta: 0.1,
                threads,
                parallel_designs: 1,
                seed: 0,
                friction_objects: names("set10", 0..10),
                reward: TaskConfig::default(),
                stage1: stage(
                    all,
                    (50, 5),
                    search_objects.clone(),
                    vec![0, 1],
                    200,
                    mppi(30, 40, 6),
                ),
                stage2: stage(
                    vec![],
                    (100, 10),
                    search_objects,
                    vec![0, 1],
                    200,
                    mppi(20, 60, 6),
                ),
                confirm: ConfirmConfig {
                    objects: names("set10", 3..9),
                    seeds: vec![500, 501],
                    top: 3,
                },
                grid: GridConfig { points: 8 },
                stage3: FinalConfig {
                    objects: names("heldout10", 0..10),
                    seeds: vec![1000, 1001, 1002],
                    steps: 200,
                    dial: DialConfig::default(),
                    mppi: mppi(20, 60, 6),
                    paper_reference: true,
                    dial_pairs: 0,
                },
            }),
            "study" => Ok(CodesignConfig {
                preset: name.into(),
                evaluator: crate::config::Preset::Default,
                objective: Objective::Rotation,
                delta: 0.1,
                threads,
                parallel_designs: threads,
                seed: 0,
                friction_objects: vec!["set10:0".into(), "set10:4".into(), "set10:8".into()],
                reward: TaskConfig::default(),
                // The levers the paper and the quick runs point at; 4 pairs per design (3 shapes).
                stage1: stage(
                    [
                        "tip_friction",
                        "tip_length_scale",
                        "tip_solref_timeconst",
                        "joint_damping",
                    ]
                    .map(String::from)
                    .to_vec(),
                    (6, 3),
                    vec![
                        "set10:0".into(),
                        "set10:1".into(),
                        "set10:2".into(),
                        "set10:3".into(),
                    ],
                    vec![0],
                    150,
                    mppi(16, 40, 6),
                ),
                stage2: stage(
                    vec![],
                    (16, 5),
                    vec![
                        "set10:0".into(),
                        "set10:1".into(),
                        "set10:2".into(),
                        "set10:3".into(),
                    ],
                    vec![0],
                    150,
                    mppi(16, 40, 6),
                ),
                confirm: ConfirmConfig {
                    objects: names("set10", 4..10),
                    seeds: vec![500],
                    top: 3,
                },
                grid: GridConfig { points: 0 },
                stage3: FinalConfig {
                    objects: names("heldout10", 0..10),
                    seeds: vec![1000, 1001],
                    steps: 200,
                    // DIAL-MPC at the reference's scale (2048 samples) on the first 6 pairs.
                    dial: DialConfig::default(),
                    mppi: mppi(20, 60, 6),
                    paper_reference: true,
                    dial_pairs: 6,
                },
            }),
            "quick" => Ok(CodesignConfig {
                preset: name.into(),
                evaluator: crate::config::Preset::Default,
                objective: Objective::Rotation,
                delta: 0.1,
                threads,
                parallel_designs: threads,
                seed: 0,
                friction_objects: vec!["set10:0".into(), "set10:1".into()],
                reward: TaskConfig::default(),
                stage1: stage(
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
                    (5, 2),
                    vec!["set10:0".into(), "set10:1".into()],
                    vec![0],
                    100,
                    mppi(10, 20, 4),
                ),
                stage2: stage(
                    vec![],
                    (12, 4),
                    vec!["set10:0".into(), "set10:2".into()],
                    vec![0],
                    100,
                    mppi(10, 20, 4),
                ),
                confirm: ConfirmConfig {
                    objects: vec!["set10:3".into(), "set10:4".into()],
                    seeds: vec![500],
                    top: 2,
                },
                grid: GridConfig { points: 4 },
                stage3: FinalConfig {
                    objects: vec![
                        "heldout10:0".into(),
                        "heldout10:1".into(),
                        "heldout10:2".into(),
                    ],
                    seeds: vec![1000],
                    steps: 100,
                    dial: DialConfig {
                        samples: 128,
                        ..DialConfig::default()
                    },
                    mppi: mppi(10, 20, 4),
                    paper_reference: true,
                    dial_pairs: 2,
                },
            }),
            other => Err(PipelineError::Config(format!(
                "preset '{other}': choose quick, study or paper"
            ))),
        }
    }

    /// The preset with a user's TOML file merged over it (tables merge key by key; unknown keys are errors).
    /// `evaluator = "paper"` brings the paper's reward with the reference hand; `[reward]` keys still override.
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
        let mut base = CodesignConfig::preset(preset)?;
        let path = std::path::Path::new(source);
        let user: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            PipelineError::Config(format!(
                "{}: not valid TOML: {}",
                path.display(),
                e.message().lines().next().unwrap_or("")
            ))
        })?;
        if let Some(v) = user.get("evaluator") {
            let evaluator: crate::config::Preset =
                v.clone().try_into().map_err(|e: toml::de::Error| {
                    PipelineError::Config(format!(
                        "{}: 'evaluator': {}",
                        path.display(),
                        e.message().trim()
                    ))
                })?;
            base.evaluator = evaluator;
            base.reward = evaluator.settings().reward;
        }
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

    /// Checks names and counts, and that stage 3's pairs are held out: its objects and seeds are disjoint from
    /// every search's and confirmation's, and the confirmation seeds from the search seeds.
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
            .chain(&self.confirm.objects)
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
        nonempty("confirm.objects", self.confirm.objects.len())?;
        nonempty("confirm.seeds", self.confirm.seeds.len())?;
        count("confirm.top", self.confirm.top, 1, 1000)?;
        let search_seeds: Vec<u64> = self
            .stage1
            .seeds
            .iter()
            .chain(&self.stage2.seeds)
            .copied()
            .collect();
        if let Some(s) = self.confirm.seeds.iter().find(|s| search_seeds.contains(s)) {
            return Err(format!(
                "confirm.seeds: seed {s} is also a search seed; confirmation pairs must be fresh"
            ));
        }
        if let Some(s) = self
            .stage3
            .seeds
            .iter()
            .find(|s| search_seeds.contains(s) || self.confirm.seeds.contains(s))
        {
            return Err(format!(
                "stage3.seeds: seed {s} is also a search or confirmation seed; held-out pairs must be disjoint"
            ));
        }
        let seen: Vec<&String> = self
            .stage1
            .objects
            .iter()
            .chain(&self.stage2.objects)
            .chain(&self.friction_objects)
            .chain(&self.confirm.objects)
            .collect();
        if let Some(o) = self.stage3.objects.iter().find(|o| seen.contains(o)) {
            return Err(format!(
                "stage3.objects: '{o}' is also a search or confirmation object; held-out objects must be disjoint"
            ));
        }
        if !(0.0..=10.0).contains(&self.delta) {
            return Err(format!("'delta' = {} is out of range [0, 10]", self.delta));
        }
        Ok(())
    }

    /// The config as TOML (what `config.toml` holds).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The config the run store pins: everything that decides the results, i.e. the config without `threads`
    /// and `parallel_designs` (results are the same whatever the thread count, SPEC §10), so that a run
    /// resumes on a machine with another number of cores.
    pub fn pinned_toml(&self) -> String {
        let mut t = toml::Table::try_from(self).unwrap_or_default();
        t.remove("threads");
        t.remove("parallel_designs");
        toml::to_string_pretty(&t).unwrap_or_default()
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

/// What dexco's searches maximise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// The episode return (the reward's sum): dominated by the contact and fingertip-distance terms, so long
    /// fingertips earn it without turning the object more (SPEC §14).
    Return,
    /// The rotation score: signed rotation about z (rad); a dropped episode counts its rotation only when it
    /// is negative (so dropping never pays, and turning the wrong way before a drop still costs).
    Rotation,
}

impl Objective {
    /// The name stored with every evaluation.
    pub fn name(self) -> &'static str {
        match self {
            Objective::Return => "return",
            Objective::Rotation => "rotation",
        }
    }
}

/// The rotation score of one episode (rad): ∫ω_z dt, or min(0, ∫ω_z dt) if the object dropped.
pub fn rotation_score(e: &EpisodeResult) -> f64 {
    if e.dropped {
        e.rotation_z_rad.min(0.0)
    } else {
        e.rotation_z_rad
    }
}

/// What evaluating one design on a list of (object, seed) pairs returned.
pub struct Outcome {
    pub status: Status,
    /// The objective's mean over the pairs (none if any pair failed or diverged).
    pub score: Option<f64>,
    pub score_se: Option<f64>,
    /// (mean, SE) of the return and of the rotation score over the pairs that ran.
    pub return_: (Option<f64>, Option<f64>),
    pub rotation: (Option<f64>, Option<f64>),
    /// Per pair: object, seed, return, rotation score, status.
    pub pair_values: serde_json::Value,
    pub summary: Summary,
    pub episodes: Vec<EpisodeResult>,
    pub wall_s: f64,
    pub error: Option<String>,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Evaluates a design on every (object, seed) pair of `objects` × `seeds`: one episode each, the same pairs for
/// every design of a stage and its baseline (common random numbers). Both objectives are computed; `objective`
/// names the score. Any failed episode makes the design failed, any diverged one diverged (score: none).
pub fn evaluate_design(
    design: &Design,
    objects: &[String],
    seeds: &[u64],
    kind: ControllerKind,
    settings: &Settings,
    objective: Objective,
) -> Outcome {
    let began = Instant::now();
    let mut episodes = Vec::new();
    for name in objects {
        let object = match ObjectSpec::named(name) {
            Ok(o) => o,
            Err(e) => {
                for &seed in seeds {
                    episodes.push(EpisodeResult::failed(name, seed, e.to_string()));
                }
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
    let ran: Vec<&EpisodeResult> = episodes.iter().filter(|e| e.status == Status::Ok).collect();
    let stat = |v: Vec<f64>| {
        let (m, se) = crate::stats::mean_se(&v);
        (finite(m), finite(se))
    };
    let return_ = stat(ran.iter().map(|e| e.return_).collect());
    let rotation = stat(ran.iter().map(|e| rotation_score(e)).collect());
    let (score, score_se) = match (status, objective) {
        (Status::Ok, Objective::Return) => return_,
        (Status::Ok, Objective::Rotation) => rotation,
        _ => (None, None),
    };
    let pair_values = serde_json::Value::Array(
        episodes
            .iter()
            .map(|e| {
                serde_json::json!({
                    "object": e.object,
                    "seed": e.seed,
                    "return": finite(e.return_),
                    "rotation": finite(rotation_score(e)),
                    "status": EvalStatus::from(e.status).as_str(),
                })
            })
            .collect(),
    );
    Outcome {
        status,
        score,
        score_se,
        return_,
        rotation,
        pair_values,
        summary,
        episodes,
        wall_s: began.elapsed().as_secs_f64(),
        error,
    }
}

/// A search (stage-1 parameter, stage 2, the grid, a confirmation, a stage-3 cell) as the store sees it.
struct SearchSpec<'a> {
    name: String,
    stage: i64,
    dims: Vec<Dimension>,
    objects: &'a [String],
    seeds: &'a [u64],
    kind: ControllerKind,
    settings: Settings,
    objective: Objective,
}

/// Copies an outcome into a row's result fields.
pub fn apply_outcome(row: &mut Evaluation, out: Outcome) {
    row.status = out.status.into();
    row.score = out.score;
    row.score_se = out.score_se;
    (row.return_mean, row.return_se) = out.return_;
    (row.rotation_mean, row.rotation_se) = out.rotation;
    row.pair_values = Some(out.pair_values);
    row.metrics = serde_json::to_value(&out.summary).ok();
    row.episodes = serde_json::to_value(&out.episodes).ok();
    row.wall_s = Some(out.wall_s);
    row.error = out.error;
}

/// Runs (or resumes) evaluation `step` of a search at coordinates chosen by `choose` (called only when the store
/// has no row for the step yet, under the study's proposal lock). The row is written pending first; then this
/// process evaluates it when it has a free evaluation slot and nobody else holds the row, or waits for the worker
/// that does (see [`await_row`]). Returns the stored row.
fn run_step(
    store: &Store,
    spec: &SearchSpec,
    base: &Design,
    step: i64,
    choose: &mut dyn FnMut() -> Vec<f64>,
) -> Result<Evaluation, PipelineError> {
    match ensure_row(store, spec, base, step, &mut || (choose(), None))? {
        Some(done) => Ok(done),
        None => await_row(store, &spec.name, step, spec.settings.threads),
    }
}

/// Writes step `step` of a search as pending at the coordinates (and with the proposal record) `choose`
/// returns, under the study's proposal lock, unless the store has the row already. Returns the row if it is
/// done.
fn ensure_row(
    store: &Store,
    spec: &SearchSpec,
    base: &Design,
    step: i64,
    choose: &mut dyn FnMut() -> (Vec<f64>, Option<serde_json::Value>),
) -> Result<Option<Evaluation>, PipelineError> {
    match store.get(&spec.name, step)? {
        Some(row) if row.status.is_done() => return Ok(Some(row)),
        Some(_) => {}
        None => {
            let (x, proposal) = store.with_proposal_lock(choose)?;
            let design = search::design_at(base, &spec.dims, &x)
                .map_err(|e| PipelineError::Config(e.to_string()))?;
            store.insert_pending(&Evaluation {
                search: spec.name.clone(),
                step,
                stage: spec.stage,
                design: serde_json::to_value(design.to_map()).unwrap_or_default(),
                x,
                seeds: spec.seeds.to_vec(),
                objects: spec.objects.to_vec(),
                controller: crate::worker::controller_json(spec.kind, &spec.settings),
                objective: spec.objective.name().into(),
                proposal,
                ..Evaluation::default()
            })?;
        }
    }
    Ok(None)
}

/// Waits until evaluation (`search`, `step`) is done, evaluating it here (with `threads` rollout threads)
/// whenever this process has a free evaluation slot and the row is free to claim: pending, or running on an
/// expired lease (a killed worker's, or this coordinator's before it was restarted).
fn await_row(
    store: &Store,
    search: &str,
    step: i64,
    threads: usize,
) -> Result<Evaluation, PipelineError> {
    loop {
        let seen = store.changes_seen();
        let row = store
            .get(search, step)?
            .ok_or_else(|| PipelineError::Io(format!("evaluation {search}#{step} vanished")))?;
        if row.status.is_done() {
            return Ok(row);
        }
        if let Some(_slot) = store.local_slot()
            && let Some(lease) = store.claim(row.id, store.lease_seconds())?
        {
            crate::worker::run_leased(store, &lease, &row, threads)?;
            continue;
        }
        // Woken by the row's result (or a free slot) as soon as it is announced; the timeout is for a lease that
        // expires, which nobody announces.
        store.wait_for_change(seen, std::time::Duration::from_millis(500));
    }
}

/// Runs a noise-aware Bayesian-optimisation search of `samples` steps, resuming from the store. With one
/// evaluation in flight (the default) each step is proposed after the previous one is done: the search is a
/// function of the config and seed alone. With more ([`Store::in_flight`]), the next steps are proposed while
/// others run, the running ones entering the data as pending points ([`search::with_pending`]); each such
/// proposal stores what it was based on (the steps done and in flight, and how the pending ones entered).
fn run_search(
    store: &Store,
    spec: &SearchSpec,
    base: &Design,
    samples: usize,
    random_starts: usize,
    seed: u64,
    tick: &dyn Fn(&Evaluation),
) -> Result<Vec<Evaluation>, PipelineError> {
    let dim = spec.dims.len();
    let q = store.in_flight();
    if q <= 1 {
        let mut rows: Vec<Evaluation> = Vec::new();
        for step in 0..samples as i64 {
            let row = run_step(store, spec, base, step, &mut || {
                let (xs, scores, ses) = training_data(&rows);
                search::suggest(dim, &xs, &scores, &ses, random_starts, seed)
            })?;
            tick(&row);
            rows.push(row);
        }
        return Ok(rows);
    }
    // Proposals while others are in flight: every row of the search before `step`, as stored when the proposal
    // lock is held, is either done (data) or in flight (pending).
    let propose = |step: i64| -> (Vec<f64>, Option<serde_json::Value>) {
        let stored: Vec<Evaluation> = store
            .search(&spec.name)
            .unwrap_or_default()
            .into_iter()
            .filter(|r| r.step < step)
            .collect();
        let (done, flying): (Vec<Evaluation>, Vec<Evaluation>) =
            stored.into_iter().partition(|r| r.status.is_done());
        let (xs, scores, ses) = training_data(&done);
        let pending: Vec<Vec<f64>> = flying.iter().map(|r| r.x.clone()).collect();
        let (xs, scores, ses, how) = search::with_pending(&xs, &scores, &ses, &pending);
        let x = search::suggest(dim, &xs, &scores, &ses, random_starts, seed);
        let record = serde_json::json!({
            "done": done.iter().map(|r| r.step).collect::<Vec<_>>(),
            "in_flight": flying.iter().map(|r| r.step).collect::<Vec<_>>(),
            "pending_strategy": how,
        });
        (x, Some(record))
    };
    let (tx, rx) = std::sync::mpsc::channel::<(i64, Result<Evaluation, PipelineError>)>();
    let mut finished: BTreeMap<i64, Evaluation> = BTreeMap::new();
    std::thread::scope(|s| -> Result<(), PipelineError> {
        let (mut next, mut flying) = (0i64, 0usize);
        loop {
            while flying < q && next < samples as i64 {
                let step = next;
                next += 1;
                match ensure_row(store, spec, base, step, &mut || propose(step))? {
                    Some(row) => {
                        tick(&row);
                        finished.insert(step, row);
                    }
                    None => {
                        let tx = tx.clone();
                        s.spawn(move || {
                            let r = await_row(store, &spec.name, step, spec.settings.threads);
                            let _ = tx.send((step, r));
                        });
                        flying += 1;
                    }
                }
            }
            if flying == 0 {
                return Ok(());
            }
            let (step, row) = rx.recv().map_err(|_| {
                PipelineError::Io("an evaluation thread ended without a result".into())
            })?;
            flying -= 1;
            let row = row?;
            tick(&row);
            finished.insert(step, row);
        }
    })?;
    Ok(finished.into_values().collect())
}

/// The optimiser's data: coordinates, scores (failed designs at the penalty) and standard errors (NaN where
/// unknown).
pub fn training_data(rows: &[Evaluation]) -> (Vec<Vec<f64>>, Vec<f64>, Vec<f64>) {
    let ok: Vec<f64> = rows.iter().filter_map(|r| r.score).collect();
    let pen = search::penalty(&ok);
    (
        rows.iter().map(|r| r.x.clone()).collect(),
        rows.iter().map(|r| r.score.unwrap_or(pen)).collect(),
        rows.iter()
            .map(|r| r.score.and(r.score_se).unwrap_or(f64::NAN))
            .collect(),
    )
}

/// The rows of a search ranked by the GP's posterior mean (best first), with that mean: what the search
/// recommends under noise.
pub fn ranked_by_posterior(rows: &[Evaluation]) -> Vec<(usize, f64)> {
    if rows.is_empty() {
        return vec![];
    }
    let (xs, scores, ses) = training_data(rows);
    let means = if rows.len() >= 2 {
        search::posterior_means(&xs, &scores, &ses)
    } else {
        scores.clone()
    };
    let mut order: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].score.is_some())
        .collect();
    order.sort_by(|&a, &b| means[b].total_cmp(&means[a]));
    order.into_iter().map(|i| (i, means[i])).collect()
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

/// One stage-1 parameter's result.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ParamResult {
    pub param: String,
    /// The baseline's score on the search pairs.
    pub baseline_score: f64,
    /// The posterior mean at the chosen value (the search's recommendation), on the search pairs.
    pub best_score: Option<f64>,
    /// The chosen value: the evaluated value with the best posterior mean.
    pub best_value: Option<f64>,
    /// The chosen value against the baseline on fresh confirmation pairs (objective, chosen − baseline).
    pub confirmed: Option<crate::stats::PairedDifference>,
    /// The baseline's mean on the confirmation pairs.
    pub confirmed_baseline: Option<f64>,
    /// Confirmed mean improvement / |baseline's confirmed mean|.
    pub improvement: Option<f64>,
    /// Improvement ≥ δ and the 95 % interval of the confirmed difference above zero.
    pub active: bool,
}

fn bar(total: usize, stage: &str) -> crate::progress::Stage {
    crate::progress::Stage::new(total, stage, "evaluations")
}

/// The x of `design` over `dims` (normalised), for rows that pin a fixed design.
fn coords_of(design: &Design, dims: &[Dimension]) -> Vec<f64> {
    dims.iter()
        .map(|d| {
            if d.hi > d.lo {
                (design.get(d.param) - d.lo) / (d.hi - d.lo)
            } else {
                0.0
            }
        })
        .collect()
}

/// Evaluates a fixed design as step `step` of search `name` (a confirmation or a stage-3 cell).
#[allow(clippy::too_many_arguments)]
fn run_fixed(
    store: &Store,
    name: &str,
    stage: i64,
    step: i64,
    design: &Design,
    base: &Design,
    objects: &[String],
    seeds: &[u64],
    kind: ControllerKind,
    settings: &Settings,
    objective: Objective,
) -> Result<Evaluation, PipelineError> {
    let dims = fixed_dims(design, base);
    let x = coords_of(design, &dims);
    let spec = SearchSpec {
        name: name.into(),
        stage,
        dims,
        objects,
        seeds,
        kind,
        settings: settings.clone(),
        objective,
    };
    run_step(store, &spec, base, step, &mut || x.clone())
}

/// The paper's reported best hand (fingertip friction 0.70, contact time constant 0.075 s, fingertips 2.1×),
/// on the evaluator's hand: the reference row of stage 3.
pub fn paper_best(base: &Design) -> Design {
    let mut d = base.clone();
    for (name, v) in [
        ("tip_friction", 0.70),
        ("tip_solref_timeconst", 0.075),
        ("tip_length_scale", 2.1),
    ] {
        if let Ok(p) = Param::parse(name) {
            let _ = d.set(p, v);
        }
    }
    d
}

/// Where a run keeps its evaluations and how this process takes part in evaluating them.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// A PostgreSQL store (`postgresql://user@host:port/db`) instead of `runs.sqlite` in the run directory.
    pub store_url: Option<String>,
    /// The study's name in a shared store (default: the run directory's name).
    pub study: Option<String>,
    /// Evaluations this process runs at once in a shared store (default: `parallel_designs`); workers take the
    /// rest.
    pub evaluators: Option<usize>,
    /// The lease of an evaluation in a shared store, s (default 60).
    pub lease_s: Option<f64>,
    /// Evaluations of one search in flight at once (default 1: each step proposed after the previous is done).
    pub in_flight: Option<usize>,
}

/// The study name a run directory gives: its last component.
pub fn default_study(dir: &Path) -> String {
    dir.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "study".into())
}

/// Opens the store a run uses: PostgreSQL when `opts.store_url` is set, else `runs.sqlite` in `dir`.
pub fn open_store(dir: &Path, opts: &RunOptions) -> Result<Store, PipelineError> {
    Ok(match &opts.store_url {
        Some(url) => Store::connect(
            url,
            &opts.study.clone().unwrap_or_else(|| default_study(dir)),
            std::time::Duration::from_secs(120),
        )?,
        None => Store::open(dir)?,
    })
}

/// Runs the whole pipeline in `dir` (resuming whatever the store already holds) and writes the outputs.
pub fn run(cfg: &CodesignConfig, dir: &Path) -> Result<(), PipelineError> {
    run_with(cfg, dir, &RunOptions::default())
}

/// [`run`] on the store and with the evaluation share `opts` give.
pub fn run_with(cfg: &CodesignConfig, dir: &Path, opts: &RunOptions) -> Result<(), PipelineError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| PipelineError::OutDir(format!("cannot create {}: {e}", dir.display())))?;
    let _lock = crate::store::DirLock::take(dir)?;
    let mut store = open_store(dir, opts)?;
    store.set_local(
        opts.evaluators.unwrap_or(cfg.parallel_designs),
        opts.lease_s.unwrap_or(60.0),
        opts.in_flight.unwrap_or(1),
    );
    store.pin_config(&cfg.pinned_toml())?;
    store.set_finished(false)?;
    std::fs::write(dir.join("config.toml"), cfg.to_toml())
        .map_err(|e| PipelineError::Io(e.to_string()))?;
    let began = Instant::now();
    let base = cfg.evaluator.hand();
    let objective = cfg.objective;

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
    let s1_all = settings_for(cfg, &cfg.stage1.mppi, cfg.stage1.steps, cfg.threads);
    let total1 = params.len() * cfg.stage1.samples + 2;
    let b1 = bar(total1, "stage 1");
    let best1 = Mutex::new(f64::NEG_INFINITY);
    let tick = |row: &Evaluation| {
        if let Some(s) = row.score {
            let mut b = best1.lock().unwrap_or_else(|e| e.into_inner());
            *b = b.max(s);
            b1.set_message(format!("best {} {:.2}", objective.name(), *b));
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
                        objective,
                    };
                    let seed = cfg.seed ^ fxhash(&spec.name);
                    let run = run_search(
                        &store,
                        &spec,
                        &base,
                        cfg.stage1.samples,
                        cfg.stage1.random_starts,
                        seed,
                        &tick,
                    )
                    .and_then(|rows| {
                        // The chosen value (best posterior mean) on fresh confirmation pairs.
                        let Some(&(i, _)) = ranked_by_posterior(&rows).first() else {
                            return Ok(());
                        };
                        let chosen = design_from_row(&rows[i]);
                        let objects: &[String] = if is_friction(p) {
                            objects_f
                        } else {
                            &cfg.confirm.objects
                        };
                        run_fixed(
                            &store,
                            &format!("confirm1/{}", p.name()),
                            5,
                            0,
                            &chosen,
                            &base,
                            objects,
                            &cfg.confirm.seeds,
                            ControllerKind::Mppi,
                            &s1,
                            objective,
                        )
                        .map(|_| ())
                    });
                    if let Err(e) = run {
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
    for (name, objects) in [
        ("confirm1/baseline", &cfg.confirm.objects),
        ("confirm1/baseline-friction", &cfg.friction_objects),
    ] {
        run_fixed(
            &store,
            name,
            5,
            0,
            &base,
            &base,
            objects,
            &cfg.confirm.seeds,
            ControllerKind::Mppi,
            &s1_all,
            objective,
        )?;
    }
    let results = stage1_results(&store, cfg)?;
    // The active set and each parameter's confirmed improvement, kept with the run.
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
        "stage 1: {} evaluations; active parameters (δ = {}, confirmed on fresh pairs): {}",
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

    // Stage 2: the active parameters jointly (if none passed, the two whose confirmed improvement was largest).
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
            b2.set_message(format!("best {} {:.2}", objective.name(), *b));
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
        objective,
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

    // Choosing the best: the top designs by posterior mean, each re-evaluated on fresh pairs; the best
    // confirmed mean wins.
    let ranked = ranked_by_posterior(&rows2);
    let mut candidates = Vec::new();
    let confirm_base = run_fixed(
        &store,
        "confirm2/baseline",
        5,
        0,
        &base,
        &base,
        &cfg.confirm.objects,
        &cfg.confirm.seeds,
        ControllerKind::Mppi,
        &s2,
        objective,
    )?;
    for (k, &(i, posterior)) in ranked.iter().take(cfg.confirm.top).enumerate() {
        let design = design_from_row(&rows2[i]);
        let row = run_fixed(
            &store,
            "confirm2/candidate",
            5,
            k as i64,
            &design,
            &base,
            &cfg.confirm.objects,
            &cfg.confirm.seeds,
            ControllerKind::Mppi,
            &s2,
            objective,
        )?;
        candidates.push(Candidate {
            search_step: rows2[i].step,
            design: design.differences(),
            posterior_mean: posterior,
            search_score: rows2[i].score,
            confirmed_mean: row.score,
            confirmed_se: row.score_se,
        });
    }
    let chosen = candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| c.confirmed_mean.is_some())
        .max_by(|a, b| {
            a.1.confirmed_mean
                .partial_cmp(&b.1.confirmed_mean)
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .map(|(k, _)| k);
    let best = match chosen {
        Some(k) => {
            // `design` holds the differences from dexco's baseline (Design::differences).
            let mut d = Design::baseline();
            d.apply_assignments(&candidates[k].design)
                .map_err(|e| PipelineError::Config(e.to_string()))?;
            d
        }
        None => base.clone(),
    };
    let choice = Choice {
        candidates,
        chosen,
        baseline_confirmed_mean: confirm_base.score,
        baseline_confirmed_se: confirm_base.score_se,
        best: best.differences(),
    };
    store.set_meta("choice", &serde_json::to_value(&choice).unwrap_or_default())?;
    println!(
        "stage 2: {} evaluations over {}; chosen by posterior mean and confirmed on fresh pairs: {} {} (baseline {} on the search pairs, {} on the confirmation pairs)",
        rows2.len(),
        dims.iter()
            .map(|d| d.param.name())
            .collect::<Vec<_>>()
            .join(", "),
        objective.name(),
        chosen
            .and_then(|k| choice.candidates[k].confirmed_mean)
            .map(|s| format!("{s:.3}"))
            .unwrap_or_else(|| "n/a".into()),
        stage2_base
            .score
            .map(|s| format!("{s:.3}"))
            .unwrap_or_else(|| "n/a".into()),
        confirm_base
            .score
            .map(|s| format!("{s:.3}"))
            .unwrap_or_else(|| "n/a".into()),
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
            settings: s1_all.clone(),
            objective,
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

    // Stage 3: MPPI, then DIAL-MPC, on the best design, the baseline and (as a reference) the paper's best
    // hand, one row per held-out (object, seed) pair.
    let f = &cfg.stage3;
    let paper = paper_best(&base);
    let mut hands = vec![("best", &best), ("baseline", &base)];
    if f.paper_reference {
        hands.push(("paper", &paper));
    }
    let mut cells = Vec::new();
    for kind in [ControllerKind::Mppi, ControllerKind::Dial] {
        for &(label, design) in &hands {
            cells.push((label, design, kind));
        }
    }
    let pairs: Vec<(&String, &u64)> = f
        .objects
        .iter()
        .flat_map(|o| f.seeds.iter().map(move |s| (o, s)))
        .collect();
    let limit = |kind: ControllerKind| match kind {
        ControllerKind::Dial if f.dial_pairs > 0 => f.dial_pairs.min(pairs.len()),
        _ => pairs.len(),
    };
    let b3 = bar(cells.iter().map(|c| limit(c.2)).sum(), "stage 3");
    for (label, design, kind) in cells {
        let mut settings = settings_for(cfg, &f.mppi, f.steps, cfg.threads);
        settings.dial = f.dial.clone();
        let name = format!("stage3/{label}/{}", kind_name(kind));
        for (step, (o, s)) in pairs.iter().take(limit(kind)).enumerate() {
            {
                let step = step as i64;
                run_fixed(
                    &store,
                    &name,
                    3,
                    step,
                    design,
                    &base,
                    std::slice::from_ref(*o),
                    std::slice::from_ref(*s),
                    kind,
                    &settings,
                    objective,
                )?;
                b3.inc(1);
            }
        }
    }
    b3.finish_and_clear();

    write_outputs(&store, cfg, dir)?;
    store.set_finished(true)?;
    crate::report::media::render_for_run(&store, dir, &mut |line| println!("{line}"));
    for t in stage3_tests(&store)? {
        println!(
            "stage 3 {} {}: {} {:+.3} (95% CI {:+.3} … {:+.3}, Wilcoxon p {:.3}, {}/{} wins): {}",
            t.controller,
            t.comparison,
            t.metric,
            t.diff.mean,
            t.diff.ci_lo,
            t.diff.ci_hi,
            t.diff.p,
            t.diff.wins,
            t.diff.n,
            t.diff.verdict.text()
        );
    }
    println!(
        "codesign finished in {:.1} s; outputs in {}",
        began.elapsed().as_secs_f64(),
        dir.display()
    );
    Ok(())
}

fn kind_name(kind: ControllerKind) -> &'static str {
    match kind {
        ControllerKind::Dial => "dial",
        ControllerKind::Mppi => "mppi",
    }
}

/// A stage-2 design re-evaluated on the confirmation pairs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Candidate {
    /// Its step in the stage-2 search.
    pub search_step: i64,
    /// Its parameters that differ from the baseline.
    pub design: BTreeMap<String, f64>,
    /// The GP's posterior mean at it (search pairs).
    pub posterior_mean: f64,
    /// Its own mean on the search pairs.
    pub search_score: Option<f64>,
    /// Mean and standard error on the fresh confirmation pairs.
    pub confirmed_mean: Option<f64>,
    pub confirmed_se: Option<f64>,
}

/// How the best design was chosen (stored as meta `choice`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Choice {
    pub candidates: Vec<Candidate>,
    /// The index of the chosen candidate (the best confirmed mean); none if no candidate ran.
    pub chosen: Option<usize>,
    pub baseline_confirmed_mean: Option<f64>,
    pub baseline_confirmed_se: Option<f64>,
    /// The chosen design's parameters that differ from the baseline.
    pub best: BTreeMap<String, f64>,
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
        objective: cfg.objective,
    }
}

/// Dimensions that pin every parameter in which a design differs from the run's baseline or from dexco's
/// baseline (so a stored row reproduces the design exactly).
fn fixed_dims(design: &Design, base: &Design) -> Vec<Dimension> {
    let mut names: Vec<String> = design.differences().keys().cloned().collect();
    for p in Param::all() {
        if !matches!(p, Param::TipLengthScaleAll)
            && (design.get(p) - base.get(p)).abs() > 0.0
            && !names.contains(&p.name())
        {
            names.push(p.name());
        }
    }
    names
        .iter()
        .filter_map(|k| Param::parse(k).ok())
        .map(Dimension::full)
        .collect()
}

/// The per-pair values of `key` (`"rotation"` or `"return"`) of the rows of a search, keyed by (object, seed).
fn pair_map(rows: &[Evaluation], key: &str) -> BTreeMap<(String, u64), f64> {
    let mut out = BTreeMap::new();
    for r in rows {
        let Some(serde_json::Value::Array(pairs)) = &r.pair_values else {
            continue;
        };
        for p in pairs {
            if let (Some(o), Some(s), Some(v)) =
                (p["object"].as_str(), p["seed"].as_u64(), p[key].as_f64())
            {
                out.insert((o.to_string(), s), v);
            }
        }
    }
    out
}

/// The paired difference a − b in `key` over the (object, seed) pairs both have.
pub fn paired(
    a: &[Evaluation],
    b: &[Evaluation],
    key: &str,
    seed: u64,
) -> crate::stats::PairedDifference {
    let (ma, mb) = (pair_map(a, key), pair_map(b, key));
    let (mut xa, mut xb) = (Vec::new(), Vec::new());
    for (k, v) in &ma {
        if let Some(w) = mb.get(k) {
            xa.push(*v);
            xb.push(*w);
        }
    }
    crate::stats::paired_difference(&xa, &xb, seed)
}

/// Each stage-1 parameter against its baseline: the search's pick, and its confirmation on fresh pairs.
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
    let (cbase, cbase_f) = (
        store.search("confirm1/baseline")?,
        store.search("confirm1/baseline-friction")?,
    );
    let key = cfg.objective.name();
    let mut out = Vec::new();
    for name in &cfg.stage1.params {
        let Ok(p) = Param::parse(name) else { continue };
        let rows = store.search(&format!("stage1/{name}"))?;
        let b = if is_friction(p) { base_f } else { base };
        let pick = ranked_by_posterior(&rows).first().copied();
        let confirm = store.search(&format!("confirm1/{name}"))?;
        let cb = if is_friction(p) { &cbase_f } else { &cbase };
        let ok = |v: &[Evaluation]| v.iter().all(|r| r.score.is_some()) && !v.is_empty();
        let (confirmed, confirmed_baseline) = if ok(&confirm) && ok(cb) {
            (Some(paired(&confirm, cb, key, fxhash(name))), cb[0].score)
        } else {
            (None, None)
        };
        let improvement = match (&confirmed, confirmed_baseline) {
            (Some(d), Some(b)) => Some(d.mean / b.abs().max(1e-9)),
            _ => None,
        };
        out.push(ParamResult {
            param: name.clone(),
            baseline_score: b,
            best_score: pick.map(|(_, m)| m),
            best_value: pick.map(|(i, _)| design_from_row(&rows[i]).get(p)),
            active: improvement.is_some_and(|i| i >= cfg.delta)
                && confirmed.as_ref().is_some_and(|d| d.ci_lo > 0.0),
            confirmed,
            confirmed_baseline,
            improvement,
        });
    }
    Ok(out)
}

/// One stage-3 test: a hand against the baseline under one controller, in one metric, over the held-out pairs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Stage3Test {
    /// `mppi` or `dial`.
    pub controller: String,
    /// `best − baseline` or `paper − baseline`.
    pub comparison: String,
    /// `rotation` (rad) or `return`.
    pub metric: String,
    pub diff: crate::stats::PairedDifference,
}

/// The stage-3 tests of a run: per controller, best − baseline (and paper − baseline when the reference ran),
/// in rotation and in return, paired over the held-out (object, seed) pairs.
pub fn stage3_tests(store: &Store) -> Result<Vec<Stage3Test>, PipelineError> {
    let mut out = Vec::new();
    for ctrl in ["mppi", "dial"] {
        let base = store.search(&format!("stage3/baseline/{ctrl}"))?;
        for hand in ["best", "paper"] {
            let rows = store.search(&format!("stage3/{hand}/{ctrl}"))?;
            if rows.is_empty() || base.is_empty() {
                continue;
            }
            for metric in ["rotation", "return"] {
                out.push(Stage3Test {
                    controller: ctrl.into(),
                    comparison: format!("{hand} − baseline"),
                    metric: metric.into(),
                    diff: paired(
                        &rows,
                        &base,
                        metric,
                        fxhash(&format!("{ctrl}{hand}{metric}")),
                    ),
                });
            }
        }
    }
    Ok(out)
}

fn fxhash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

/// The chosen best design of a run (the baseline until stage 2's choice is stored).
pub fn chosen_design(store: &Store, cfg: &CodesignConfig) -> Result<Design, PipelineError> {
    let Some(v) = store.meta("choice")? else {
        return Ok(cfg.evaluator.hand());
    };
    let mut d = Design::baseline();
    {
        let choice: Choice = serde_json::from_value(v).unwrap_or_default();
        d.apply_assignments(&choice.best)
            .map_err(|e| PipelineError::Config(e.to_string()))?;
    }
    Ok(d)
}

/// `best_design.toml`, `best_scene.xml`, `report/` (figures, `summary.md`).
pub fn write_outputs(store: &Store, cfg: &CodesignConfig, dir: &Path) -> Result<(), PipelineError> {
    let best = chosen_design(store, cfg)?;
    let io = |e: std::io::Error| PipelineError::Io(e.to_string());
    std::fs::write(dir.join("best_design.toml"), best.to_toml()).map_err(io)?;
    match Scene::build(&best, &ObjectSpec::cube()) {
        Ok(scene) => std::fs::write(dir.join("best_scene.xml"), scene.to_xml()).map_err(io)?,
        Err(e) => eprintln!("dexco: the best design's scene could not be built: {e}"),
    }
    crate::report::write(store, cfg, dir, &best).map_err(PipelineError::Io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<CodesignConfig, PipelineError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.toml");
        std::fs::write(&path, text).unwrap();
        CodesignConfig::load("quick", Some(&path))
    }

    #[test]
    fn the_paper_evaluator_brings_the_papers_reward() {
        let cfg = load("evaluator = \"paper\"\n").unwrap();
        assert_eq!(cfg.reward, TaskConfig::paper());
        // [reward] keys still override it.
        let cfg = load("evaluator = \"paper\"\n[reward]\nw_goal = 5.0\n").unwrap();
        assert_eq!((cfg.reward.w_goal, cfg.reward.w_ang), (5.0, 100.0));
        assert_eq!(load("").unwrap().reward, TaskConfig::default());
    }

    #[test]
    fn the_pinned_config_does_not_depend_on_the_core_count() {
        let a = load("threads = 1\nparallel_designs = 1\n").unwrap();
        let b = load("threads = 2\nparallel_designs = 2\n").unwrap();
        assert_ne!(a.to_toml(), b.to_toml());
        assert_eq!(a.pinned_toml(), b.pinned_toml());
        // What the store pins reads back as a config (the report reads it), threads defaulting to the cores.
        let back: CodesignConfig = toml::from_str(&a.pinned_toml()).unwrap();
        assert_eq!(back.stage2, a.stage2);
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store.pin_config(&a.pinned_toml()).unwrap();
        store.pin_config(&b.pinned_toml()).unwrap();
        assert!(
            store
                .pin_config(&load("delta = 0.2\n").unwrap().pinned_toml())
                .is_err()
        );
    }

    #[test]
    fn held_out_and_confirmation_pairs_must_be_disjoint_from_the_search() {
        let e = load("[stage3]\nseeds = [0]\n").unwrap_err().to_string();
        assert!(e.contains("stage3.seeds") && e.contains("disjoint"), "{e}");
        let e = load("[stage3]\nobjects = [\"set10:0\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("stage3.objects"), "{e}");
        let e = load("[confirm]\nseeds = [0]\n").unwrap_err().to_string();
        assert!(e.contains("confirm.seeds"), "{e}");
        for preset in ["quick", "study", "paper"] {
            CodesignConfig::preset(preset).unwrap().check().unwrap();
        }
    }

    #[test]
    fn the_rotation_score_counts_a_drop_as_no_rotation_unless_negative() {
        let mut e = EpisodeResult::failed("cube", 0, String::new());
        e.rotation_z_rad = 1.5;
        assert_eq!(rotation_score(&e), 1.5);
        e.dropped = true;
        assert_eq!(rotation_score(&e), 0.0);
        e.rotation_z_rad = -0.4;
        assert_eq!(rotation_score(&e), -0.4);
    }

    #[test]
    fn the_papers_hand_is_the_evaluators_hand_with_the_papers_three_values() {
        let d = paper_best(&Design::baseline());
        let diff = d.differences();
        assert_eq!(diff.get("tip_friction"), Some(&0.70));
        assert_eq!(diff.get("tip_solref_timeconst"), Some(&0.075));
        assert_eq!(diff.get("tip_length_scale.ff"), Some(&2.1));
    }
}
