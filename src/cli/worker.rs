//! `dexco worker`: evaluate a study's pending designs from a PostgreSQL store, on any machine.

use super::{Failure, SharedStore, seconds_at_least_zero};

/// The arguments of `dexco worker`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The PostgreSQL store, `postgresql://user@host:port/db`.
    #[arg(long, value_name = "URL")]
    pub store: String,
    /// Work only for this study (default: for any unfinished study in the store).
    #[arg(long, value_name = "NAME")]
    pub study: Option<String>,
    /// Rollout threads per evaluation.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// The lease's length, s: a worker that stops heart-beating loses its evaluation after this long.
    #[arg(long, default_value_t = 60.0)]
    pub lease: f64,
    /// Stop after this many evaluations.
    #[arg(long, value_name = "N")]
    pub max_evaluations: Option<usize>,
    /// Seconds of an evaluation's work between two checkpoints of it in the store (0: after every control
    /// step): whoever claims it next goes on from the last one.
    #[arg(long, value_name = "S", default_value_t = crate::evaluation::CHECKPOINT_EVERY_S)]
    pub checkpoint_every: f64,
    /// The study's hand file, where it is on this machine (default: the file the study recorded, if it
    /// recorded one); checked against the hash the study recorded.
    #[arg(long, value_name = "FILE.xml")]
    pub hand: Option<std::path::PathBuf>,
    /// The hand's mapping file, if not FILE.toml beside --hand.
    #[arg(long, value_name = "FILE.toml", requires = "hand")]
    pub hand_map: Option<std::path::PathBuf>,
}

/// Runs `dexco worker`; Ctrl-C gives the evaluation under way back with its progress and exits with code 130.
pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        store,
        study,
        threads,
        lease,
        max_evaluations,
        checkpoint_every,
        hand,
        hand_map,
    } = args;
    let checkpoint_every = seconds_at_least_zero("--checkpoint-every", checkpoint_every)?;
    let shared = SharedStore {
        store: Some(store.clone()),
        study: None,
        lease: Some(lease),
    };
    shared.options(None)?;
    if threads == 0 {
        return Err(Failure::input("--threads: must be at least 1"));
    }
    let s = crate::store::Store::connect(
        &store,
        study.as_deref().unwrap_or(""),
        std::time::Duration::from_secs(120),
    )
    .map_err(|e| {
        if e.is_input() {
            Failure::input(e)
        } else {
            Failure::internal(e)
        }
    })?;
    let hand_failure = |e: crate::run::hand_file::RunHandError| {
        if e.is_input() {
            Failure::input(e)
        } else {
            Failure::internal(e)
        }
    };
    crate::run::hand_file::refuse_mixed_hands(&s).map_err(hand_failure)?;
    let hand = if hand.is_some() {
        super::load_hand(hand.as_deref(), hand_map.as_deref())?
    } else if let Some(spec) = crate::run::hand_file::recorded_hand(&s).map_err(hand_failure)? {
        std::sync::Arc::new(spec)
    } else {
        crate::hands::HandSpec::allegro()
    };
    crate::run::hand_file::verify(&s, &hand).map_err(hand_failure)?;
    let opts = crate::worker::WorkerOptions {
        threads,
        lease_s: lease,
        max_evaluations,
        checkpoint_every_s: checkpoint_every,
        hand,
        ..Default::default()
    };
    super::stop_on_ctrl_c(&opts.cancel);
    // A row the worker claimed that does not read back (another program wrote it) is the user's to fix.
    let r = crate::worker::run(&s, &opts).map_err(|e| match &e {
        crate::worker::WorkerError::Evaluation(crate::evaluation::EvaluationError::Cancelled) => {
            Failure::interrupted(
                "interrupted; the evaluation under way was given back with its progress, for any worker to go on from",
            )
        }
        crate::worker::WorkerError::Store(s) if s.is_input() => Failure::input(e),
        _ => Failure::internal(e),
    })?;
    println!(
        "worker {}: {} evaluations stored, {} refused (lease lost)",
        crate::store::worker_name(),
        r.completed,
        r.refused
    );
    Ok(())
}
