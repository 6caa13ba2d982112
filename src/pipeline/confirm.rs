//! Confirmation: designs a search picked, re-evaluated with the baseline on fresh (object, seed) pairs that no
//! search used, so that a pick is judged on pairs it was not chosen on.

use super::search::{Fixed, run_pair};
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
        &chosen,
        objects,
        settings,
    )
    .run(ctx.store, 0)
    .map(|_| ())
}

/// `design` as a row of confirmation search `name`, with MPPI, on `objects` × the confirmation seeds.
fn on_fresh_pairs<'c>(
    ctx: &'c Ctx,
    name: &str,
    design: &Design,
    objects: &'c [String],
    settings: &Settings,
) -> Fixed<'c> {
    Fixed::new(
        name,
        5,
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
/// results).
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
                &ctx.base,
                &cfg.confirm.objects,
                settings,
            )
            .run(ctx.store, 0)
        },
        || {
            on_fresh_pairs(
                ctx,
                "confirm1/baseline-friction",
                &ctx.base,
                &cfg.friction_objects,
                settings,
            )
            .run(ctx.store, 0)
        },
    )?;
    Ok(())
}

/// Chooses the best design: the top `confirm.top` designs of stage 2 by posterior mean and each active
/// parameter's stage-1 pick, each re-evaluated with the baseline on the confirmation pairs (a pick's stage-1
/// confirmation row stands in where it is the same evaluation: [`confirmed_pick`]); the best confirmed mean
/// wins (the baseline when none ran). The stage-1 picks are candidates because a short, noisy joint search can
/// drop what stage 1 confirmed: the third `study` run's stage 2 ranked joint damping 0.25 first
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
        on_fresh_pairs(ctx, name, design, &cfg.confirm.objects, settings).run(store, step)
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
        let row = confirmed_pick(ctx, &r.param, k as i64, &design, settings)?;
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

