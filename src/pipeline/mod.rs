//! `dexco codesign`: the paper's Algorithm 1 as one resumable command.
//!
//! Stage 1 (`stage1.rs`) searches each design parameter alone (others at the baseline) by Bayesian optimisation;
//! the friction parameters over the friction-study objects. Each search's pick is re-evaluated with the
//! baseline on fresh pairs (`confirm.rs`); a parameter is active when that confirmed improvement is at least
//! δ·|baseline| and passes the stage-3 verdict's test with Holm's correction across the parameters. Stage 2 (`stage2.rs`) searches the active parameters
//! jointly, and its top designs are confirmed the same way to choose the best. A damping × friction grid
//! (`grid.rs`) gives the paper's Fig. 1, a sweep of each finger's length (`fingertips.rs`) its Fig. 4.
//! Stage 3 (`stage3.rs`) runs MPPI and DIAL-MPC on the best design and the baseline, on held-out objects and
//! seeds. Every evaluation goes through the [`Store`] (`search.rs`); running
//! the same command again resumes.
//!
//! This module is the orchestration: [`run`] calls the stages in order. Nothing here prints: progress and the
//! run's account go to the caller's [`RunObserver`] (`observe.rs`), which the command line prints and Python
//! hands to its callbacks, and a [`Cancel`] stops the run between control steps, resumable. The run's config and the rules its results are judged by live in
//! [`crate::run`], which the report reads; the pipeline writes the outputs through the report
//! ([`write_outputs`]), never the other way round.

mod confirm;
mod fingertips;
mod grid;
mod observe;
mod outputs;
mod search;
mod share;
mod stage1;
mod stage2;
mod stage3;

pub use crate::run::config::{
    CodesignConfig, ConfigError, ConfirmConfig, FinalConfig, FingertipsConfig, GridConfig,
    Objective, StageConfig,
};
pub use observe::{RunObserver, Silent, StageProgress};
pub use outputs::write_outputs;
pub use search::{coords_of, settings_for};
pub use stage3::paper_best;

