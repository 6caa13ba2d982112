//! `dexco evaluate`: run closed-loop episodes of a design under MPPI or DIAL-MPC and write their metrics (JSON).

use super::{DesignArgs, Failure, check_writable, load_settings, write_file};
use crate::design::Design;
use crate::evaluation::MAX_EPISODES;
use crate::evaluation::{
    EvaluationError, FileJournal, Job, checkpoint_path, report_json, request_json,
};
use crate::hands::HandSpec;
use crate::metrics::{EpisodeResult, Summary};
use crate::progress::EpisodeProgress;
use crate::run::Objective;
use crate::scene::ObjectSpec;
use crate::settings::{ControllerKind, Preset, Settings};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The arguments of `dexco evaluate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub design: DesignArgs,
    /// The controller.
    #[arg(long, value_enum, default_value = "mppi")]
    pub controller: ControllerKind,
    /// The evaluator: `default` (dexco's baseline hand and reward with a yaw goal, which turns the cube) or
    /// `paper` (the Menagerie hand and the paper's eq. 1 with Table I weights, read literally).
    #[arg(long, value_enum, default_value = "default")]
    pub preset: Preset,
    /// One object: cube, cylinder, prism or a set member (set10:3).
    #[arg(long, conflicts_with = "objects")]
    pub object: Option<String>,
    /// A set of objects: set10 (the search set), heldout10 (held out) or replica10 (held out for a replication).
    #[arg(long)]
    pub objects: Option<String>,
    /// Episodes per object.
    #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
    pub episodes: usize,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub seed: u64,
    /// Controller and episode settings: `--set mppi.samples=40 --set episode.steps=500`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Where to write the JSON of the metrics. While the episodes run, FILE.checkpoint.json (FILE with that
    /// extension) keeps the finished episodes and the one under way; the same command run again after a kill
    /// or crash goes on from it, to the same results. FILE appears only when the evaluation has finished; the
    /// checkpoint is then removed.
    #[arg(long, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
    /// Seconds of work between checkpoints of the episode under way (0: after every control step). Finished
    /// episodes are always kept. Off a terminal, where there is no progress bar, a progress line goes to
    /// stderr as often.
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = 60.0,
        allow_negative_numbers = true
    )]
    pub checkpoint_every: f64,
}

/// Runs `dexco evaluate`.
pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        design,
        controller,
        preset,
        object,
        objects,
        episodes,
        seed,
        set,
        out,
        checkpoint_every,
    } = args;
    if !(1..=MAX_EPISODES).contains(&episodes) {
        return Err(Failure::input(format!(
            "--episodes {episodes} is out of range [1, {MAX_EPISODES}]"
        )));
    }
    if !(checkpoint_every.is_finite() && checkpoint_every >= 0.0) {
        return Err(Failure::input(format!(
            "--checkpoint-every {checkpoint_every}: must be a number of seconds ≥ 0"
        )));
    }
    let (hand, design) = design.design(&preset.hand())?;
    let settings = load_settings(preset, &set)?;
    if let Some(path) = &out {
        // Found out before the episodes run, not after; `out` itself appears only when they have.
        check_writable(path)?;
    }
    let objects = match (object, objects) {
        (_, Some(set)) => crate::scene::object_set(&set).map_err(Failure::input)?,
        (Some(name), None) => vec![ObjectSpec::named(&name).map_err(Failure::input)?],
        (None, None) => vec![ObjectSpec::cube()],
    };
    evaluate_command(
        preset,
        (&hand, &design),
        controller,
        &objects,
        (episodes, seed),
        &settings,
        (out.as_deref(), checkpoint_every),
    )
}

fn evaluate_command(
    preset: Preset,
    (hand, design): (&Arc<HandSpec>, &Design),
    controller: ControllerKind,
    objects: &[ObjectSpec],
    (episodes, seed): (usize, u64),
    settings: &Settings,
    (out, checkpoint_every): (Option<&Path>, f64),
) -> Result<(), Failure> {
    let names: Vec<String> = objects.iter().map(|o| o.name.clone()).collect();
    let seeds: Vec<u64> = (0..episodes as u64).map(|e| seed + e).collect();
    let job = Job {
        hand,
        design,
        objects: &names,
        seeds: &seeds,
        controller,
        settings,
        objective: Objective::default(),
    };
    let mut journal = out
        .map(|out| {
            let request = request_json(
                preset,
                hand,
                design,
                controller,
                settings,
                objects,
                (episodes, seed),
            );
            FileJournal::open(checkpoint_path(out), request, &job, checkpoint_every)
        })
        .transpose()
        .map_err(failure)?;
    let pairs = job.pairs().len();
    if let Some(journal) = &journal
        && let Some(kept) = journal.kept()
    {
        let at = kept
            .current
            .as_ref()
            .map(|c| format!(", {} seed {} at control step {}", c.object, c.seed, c.steps))
            .unwrap_or_default();
        println!(
            "resuming from {}: {} of {pairs} episodes done{at}",
            journal.path().display(),
            kept.done.len(),
        );
    }
    let mut progress = EpisodeProgress::new(pairs, settings.episode.steps, checkpoint_every);
    let outcome = match &mut journal {
        Some(journal) => journal.run(&job, &mut progress).map_err(failure)?,
        None => job.run(&mut progress),
    };
    progress.finish_and_clear();
    let results = outcome.episodes;
    let summary = Summary::of(&results);
    print_results(preset, &results, &summary);
    if let Some(path) = out {
        let json = report_json(
            preset, hand, design, controller, settings, &results, &summary,
        );
        write_file(
            path,
            &serde_json::to_string_pretty(&json).map_err(Failure::internal)?,
        )?;
        println!("wrote {}", path.display());
    }
    if let Some(journal) = journal {
        journal.clear();
    }
    Ok(())
}

/// An evaluation's error as the command's: bad input (exit code 2) when the input caused it.
fn failure(e: EvaluationError) -> Failure {
    if e.is_input() {
        Failure::input(e)
    } else {
        Failure::internal(e)
    }
}

fn print_results(preset: Preset, results: &[EpisodeResult], summary: &Summary) {
    println!(
        "{:<12} {:>5} {:>9} {:>11} {:>9} {:>7} {:>8} {:>8}",
        "object", "seed", "status", "return", "rot_z rad", "drop", "contacts", "wall s"
    );
    for r in results {
        println!(
            "{:<12} {:>5} {:>9} {:>11.1} {:>9.3} {:>7} {:>8.2} {:>8.2}",
            r.object,
            r.seed,
            format!("{:?}", r.status).to_lowercase(),
            r.return_,
            r.rotation_z_rad,
            r.time_to_drop_s
                .map(|t| format!("{t:.2}s"))
                .unwrap_or_else(|| "-".into()),
            r.mean_contacts,
            r.wall_s
        );
        if let Some(e) = &r.error {
            println!("  error: {e}");
        }
    }
    // The episodes that ran (failed ones have no metrics): their sd needs two, their mean one.
    let ran = summary.episodes - summary.failed;
    let why = crate::stats::why_no_sd(ran, "episode");
    let mean_sd = |m: &crate::metrics::MeanStd, digits: usize| {
        let show = |x: f64| format!("{x:.digits$}");
        match &why {
            Some(why) if ran == 0 => format!("— ({why})"),
            Some(why) => format!("{} ± — ({why})", show(m.mean)),
            None => format!("{} ± {}", show(m.mean), show(m.std)),
        }
    };
    println!(
        "summary ({} preset): return {}, rotation_z {} rad, drops {}/{}, diverged {}, failed {}, wall {} s/episode",
        preset.name(),
        mean_sd(&summary.return_, 1),
        mean_sd(&summary.rotation_z_rad, 3),
        summary.drops,
        summary.episodes,
        summary.diverged,
        summary.failed,
        crate::stats::shown(summary.wall_s.mean, "no episodes ran", |x| format!(
            "{x:.2}"
        ))
    );
}
