//! The command line: `dexco params | scene | evaluate | bench`.

use crate::config::{ControllerKind, Preset, Settings};
use crate::design::{Design, Param};
use crate::episode::{EpisodeResult, Summary};
use crate::scene::{ObjectSpec, Scene};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};

/// An error that ends the command: one line for the user and the exit code.
#[derive(Debug)]
pub struct Failure {
    pub message: String,
    /// 2 for bad input, 1 for anything else.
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
}

/// dexco co-designs a dexterous hand (Allegro, palm up) and its controller for in-hand rotation about the
/// vertical axis: MPPI judges each candidate hand, Bayesian optimisation searches the hand's physical parameters,
/// DIAL-MPC drives the best hand. Physics is MuJoCo 3.17.
#[derive(Debug, Parser)]
#[command(name = "dexco", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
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
            in_flight: None,
            checkpoint_every_s: None,
        })
    }
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the design space: each parameter's range, unit and baseline.
    ///
    /// Every parameter's name (as design files and `--param` take it), range, unit, baseline value and what it
    /// changes in the model.
    Params,
    /// Write the MJCF of a hand and object, with the settled start as keyframe `home`.
    ///
    /// The scene of a design (hand + object) with the settled initial state as keyframe `home`, loadable by
    /// MuJoCo's own tools (`python -m mujoco.viewer --mjcf FILE.xml`, `simulate FILE.xml`).
    Scene {
        /// Design file (TOML or JSON, `name = value`; missing names keep the baseline).
        #[arg(long, value_name = "FILE")]
        design: Option<PathBuf>,
        /// Design parameters on the command line, applied after the file: `--param tip_friction=0.7`.
        #[arg(long = "param", value_name = "NAME=VALUE")]
        params: Vec<String>,
        /// Object: cube, cylinder, prism, or a set member such as set10:3.
        #[arg(long, default_value = "cube")]
        object: String,
        /// The hand to start from: `default` (dexco's baseline) or `paper` (the Menagerie reference hand).
        #[arg(long, value_enum, default_value = "default")]
        preset: Preset,
        /// Where to write the MJCF.
        #[arg(long, value_name = "FILE.xml")]
        out: PathBuf,
    },
    /// Run closed-loop episodes of a design under MPPI or DIAL-MPC and write their metrics (JSON).
    ///
    /// Each episode starts from the scene's settled state; episode i of object o uses seed SEED + i. Settings
    /// keys for --set: mppi.samples (K), mppi.horizon (H, control steps), mppi.iterations (N), mppi.sigma
    /// (noise std as a fraction of each joint's range), mppi.temperature (λ as a multiple of the cost std),
    /// mppi.knots (0 = per step), mppi.interpolation (zero|linear|cubic|quadratic), mppi.control_cost (R),
    /// mppi.home_tail (0–1, the plan's end pulled toward the home grasp), mppi.regrasp_gap (m, 0 = off: re-grasp
    /// the object where it lies once the fingertips' mean distance to it has stayed above this for
    /// mppi.regrasp_after control steps), mppi.regrasp_lift (0–1, how far the fingers lift toward the open
    /// posture on the way), mppi.regrasp_far_side (m, the new grasp's preference for contacts away from the palm
    /// centre), episode.steps (0.02 s each), threads,
    /// plan.dt, plan.iterations, plan.ls_iterations (the controllers' planning model), reward.w_* (weights of
    /// eq. 1, w_goal of the moving yaw goal, w_offset of the linear centre term, w_slide of the object's
    /// horizontal speed), reward.twist_cap (rad/s), reward.goal_max_lead (rad), reward.omega_target (rad/s
    /// about z), reward.finger_margin (m), reward.drop_radius (m); for DIAL-MPC
    /// dial.samples, dial.horizon, dial.nodes, dial.iterations, dial.iterations_init, dial.temperature,
    /// dial.horizon_factor, dial.trajectory_factor, dial.sigma.
    Evaluate {
        /// Design file (TOML or JSON).
        #[arg(long, value_name = "FILE")]
        design: Option<PathBuf>,
        /// Design parameters, applied after the file: `--param kp=20`.
        #[arg(long = "param", value_name = "NAME=VALUE")]
        params: Vec<String>,
        /// The controller.
        #[arg(long, value_enum, default_value = "mppi")]
        controller: ControllerKind,
        /// The evaluator: `default` (dexco's baseline hand and reward with a yaw goal, which turns the cube) or
        /// `paper` (the Menagerie hand and the paper's eq. 1 with Table I weights, read literally).
        #[arg(long, value_enum, default_value = "default")]
        preset: Preset,
        /// One object: cube, cylinder, prism or a set member (set10:3).
        #[arg(long, conflicts_with = "objects")]
        object: Option<String>,
        /// A set of objects: set10 or heldout10.
        #[arg(long)]
        objects: Option<String>,
        /// Episodes per object.
        #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
        episodes: usize,
        /// Seed of the first episode.
        #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
        seed: u64,
        /// Controller and episode settings: `--set mppi.samples=40 --set episode.steps=500`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Where to write the JSON of the metrics. While the episodes run, FILE.checkpoint.json (FILE with that
        /// extension) keeps the finished episodes and the one under way; the same command run again after a kill
        /// or crash goes on from it, to the same results. FILE appears only when the evaluation has finished; the
        /// checkpoint is then removed.
        #[arg(long, value_name = "FILE.json")]
        out: Option<PathBuf>,
        /// Seconds of work between checkpoints of the episode under way (0: after every control step). Finished
        /// episodes are always kept. Off a terminal, where there is no progress bar, a progress line goes to
        /// stderr as often.
        #[arg(
            long,
            value_name = "SECONDS",
            default_value_t = 60.0,
            allow_negative_numbers = true
        )]
        checkpoint_every: f64,
    },
    /// Render an episode: an H.264 video, a frame strip and the episode's metrics.
    ///
    /// Runs the episode as `evaluate` does and writes DIR/rollout.mp4 (H.264, one frame per control step, 50
    /// fps), DIR/strip.png (frames at even times) and DIR/episode.json (evaluate's metrics).
    ///
    /// Two or more --design give one video with the hands side by side, on the same object and seed. Needs
    /// `ffmpeg` and offscreen OpenGL through EGL (Debian: ffmpeg libegl1 libegl-mesa0 libgl1-mesa-dri).
    Render {
        /// Design file (TOML or JSON); repeat for hands side by side. None: the baseline.
        #[arg(long, value_name = "FILE")]
        design: Vec<PathBuf>,
        /// The object: cube, cylinder, prism or a set member (set10:3).
        #[arg(long, default_value = "cube")]
        object: String,
        /// The controller.
        #[arg(long, value_enum, default_value = "mppi")]
        controller: ControllerKind,
        /// The evaluator (see `evaluate --help`).
        #[arg(long, value_enum, default_value = "default")]
        preset: Preset,
        /// The episode's seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Control steps (0.02 s each); the same as --set episode.steps=N.
        #[arg(long)]
        steps: Option<usize>,
        /// Frames in strip.png (1–12): six at 400 × 300; fewer are larger, with larger text, up to 640 × 480
        /// (three frames make a strip that stays legible at a web page's width).
        #[arg(long, default_value_t = crate::render::STRIP_FRAMES)]
        strip_frames: usize,
        /// Controller and episode settings, as for `evaluate`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// The output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Co-design the hand: stages 1–3 and the report; the same command again resumes.
    ///
    /// Stage 1 (each parameter alone, confirmed on fresh pairs), stage 2 (the active ones jointly), the
    /// damping × friction grid, each finger's length alone, stage 3 (MPPI and DIAL-MPC on the best hand, the
    /// baseline and the paper's hand, on held-out objects and seeds), then the report. Every evaluation is
    /// stored in DIR/runs.sqlite.
    Codesign {
        /// A TOML file merged over the preset (docs/method.md lists the keys).
        #[arg(long, value_name = "FILE.toml")]
        config: Option<PathBuf>,
        /// `quick` (every stage, small budgets, minutes), `study` (a verdict meant to hold: ≤ 60 min on two
        /// cores without its DIAL-MPC check) or `paper` (the paper's budgets, hours).
        #[arg(long, default_value = "quick")]
        preset: String,
        /// The run directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// A hand design of yours (TOML or JSON, like `--design` elsewhere): it races for the best beside the
        /// baseline and the paper's hand, so a study says whether its search beat your design.
        #[arg(long, value_name = "FILE.toml")]
        start: Option<PathBuf>,
        #[command(flatten)]
        shared: SharedStore,
        /// In a PostgreSQL store: evaluations this process runs at once (default: `parallel_designs`); the
        /// others wait for workers.
        #[arg(long, value_name = "N")]
        evaluators: Option<usize>,
        /// Evaluations of one search proposed ahead while others run (pending points enter the search as kriging
        /// believers); 1 (the default) proposes each step after the previous one is done, reproducibly.
        #[arg(long, value_name = "Q")]
        in_flight: Option<usize>,
        /// Seconds of an evaluation's work between two checkpoints of it in the store (0: after every control
        /// step): a killed run goes on from the last one, inside the episode, bit for bit.
        #[arg(long, value_name = "S", default_value_t = crate::store::CHECKPOINT_EVERY_S)]
        checkpoint_every: f64,
    },
    /// Evaluate a study's pending designs from a PostgreSQL store, on any machine.
    ///
    /// Joins a running study: claims one pending evaluation at a time under a lease, keeps the lease alive with
    /// a heartbeat, stores the result while the lease holds; exits when the study is done.
    Worker {
        /// The PostgreSQL store, `postgresql://user@host:port/db`.
        #[arg(long, value_name = "URL")]
        store: String,
        /// Work only for this study (default: for any unfinished study in the store).
        #[arg(long, value_name = "NAME")]
        study: Option<String>,
        /// Rollout threads per evaluation.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// The lease's length, s: a worker that stops heart-beating loses its evaluation after this long.
        #[arg(long, default_value_t = 60.0)]
        lease: f64,
        /// Stop after this many evaluations.
        #[arg(long, value_name = "N")]
        max_evaluations: Option<usize>,
        /// Seconds of an evaluation's work between two checkpoints of it in the store (0: after every control
        /// step): whoever claims it next goes on from the last one.
        #[arg(long, value_name = "S", default_value_t = crate::store::CHECKPOINT_EVERY_S)]
        checkpoint_every: f64,
    },
    /// Redraw a run's figures, summary.md and index.html from its store.
    ///
    /// Writes DIR/report/ from the run directory's store alone (also done at the end of `codesign`).
    Report {
        /// The run directory.
        dir: PathBuf,
        /// Also render the best and baseline hands again (report/media/: strip, video, episode.json).
        #[arg(long)]
        render: bool,
        #[command(flatten)]
        shared: SharedStore,
    },
    /// Measure physics throughput against a plain MuJoCo step loop, and the controllers' cost per step.
    ///
    /// Steps/s inside MPPI's rollouts against a plain mj_step loop on the same scene and controls, with 1 thread
    /// and with all cores, and the wall time per control step.
    Bench {
        /// Repetitions of each measurement (medians are reported).
        #[arg(long, default_value_t = 5, allow_negative_numbers = true)]
        repeats: usize,
        /// Controller settings, as for `evaluate`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Also time DIAL-MPC control steps at the `dial.*` settings (≈ 3 s each at the defaults).
        #[arg(long)]
        dial: bool,
        /// Instead of physics: time claim-and-complete round trips on this PostgreSQL store (in a study of their
        /// own, `bench-<host>-<pid>`).
        #[arg(long, value_name = "URL")]
        store: Option<String>,
    },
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

/// The most episodes per object `evaluate` runs.
pub const MAX_EPISODES: usize = 10_000;

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Params => {
            print!("{}", params_table());
            Ok(())
        }
        Command::Scene {
            design,
            params,
            object,
            preset,
            out,
        } => {
            let design = load_design(design.as_deref(), &params, &preset.hand())?;
            let object = ObjectSpec::named(&object).map_err(Failure::input)?;
            let scene = Scene::build(&design, &object).map_err(Failure::input)?;
            write_file(&out, &scene.to_xml())?;
            println!(
                "wrote {} ({} on the {} design, keyframe 'home')",
                out.display(),
                object.name,
                design_label(&design)
            );
            Ok(())
        }
        Command::Evaluate {
            design,
            params,
            controller,
            preset,
            object,
            objects,
            episodes,
            seed,
            set,
            out,
            checkpoint_every,
        } => {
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
            let design = load_design(design.as_deref(), &params, &preset.hand())?;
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
        Command::Codesign {
            config,
            preset,
            out,
            start,
            shared,
            evaluators,
            in_flight,
            checkpoint_every,
        } => {
            if in_flight == Some(0) {
                return Err(Failure::input("--in-flight: must be at least 1"));
            }
            let mut opts = shared.options(evaluators)?;
            opts.in_flight = in_flight;
            opts.checkpoint_every_s = Some(seconds_at_least_zero(
                "--checkpoint-every",
                checkpoint_every,
            )?);
            let mut cfg = crate::pipeline::CodesignConfig::load(&preset, config.as_deref())
                .map_err(Failure::input)?;
            if let Some(file) = start {
                let design = crate::design::Design::from_file_over(&file, &Design::baseline())
                    .map_err(|e| Failure::input(format!("--start {}: {e}", file.display())))?;
                cfg.start = design.differences();
            }
            crate::pipeline::run_with(&cfg, &out, &opts).map_err(|e| match &e {
                crate::pipeline::PipelineError::Config(_)
                | crate::pipeline::PipelineError::OutDir(_) => Failure::input(e),
                crate::pipeline::PipelineError::Store(s) if s.is_input() => Failure::input(e),
                _ => Failure::internal(e),
            })
        }
        Command::Worker {
            store,
            study,
            threads,
            lease,
            max_evaluations,
            checkpoint_every,
        } => {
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
            let mut s = crate::store::Store::connect(
                &store,
                study.as_deref().unwrap_or(""),
                std::time::Duration::from_secs(120),
            )
            .map_err(Failure::internal)?;
            s.set_checkpoint_every(checkpoint_every);
            let opts = crate::worker::WorkerOptions {
                threads,
                lease_s: lease,
                max_evaluations,
                ..Default::default()
            };
            let r = crate::worker::run(&s, &opts).map_err(Failure::internal)?;
            println!(
                "worker {}: {} evaluations stored, {} refused (lease lost)",
                crate::store::worker_name(),
                r.completed,
                r.refused
            );
            Ok(())
        }
        Command::Report {
            dir,
            shared,
            render,
        } => {
            let opts = shared.options(None)?;
            let store_path = dir.join("runs.sqlite");
            if opts.store_url.is_none() && !store_path.is_file() {
                return Err(Failure::input(format!(
                    "{} is not a codesign run directory (no runs.sqlite)",
                    dir.display()
                )));
            }
            let store = crate::pipeline::open_store(&dir, &opts).map_err(|e| match &e {
                crate::pipeline::PipelineError::Store(s) if s.is_input() => Failure::input(e),
                _ => Failure::internal(e),
            })?;
            let text = store
                .config()
                .map_err(Failure::internal)?
                .ok_or_else(|| Failure::input("the run store has no config"))?;
            // The summary needs the whole config; a run written by another dexco version may not parse (the
            // HTML page alone reads it tolerantly, `RunView`), which is the user's input, not a bug.
            let cfg: crate::pipeline::CodesignConfig = toml::from_str(&text).map_err(|e| {
                Failure::input(format!(
                    "{}: the run's stored config does not parse with this dexco version ({}); rebuild the report with the dexco that wrote the run",
                    dir.display(),
                    e.message().trim()
                ))
            })?;
            crate::pipeline::write_outputs(&store, &cfg, &dir).map_err(Failure::internal)?;
            match crate::run::evaluator::provenance(&store) {
                Ok(p) if p.is_stale() => eprintln!("{}", p.line()),
                Ok(p) => println!("{}", p.line()),
                Err(e) => eprintln!("dexco: the run's evaluator could not be read: {e}"),
            }
            if render {
                crate::report::media::render_for_run(&store, &dir, &mut |line| eprintln!("{line}"));
            }
            println!("wrote {}", dir.join("report").display());
            Ok(())
        }
        Command::Render {
            design,
            object,
            controller,
            preset,
            seed,
            steps,
            strip_frames,
            set,
            out,
        } => {
            if !(1..=crate::render::MAX_STRIP_FRAMES).contains(&strip_frames) {
                return Err(Failure::input(format!(
                    "--strip-frames {strip_frames}: choose 1 to {}",
                    crate::render::MAX_STRIP_FRAMES
                )));
            }
            let mut settings = load_settings(preset, &set)?;
            if let Some(n) = steps {
                settings
                    .set(&format!("episode.steps={n}"))
                    .map_err(Failure::input)?;
            }
            let object = ObjectSpec::named(&object).map_err(Failure::input)?;
            let entrants = render_entrants(&design, &preset.hand())?;
            let job = crate::render::RenderJob {
                entrants,
                object,
                controller,
                settings,
                seed,
                preset,
                strip_frames,
            };
            let outcome = crate::render::render(&job, &out, &mut |line| eprintln!("{line}"))
                .map_err(|e| match e {
                    crate::render::RenderFailure::Internal(_) => Failure::internal(e),
                    _ => Failure::input(e),
                })?;
            for (e, r) in job.entrants.iter().zip(&outcome.results) {
                println!(
                    "{}: return {:.1}, rotation_z {:+.3} rad, {}",
                    e.name,
                    r.return_,
                    r.rotation_z_rad,
                    match r.time_to_drop_s {
                        Some(t) => format!("dropped at {t:.2} s"),
                        None => "no drop".into(),
                    }
                );
            }
            println!(
                "wrote {}, {}, {}: {} frames ({} drawn alongside the episodes, {:.1} ms each); episodes {:.2} s, rendering beyond them {:.2} s ({:.2} s after the last episode), {:.0} % of the whole",
                outcome.video.display(),
                outcome.strip.display(),
                outcome.episode_json.display(),
                outcome.frames,
                outcome.frames_alongside,
                outcome.ms_per_frame,
                outcome.episode_wall_s,
                outcome.render_wall_s,
                outcome.after_episodes_s,
                100.0 * outcome.render_share()
            );
            Ok(())
        }
        Command::Bench {
            store: Some(url),
            repeats,
            ..
        } => {
            if !(1..=1000).contains(&repeats) {
                return Err(Failure::input(format!(
                    "--repeats {repeats} is out of range [1, 1000]"
                )));
            }
            SharedStore {
                store: Some(url.clone()),
                study: None,
                lease: None,
            }
            .options(None)?;
            let study = format!("bench-{}", crate::store::worker_name().replace(':', "-"));
            let s = crate::store::Store::connect(&url, &study, std::time::Duration::from_secs(10))
                .map_err(Failure::internal)?;
            let n = 100 * repeats;
            let mut t = crate::worker::bench_round_trip(&s, n).map_err(Failure::internal)?;
            t.sort_by(f64::total_cmp);
            let at = |q: f64| t[((t.len() - 1) as f64 * q).round() as usize] * 1e3;
            println!(
                "claim-and-complete round trip on {url} (study {study}), {} trips: median {:.2} ms, p90 {:.2} ms, max {:.2} ms",
                t.len(),
                at(0.5),
                at(0.9),
                at(1.0)
            );
            Ok(())
        }
        Command::Bench {
            repeats, set, dial, ..
        } => {
            if !(1..=1000).contains(&repeats) {
                return Err(Failure::input(format!(
                    "--repeats {repeats} is out of range [1, 1000]"
                )));
            }
            let settings = load_settings(Preset::Default, &set)?;
            crate::bench::run(&settings, repeats, dial).map_err(Failure::internal)
        }
    }
}

