//! The codesign run's config: what `config.toml` in a run directory holds, the presets it starts from, and
//! how a user's TOML file merges over them.
//!
//! It lives with the run, not with the pipeline, so that whoever reads a run (the report, `dexco report DIR`)
//! depends on the config's type and not on the orchestration that wrote it.

use crate::control::dial::DialConfig;
use crate::control::mppi::MppiConfig;
use crate::control::spline::Interpolation;
use crate::design::Param;
use crate::run::race::RaceRule;
use crate::task::TaskConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

mod fit;
mod values;
pub use values::{Count, CountError, EmptyList, NonEmpty, ObjectName};

/// One search stage's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageConfig {
    /// Stage 1: the parameters searched one at a time. Stage 2: those it searches besides the active ones
    /// (stage 1's verdict), so that a known hand's parameters stay searched (the `morphology` preset's paper's
    /// levers, around the paper's hand as stage 2's first point).
    #[serde(default)]
    pub params: Vec<Param>,
    /// Evaluations per search (per parameter in stage 1).
    pub samples: Count<1, 100_000>,
    /// Random starts before expected improvement takes over (in stage 2 the first of them is the warm start at
    /// stage 1's choices).
    pub random_starts: Count<1, 100_000>,
    /// Objects each design is evaluated on. The stage's (object, seed) pairs are `objects` × `seeds`: every
    /// design of the stage and its baseline run on the same pairs (common random numbers).
    pub objects: NonEmpty<ObjectName>,
    /// Controller seeds each design is evaluated with (one episode per object and seed).
    pub seeds: NonEmpty<u64>,
    /// Episode length (control steps).
    pub steps: Count<1, 1_000_000>,
    pub mppi: MppiConfig,
}

/// The damping × friction grid (the paper's Fig. 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridConfig {
    /// Points per axis (0 skips the grid).
    pub points: Count<0, 100>,
}

/// The per-finger fingertip-length sweep (the paper's Fig. 4): each finger's `tip_length_scale.<finger>` at
/// each of `values`, everything else at the baseline, on stage 1's pairs and settings.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingertipsConfig {
    /// The length scales (0.5–2.5) every finger is evaluated at; empty skips the sweep. The baseline (1) is
    /// stage 1's baseline row, on the same pairs.
    #[serde(default)]
    pub values: Vec<f64>,
}

impl FingertipsConfig {
    /// No sweep.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}

/// Confirmation: fresh (object, seed) pairs, never used by a search, on which each stage-1 pick and the
/// candidates for the best design race the baseline ([`crate::run::race`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfirmConfig {
    /// Objects of the confirmation pairs (the friction parameters use `friction_objects` with these seeds).
    pub objects: NonEmpty<ObjectName>,
    /// Seeds of the confirmation pairs: disjoint from every search seed. The race's pairs run seed by seed,
    /// every object with the first seed first ([`race_pairs`]).
    pub seeds: NonEmpty<u64>,
    /// Stage-2 designs (best posterior means) that race for the best (1–1000, checked as the config is read).
    pub top: Count<1, 1000>,
    /// How candidates race the incumbent on the confirmation pairs.
    #[serde(default)]
    pub race: crate::run::race::RaceRule,
}

/// The pairs a race runs on, in order: every object with the first seed, then with the second, …
pub fn race_pairs(objects: &[ObjectName], seeds: &[u64]) -> Vec<(ObjectName, u64)> {
    seeds
        .iter()
        .flat_map(|s| objects.iter().map(move |o| (o.clone(), *s)))
        .collect()
}

/// Stage 3's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FinalConfig {
    /// Held-out objects, disjoint from every search and confirmation object.
    pub objects: NonEmpty<ObjectName>,
    /// Held-out seeds, disjoint from every search and confirmation seed.
    pub seeds: NonEmpty<u64>,
    /// Episode length (control steps).
    pub steps: Count<1, 1_000_000>,
    pub dial: DialConfig,
    pub mppi: MppiConfig,
    /// Also test the paper's reported best hand (a reference row).
    #[serde(default = "yes")]
    pub paper_reference: bool,
    /// DIAL-MPC runs on the first this many held-out pairs only (0: all): at its reference scale one episode
    /// takes minutes, so its check is smaller than MPPI's.
    #[serde(default)]
    pub dial_pairs: usize,
    /// Run the DIAL-MPC check at all (`false`: stage 3 is MPPI's alone). Left out of the TOML when true, so that
    /// the pinned config of a run made before the switch existed still matches and resumes.
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub dial_check: bool,
    /// The DIAL-MPC check also runs the paper's hand and the search's own best (not only the best hand and the
    /// baseline), so that "not worse than the paper's hand under DIAL-MPC" is measured. Left out of the TOML when
    /// false, so that earlier runs' pinned configs still match.
    #[serde(default, skip_serializing_if = "is_false")]
    pub dial_against_paper: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn yes() -> bool {
    true
}

