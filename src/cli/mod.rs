//! The command line: one module per subcommand (its arguments and the library calls it makes), and here what
//! they share: the parsed command line, and failures as exit codes (the library loaders' typed errors as bad
//! input).

pub mod bench;
pub mod codesign;
pub mod compare;
pub mod evaluate;
pub mod params;
pub mod render;
pub mod report;
pub mod scene;
pub mod worker;

use crate::design::Design;
use crate::hands::HandSpec;
use crate::settings::{Preset, Settings};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// An error that ends the command: one line for the user and the exit code.
#[derive(Debug)]
pub struct Failure {
    pub message: String,
    /// 2 for bad input, 130 for an interrupt, 1 for anything else.
    pub code: i32,
}

impl Failure {
    /// Bad input: exit code 2.
    pub fn input(message: impl std::fmt::Display) -> Failure {
        Failure {
            message: message.to_string(),
            code: 2,
        }
    }
    /// Something failed that the input did not cause: exit code 1.
    pub fn internal(message: impl std::fmt::Display) -> Failure {
        Failure {
            message: message.to_string(),
            code: 1,
        }
    }
    /// Stopped by Ctrl-C: exit code 130, as a shell reports a process ended by SIGINT.
    pub fn interrupted(message: impl std::fmt::Display) -> Failure {
        Failure {
            message: message.to_string(),
            code: 130,
        }
    }
}

/// dexco co-designs a dexterous hand (Allegro, palm up) and its controller for in-hand rotation about the
/// vertical axis: MPPI judges each candidate hand, Bayesian optimisation searches the hand's physical parameters,
/// DIAL-MPC drives the best hand. Physics is MuJoCo 3.17.
#[derive(Debug, Parser)]
#[command(name = "dexco", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Log what dexco does behind the progress lines (store retries, leases, checkpoints) to standard error;
    /// `RUST_LOG` (e.g. `RUST_LOG=dexco=trace`) overrides it. Without either, only warnings are logged.
    #[arg(long, short, global = true)]
    pub verbose: bool,
}

/// A shared (PostgreSQL) run store, for `codesign` and `report`.
#[derive(Debug, Clone, clap::Args)]
pub struct SharedStore {
    /// Keep the evaluations in PostgreSQL (`postgresql://user@host:port/db`) instead of DIR/runs.sqlite, so that
    /// `dexco worker` processes on other machines can evaluate them.
    #[arg(long, value_name = "URL")]
    pub store: Option<String>,
    /// The study's name in the PostgreSQL store (default: the run directory's name).
    #[arg(long, value_name = "NAME", requires = "store")]
    pub study: Option<String>,
    /// The lease of an evaluation in the PostgreSQL store, s.
    #[arg(long, value_name = "S", requires = "store")]
    pub lease: Option<f64>,
}

