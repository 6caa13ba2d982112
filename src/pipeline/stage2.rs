//! Stage 2: the active parameters searched jointly (if none is active, the two whose confirmed improvement was
//! largest), and the baseline on the same pairs.

use super::search::{SearchSpec, run_search, run_step, settings_for};
use super::{Ctx, PipelineError};
use crate::config::{ControllerKind, Settings};
use crate::design::Param;
use crate::run::ParamResult;
use crate::search::Dimension;
use crate::store::Evaluation;

/// The dimensions stage 2 searches: the active parameters, else the two with the largest confirmed
/// improvement.
pub(super) fn dims(results: &[ParamResult], active: &[Param]) -> Vec<Dimension> {
    let dims: Vec<Dimension> = active.iter().map(|p| Dimension::full(*p)).collect();
    if !dims.is_empty() {
        return dims;
    }
    let mut ranked: Vec<&ParamResult> =
        results.iter().filter(|r| r.improvement.is_some()).collect();
    ranked.sort_by(|a, b| {
        b.improvement
            .partial_cmp(&a.improvement)
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    ranked
        .iter()
        .take(2)
        .filter_map(|r| Param::parse(&r.param).ok())
        .map(Dimension::full)
        .collect()
}

/// Stage 2's settings (all rollout threads: one design at a time).
pub(super) fn settings(ctx: &Ctx) -> Settings {
    let cfg = ctx.cfg;
    settings_for(cfg, &cfg.stage2.mppi, cfg.stage2.steps, cfg.threads)
}

fn spec<'a>(ctx: &Ctx<'a>, name: &str, dims: &[Dimension]) -> SearchSpec<'a> {
    let cfg = ctx.cfg;
    SearchSpec {
        name: name.into(),
        stage: 2,
        dims: dims.to_vec(),
        objects: &cfg.stage2.objects,
        seeds: &cfg.stage2.seeds,
        kind: ControllerKind::Mppi,
        settings: settings(ctx),
        objective: cfg.objective,
    }
}

/// The joint search over `dims` (no rows when there is nothing to search). `tick` sees each row.
pub(super) fn search(
    ctx: &Ctx,
    dims: &[Dimension],
    tick: &dyn Fn(&Evaluation),
) -> Result<Vec<Evaluation>, PipelineError> {
    if dims.is_empty() {
        return Ok(vec![]);
    }
    let cfg = ctx.cfg;
    run_search(
        ctx.store,
        &spec(ctx, "stage2", dims),
        &ctx.base,
        cfg.stage2.samples,
        cfg.stage2.random_starts,
        cfg.seed ^ 2,
        tick,
    )
}

/// The baseline on stage 2's pairs.
pub(super) fn baseline(ctx: &Ctx) -> Result<Evaluation, PipelineError> {
    run_step(
        ctx.store,
        &spec(ctx, "stage2/baseline", &[]),
        &ctx.base,
        0,
        &mut Vec::new,
    )
}
