//! `dexco compare`: compare two runs' chosen hands on the held-out pairs both judged them on.

use super::{Failure, open_run_store};
use std::path::{Path, PathBuf};

/// The arguments of `dexco compare`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run directory A.
    pub a: PathBuf,
    /// Run directory B.
    pub b: PathBuf,
}

/// Runs `dexco compare A B`: the paired table of A's chosen hand − B's, one line per row.
pub fn run(args: Args) -> Result<(), Failure> {
    let (a, b) = (args.a.as_path(), args.b.as_path());
    let open = |dir: &Path| open_run_store(dir, &crate::pipeline::RunOptions::default());
    let (sa, sb) = (open(a)?, open(b)?);
    for (label, dir, store) in [("A", a, &sa), ("B", b, &sb)] {
        let view = crate::run::RunView::from_store(store).map_err(Failure::input)?;
        let choice: crate::run::Choice = store
            .meta("choice")
            .map_err(Failure::internal)?
            .and_then(|v| serde_json::from_value(v).ok())
            .ok_or_else(|| {
                Failure::input(format!(
                    "{}: the run has not chosen a hand yet",
                    dir.display()
                ))
            })?;
        let hand = if choice.best.is_empty() {
            "the baseline".to_string()
        } else {
            choice
                .best
                .iter()
                .map(|(k, v)| format!("{k} {v:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "{label} = {} (searched by {}): chosen hand {hand}",
            dir.display(),
            view.objective.name()
        );
    }
    let rows = crate::run::compare::compare_runs(&sa, &sb).map_err(|e| match e {
        crate::run::compare::CompareError::NotComparable(why) => Failure::input(format!(
            "{} and {} cannot be compared: {why}",
            a.display(),
            b.display()
        )),
        other => Failure::internal(other),
    })?;
    for r in rows {
        println!(
            "{} A − B, {}: {:+.3} over {} pairs (95% CI {}, Wilcoxon p {:.3}, Holm p {:.3}, {}/{} wins): {}",
            crate::protocol::controller_name(r.controller),
            crate::run::results::metric_label(&r.metric),
            r.diff.mean,
            r.diff.n,
            crate::stats::interval_shown(
                r.diff.ci_lo,
                r.diff.ci_hi,
                crate::stats::why_uncomputable(&r.diff),
                |x| format!("{x:+.3}")
            ),
            r.diff.p,
            r.p_holm,
            r.diff.wins,
            r.diff.n,
            r.verdict.text()
        );
    }
    Ok(())
}
