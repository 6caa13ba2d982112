//! `dexco evaluate`: run closed-loop episodes of a design under MPPI or DIAL-MPC and write their metrics (JSON).

use super::{DesignArgs, Failure, MAX_EPISODES, check_writable, load_settings, write_file};
use crate::design::Design;
use crate::episode::{EpisodeResult, Summary};
use crate::scene::ObjectSpec;
use crate::settings::{ControllerKind, Preset, Settings};
use std::path::{Path, PathBuf};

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
    /// A set of objects: set10 or heldout10.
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
    let design = design.design(&preset.hand())?;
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
        &design,
        controller,
        &objects,
        (episodes, seed),
        &settings,
        (out.as_deref(), checkpoint_every),
    )
}

fn evaluate_command(
    preset: Preset,
    design: &Design,
    controller: ControllerKind,
    objects: &[ObjectSpec],
    (episodes, seed): (usize, u64),
    settings: &Settings,
    (out, checkpoint_every): (Option<&Path>, f64),
) -> Result<(), Failure> {
    use crate::evaluate::{EvaluationCheckpoint, checkpoint_path, request_json};
    let request = request_json(
        preset,
        design,
        controller,
        settings,
        objects,
        (episodes, seed),
    );
    let checkpoint_file = out.map(checkpoint_path);
    // Object by object, seed by seed: the order of the results and of a checkpoint's finished episodes.
    let pairs: Vec<(&ObjectSpec, u64)> = objects
        .iter()
        .flat_map(|o| (0..episodes as u64).map(move |e| (o, seed + e)))
        .collect();
    let mut saved = EvaluationCheckpoint {
        request: request.clone(),
        done: Vec::new(),
        current: None,
    };
    if let Some(path) = &checkpoint_file
        && let Some(found) = EvaluationCheckpoint::read(path).map_err(Failure::input)?
    {
        if let Some(key) = found.mismatch(&request) {
            return Err(Failure::input(format!(
                "the checkpoint {} is of another evaluation (its {key} differs); delete it to start over",
                path.display()
            )));
        }
        // The same request lists the same episodes, so the finished ones are a prefix of `pairs`.
        let fits = found.done.len() <= pairs.len()
            && found
                .done
                .iter()
                .zip(&pairs)
                .all(|(d, (o, s))| d.object == o.name && d.seed == *s);
        if !fits {
            return Err(Failure::input(format!(
                "the checkpoint {} lists episodes this evaluation does not run in that order; delete it to start over",
                path.display()
            )));
        }
        saved = found;
        let at = saved
            .current
            .as_ref()
            .map(|c| format!(", {} seed {} at control step {}", c.object, c.seed, c.steps))
            .unwrap_or_default();
        println!(
            "resuming from {}: {} of {} episodes done{at}",
            path.display(),
            saved.done.len(),
            pairs.len()
        );
    }
    let write_checkpoint = |c: &EvaluationCheckpoint| -> Result<(), Failure> {
        match &checkpoint_file {
            Some(path) => c.write(path).map_err(|e| {
                Failure::input(format!(
                    "cannot write the checkpoint {}: {e}",
                    path.display()
                ))
            }),
            None => Ok(()),
        }
    };
    let steps = settings.episode.steps as u64;
    let total = pairs.len() as u64 * steps;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} control steps, {per_sec}, ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let mut results = saved.done.clone();
    for (i, &(object, episode_seed)) in pairs.iter().enumerate().skip(results.len()) {
        let base = i as u64 * steps;
        bar.set_message(format!("{} seed {episode_seed}", object.name));
        let resume = saved
            .current
            .take()
            .filter(|c| c.object == object.name && c.seed == episode_seed);
        bar.set_position(base + resume.as_ref().map_or(0, |c| c.steps as u64));
        // The rate and ETA count only the work this run does, not the steps taken up from the checkpoint.
        bar.reset_eta();
        let mut last_write = std::time::Instant::now();
        let mut last_line = std::time::Instant::now();
        let mut write_error = None;
        let r = crate::evaluate::episode_from(
            design,
            object,
            controller,
            settings,
            episode_seed,
            resume.as_ref(),
            &mut |t| {
                bar.set_position(base + t as u64);
                // No bar off a terminal (a batch job's log): a line as often as a checkpoint instead.
                if bar.is_hidden() && last_line.elapsed().as_secs_f64() >= checkpoint_every {
                    eprintln!(
                        "{} seed {episode_seed}: control step {t}/{steps} (episode {} of {})",
                        object.name,
                        i + 1,
                        pairs.len()
                    );
                    last_line = std::time::Instant::now();
                }
            },
            &mut |make| {
                if checkpoint_file.is_none()
                    || write_error.is_some()
                    || last_write.elapsed().as_secs_f64() < checkpoint_every
                {
                    return;
                }
                let c = EvaluationCheckpoint {
                    request: request.clone(),
                    done: results.clone(),
                    current: Some(make()),
                };
                write_error = write_checkpoint(&c).err();
                last_write = std::time::Instant::now();
            },
        );
        if let Some(e) = write_error {
            return Err(e);
        }
        bar.set_position(base + steps);
        results.push(r);
        write_checkpoint(&EvaluationCheckpoint {
            request: request.clone(),
            done: results.clone(),
            current: None,
        })?;
    }
    bar.finish_and_clear();
    let summary = Summary::of(&results);
    print_results(preset, &results, &summary);
    if let Some(path) = out {
        let json =
            crate::evaluate::report_json(preset, design, controller, settings, &results, &summary);
        write_file(
            path,
            &serde_json::to_string_pretty(&json).map_err(Failure::internal)?,
        )?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = &checkpoint_file {
        // The results are in `out` now; a checkpoint left behind would resume a finished evaluation.
        let _ = std::fs::remove_file(path);
    }
    Ok(())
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
    println!(
        "summary ({} preset): return {:.1} ± {:.1}, rotation_z {:.3} ± {:.3} rad, drops {}/{}, diverged {}, failed {}, wall {:.2} s/episode",
        preset.name(),
        summary.return_.mean,
        summary.return_.std,
        summary.rotation_z_rad.mean,
        summary.rotation_z_rad.std,
        summary.drops,
        summary.episodes,
        summary.diverged,
        summary.failed,
        summary.wall_s.mean
    );
}
