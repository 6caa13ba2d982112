//! Confirmation: designs a search picked, re-evaluated with the baseline on fresh (object, seed) pairs that no
//! search used, so that a pick is judged on pairs it was not chosen on.

use super::search::{run_fixed, run_pair};
use super::{Ctx, PipelineError};
use crate::config::{ControllerKind, Settings};
use crate::design::{Design, Param};
use crate::run::{
    Candidate, Choice, ParamResult, design_from_row, is_friction, ranked_by_posterior,
};
use crate::store::Evaluation;

/// A stage-1 search's pick (its best posterior mean) on the confirmation pairs (the friction parameters' on the
/// friction objects), as `confirm1/<param>`.
pub(super) fn stage1_pick(
    ctx: &Ctx,
    p: Param,
    rows: &[Evaluation],
    settings: &Settings,
) -> Result<(), PipelineError> {
    let Some(&(i, _)) = ranked_by_posterior(rows).first() else {
        return Ok(());
    };
    let chosen = design_from_row(&rows[i]);
    let cfg = ctx.cfg;
    let objects: &[String] = if is_friction(p) {
        &cfg.friction_objects
    } else {
        &cfg.confirm.objects
    };
    on_fresh_pairs(
        ctx,
        &format!("confirm1/{}", p.name()),
        0,
        &chosen,
        objects,
        settings,
    )
    .map(|_| ())
}

/// Evaluates `design` as step `step` of confirmation search `name`, with MPPI, on `objects` × the
/// confirmation seeds.
fn on_fresh_pairs(
    ctx: &Ctx,
    name: &str,
    step: i64,
    design: &Design,
    objects: &[String],
    settings: &Settings,
) -> Result<Evaluation, PipelineError> {
    run_fixed(
        ctx.store,
        name,
        5,
        step,
        design,
        &ctx.base,
        objects,
        &ctx.cfg.confirm.seeds,
        ControllerKind::Mppi,
        settings,
        ctx.cfg.objective,
    )
}

/// The baseline on both sets of stage-1 confirmation pairs: with all rollout threads one after the other, or,
/// when `parallel_designs` ≥ 2, side by side with `threads / parallel_designs` each (threads do not change
/// results, SPEC §10).
pub(super) fn stage1_baselines(ctx: &Ctx, settings: &Settings) -> Result<(), PipelineError> {
    let cfg = ctx.cfg;
    let side_by_side = cfg.parallel_designs >= 2;
    let mut settings = settings.clone();
    if side_by_side {
        settings.threads = (cfg.threads / cfg.parallel_designs).max(1);
    }
    let settings = &settings;
    run_pair(
        side_by_side,
        || {
            on_fresh_pairs(
                ctx,
                "confirm1/baseline",
                0,
                &ctx.base,
                &cfg.confirm.objects,
                settings,
            )
        },
        || {
            on_fresh_pairs(
                ctx,
                "confirm1/baseline-friction",
                0,
                &ctx.base,
                &cfg.friction_objects,
                settings,
            )
        },
    )?;
    Ok(())
}

/// Chooses the best design: the top `confirm.top` designs of stage 2 by posterior mean and each active
/// parameter's stage-1 pick, each re-evaluated with the baseline on the confirmation pairs; the best confirmed
/// mean wins (the baseline when none ran). The stage-1 picks are candidates because a short, noisy joint
/// search can drop what stage 1 confirmed: the third `study` run's stage 2 ranked joint damping 0.25 first
/// (posterior means 1.004–1.010 across its top three) while stage 1's pick, damping 0.57, had confirmed +0.357
/// rad [+0.090, +0.612] on the same pairs. The choice is kept with the run as meta `choice`.
pub(super) fn choose(
    ctx: &Ctx,
    rows2: &[Evaluation],
    results: &[ParamResult],
    settings: &Settings,
) -> Result<(Choice, Design), PipelineError> {
    let (cfg, store, base) = (ctx.cfg, ctx.store, &ctx.base);
    let fixed = |name: &str, step: i64, design: &Design| {
        on_fresh_pairs(ctx, name, step, design, &cfg.confirm.objects, settings)
    };
    let ranked = ranked_by_posterior(rows2);
    let mut candidates = Vec::new();
    let confirm_base = fixed("confirm2/baseline", 0, base)?;
    for (k, &(i, posterior)) in ranked.iter().take(cfg.confirm.top).enumerate() {
        let design = design_from_row(&rows2[i]);
        let row = fixed("confirm2/candidate", k as i64, &design)?;
        candidates.push(Candidate {
            search_step: rows2[i].step,
            source: String::new(),
            design: design.differences(),
            posterior_mean: posterior,
            search_score: rows2[i].score,
            confirmed_mean: row.score,
            confirmed_se: row.score_se,
        });
    }
    for (k, (r, design)) in stage1_picks(results, base)?.into_iter().enumerate() {
        let row = fixed("confirm2/stage1-pick", k as i64, &design)?;
        candidates.push(Candidate {
            search_step: -1,
            source: format!("stage1/{}", r.param),
            design: design.differences(),
            posterior_mean: r.best_score.unwrap_or(f64::NAN),
            search_score: None,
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
    Ok((choice, best))
}

/// Each active parameter's stage-1 pick as a design: the baseline with that one parameter at its chosen value.
fn stage1_picks<'a>(
    results: &'a [ParamResult],
    base: &Design,
) -> Result<Vec<(&'a ParamResult, Design)>, PipelineError> {
    results
        .iter()
        .filter(|r| r.active)
        .filter_map(|r| Some((r, Param::parse(&r.param).ok()?, r.best_value?)))
        .map(|(r, p, value)| {
            base.with(p, value)
                .map(|d| (r, d))
                .map_err(|e| PipelineError::Config(e.to_string()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_active_parameters_stage_one_picks_are_candidates() {
        let base = Design::baseline();
        let results = [
            ParamResult::picked("joint_damping", Some(0.57), true),
            ParamResult::picked("tip_friction", Some(0.9), false),
            ParamResult::picked("tip_length_scale", Some(1.6), true),
            ParamResult::picked("kp", None, true),
        ];
        let picks = stage1_picks(&results, &base).unwrap();
        let names: Vec<&str> = picks.iter().map(|(r, _)| r.param.as_str()).collect();
        assert_eq!(names, ["joint_damping", "tip_length_scale"]);
        // Each pick changes its own parameter only.
        let damping = &picks[0].1;
        assert_eq!(damping.get(Param::JointDamping), 0.57);
        assert_eq!(
            damping.get(Param::TipFriction),
            base.get(Param::TipFriction)
        );
        let lengths = picks[1].1.differences();
        assert!(
            lengths.keys().all(|k| k.starts_with("tip_length_scale")) && lengths.len() == 4,
            "{lengths:?}"
        );
    }
}
