//! Searches as the store sees them: each evaluation is a row written pending, then evaluated here or by a
//! worker, and read back. A search resumes from whatever rows the store already holds.

use super::{Ctx, PipelineError};
use crate::bayesopt::{self, Dimension};
use crate::control::mppi::MppiConfig;
use crate::design::{Design, Param};
use crate::protocol::{ControllerJob, SearchId};
use crate::run::config::{CodesignConfig, ObjectName, Objective};
use crate::run::training_data;
use crate::settings::{ControllerKind, Settings};
use crate::store::{Evaluation, Store};
use std::collections::BTreeMap;

/// A search (stage-1 parameter, stage 2, the grid, a confirmation, a stage-3 cell) as the store sees it.
pub(super) struct SearchSpec<'a> {
    pub search: SearchId,
    pub stage: i64,
    pub dims: Vec<Dimension>,
    pub objects: &'a [ObjectName],
    pub seeds: &'a [u64],
    pub kind: ControllerKind,
    pub settings: Settings,
    pub objective: Objective,
}

/// Runs (or resumes) evaluation `step` of a search at coordinates chosen by `choose` (called only when the store
/// has no row for the step yet, under the study's proposal lock). The row is written pending first; then this
/// process evaluates it when it has a free evaluation slot and nobody else holds the row, or waits for the worker
/// that does (see [`await_row`]). Returns the stored row.
pub(super) fn run_step(
    ctx: &Ctx,
    spec: &SearchSpec,
    base: &Design,
    step: i64,
    choose: &mut dyn FnMut() -> Vec<f64>,
) -> Result<Evaluation, PipelineError> {
    match ensure_row(ctx.store, spec, base, step, &mut || (choose(), None))? {
        Some(done) => Ok(done),
        None => await_row(ctx, spec.search, step, spec.settings.threads),
    }
}

/// Writes step `step` of a search as pending at the coordinates (and with the proposal record) `choose`
/// returns, under the study's proposal lock, unless the store has the row already. Returns the row if it is
/// done.
pub(super) fn ensure_row(
    store: &Store,
    spec: &SearchSpec,
    base: &Design,
    step: i64,
    choose: &mut dyn FnMut() -> (Vec<f64>, Option<serde_json::Value>),
) -> Result<Option<Evaluation>, PipelineError> {
    ensure_row_or(store, spec, base, step, &mut || Ok(None), choose)
}

/// [`ensure_row`], except that when the store has no row for the step, the done row `stand_in` returns (if any)
/// is returned instead of writing one.
fn ensure_row_or(
    store: &Store,
    spec: &SearchSpec,
    base: &Design,
    step: i64,
    stand_in: &mut dyn FnMut() -> Result<Option<Evaluation>, PipelineError>,
    choose: &mut dyn FnMut() -> (Vec<f64>, Option<serde_json::Value>),
) -> Result<Option<Evaluation>, PipelineError> {
    match store.get(spec.search, step)? {
        Some(row) if row.status.is_done() => return Ok(Some(row)),
        Some(_) => {}
        None => {
            store_dimensions(store, spec)?;
            if let Some(row) = stand_in()? {
                return Ok(Some(row));
            }
            let (x, proposal) = store.with_proposal_lock(choose)?;
            store.insert_pending(&pending_row(spec, base, step, x, proposal)?)?;
        }
    }
    Ok(None)
}

/// Stores the search's dimensions with it ([`SearchId::dimensions_key`]) before its first row, so that what
/// each coordinate of its rows is need not be read back from the rows' designs.
fn store_dimensions(store: &Store, spec: &SearchSpec) -> Result<(), PipelineError> {
    let key = spec.search.dimensions_key();
    if store.meta_text(&key)?.is_none() {
        store.set_meta(
            &key,
            &serde_json::to_value(&spec.dims).unwrap_or(serde_json::Value::Null),
        )?;
    }
    Ok(())
}

