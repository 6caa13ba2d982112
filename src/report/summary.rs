//! `summary.md`'s text: the run's counts, stage 1's table, the race's choice, the best design, stage 3's cells,
//! parameter importance, stage 3's verdict table with its bounds and conclusion, and DIAL-MPC against MPPI.

use super::figures::{self, Cell, mean_std};
use super::{ReportError, html};
use crate::design::{Design, Param};
use crate::protocol::{CandidateSource, KnownHand, controller_name};
use crate::run::results::metric_label;
use crate::run::{self, CodesignConfig, ParamResult, RunRecord};
use crate::settings::ControllerKind;
use crate::stats;
use crate::store::EvalStatus;
use std::fmt::Write as _;

pub(super) fn summary(
    record: &RunRecord,
    cells: &[Cell],
    omitted: &[(&'static str, String)],
) -> Result<String, ReportError> {
    let (cfg, results) = (record.config(), record.stage1());
    let mut s = String::new();
    let all = record.rows().all();
    let _ = writeln!(s, "# dexco codesign run ({} preset)\n", cfg.preset);
    let _ = writeln!(s, "{}\n", record.provenance().line());
    let _ = writeln!(s, "{}\n", record.hand_line());
    if let Some(c) = conclusion(record.stage3()) {
        let _ = writeln!(s, "**{c}**\n");
    }
    let _ = writeln!(
        s,
        "{} evaluations ({} ok, {} failed, {} diverged), {:.0} s of evaluation time in all.\n",
        all.len(),
        all.iter().filter(|r| r.status == EvalStatus::Ok).count(),
        all.iter()
            .filter(|r| r.status == EvalStatus::Failed)
            .count(),
        all.iter()
            .filter(|r| r.status == EvalStatus::Diverged)
            .count(),
        all.iter().filter_map(|r| r.wall_s).sum::<f64>()
    );
    s.push_str(&stage1_summary(cfg, results));
    if let Some(choice) = record.choice() {
        s.push_str(&choice_summary(choice, cfg));
    }
    let _ = writeln!(
        s,
        "\n## Best design against the baseline\n\n| parameter | baseline | best |\n|---|---|---|"
    );
    // Before the race the table compares the run's starting hand, as `best_design.toml` holds it.
    let best = record.chosen().unwrap_or(record.baseline());
    let base = Design::baseline_in(&best.space());
    let diff = best.differences();
    if record.chosen().is_none() {
        let _ = writeln!(
            s,
            "| (none chosen yet: the run stopped before the race; `best_design.toml` holds the baseline) | | |"
        );
    } else if diff.is_empty() {
        let _ = writeln!(s, "| (none: the baseline stayed best) | | |");
    }
    for (k, v) in &diff {
        let b = Param::parse(k).map(|p| base.get(p)).unwrap_or(f64::NAN);
        let _ = writeln!(s, "| {k} | {b} | {v:.4} |");
    }
    let _ = writeln!(
        s,
        "\n## Stage 3: held-out objects {:?}, seeds {:?}\n\nEach hand on every held-out pair (rotation: the rotation score, a drop counting its rotation only when negative; sd: the sample standard deviation over the pairs, n − 1).\n",
        cfg.stage3.objects, cfg.stage3.seeds
    );
    let _ = writeln!(
        s,
        "| controller, hand | return (mean ± sd) | rotation score rad (mean ± sd) | drops |\n|---|---|---|---|"
    );
    for (label, ret, rot, drops, n) in cells {
        let (rm, rs) = mean_std(ret);
        let (om, os) = mean_std(rot);
        // The sd of one pair is no spread (0 by its formula): shown as not computed.
        let sd = |x: f64, digits: usize| match stats::why_no_sd(ret.len(), "pair") {
            Some(why) => format!("— ({why})"),
            None => stats::shown(x, "no pairs", |x| format!("{x:.digits$}")),
        };
        let _ = writeln!(
            s,
            "| {label} | {} ± {} | {} ± {} | {drops}/{n} |",
            stats::shown(rm, "no pairs", |x| format!("{x:.1}")),
            sd(rs, 1),
            stats::shown(om, "no pairs", |x| format!("{x:.3}")),
            sd(os, 3),
        );
    }
    let drawn: Vec<String> = html::FIGURES
        .iter()
        .filter(|(name, _)| !omitted.iter().any(|(n, _)| n == name))
        .map(|(name, _)| format!("`{name}.png`"))
        .collect();
    let _ = writeln!(
        s,
        "\nFigures (PNG and SVG, every one on `index.html`): {}. The best hand: `../best_design.toml`, `../best_scene.xml`.",
        drawn.join(", ")
    );
    for (name, why) in omitted {
        let _ = writeln!(s, "\nNot drawn: `{name}`, {why}.");
    }
    Ok(s)
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.filter(|x| x.is_finite())
        .map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "—".into())
}

/// As [`opt`], with the reason a missing value could not be computed.
fn opt_or(v: Option<f64>, digits: usize, why: &str) -> String {
    stats::shown(v.unwrap_or(f64::NAN), why, |x| format!("{x:.digits$}"))
}

/// A confirmation's sample as the table states it: its pairs and objects (a result stored before the objects
/// were counted states its pairs alone).
fn sample(d: &stats::PairedDifference) -> String {
    if d.clusters == 0 {
        format!("n = {}", d.n)
    } else {
        format!("n = {}, {} objects", d.n, d.clusters)
    }
}

/// Stage 1's table: each parameter's pick by posterior mean and its improvement confirmed on fresh pairs.
fn stage1_summary(cfg: &CodesignConfig, results: &[ParamResult]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Objective: **{}** (every evaluation stores both return and rotation, per (object, seed) pair).\n",
        cfg.objective.name()
    );
    let _ = writeln!(
        s,
        "## Stage 1: each parameter alone\n\nEach parameter's value is chosen by the GP's posterior mean over its search, then re-evaluated with the baseline on fresh confirmation pairs. A parameter is active when the confirmed paired improvement is at least δ = {} of |baseline|, its 95 % interval (cluster bootstrap-t, by object) lies above zero and the Wilcoxon p of the objects' mean differences, Holm-adjusted across the {} parameters, is below 0.05 (the stage-3 verdict's test). Power, by object as the test is: the objects a confirmation needs, each with as many pairs as it had (the pairs in brackets), to detect δ·|baseline| at 80 % power, and the smallest improvement its objects could detect (signed-rank test of the objects' means at Holm's first level, 0.05 / parameters; from their observed sd).\n",
        cfg.delta,
        results.iter().filter(|r| r.confirmed.is_some()).count()
    );
    let _ = writeln!(
        s,
        "| parameter | baseline (search pairs) | posterior mean at pick | at value | confirmed baseline | confirmed improvement [95 % CI] | relative | Holm p | objects needed (pairs) | detectable at n (objects) | active |\n|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in results {
        let ci = r
            .confirmed
            .as_ref()
            .map(|d| {
                let ci = if d.ci_lo.is_finite() && d.ci_hi.is_finite() {
                    format!("[{:+.3}, {:+.3}]", d.ci_lo, d.ci_hi)
                } else {
                    format!("[— ({})]", stats::why_uncomputable(d))
                };
                format!("{:+.3} {ci} (n = {})", d.mean, d.n)
            })
            .unwrap_or_else(|| "—".into());
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.param,
            opt(Some(r.baseline_score), 3),
            opt(r.best_score, 3),
            opt(r.best_value, 4),
            opt(r.confirmed_baseline, 3),
            ci,
            r.improvement
                .map(|v| format!("{:+.1}%", 100.0 * v))
                .unwrap_or_else(|| "—".into()),
            opt(r.p_holm, 3),
            match (r.objects_needed, &r.confirmed) {
                (Some(k), Some(d)) => format!(
                    "{k} ({})",
                    (k as f64 * d.n as f64 / d.clusters.max(1) as f64).ceil()
                ),
                _ => "—".into(),
            },
            match (r.detectable, &r.confirmed) {
                (Some(e), Some(d)) => format!("{e:.3} ({})", sample(d)),
                (None, Some(d)) => format!("none ({})", sample(d)),
                _ => "—".into(),
            },
            if r.active { "yes" } else { "no" }
        );
    }
    s
}