use crate::design::Design;
pub use crate::evaluation::Cancel;
use crate::protocol::{CandidateSource, KnownHand};
use crate::store::Store;
use observe::{Progress, Watch};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why a codesign run could not run.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The hand does not fit the run (a resume on another hand file).
    #[error(transparent)]
    Hand(#[from] crate::run::hand_file::RunHandError),
    /// The config's hand file cannot be used.
    #[error(transparent)]
    HandFile(#[from] crate::hands::HandError),
    /// A design the config gives (stage 1's parameters, `start`, a choice) is not a valid design.
    #[error("config {}", crate::design::printable(&.0.to_string()))]
    Design(#[from] crate::design::DesignError),
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error(transparent)]
    Evaluation(crate::evaluation::EvaluationError),
    /// The run directory is another run's, or its lock cannot be taken.
    #[error(transparent)]
    Lock(#[from] crate::run::LockError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The report could not be written.
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    /// The run, as its store holds it, cannot be read back.
    #[error(transparent)]
    Record(#[from] crate::run::RecordError),
    /// An evaluation the run waited for is no longer in the store.
    #[error("evaluation {search}#{step} vanished")]
    Vanished { search: String, step: i64 },
    /// A job or thread ended without its result, or the store refused a row it had offered.
    #[error("{0}")]
    Lost(&'static str),
    /// The run directory cannot be created (bad input: the user's path).
    #[error("cannot create {}: {source}", path.display())]
    OutDir {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    /// The start design's file ([`Request::start`]) cannot be read as a design of the run's hand.
    #[error("start design {}: {source}", path.display())]
    Start {
        path: PathBuf,
        source: crate::design::DesignError,
    },
    /// The run was cancelled ([`Cancel`]): every evaluation under way kept its progress, and the same run
    /// started again goes on from there.
    #[error("interrupted; the same command resumes the run")]
    Cancelled,
}

impl PipelineError {
    /// Whether the user's input caused it (exit code 2 on the command line, `ValueError` in Python): the config,
    /// the hand file, a design, the run directory, a hand of another run, a store's bad input, a lock another
    /// run holds.
    pub fn is_input(&self) -> bool {
        match self {
            PipelineError::Config(_)
            | PipelineError::HandFile(_)
            | PipelineError::Design(_)
            | PipelineError::OutDir { .. }
            | PipelineError::Start { .. } => true,
            PipelineError::Hand(h) => h.is_input(),
            PipelineError::Lock(l) => l.is_input(),
            e => e.is_store_input(),
        }
    }

    /// Whether the error is a store's that the user's input caused (a corrupt row, a store of another version,
    /// a refused connection), whether the pipeline or the report met it.
    pub fn is_store_input(&self) -> bool {
        match self {
            PipelineError::Store(s)
            | PipelineError::Report(crate::report::ReportError::Store(s)) => s.is_input(),
            PipelineError::Record(r) => r.is_input(),
            _ => false,
        }
    }
}

impl From<crate::evaluation::EvaluationError> for PipelineError {
    /// A store error stays one, so that a store's bad input is still told apart.
    fn from(e: crate::evaluation::EvaluationError) -> PipelineError {
        match e {
            crate::evaluation::EvaluationError::Store(s) => PipelineError::Store(s),
            crate::evaluation::EvaluationError::Cancelled => PipelineError::Cancelled,
            other => PipelineError::Evaluation(other),
        }
    }
}

/// Runs `job(0)`, …, `job(n − 1)` with up to `parallel` of them at once ([`for_each_index`]'s threads) and returns
/// their values in index order, or the first error by index. Run at once, the other jobs still finish, each
/// leaving its row in the store for the resume; run one at a time, the first error stops the rest.
///
/// [`for_each_index`]: crate::parallel::for_each_index
fn in_parallel<T: Send>(
    parallel: usize,
    n: usize,
    job: impl Fn(usize) -> Result<T, PipelineError> + Sync,
) -> Result<Vec<T>, PipelineError> {
    if parallel <= 1 || n <= 1 {
        return (0..n).map(job).collect();
    }
    crate::parallel::for_each_index(parallel, n, job)
        .into_iter()
        .collect()
}

/// What every stage reads: the run's config, its store, the evaluator's hand (the searches' baseline) and this
/// process's share of the evaluating.
struct Ctx<'a, 'w> {
    cfg: &'a CodesignConfig,
    /// The hand every design is built on: the config's.
    hand: std::sync::Arc<crate::hands::HandSpec>,
    store: &'a Store,
    base: Design,
    share: share::Share,
    /// The caller's observer and cancel flag.
    watch: &'a Watch<'w>,
}

impl<'a, 'w> Ctx<'a, 'w> {
    /// [`PipelineError::Cancelled`] once the run is cancelled: looked at between evaluations and while waiting.
    fn go_on(&self) -> Result<(), PipelineError> {
        if self.watch.cancel.is_cancelled() {
            Err(PipelineError::Cancelled)
        } else {
            Ok(())
        }
    }

    /// A stage's progress, told to the observer.
    fn progress(
        &self,
        stage: &'static str,
        total: usize,
    ) -> Result<Progress<'a, 'w>, PipelineError> {
        Ok(Progress::new(
            self.watch,
            self.store,
            stage,
            total,
            self.cfg.objective,
        )?)
    }

    /// Rollout threads of each evaluation when `parallel` evaluations run at once: the run's threads shared out,
    /// at least one each.
    fn threads_each(&self, parallel: usize) -> usize {
        (self.cfg.threads.get() / parallel.max(1)).max(1)
    }

    /// The known designs a run tries besides its own finds, in the order they race: the paper's published hand
    /// (`paper`), then the user's `--start` design (`start`) when one is given. They challenge the incumbent
    /// after the search's candidates in the choice and are stage 2's first points besides stage 1's choices.
    fn known_designs(&self) -> Result<Vec<(KnownHand, Design)>, PipelineError> {
        let mut known = vec![(KnownHand::Paper, paper_best(&self.base, &self.hand))];
        if !self.cfg.start.is_empty() {
            let mut start = self.hand.baseline();
            start.apply_assignments(&self.cfg.start)?;
            known.push((KnownHand::Start, start));
        }
        Ok(known)
    }
}

/// The chosen candidate as the log names it.
fn chosen_text(choice: &crate::run::Choice) -> String {
    match choice.chosen.map(|k| &choice.candidates[k]) {
        None => "the baseline (no candidate was shown better)".into(),
        Some(c) => match c.source {
            CandidateSource::Known(KnownHand::Paper) => "the paper's published hand".into(),
            CandidateSource::Known(KnownHand::Start) => "the --start design".into(),
            CandidateSource::Stage2 => format!("stage 2's step {}", c.search_step),
            CandidateSource::Stage1(_) => format!("{}'s pick", c.source),
        },
    }
}

/// A difference as the stage lines print it: signed, three decimals.
fn signed3(x: f64) -> String {
    format!("{x:+.3}")
}

/// A score as the stage lines print it.
fn score_text(s: Option<f64>) -> String {
    s.map(|s| format!("{s:.3}")).unwrap_or_else(|| "n/a".into())
}

/// Where a run keeps its evaluations and how this process takes part in evaluating them.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// A PostgreSQL store (`postgresql://user@host:port/db`) instead of `runs.sqlite` in the run directory.
    pub store_url: Option<String>,
    /// The study's name in a shared store (default: the run directory's name).
    pub study: Option<String>,
    /// Evaluations this process runs at once in a shared store (default: `parallel_designs`); workers take the
    /// rest.
    pub evaluators: Option<usize>,
    /// The lease of an evaluation in a shared store, s (default 60).
    pub lease_s: Option<f64>,
    /// Evaluations of one search in flight at once (default 1: each step proposed after the previous is done).
    pub in_flight: Option<usize>,
    /// Seconds of an evaluation's work between two checkpoints of it in the store (default
    /// [`crate::evaluation::CHECKPOINT_EVERY_S`]).
    pub checkpoint_every_s: Option<f64>,
    /// Runs stage 3's DIAL-MPC check again: its rows and checkpoints are deleted first, and the run may resume
    /// with a config that differs from its own in `stage3.dial` only.
    pub redo_dial_check: bool,
}

/// The study name a run directory gives: its last component.
pub fn default_study(dir: &Path) -> String {
    dir.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "study".into())
}

/// Opens the store a run uses: PostgreSQL when `opts.store_url` is set, else `runs.sqlite` in `dir`.
pub fn open_store(dir: &Path, opts: &RunOptions) -> Result<Store, PipelineError> {
    Ok(match &opts.store_url {
        Some(url) => Store::connect(
            url,
            &opts.study.clone().unwrap_or_else(|| default_study(dir)),
            std::time::Duration::from_secs(120),
        )?,
        None => Store::open(dir)?,
    })
}

/// What a codesign run is asked for, as the command line and Python give it: a preset, a config file merged
/// over it, a hand file (over the config's) and a start design.
#[derive(Debug, Clone, Default)]
pub struct Request {
    /// `quick`, `study`, `paper` or `morphology`.
    pub preset: String,
    /// A TOML file merged over the preset.
    pub config: Option<PathBuf>,
    /// An MJCF hand file (sets the config's `hand`), its mapping beside it or `hand_map`.
    pub hand: Option<PathBuf>,
    pub hand_map: Option<PathBuf>,
    /// A design file of the user's: it races for the best beside the baseline and the paper's hand.
    pub start: Option<PathBuf>,
}

impl Request {
    /// The run's config: the preset, the file over it, the hand, fitted to that hand; and a line for each
    /// change the fitting made.
    pub fn config(&self) -> Result<(CodesignConfig, Vec<String>), PipelineError> {
        let mut cfg = CodesignConfig::load(&self.preset, self.config.as_deref())?;
        if self.hand.is_some() {
            cfg.hand = self.hand.clone();
            cfg.hand_map = self.hand_map.clone();
        }
        let hand = cfg.load_hand()?;
        let notes = cfg.fit_to_hand(&hand);
        if let Some(file) = &self.start {
            let design = Design::from_file_over(file, &hand.baseline()).map_err(|source| {
                PipelineError::Start {
                    path: file.clone(),
                    source,
                }
            })?;
            cfg.start = design.differences();
        }
        Ok((cfg, notes))
    }
}

/// Runs the whole pipeline in `dir` (resuming whatever the store already holds) on the store and with the
/// evaluation share `opts` give, and writes the outputs. Progress and the run's account go to `observer`. When
/// `cancel` is set, every evaluation under way keeps a checkpoint at its next control step and the run returns
/// [`PipelineError::Cancelled`]: nothing is lost, and the same call again goes on from there.
pub fn run(
    cfg: &CodesignConfig,
    dir: &Path,
    opts: &RunOptions,
    observer: &mut dyn RunObserver,
    cancel: &Cancel,
) -> Result<(), PipelineError> {
    let watch = Watch::new(observer, cancel);
    run_watched(cfg, dir, opts, &watch)
}

fn run_watched(
    cfg: &CodesignConfig,
    dir: &Path,
    opts: &RunOptions,
    watch: &Watch,
) -> Result<(), PipelineError> {
    std::fs::create_dir_all(dir).map_err(|source| PipelineError::OutDir {
        path: dir.to_path_buf(),
        source,
    })?;
    let _lock = crate::run::DirLock::take(dir)?;
    let store = open_store(dir, opts)?;
    let pinned = cfg.pinned_toml();
    if opts.redo_dial_check {
        let deleted = stage3::redo_dial_check(&store, &pinned)?;
        watch.line(format!(
            "stage 3: the DIAL-MPC check runs again ({deleted} rows deleted)"
        ));
    }
    if let Err(e) = store.pin_config(&pinned) {
        return Err(match store.config()? {
            Some(had) if stage3::differs_only_in_dial(&had, &pinned) => {
                PipelineError::Config(ConfigError(format!(
                    "{}: this run's config differs from the given one only in stage3.dial; pass --redo-dial-check to run its DIAL-MPC check again on the new settings",
                    dir.display()
                )))
            }
            _ => e.into(),
        });
    }
    crate::run::record::pin_config_version(&store)?;
    let hand = cfg.load_hand()?;
    let hand_base = hand.baseline();
    if let Some(p) = cfg.stage1.params.iter().find(|p| !hand_base.has(**p)) {
        return Err(PipelineError::Config(ConfigError(format!(
            "stage1.params: '{p}' is not a parameter of hand {} (`dexco params --hand` lists its own)",
            hand.name
        ))));
    }
    crate::run::hand_file::record(&store, &hand)?;
    let (evaluator, changed) = crate::run::provenance::record(&store, cfg)?;
    if changed {
        watch.line(format!(
            "warning: this run was begun on another evaluator than this dexco's ({}): its evaluations mix the two; `dexco report` marks it stale",
            evaluator.fingerprint
        ));
    }
    store.set_finished(false)?;
    std::fs::write(dir.join("config.toml"), cfg.to_toml())?;
    let began = Instant::now();
    let ctx = Ctx {
        cfg,
        hand: hand.clone(),
        store: &store,
        base: cfg.evaluator.hand().onto(&hand.baseline())?,
        share: share::Share::new(
            opts.evaluators.unwrap_or(cfg.parallel_designs.get()),
            opts.lease_s.unwrap_or(60.0),
            opts.in_flight.unwrap_or(1),
            opts.checkpoint_every_s
                .unwrap_or(crate::evaluation::CHECKPOINT_EVERY_S),
        ),
        watch,
    };
    let objective = cfg.objective;

    // Stage 1, each pick confirmed as its search ends; then the baselines on the confirmation pairs.
    let params = &cfg.stage1.params;
    let p1 = ctx.progress(
        "stage 1",
        stage1::evaluations(params, cfg.stage1.samples.get()),
    )?;
    stage1::search(&ctx, params, &|r| p1.tick(r))?;
    p1.finish();
    let (results, active) = stage1::verdict(&ctx)?;
    for r in &results {
        if let Some(d) = &r.confirmed {
            let why = crate::stats::why_uncomputable(d);
            let sized = if d.se.is_finite() {
                "no effect or no spread to size it"
            } else {
                why
            };
            watch.line(format!(
                "stage 1 {}: confirmed {:+.3} on {} pairs of {} objects (95% CI {}, Holm p {}); objects needed for δ·|baseline| at 80% power: {}; smallest detectable: {}",
                r.param,
                d.mean,
                d.n,
                d.clusters,
                crate::stats::interval_shown(d.ci_lo, d.ci_hi, why, signed3),
                score_text(r.p_holm),
                r.objects_needed
                    .map(|n| n.to_string())
                    .unwrap_or_else(|| format!("— ({sized})")),
                r.detectable
                    .map(|e| format!("{e:.3}"))
                    .unwrap_or_else(|| format!("— ({why})")),
            ));
        }
    }
    watch.line(format!(
        "stage 1: {} evaluations; active parameters (δ = {}, confirmed on fresh pairs, Holm-corrected): {}",
        store.all()?.iter().filter(|e| e.stage == 1).count(),
        cfg.delta,
        if active.is_empty() {
            "none".to_string()
        } else {
            active
                .iter()
                .map(|p| p.name())
                .collect::<Vec<_>>()
                .join(", ")
        }
    ));

    // Stage 2, then the choice of the best among its top designs on fresh pairs.
    let dims = stage2::dims(&results, &active, &cfg.stage2.params);
    let p2 = ctx.progress("stage 2", cfg.stage2.samples.get())?;
    let rows2 = stage2::search(&ctx, &dims, &results, &|r| p2.tick(r))?;
    p2.finish();
    let stage2_base = stage2::baseline(&ctx)?;
    let (choice, best, search_best) =
        confirm::choose(&ctx, &rows2, &results, &stage2::settings(&ctx))?;
    watch.line(format!(
        "stage 2: {} evaluations over {} (baseline {} {} on the search pairs)",
        rows2.len(),
        dims.iter()
            .map(|d| d.param.name())
            .collect::<Vec<_>>()
            .join(", "),
        objective.name(),
        score_text(stage2_base.score),
    ));
    watch.line(format!(
        "choice: {} candidates raced the baseline on the confirmation pairs ({} evaluations); chosen: {} (its improvement is measured on stage 3's held-out pairs, not on the pairs that chose it)",
        choice.candidates.len(),
        choice.evaluations,
        chosen_text(&choice),
    ));

    // The damping × friction grid (paper Fig. 1).
    if cfg.grid.points.get() > 0 {
        let pg = ctx.progress("grid", grid::evaluations(cfg.grid.points.get()))?;
        grid::run(&ctx, &|r| pg.tick(r))?;
        pg.finish();
    }

    // Each finger's length alone (paper Fig. 4).
    if !cfg.fingertips.values.is_empty() {
        let pf = ctx.progress(
            "fingers",
            fingertips::evaluations(&cfg.fingertips.values, ctx.hand.fingers.len()),
        )?;
        fingertips::run(&ctx, &|r| pf.tick(r))?;
        pf.finish();
    }

    // Stage 3 on the held-out pairs.
    let cells = stage3::cells(&ctx, &best, search_best.as_ref());
    let p3 = ctx.progress("stage 3", stage3::evaluations(&cells))?;
    stage3::run(&ctx, &cells, &|r| p3.tick(r))?;
    p3.finish();

    let record = crate::run::RunRecord::open(dir, &store)?;
    write_outputs(&record, &mut |line| watch.line(line))?;
    store.set_finished(true)?;
    crate::report::media::render_for_run(&record, &mut |line| watch.line(line));
    for t in record.stage3() {
        watch.line(format!(
            "stage 3 {} {}: {} {:+.3} (95% CI {}, Wilcoxon p {:.3}, Holm p {:.3}, {}/{} wins): {}",
            crate::protocol::controller_name(t.controller),
            t.comparison,
            t.metric_label(),
            t.diff.mean,
            crate::stats::interval_shown(
                t.diff.ci_lo,
                t.diff.ci_hi,
                crate::stats::why_uncomputable(&t.diff),
                signed3
            ),
            t.diff.p,
            t.p_holm,
            t.diff.wins,
            t.diff.n,
            t.verdict.text()
        ));
    }
    for c in crate::run::controller_comparisons(record.rows()) {
        use crate::stats::{interval_shown, shown, why_no_spread, why_uncomputable};
        let why = why_no_spread(&c.spread);
        let sd = |x: f64| shown(x, why, |x| format!("{x:.3}"));
        let ratio = if c.spread.ratio.is_finite() {
            format!(
                "{:.2} (95% CI {})",
                c.spread.ratio,
                interval_shown(c.spread.ratio_ci.0, c.spread.ratio_ci.1, why, |x| format!(
                    "{x:.2}"
                ))
            )
        } else {
            format!("— ({why})")
        };
        watch.line(format!(
            "stage 3 {} hand, DIAL-MPC − MPPI rotation over {} pairs: {:+.3} rad (95% CI {}, Wilcoxon p {:.3}); sd over the pairs DIAL-MPC {}, MPPI {}, ratio {ratio}",
            c.hand,
            c.diff.n,
            c.diff.mean,
            interval_shown(
                c.diff.ci_lo,
                c.diff.ci_hi,
                why_uncomputable(&c.diff),
                signed3
            ),
            c.diff.p,
            sd(c.spread.sd_a),
            sd(c.spread.sd_b),
        ));
    }
    watch.line(format!(
        "codesign finished in {:.1} s; outputs in {}",
        began.elapsed().as_secs_f64(),
        dir.display()
    ));
    Ok(())
}
