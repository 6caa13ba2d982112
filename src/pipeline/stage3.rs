//! Stage 3: MPPI, then DIAL-MPC, on the best design, the baseline and (as a reference) the paper's best hand,
//! one row per held-out (object, seed) pair.

use super::search::{Fixed, settings_for};
use super::{Ctx, PipelineError};
use crate::config::ControllerKind;
use crate::design::{Design, Param};
use crate::store::Evaluation;

/// The paper's reported best hand (fingertip friction 0.70, contact time constant 0.075 s, fingertips 2.1×),
/// on the evaluator's hand: the reference row of stage 3.
pub fn paper_best(base: &Design) -> Design {
    let mut d = base.clone();
    for (name, v) in [
        ("tip_friction", 0.70),
        ("tip_solref_timeconst", 0.075),
        ("tip_length_scale", 2.1),
    ] {
        if let Ok(p) = Param::parse(name) {
            let _ = d.set(p, v);
        }
    }
    d
}

fn kind_name(kind: ControllerKind) -> &'static str {
    match kind {
        ControllerKind::Dial => "dial",
        ControllerKind::Mppi => "mppi",
    }
}

/// One search of stage 3: a hand under one controller on its held-out pairs.
pub(super) struct Cell {
    /// `stage3/<hand>/<controller>`.
    name: String,
    design: Design,
    kind: ControllerKind,
    pairs: Vec<(String, u64)>,
}

/// Stage 3's cells in the order they run: MPPI's, then DIAL-MPC's (on the first `dial_pairs` pairs only when
/// that is set), each for the best hand, the baseline and the paper's hand.
pub(super) fn cells(ctx: &Ctx, best: &Design) -> Vec<Cell> {
    let f = &ctx.cfg.stage3;
    let mut hands = vec![("best", best.clone()), ("baseline", ctx.base.clone())];
    if f.paper_reference {
        hands.push(("paper", paper_best(&ctx.base)));
    }
    let pairs: Vec<(String, u64)> = f
        .objects
        .iter()
        .flat_map(|o| f.seeds.iter().map(move |s| (o.clone(), *s)))
        .collect();
    let limit = |kind: ControllerKind| match kind {
        ControllerKind::Dial if f.dial_pairs > 0 => f.dial_pairs.min(pairs.len()),
        _ => pairs.len(),
    };
    let mut cells = Vec::new();
    for kind in [ControllerKind::Mppi, ControllerKind::Dial] {
        for (label, design) in &hands {
            cells.push(Cell {
                name: format!("stage3/{label}/{}", kind_name(kind)),
                design: design.clone(),
                kind,
                pairs: pairs[..limit(kind)].to_vec(),
            });
        }
    }
    cells
}

/// The evaluations of `cells`: one per held-out pair of each.
pub(super) fn evaluations(cells: &[Cell]) -> usize {
    cells.iter().map(|c| c.pairs.len()).sum()
}

/// Evaluates (or resumes) every cell, one row per pair. `tick` sees each row.
pub(super) fn run(
    ctx: &Ctx,
    cells: &[Cell],
    tick: &dyn Fn(&Evaluation),
) -> Result<(), PipelineError> {
    let (cfg, f) = (ctx.cfg, &ctx.cfg.stage3);
    for cell in cells {
        let mut settings = settings_for(cfg, &f.mppi, f.steps, cfg.threads);
        settings.dial = f.dial.clone();
        for (step, (o, s)) in cell.pairs.iter().enumerate() {
            let row = Fixed::new(
                &cell.name,
                3,
                &cell.design,
                &ctx.base,
                std::slice::from_ref(o),
                std::slice::from_ref(s),
                cell.kind,
                &settings,
                cfg.objective,
            )
            .run(ctx.store, step as i64)?;
            tick(&row);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_hand_is_the_evaluators_hand_with_the_papers_three_values() {
        let d = paper_best(&Design::baseline());
        let diff = d.differences();
        assert_eq!(diff.get("tip_friction"), Some(&0.70));
        assert_eq!(diff.get("tip_solref_timeconst"), Some(&0.075));
        assert_eq!(diff.get("tip_length_scale.ff"), Some(&2.1));
    }
}