/// The row step `step` of a search stores, pending, at coordinates `x`: everything an evaluator needs.
fn pending_row(
    spec: &SearchSpec,
    base: &Design,
    step: i64,
    x: Vec<f64>,
    proposal: Option<serde_json::Value>,
) -> Result<Evaluation, PipelineError> {
    let design = bayesopt::design_at(base, &spec.dims, &x)?;
    Ok(Evaluation {
        search: spec.search,
        step,
        stage: spec.stage,
        design,
        x,
        seeds: spec.seeds.to_vec(),
        objects: spec.objects.iter().map(ObjectName::to_string).collect(),
        controller: ControllerJob {
            kind: spec.kind,
            settings: spec.settings.clone(),
        },
        objective: spec.objective,
        proposal,
        ..Evaluation::default()
    })
}

/// Waits until evaluation (`search`, `step`) is done, evaluating it here (with `threads` rollout threads)
/// whenever this process has a free evaluation slot and the row is free to claim: pending, or running on an
/// expired lease (a killed worker's, or this coordinator's before it was restarted).
pub(super) fn await_row(
    ctx: &Ctx,
    search: SearchId,
    step: i64,
    threads: usize,
) -> Result<Evaluation, PipelineError> {
    let (store, share) = (ctx.store, &ctx.share);
    loop {
        ctx.go_on()?;
        let seen = store.changes_seen();
        let row = store
            .get(search, step)?
            .ok_or_else(|| PipelineError::Vanished {
                search: search.to_string(),
                step,
            })?;
        if row.status.is_done() {
            return Ok(row);
        }
        if let Some(_slot) = share.slot(store)
            && let Some(lease) = store.claim(row.id, share.lease_seconds())?
        {
            crate::evaluation::run_leased(
                store,
                &lease,
                &row,
                &ctx.hand,
                threads,
                share.checkpoint_every(),
                ctx.watch.cancel,
            )?;
            continue;
        }
        // Woken by the row's result (or a freed slot) as soon as it is announced; the timeout is for a lease
        // that expires, which nobody announces.
        store.wait_for_change(seen, std::time::Duration::from_millis(500));
    }
}

/// Runs `a` and `b` — one after the other, or, when `side_by_side`, `b` on a thread of its own, so that both
/// rows are pending at once for this process's other evaluation slot or a worker. Results in order.
pub(super) fn run_pair<A: Send, B: Send>(
    side_by_side: bool,
    a: impl FnOnce() -> Result<A, PipelineError> + Send,
    b: impl FnOnce() -> Result<B, PipelineError> + Send,
) -> Result<(A, B), PipelineError> {
    if !side_by_side {
        let first = a()?;
        return Ok((first, b()?));
    }
    std::thread::scope(|s| {
        let second = s.spawn(b);
        let first = a();
        let second = second
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        Ok((first?, second?))
    })
}

