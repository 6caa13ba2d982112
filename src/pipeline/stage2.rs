//! Stage 2: the active parameters searched jointly (if none is active, the two others whose confirmed
//! improvement was largest) with those the config always searches, and the baseline on the same pairs.

use super::search::{SearchSpec, coords_of, run_search, run_step, settings_for};
use super::{Ctx, PipelineError};
use crate::bayesopt::Dimension;
use crate::design::{Design, Param};
use crate::protocol::SearchId;
use crate::run::ParamResult;
use crate::settings::{ControllerKind, Settings};
use crate::store::Evaluation;

/// The dimensions stage 2 searches: the active parameters, else the two with the largest confirmed
/// improvement among those it does not always search (two that were among `always` would add no dimension);
/// then each of `always` (the config's `stage2.params`) that is not among them.
pub(super) fn dims(results: &[ParamResult], active: &[Param], always: &[Param]) -> Vec<Dimension> {
    let mut params: Vec<Param> = active.to_vec();
    if params.is_empty() {
        let mut ranked: Vec<(Param, f64)> = results
            .iter()
            .filter_map(|r| Some((Param::parse(&r.param).ok()?, r.improvement?)))
            .filter(|(p, _)| !always.contains(p))
            .collect();
        ranked.sort_by(|a, b| b.1.partial_cmp(&a.1).unwrap_or(std::cmp::Ordering::Equal));
        params.extend(ranked.iter().take(2).map(|&(p, _)| p));
    }
    for p in always {
        if !params.contains(p) {
            params.push(*p);
        }
    }
    params.into_iter().map(Dimension::full).collect()
}

/// Stage 2's settings (all rollout threads: one design at a time).
pub(super) fn settings(ctx: &Ctx) -> Settings {
    let cfg = ctx.cfg;
    settings_for(
        cfg,
        &cfg.stage2.mppi,
        cfg.stage2.steps.get(),
        cfg.threads.get(),
    )
}

fn spec<'a>(ctx: &Ctx<'a, '_>, search: SearchId, dims: &[Dimension]) -> SearchSpec<'a> {
    let cfg = ctx.cfg;
    SearchSpec {
        search,
        stage: 2,
        dims: dims.to_vec(),
        objects: &cfg.stage2.objects,
        seeds: &cfg.stage2.seeds,
        kind: ControllerKind::Mppi,
        settings: settings(ctx),
        objective: cfg.objective,
    }
}

/// Stage 2's first point: every dimension at stage 1's chosen value for it (the baseline's value where stage 1
/// chose none), in normalised coordinates. Without it the joint search starts from random points only and can
/// miss what stage 1 found: the first `study` run's five random stage-2 starts over joint damping all fell
/// above 3.9 N·m·s/rad and EI stayed at 3.1–3.3, while stage 1's confirmed value was 0.53.
pub(super) fn warm_start(results: &[ParamResult], dims: &[Dimension], base: &Design) -> Vec<f64> {
    let mut chosen = base.clone();
    for d in dims {
        if let Some(v) = results
            .iter()
            .find(|r| r.param == d.param.name())
            .and_then(|r| r.best_value)
        {
            let _ = chosen.set(d.param, v);
        }
    }
    coords(&chosen, dims)
}

/// `design`'s normalised coordinates over `dims` ([`coords_of`]), held to the search box.
fn coords(design: &Design, dims: &[Dimension]) -> Vec<f64> {
    coords_of(design, dims)
        .into_iter()
        .map(|x| x.clamp(0.0, 1.0))
        .collect()
}

/// Stage 2's first points: stage 1's choices ([`warm_start`]), then each known design (the paper's hand, a
/// `--start` design) projected onto the searched dimensions, each point once. A known hand's neighbourhood is
/// where a better hand is most likely: the earlier `study` runs' paper hand beat every hand the search found.
pub(super) fn first_points(
    results: &[ParamResult],
    dims: &[Dimension],
    base: &Design,
    known: &[Design],
) -> Vec<Vec<f64>> {
    let mut points = vec![warm_start(results, dims, base)];
    for design in known {
        let x = coords(design, dims);
        if !points.contains(&x) {
            points.push(x);
        }
    }
    points
}

