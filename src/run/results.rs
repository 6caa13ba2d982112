//! What a run's stored evaluations add up to: each stage-1 parameter's result, how stage 2's best design was
//! chosen, and stage 3's paired tests. The pipeline computes them to decide and the report to show; both read
//! them from the store through the functions here, so the rule (say, when a parameter is active) is written
//! once.

use super::config::Objective;
use super::is_friction;
use super::rows::RunRows;
use crate::bayesopt;
use crate::design::{Design, Param};
use crate::protocol::{CandidateSource, SearchId, Stage1Of, Stage3Hand, controller_name};
use crate::settings::ControllerKind;
use crate::store::Evaluation;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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
    /// The confirmed difference's Wilcoxon p, Holm-adjusted across the parameters confirmed.
    #[serde(default)]
    pub p_holm: Option<f64>,
    /// Objects the confirmation would need, each with as many pairs as it had, to detect an improvement of
    /// δ·|confirmed baseline| at 80 % power (the signed-rank test of the objects' mean differences at Holm's
    /// first level, 0.05 / parameters, from their observed sd).
    #[serde(default)]
    pub objects_needed: Option<usize>,
    /// The smallest improvement the confirmation's objects could detect at 80 % power (same test and level;
    /// none when they are too few for any).
    #[serde(default)]
    pub detectable: Option<f64>,
    /// Improvement ≥ δ, the 95 % interval of the confirmed difference above zero and its Holm-adjusted
    /// Wilcoxon p below 0.05: the verdict's test, corrected for testing every parameter.
    pub active: bool,
}

impl ParamResult {
    /// A stage-1 result for tests: `param` picked at `best_value` (posterior mean 1.0 against a baseline 0.8),
    /// active or not, with no confirmation figures.
    #[cfg(test)]
    pub(crate) fn picked(param: &str, best_value: Option<f64>, active: bool) -> ParamResult {
        ParamResult {
            param: param.into(),
            baseline_score: 0.8,
            best_score: Some(1.0),
            best_value,
            confirmed: None,
            confirmed_baseline: None,
            improvement: None,
            p_holm: None,
            objects_needed: None,
            detectable: None,
            active,
        }
    }
}

/// The optimiser's data: coordinates, scores (failed designs at the penalty) and standard errors (NaN where
/// unknown).
pub fn training_data(rows: &[Evaluation]) -> (Vec<Vec<f64>>, Vec<f64>, Vec<f64>) {
    let ok: Vec<f64> = rows.iter().filter_map(|r| r.score).collect();
    let pen = bayesopt::penalty(&ok);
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
        bayesopt::posterior_means(&xs, &scores, &ses)
    } else {
        scores.clone()
    };
    let mut order: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].score.is_some())
        .collect();
    order.sort_by(|&a, &b| means[b].total_cmp(&means[a]));
    order.into_iter().map(|i| (i, means[i])).collect()
}

/// A design that raced the baseline on the confirmation pairs for the best: a known design (the paper's hand,
/// the user's start), an active parameter's stage-1 pick, or one of stage 2's top designs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Candidate {
    /// Its step in the stage-2 search (−1 for the others).
    pub search_step: i64,
    /// Where it came from (stored as empty for stage 2, `known/paper`, `known/start` or `stage1/<param>`).
    #[serde(default, skip_serializing_if = "CandidateSource::is_stage2")]
    pub source: CandidateSource,
    /// Its parameters that differ from the baseline.
    pub design: BTreeMap<String, f64>,
    /// The GP's posterior mean at it (its search's pairs; none for a known design).
    pub posterior_mean: Option<f64>,
    /// Its own mean on the search pairs.
    pub search_score: Option<f64>,
    /// Mean and standard error over the confirmation pairs it raced on (they chose it; they do not estimate it).
    pub confirmed_mean: Option<f64>,
    pub confirmed_se: Option<f64>,
    /// The confirmation pairs it raced on (0 in runs made before racing: all of them).
    #[serde(default)]
    pub pairs: usize,
    /// How its race ended (none in runs made before racing).
    #[serde(default)]
    pub ending: Option<crate::run::race::Ending>,
}

