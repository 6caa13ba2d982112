//! `dexco bench --search-strategies DIR`: which way of searching the hand's shape finds the better hand at the
//! same budget — Bayesian optimisation with the finger count relaxed and rounded (what stage 2 does), uniform
//! random search, or one Bayesian optimisation per finger count.
//!
//! The problem is the `morphology` preset's stage 2 as its committed run searched it: the finger count, the
//! thumb's opposition, the palm's width and the paper's three levers, around the baseline, scored on set10's
//! three search shapes with one seed, under the preset's stage-2 MPPI. Episodes are 2 s (the screening length:
//! as informative per CPU-second as 4 s). Each arm spends [`BUDGET`] evaluations, proposing one point at a time
//! (a function of the seed alone); the per-count arm spends a third of it on each count.
//!
//! Each arm's pick is its evaluated design with the highest posterior mean (a GP over all its points in the
//! common space, as the pipeline ranks a search), and the picks are judged on held-out pairs no search saw
//! (every heldout10 object with seeds [`JUDGE_SEEDS`]), beside the baseline and the paper's hand. A repeat is
//! one search seed (and one search-pair seed) for every arm; the arms' differences are paired by repeat, with a
//! t interval over the repeats.
//!
//! Every evaluation is appended to `DIR/evaluations.jsonl` and every judged hand to `DIR/judged.jsonl` as it
//! finishes, so a killed run resumes where it stopped (the searches replay their stored steps); the table goes
//! to `DIR/table.md` and standard output. Arms that propose a design another arm of the same repeat has already
//! evaluated (the random starts of the two full-space arms coincide) reuse that evaluation.

use crate::bayesopt::{self, Dimension, Draw};
use crate::design::{Design, Param};
use crate::evaluation::{Job, Unobserved};
use crate::hands::HandSpec;
use crate::run::config::{CodesignConfig, Objective};
use crate::settings::{ControllerKind, Settings};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::sync::Arc;

/// Evaluations each arm spends per repeat: the committed morphology run's stage-2 budget.
pub const BUDGET: usize = 24;

/// Repeats of the committed measurement.
pub const REPEATS: usize = 4;

/// The finger counts the per-count arm searches one by one (the family's whole range).
pub const COUNTS: [f64; 3] = [3.0, 4.0, 5.0];

/// Random starts before expected improvement (the preset's stage 2).
const RANDOM_STARTS: usize = 5;

/// Control steps of every episode (2 s).
pub const STEPS: usize = 100;

/// The search pairs' objects (the preset's stage-2 objects); their seed is [`SEARCH_SEED`] + the repeat.
const SEARCH_OBJECTS: [&str; 3] = ["set10:0", "set10:1", "set10:2"];

/// The first repeat's search-pair seed, disjoint from every preset's search, confirmation and held-out seed.
pub const SEARCH_SEED: u64 = 8100;

/// The judged pairs' seeds, with every heldout10 object: the same 20 pairs for every hand and repeat.
pub const JUDGE_SEEDS: [u64; 2] = [8200, 8201];

/// What one measurement runs: its repeats, each arm's budget, the episodes' length and the judged pairs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    pub repeats: usize,
    pub budget: usize,
    pub steps: usize,
    pub judge_objects: Vec<String>,
    pub judge_seeds: Vec<u64>,
}

impl Plan {
    /// The measurement as committed: [`REPEATS`] repeats of [`BUDGET`] evaluations, 2 s episodes, judged on
    /// every heldout10 object with [`JUDGE_SEEDS`].
    pub fn committed() -> Plan {
        Plan {
            repeats: REPEATS,
            budget: BUDGET,
            steps: STEPS,
            judge_objects: (0..10).map(|i| format!("heldout10:{i}")).collect(),
            judge_seeds: JUDGE_SEEDS.to_vec(),
        }
    }

    fn judge_pairs(&self) -> usize {
        self.judge_objects.len() * self.judge_seeds.len()
    }
}