/// The joint search over `dims` (no rows when there is nothing to search), its first points at stage 1's
/// choices and the known designs ([`first_points`]). `tick` sees each row.
pub(super) fn search(
    ctx: &Ctx,
    dims: &[Dimension],
    results: &[ParamResult],
    tick: &dyn Fn(&Evaluation),
) -> Result<Vec<Evaluation>, PipelineError> {
    if dims.is_empty() {
        return Ok(vec![]);
    }
    let cfg = ctx.cfg;
    let known: Vec<Design> = ctx.known_designs()?.into_iter().map(|(_, d)| d).collect();
    run_search(
        ctx,
        &spec(ctx, SearchId::Stage2, dims),
        &ctx.base,
        cfg.stage2.samples.get(),
        cfg.stage2.random_starts.get(),
        cfg.seed ^ 2,
        &first_points(results, dims, &ctx.base, &known),
        tick,
    )
}

/// The baseline on stage 2's pairs.
pub(super) fn baseline(ctx: &Ctx) -> Result<Evaluation, PipelineError> {
    run_step(
        ctx,
        &spec(ctx, SearchId::Stage2Baseline, &[]),
        &ctx.base,
        0,
        &mut Vec::new,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stage_two_starts_at_stage_one_choices() {
        let base = Design::default();
        let dims = [
            Dimension::full(Param::JointDamping),
            Dimension::full(Param::Kp),
        ];
        // Stage 1 chose joint damping 0.53 of 0…10; kp was not searched: the baseline's kp.
        let x = warm_start(
            &[ParamResult::picked("joint_damping", Some(0.53), true)],
            &dims,
            &base,
        );
        assert!((x[0] - 0.053).abs() < 1e-12, "{x:?}");
        let kp = dims[1].value(x[1]);
        assert!((kp - base.get(Param::Kp)).abs() < 1e-9, "{kp}");
        // A design built from the warm start carries those values.
        let d = crate::bayesopt::design_at(&base, &dims, &x).unwrap();
        assert!((d.get(Param::JointDamping) - 0.53).abs() < 1e-9);
    }

    #[test]
    fn stage_two_searches_the_active_parameters_then_those_the_config_always_searches() {
        let names = |dims: Vec<Dimension>| dims.iter().map(|d| d.param.name()).collect::<Vec<_>>();
        let levers = [Param::TipFriction, Param::TipLengthScaleAll];
        let active = [Param::PalmWidthScale, Param::TipFriction];
        assert_eq!(
            names(dims(&[], &active, &levers)),
            ["palm_width_scale", "tip_friction", "tip_length_scale"]
        );
        // None active: the two largest confirmed improvements, then the levers.
        let mut a = ParamResult::picked("thumb_opposition", Some(0.3), false);
        a.improvement = Some(0.4);
        let mut b = ParamResult::picked("finger_count", Some(3.0), false);
        b.improvement = Some(0.2);
        let mut c = ParamResult::picked("kp", Some(20.0), false);
        c.improvement = Some(-0.1);
        assert_eq!(
            names(dims(&[c.clone(), b.clone(), a.clone()], &[], &levers)),
            [
                "thumb_opposition",
                "finger_count",
                "tip_friction",
                "tip_length_scale"
            ]
        );
        // The levers ranked first add no dimension: the two best of the others are searched beside them.
        let mut d = ParamResult::picked("tip_length_scale", Some(1.8), false);
        d.improvement = Some(0.9);
        assert_eq!(
            names(dims(&[d, c.clone(), b.clone(), a.clone()], &[], &levers)),
            [
                "thumb_opposition",
                "finger_count",
                "tip_friction",
                "tip_length_scale"
            ]
        );
        assert!(dims(&[], &[], &[]).is_empty());
    }

    #[test]
    fn stage_two_also_starts_at_the_papers_hand_over_the_searched_dimensions() {
        let base = Design::default();
        let dims = [
            Dimension::full(Param::TipFriction),
            Dimension::full(Param::JointDamping),
        ];
        let results = [ParamResult::picked("tip_friction", Some(1.4), true)];
        let paper = super::super::paper_best(&base, &crate::hands::HandSpec::allegro());
        let points = first_points(&results, &dims, &base, &[paper.clone(), paper]);
        assert_eq!(points.len(), 2, "the paper's hand once: {points:?}");
        let d = crate::bayesopt::design_at(&base, &dims, &points[1]).unwrap();
        assert!((d.get(Param::TipFriction) - 0.70).abs() < 1e-9);
        // Damping is not one of the paper's changes: the baseline's.
        assert!((d.get(Param::JointDamping) - base.get(Param::JointDamping)).abs() < 1e-9);
    }
}