/// How the best design was chosen (stored as meta `choice`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Choice {
    pub candidates: Vec<Candidate>,
    /// The index of the chosen candidate (the race's final incumbent); none when the baseline stayed.
    pub chosen: Option<usize>,
    pub baseline_confirmed_mean: Option<f64>,
    pub baseline_confirmed_se: Option<f64>,
    /// The confirmation pairs the baseline ran on.
    #[serde(default)]
    pub baseline_pairs: usize,
    /// The chosen design's parameters that differ from the baseline.
    pub best: BTreeMap<String, f64>,
    /// Evaluations (one pair each) the race made.
    #[serde(default)]
    pub evaluations: usize,
    /// The search's own best: the index of the best candidate that is not a known design (see
    /// [`Choice::search_best_rule`]), which stage 3 judges beside the chosen hand; none when the search had no
    /// candidate, or in runs made before it was judged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search_best: Option<usize>,
    /// The pairs the search's best was ranked on when the race did not choose it: the first look's, which every
    /// candidate ran.
    #[serde(default)]
    pub search_best_pairs: usize,
}

impl Choice {
    /// How the search's best was found, for the summary.
    pub fn search_best_rule(&self) -> String {
        match self.search_best {
            None => "no search candidate raced".into(),
            Some(k) if self.chosen == Some(k) => "the race's choice".into(),
            Some(_) => format!(
                "the search candidate with the highest mean on the first {} race pairs (the first look's, which every candidate ran): the race chose a known design or the baseline",
                self.search_best_pairs
            ),
        }
    }
}

