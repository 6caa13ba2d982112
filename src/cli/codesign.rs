//! `dexco codesign`: co-design the hand: stages 1–3 and the report; the same command again resumes.

use super::{Failure, SharedStore, seconds_at_least_zero};
use crate::pipeline::{Cancel, PipelineError, Request, RunObserver, StageProgress};
use std::path::PathBuf;

/// The arguments of `dexco codesign`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A TOML file merged over the preset (docs/method.md lists the keys).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// `quick` (every stage, small budgets, minutes), `study` (a verdict meant to hold: ≤ 60 min on two
    /// cores without its DIAL-MPC check), `paper` (the paper's budgets, hours) or `morphology` (the study's
    /// stages over the built-in hand's shape as well, judged on 100 held-out pairs).
    #[arg(long, default_value = "quick")]
    pub preset: String,
    /// The run directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// A hand design of yours (TOML or JSON, like `--design` elsewhere): it races for the best beside the
    /// baseline and the paper's hand, so a study says whether its search beat your design.
    #[arg(long, value_name = "FILE.toml")]
    pub start: Option<PathBuf>,
    #[command(flatten)]
    pub shared: SharedStore,
    /// In a PostgreSQL store: evaluations this process runs at once (default: `parallel_designs`); the
    /// others wait for workers.
    #[arg(long, value_name = "N")]
    pub evaluators: Option<usize>,
    /// A hand given as MJCF, with its mapping beside it (FILE.toml); sets the config's `hand`.
    #[arg(long, value_name = "FILE.xml")]
    pub hand: Option<PathBuf>,
    /// The hand's mapping file, if not FILE.toml beside --hand; sets the config's `hand_map`.
    #[arg(long, value_name = "FILE.toml", requires = "hand")]
    pub hand_map: Option<PathBuf>,
    /// Evaluations of one search proposed ahead while others run (pending points enter the search as kriging
    /// believers); 1 (the default) proposes each step after the previous one is done, reproducibly.
    #[arg(long, value_name = "Q")]
    pub in_flight: Option<usize>,
    /// Seconds of an evaluation's work between two checkpoints of it in the store (0: after every control
    /// step): a killed run goes on from the last one, inside the episode, bit for bit.
    #[arg(long, value_name = "S", default_value_t = crate::evaluation::CHECKPOINT_EVERY_S)]
    pub checkpoint_every: f64,
    /// Run stage 3's DIAL-MPC check again, on the config's `stage3.dial` (which may differ from the run's):
    /// its rows are deleted first, everything before it is kept.
    #[arg(long)]
    pub redo_dial_check: bool,
}

/// Runs `dexco codesign`. Ctrl-C stops it at the next control step of every evaluation under way, each keeping
/// its progress, and exits with code 130; the same command resumes. A second Ctrl-C ends it at once, as a kill
/// does (the run still resumes, from the last checkpoints).
pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        config,
        preset,
        out,
        start,
        shared,
        evaluators,
        hand,
        hand_map,
        in_flight,
        checkpoint_every,
        redo_dial_check,
    } = args;
    if in_flight == Some(0) {
        return Err(Failure::input("--in-flight: must be at least 1"));
    }
    let mut opts = shared.options(evaluators)?;
    opts.in_flight = in_flight;
    opts.redo_dial_check = redo_dial_check;
    opts.checkpoint_every_s = Some(seconds_at_least_zero(
        "--checkpoint-every",
        checkpoint_every,
    )?);
    let request = Request {
        preset,
        config,
        hand,
        hand_map,
        start,
    };
    let (cfg, notes) = request.config().map_err(failure)?;
    let mut printed = Printed::default();
    for note in &notes {
        printed.line(note);
    }
    let cancel = Cancel::new();
    super::stop_on_ctrl_c(&cancel);
    crate::pipeline::run(&cfg, &out, &opts, &mut printed, &cancel).map_err(failure)
}

/// The command line's failure for a pipeline's error: bad input exits with 2, an interrupt with 130, anything
/// else with 1.
fn failure(e: PipelineError) -> Failure {
    match &e {
        PipelineError::Start { path, source } => {
            Failure::input(format!("--start {}: {source}", path.display()))
        }
        PipelineError::Cancelled => Failure::interrupted(e),
        e if e.is_input() => Failure::input(e),
        _ => Failure::internal(e),
    }
}

/// The run's progress and account on the terminal: a bar per stage on stderr when it is a terminal, a line per
/// finished evaluation on stdout otherwise, the account's lines on stdout.
#[derive(Default)]
struct Printed {
    stage: Option<(&'static str, crate::progress::Stage)>,
}

impl RunObserver for Printed {
    fn stage_began(&mut self, stage: &'static str, total: usize) {
        self.stage_done(stage);
        self.stage = Some((
            stage,
            crate::progress::Stage::new(total, stage, "evaluations"),
        ));
    }

    fn progress(&mut self, p: &StageProgress) {
        if let Some((_, bar)) = self.stage.as_mut().filter(|(name, _)| *name == p.stage) {
            bar.show(p.done, p.taken_up, &p.message());
        }
    }

    fn stage_done(&mut self, _stage: &'static str) {
        if let Some((_, bar)) = self.stage.take() {
            bar.finish_and_clear();
        }
    }

    fn line(&mut self, line: &str) {
        match &self.stage {
            Some((_, bar)) => bar.println(line),
            None => println!("{line}"),
        }
    }
}