/// Stage 2's choice: the top designs by posterior mean and their confirmed means.
fn choice_summary(choice: &run::Choice, cfg: &CodesignConfig) -> String {
    let mut s = String::new();
    let rule = &cfg.confirm.race;
    let _ = writeln!(
        s,
        "\n## Choosing the best: a race on the confirmation pairs\n\nThe candidates of the table, in its order (this dexco: each active parameter's stage-1 pick and the top {} stage-2 designs by posterior mean, then the known designs — the paper's published hand, and the `--start` design if given; runs before 2026-12-24 raced the known designs first), race the incumbent (at first the baseline) on the confirmation pairs ({:?} × seeds {:?}, every hand on the same pairs), looking at {:?} pairs: a challenger more than {} SE (cluster-robust, by object) worse is dropped; it replaces the incumbent when better with the Wilcoxon p of the objects' mean differences < {:.4} on at least {} pairs (a level of {} split over the looks). The final incumbent is the chosen hand. These means chose it and so overstate it: its improvement is estimated on stage 3's held-out pairs. Baseline on {} pairs: {} ± {} (SE); {} evaluations in the race.\n",
        cfg.confirm.top.get(),
        cfg.confirm.objects,
        cfg.confirm.seeds,
        rule.looks,
        rule.drop_z,
        rule.alpha_per_look(),
        rule.min_accept,
        rule.alpha,
        choice.baseline_pairs,
        opt(choice.baseline_confirmed_mean, 3),
        opt_or(choice.baseline_confirmed_se, 3, "one object"),
        choice.evaluations
    );
    let _ = writeln!(
        s,
        "| candidate | design | posterior mean (search) | search mean | race mean ± SE | pairs | race | chosen |\n|---|---|---|---|---|---|---|---|"
    );
    for (k, c) in choice.candidates.iter().enumerate() {
        let design = c
            .design
            .iter()
            .map(|(k, v)| format!("{k} {v:.3}"))
            .collect::<Vec<_>>()
            .join(", ");
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} ± {} | {} | {} | {} |",
            match c.source {
                CandidateSource::Stage2 => format!("stage 2, step {}", c.search_step),
                CandidateSource::Known(KnownHand::Paper) => "the paper's hand".into(),
                CandidateSource::Known(KnownHand::Start) => "the --start design".into(),
                CandidateSource::Stage1(_) => format!("{} pick", c.source),
            },
            design,
            opt(c.posterior_mean, 3),
            opt(c.search_score, 3),
            opt(c.confirmed_mean, 3),
            if c.confirmed_mean.is_some() {
                opt_or(c.confirmed_se, 3, "one object")
            } else {
                opt(c.confirmed_se, 3)
            },
            c.pairs,
            match c.ending {
                Some(run::race::Ending::Dropped) => "dropped",
                Some(run::race::Ending::Accepted) => "replaced the incumbent",
                Some(run::race::Ending::Kept) => "not shown better",
                None => "—",
            },
            if choice.chosen == Some(k) { "yes" } else { "" }
        );
    }
    let _ = writeln!(s, "\n{}", race_choice_text(choice, rule));
    if choice
        .chosen
        .is_some_and(|k| choice.candidates[k].source == CandidateSource::Known(KnownHand::Paper))
    {
        let _ = writeln!(
            s,
            "\n**The chosen hand is the paper's published hand**: nothing the search found beat it in the race."
        );
    }
    if baseline_unbeaten(choice) {
        let _ = writeln!(
            s,
            "\n**No candidate's confirmed mean beat the baseline's**: the chosen design is the best of the candidates, not a hand shown better than the baseline; stage 3 tests it on held-out pairs."
        );
    }
    s
}