/// The search's own best among `candidates` (arm k + 1 of `values`, arm 0 the baseline): the race's winner
/// (`chosen`) when it is a search candidate, else the search candidate with the highest mean over the first
/// `first_look` pairs (every candidate of a race runs them, so these means are paired with each other).
pub fn search_best(
    candidates: &[Candidate],
    chosen: Option<usize>,
    values: &[Vec<Option<f64>>],
    first_look: usize,
) -> Option<usize> {
    let is_search = |k: usize| !matches!(candidates[k].source, CandidateSource::Known(_));
    if let Some(k) = chosen.filter(|&k| is_search(k)) {
        return Some(k);
    }
    let mean = |k: usize| {
        let v: Vec<f64> = values
            .get(k + 1)
            .map(|v| v.iter().take(first_look).flatten().copied().collect())
            .unwrap_or_default();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    (0..candidates.len())
        .filter(|&k| is_search(k))
        .filter_map(|k| Some((k, mean(k)?)))
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
        .map(|(k, _)| k)
}

/// The robustness metric of stage 3: rotation with the other drop rule — the rotation turned up to the drop
/// counts (`rotation_z_rad` of each episode), where the chosen rule counts a dropped episode's rotation only
/// when it is negative.
pub const RAW_ROTATION: &str = "rotation_raw";

/// The per-pair values of `key` (`"rotation"`, `"return"` or [`RAW_ROTATION`]) of the rows of a search, keyed
/// by (object, seed).
fn pair_map(rows: &[Evaluation], key: &str) -> BTreeMap<(String, u64), f64> {
    let mut out = BTreeMap::new();
    if key == RAW_ROTATION {
        for r in rows {
            let Some(serde_json::Value::Array(episodes)) = &r.episodes else {
                continue;
            };
            for e in episodes {
                if let (Some(o), Some(s), Some(v), Some("ok")) = (
                    e["object"].as_str(),
                    e["seed"].as_u64(),
                    e["rotation_z_rad"].as_f64(),
                    e["status"].as_str(),
                ) {
                    out.insert((o.to_string(), s), v);
                }
            }
        }
        return out;
    }
    for p in rows.iter().flat_map(|r| r.pair_values.iter().flatten()) {
        let value = match key {
            "rotation" => p.rotation,
            "return" => p.return_,
            _ => None,
        };
        if let Some(v) = value {
            out.insert((p.object.clone(), p.seed), v);
        }
    }
    out
}

/// The paired difference a − b in `key` over the (object, seed) pairs both have, with the object as the unit
/// drawn: an object's seeds are resampled together and tested as one mean
/// ([`crate::stats::paired_difference_clustered`]).
pub fn paired(
    a: &[Evaluation],
    b: &[Evaluation],
    key: &str,
    seed: u64,
) -> crate::stats::PairedDifference {
    let (xa, xb, objects) = common_pairs_of(&pair_map(a, key), &pair_map(b, key));
    crate::stats::paired_difference_clustered(&xa, &xb, &objects, seed)
}

/// The values of a and b on the (object, seed) pairs both have, in the same order, and each pair's object as a
/// cluster index.
pub(crate) fn common_pairs_of(
    ma: &BTreeMap<(String, u64), f64>,
    mb: &BTreeMap<(String, u64), f64>,
) -> (Vec<f64>, Vec<f64>, Vec<usize>) {
    let (mut xa, mut xb, mut of) = (Vec::new(), Vec::new(), Vec::new());
    let mut names: Vec<&str> = Vec::new();
    for (k, v) in ma {
        if let Some(w) = mb.get(k) {
            xa.push(*v);
            xb.push(*w);
            let i = names.iter().position(|n| *n == k.0).unwrap_or_else(|| {
                names.push(&k.0);
                names.len() - 1
            });
            of.push(i);
        }
    }
    (xa, xb, of)
}

/// The values in `key` of a and b on the (object, seed) pairs both have, in the same order.
fn common_pairs(a: &[Evaluation], b: &[Evaluation], key: &str) -> (Vec<f64>, Vec<f64>) {
    let (xa, xb, _) = common_pairs_of(&pair_map(a, key), &pair_map(b, key));
    (xa, xb)
}

/// Each stage-1 parameter against its baseline: the search's pick, and its confirmation on fresh pairs.
///
/// A parameter is active when its confirmed mean improvement is at least `delta`·|baseline's confirmed mean|,
/// the 95 % interval of the paired difference (in `objective`) lies above zero and the difference's Wilcoxon p,
/// Holm-adjusted across the parameters confirmed, is below 0.05 (the stage-3 verdict's test, with the
/// correction for testing several parameters: without it, four parameters with no effect give a false
/// "active" about one run in five).
pub fn stage1_results(
    rows: &RunRows,
    params: &[Param],
    delta: f64,
    objective: Objective,
) -> Vec<ParamResult> {
    let store = rows;
    let score = |of: Stage1Of| -> f64 {
        store
            .get(SearchId::Stage1(of), 0)
            .and_then(|r| r.score)
            .unwrap_or(f64::NAN)
    };
    let (base, base_f) = (score(Stage1Of::Baseline), score(Stage1Of::BaselineFriction));
    let (cbase, cbase_f) = (
        store.search(SearchId::Confirm1(Stage1Of::Baseline)),
        store.search(SearchId::Confirm1(Stage1Of::BaselineFriction)),
    );
    let key = objective.name();
    let mut out = Vec::new();
    for &p in params {
        let name = p.name();
        let rows = store.search(SearchId::stage1(p));
        let b = if is_friction(p) { base_f } else { base };
        let pick = ranked_by_posterior(rows).first().copied();
        let confirm = store.search(SearchId::Confirm1(Stage1Of::Param(p)));
        let cb = if is_friction(p) { cbase_f } else { cbase };
        // Over the pairs the pick raced on (the baseline's rows are shared by every parameter's race, so it
        // may have more); a pick that failed on a pair is not confirmed.
        let ok = |v: &[Evaluation]| v.iter().all(|r| r.score.is_some()) && !v.is_empty();
        let (confirmed, confirmed_baseline) = if ok(confirm) && ok(cb) {
            let (_, xb) = common_pairs(confirm, cb, key);
            (
                Some(paired(confirm, cb, key, fxhash(&name))),
                Some(crate::stats::mean_se(&xb).0).filter(|m| m.is_finite()),
            )
        } else {
            (None, None)
        };
        let improvement = match (&confirmed, confirmed_baseline) {
            (Some(d), Some(b)) => Some(d.mean / b.abs().max(1e-9)),
            _ => None,
        };
        out.push(ParamResult {
            param: name,
            baseline_score: b,
            best_score: pick.map(|(_, m)| m),
            best_value: pick.map(|(i, _)| rows[i].design.get(p)),
            active: false,
            confirmed,
            confirmed_baseline,
            improvement,
            p_holm: None,
            objects_needed: None,
            detectable: None,
        });
    }
    decide_active(&mut out, delta);
    out
}

/// Sets each confirmed parameter's Holm-adjusted p, power figures and `active` (see [`stage1_results`]).
pub(crate) fn decide_active(results: &mut [ParamResult], delta: f64) {
    let tested: Vec<usize> = (0..results.len())
        .filter(|&i| results[i].confirmed.is_some())
        .collect();
    let p: Vec<f64> = tested
        .iter()
        .map(|&i| results[i].confirmed.as_ref().map_or(1.0, |d| d.p))
        .collect();
    let power = crate::stats::Power {
        alpha: 0.05 / tested.len().max(1) as f64,
        power: 0.8,
    };
    for (&i, adj) in tested.iter().zip(crate::stats::holm(&p)) {
        let r = &mut results[i];
        let Some(d) = &r.confirmed else { continue };
        // The object is the unit drawn: the power is the objects' test's, from their means' sd.
        let effect = r.confirmed_baseline.map(|b| delta * b.abs());
        r.p_holm = Some(adj);
        r.objects_needed = effect.and_then(|e| power.pairs_needed(d.cluster_sd, e));
        r.detectable = Some(d.detectable(power)).filter(|e| e.is_finite());
        r.active = r.improvement.is_some_and(|x| x >= delta) && d.ci_lo > 0.0 && adj < 0.05;
    }
}

/// One stage-3 test: a hand against another under one controller, in one metric, over the held-out pairs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Stage3Test {
    /// The controller both hands ran under.
    pub controller: ControllerKind,
    /// `best − baseline`, `paper − baseline`, `search best − paper` or `best − paper`.
    pub comparison: String,
    /// `rotation` (rad), `return` or [`RAW_ROTATION`] (rad, the other drop rule: a robustness row).
    pub metric: String,
    pub diff: crate::stats::PairedDifference,
    /// The Wilcoxon p Holm-adjusted across every test of the table.
    #[serde(default)]
    pub p_holm: f64,
    /// The verdict with the adjusted p: better or worse when the 95 % interval excludes zero and the adjusted p
    /// is below 0.05.
    #[serde(default = "no_difference")]
    pub verdict: crate::stats::Verdict,
    /// The smallest mean difference the row detects at 80 % power: the signed-rank test on the objects' means
    /// at Holm's strictest level (0.05 / the table's rows), from the objects' observed sd.
    #[serde(default)]
    pub detectable: f64,
}

