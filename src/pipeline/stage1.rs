//! Stage 1: each design parameter searched alone (the others at the baseline), the friction parameters over the
//! friction-study objects; each search's pick is confirmed on fresh pairs as soon as its search ends.

use super::search::{SearchSpec, baseline_spec, run_pair, run_search, run_step, settings_for};
use super::{Ctx, PipelineError, confirm};
use crate::bayesopt::Dimension;
use crate::design::Param;
use crate::protocol::{SearchId, Stage1Of};
use crate::run::config::ObjectName;
use crate::run::results::fxhash;
use crate::run::{ParamResult, is_friction, stage1_results};
use crate::settings::ControllerKind;
use crate::store::Evaluation;
use std::collections::VecDeque;
use std::sync::Mutex;

/// The evaluations stage 1's searches make: one per sample of each parameter, and the two baselines.
pub(super) fn evaluations(params: &[Param], samples: usize) -> usize {
    params.len() * samples + 2
}

/// The baselines on the search pairs (side by side when `parallel_designs` ≥ 2), then every parameter's search
/// and the confirmation of its pick, up to `parallel_designs` parameters at once. `tick` sees each search row
/// (not the confirmations).
pub(super) fn search(
    ctx: &Ctx,
    params: &[Param],
    tick: &(dyn Fn(&Evaluation) + Sync),
) -> Result<(), PipelineError> {
    let (cfg, base) = (ctx.cfg, &ctx.base);
    let per_worker = ctx.threads_each(cfg.parallel_designs.get());
    let s1 = settings_for(cfg, &cfg.stage1.mppi, cfg.stage1.steps.get(), per_worker);
    let objects1: &[ObjectName] = &cfg.stage1.objects;
    let objects_f: &[ObjectName] = &cfg.friction_objects;
    let side_by_side = cfg.parallel_designs.get() >= 2;
    let baseline = |of: Stage1Of, objects| {
        let mut spec = baseline_spec(cfg, SearchId::Stage1(of), objects);
        if side_by_side {
            spec.settings.threads = per_worker;
        }
        let row = run_step(ctx, &spec, base, 0, &mut Vec::new)?;
        tick(&row);
        Ok(())
    };
    run_pair(
        side_by_side,
        || baseline(Stage1Of::Baseline, objects1),
        || baseline(Stage1Of::BaselineFriction, objects_f),
    )?;
    let queue = Mutex::new(params.iter().copied().collect::<VecDeque<_>>());
    let failure: Mutex<Option<PipelineError>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..cfg.parallel_designs.get().min(params.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let Some(p) = queue.lock().unwrap_or_else(|e| e.into_inner()).pop_front()
                    else {
                        break;
                    };
                    let spec = SearchSpec {
                        search: SearchId::stage1(p),
                        stage: 1,
                        dims: vec![Dimension::full(p)],
                        objects: if is_friction(p) { objects_f } else { objects1 },
                        seeds: &cfg.stage1.seeds,
                        kind: ControllerKind::Mppi,
                        settings: s1.clone(),
                        objective: cfg.objective,
                    };
                    let seed = cfg.seed ^ fxhash(&spec.search.to_string());
                    let run = run_search(
                        ctx,
                        &spec,
                        base,
                        cfg.stage1.samples.get(),
                        cfg.stage1.random_starts.get(),
                        seed,
                        &[],
                        tick,
                    )
                    .and_then(|rows| confirm::stage1_pick(ctx, p, &rows, &s1));
                    if let Err(e) = run {
                        *failure.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                        break;
                    }
                }
            });
        }
    });
    match failure.into_inner().unwrap_or(None) {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Stage 1's verdict, once its searches and confirmations are stored: each parameter's result (kept with the
/// run as meta `stage1_results`) and the active parameters.
pub(super) fn verdict(ctx: &Ctx) -> Result<(Vec<ParamResult>, Vec<Param>), PipelineError> {
    let cfg = ctx.cfg;
    let rows = crate::run::RunRows::read(ctx.store)?;
    let results = stage1_results(&rows, &cfg.stage1.params, cfg.delta, cfg.objective);
    ctx.store.set_meta(
        "stage1_results",
        &serde_json::to_value(&results).unwrap_or_default(),
    )?;
    let active = results
        .iter()
        .filter(|r| r.active)
        .filter_map(|r| Param::parse(&r.param).ok())
        .collect();
    Ok((results, active))
}