impl SharedStore {
    fn options(&self, evaluators: Option<usize>) -> Result<crate::pipeline::RunOptions, Failure> {
        if let Some(url) = &self.store
            && !(url.starts_with("postgresql://") || url.starts_with("postgres://"))
        {
            return Err(Failure::input(format!(
                "--store {url}: not a PostgreSQL URL (postgresql://user@host:port/db)"
            )));
        }
        if self.lease.is_some_and(|l| !(l.is_finite() && l >= 1.0)) {
            return Err(Failure::input("--lease: must be a number of seconds ≥ 1"));
        }
        if evaluators == Some(0) {
            return Err(Failure::input("--evaluators: must be at least 1"));
        }
        Ok(crate::pipeline::RunOptions {
            store_url: self.store.clone(),
            study: self.study.clone(),
            evaluators,
            lease_s: self.lease,
            ..Default::default()
        })
    }
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the design space: each parameter's range, unit and baseline.
    ///
    /// Every parameter's name (as design files and `--param` take it), range, unit, baseline value and what it
    /// changes in the model; with `--hand`, the parameters that cannot apply to that hand, and why.
    Params(HandArgs),
    /// Write the MJCF of a hand and object, with the settled start as keyframe `home`.
    ///
    /// The scene of a design (hand + object) with the settled initial state as keyframe `home`, loadable by
    /// MuJoCo's own tools (`python -m mujoco.viewer --mjcf FILE.xml`, `simulate FILE.xml`).
    Scene(scene::Args),
    /// Run closed-loop episodes of a design under MPPI or DIAL-MPC and write their metrics (JSON).
    ///
    /// Each episode starts from the scene's settled state; episode i of object o uses seed SEED + i. The
    /// settings `--set` takes are listed below.
    #[command(after_long_help = crate::settings::settings_help())]
    Evaluate(evaluate::Args),
    /// Render an episode: an H.264 video, a frame strip and the episode's metrics.
    ///
    /// Runs the episode as `evaluate` does and writes DIR/rollout.mp4 (H.264, one frame per control step, 50
    /// fps), DIR/strip.png (frames at even times) and DIR/episode.json (evaluate's metrics).
    ///
    /// Two or more --design give one video with the hands side by side, on the same object and seed. Needs
    /// `ffmpeg` and offscreen OpenGL through EGL (Debian: ffmpeg libegl1 libegl-mesa0 libgl1-mesa-dri).
    Render(render::Args),
    /// Co-design the hand: stages 1–3 and the report; the same command again resumes.
    ///
    /// Stage 1 (each parameter alone, confirmed on fresh pairs), stage 2 (the active ones jointly), the
    /// damping × friction grid, each finger's length alone, stage 3 (MPPI and DIAL-MPC on the best hand, the
    /// baseline and the paper's hand, on held-out objects and seeds), then the report. Every evaluation is
    /// stored in DIR/runs.sqlite.
    Codesign(codesign::Args),
    /// Evaluate a study's pending designs from a PostgreSQL store, on any machine.
    ///
    /// Joins a running study: claims one pending evaluation at a time under a lease, keeps the lease alive with
    /// a heartbeat, stores the result while the lease holds; exits when the study is done. Ctrl-C stops the
    /// evaluation under way at its next control step, keeps its progress in the store and gives its lease back,
    /// so that any worker claims it at once and goes on from there; the worker exits with code 130.
    Worker(worker::Args),
    /// Redraw a run's figures, summary.md and index.html from its store.
    ///
    /// Writes DIR/report/ from the run directory's store alone (also done at the end of `codesign`).
    Report(report::Args),
    /// Compare two runs' chosen hands on the held-out pairs both judged them on, or pool replications (`--pool`).
    ///
    /// A's chosen hand − B's, paired by (object, seed) over stage 3's held-out pairs, under each controller both
    /// runs judged with: rotation, return, and rotation with drops not penalised, Holm-adjusted across the rows.
    /// For two runs made alike but for what their searches did, e.g. `--preset study` with `objective =
    /// "return"` against the same preset's rotation: which objective finds the better hand. Runs on different
    /// evaluators or stage-3 settings are refused.
    ///
    /// `--pool RUN RUN …` pools independent replications (runs whose held-out pairs share no object and no
    /// seed, e.g. one on `heldout10` and one on `replica10`): each stage-3 comparison every run judged on the
    /// same two designs, by inverse-variance weights (common and random effects) with Cochran's Q and I².
    Compare(compare::Args),
    /// Measure physics throughput against a plain MuJoCo step loop, and the controllers' cost per step.
    ///
    /// Steps/s inside MPPI's rollouts against a plain mj_step loop on the same scene and controls, with 1 thread
    /// and with all cores, and the wall time per control step.
    Bench(bench::Args),
}

/// Opens the store of run directory `dir`: PostgreSQL when `opts.store_url` is set, else `dir/runs.sqlite`,
/// which must exist. A directory without one, or a store that is not a run's, is bad input.
pub fn open_run_store(
    dir: &Path,
    opts: &crate::pipeline::RunOptions,
) -> Result<crate::store::Store, Failure> {
    if opts.store_url.is_none() && !dir.join("runs.sqlite").is_file() {
        return Err(Failure::input(format!(
            "{} is not a codesign run directory (no runs.sqlite)",
            dir.display()
        )));
    }
    crate::pipeline::open_store(dir, opts).map_err(|e| match &e {
        crate::pipeline::PipelineError::Store(s) if s.is_input() => Failure::input(e),
        _ => Failure::internal(e),
    })
}

/// Reads the run in `dir` from its opened store ([`crate::run::RunRecord`]): a run that cannot be read is the
/// user's input (exit code 2), a store that fails underneath is not.
pub fn open_record(
    dir: &Path,
    store: &crate::store::Store,
) -> Result<crate::run::RunRecord, Failure> {
    crate::run::RunRecord::open(dir, store).map_err(|e| {
        if e.is_input() {
            Failure::input(e)
        } else {
            Failure::internal(e)
        }
    })
}

/// A number of seconds given on the command line: finite and ≥ 0, else bad input naming the flag.
fn seconds_at_least_zero(flag: &str, s: f64) -> Result<f64, Failure> {
    if s.is_finite() && s >= 0.0 {
        Ok(s)
    } else {
        Err(Failure::input(format!(
            "{flag} {s}: must be a number of seconds ≥ 0"
        )))
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Params(hand) => params::run(&hand),
        Command::Scene(args) => scene::run(args),
        Command::Evaluate(args) => evaluate::run(args),
        Command::Render(args) => render::run(args),
        Command::Codesign(args) => codesign::run(args),
        Command::Worker(args) => worker::run(args),
        Command::Report(args) => report::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Bench(args) => bench::run(args),
    }
}