fn no_difference() -> crate::stats::Verdict {
    crate::stats::Verdict::NoDifferenceShown
}

impl Stage3Test {
    /// The metric as a reader sees it.
    pub fn metric_label(&self) -> &'static str {
        metric_label(&self.metric)
    }
}

/// A stage-3 metric (`rotation`, `return` or [`RAW_ROTATION`]) as tables and log lines name it.
pub fn metric_label(metric: &str) -> &'static str {
    match metric {
        "rotation" => "rotation (rad)",
        "return" => "return",
        RAW_ROTATION => "rotation, drops not penalised (rad; robustness)",
        _ => "?",
    }
}

/// The comparisons of stage 3's table, in order: (first hand, second hand, label).
const STAGE3_COMPARISONS: [(Stage3Hand, Stage3Hand, &str); 4] = [
    (Stage3Hand::Best, Stage3Hand::Baseline, "best − baseline"),
    (Stage3Hand::Paper, Stage3Hand::Baseline, "paper − baseline"),
    (
        Stage3Hand::SearchBest,
        Stage3Hand::Paper,
        "search best − paper",
    ),
    (Stage3Hand::Best, Stage3Hand::Paper, "best − paper"),
];

/// The two hands of a stage-3 comparison named `label` (`best − baseline`, …).
pub fn comparison_hands(label: &str) -> Option<(Stage3Hand, Stage3Hand)> {
    STAGE3_COMPARISONS
        .iter()
        .find(|(_, _, l)| *l == label)
        .map(|&(a, b, _)| (a, b))
}