/// How one arm searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arm {
    /// Expected improvement over the whole space, the finger count relaxed to an interval and rounded.
    BoRounded,
    /// Uniform random points over the whole space (the finger count rounded alike).
    Random,
    /// One expected-improvement search per finger count over the continuous dimensions, a third of the budget
    /// each.
    BoPerCount,
}

impl Arm {
    /// Every arm, in the table's order.
    pub const ALL: [Arm; 3] = [Arm::BoRounded, Arm::Random, Arm::BoPerCount];

    fn name(self) -> &'static str {
        match self {
            Arm::BoRounded => "bo_rounded",
            Arm::Random => "random",
            Arm::BoPerCount => "bo_per_count",
        }
    }
}

/// Why the measurement could not run.
#[derive(Debug, thiserror::Error)]
pub enum SearchBenchError {
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("{path} line {line}: {problem}")]
    Row {
        path: String,
        line: usize,
        problem: String,
    },
    #[error("{0}")]
    Design(#[from] crate::design::DesignError),
    #[error("{0}")]
    Config(#[from] crate::run::config::ConfigError),
}

/// One evaluation of a search: a line of `evaluations.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Evaluated {
    repeat: usize,
    arm: Arm,
    /// The finger count of a per-count search (none for the full-space arms).
    count: Option<f64>,
    step: usize,
    /// Normalised coordinates in the common space ([`dims`]).
    x: Vec<f64>,
    /// The design's differences from the baseline.
    design: BTreeMap<String, f64>,
    /// Mean rotation score over the search pairs (none: the design failed or diverged).
    score: Option<f64>,
    score_se: Option<f64>,
    /// Why it failed, if it did.
    error: Option<String>,
    /// CPU seconds of the evaluation (0 when reused).
    cpu_s: f64,
    /// Taken from an evaluation of the same design on the same pairs by another arm of the repeat.
    reused: bool,
}

/// One judged hand: a line of `judged.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Judged {
    /// `baseline`, `paper`, or `<arm>#<repeat>`.
    hand: String,
    design: BTreeMap<String, f64>,
    /// Rotation score per judged pair, object by object, seed by seed (a failed pair scores 0).
    scores: Vec<f64>,
    /// Judged pairs on which the hand failed or diverged.
    failed: usize,
    /// The first failure's reason, if any pair failed.
    #[serde(default)]
    error: Option<String>,
    cpu_s: f64,
}

impl Judged {
    fn mean(&self) -> f64 {
        self.scores.iter().sum::<f64>() / self.scores.len().max(1) as f64
    }
}

/// The searched space: the finger count first, then the continuous dimensions, each over its whole range.
pub fn dims() -> Vec<Dimension> {
    [
        Param::FingerCount,
        Param::ThumbOpposition,
        Param::PalmWidthScale,
        Param::TipFriction,
        Param::TipLengthScaleAll,
        Param::TipSolrefTimeconst,
    ]
    .map(Dimension::full)
    .to_vec()
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> SearchBenchError + '_ {
    move |error| SearchBenchError::Io {
        path: path.display().to_string(),
        error,
    }
}

fn read_lines<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>, SearchBenchError> {
    let text = super::read_if_present(path).map_err(io(path))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| SearchBenchError::Row {
                path: path.display().to_string(),
                line: i + 1,
                problem: e.to_string(),
            })
        })
        .collect()
}

fn append<T: Serialize>(path: &Path, row: &T) -> Result<(), SearchBenchError> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(io(path))?;
    let line = serde_json::to_string(row).expect("a bench row serialises") + "\n";
    f.write_all(line.as_bytes()).map_err(io(path))
}

/// What one evaluation returned.
struct Evaluation {
    score: Option<f64>,
    score_se: Option<f64>,
    error: Option<String>,
    cpu_s: f64,
    /// Rotation score per pair (a failed pair scores 0).
    per_pair: Vec<f64>,
    /// Pairs that failed or diverged.
    failed: usize,
}

/// What the measurement runs with: the evaluator's settings and where its rows go.
struct Bench {
    hand: Arc<HandSpec>,
    base: Design,
    settings: Settings,
    evaluations_path: std::path::PathBuf,
    judged_path: std::path::PathBuf,
    evaluations: Vec<Evaluated>,
    judged: Vec<Judged>,
    plan: Plan,
}