/// Parses `--set` settings over the preset's ([`Preset::settings_with`]); a bad one is bad input.
pub fn load_settings(preset: Preset, set: &[String]) -> Result<Settings, Failure> {
    preset.settings_with(set).map_err(Failure::input)
}

/// The hand a subcommand runs on: a design file and `--param` overrides over the `--preset` hand.
#[derive(Debug, Clone, clap::Args)]
pub struct DesignArgs {
    /// Design file (TOML or JSON, `name = value`; missing names keep the --preset hand's values).
    #[arg(long, value_name = "FILE")]
    pub design: Option<PathBuf>,
    /// Design parameters on the command line, applied after the file: `--param tip_friction=0.7`.
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    #[command(flatten)]
    pub hand: HandArgs,
}

impl DesignArgs {
    /// The hand of `--hand` and the design on it: the file (if any) over `base` (its values on the hand's joints
    /// and fingers), then the `--param` overrides ([`load_design`]). A design that sets a family the hand cannot
    /// take is bad input.
    pub fn design(&self, base: &Design) -> Result<(Arc<HandSpec>, Design), Failure> {
        let hand = self.hand.load()?;
        let base = base.onto(&hand.baseline()).map_err(Failure::input)?;
        let design = load_design(self.design.as_deref(), &self.params, &base)?;
        hand.check_design(&design).map_err(Failure::input)?;
        Ok((hand, design))
    }
}

/// The hand a subcommand runs on: the built-in Allegro hand, or an MJCF file with its mapping.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct HandArgs {
    /// A hand given as MJCF (position actuators; the mapping TOML beside it, FILE.toml, or --hand-map).
    #[arg(long, value_name = "FILE.xml")]
    pub hand: Option<PathBuf>,
    /// The hand's mapping file (palm, fingers, joints, actuators, fingertips), if not FILE.toml.
    #[arg(long, value_name = "FILE.toml", requires = "hand")]
    pub hand_map: Option<PathBuf>,
}

impl HandArgs {
    /// The hand of `--hand` (and `--hand-map`), or the built-in Allegro hand.
    pub fn load(&self) -> Result<Arc<HandSpec>, Failure> {
        load_hand(self.hand.as_deref(), self.hand_map.as_deref())
    }
}

/// A hand file with its mapping, or the built-in Allegro hand for `None`; a bad hand is bad input.
pub fn load_hand(hand: Option<&Path>, map: Option<&Path>) -> Result<Arc<HandSpec>, Failure> {
    crate::hands::load(hand, map).map_err(Failure::input)
}

/// Reads the design file (if any) and applies `name=value` overrides ([`Design::load_over`]); a bad one is bad
/// input.
pub fn load_design(
    file: Option<&Path>,
    params: &[String],
    base: &Design,
) -> Result<Design, Failure> {
    Design::load_over(file, params, base).map_err(Failure::input)
}

/// Writes a file whole (`evaluation::write_whole`), creating its folder; an unwritable path is bad input.
pub fn write_file(path: &Path, text: &str) -> Result<(), Failure> {
    prepare_to_write(path)?;
    crate::evaluation::write_whole(path, text.as_bytes())
        .map_err(|e| Failure::input(format!("cannot write {}: {e}", path.display())))
}

/// Whether [`write_file`] could write `path`, found out without touching it: `prepare_to_write`, then writes and
/// removes the temporary file beside it.
pub fn check_writable(path: &Path) -> Result<(), Failure> {
    prepare_to_write(path)?;
    let probe = crate::evaluation::temporary_path(path);
    std::fs::write(&probe, b"")
        .and_then(|()| std::fs::remove_file(&probe))
        .map_err(|e| Failure::input(format!("cannot write {}: {e}", path.display())))
}

/// Creates the folder `path` goes in; a folder at `path` itself is bad input.
fn prepare_to_write(path: &Path) -> Result<(), Failure> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| Failure::input(format!("cannot create {}: {e}", dir.display())))?;
    }
    if path.is_dir() {
        return Err(Failure::input(format!(
            "cannot write {}: it is a folder",
            path.display()
        )));
    }
    Ok(())
}

/// Makes Ctrl-C (SIGINT) set `cancel`, and a second one exit at once.
fn stop_on_ctrl_c(cancel: &crate::evaluation::Cancel) {
    let cancel = cancel.clone();
    let handler = move || {
        if cancel.is_cancelled() {
            std::process::exit(130);
        }
        eprintln!(
            "dexco: stopping at the next control step (every evaluation under way keeps its progress); Ctrl-C again to quit at once"
        );
        cancel.cancel();
    };
    // Without a handler (one was set already in this process) Ctrl-C stops as a kill does: the work resumes.
    if let Err(e) = ctrlc::set_handler(handler) {
        tracing::warn!("Ctrl-C will stop at once, as a kill does: {e}");
    }
}