/// The design a stage-3 search ran (its first row's), to tell two hands that are one design.
fn design_of(rows: &[Evaluation]) -> Option<&Design> {
    rows.first().map(|r| &r.design)
}

/// The stage-3 tests of a run: per controller, best − baseline, and where the paper's hand ran paper −
/// baseline, the search's own best − paper and best − paper, each in rotation, in return and in rotation
/// under the other drop rule ([`RAW_ROTATION`]), paired over the held-out (object, seed) pairs with the object
/// as the unit drawn ([`paired`]), with Holm's correction across all of them. A comparison of a hand with
/// itself (the chosen hand is the paper's: best − paper is zero by construction) or one that repeats an earlier
/// row's two designs (the search's best is the chosen hand: best − paper is search best − paper) is left out,
/// so that Holm counts only real tests. One computation for the summary, the page and the log.
pub fn stage3_tests(store: &RunRows) -> Vec<Stage3Test> {
    let mut out = Vec::new();
    for kind in [ControllerKind::Mppi, ControllerKind::Dial] {
        let rows: BTreeMap<Stage3Hand, &[Evaluation]> = Stage3Hand::ALL
            .into_iter()
            .map(|h| (h, store.search(SearchId::stage3(h, kind))))
            .collect();
        let ctrl = controller_name(kind);
        let mut seen: Vec<(&Design, &Design)> = Vec::new();
        for (ha, hb, label) in STAGE3_COMPARISONS {
            let (a, b) = (rows[&ha], rows[&hb]);
            let (Some(da), Some(db)) = (design_of(a), design_of(b)) else {
                continue;
            };
            if da == db || seen.contains(&(da, db)) {
                continue;
            }
            seen.push((da, db));
            for metric in ["rotation", "return", RAW_ROTATION] {
                // The seed names of the runs before best − paper existed, so their intervals stay the same.
                let hand = label.split(' ').next().unwrap_or("");
                let seed = if label.ends_with("baseline") {
                    fxhash(&format!("{ctrl}{hand}{metric}"))
                } else {
                    fxhash(&format!("{ctrl}{label}{metric}"))
                };
                let diff = paired(a, b, metric, seed);
                out.push(Stage3Test {
                    controller: kind,
                    comparison: label.into(),
                    metric: metric.into(),
                    verdict: diff.verdict,
                    p_holm: diff.p,
                    detectable: f64::NAN,
                    diff,
                });
            }
        }
    }
    let p: Vec<f64> = out.iter().map(|t| t.diff.p).collect();
    let power = crate::stats::Power {
        alpha: 0.05 / out.len().max(1) as f64,
        power: 0.8,
    };
    for (t, adj) in out.iter_mut().zip(crate::stats::holm(&p)) {
        t.p_holm = adj;
        t.verdict = t.diff.verdict_at(adj);
        t.detectable = t.diff.detectable(power);
    }
    out
}

/// What a store's stage 3 lacks that this dexco runs: the search's own best, absent from runs made before it
/// was judged (their verdict table has no "search best − paper" row; the report says so rather than fail).
pub fn stage3_missing(store: &RunRows, choice: Option<&Choice>) -> Option<String> {
    let mppi = |h| store.search(SearchId::stage3(h, ControllerKind::Mppi));
    if mppi(Stage3Hand::Best).is_empty() || !mppi(Stage3Hand::SearchBest).is_empty() {
        return None;
    }
    let had_candidates = choice.is_some_and(|c| {
        c.candidates
            .iter()
            .any(|c| !matches!(c.source, CandidateSource::Known(_)))
    });
    had_candidates.then(|| {
        "the search's own best was not run on the held-out pairs: this run was made before stage 3 judged it, so the table has no \"search best − paper\" row (not run)".to_string()
    })
}

/// DIAL-MPC against MPPI on one hand, over the held-out pairs both ran: the paired difference in rotation
/// (DIAL − MPPI) and each controller's spread of rotation over those pairs (is DIAL-MPC steadier?).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ControllerComparison {
    /// `best` or `baseline`.
    pub hand: String,
    /// Rotation (rad), DIAL-MPC − MPPI, paired by (object, seed).
    pub diff: crate::stats::PairedDifference,
    /// a = DIAL-MPC, b = MPPI: the per-pair rotation's standard deviation of each, and their ratio.
    pub spread: crate::stats::SpreadComparison,
}

