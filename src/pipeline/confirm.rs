//! Confirmation by racing: designs a search picked race the baseline on fresh (object, seed) pairs that no
//! search used ([`crate::run::race`]), so that a pick is judged on pairs it was not chosen on, and a poor one
//! costs a few pairs instead of all of them.
//!
//! Every arm's rows are one pair each: search `<arm>` step k is pair k of the race's list
//! ([`race_pairs`]), so that every hand runs on the same pairs and a resumed race finds each pair it ran.

use super::search::Fixed;
use super::{Ctx, PipelineError, in_parallel};
use crate::design::{Design, Param};
use crate::protocol::{CandidateSource, RaceArm, SearchId, Stage1Of};
use crate::run::config::{ObjectName, race_pairs};
use crate::run::race::{self, RaceResult};
use crate::run::{Candidate, Choice, ParamResult, is_friction, ranked_by_posterior};
use crate::settings::{ControllerKind, Settings};
use crate::store::Evaluation;

/// One hand in a race.
pub(super) struct Arm {
    /// Its rows: step k holds pair k.
    search: SearchId,
    design: Design,
    /// Another search whose row at the same step stands in when it is the very same evaluation (the same design,
    /// pair and settings: [`Fixed::is_done_as`]), so that a hand stage 1 ran on those pairs is not run again.
    reuse: Option<SearchId>,
}

/// Races `arms` (the first is the incumbent) on `objects` × the confirmation seeds under the config's rule,
/// evaluating each look's pairs up to `parallel` at a time.
fn run_race(
    ctx: &Ctx,
    arms: &[Arm],
    objects: &[ObjectName],
    settings: &Settings,
    parallel: usize,
) -> Result<RaceResult, PipelineError> {
    let pairs = race_pairs(objects, &ctx.cfg.confirm.seeds);
    let mut settings = settings.clone();
    if parallel > 1 {
        settings.threads = ctx.threads_each(parallel);
    }
    let mut total = 0;
    let clusters: Vec<usize> = pairs
        .iter()
        .map(|(o, _)| objects.iter().position(|x| x == o).unwrap_or(usize::MAX))
        .collect();
    race::race(arms.len(), &ctx.cfg.confirm.race, &clusters, &mut |need| {
        let rows = evaluate_batch(ctx, arms, &pairs, need, &settings, parallel)?;
        // A race to 64 pairs runs for many minutes between the stages' own progress lines.
        total += rows.len();
        let mut racing: Vec<SearchId> = need.iter().map(|&(a, _)| arms[a].search).collect();
        racing.dedup();
        let racing: Vec<String> = racing.iter().map(SearchId::to_string).collect();
        let upto = need.iter().map(|&(_, k)| k + 1).max().unwrap_or(0);
        ctx.watch.line(format!(
            "race: {} on {upto} pairs ({total} evaluations in this race so far)",
            racing.join(" against ")
        ));
        Ok(rows.into_iter().map(|r| r.score).collect())
    })
}

/// Arm `arm`'s row on pair `k` (run, resumed or reused).
fn evaluate_one(
    ctx: &Ctx,
    arm: &Arm,
    pairs: &[(ObjectName, u64)],
    k: usize,
    settings: &Settings,
) -> Result<Evaluation, PipelineError> {
    let (o, s) = &pairs[k];
    let fixed = Fixed::new(
        arm.search,
        5,
        &arm.design,
        &ctx.base,
        std::slice::from_ref(o),
        std::slice::from_ref(s),
        ControllerKind::Mppi,
        settings,
        ctx.cfg.objective,
    );
    if let Some(alias) = arm.reuse
        && let Some(row) = ctx.store.get(alias, k as i64)?
        && fixed.is_done_as(&row)?
    {
        return Ok(row);
    }
    fixed.run(ctx, k as i64, None)
}

/// The rows of the (arm, pair) evaluations `need`, in order, up to `parallel` evaluated at once.
fn evaluate_batch(
    ctx: &Ctx,
    arms: &[Arm],
    pairs: &[(ObjectName, u64)],
    need: &[(usize, usize)],
    settings: &Settings,
    parallel: usize,
) -> Result<Vec<Evaluation>, PipelineError> {
    in_parallel(parallel, need.len(), |i| {
        let (a, k) = need[i];
        evaluate_one(ctx, &arms[a], pairs, k, settings)
    })
}