/// A candidate as a sentence names it.
fn candidate_text(c: &run::Candidate) -> String {
    match c.source {
        CandidateSource::Stage2 => format!("stage 2's step {}", c.search_step),
        CandidateSource::Known(KnownHand::Paper) => "the paper's published hand".into(),
        CandidateSource::Known(KnownHand::Start) => "the --start design".into(),
        CandidateSource::Stage1(_) => format!("{}'s pick", c.source),
    }
}

/// Which hand the race chose and by which rule, and the search's own best that stage 3 judges beside it.
fn race_choice_text(choice: &run::Choice, rule: &run::race::RaceRule) -> String {
    let chosen = match choice.chosen.map(|k| &choice.candidates[k]) {
        None => "**The race chose the baseline**: no challenger replaced it (a challenger replaces the incumbent only when shown better; ties go to the incumbent).".to_string(),
        Some(c) => {
            let known = matches!(c.source, CandidateSource::Known(_));
            format!(
                "**The race chose {}** by the incumbent rule: it replaced the incumbent of its heat (Wilcoxon p of the objects' mean differences below {:.4} at a look), and no later challenger was shown better than it (ties go to the incumbent).{}",
                candidate_text(c),
                rule.alpha_per_look(),
                if known && choice.candidates.first().is_some_and(|f| matches!(f.source, CandidateSource::Known(_))) {
                    " The known designs raced first in this run, so the search's designs had to be shown better than it to be chosen."
                } else {
                    ""
                }
            )
        }
    };
    let search = match choice.search_best.map(|k| &choice.candidates[k]) {
        Some(c) => format!(
            " **The search's own best**, judged on the held-out pairs beside the chosen hand: {} ({}).",
            candidate_text(c),
            choice.search_best_rule()
        ),
        None if choice
            .candidates
            .iter()
            .any(|c| !matches!(c.source, CandidateSource::Known(_))) =>
        {
            " The search's own best was not named: this run was made before stage 3 judged it."
                .into()
        }
        None => " The search had no candidate of its own.".into(),
    };
    chosen + &search
}

