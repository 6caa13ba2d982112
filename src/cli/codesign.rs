//! `dexco codesign`: co-design the hand: stages 1–3 and the report; the same command again resumes.

use super::{Failure, SharedStore, seconds_at_least_zero};
use crate::design::Param;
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

/// Runs `dexco codesign`.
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
    let mut cfg = crate::pipeline::CodesignConfig::load(&preset, config.as_deref())
        .map_err(Failure::input)?;
    if hand.is_some() {
        cfg.hand = hand;
        cfg.hand_map = hand_map;
    }
    let hand = cfg.load_hand().map_err(Failure::input)?;
    fit_to_hand(&mut cfg, &hand);
    if let Some(file) = start {
        let design = crate::design::Design::from_file_over(&file, &hand.baseline())
            .map_err(|e| Failure::input(format!("--start {}: {e}", file.display())))?;
        cfg.start = design.differences();
    }
    crate::pipeline::run_with(&cfg, &out, &opts).map_err(|e| match &e {
        crate::pipeline::PipelineError::Config(_)
        | crate::pipeline::PipelineError::HandFile(_)
        | crate::pipeline::PipelineError::Design(_)
        | crate::pipeline::PipelineError::OutDir { .. } => Failure::input(e),
        crate::pipeline::PipelineError::Hand(h) if h.is_input() => Failure::input(h),
        e if e.is_store_input() => Failure::input(e),
        crate::pipeline::PipelineError::Lock(l) if l.is_input() => Failure::input(e),
        _ => Failure::internal(e),
    })
}

/// Fits stage 1's parameters to the hand: a per-joint or per-finger parameter of a joint or finger the hand does
/// not have (a preset names the built-in hand's) gives way to the same family on each of the hand's own, and on a
/// hand whose fingertips cannot be lengthened the fingertip-length parameters and the sweep are left out, as are
/// the morphology families on a hand whose shape they cannot edit.
fn fit_to_hand(cfg: &mut crate::pipeline::CodesignConfig, hand: &crate::hands::HandSpec) {
    let base = hand.baseline();
    let foreign: Vec<Param> = cfg
        .stage1
        .params
        .iter()
        .copied()
        .filter(|p| !base.has(*p))
        .collect();
    if !foreign.is_empty() {
        cfg.stage1.params.retain(|p| base.has(*p));
        let families = |p: &Param| match p {
            Param::RangeExpand(_) => 0,
            _ => 1,
        };
        for p in base.params() {
            let wanted = matches!(p, Param::RangeExpand(_) | Param::TipLengthScale(_))
                && foreign.iter().any(|f| families(f) == families(&p))
                && !cfg.stage1.params.contains(&p);
            if wanted {
                cfg.stage1.params.push(p);
            }
        }
        println!(
            "hand {}: stage 1 searches its own joints and fingers ({} parameters in place of {})",
            hand.name,
            cfg.stage1
                .params
                .iter()
                .filter(|p| matches!(p, Param::RangeExpand(_) | Param::TipLengthScale(_)))
                .count(),
            foreign.len()
        );
    }
    // Stage 2's always-searched parameters the hand has and can take; the fingertip length's family rule
    // below applies to them too.
    cfg.stage2
        .params
        .retain(|p| base.has(*p) && (!p.is_morphology() || hand.applies(*p)));
    let shape: Vec<Param> = cfg
        .stage1
        .params
        .iter()
        .copied()
        .filter(|p| p.is_morphology() && !hand.applies(*p))
        .collect();
    if let Some(why) = shape.first().and_then(|p| hand.why_not(*p)) {
        cfg.stage1.params.retain(|p| !shape.contains(p));
        println!(
            "hand {}: no search of its shape ({} morphology parameters left out: {why})",
            hand.name,
            shape.len()
        );
    }
    if let Some(why) = &hand.no_tip_length {
        let before = cfg.stage1.params.len() + cfg.fingertips.values.len();
        cfg.stage1
            .params
            .retain(|p| !matches!(p, Param::TipLengthScaleAll | Param::TipLengthScale(_)));
        cfg.stage2
            .params
            .retain(|p| !matches!(p, Param::TipLengthScaleAll | Param::TipLengthScale(_)));
        cfg.fingertips.values.clear();
        if cfg.stage1.params.len() + cfg.fingertips.values.len() != before {
            println!("hand {}: no fingertip-length search ({why})", hand.name);
        }
    }
}