/// A stage-1 search's pick (its best posterior mean) races the baseline on the confirmation pairs (the
/// friction parameters' on the friction objects), as `confirm1/<param>` against `confirm1/baseline`: the
/// baseline's rows are shared by every parameter's race on those pairs.
pub(super) fn stage1_pick(
    ctx: &Ctx,
    p: Param,
    rows: &[Evaluation],
    settings: &Settings,
) -> Result<(), PipelineError> {
    let Some(&(i, _)) = ranked_by_posterior(rows).first() else {
        return Ok(());
    };
    let cfg = ctx.cfg;
    let objects: &[ObjectName] = if is_friction(p) {
        &cfg.friction_objects
    } else {
        &cfg.confirm.objects
    };
    let arms = [
        Arm {
            search: SearchId::Confirm1(Stage1Of::baseline_of(p)),
            design: ctx.base.clone(),
            reuse: None,
        },
        Arm {
            search: SearchId::Confirm1(Stage1Of::Param(p)),
            design: rows[i].design.clone(),
            reuse: None,
        },
    ];
    run_race(ctx, &arms, objects, settings, 1).map(|_| ())
}

/// Chooses the best design by a race on the confirmation pairs. The baseline is the first incumbent; each
/// active parameter's stage-1 pick and the top `confirm.top` designs of stage 2 by posterior mean challenge it
/// first, then the known designs — the paper's published hand, then the user's `--start` design (a design equal
/// to an earlier one races once; a search design that is a known design races as the known design). The known
/// designs race last: racing first, they would hold the incumbency, and a search design would have to be shown
/// better than the paper's hand to be chosen (docs/statistics.md simulates both orders). The final incumbent is
/// the best design. The race's numbers choose; they do not
/// estimate: the chosen hand's improvement is measured on stage 3's held-out pairs, which no choice used (the
/// largest of several noisy means overstates its hand). The choice is kept with the run as meta `choice`.
///
/// Besides the chosen design, the search's own best ([`crate::run::search_best`]): stage 3 judges it too, so
/// that "did the search beat the paper's hand?" is put to the held-out pairs even when the known designs'
/// incumbency keeps the paper's hand chosen.
///
/// The stage-1 picks are candidates because a short, noisy joint search can drop what stage 1 confirmed: the
/// third `study` run's stage 2 ranked joint damping 0.25 first while stage 1's pick, damping 0.57, had
/// confirmed +0.357 rad [+0.090, +0.612] on the same pairs.
pub(super) fn choose(
    ctx: &Ctx,
    rows2: &[Evaluation],
    results: &[ParamResult],
    settings: &Settings,
) -> Result<(Choice, Design, Option<Design>), PipelineError> {
    let (cfg, store, base) = (ctx.cfg, ctx.store, &ctx.base);
    let mut arms = vec![Arm {
        search: SearchId::Race2(RaceArm::Baseline),
        design: base.clone(),
        reuse: Some(SearchId::Confirm1(Stage1Of::Baseline)),
    }];
    let mut candidates: Vec<Candidate> = Vec::new();
    let mut add = |arm: Arm, candidate: Candidate| {
        if !arms
            .iter()
            .any(|a| a.design.to_map() == arm.design.to_map())
        {
            arms.push(arm);
            candidates.push(candidate);
        }
    };
    let known = |source: CandidateSource, design: &Design| Candidate {
        search_step: -1,
        source,
        design: design.differences(),
        posterior_mean: None,
        search_score: None,
        confirmed_mean: None,
        confirmed_se: None,
        pairs: 0,
        ending: None,
    };
    // The search's candidates first, then the known designs (the search's designs do not have to beat the
    // paper's hand to be chosen: docs/statistics.md, "Incumbency"). A search candidate that is a known design
    // races as that known design.
    let known_designs = ctx.known_designs()?;
    let is_known = |d: &Design| known_designs.iter().any(|(_, k)| k.to_map() == d.to_map());
    for (r, p, design) in stage1_picks(results, base)? {
        if is_known(&design) {
            continue;
        }
        let mut c = known(CandidateSource::Stage1(p), &design);
        c.posterior_mean = r.best_score;
        add(
            Arm {
                search: SearchId::Race2(RaceArm::Stage1(p)),
                design,
                reuse: Some(SearchId::Confirm1(Stage1Of::Param(p))),
            },
            c,
        );
    }
    for (k, &(i, posterior)) in ranked_by_posterior(rows2)
        .iter()
        .take(cfg.confirm.top.get())
        .enumerate()
    {
        let design = rows2[i].design.clone();
        if is_known(&design) {
            continue;
        }
        let mut c = known(CandidateSource::Stage2, &design);
        (c.search_step, c.posterior_mean, c.search_score) =
            (rows2[i].step, Some(posterior), rows2[i].score);
        add(
            Arm {
                search: SearchId::Race2(RaceArm::Stage2(k)),
                design,
                reuse: None,
            },
            c,
        );
    }
    for (hand, design) in known_designs.iter().cloned() {
        add(
            Arm {
                search: SearchId::Race2(RaceArm::Known(hand)),
                design: design.clone(),
                reuse: None,
            },
            known(CandidateSource::Known(hand), &design),
        );
    }
    let result = run_race(
        ctx,
        &arms,
        &cfg.confirm.objects,
        settings,
        cfg.parallel_designs.get(),
    )?;
    let mean_se = result.mean_se();
    let pairs_of = |arm: usize| result.values[arm].iter().flatten().count();
    for (k, c) in candidates.iter_mut().enumerate() {
        let arm = k + 1;
        (c.confirmed_mean, c.confirmed_se) = match mean_se[arm] {
            Some((m, se)) => (Some(m), se.is_finite().then_some(se)),
            None => (None, None),
        };
        c.pairs = pairs_of(arm);
        c.ending = result
            .heats
            .iter()
            .find(|h| h.challenger == arm)
            .map(|h| h.ending);
    }
    let chosen = (result.winner > 0).then(|| result.winner - 1);
    let best = arms[result.winner].design.clone();
    let first_look = cfg.confirm.race.looks.first().copied().unwrap_or(0);
    let search_best = crate::run::search_best(&candidates, chosen, &result.values, first_look);
    let search_design = search_best.map(|k| arms[k + 1].design.clone());
    let choice = Choice {
        search_best,
        search_best_pairs: first_look,
        candidates,
        chosen,
        baseline_confirmed_mean: mean_se[0].map(|(m, _)| m),
        baseline_confirmed_se: mean_se[0].and_then(|(_, se)| se.is_finite().then_some(se)),
        baseline_pairs: pairs_of(0),
        best: best.differences(),
        evaluations: result.evaluations,
    };
    store.set_meta("choice", &serde_json::to_value(&choice).unwrap_or_default())?;
    Ok((choice, best, search_design))
}