/// Stage-1 pick `design` (of parameter `param`) on the confirmation pairs: its `confirm1/<param>` row when that
/// row is the very evaluation this would make, else evaluated as step `k` of `confirm2/stage1-pick` (`k` is the
/// pick's place among the active parameters, so a store written before picks were reused resumes at its steps).
///
/// For a parameter other than friction the confirm1 row is that evaluation whenever stage 1 and stage 2 drive
/// the hand alike (MPPI settings and episode length; the `quick` and `study` presets do, `paper` gives stage 2
/// other MPPI settings): the pick is the design that row evaluated, on the same pairs (`confirm.objects` ×
/// `confirm.seeds`); re-running it would spend `confirm.objects.len() × confirm.seeds.len()` episodes on the
/// same numbers. A friction parameter's confirm1 row ran on the `friction_objects` instead (beside
/// `confirm1/baseline-friction`): fingertip friction acts through the object's own friction (hand–object
/// contacts use their geometric mean), so stage 1 searches and judges it over objects whose friction varies,
/// as the paper's friction study does, while the candidates here are compared with each other and with
/// `confirm2/baseline` on the confirmation objects. [`Fixed::is_done_as`] checks the stored row rather than
/// these reasons, so any difference (pairs, settings, design) means a new evaluation.
fn confirmed_pick(
    ctx: &Ctx,
    param: &str,
    k: i64,
    design: &Design,
    settings: &Settings,
) -> Result<Evaluation, PipelineError> {
    let pick = on_fresh_pairs(
        ctx,
        "confirm2/stage1-pick",
        design,
        &ctx.cfg.confirm.objects,
        settings,
    );
    match ctx.store.get(&format!("confirm1/{param}"), 0)? {
        Some(row) if pick.is_done_as(&row)? => Ok(row),
        _ => pick.run(ctx.store, k),
    }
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
    use crate::run::config::CodesignConfig;
    use crate::store::Store;

    /// Runs `test` on a fresh store with the quick preset on one confirmation pair and one friction object, and
    /// MPPI settings small enough that a real evaluation takes a moment (4 sampled sequences over 4 steps, 5
    /// control steps, one rollout thread).
    fn on_small_run(test: impl FnOnce(&Ctx, &Settings)) {
        let mut cfg = CodesignConfig::preset("quick").unwrap();
        cfg.confirm.objects = vec!["set10:3".into()];
        cfg.confirm.seeds = vec![500];
        cfg.friction_objects = vec!["set10:0".into()];
        let mut mppi = cfg.stage1.mppi.clone();
        (mppi.samples, mppi.horizon, mppi.knots) = (4, 4, 2);
        let settings = super::super::search::settings_for(&cfg, &mppi, 5, 1);
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let ctx = Ctx {
            cfg: &cfg,
            store: &store,
            base: cfg.evaluator.hand(),
        };
        test(&ctx, &settings);
    }

    /// `design` evaluated as parameter `param`'s stage-1 confirmation (`confirm1/<param>`), on `objects`.
    fn confirm1(
        ctx: &Ctx,
        param: &str,
        design: &Design,
        objects: &[String],
        settings: &Settings,
    ) -> Evaluation {
        let name = format!("confirm1/{param}");
        let row = on_fresh_pairs(ctx, &name, design, objects, settings)
            .run(ctx.store, 0)
            .unwrap();
        assert!(row.score.is_some(), "{row:?}");
        row
    }

    #[test]
    fn a_stage_one_pick_reuses_its_confirm1_evaluation_when_it_is_the_same() {
        on_small_run(|ctx, settings| {
            let design = ctx.base.with(Param::JointDamping, 0.57).unwrap();
            let first = confirm1(
                ctx,
                "joint_damping",
                &design,
                &ctx.cfg.confirm.objects,
                settings,
            );
            // Stage 2's settings with other rollout threads: the same evaluation (threads do not change
            // results).
            let mut stage2 = settings.clone();
            stage2.threads = 2;
            let pick = confirmed_pick(ctx, "joint_damping", 0, &design, &stage2).unwrap();
            assert_eq!(pick.search, "confirm1/joint_damping");
            assert_eq!(
                (pick.score, pick.score_se, &pick.pair_values),
                (first.score, first.score_se, &first.pair_values)
            );
            assert_eq!(ctx.store.all().unwrap().len(), 1, "no new evaluation");
        });
    }

    #[test]
    fn a_stage_one_pick_is_evaluated_again_on_other_pairs_or_settings() {
        on_small_run(|ctx, settings| {
            let cfg = ctx.cfg;
            // A friction parameter's confirm1 row ran on the friction objects, the candidates run on the
            // confirmation objects.
            let friction = ctx.base.with(Param::TipFriction, 0.7).unwrap();
            confirm1(
                ctx,
                "tip_friction",
                &friction,
                &cfg.friction_objects,
                settings,
            );
            let pick = confirmed_pick(ctx, "tip_friction", 0, &friction, settings).unwrap();
            assert_eq!(
                (pick.search.as_str(), pick.step),
                ("confirm2/stage1-pick", 0)
            );
            assert_eq!(pick.objects, cfg.confirm.objects);
            assert!(pick.score.is_some(), "{pick:?}");
            // Another stage-2 controller (the paper preset's stage 2 samples fewer sequences than its stage 1).
            let damping = ctx.base.with(Param::JointDamping, 0.57).unwrap();
            confirm1(
                ctx,
                "joint_damping",
                &damping,
                &cfg.confirm.objects,
                settings,
            );
            let mut stage2 = settings.clone();
            stage2.mppi.samples = 3;
            let pick = confirmed_pick(ctx, "joint_damping", 1, &damping, &stage2).unwrap();
            assert_eq!(
                (pick.search.as_str(), pick.step),
                ("confirm2/stage1-pick", 1)
            );
            assert_eq!(pick.controller["settings"]["samples"], 3);
            assert_eq!(ctx.store.all().unwrap().len(), 4);
        });
    }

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
