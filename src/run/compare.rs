//! Two runs' chosen hands against each other on the held-out pairs both judged them on (`dexco compare A B`):
//! which of two searches — another objective, another budget, another starting hand — found the better hand.
//!
//! Stage 3's episodes are deterministic, so two runs whose stage 3 used the same pairs and the same settings on
//! the same evaluator give paired values: A's chosen hand and B's on the same (object, seed). Runs that differ in
//! any of those cannot be compared pair by pair, and the comparison says which.

use super::results::{RAW_ROTATION, fxhash, paired};
use super::{RunRecord, RunRows};
use crate::protocol::{SearchId, Stage3Hand, controller_name};
use crate::settings::ControllerKind;
use crate::stats::{PairedDifference, Verdict, holm};
use crate::store::Evaluation;

/// Why two runs cannot be compared.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// The runs' stage 3 cannot be paired (the user's input: two runs that were not made alike).
    #[error("{0}")]
    NotComparable(String),
}

/// One row of the comparison: A's chosen hand − B's, under one controller, in one metric.
#[derive(Debug, Clone)]
pub struct RunDifference {
    /// The controller both hands ran under.
    pub controller: ControllerKind,
    /// `rotation`, `return` or [`RAW_ROTATION`].
    pub metric: String,
    pub diff: PairedDifference,
    /// The Wilcoxon p, Holm-adjusted across the comparison's rows.
    pub p_holm: f64,
    /// Better or worse only when the interval excludes zero and the adjusted p is below 0.05 (stage 3's rule).
    pub verdict: Verdict,
}

/// The stage-3 rows of a run's chosen hand under `kind`.
fn best_rows(rows: &RunRows, kind: ControllerKind) -> &[Evaluation] {
    rows.search(SearchId::stage3(Stage3Hand::Best, kind))
}

/// A's chosen hand − B's on the held-out pairs both ran, per controller both ran, in rotation, return and
/// rotation under the other drop rule, with Holm's correction across the rows. An error when the two runs'
/// stage 3 used different settings or evaluators, or share no pair.
pub fn compare_runs(a: &RunRecord, b: &RunRecord) -> Result<Vec<RunDifference>, CompareError> {
    let (ea, eb) = (a.evaluators(), b.evaluators());
    let (a, b) = (a.rows(), b.rows());
    match (ea.last(), eb.last()) {
        (Some(x), Some(y)) if x.deciding_fingerprint() == y.deciding_fingerprint() => {}
        (Some(x), Some(y)) => {
            return Err(CompareError::NotComparable(format!(
                "the runs were made on different evaluators ({})",
                x.differences(y).join("; ")
            )));
        }
        _ => {
            return Err(CompareError::NotComparable(
                "a run records no evaluator (made before dexco recorded them)".into(),
            ));
        }
    }
    let mut out = Vec::new();
    for kind in [ControllerKind::Mppi, ControllerKind::Dial] {
        let ctrl = controller_name(kind);
        let (ra, rb) = (best_rows(a, kind), best_rows(b, kind));
        if ra.is_empty() || rb.is_empty() {
            continue;
        }
        // The stored controller settings (rollout threads left out: they do not change results).
        let (sa, sb) = (&ra[0].controller, &rb[0].controller);
        if sa != sb {
            return Err(CompareError::NotComparable(format!(
                "stage 3 under {ctrl} used different settings: {} against {}",
                sa.to_value(),
                sb.to_value()
            )));
        }
        for metric in ["rotation", "return", RAW_ROTATION] {
            let diff = paired(ra, rb, metric, fxhash(&format!("compare {ctrl} {metric}")));
            if diff.n == 0 {
                return Err(CompareError::NotComparable(format!(
                    "stage 3 under {ctrl}: the runs share no held-out pair"
                )));
            }
            out.push(RunDifference {
                controller: kind,
                metric: metric.into(),
                p_holm: diff.p,
                verdict: Verdict::NoDifferenceShown,
                diff,
            });
        }
    }
    if out.is_empty() {
        return Err(CompareError::NotComparable(
            "the runs have no stage-3 rows of their chosen hands under a common controller".into(),
        ));
    }
    let p: Vec<f64> = out.iter().map(|r| r.diff.p).collect();
    for (r, adj) in out.iter_mut().zip(holm(&p)) {
        r.p_holm = adj;
        r.verdict = r.diff.verdict_at(adj);
    }
    Ok(out)
}

/// Independent replications of stage 3's comparisons pooled (`dexco compare --pool RUN…`).
#[derive(Debug, Clone)]
pub struct Pooling {
    /// Each run's held-out objects and seeds, in the runs' order.
    pub runs: Vec<HeldOut>,
    /// The comparisons every run judged on the same two designs, pooled.
    pub rows: Vec<PooledRow>,
    /// The comparisons of the first run left out, each with why.
    pub left_out: Vec<String>,
}