fn is_true(b: &bool) -> bool {
    *b
}

/// Rollout threads, or designs evaluated at once.
pub type Threads = Count<1, 256>;

/// All cores, up to [`Threads`]' limit.
fn cores() -> Threads {
    Count::saturating(
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
    )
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
    pub evaluator: crate::settings::Preset,
    /// What the searches maximise: `rotation` (the rotation score, rad) or `return`. Both are stored.
    pub objective: Objective,
    /// δ: the relative improvement (of |baseline|, confirmed on fresh pairs) that makes a parameter active.
    pub delta: f64,
    /// Rollout threads in all (1–256; default: all cores, at most 256). Not part of the pinned config: results
    /// do not depend on it, so a run resumes on a machine with another core count.
    #[serde(default = "cores")]
    pub threads: Threads,
    /// Designs evaluated at once in stage 1 (each with threads / parallel_designs rollout threads; 1–256, default
    /// as `threads`); not pinned.
    #[serde(default = "cores")]
    pub parallel_designs: Threads,
    /// Seed of the searches' random starts.
    pub seed: u64,
    /// Objects of the friction study (tip_friction and link_friction are searched over these).
    pub friction_objects: NonEmpty<ObjectName>,
    pub reward: TaskConfig,
    pub stage1: StageConfig,
    pub stage2: StageConfig,
    pub confirm: ConfirmConfig,
    pub grid: GridConfig,
    /// Absent (no sweep) in a config written before the sweep existed; left out of the TOML when empty, so
    /// that such a run's pinned config still matches and resumes.
    #[serde(default, skip_serializing_if = "FingertipsConfig::is_empty")]
    pub fingertips: FingertipsConfig,
    pub stage3: FinalConfig,
    /// A design of the user's (`--start FILE`): its differences from the baseline. It races for the best beside
    /// the baseline and the paper's hand.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub start: std::collections::BTreeMap<String, f64>,
    /// The hand, as an MJCF file with its mapping beside it (`FILE.toml`); absent for the built-in Allegro hand.
    /// In a config file, a relative path is relative to the file's directory; `--hand` is relative to where
    /// dexco runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand: Option<std::path::PathBuf>,
    /// The hand's mapping, when it is not `FILE.toml` beside `hand` (relative like `hand`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand_map: Option<std::path::PathBuf>,
}

/// Why a codesign config cannot be used: one line naming the file or key and the problem.
#[derive(Debug, thiserror::Error)]
#[error("config {}", crate::design::printable(.0))]
pub struct ConfigError(pub String);

/// Why a parsed codesign config cannot run: the key and the problem (what [`CodesignConfig::check`] finds).
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// A controller or reward setting out of its range.
    #[error(transparent)]
    Setting(#[from] crate::settings::SettingError),
    /// A race rule that cannot race.
    #[error(transparent)]
    Race(#[from] crate::run::race::RaceRuleError),
    #[error("'{key}' = {value} is out of range [{lo}, {hi}]")]
    OutOfRange {
        key: String,
        value: f64,
        lo: f64,
        hi: f64,
    },
    #[error("'fingertips.values': {0} is out of range [0.5, 2.5]")]
    FingertipLength(f64),
    /// The race's last look needs more confirmation pairs than `key` × `confirm.seeds` give.
    #[error(
        "'confirm.race.looks' reaches {looks} pairs, but {key} × confirm.seeds give {pairs}: add seeds"
    )]
    TooFewPairs {
        looks: usize,
        key: &'static str,
        pairs: usize,
    },
    /// The `--start` design is not a valid design.
    #[error("'start': {0}")]
    Start(crate::design::DesignError),
    #[error("confirm.seeds: seed {0} is also a search seed; confirmation pairs must be fresh")]
    ConfirmSeed(u64),
    #[error(
        "stage3.seeds: seed {0} is also a search or confirmation seed; held-out pairs must be disjoint"
    )]
    HeldOutSeed(u64),
    #[error(
        "stage3.objects: '{0}' is also a search or confirmation object; held-out objects must be disjoint"
    )]
    HeldOutObject(String),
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