/// CPU seconds of this process so far.
fn cpu_now() -> f64 {
    super::info::process_cpu_s()
}

impl Bench {
    /// Evaluates `design` on `objects` × `seeds`: (score, SE, error, CPU seconds, per-pair scores with failures
    /// at 0, failures).
    fn evaluate(&self, design: &Design, objects: &[String], seeds: &[u64]) -> Evaluation {
        let cpu0 = cpu_now();
        let out = Job {
            hand: &self.hand,
            design,
            objects,
            seeds,
            controller: ControllerKind::Mppi,
            settings: &self.settings,
            objective: Objective::Rotation,
        }
        .run(&mut Unobserved);
        let per_pair: Vec<f64> = out
            .pair_values
            .iter()
            .map(|p| p.rotation.filter(|r| r.is_finite()).unwrap_or(0.0))
            .collect();
        let failed = out
            .pair_values
            .iter()
            .filter(|p| p.status != crate::store::EvalStatus::Ok)
            .count()
            + (objects.len() * seeds.len()).saturating_sub(out.pair_values.len());
        Evaluation {
            score: out.score,
            score_se: out.score_se,
            error: out.error,
            cpu_s: cpu_now() - cpu0,
            per_pair,
            failed,
        }
    }

    /// The design whose differences from the baseline are `differences`.
    fn design_of(&self, differences: &BTreeMap<String, f64>) -> Result<Design, SearchBenchError> {
        let mut d = self.base.clone();
        d.apply_assignments(differences)?;
        Ok(d)
    }

    /// One search of `arm` in `repeat` (`count`: the per-count arm's finger count), `samples` steps, resumed
    /// from the stored rows; returns its rows.
    fn search(
        &mut self,
        repeat: usize,
        arm: Arm,
        count: Option<f64>,
        samples: usize,
    ) -> Result<Vec<Evaluated>, SearchBenchError> {
        let all = dims();
        // The per-count arm searches the continuous dimensions with the count fixed.
        let searched: Vec<Dimension> = match count {
            Some(_) => all[1..].to_vec(),
            None => all.clone(),
        };
        let random_starts = if arm == Arm::Random {
            samples
        } else {
            RANDOM_STARTS.min(samples)
        };
        // Every arm of a repeat draws with the same seed, so the full-space arms share their random starts.
        let seed = repeat as u64 + count.map_or(0, |c| 1000 * c as u64);
        let draw = Draw::new(searched.len(), random_starts, seed);
        let search_seeds = [SEARCH_SEED + repeat as u64];
        let objects: Vec<String> = SEARCH_OBJECTS.iter().map(|s| s.to_string()).collect();
        let mut rows: Vec<Evaluated> = Vec::new();
        for step in 0..samples {
            let stored = self
                .evaluations
                .iter()
                .find(|r| (r.repeat, r.arm, r.count, r.step) == (repeat, arm, count, step))
                .cloned();
            let row = match stored {
                Some(r) => r,
                None => {
                    let xs: Vec<Vec<f64>> = rows.iter().map(|r| searched_x(r, count)).collect();
                    let ok: Vec<f64> = rows.iter().filter_map(|r| r.score).collect();
                    let pen = bayesopt::penalty(&ok);
                    let scores: Vec<f64> = rows.iter().map(|r| r.score.unwrap_or(pen)).collect();
                    let ses: Vec<f64> = rows
                        .iter()
                        .map(|r| r.score.and(r.score_se).unwrap_or(f64::NAN))
                        .collect();
                    let x = bayesopt::suggest(&xs, &scores, &ses, draw);
                    let mut base = self.base.clone();
                    if let Some(c) = count {
                        base.set(Param::FingerCount, c)?;
                    }
                    let design = bayesopt::design_at(&base, &searched, &x)?;
                    let x_all = crate::pipeline::coords_of(&design, &all);
                    let differences = design.differences();
                    let reused = self
                        .evaluations
                        .iter()
                        .find(|r| r.repeat == repeat && r.design == differences && !r.reused)
                        .cloned();
                    let (score, score_se, error, cpu_s, reused) = match reused {
                        Some(r) => (r.score, r.score_se, r.error, 0.0, true),
                        None => {
                            let e = self.evaluate(&design, &objects, &search_seeds);
                            (e.score, e.score_se, e.error, e.cpu_s, false)
                        }
                    };
                    let row = Evaluated {
                        repeat,
                        arm,
                        count,
                        step,
                        x: x_all,
                        design: differences,
                        score,
                        score_se,
                        error,
                        cpu_s,
                        reused,
                    };
                    append(&self.evaluations_path, &row)?;
                    self.evaluations.push(row.clone());
                    eprintln!(
                        "search-strategies: repeat {repeat} {}{} step {}/{samples}: {}{}",
                        arm.name(),
                        count.map_or(String::new(), |c| format!(" (count {c})")),
                        step + 1,
                        row.score
                            .map_or("failed".to_string(), |s| format!("{s:+.3} rad")),
                        if row.reused { " (reused)" } else { "" }
                    );
                    row
                }
            };
            rows.push(row);
        }
        Ok(rows)
    }

