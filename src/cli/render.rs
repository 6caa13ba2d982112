//! `dexco render`: render an episode: an H.264 video, a frame strip and the episode's metrics.

use super::{Failure, load_design, load_settings};
use crate::design::Design;
use crate::scene::ObjectSpec;
use crate::settings::{ControllerKind, Preset};
use std::path::PathBuf;

/// The arguments of `dexco render`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Design file (TOML or JSON); repeat for hands side by side. None: the baseline.
    #[arg(long, value_name = "FILE")]
    pub design: Vec<PathBuf>,
    /// The object: cube, cylinder, prism or a set member (set10:3).
    #[arg(long, default_value = "cube")]
    pub object: String,
    /// The controller.
    #[arg(long, value_enum, default_value = "mppi")]
    pub controller: ControllerKind,
    /// The evaluator (see `evaluate --help`).
    #[arg(long, value_enum, default_value = "default")]
    pub preset: Preset,
    /// The episode's seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Control steps (0.02 s each); the same as --set episode.steps=N.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Frames in strip.png (1–12): six at 400 × 300; fewer are larger, with larger text, up to 640 × 480
    /// (three frames make a strip that stays legible at a web page's width).
    #[arg(long, default_value_t = crate::render::STRIP_FRAMES)]
    pub strip_frames: usize,
    /// Controller and episode settings, as for `evaluate`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// The output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    #[command(flatten)]
    pub hand: super::HandArgs,
}

/// Runs `dexco render`.
pub fn run(args: Args) -> Result<(), Failure> {
    let Args {
        design,
        object,
        controller,
        preset,
        seed,
        steps,
        strip_frames,
        set,
        out,
        hand,
    } = args;
    let hand = hand.load()?;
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
    let base = preset
        .hand()
        .onto(&hand.baseline())
        .map_err(Failure::input)?;
    let entrants = render_entrants(&design, &base)?;
    for e in &entrants {
        hand.check_design(&e.design).map_err(Failure::input)?;
    }
    let job = crate::render::RenderJob {
        hand,
        entrants,
        object,
        controller,
        settings,
        seed,
        preset,
        strip_frames,
    };
    let outcome = crate::render::render(&job, &out, &mut |line| eprintln!("{line}")).map_err(
        |e| match e {
            crate::render::RenderFailure::Internal(_) | crate::render::RenderFailure::Image(_) => {
                Failure::internal(e)
            }
            _ => Failure::input(e),
        },
    )?;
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
                .unwrap_or_else(|| design.label());
            Ok(crate::render::Entrant { name, design })
        })
        .collect()
}