/// For each hand that ran under both controllers in stage 3, DIAL-MPC against MPPI on their shared pairs.
pub fn controller_comparisons(store: &RunRows) -> Vec<ControllerComparison> {
    let mut out = Vec::new();
    for hand in [Stage3Hand::Best, Stage3Hand::Baseline] {
        let rows_of = |kind| store.search(SearchId::stage3(hand, kind));
        let dial = pair_map(rows_of(ControllerKind::Dial), "rotation");
        let mppi = pair_map(rows_of(ControllerKind::Mppi), "rotation");
        let hand = hand.name();
        let (a, b, objects) = common_pairs_of(&dial, &mppi);
        if a.is_empty() {
            continue;
        }
        let seed = fxhash(&format!("dial-mppi {hand}"));
        out.push(ControllerComparison {
            hand: hand.into(),
            diff: crate::stats::paired_difference_clustered(&a, &b, &objects, seed),
            spread: crate::stats::spread_comparison(&a, &b, seed),
        });
    }
    out
}

/// FNV-1a of a name: a seed that names give the same on every build and platform.
pub fn fxhash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::paired_difference;
    use crate::store::Store;

    fn confirmed(diffs: &[f64], baseline: f64) -> ParamResult {
        let mut r = ParamResult::picked("kp", Some(1.0), false);
        let d = paired_difference(diffs, &vec![0.0; diffs.len()], 7);
        r.improvement = Some(d.mean / baseline.abs());
        r.confirmed = Some(d);
        r.confirmed_baseline = Some(baseline);
        r
    }

    #[test]
    fn active_needs_the_verdicts_test_after_holms_correction() {
        // Eight pairs all positive: Wilcoxon p = 2/256 = 0.0078; ten all positive: 2/1024.
        let eight = [0.3, 0.5, 0.2, 0.4, 0.6, 0.25, 0.35, 0.45];
        let ten = [0.3, 0.5, 0.2, 0.4, 0.6, 0.25, 0.35, 0.45, 0.55, 0.15];
        // Alone, eight positive pairs are significant (p 0.0078 < 0.05).
        let mut one = vec![confirmed(&eight, 1.0)];
        decide_active(&mut one, 0.1);
        assert!(one[0].active);
        assert!((one[0].p_holm.unwrap() - 2.0 / 256.0).abs() < 1e-12);
        // Beside three others with no effect, Holm multiplies the smallest p by 4 (0.031) and the parameter is
        // still active; with seven others, by 8 (0.0625): not active.
        let mixed = [0.3, -0.2, 0.1, -0.4, 0.2, -0.1, 0.05, -0.3];
        let mut four = vec![confirmed(&eight, 1.0)];
        four.extend((0..3).map(|_| confirmed(&mixed, 1.0)));
        decide_active(&mut four, 0.1);
        assert!((four[0].p_holm.unwrap() - 4.0 * 2.0 / 256.0).abs() < 1e-12);
        assert!(four[0].active && !four[1].active);
        let mut eight_params = vec![confirmed(&eight, 1.0)];
        eight_params.extend((0..7).map(|_| confirmed(&mixed, 1.0)));
        decide_active(&mut eight_params, 0.1);
        assert!(!eight_params[0].active, "{:?}", eight_params[0].p_holm);
        // Ten positive pairs survive the eight-fold correction (8 · 2/1024 = 0.0156).
        eight_params[0] = confirmed(&ten, 1.0);
        decide_active(&mut eight_params, 0.1);
        assert!(eight_params[0].active);
        // An improvement below δ·|baseline| is not active whatever its p.
        let mut small = vec![confirmed(&eight, 10.0)];
        decide_active(&mut small, 0.1);
        assert!(!small[0].active && small[0].p_holm.unwrap() < 0.05);
        // Three positive pairs (the tip-friction case) can never be active: p ≥ 2/8, and three clusters give
        // no finite bootstrap-t interval.
        let mut three = vec![confirmed(&[0.5, 0.6, 0.7], 1.0)];
        decide_active(&mut three, 0.1);
        assert!(!three[0].active && three[0].confirmed.as_ref().unwrap().ci_lo.is_infinite());
    }

    #[test]
    fn each_parameter_reports_the_objects_it_needs_and_what_its_objects_could_detect() {
        // Differences ±0.4 around 0.1, each pair its own object (sample sd √(8·0.16/7) = 0.4276), baseline 1,
        // δ 0.1, one parameter (level 0.05): eight objects detect 2.8016·sd/√(8·0.9549 − 1.9207).
        let d = [0.5, -0.3, 0.5, -0.3, 0.5, -0.3, 0.5, -0.3];
        let mut r = vec![confirmed(&d, 1.0)];
        decide_active(&mut r, 0.1);
        let sd = r[0].confirmed.as_ref().map(|c| c.cluster_sd).unwrap();
        assert!((sd - 0.4276).abs() < 1e-3, "{sd}");
        let want = crate::stats::Power::STANDARD.pairs_needed(sd, 0.1);
        assert_eq!(r[0].objects_needed, want);
        let eight = 2.801585 * sd / (8.0 * 0.954930 - 1.920729f64).sqrt();
        assert!((r[0].detectable.unwrap() - eight).abs() < 1e-4);
        // The same eight differences as two objects of four pairs: their means are 0.1 and 0.1, no spread, and
        // two objects detect nothing however many pairs they hold.
        let mut two = confirmed(&d, 1.0);
        two.confirmed = Some(crate::stats::paired_difference_clustered(
            &d,
            &[0.0; 8],
            &[0, 0, 0, 0, 1, 1, 1, 1],
            7,
        ));
        let mut two = vec![two];
        decide_active(&mut two, 0.1);
        assert_eq!(two[0].confirmed.as_ref().unwrap().clusters, 2);
        assert_eq!(two[0].detectable, None);
    }

    /// A stored stage-3 row of `hand` on pair (heldout10:`seed`, `seed`), each pair its own object: rotation
    /// `rot` (dropped or not), return `ret`.
    fn stage3_row(store: &Store, hand: Stage3Hand, seed: u64, rot: f64, dropped: bool, ret: f64) {
        let mut e = Evaluation {
            search: SearchId::stage3(hand, ControllerKind::Mppi),
            // A design of each hand's own: the hands are told apart by their designs.
            design: Design::baseline()
                .with(
                    Param::Kp,
                    20.0 + Stage3Hand::ALL.iter().position(|&h| h == hand).unwrap() as f64,
                )
                .unwrap(),
            step: seed as i64,
            stage: 3,
            objects: vec![format!("heldout10:{seed}")],
            seeds: vec![seed],
            objective: Objective::Rotation,
            ..Evaluation::default()
        };
        store.insert_pending(&e).unwrap();
        let score = if dropped { rot.min(0.0) } else { rot };
        e.status = crate::store::EvalStatus::Ok;
        e.score = Some(score);
        e.pair_values = Some(vec![crate::store::PairValue {
            object: format!("heldout10:{seed}"),
            return_: Some(ret),
            rotation: Some(score),
            seed,
            status: crate::store::EvalStatus::Ok,
        }]);
        e.episodes = Some(
            serde_json::json!([{"object": format!("heldout10:{seed}"), "seed": seed, "status": "ok",
            "rotation_z_rad": rot, "dropped": dropped}]),
        );
        store.complete(&e).unwrap();
    }

    #[test]
    fn stage_three_compares_best_baseline_and_the_papers_hand_under_both_drop_rules_with_holm() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        for seed in 0..8u64 {
            let x = seed as f64 * 0.01;
            // The baseline drops the object on pair 0 after turning it 2 rad: 0 under the chosen rule, 2 raw.
            stage3_row(
                &store,
                Stage3Hand::Baseline,
                seed,
                1.0 + x + if seed == 0 { 1.0 } else { 0.0 },
                seed == 0,
                10.0,
            );
            stage3_row(&store, Stage3Hand::Best, seed, 1.5 + x, false, 12.0 + x);
            stage3_row(&store, Stage3Hand::Paper, seed, 1.4 + 2.0 * x, false, 11.0);
            stage3_row(&store, Stage3Hand::SearchBest, seed, 1.3, false, 11.5);
        }
        let tests = stage3_tests(&RunRows::read(&store).unwrap());
        let labels: Vec<(&str, &str)> = tests
            .iter()
            .map(|t| (t.comparison.as_str(), t.metric.as_str()))
            .collect();
        assert_eq!(labels.len(), 12);
        assert!(labels.contains(&("best − paper", "rotation")));
        assert!(labels.contains(&("search best − paper", "rotation")));
        // Every row gives what it could detect: at Holm's strictest level, 0.05 / 12, from the pairs' sd.
        let power = crate::stats::Power {
            alpha: 0.05 / 12.0,
            power: 0.8,
        };
        for t in &tests {
            assert_eq!(t.diff.clusters, 8);
            let want = power.detectable_effect(t.diff.cluster_sd, 8);
            assert!(t.detectable == want || (t.detectable.is_nan() && want.is_nan()));
        }
        assert!(labels.contains(&("paper − baseline", RAW_ROTATION)));
        let get = |c: &str, m: &str| {
            tests
                .iter()
                .find(|t| t.comparison == c && t.metric == m)
                .unwrap()
        };
        // Under the chosen rule best − baseline is +0.5 on pairs 1–7 and +1.5 on pair 0; raw, −0.5 on pair 0.
        let chosen = get("best − baseline", "rotation");
        let raw = get("best − baseline", RAW_ROTATION);
        assert!((chosen.diff.mean - (0.5 * 7.0 + 1.5) / 8.0).abs() < 1e-12);
        assert!((raw.diff.mean - (0.5 * 7.0 - 0.5) / 8.0).abs() < 1e-12);
        assert_eq!((chosen.diff.wins, raw.diff.wins), (8, 7));
        // Holm across the twelve rows: never below the raw p, and the verdict follows the adjusted p. Eight
        // pairs all better: p = 2/256, times at most 12 = 0.094 for the smallest: best − baseline in rotation is
        // then not shown better, though its interval lies above zero.
        for t in &tests {
            assert!(t.p_holm >= t.diff.p - 1e-15);
        }
        assert!(chosen.diff.ci_lo > 0.0 && chosen.diff.p < 0.05 && chosen.p_holm >= 0.05);
        assert_eq!(chosen.verdict, crate::stats::Verdict::NoDifferenceShown);
        assert_eq!(chosen.diff.verdict, crate::stats::Verdict::Better);
    }

    #[test]
    fn a_hand_against_itself_and_a_repeated_pair_of_designs_are_not_tests() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        for seed in 0..8u64 {
            let x = seed as f64 * 0.01;
            stage3_row(&store, Stage3Hand::Baseline, seed, 1.0 + x, false, 10.0);
            stage3_row(&store, Stage3Hand::Paper, seed, 1.4 + 2.0 * x, false, 11.0);
        }
        // The race chose the paper's hand: best − paper would be zero by construction.
        let copy = |from: Stage3Hand, to: Stage3Hand| {
            for mut r in store
                .search(SearchId::stage3(from, ControllerKind::Mppi))
                .unwrap()
            {
                r.search = SearchId::stage3(to, ControllerKind::Mppi);
                store.insert_pending(&r).unwrap();
                store.complete(&r).unwrap();
            }
        };
        copy(Stage3Hand::Paper, Stage3Hand::Best);
        for seed in 0..8u64 {
            stage3_row(&store, Stage3Hand::SearchBest, seed, 1.2, false, 10.5);
        }
        let comparisons = |store: &Store| -> Vec<String> {
            let mut c: Vec<String> = stage3_tests(&RunRows::read(store).unwrap())
                .into_iter()
                .map(|t| t.comparison)
                .collect();
            c.dedup();
            c
        };
        // best − baseline is paper − baseline (one test, counted once), best − paper is nothing.
        assert_eq!(
            comparisons(&store),
            ["best − baseline", "search best − paper"]
        );
        assert_eq!(stage3_missing(&RunRows::read(&store).unwrap(), None), None);
    }
}