/// The hands of `dexco render`: each design file under its file name (the baseline when there is none).
fn render_entrants(
    files: &[PathBuf],
    base: &Design,
) -> Result<Vec<crate::render::Entrant>, Failure> {
    if files.is_empty() {
        return Ok(vec![crate::render::Entrant {
            name: "baseline".into(),
            design: base.clone(),
        }]);
    }
    files
        .iter()
        .map(|f| {
            let design = load_design(Some(f), &[], base)?;
            let name = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| design_label(&design));
            Ok(crate::render::Entrant { name, design })
        })
        .collect()
}

/// Parses `--set` settings over the defaults.
pub fn load_settings(preset: Preset, set: &[String]) -> Result<Settings, Failure> {
    let mut settings = preset.settings();
    for s in set {
        settings.set(s).map_err(Failure::input)?;
    }
    settings.check().map_err(Failure::input)?;
    Ok(settings)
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

/// "baseline" or the list of changed parameters.
pub fn design_label(d: &Design) -> String {
    let diff = d.differences();
    if diff.is_empty() {
        "baseline".into()
    } else {
        diff.iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Reads the design file (if any) and applies `name=value` overrides.
pub fn load_design(
    file: Option<&Path>,
    params: &[String],
    base: &Design,
) -> Result<Design, Failure> {
    let mut design = match file {
        Some(path) => Design::from_file_over(path, base).map_err(Failure::input)?,
        None => base.clone(),
    };
    for text in params {
        let (p, v) = Design::parse_assignment(text).map_err(Failure::input)?;
        design.set(p, v).map_err(Failure::input)?;
    }
    Ok(design)
}

/// Writes a file whole (`evaluate::write_whole`), creating its folder; an unwritable path is bad input.
pub fn write_file(path: &Path, text: &str) -> Result<(), Failure> {
    prepare_to_write(path)?;
    crate::evaluate::write_whole(path, text.as_bytes())
        .map_err(|e| Failure::input(format!("cannot write {}: {e}", path.display())))
}

/// Whether [`write_file`] could write `path`, found out without touching it: [`prepare_to_write`], then writes and
/// removes the temporary file beside it.
pub fn check_writable(path: &Path) -> Result<(), Failure> {
    prepare_to_write(path)?;
    let probe = crate::evaluate::temporary_path(path);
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

/// The design-space table as Markdown.
pub fn params_table() -> String {
    let base = Design::baseline();
    let mut out =
        String::from("| name | range | unit | baseline | applied to |\n|---|---|---|---|---|\n");
    for p in Param::all() {
        let i = p.info();
        out.push_str(&format!(
            "| {} | {} – {} | {} | {} | {} |\n",
            p.name(),
            i.lo,
            i.hi,
            i.unit,
            base.get(p),
            i.applied_to
        ));
    }
    out
}