    /// Judges `design` as `hand`, unless it has been judged.
    fn judge(&mut self, hand: &str, design: &Design) -> Result<Judged, SearchBenchError> {
        if let Some(j) = self.judged.iter().find(|j| j.hand == hand) {
            return Ok(j.clone());
        }
        let differences = design.differences();
        let row = match self.judged.iter().find(|j| j.design == differences) {
            Some(j) => Judged {
                hand: hand.to_string(),
                cpu_s: 0.0,
                ..j.clone()
            },
            None => {
                let (objects, seeds) = (
                    self.plan.judge_objects.clone(),
                    self.plan.judge_seeds.clone(),
                );
                let e = self.evaluate(design, &objects, &seeds);
                Judged {
                    hand: hand.to_string(),
                    design: differences,
                    scores: e.per_pair,
                    failed: e.failed,
                    error: e.error,
                    cpu_s: e.cpu_s,
                }
            }
        };
        append(&self.judged_path, &row)?;
        self.judged.push(row.clone());
        eprintln!(
            "search-strategies: judged {hand}: {:+.3} rad over {} held-out pairs{}",
            row.mean(),
            row.scores.len(),
            row.error
                .as_ref()
                .map_or(String::new(), |e| format!(" ({} failed: {e})", row.failed))
        );
        Ok(row)
    }
}

/// The coordinates a search's own GP sees: all of them, or (per-count) all but the finger count.
fn searched_x(r: &Evaluated, count: Option<f64>) -> Vec<f64> {
    match count {
        Some(_) => r.x[1..].to_vec(),
        None => r.x.clone(),
    }
}

/// The row of `rows` with the highest posterior mean of a GP over all of them in the common space.
fn pick(rows: &[Evaluated]) -> Option<&Evaluated> {
    let ok: Vec<f64> = rows.iter().filter_map(|r| r.score).collect();
    let pen = bayesopt::penalty(&ok);
    let xs: Vec<Vec<f64>> = rows.iter().map(|r| r.x.clone()).collect();
    let scores: Vec<f64> = rows.iter().map(|r| r.score.unwrap_or(pen)).collect();
    let ses: Vec<f64> = rows
        .iter()
        .map(|r| r.score.and(r.score_se).unwrap_or(f64::NAN))
        .collect();
    let means = bayesopt::posterior_means(&xs, &scores, &ses);
    rows.iter()
        .zip(means)
        .filter(|(r, _)| r.score.is_some())
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(r, _)| r)
}