/// The `study` preset's one score: every stage (search, confirmation race, stage 3) runs 200-step (4 s) episodes
/// with the same MPPI, so that the search maximises what the verdict judges. An earlier study searched on 3 s
/// at 16 samples × 40 steps and judged 4 s at 20 × 60, and both of its baseline drops in stage 3 came after
/// 3 s. 16 × 40 rather than 20 × 60 keeps the study's hour: the number of samples mattered little to rotation
/// in the prototype's measurements (K 10–64: 1.3–1.6 rad).
const STUDY_STEPS: usize = 200;

/// The `morphology` preset's stage-1 episode length (2 s): the screening of twenty parameters.
const MORPHOLOGY_SCREEN_STEPS: usize = 100;

/// The presets, as `--preset` takes them.
pub const PRESETS: [&str; 4] = ["quick", "study", "paper", "morphology"];

/// The morphology families the `morphology` preset searches on the built-in hand (beside the paper's levers):
/// each finger's proximal and medial lengths, the finger count, the outer fingers' splay, the thumb's base and opposition, the
/// palm's size and the fingertips' radius. The other fingers' base places are left out: their bases sit on the
/// palm's edge, next to each other, so moving one mostly moves it into its neighbour.
pub fn morphology_search_params() -> Vec<Param> {
    use crate::design::{FingerName, Segment};
    let f = FingerName::new;
    let mut v: Vec<Param> = ["ff", "mf", "rf", "th"]
        .into_iter()
        .flat_map(|n| Segment::ALL.map(|s| Param::LinkLength(f(n), s)))
        .collect();
    v.extend([
        Param::FingerCount,
        Param::FingerYaw(f("ff")),
        Param::FingerYaw(f("rf")),
        Param::FingerBaseAlong(f("th")),
        Param::FingerBaseAcross(f("th")),
        Param::ThumbOpposition,
        Param::PalmLengthScale,
        Param::PalmWidthScale,
        Param::TipRadiusScale,
    ]);
    v
}

/// The `morphology` preset: the `study` preset's stages over the hand's shape and the paper's levers, screened
/// by stage 1 on 4 samples × three search pairs of 2 s episodes, stage 2 over the active ones, races of at most
/// 16 pairs, and a verdict on 100 held-out pairs (every heldout10 object with seeds 6000–6009, fixed before any
/// morphology run) that detects about 0.25 rad at 80 % power at the studies' paired sd of 0.8–0.9 rad.
///
/// Stage 1 screens 20 parameters where the study screens four, so its episodes and races are shorter than the
/// study's: at the study's 4 s episodes and looks up to 32 pairs a budget pilot spent 14 minutes on three of
/// the twenty. 2 s episodes carried at least as much information per CPU-second as 4 s ones in
/// `dexco bench --info-per-cpu`, and a screening race needs only to rank its pick against the baseline.
fn morphology_preset(study: CodesignConfig) -> CodesignConfig {
    // The paper's hand's levers.
    let levers = vec![
        Param::TipFriction,
        Param::TipLengthScaleAll,
        Param::TipSolrefTimeconst,
    ];
    let mut params = levers.clone();
    params.extend(morphology_search_params());
    let search_objects = names("set10", 0..3);
    let mut cfg = study;
    cfg.preset = "morphology".into();
    // Stage 2 keeps the paper's levers among its dimensions whatever stage 1 finds, so that the paper's hand is
    // one of its points and the shape is searched around it.
    cfg.stage2.params = levers;
    cfg.stage1.params = params;
    cfg.stage1.samples = Count::of(4);
    cfg.stage1.random_starts = Count::of(2);
    cfg.stage1.objects = search_objects.clone();
    cfg.stage1.steps = Count::of(MORPHOLOGY_SCREEN_STEPS);
    cfg.stage2.objects = search_objects;
    cfg.stage2.samples = Count::of(24);
    cfg.confirm.race.looks = vec![8, 16];
    cfg.stage3.seeds = NonEmpty::of((6000..6010).collect());
    // Every held-out object once: four hands under DIAL-MPC at ~100 s an episode.
    cfg.stage3.dial_pairs = 10;
    cfg.stage3.dial_against_paper = true;
    cfg
}