/// The held-out pairs a run's stage 3 used.
#[derive(Debug, Clone, Default)]
pub struct HeldOut {
    pub objects: Vec<String>,
    pub seeds: Vec<u64>,
}

/// One comparison pooled over the runs.
#[derive(Debug, Clone)]
pub struct PooledRow {
    pub controller: ControllerKind,
    /// The comparison as each run's table names it (`best − baseline`, …), distinct names joined by " / ".
    pub comparison: String,
    /// `rotation`, `return` or [`RAW_ROTATION`].
    pub metric: String,
    /// Each run's paired difference, in the runs' order.
    pub replicates: Vec<PairedDifference>,
    pub pooled: crate::stats::pool::Pooled,
    /// Whether the verdict reads the random-effects estimate: the replications disagree (Q's p below
    /// [`HETEROGENEITY_ALPHA`]).
    pub random: bool,
    /// The p of the estimate the verdict reads, Holm-adjusted across the pooled rows.
    pub p_holm: f64,
    pub verdict: Verdict,
}

/// Q's p below which the replications are taken to disagree and the verdict reads the random-effects estimate.
pub const HETEROGENEITY_ALPHA: f64 = 0.10;

impl PooledRow {
    /// The estimate the verdict reads: the common effect, or random effects when the replications disagree.
    pub fn read(&self) -> &crate::stats::pool::PooledMean {
        if self.random {
            &self.pooled.random
        } else {
            &self.pooled.common
        }
    }
}

/// A held-out object as a physical object (a set member or custom spec resolved), for telling shared objects
/// apart from renamed ones; `None` for a name this dexco cannot resolve (compared by name).
fn resolved(name: &str) -> Option<crate::scene::ObjectSpec> {
    crate::scene::ObjectSpec::named(name).ok()
}

/// Every (object, seed) of a run's stage-3 rows.
fn held_out(rows: &RunRows) -> HeldOut {
    let mut h = HeldOut::default();
    for kind in [ControllerKind::Mppi, ControllerKind::Dial] {
        for hand in Stage3Hand::ALL {
            for r in rows.search(SearchId::stage3(hand, kind)) {
                for o in &r.objects {
                    if !h.objects.contains(o) {
                        h.objects.push(o.clone());
                    }
                }
                for s in &r.seeds {
                    if !h.seeds.contains(s) {
                        h.seeds.push(*s);
                    }
                }
            }
        }
    }
    h.seeds.sort_unstable();
    h
}

/// What identifies one comparison across runs: the controller, the metric, the two hands' designs and the
/// settings each ran under.
type RowKey = (ControllerKind, String, [serde_json::Value; 4]);

/// The stage-3 tests of a run keyed by what they compare.
fn keyed_tests(record: &RunRecord) -> Vec<(RowKey, super::Stage3Test)> {
    let rows = record.rows();
    let mut out = Vec::new();
    for t in record.stage3().iter().cloned() {
        let Some((ha, hb)) = super::results::comparison_hands(&t.comparison) else {
            continue;
        };
        let first = |h| rows.search(SearchId::stage3(h, t.controller)).first();
        let (Some(a), Some(b)) = (first(ha), first(hb)) else {
            continue;
        };
        let key = (
            t.controller,
            t.metric.clone(),
            [
                serde_json::json!(a.design),
                serde_json::json!(b.design),
                a.controller.to_value(),
                b.controller.to_value(),
            ],
        );
        out.push((key, t));
    }
    out
}