/// Whether candidates were confirmed and none of their confirmed means is above the baseline's.
fn baseline_unbeaten(choice: &run::Choice) -> bool {
    let Some(base) = choice.baseline_confirmed_mean else {
        return false;
    };
    !choice.candidates.is_empty()
        && !choice
            .candidates
            .iter()
            .any(|c| c.confirmed_mean.is_some_and(|m| m > base))
}

/// The stage-2 parameters' importance as the surrogate gives it, with the method named.
pub(super) fn importance_summary(imp: &figures::Stage2Importance) -> String {
    let mut s = String::from("\n## Parameter importance (stage 2's surrogate)\n\n");
    let Some(r) = &imp.result else {
        s.push_str("No stage-2 surrogate (fewer than two stage-2 evaluations, or none a GP could be fitted to).\n");
        return s;
    };
    let _ = writeln!(
        s,
        "Method: {}. `importance.png` draws the same numbers.\n",
        figures::importance_method(r)
    );
    let _ = writeln!(
        s,
        "| parameter | first-order S_i [95 % CI] | total S_Ti [95 % CI] | length-scale (× searched range) [95 % CI] |\n|---|---|---|---|"
    );
    let show = |x: &crate::sensitivity::Estimate, digits: usize| {
        if x.lo.is_finite() {
            format!(
                "{:.digits$} [{:.digits$}, {:.digits$}]",
                x.value, x.lo, x.hi
            )
        } else {
            format!("{:.digits$} (no interval)", x.value)
        }
    };
    for (i, p) in imp.params.iter().enumerate() {
        let _ = writeln!(
            s,
            "| {p} | {} | {} | {} |",
            show(&r.first[i], 2),
            show(&r.total[i], 2),
            show(&r.length_scale[i], 3)
        );
    }
    s
}