fn study_mppi() -> MppiConfig {
    mppi(16, 40, 6)
}

/// Members `range` of object set `set`.
fn names(set: &str, range: std::ops::Range<usize>) -> NonEmpty<ObjectName> {
    NonEmpty::of(
        range
            .map(|i| ObjectName::of(&format!("{set}:{i}")))
            .collect(),
    )
}

/// Members `members` of `set10`.
fn set10(members: &[usize]) -> NonEmpty<ObjectName> {
    NonEmpty::of(
        members
            .iter()
            .map(|i| ObjectName::of(&format!("set10:{i}")))
            .collect(),
    )
}

/// A search stage over `objects` × `seeds`.
fn stage(
    params: Vec<Param>,
    (samples, random_starts): (usize, usize),
    objects: NonEmpty<ObjectName>,
    seeds: Vec<u64>,
    steps: usize,
    mppi: MppiConfig,
) -> StageConfig {
    StageConfig {
        params,
        samples: Count::of(samples),
        random_starts: Count::of(random_starts),
        objects,
        seeds: NonEmpty::of(seeds),
        steps: Count::of(steps),
        mppi,
    }
}

impl CodesignConfig {
    /// A preset: `paper` (the paper's budgets), `study` (a co-design whose verdict is meant to hold, ≤ 60 min
    /// on two cores without DIAL-MPC) or `quick` (every stage, small, in minutes).
    ///
    /// Pairs: searches use set10 members of all three shapes (cube, cylinder, prism: set10:0, :1, :2) with
    /// seeds 0, 1, …; confirmations use set10 members with fresh seeds from 500; stage 3 uses heldout10 objects
    /// with seeds from 1000 (`study`: 4000–4003), disjoint from both.
    pub fn preset(name: &str) -> Result<CodesignConfig, ConfigError> {
        let threads = cores();
        let all = Param::all();
        let search_objects = names("set10", 0..3);
        match name {
            "paper" => Ok(CodesignConfig {
                preset: name.into(),
                evaluator: crate::settings::Preset::Default,
                objective: Objective::Rotation,
                delta: 0.1,
                threads,
                parallel_designs: Count::of(1),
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
                // Every set10 member with fresh seeds: the race's object-level test needs 7 objects at each look.
                confirm: ConfirmConfig {
                    objects: names("set10", 0..10),
                    seeds: NonEmpty::of((500..506).collect()),
                    top: Count::of(3),
                    race: RaceRule::default(),
                },
                grid: GridConfig {
                    points: Count::of(8),
                },
                // Stage 1 searches every tip_length_scale.<finger> already (Fig. 4 reads those searches).
                fingertips: FingertipsConfig::default(),
                stage3: FinalConfig {
                    objects: names("heldout10", 0..10),
                    seeds: NonEmpty::of(vec![1000, 1001, 1002]),
                    steps: Count::of(200),
                    dial: DialConfig::default(),
                    mppi: mppi(20, 60, 6),
                    paper_reference: true,
                    dial_pairs: 0,
                    dial_check: true,
                    dial_against_paper: false,
                },
                start: Default::default(),
                hand: None,
                hand_map: None,
            }),
            "study" => Ok(CodesignConfig {
                preset: name.into(),
                evaluator: crate::settings::Preset::Default,
                objective: Objective::Rotation,
                delta: 0.1,
                threads,
                parallel_designs: threads,
                seed: 0,
                // Eight objects: the fewest on which a race of up to four looks (0.05/4 each) can accept a
                // friction pick on the objects' means (2/2⁸ < 0.0125).
                friction_objects: names("set10", 0..8),
                reward: TaskConfig::default(),
                // The levers the paper and the quick runs point at; 4 pairs per design (3 shapes).
                stage1: stage(
                    vec![
                        Param::TipFriction,
                        Param::TipLengthScaleAll,
                        Param::TipSolrefTimeconst,
                        Param::JointDamping,
                    ],
                    (6, 3),
                    names("set10", 0..4),
                    vec![0],
                    STUDY_STEPS,
                    study_mppi(),
                ),
                stage2: stage(
                    vec![],
                    (16, 5),
                    names("set10", 0..4),
                    vec![0],
                    STUDY_STEPS,
                    study_mppi(),
                ),
                // Pairs for races of up to 32 on the confirmation objects and on the friction objects. Every
                // set10 member (with fresh seeds): the race's test is on the objects' means, and looks at 8, 16
                // and 32 pairs (0.05/3 each) need 7 objects.
                confirm: ConfirmConfig {
                    objects: names("set10", 0..10),
                    seeds: NonEmpty::of((500..511).collect()),
                    top: Count::of(3),
                    race: RaceRule::default(),
                },
                grid: GridConfig {
                    points: Count::of(0),
                },
                fingertips: FingertipsConfig::default(),
                stage3: FinalConfig {
                    objects: names("heldout10", 0..10),
                    // 40 pairs: at the rotation differences' SD of ~0.47 rad, an interval of ≈ ±0.15 (20 pairs
                    // give ±0.21). Seeds whose verdicts no earlier study saw (docs/codesign-study.md).
                    seeds: NonEmpty::of(vec![4000, 4001, 4002, 4003]),
                    steps: Count::of(STUDY_STEPS),
                    // DIAL-MPC at its default on 20 pairs: every held-out object with seeds 4000 and 4001.
                    dial: DialConfig::default(),
                    mppi: study_mppi(),
                    paper_reference: true,
                    dial_pairs: 20,
                    dial_check: true,
                    dial_against_paper: false,
                },
                start: Default::default(),
                hand: None,
                hand_map: None,
            }),
            "quick" => Ok(CodesignConfig {
                preset: name.into(),
                evaluator: crate::settings::Preset::Default,
                objective: Objective::Rotation,
                delta: 0.1,
                threads,
                parallel_designs: threads,
                seed: 0,
                // Six objects: a race's single look at 5 % can accept on six objects' means (2/64).
                friction_objects: names("set10", 0..6),
                reward: TaskConfig::default(),
                stage1: stage(
                    vec![
                        Param::JointDamping,
                        Param::Kp,
                        Param::TipFriction,
                        Param::TipSolrefTimeconst,
                        Param::MassScale,
                        Param::TipLengthScaleAll,
                    ],
                    (5, 2),
                    set10(&[0, 1]),
                    vec![0],
                    100,
                    mppi(10, 20, 4),
                ),
                stage2: stage(
                    vec![],
                    (12, 4),
                    set10(&[0, 2]),
                    vec![0],
                    100,
                    mppi(10, 20, 4),
                ),
                // A short race: one look at 6 pairs on six objects (all six better: Wilcoxon p 1/32 < 0.05; a
                // look at fewer objects could not accept).
                confirm: ConfirmConfig {
                    objects: names("set10", 3..9),
                    seeds: NonEmpty::of(vec![500]),
                    top: Count::of(2),
                    race: RaceRule {
                        looks: vec![6],
                        min_accept: 6,
                        ..RaceRule::default()
                    },
                },
                grid: GridConfig {
                    points: Count::of(4),
                },
                // Fig. 4 with the baseline's 1: four lengths per finger, 12 evaluations on stage 1's pairs.
                fingertips: FingertipsConfig {
                    values: vec![0.6, 1.6, 2.4],
                },
                stage3: FinalConfig {
                    objects: names("heldout10", 0..3),
                    seeds: NonEmpty::of(vec![1000]),
                    steps: Count::of(100),
                    dial: DialConfig {
                        samples: 128,
                        ..DialConfig::default()
                    },
                    mppi: mppi(10, 20, 4),
                    paper_reference: true,
                    dial_pairs: 2,
                    dial_check: true,
                    dial_against_paper: false,
                },
                start: Default::default(),
                hand: None,
                hand_map: None,
            }),
            "morphology" => CodesignConfig::preset("study").map(morphology_preset),
            other => Err(ConfigError(format!(
                "preset '{}': choose {}",
                crate::design::printable(other),
                PRESETS.join(", ")
            ))),
        }
    }

