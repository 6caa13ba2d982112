//! Stage 3: MPPI, then DIAL-MPC, on the best design, the baseline and (as a reference) the paper's best hand,
//! one row per held-out (object, seed) pair.

use super::search::{Fixed, settings_for};
use super::{Ctx, PipelineError, in_parallel};
use crate::design::{Design, Param};
use crate::protocol::{SearchId, Stage3Hand};
use crate::run::config::ObjectName;
use crate::settings::ControllerKind;
use crate::store::Evaluation;

/// The paper's reported best hand (fingertip friction 0.70, contact time constant 0.075 s, fingertips 2.1×),
/// on the evaluator's hand: the reference row of stage 3.
pub fn paper_best(base: &Design, hand: &crate::hands::HandSpec) -> Design {
    let mut d = base.clone();
    for (name, v) in [
        ("tip_friction", 0.70),
        ("tip_solref_timeconst", 0.075),
        ("tip_length_scale", 2.1),
    ] {
        if let Ok(p) = Param::parse(name)
            && hand.applies(p)
        {
            let _ = d.set(p, v);
        }
    }
    d
}

/// One search of stage 3: a hand under one controller on its held-out pairs.
pub(super) struct Cell {
    /// [`SearchId::Stage3`] of its hand and controller.
    search: SearchId,
    design: Design,
    kind: ControllerKind,
    pairs: Vec<(ObjectName, u64)>,
}

/// The held-out pairs DIAL-MPC runs on: the first `n` (0: all) in seed-major order — every object with the first
/// seed, then every object with the next — so that a subset spreads over the objects before it repeats one.
pub fn dial_pairs(objects: &[ObjectName], seeds: &[u64], n: usize) -> Vec<(ObjectName, u64)> {
    let all: Vec<(ObjectName, u64)> = seeds
        .iter()
        .flat_map(|s| objects.iter().map(move |o| (o.clone(), *s)))
        .collect();
    let n = if n == 0 { all.len() } else { n.min(all.len()) };
    all[..n].to_vec()
}

/// Stage 3's cells in the order they run: MPPI's for the best hand, the baseline, the paper's hand and the
/// search's own best (when the search had a candidate) on every held-out pair; then DIAL-MPC's for the best
/// hand and the baseline on [`dial_pairs`] (a DIAL-MPC episode costs ~10–30× an MPPI one, so its check spends
/// its pairs on the verdict that matters: best − baseline), and with `dial_against_paper` the paper's hand and
/// the search's own best too. The search's best that is the chosen hand copies
/// the chosen hand's rows ([`run`]'s twins) and costs nothing.
pub(super) fn cells(ctx: &Ctx, best: &Design, search_best: Option<&Design>) -> Vec<Cell> {
    let f = &ctx.cfg.stage3;
    let mut hands = vec![
        (Stage3Hand::Best, best.clone()),
        (Stage3Hand::Baseline, ctx.base.clone()),
    ];
    if f.paper_reference {
        hands.push((Stage3Hand::Paper, paper_best(&ctx.base, &ctx.hand)));
    }
    if let Some(d) = search_best {
        hands.push((Stage3Hand::SearchBest, d.clone()));
    }
    let pairs: Vec<(ObjectName, u64)> = f
        .objects
        .iter()
        .flat_map(|o| f.seeds.iter().map(move |s| (o.clone(), *s)))
        .collect();
    let dial = dial_pairs(&f.objects, &f.seeds, f.dial_pairs);
    let kinds: &[ControllerKind] = if f.dial_check {
        &[ControllerKind::Mppi, ControllerKind::Dial]
    } else {
        &[ControllerKind::Mppi]
    };
    let mut cells = Vec::new();
    for &kind in kinds {
        for &(hand, ref design) in &hands {
            if kind == ControllerKind::Dial
                && !f.dial_against_paper
                && matches!(hand, Stage3Hand::Paper | Stage3Hand::SearchBest)
            {
                continue;
            }
            cells.push(Cell {
                search: SearchId::stage3(hand, kind),
                design: design.clone(),
                kind,
                pairs: match kind {
                    ControllerKind::Mppi => pairs.clone(),
                    ControllerKind::Dial => dial.clone(),
                },
            });
        }
    }
    cells
}

/// The evaluations of `cells`: one per held-out pair of each.
pub(super) fn evaluations(cells: &[Cell]) -> usize {
    cells.iter().map(|c| c.pairs.len()).sum()
}