/// Runs a noise-aware Bayesian-optimisation search of `samples` steps, resuming from the store. With one
/// evaluation in flight (the default) each step is proposed after the previous one is done: the search is a
/// function of the config and seed alone. With more ([`super::share::Share::in_flight`]), the next steps are
/// proposed while others run, the running ones entering the data as pending points ([`bayesopt::Proposer`]:
/// kriging believer, its hyper-parameters kept between proposals once the search is large); each such proposal
/// stores what it was based on (the steps done and in flight, and how the pending ones entered).
#[allow(clippy::too_many_arguments)]
pub(super) fn run_search(
    ctx: &Ctx,
    spec: &SearchSpec,
    base: &Design,
    samples: usize,
    random_starts: usize,
    seed: u64,
    first: &[Vec<f64>],
    tick: &dyn Fn(&Evaluation),
) -> Result<Vec<Evaluation>, PipelineError> {
    let draw = bayesopt::Draw::new(spec.dims.len(), random_starts, seed);
    let store = ctx.store;
    let q = ctx.share.in_flight();
    // Steps below `first.len()` evaluate the given points (a warm start) instead of a suggestion.
    let given = |step: i64| first.get(step as usize).cloned();
    if q <= 1 {
        let mut rows: Vec<Evaluation> = Vec::new();
        for step in 0..samples as i64 {
            ctx.go_on()?;
            let row = run_step(ctx, spec, base, step, &mut || {
                given(step).unwrap_or_else(|| {
                    let (xs, scores, ses) = training_data(&rows);
                    bayesopt::suggest(&xs, &scores, &ses, draw)
                })
            })?;
            tick(&row);
            rows.push(row);
        }
        return Ok(rows);
    }
    // Proposals while others are in flight: every row of the search before `step`, as stored when the proposal
    // lock is held, is either done (data) or in flight (pending).
    let proposer = bayesopt::Proposer::default();
    let propose = |step: i64| -> (Vec<f64>, Option<serde_json::Value>) {
        if let Some(x) = given(step) {
            return (x, Some(serde_json::json!({ "warm_start": true })));
        }
        let stored: Vec<Evaluation> = store
            .search_light(spec.search)
            .unwrap_or_default()
            .into_iter()
            .filter(|r| r.step < step)
            .collect();
        let (done, flying): (Vec<Evaluation>, Vec<Evaluation>) =
            stored.into_iter().partition(|r| r.status.is_done());
        let (xs, scores, ses) = training_data(&done);
        let pending: Vec<Vec<f64>> = flying.iter().map(|r| r.x.clone()).collect();
        let (x, how) = proposer.propose(&xs, &scores, &ses, &pending, draw);
        let record = serde_json::json!({
            "done": done.iter().map(|r| r.step).collect::<Vec<_>>(),
            "in_flight": flying.iter().map(|r| r.step).collect::<Vec<_>>(),
            "pending_strategy": how,
        });
        (x, Some(record))
    };
    let (tx, rx) = std::sync::mpsc::channel::<(i64, Result<Evaluation, PipelineError>)>();
    let mut finished: BTreeMap<i64, Evaluation> = BTreeMap::new();
    std::thread::scope(|s| -> Result<(), PipelineError> {
        let (mut next, mut flying) = (0i64, 0usize);
        loop {
            while flying < q && next < samples as i64 {
                let step = next;
                next += 1;
                match ensure_row(store, spec, base, step, &mut || propose(step))? {
                    Some(row) => {
                        tick(&row);
                        finished.insert(step, row);
                    }
                    None => {
                        let tx = tx.clone();
                        s.spawn(move || {
                            let r = await_row(ctx, spec.search, step, spec.settings.threads);
                            let _ = tx.send((step, r));
                        });
                        flying += 1;
                    }
                }
            }
            if flying == 0 {
                return Ok(());
            }
            let (step, row) = rx
                .recv()
                .map_err(|_| PipelineError::Lost("an evaluation thread ended without a result"))?;
            flying -= 1;
            let row = row?;
            tick(&row);
            finished.insert(step, row);
        }
    })?;
    Ok(finished.into_values().collect())
}

/// The evaluator's settings for a search stage: `mppi` at `steps` control steps on `threads` rollout threads,
/// with the run's reward.
pub fn settings_for(
    cfg: &CodesignConfig,
    mppi: &MppiConfig,
    steps: usize,
    threads: usize,
) -> Settings {
    let mut s = Settings {
        mppi: mppi.clone(),
        ..Settings::default()
    };
    s.episode.steps = steps;
    s.reward = cfg.reward.clone();
    s.threads = threads.max(1);
    s
}

/// The x of `design` over `dims` (normalised), for rows that pin a fixed design.
pub fn coords_of(design: &Design, dims: &[Dimension]) -> Vec<f64> {
    dims.iter()
        .map(|d| {
            if d.hi > d.lo {
                (design.get(d.param) - d.lo) / (d.hi - d.lo)
            } else {
                0.0
            }
        })
        .collect()
}

/// A fixed design's evaluation (a confirmation or a stage-3 cell): its search and the coordinates that pin the
/// design over that search's dimensions ([`fixed_dims`]).
pub(super) struct Fixed<'a> {
    spec: SearchSpec<'a>,
    x: Vec<f64>,
    base: &'a Design,
}