/// The columns of stage 3's verdict table, one test per row: what `summary.md` and `index.html` both show.
pub const STAGE3_COLUMNS: [&str; 13] = [
    "controller",
    "comparison",
    "metric",
    "n (objects)",
    "mean difference",
    "95 % CI",
    "one-sided 95 % upper bound",
    "Wilcoxon p",
    "Holm p",
    "wins",
    "detectable at 80 % power",
    "verdict",
    "",
];

/// One test's cells in [`STAGE3_COLUMNS`]'s order.
pub fn stage3_row(t: &run::Stage3Test) -> [String; 13] {
    let d = &t.diff;
    let digits = if t.metric == "return" { 0 } else { 3 };
    let why = stats::why_uncomputable(d);
    let detectable = if t.detectable.is_finite() {
        format!("{:.digits$}", t.detectable)
    } else if t.detectable.is_infinite() {
        "none (too few objects)".into()
    } else {
        format!("— ({why})")
    };
    let signed = |x: f64| format!("{x:+.digits$}");
    [
        controller_name(t.controller).to_uppercase(),
        t.comparison.clone(),
        t.metric_label().into(),
        format!("{} ({})", d.n, d.clusters),
        format!("{:+.digits$}", d.mean),
        stats::interval_shown(d.ci_lo, d.ci_hi, why, signed),
        stats::shown(d.upper95, why, signed),
        format!("{:.3}", d.p),
        format!("{:.3}", t.p_holm),
        format!("{}/{}", d.wins, d.n),
        detectable,
        t.verdict.text().into(),
        String::new(),
    ]
}

/// The row of a comparison this dexco makes that the run's store has no rows for (the search's own best in a
/// run made before it was judged), marked as not run.
fn not_run_row(controller: ControllerKind, comparison: &str) -> [String; 13] {
    let mut row: [String; 13] = Default::default();
    row[0] = controller_name(controller).to_uppercase();
    row[1] = comparison.into();
    row[2] = metric_label("rotation").into();
    for c in row.iter_mut().skip(3).take(9) {
        *c = "—".into();
    }
    row[11] = "not run".into();
    row[12] = "this run was made before stage 3 judged the search's own best".into();
    row
}

/// What stage 3's rules are, in one paragraph.
const STAGE3_RULE: &str = "Per pair: the first hand's score − the second's. The pairs are held-out objects × seeds and the object is the unit drawn: the mean over the pairs, its 95 % interval by the cluster bootstrap-t (10 000 resamples of whole objects with their seeds, studentised with the cluster-robust standard error; — when the objects are too few for one), the one-sided 95 % upper bound from the same bootstrap, the two-sided Wilcoxon signed-rank p of the objects' mean differences, the same p Holm-adjusted across every row of the table, wins (pairs), the smallest mean difference the row detects at 80 % power (the signed-rank test on the objects' means at Holm's strictest level, 0.05 / rows, from their observed sd), and the verdict: better or worse when the interval excludes zero and the Holm-adjusted p is below 0.05, otherwise no difference shown. A comparison of a hand with itself (the race chose the paper's hand: best − paper) or one that repeats another row's two designs is left out. Rotation is the rotation score (rad): a dropped episode counts its rotation only when negative, so dropping never pays; the robustness rows count the rotation turned before the drop instead. Rules and their simulation: docs/statistics.md.";

