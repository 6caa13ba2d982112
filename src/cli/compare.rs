//! `dexco compare`: compare two runs' chosen hands on the held-out pairs both judged them on, or pool
//! independent replications of stage 3's comparisons (`--pool`).

use super::{Failure, open_record, open_run_store};
use std::path::{Path, PathBuf};

/// The arguments of `dexco compare`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run directories: A and B (A's chosen hand − B's, paired on the held-out pairs both ran), or with `--pool`
    /// two or more independent replications.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Pool the runs' stage-3 comparisons as independent replications (fresh held-out objects and seeds each, e.g.
    /// `stage3.objects` from the `replica10` set): each comparison every run judged on the same two designs, by
    /// inverse-variance weights, with Cochran's Q and I² of their heterogeneity.
    #[arg(long)]
    pub pool: bool,
}

/// Runs `dexco compare`: A − B paired ([`paired`]), or the runs pooled ([`pooled`]).
pub fn run(args: Args) -> Result<(), Failure> {
    if args.pool {
        return pooled(&args.runs);
    }
    let [a, b] = args.runs.as_slice() else {
        return Err(Failure::input(format!(
            "compare takes two run directories (A and B), not {}; --pool pools two or more replications",
            args.runs.len()
        )));
    };
    paired(a, b)
}

/// `dexco compare A B`: the paired table of A's chosen hand − B's, one line per row.
fn paired(a: &Path, b: &Path) -> Result<(), Failure> {
    let open = |dir: &Path| open_run_store(dir, &crate::pipeline::RunOptions::default());
    let (sa, sb) = (open(a)?, open(b)?);
    let (ra, rb) = (open_record(a, &sa)?, open_record(b, &sb)?);
    for (label, record) in [("A", &ra), ("B", &rb)] {
        // The hands compared are the runs' chosen hands: a run that has not chosen one has nothing to compare.
        let (Some(choice), Some(_)) = (record.choice(), record.chosen()) else {
            return Err(Failure::input(format!(
                "{}: the run has not chosen a hand yet (it stopped before the race)",
                record.dir().display()
            )));
        };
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
            record.dir().display(),
            record.config().objective.name()
        );
    }
    let rows = crate::run::compare::compare_runs(&ra, &rb).map_err(|e| match e {
        crate::run::compare::CompareError::NotComparable(why) => Failure::input(format!(
            "{} and {} cannot be compared: {why}",
            a.display(),
            b.display()
        )),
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

/// `dexco compare --pool RUN…`: each run's held-out pairs, then one line per pooled comparison and one per
/// comparison left out.
fn pooled(dirs: &[PathBuf]) -> Result<(), Failure> {
    use crate::run::compare::{CompareError, pool_runs};
    if dirs.len() < 2 {
        return Err(Failure::input(
            "compare --pool takes two or more run directories (independent replications)",
        ));
    }
    let open = |dir: &Path| open_run_store(dir, &crate::pipeline::RunOptions::default());
    let stores = dirs
        .iter()
        .map(|d| open(d))
        .collect::<Result<Vec<_>, _>>()?;
    let records = dirs
        .iter()
        .zip(&stores)
        .map(|(d, s)| open_record(d, s))
        .collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&crate::run::RunRecord> = records.iter().collect();
    let pooling = pool_runs(&refs).map_err(|e| match e {
        CompareError::NotComparable(why) => {
            Failure::input(format!("the runs cannot be pooled: {why}"))
        }
    })?;
    for (i, (dir, h)) in dirs.iter().zip(&pooling.runs).enumerate() {
        println!(
            "run {} = {}: held-out objects {}; seeds {:?}",
            i + 1,
            dir.display(),
            h.objects.join(", "),
            h.seeds
        );
    }
    for r in &pooling.rows {
        let each: Vec<String> = r
            .replicates
            .iter()
            .map(|d| format!("{:+.3} ± {:.3} ({} objects)", d.mean, d.se, d.clusters))
            .collect();
        let (c, x, p) = (&r.pooled.common, &r.pooled.random, &r.pooled);
        println!(
            "{} {}, {}: runs {}; common effect {:+.3} (95% CI {:+.3} … {:+.3}, p {:.3}); random effects {:+.3} (95% CI {:+.3} … {:+.3}, p {:.3}, between-run sd τ {:.3}); Q {:.2} on {} df (p {:.3}), I² {:.0}%; verdict by {} (Holm p {:.3}): {}",
            crate::protocol::controller_name(r.controller),
            r.comparison,
            crate::run::results::metric_label(&r.metric),
            each.join(", "),
            c.mean,
            c.lo,
            c.hi,
            c.p,
            x.mean,
            x.lo,
            x.hi,
            x.p,
            p.tau2.sqrt(),
            p.q,
            p.k - 1,
            p.q_p,
            100.0 * p.i2,
            if r.random {
                "random effects (the runs disagree)"
            } else {
                "the common effect"
            },
            r.p_holm,
            r.verdict.text()
        );
    }
    for why in &pooling.left_out {
        println!("not pooled: {why}");
    }
    if pooling.rows.is_empty() {
        return Err(Failure::input(
            "the runs cannot be pooled: no comparison was judged by every run on the same two designs with a standard error",
        ));
    }
    Ok(())
}
