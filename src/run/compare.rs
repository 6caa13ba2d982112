//! Two runs' chosen hands against each other on the held-out pairs both judged them on (`dexco compare A B`):
//! which of two searches — another objective, another budget, another starting hand — found the better hand.
//!
//! Stage 3's episodes are deterministic, so two runs whose stage 3 used the same pairs and the same settings on
//! the same evaluator give paired values: A's chosen hand and B's on the same (object, seed). Runs that differ in
//! any of those cannot be compared pair by pair, and the comparison says which.

use super::provenance::recorded;
use super::results::{RAW_ROTATION, fxhash, paired};
use crate::protocol::{SearchId, Stage3Hand, controller_name};
use crate::settings::ControllerKind;
use crate::stats::{PairedDifference, Verdict, holm};
use crate::store::{Evaluation, Store, StoreError};

/// Why two runs cannot be compared.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error(transparent)]
    Store(#[from] StoreError),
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
fn best_rows(store: &Store, kind: ControllerKind) -> Result<Vec<Evaluation>, StoreError> {
    store.search(SearchId::stage3(Stage3Hand::Best, kind))
}

/// A's chosen hand − B's on the held-out pairs both ran, per controller both ran, in rotation, return and
/// rotation under the other drop rule, with Holm's correction across the rows. An error when the two runs'
/// stage 3 used different settings or evaluators, or share no pair.
pub fn compare_runs(a: &Store, b: &Store) -> Result<Vec<RunDifference>, CompareError> {
    let (ea, eb) = (recorded(a)?, recorded(b)?);
    match (ea.last(), eb.last()) {
        (Some(x), Some(y)) if x.fingerprint == y.fingerprint => {}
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
        let (ra, rb) = (best_rows(a, kind)?, best_rows(b, kind)?);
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
            let diff = paired(
                &ra,
                &rb,
                metric,
                fxhash(&format!("compare {ctrl} {metric}")),
            );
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