    /// The preset with a user's TOML file merged over it (tables merge key by key; unknown keys are errors).
    /// `evaluator = "paper"` brings the paper's reward with the reference hand; `[reward]` keys still override.
    pub fn load(preset: &str, file: Option<&Path>) -> Result<CodesignConfig, ConfigError> {
        let Some(path) = file else {
            return CodesignConfig::preset(preset);
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("{}: {e}", path.display())))?;
        let mut cfg = CodesignConfig::from_toml_over(preset, &text, &path.display().to_string())?;
        // A hand named in a config file is found beside the file, wherever dexco runs.
        let beside = |file: std::path::PathBuf| {
            let dir = path
                .parent()
                .filter(|d| file.is_relative() && !d.as_os_str().is_empty());
            dir.map_or(file.clone(), |d| d.join(&file))
        };
        cfg.hand = cfg.hand.take().map(beside);
        cfg.hand_map = cfg.hand_map.take().map(beside);
        if cfg.hand_map.is_some() && cfg.hand.is_none() {
            return Err(ConfigError(format!(
                "{}: hand_map: names the mapping of a hand file, but the config has no hand",
                path.display()
            )));
        }
        Ok(cfg)
    }

    /// The config's hand: its hand file with the mapping, or the built-in hand.
    pub fn load_hand(
        &self,
    ) -> Result<std::sync::Arc<crate::hands::HandSpec>, crate::hands::HandError> {
        crate::hands::load(self.hand.as_deref(), self.hand_map.as_deref())
    }

    /// The preset with TOML `text` merged over it; `source` names the text in errors (a file's path).
    pub fn from_toml_over(
        preset: &str,
        text: &str,
        source: &str,
    ) -> Result<CodesignConfig, ConfigError> {
        let mut base = CodesignConfig::preset(preset)?;
        let path = std::path::Path::new(source);
        let user: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            ConfigError(format!(
                "{}: not valid TOML: {}",
                path.display(),
                e.message().lines().next().unwrap_or("")
            ))
        })?;
        if let Some(v) = user.get("evaluator") {
            let evaluator: crate::settings::Preset =
                v.clone().try_into().map_err(|e: toml::de::Error| {
                    ConfigError(format!(
                        "{}: 'evaluator': {}",
                        path.display(),
                        e.message().trim()
                    ))
                })?;
            base.evaluator = evaluator;
            base.reward = evaluator.settings().reward;
        }
        let mut merged = toml::Table::try_from(&base).map_err(|e| ConfigError(e.to_string()))?;
        merge(&mut merged, user);
        // serde_path_to_error names the key a wrong type or value sits at (`stage1.samples: invalid value …`).
        let cfg: CodesignConfig = serde_path_to_error::deserialize(toml::Value::Table(merged))
            .map_err(|e: serde_path_to_error::Error<toml::de::Error>| {
                let at = e.path().to_string();
                let problem = e.into_inner().message().trim().to_string();
                ConfigError(if at.is_empty() || at == "." {
                    format!("{}: {problem}", path.display())
                } else {
                    format!("{}: '{at}': {problem}", path.display())
                })
            })?;
        cfg.check()
            .map_err(|e| ConfigError(format!("{}: {e}", path.display())))?;
        Ok(cfg)
    }

    /// What the types of the config's values cannot say, checked once it is read. Counts, non-empty lists,
    /// stage-1 parameters and object names are checked as they are deserialised ([`Count`], [`NonEmpty`],
    /// [`Param`], [`ObjectName`]); left here are the rules that span keys (stage 3's pairs held out: its
    /// objects and seeds disjoint from every search's and confirmation's, and the confirmation seeds from the
    /// search seeds; the race's last look against the pairs there are; the `start` design), the fingertip
    /// lengths and `delta`, and the MPPI, DIAL-MPC, reward and race settings, whose ranges are shared with
    /// `--set` and the race ([`crate::settings`], [`RaceRule::check`]).
    pub fn check(&self) -> Result<(), CheckError> {
        for (name, s) in [("stage1", &self.stage1), ("stage2", &self.stage2)] {
            crate::settings::check_mppi(&s.mppi, &format!("{name}.mppi"))?;
        }
        let lengths = self.fingertips.values.len();
        if lengths > 100 {
            return Err(CheckError::OutOfRange {
                key: "fingertips.values".into(),
                value: lengths as f64,
                lo: 0.0,
                hi: 100.0,
            });
        }
        let finger = Param::TipLengthScaleAll;
        for v in &self.fingertips.values {
            finger
                .check(*v)
                .map_err(|_| CheckError::FingertipLength(*v))?;
        }
        crate::settings::check_mppi(&self.stage3.mppi, "stage3.mppi")?;
        crate::settings::check_dial(&self.stage3.dial, "stage3.dial")?;
        crate::settings::check_reward(&self.reward, "reward")?;
        self.confirm.race.check("confirm.race")?;
        // Every look can accept on the objects its race runs on: the confirmation objects, and the friction
        // objects when stage 1 confirms a friction parameter there.
        let friction = self
            .stage1
            .params
            .iter()
            .any(|p| crate::run::is_friction(*p));
        for (key, objects, used) in [
            ("confirm.objects", &self.confirm.objects, true),
            ("friction_objects", &self.friction_objects, friction),
        ] {
            if used {
                self.confirm
                    .race
                    .check_reachable("confirm.race", key, objects.len())?;
            }
        }
        for (key, objects) in [
            ("confirm.objects", &self.confirm.objects),
            ("friction_objects", &self.friction_objects),
        ] {
            let pairs = objects.len() * self.confirm.seeds.len();
            if pairs < self.confirm.race.max_pairs() {
                return Err(CheckError::TooFewPairs {
                    looks: self.confirm.race.max_pairs(),
                    key,
                    pairs,
                });
            }
        }
        // Each value of the start design in its range (whether the hand has its joint or finger is the hand's
        // to say, when the run loads it).
        for (name, &value) in &self.start {
            Param::parse(name)
                .and_then(|p| p.check(value))
                .map_err(CheckError::Start)?;
        }
        let search_seeds: Vec<u64> = self
            .stage1
            .seeds
            .iter()
            .chain(&self.stage2.seeds)
            .copied()
            .collect();
        if let Some(s) = self.confirm.seeds.iter().find(|s| search_seeds.contains(s)) {
            return Err(CheckError::ConfirmSeed(*s));
        }
        if let Some(s) = self
            .stage3
            .seeds
            .iter()
            .find(|s| search_seeds.contains(s) || self.confirm.seeds.contains(s))
        {
            return Err(CheckError::HeldOutSeed(*s));
        }
        let seen: Vec<&ObjectName> = self
            .stage1
            .objects
            .iter()
            .chain(&self.stage2.objects)
            .chain(&self.friction_objects)
            .chain(&self.confirm.objects)
            .collect();
        if let Some(o) = self.stage3.objects.iter().find(|o| seen.contains(o)) {
            return Err(CheckError::HeldOutObject(o.to_string()));
        }
        if !(0.0..=10.0).contains(&self.delta) {
            return Err(CheckError::OutOfRange {
                key: "delta".into(),
                value: self.delta,
                lo: 0.0,
                hi: 10.0,
            });
        }
        Ok(())
    }

    /// The config as TOML (what `config.toml` holds).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The config the run store pins: everything that decides the results, i.e. the config without `threads`
    /// and `parallel_designs` (results are the same whatever the thread count), so that a run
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