/// Runs what `DIR` lacks of `plan`, judges every pick, and writes and prints the table (returned too), on
/// `threads` rollout threads.
pub fn run(dir: &Path, plan: &Plan, threads: usize) -> Result<String, SearchBenchError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let cfg = CodesignConfig::preset("morphology")?;
    let settings = crate::pipeline::settings_for(&cfg, &cfg.stage2.mppi, plan.steps, threads);
    let hand = HandSpec::allegro();
    let evaluations_path = dir.join("evaluations.jsonl");
    let judged_path = dir.join("judged.jsonl");
    let mut bench = Bench {
        base: hand.baseline(),
        hand,
        settings,
        evaluations: read_lines(&evaluations_path)?,
        judged: read_lines(&judged_path)?,
        evaluations_path,
        judged_path,
        plan: plan.clone(),
    };
    write_provenance(dir, &bench)?;
    let paper = crate::pipeline::paper_best(&bench.base, &bench.hand);
    let base = bench.base.clone();
    bench.judge("baseline", &base)?;
    bench.judge("paper", &paper)?;
    let (repeats, budget) = (plan.repeats, plan.budget);
    let per_count = budget / COUNTS.len();
    let mut picks: BTreeMap<(Arm, usize), (Evaluated, Judged)> = BTreeMap::new();
    for repeat in 0..repeats {
        for arm in Arm::ALL {
            let rows = match arm {
                Arm::BoPerCount => {
                    let mut rows = Vec::new();
                    for c in COUNTS {
                        rows.extend(bench.search(repeat, arm, Some(c), per_count)?);
                    }
                    rows
                }
                _ => bench.search(repeat, arm, None, budget)?,
            };
            let Some(best) = pick(&rows).cloned() else {
                continue;
            };
            let design = bench.design_of(&best.design)?;
            let judged = bench.judge(&format!("{}#{repeat}", arm.name()), &design)?;
            picks.insert((arm, repeat), (best, judged));
        }
    }
    let table = table(&bench, &picks, repeats);
    let out = dir.join("table.md");
    std::fs::write(&out, &table).map_err(io(&out))?;
    print!("{table}");
    Ok(table)
}

/// Mean, and the half-width of its 95 % t interval.
fn mean_ci(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (m, f64::NAN);
    }
    let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let t = crate::stats::pool::t_quantile(0.975, n - 1.0);
    (m, t * sd / n.sqrt())
}

fn interval((m, h): (f64, f64)) -> String {
    if h.is_finite() {
        format!("{m:+.3} [{:+.3}, {:+.3}]", m - h, m + h)
    } else {
        format!("{m:+.3} (— one repeat: no interval)")
    }
}

/// The Markdown table: each arm's picks judged, and the arms' paired differences.
fn table(
    bench: &Bench,
    picks: &BTreeMap<(Arm, usize), (Evaluated, Judged)>,
    repeats: usize,
) -> String {
    let judged = |hand: &str| {
        bench
            .judged
            .iter()
            .find(|j| j.hand == hand)
            .map(Judged::mean)
    };
    let mut s = String::new();
    s += &format!(
        "Search strategies at {} evaluations per arm, {repeats} repeats; picks judged on {} held-out pairs \
         ({:.0} s episodes). Baseline {:+.3} rad, paper's hand {:+.3} rad on the same pairs.\n\n",
        bench.plan.budget,
        bench.plan.judge_pairs(),
        bench.plan.steps as f64 * crate::rollout::CONTROL_DT,
        judged("baseline").unwrap_or(f64::NAN),
        judged("paper").unwrap_or(f64::NAN),
    );
    s += "| arm | judged pick, mean (95 % CI over repeats) | picks' finger counts | picks' score on the search pairs, mean | CPU-s per repeat |\n|---|---|---|---|---|\n";
    for arm in Arm::ALL {
        let mine: Vec<&(Evaluated, Judged)> =
            (0..repeats).filter_map(|r| picks.get(&(arm, r))).collect();
        if mine.is_empty() {
            continue;
        }
        let scores: Vec<f64> = mine.iter().map(|(_, j)| j.mean()).collect();
        let counts: Vec<String> = mine
            .iter()
            .map(|(e, _)| {
                let count = e.design.get(&Param::FingerCount.name()).copied();
                format!(
                    "{}",
                    count
                        .or(Param::FingerCount.morphology_neutral())
                        .unwrap_or(f64::NAN)
                )
            })
            .collect();
        let search_best: Vec<f64> = mine.iter().filter_map(|(e, _)| e.score).collect();
        let cpu: f64 = bench
            .evaluations
            .iter()
            .filter(|e| e.arm == arm && e.repeat < repeats)
            .map(|e| e.cpu_s)
            .sum::<f64>()
            / repeats as f64;
        s += &format!(
            "| {} | {} | {} | {:+.3} | {cpu:.0} |\n",
            arm.name(),
            interval(mean_ci(&scores)),
            counts.join(", "),
            search_best.iter().sum::<f64>() / search_best.len().max(1) as f64,
        );
    }
    s += "\n| comparison | mean difference (95 % CI over repeats) | repeats favouring the first |\n|---|---|---|\n";
    for (a, b) in [
        (Arm::BoRounded, Arm::Random),
        (Arm::BoRounded, Arm::BoPerCount),
        (Arm::BoPerCount, Arm::Random),
    ] {
        let d: Vec<f64> = (0..repeats)
            .filter_map(|r| Some(picks.get(&(a, r))?.1.mean() - picks.get(&(b, r))?.1.mean()))
            .collect();
        if d.is_empty() {
            continue;
        }
        s += &format!(
            "| {} − {} | {} | {}/{} |\n",
            a.name(),
            b.name(),
            interval(mean_ci(&d)),
            d.iter().filter(|x| **x > 0.0).count(),
            d.len()
        );
    }
    s
}