/// The "no better than" claims of a table, each as what it is: for each rotation row under MPPI against the
/// paper's hand whose verdict is no difference shown, the one-sided 95 % upper bound of the difference, for
/// the two hands tested.
pub fn bounds(tests: &[run::Stage3Test]) -> Vec<String> {
    tests
        .iter()
        .filter(|t| {
            t.controller == ControllerKind::Mppi
                && t.metric == "rotation"
                && t.comparison.ends_with("− paper")
                && t.verdict == crate::stats::Verdict::NoDifferenceShown
                && t.diff.upper95.is_finite()
        })
        .map(|t| {
            let (a, b) = t.comparison.split_once(" − ").unwrap_or((&t.comparison, ""));
            format!(
                "{}: no better than {} by more than {:+.3} rad — a one-sided 95 % upper bound for these two hands on these {} held-out pairs ({} objects), not a bound on any hand the search did not test; the row detects {} rad at 80 % power.",
                hand_text(a),
                hand_text(b),
                t.diff.upper95,
                t.diff.n,
                t.diff.clusters,
                if t.detectable.is_finite() {
                    format!("{:.2}", t.detectable)
                } else {
                    "no difference".into()
                }
            )
        })
        .collect()
}

/// A hand of a comparison's label as a sentence names it.
fn hand_text(hand: &str) -> &'static str {
    match hand {
        "best" => "the chosen hand",
        "paper" => "the paper's hand",
        "baseline" => "the baseline",
        "search best" => "the search's own best",
        _ => "the hand",
    }
}

/// The one-sentence conclusion of a run: the chosen hand under MPPI against the baseline and the paper's hand,
/// in the rotation score (none before stage 3 has run).
pub fn conclusion(tests: &[run::Stage3Test]) -> Option<String> {
    let find = |comparison: &str| {
        tests.iter().find(|t| {
            t.controller == ControllerKind::Mppi
                && t.comparison == comparison
                && t.metric == "rotation"
        })
    };
    let show = |t: &run::Stage3Test, than: &str| {
        format!(
            "{:+.3} rad {than} (95 % CI {}, Holm p {:.3}: {})",
            t.diff.mean,
            stats::interval_shown(
                t.diff.ci_lo,
                t.diff.ci_hi,
                stats::why_uncomputable(&t.diff),
                |x| format!("{x:+.3}")
            ),
            t.p_holm,
            t.verdict.text()
        )
    };
    let Some(best) = find("best − baseline") else {
        // The race kept the baseline: best − baseline is zero by construction and no row.
        let paper = find("paper − baseline")?;
        let mut s = format!(
            "Conclusion (metric: rotation score, rad; MPPI; {} held-out pairs on {} objects): the race kept the baseline; the paper's hand turned the object {}",
            paper.diff.n,
            paper.diff.clusters,
            show(paper, "against it")
        );
        if let Some(p) = find("search best − paper") {
            s.push_str(&format!(
                "; the search's own best turned it {}",
                show(p, "against the paper's hand")
            ));
        }
        s.push('.');
        return Some(s);
    };
    let mut s = format!(
        "Conclusion (metric: rotation score, rad; MPPI; {} held-out pairs on {} objects): the chosen hand turned the object {}",
        best.diff.n,
        best.diff.clusters,
        show(best, "against the baseline")
    );
    if let Some(p) = find("best − paper") {
        s.push_str(&format!(" and {}", show(p, "against the paper's hand")));
    }
    if let Some(p) = find("search best − paper") {
        s.push_str(&format!(
            "; the search's own best turned it {}",
            show(p, "against the paper's hand")
        ));
    }
    s.push('.');
    Some(s)
}

