//! `dexco evaluate`: run closed-loop episodes of a design under MPPI or DIAL-MPC and write their metrics (JSON).

use super::{DesignArgs, Failure, MAX_EPISODES, check_writable, load_settings, write_file};
use crate::design::Design;
use crate::episode::{EpisodeCheckpoint, EpisodeResult, Summary};
use crate::evaluation::{
    EvaluationCheckpoint, Job, Observer, checkpoint_path, report_json, request_json,
};
use crate::run::Objective;
use crate::scene::ObjectSpec;
use crate::settings::{ControllerKind, Preset, Settings};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    let request = request_json(
        preset,
        design,
        controller,
        settings,
        objects,
        (episodes, seed),
    );
    let checkpoint_file = out.map(checkpoint_path);
    let names: Vec<String> = objects.iter().map(|o| o.name.clone()).collect();
    let seeds: Vec<u64> = (0..episodes as u64).map(|e| seed + e).collect();
    let job = Job {
        design,
        objects: &names,
        seeds: &seeds,
        controller,
        settings,
        objective: Objective::default(),
    };
    // Object by object, seed by seed: the order of the results and of a checkpoint's finished episodes.
    let pairs = job.pairs();
    let mut resume = None;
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
        if !found.fits(&pairs) {
            return Err(Failure::input(format!(
                "the checkpoint {} lists episodes this evaluation does not run in that order; delete it to start over",
                path.display()
            )));
        }
        let at = found
            .current
            .as_ref()
            .map(|c| format!(", {} seed {} at control step {}", c.object, c.seed, c.steps))
            .unwrap_or_default();
        println!(
            "resuming from {}: {} of {} episodes done{at}",
            path.display(),
            found.done.len(),
            pairs.len()
        );
        resume = Some(found);
    }
    let steps = settings.episode.steps as u64;
    let bar = indicatif::ProgressBar::new(pairs.len() as u64 * steps);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} control steps, {per_sec}, ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let mut watch = Watch {
        request: &request,
        file: checkpoint_file.as_deref(),
        every_s: checkpoint_every,
        resume,
        bar,
        steps,
        pairs: pairs.len(),
        at: (0, String::new(), 0),
        last_write: Instant::now(),
        last_line: Instant::now(),
        error: None,
    };
    let outcome = job.run(&mut watch);
    if let Some(e) = watch.error {
        return Err(e);
    }
    watch.bar.finish_and_clear();
    let results = outcome.episodes;
    let summary = Summary::of(&results);
    print_results(preset, &results, &summary);
    if let Some(path) = out {
        let json = report_json(preset, design, controller, settings, &results, &summary);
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

/// `dexco evaluate` watching its evaluation: a progress bar (a progress line off a terminal) and the checkpoint
/// file, written every `every_s` seconds inside an episode and after every episode.
struct Watch<'a> {
    request: &'a serde_json::Value,
    /// The checkpoint file (none without `--out`).
    file: Option<&'a Path>,
    every_s: f64,
    /// The checkpoint found and checked before the run, to go on from.
    resume: Option<EvaluationCheckpoint>,
    bar: indicatif::ProgressBar,
    /// Control steps per episode.
    steps: u64,
    pairs: usize,
    /// The episode under way: its index, object and seed.
    at: (usize, String, u64),
    last_write: Instant,
    last_line: Instant,
    /// The first checkpoint that could not be written: it ends the evaluation.
    error: Option<Failure>,
}

impl Watch<'_> {
    fn write(&mut self, done: &[EpisodeResult], current: Option<EpisodeCheckpoint>) {
        let Some(path) = self.file else { return };
        let c = EvaluationCheckpoint {
            request: self.request.clone(),
            done: done.to_vec(),
            current,
        };
        if let Err(e) = c.write(path) {
            self.error = Some(Failure::input(format!(
                "cannot write the checkpoint {}: {e}",
                path.display()
            )));
        }
    }
}

impl Observer for Watch<'_> {
    fn load(&mut self) -> Option<EvaluationCheckpoint> {
        self.resume.take()
    }

    fn episode(&mut self, index: usize, object: &str, seed: u64, from_step: usize) {
        let base = index as u64 * self.steps;
        self.bar.set_message(format!("{object} seed {seed}"));
        self.bar.set_position(base + from_step as u64);
        // The rate and ETA count only the work this run does, not the steps taken up from the checkpoint.
        self.bar.reset_eta();
        self.at = (index, object.to_owned(), seed);
        self.last_write = Instant::now();
        self.last_line = Instant::now();
    }

    fn step(&mut self, t: usize) {
        let (index, object, seed) = &self.at;
        self.bar.set_position(*index as u64 * self.steps + t as u64);
        // No bar off a terminal (a batch job's log): a line as often as a checkpoint instead.
        if self.bar.is_hidden() && self.last_line.elapsed().as_secs_f64() >= self.every_s {
            eprintln!(
                "{object} seed {seed}: control step {t}/{} (episode {} of {})",
                self.steps,
                index + 1,
                self.pairs
            );
            self.last_line = Instant::now();
        }
    }

    fn checkpoint(&mut self, done: &[EpisodeResult], current: &dyn Fn() -> EpisodeCheckpoint) {
        if self.file.is_none()
            || self.error.is_some()
            || self.last_write.elapsed().as_secs_f64() < self.every_s
        {
            return;
        }
        self.write(done, Some(current()));
        self.last_write = Instant::now();
    }

    fn finished(&mut self, done: &[EpisodeResult]) -> ControlFlow<()> {
        if self.error.is_none() {
            self.bar.set_position((self.at.0 as u64 + 1) * self.steps);
            self.write(done, None);
        }
        if self.error.is_some() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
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