impl<'a> Fixed<'a> {
    /// `design` (on the run's baseline `base`) as a row of search `search` of stage `stage`, evaluated on
    /// `objects` × `seeds` with controller `kind` and `settings`, scored by `objective`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        search: SearchId,
        stage: i64,
        design: &Design,
        base: &'a Design,
        objects: &'a [ObjectName],
        seeds: &'a [u64],
        kind: ControllerKind,
        settings: &Settings,
        objective: Objective,
    ) -> Fixed<'a> {
        let dims = fixed_dims(design, base);
        let x = coords_of(design, &dims);
        let spec = SearchSpec {
            search,
            stage,
            dims,
            objects,
            seeds,
            kind,
            settings: settings.clone(),
            objective,
        };
        Fixed { spec, x, base }
    }

    /// Runs (or resumes) it as step `step` of its search. When the store has no row for the step yet and search
    /// `twin`'s row at that step is this very evaluation, done ([`Fixed::is_done_as`]), that row is copied
    /// ([`Store::copy_done`]) instead of running the same deterministic episodes again.
    pub(super) fn run(
        &self,
        ctx: &Ctx,
        step: i64,
        twin: Option<SearchId>,
    ) -> Result<Evaluation, PipelineError> {
        let store = ctx.store;
        let mut copy = || -> Result<Option<Evaluation>, PipelineError> {
            let Some(twin) = twin else {
                return Ok(None);
            };
            match store.get(twin, step)? {
                Some(row) if self.is_done_as(&row)? => {
                    Ok(Some(store.copy_done(&row, self.spec.search)?))
                }
                _ => Ok(None),
            }
        };
        let choose = &mut || (self.x.clone(), None);
        match ensure_row_or(store, &self.spec, self.base, step, &mut copy, choose)? {
            Some(done) => Ok(done),
            None => await_row(ctx, self.spec.search, step, self.spec.settings.threads),
        }
    }

    /// Whether stored row `row` (of any search) is this very evaluation, done: the same stored design, objects,
    /// seeds, controller settings and objective. The rollout threads are not part of the stored settings
    /// (they do not change results) and the simulation is deterministic, so such a row's results
    /// are what running this would give.
    pub(super) fn is_done_as(&self, row: &Evaluation) -> Result<bool, PipelineError> {
        let would = pending_row(&self.spec, self.base, row.step, self.x.clone(), None)?;
        Ok(row.status.is_done()
            && row.design == would.design
            && row.objects == would.objects
            && row.seeds == would.seeds
            && row.controller == would.controller
            && row.objective == would.objective)
    }
}

/// The baseline design's evaluation at the stage-1 settings, on `objects`.
pub(super) fn baseline_spec<'a>(
    cfg: &'a CodesignConfig,
    search: SearchId,
    objects: &'a [ObjectName],
) -> SearchSpec<'a> {
    SearchSpec {
        search,
        stage: 1,
        dims: vec![],
        objects,
        seeds: &cfg.stage1.seeds,
        kind: ControllerKind::Mppi,
        settings: settings_for(
            cfg,
            &cfg.stage1.mppi,
            cfg.stage1.steps.get(),
            cfg.threads.get(),
        ),
        objective: cfg.objective,
    }
}

/// Dimensions that pin every parameter in which a design differs from the run's baseline or from dexco's
/// baseline (so a stored row reproduces the design exactly).
pub(super) fn fixed_dims(design: &Design, base: &Design) -> Vec<Dimension> {
    let mut names: Vec<String> = design.differences().keys().cloned().collect();
    for p in design.params() {
        if !matches!(p, Param::TipLengthScaleAll)
            && (design.get(p) - base.get(p)).abs() > 0.0
            && !names.contains(&p.name())
        {
            names.push(p.name());
        }
    }
    names
        .iter()
        .filter_map(|k| Param::parse(k).ok())
        .map(Dimension::full)
        .collect()
}