/// Stage 3's verdict table: paired differences on the held-out pairs, the rows this dexco makes that the store
/// lacks marked as not run, and the "no better than" claims as the bounds they are.
pub(super) fn stage3_summary(
    cfg: &CodesignConfig,
    tests: &[run::Stage3Test],
    missing: Option<&str>,
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\n## Stage 3 as a test: paired differences on held-out pairs\n\nHeld-out objects {:?} × seeds {:?}, disjoint from every search and confirmation pair. {STAGE3_RULE}\n",
        cfg.stage3.objects, cfg.stage3.seeds
    );
    let _ = writeln!(
        s,
        "| {} |\n|{}",
        STAGE3_COLUMNS.join(" | "),
        "---|".repeat(STAGE3_COLUMNS.len())
    );
    for t in tests {
        let _ = writeln!(s, "| {} |", stage3_row(t).join(" | "));
    }
    if missing.is_some() {
        let _ = writeln!(
            s,
            "| {} |",
            not_run_row(ControllerKind::Mppi, "search best − paper").join(" | ")
        );
    }
    if let Some(m) = missing {
        let _ = writeln!(s, "\nNot run: {m}.");
    }
    let bounds = bounds(tests);
    if !bounds.is_empty() {
        let _ = writeln!(
            s,
            "\n**No better than, as bounds** (one-sided 95 % upper bounds, cluster bootstrap-t, for the designs tested only):\n"
        );
        for b in bounds {
            let _ = writeln!(s, "- {b}");
        }
    }
    s
}

/// DIAL-MPC against MPPI on the pairs both ran: the paired difference and the two spreads.
pub(super) fn controller_summary(comparisons: &[run::ControllerComparison]) -> String {
    let mut s = String::new();
    if comparisons.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "\n## DIAL-MPC against MPPI on the same held-out pairs\n\nRotation (rad) per pair, DIAL-MPC − MPPI (mean, 95 % interval by the cluster bootstrap-t over objects, Wilcoxon p of the objects' mean differences), and each controller's spread: the standard deviation of rotation over the pairs with its 95 % percentile-bootstrap interval (resampling pairs, not objects), and DIAL-MPC's sd / MPPI's (below 1: DIAL-MPC turns more steadily).\n"
    );
    let _ = writeln!(
        s,
        "| hand | n | DIAL − MPPI | 95 % CI | Wilcoxon p | verdict | sd DIAL (95 % CI) | sd MPPI (95 % CI) | sd ratio (95 % CI) |\n|---|---|---|---|---|---|---|---|---|"
    );
    for c in comparisons {
        let (d, sp) = (&c.diff, &c.spread);
        let why = stats::why_no_spread(sp);
        // A statistic with its interval, `digits` decimals: `—` and why when either could not be computed.
        let with_ci = |x: f64, ci: (f64, f64), digits: usize| {
            let show = |x: f64| format!("{x:.digits$}");
            if x.is_finite() {
                format!(
                    "{} ({})",
                    show(x),
                    stats::interval_shown(ci.0, ci.1, why, show)
                )
            } else {
                format!("— ({why})")
            }
        };
        let _ = writeln!(
            s,
            "| {} | {} | {:+.3} | {} | {:.3} | {} | {} | {} | {} |",
            c.hand,
            d.n,
            d.mean,
            stats::interval_shown(d.ci_lo, d.ci_hi, stats::why_uncomputable(d), |x| format!(
                "{x:+.3}"
            )),
            d.p,
            d.verdict.text(),
            with_ci(sp.sd_a, sp.sd_a_ci, 3),
            with_ci(sp.sd_b, sp.sd_b_ci, 3),
            with_ci(sp.ratio, sp.ratio_ci, 2),
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidate(confirmed: f64) -> run::Candidate {
        run::Candidate {
            search_step: 0,
            source: CandidateSource::Stage2,
            design: Default::default(),
            posterior_mean: Some(1.0),
            search_score: Some(1.0),
            confirmed_mean: Some(confirmed),
            confirmed_se: Some(0.1),
            pairs: 8,
            ending: None,
        }
    }

    #[test]
    fn the_summary_says_when_no_candidate_beat_the_baseline_on_confirmation() {
        let mut choice = run::Choice {
            candidates: vec![candidate(0.7), candidate(0.75)],
            chosen: Some(1),
            baseline_confirmed_mean: Some(0.8),
            ..Default::default()
        };
        assert!(baseline_unbeaten(&choice));
        choice.candidates.push(candidate(0.81));
        assert!(!baseline_unbeaten(&choice));
        choice.candidates.clear();
        assert!(!baseline_unbeaten(&choice), "no candidates: nothing to say");
    }
}