pub use crate::protocol::Objective;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::Store;

    fn load(text: &str) -> Result<CodesignConfig, ConfigError> {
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
    fn the_dial_check_can_be_switched_off_and_a_config_without_the_switch_still_pins_the_same() {
        let on = load("").unwrap();
        assert!(on.stage3.dial_check);
        // The committed study was pinned before the switch existed: its TOML has no such key.
        assert!(!on.pinned_toml().contains("dial_check"));
        let off = load("[stage3]\ndial_check = false\n").unwrap();
        assert!(!off.stage3.dial_check);
        assert_ne!(off.pinned_toml(), on.pinned_toml());
        let back: CodesignConfig = toml::from_str(&off.pinned_toml()).unwrap();
        assert!(!back.stage3.dial_check);
    }

    #[test]
    fn quick_and_study_score_every_stage_alike() {
        // The paper preset follows the paper's Algorithm 1 (stage 1 at K 30 / H 40, stage 2 at K 20 / H 60).
        for preset in ["quick", "study"] {
            let c = CodesignConfig::preset(preset).unwrap();
            for (steps, mppi) in [
                (c.stage2.steps, &c.stage2.mppi),
                (c.stage3.steps, &c.stage3.mppi),
            ] {
                assert_eq!((steps, mppi), (c.stage1.steps, &c.stage1.mppi), "{preset}");
            }
        }
        assert_eq!(
            CodesignConfig::preset("study").unwrap().stage1.steps.get(),
            200
        );
    }

    #[test]
    fn a_count_out_of_range_is_refused_as_the_config_is_read() {
        let e = load("[confirm]\ntop = 0\n").unwrap_err().to_string();
        assert!(
            e.ends_with("'confirm.top': 0 is out of range [1, 1000]"),
            "{e}"
        );
        assert!(load("[confirm]\ntop = 1001\n").is_err());
        assert_eq!(
            load("[confirm]\ntop = 1000\n").unwrap().confirm.top.get(),
            1000
        );
        assert!(Count::<1, 1000>::try_from(0).is_err());
        // Every count, list and name is read into its type: the error is one line naming the key.
        for (text, end) in [
            (
                "[stage1]\nsamples = 0\n",
                "'stage1.samples': 0 is out of range [1, 100000]",
            ),
            (
                "[stage3]\nsteps = 1000001\n",
                "'stage3.steps': 1000001 is out of range [1, 1000000]",
            ),
            ("threads = 257\n", "'threads': 257 is out of range [1, 256]"),
            (
                "[confirm]\nseeds = []\n",
                "'confirm.seeds': must not be empty",
            ),
            (
                "[stage3]\nobjects = []\n",
                "'stage3.objects': must not be empty",
            ),
        ] {
            let e = load(text).unwrap_err().to_string();
            assert!(e.ends_with(end) && !e.contains('\n'), "{text}: {e}");
        }
        let e = load("[stage1]\nparams = [\"kp\", \"kq\"]\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("'stage1.params[1]': unknown design parameter 'kq'"),
            "{e}"
        );
        let e = load("[stage2]\nobjects = [\"set10:1\", \"ball\"]\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("'stage2.objects[1]': unknown object 'ball'"),
            "{e}"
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
        for preset in PRESETS {
            CodesignConfig::preset(preset).unwrap().check().unwrap();
        }
    }

    /// The pinned text of each preset and of the committed long study's file over `study`, as written before the
    /// config's values became types: a stored run compares it on resume, so it must not change by a byte.
    #[test]
    fn the_pinned_config_text_is_what_it_was() {
        let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/config");
        let fixture = |name: &str| std::fs::read_to_string(fixtures.join(name)).unwrap();
        for preset in PRESETS {
            let cfg = CodesignConfig::preset(preset).unwrap();
            assert_eq!(
                cfg.pinned_toml(),
                fixture(&format!("{preset}.pinned.toml")),
                "{preset}"
            );
        }
        let user = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/study-long/study-long.toml");
        let cfg = CodesignConfig::load("study", Some(&user)).unwrap();
        assert_eq!(cfg.pinned_toml(), fixture("study-long.pinned.toml"));
        // It sets threads and parallel_designs, so the whole config.toml is fixed too.
        assert_eq!(cfg.to_toml(), fixture("study-long.toml"));
    }

    /// The configs the committed runs pinned read back and pin to the same text (not the stale run
    /// `results/study-2026-12-15`: keys added since it was made fill in with their defaults).
    #[test]
    fn the_committed_runs_pinned_configs_read_back_to_the_same_text() {
        for run in ["study", "study-long", "study-return"] {
            let dir = tempfile::tempdir().unwrap();
            std::fs::copy(
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("results")
                    .join(run)
                    .join("runs.sqlite"),
                dir.path().join("runs.sqlite"),
            )
            .unwrap();
            let pinned = Store::open(dir.path()).unwrap().config().unwrap().unwrap();
            let cfg: CodesignConfig = toml::from_str(&pinned).unwrap();
            assert_eq!(cfg.pinned_toml(), pinned, "{run}");
        }
    }
}