/// Writes `DIR/provenance.json`: what is measured, the evaluator, and every invocation with the binary's commit.
fn write_provenance(dir: &Path, bench: &Bench) -> Result<(), SearchBenchError> {
    let path = dir.join("provenance.json");
    let today = crate::run::provenance::EvaluatorRecord::today(crate::settings::Preset::Default);
    let mut v = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .filter(|v| v.is_object())
        .unwrap_or_else(|| serde_json::json!({}));
    v["what"] = serde_json::json!(
        "dexco bench --search-strategies: BO with the finger count rounded, random search and one BO per finger count, at the same budget, picks judged on held-out pairs"
    );
    v["evaluator"] = serde_json::json!("default");
    v["evaluator_fingerprint"] = serde_json::json!(today.fingerprint);
    v["settings"] = serde_json::json!(bench.settings);
    v["dims"] = serde_json::json!(dims().iter().map(|d| d.param.name()).collect::<Vec<_>>());
    v["plan"] = serde_json::json!(bench.plan);
    v["search_objects"] = serde_json::json!(SEARCH_OBJECTS);
    v["search_seed_first"] = serde_json::json!(SEARCH_SEED);
    let since_epoch = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let invocation = serde_json::json!({
        "command": std::env::args().collect::<Vec<_>>(),
        "commit": crate::run::provenance::build_commit(),
        "unix_s": since_epoch,
        "loadavg": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim(),
        "evaluations_before": bench.evaluations.len(),
    });
    match v.get_mut("invocations").and_then(|i| i.as_array_mut()) {
        Some(list) => list.push(invocation),
        None => v["invocations"] = serde_json::json!([invocation]),
    }
    let text = serde_json::to_string_pretty(&v).unwrap_or_default() + "\n";
    std::fs::write(&path, text).map_err(io(&path))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pick is stored as its differences from the baseline; the judged hand must be that very design, joints
    /// and fingers included, not a design of only the names the differences hold.
    #[test]
    fn a_pick_is_judged_as_the_design_its_search_evaluated() {
        let hand = HandSpec::allegro();
        let base = hand.baseline();
        let x = [1.0, 0.8, 0.3, 0.6, 0.2, 0.9];
        let design = bayesopt::design_at(&base, &dims(), &x).unwrap();
        let bench = Bench {
            base,
            settings: Settings::default(),
            evaluations_path: "unused".into(),
            judged_path: "unused".into(),
            evaluations: vec![],
            judged: vec![],
            plan: Plan::committed(),
            hand,
        };
        assert_eq!(bench.design_of(&design.differences()).unwrap(), design);
    }
}