/// Evaluates (or resumes) every cell, one row per pair, `parallel_designs` rows at once (each on `threads /
/// parallel_designs` rollout threads: two one-thread DIAL-MPC episodes side by side turn out more episodes per
/// hour than one on two threads, whose diffusion steps wait for each other's slowest rollout). A cell whose
/// hand, controller and pairs are an earlier cell's (the chosen hand is the baseline or the paper's hand) takes
/// that cell's rows rather than running the same deterministic episodes again, so the twins run after the
/// cells they copy. `tick` sees each row.
pub(super) fn run(
    ctx: &Ctx,
    cells: &[Cell],
    tick: &(dyn Fn(&Evaluation) + Sync),
) -> Result<(), PipelineError> {
    let (cfg, f) = (ctx.cfg, &ctx.cfg.stage3);
    let parallel = cfg.parallel_designs.get();
    let mut settings = settings_for(cfg, &f.mppi, f.steps.get(), ctx.threads_each(parallel));
    settings.dial = f.dial.clone();
    let twins: Vec<Option<SearchId>> = cells
        .iter()
        .enumerate()
        .map(|(i, cell)| {
            cells[..i]
                .iter()
                .find(|c| {
                    c.kind == cell.kind
                        && c.pairs == cell.pairs
                        && c.design.to_map() == cell.design.to_map()
                })
                .map(|t| t.search)
        })
        .collect();
    // MPPI's cells, then DIAL-MPC's, so that MPPI's verdict is whole before the long DIAL-MPC episodes begin;
    // within each, the twins after the cells they copy.
    let phases = [ControllerKind::Mppi, ControllerKind::Dial]
        .into_iter()
        .flat_map(|kind| [(kind, false), (kind, true)]);
    for (kind, twin_phase) in phases {
        let jobs: Vec<(usize, usize)> = cells
            .iter()
            .enumerate()
            .filter(|(i, c)| c.kind == kind && twins[*i].is_some() == twin_phase)
            .flat_map(|(i, c)| (0..c.pairs.len()).map(move |k| (i, k)))
            .collect();
        in_parallel(parallel, jobs.len(), |j| {
            let (i, k) = jobs[j];
            let (cell, (o, s)) = (&cells[i], &cells[i].pairs[k]);
            let fixed = Fixed::new(
                cell.search,
                3,
                &cell.design,
                &ctx.base,
                std::slice::from_ref(o),
                std::slice::from_ref(s),
                cell.kind,
                &settings,
                cfg.objective,
            );
            let row = fixed.run(ctx, k as i64, twins[i])?;
            tick(&row);
            Ok(())
        })?;
    }
    Ok(())
}

/// Whether two pinned configs (TOML) differ, and only in `stage3.dial`: the DIAL-MPC check's settings, which
/// nothing before it reads.
pub fn differs_only_in_dial(had: &str, new: &str) -> bool {
    let without_dial = |t: &str| -> Option<toml::Table> {
        let mut t: toml::Table = t.parse().ok()?;
        t.get_mut("stage3")?.as_table_mut()?.remove("dial");
        Some(t)
    };
    had != new && without_dial(had).is_some_and(|a| Some(a) == without_dial(new))
}

/// Makes the store of a run ready to run its DIAL-MPC check again on the config `pinned` (TOML): deletes every
/// DIAL-MPC row of stage 3 and its checkpoints, and pins `pinned` when the run's config differs from it only
/// in `stage3.dial`. A config that differs in anything else is left for [`crate::store::Store::pin_config`] to
/// refuse, with nothing deleted. The number of rows deleted.
pub(super) fn redo_dial_check(
    store: &crate::store::Store,
    pinned: &str,
) -> Result<usize, PipelineError> {
    let had = store.config()?;
    let same = had.as_deref().is_none_or(|h| h == pinned);
    if !same && !differs_only_in_dial(had.as_deref().unwrap_or_default(), pinned) {
        return Ok(0);
    }
    let mut deleted = 0;
    for hand in Stage3Hand::ALL {
        deleted += store.delete_search(SearchId::stage3(hand, ControllerKind::Dial))?;
    }
    if !same {
        store.repin_config(pinned)?;
    }
    Ok(deleted)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dial_pairs_cover_every_object_before_a_second_seed() {
        let objects: Vec<ObjectName> = (0..10)
            .map(|i| ObjectName::of(&format!("heldout10:{i}")))
            .collect();
        let pairs = dial_pairs(&objects, &[3000, 3001, 3002, 3003], 20);
        assert_eq!(pairs.len(), 20);
        let distinct: std::collections::BTreeSet<&ObjectName> =
            pairs.iter().map(|(o, _)| o).collect();
        assert_eq!(distinct.len(), 10);
        assert!(pairs[..10].iter().all(|(_, s)| *s == 3000));
        assert_eq!(pairs[10], (ObjectName::of("heldout10:0"), 3001));
        assert_eq!(dial_pairs(&objects, &[1], 0).len(), 10);
    }

    #[test]
    fn without_the_dial_check_stage_3_is_mppi_on_every_hand_and_pair() {
        let mut cfg = crate::run::config::CodesignConfig::preset("study").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let store = crate::store::Store::open(dir.path()).unwrap();
        let names = |cfg: &crate::run::config::CodesignConfig| -> Vec<(SearchId, usize)> {
            let (mut silent, cancel) = (super::super::Silent, super::super::Cancel::new());
            let watch = super::super::Watch::new(&mut silent, &cancel);
            let ctx = Ctx {
                cfg,
                hand: crate::hands::HandSpec::allegro(),
                store: &store,
                base: cfg.evaluator.hand(),
                share: Default::default(),
                watch: &watch,
            };
            cells(&ctx, &Design::baseline(), Some(&Design::baseline()))
                .into_iter()
                .map(|c| (c.search, c.pairs.len()))
                .collect()
        };
        let mppi = |hand| (SearchId::stage3(hand, ControllerKind::Mppi), 40);
        let dial = |hand| (SearchId::stage3(hand, ControllerKind::Dial), 20);
        let [best, baseline, paper, search] = Stage3Hand::ALL;
        assert_eq!(
            names(&cfg),
            [
                mppi(best),
                mppi(baseline),
                mppi(paper),
                mppi(search),
                dial(best),
                dial(baseline)
            ]
        );
        cfg.stage3.dial_check = false;
        assert_eq!(
            names(&cfg),
            [mppi(best), mppi(baseline), mppi(paper), mppi(search)]
        );
    }

    #[test]
    fn the_papers_hand_is_the_evaluators_hand_with_the_papers_three_values() {
        let d = paper_best(&Design::baseline(), &crate::hands::HandSpec::allegro());
        let diff = d.differences();
        assert_eq!(diff.get("tip_friction"), Some(&0.70));
        assert_eq!(diff.get("tip_solref_timeconst"), Some(&0.075));
        assert_eq!(diff.get("tip_length_scale.ff"), Some(&2.1));
    }
}
