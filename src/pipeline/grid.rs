//! The damping × friction grid (the paper's Fig. 1): `grid.points`² designs on stage 1's pairs, joint damping
//! and fingertip friction each over its full range, the other parameters at the baseline.

use super::search::{SearchSpec, run_step, settings_for};
use super::{Ctx, PipelineError};
use crate::bayesopt::Dimension;
use crate::design::Param;
use crate::settings::ControllerKind;
use crate::store::Evaluation;

/// The grid's evaluations (0 when it is skipped).
pub(super) fn evaluations(points: usize) -> usize {
    points * points
}

/// Evaluates (or resumes) every point of the grid, row by row. `tick` sees each row.
pub(super) fn run(ctx: &Ctx, tick: &dyn Fn(&Evaluation)) -> Result<(), PipelineError> {
    let cfg = ctx.cfg;
    let n = cfg.grid.points.get();
    let spec = SearchSpec {
        search: crate::protocol::SearchId::Grid,
        stage: 4,
        dims: vec![
            Dimension::full(Param::JointDamping),
            Dimension::full(Param::TipFriction),
        ],
        objects: &cfg.stage1.objects,
        seeds: &cfg.stage1.seeds,
        kind: ControllerKind::Mppi,
        settings: settings_for(
            cfg,
            &cfg.stage1.mppi,
            cfg.stage1.steps.get(),
            cfg.threads.get(),
        ),
        objective: cfg.objective,
    };
    // A point's normalised coordinate on an axis of n points (the middle when there is one).
    let at = |k: usize| {
        if n == 1 {
            0.5
        } else {
            k as f64 / (n - 1) as f64
        }
    };
    for i in 0..n {
        for j in 0..n {
            let row = run_step(ctx, &spec, &ctx.base, (i * n + j) as i64, &mut || {
                vec![at(i), at(j)]
            })?;
            tick(&row);
        }
    }
    Ok(())
}