/// Each active parameter's stage-1 pick as a design: the baseline with that one parameter at its chosen value.
fn stage1_picks<'a>(
    results: &'a [ParamResult],
    base: &Design,
) -> Result<Vec<(&'a ParamResult, Param, Design)>, PipelineError> {
    results
        .iter()
        .filter(|r| r.active)
        .filter_map(|r| Some((r, Param::parse(&r.param).ok()?, r.best_value?)))
        .map(|(r, p, value)| {
            base.with(p, value)
                .map(|d| (r, p, d))
                .map_err(PipelineError::from)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::config::CodesignConfig;
    use crate::store::Store;

    /// Runs `test` on a fresh store with the quick preset on two confirmation objects and one friction object,
    /// and MPPI settings small enough that a real evaluation takes a moment (4 sampled sequences over 4 steps,
    /// 5 control steps, one rollout thread).
    fn on_small_run(test: impl FnOnce(&Ctx, &Settings)) {
        let mut cfg = CodesignConfig::preset("quick").unwrap();
        cfg.friction_objects = crate::run::config::NonEmpty::of(vec![
            ObjectName::of("set10:0"),
            ObjectName::of("set10:1"),
        ]);
        let mut mppi = cfg.stage1.mppi.clone();
        (mppi.samples, mppi.horizon, mppi.knots) = (4, 4, 2);
        let settings = super::super::search::settings_for(&cfg, &mppi, 5, 1);
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let (mut silent, cancel) = (super::super::Silent, super::super::Cancel::new());
        let watch = super::super::Watch::new(&mut silent, &cancel);
        let ctx = Ctx {
            cfg: &cfg,
            hand: crate::hands::HandSpec::allegro(),
            store: &store,
            base: cfg.evaluator.hand(),
            share: Default::default(),
            watch: &watch,
        };
        test(&ctx, &settings);
    }

    /// Joint damping's confirmation race, and its pick's arm in the choice.
    const DAMPING: SearchId = SearchId::Confirm1(Stage1Of::Param(Param::JointDamping));
    const DAMPING_PICK: SearchId = SearchId::Race2(RaceArm::Stage1(Param::JointDamping));

    /// Stage 1's race of joint damping 0.57 against the baseline: `confirm1/baseline`, then
    /// `confirm1/joint_damping`.
    fn damping_race(ctx: &Ctx) -> [Arm; 2] {
        [
            Arm {
                search: SearchId::Confirm1(Stage1Of::Baseline),
                design: ctx.base.clone(),
                reuse: None,
            },
            Arm {
                search: DAMPING,
                design: ctx.base.with(Param::JointDamping, 0.57).unwrap(),
                reuse: None,
            },
        ]
    }

    #[test]
    fn every_arm_of_a_race_runs_on_the_same_pairs_one_row_each_and_a_rerun_evaluates_nothing() {
        on_small_run(|ctx, settings| {
            let arms = damping_race(ctx);
            let objects = &ctx.cfg.confirm.objects;
            let first = run_race(ctx, &arms, objects, settings, 2).unwrap();
            let rows = ctx.store.all().unwrap();
            assert_eq!(rows.len(), first.evaluations);
            let pairs = race_pairs(objects, &ctx.cfg.confirm.seeds);
            for arm in &arms {
                for (k, r) in ctx.store.search(arm.search).unwrap().iter().enumerate() {
                    assert_eq!(r.step, k as i64);
                    assert_eq!(
                        (r.objects[0].as_str(), r.seeds[0]),
                        (pairs[k].0.as_str(), pairs[k].1)
                    );
                }
            }
            // Every hand ran on the first pairs of the list, the challenger on no pair the incumbent lacks.
            let n = |s: SearchId| ctx.store.search(s).unwrap().len();
            assert!(n(DAMPING) <= n(SearchId::Confirm1(Stage1Of::Baseline)));
            // Resumed: the same race from the stored rows, nothing evaluated again.
            let again = run_race(ctx, &arms, objects, settings, 1).unwrap();
            assert_eq!(again, first);
            assert_eq!(ctx.store.all().unwrap().len(), rows.len());
        });
    }

    #[test]
    fn a_stage_one_picks_race_rows_stand_in_for_the_same_evaluation_in_the_choice() {
        on_small_run(|ctx, settings| {
            let arms = damping_race(ctx);
            run_race(ctx, &arms, &ctx.cfg.confirm.objects, settings, 1).unwrap();
            let before = ctx.store.all().unwrap().len();
            // The same design on the same pair with other rollout threads is the same evaluation.
            let mut threads = settings.clone();
            threads.threads = 2;
            let pairs = race_pairs(&ctx.cfg.confirm.objects, &ctx.cfg.confirm.seeds);
            let arm = Arm {
                search: DAMPING_PICK,
                design: arms[1].design.clone(),
                reuse: Some(DAMPING),
            };
            let row = evaluate_one(ctx, &arm, &pairs, 0, &threads).unwrap();
            assert_eq!(row.search, DAMPING);
            assert_eq!(ctx.store.all().unwrap().len(), before);
            // Other controller settings are another evaluation.
            let mut other = settings.clone();
            other.mppi.samples = 3;
            let row = evaluate_one(ctx, &arm, &pairs, 0, &other).unwrap();
            assert_eq!((row.search, row.step), (DAMPING_PICK, 0));
            assert_eq!(row.controller.settings.mppi.samples, 3);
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
        let names: Vec<&str> = picks.iter().map(|(r, _, _)| r.param.as_str()).collect();
        assert_eq!(names, ["joint_damping", "tip_length_scale"]);
        // Each pick changes its own parameter only.
        let damping = &picks[0].2;
        assert_eq!(damping.get(Param::JointDamping), 0.57);
        assert_eq!(
            damping.get(Param::TipFriction),
            base.get(Param::TipFriction)
        );
        let lengths = picks[1].2.differences();
        assert!(
            lengths.keys().all(|k| k.starts_with("tip_length_scale")) && lengths.len() == 4,
            "{lengths:?}"
        );
    }
}