/// Pools stage 3's comparisons over independent replications `stores` (two or more runs): every comparison of
/// the first run that each other run judged on the same two designs under the same settings, by inverse-variance
/// weights of the runs' means and cluster-robust standard errors ([`crate::stats::pool::pool`]), with Holm's
/// correction across the pooled rows. The verdict reads the common effect, or random effects when Cochran's Q
/// shows the replications disagree (p < [`HETEROGENEITY_ALPHA`]); better or worse when its interval excludes
/// zero and its adjusted p is below 0.05.
///
/// An error when the runs were made on different evaluators, or are not independent: two runs that share a
/// held-out object or seed are not replications of each other.
pub fn pool_runs(records: &[&RunRecord]) -> Result<Pooling, CompareError> {
    if records.len() < 2 {
        return Err(CompareError::NotComparable(
            "pooling needs two or more runs".into(),
        ));
    }
    let evaluators: Vec<&[super::provenance::EvaluatorRecord]> =
        records.iter().map(|r| r.evaluators()).collect();
    for (i, e) in evaluators.iter().enumerate() {
        match (evaluators[0].last(), e.last()) {
            (Some(x), Some(y)) if x.deciding_fingerprint() == y.deciding_fingerprint() => {}
            (Some(x), Some(y)) => {
                return Err(CompareError::NotComparable(format!(
                    "runs 1 and {} were made on different evaluators ({})",
                    i + 1,
                    x.differences(y).join("; ")
                )));
            }
            _ => {
                return Err(CompareError::NotComparable(format!(
                    "run {} records no evaluator (made before dexco recorded them)",
                    if e.is_empty() { i + 1 } else { 1 }
                )));
            }
        }
    }
    let runs: Vec<HeldOut> = records.iter().map(|r| held_out(r.rows())).collect();
    for i in 0..runs.len() {
        for j in i + 1..runs.len() {
            for o in &runs[i].objects {
                let shared = runs[j].objects.iter().find(|p| {
                    *p == o
                        || matches!((resolved(o), resolved(p)), (Some(x), Some(y)) if x.same_object(&y))
                });
                if let Some(p) = shared {
                    let also = if p == o {
                        String::new()
                    } else {
                        format!(" (as {p})")
                    };
                    return Err(CompareError::NotComparable(format!(
                        "runs {} and {} share the held-out object {o}{also}: a replication draws fresh objects (e.g. the replica10 set)",
                        i + 1,
                        j + 1
                    )));
                }
            }
            if let Some(s) = runs[i].seeds.iter().find(|s| runs[j].seeds.contains(s)) {
                return Err(CompareError::NotComparable(format!(
                    "runs {} and {} share the held-out seed {s}: a replication draws fresh seeds",
                    i + 1,
                    j + 1
                )));
            }
        }
    }
    let tests: Vec<Vec<(RowKey, super::Stage3Test)>> =
        records.iter().map(|r| keyed_tests(r)).collect();
    let (mut rows, mut left_out) = (Vec::new(), Vec::new());
    for (key, first) in &tests[0] {
        let name = format!(
            "{} {}, {}",
            controller_name(first.controller),
            first.comparison,
            super::results::metric_label(&first.metric)
        );
        let found: Vec<Option<&super::Stage3Test>> = tests
            .iter()
            .map(|run| run.iter().find(|(k, _)| k == key).map(|(_, t)| t))
            .collect();
        if let Some(i) = found.iter().position(Option::is_none) {
            left_out.push(format!(
                "{name}: run {} did not judge these two designs under these settings",
                i + 1
            ));
            continue;
        }
        let found: Vec<&super::Stage3Test> = found.into_iter().flatten().collect();
        // The pooled variance assumes one design: as many pairs per object in every run.
        let per_object = |t: &super::Stage3Test| t.diff.n as f64 / t.diff.clusters.max(1) as f64;
        if let Some(i) = found
            .iter()
            .position(|t| (per_object(t) - per_object(found[0])).abs() > 1e-9)
        {
            left_out.push(format!(
                "{name}: run {} has {:.1} pairs per object, run 1 {:.1} (replications of one design pool their objects' variance)",
                i + 1,
                per_object(found[i]),
                per_object(found[0])
            ));
            continue;
        }
        let replicates: Vec<crate::stats::pool::Replicate> = found
            .iter()
            .map(|t| crate::stats::pool::Replicate {
                mean: t.diff.mean,
                se: t.diff.se,
                clusters: t.diff.clusters,
            })
            .collect();
        let Some(pooled) = crate::stats::pool::pool(&replicates) else {
            left_out.push(format!(
                "{name}: a run's estimate has no standard error (it needs two or more held-out objects with a spread)"
            ));
            continue;
        };
        let mut names: Vec<&str> = Vec::new();
        for t in &found {
            if !names.contains(&t.comparison.as_str()) {
                names.push(&t.comparison);
            }
        }
        rows.push(PooledRow {
            controller: first.controller,
            comparison: names.join(" / "),
            metric: first.metric.clone(),
            replicates: found.iter().map(|t| t.diff.clone()).collect(),
            random: pooled.q_p < HETEROGENEITY_ALPHA,
            pooled,
            p_holm: f64::NAN,
            verdict: Verdict::NoDifferenceShown,
        });
    }
    let p: Vec<f64> = rows.iter().map(|r| r.read().p).collect();
    for (r, adj) in rows.iter_mut().zip(holm(&p)) {
        r.p_holm = adj;
        let m = r.read();
        r.verdict = if m.lo > 0.0 && adj < 0.05 {
            Verdict::Better
        } else if m.hi < 0.0 && adj < 0.05 {
            Verdict::Worse
        } else {
            Verdict::NoDifferenceShown
        };
    }
    Ok(Pooling {
        runs,
        rows,
        left_out,
    })
}
