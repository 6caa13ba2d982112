//! The rendered episodes of a run's report: the best hand, the baseline and the paper's hand side by side (one
//! camera), on the first held-out object and seed of stage 3, with MPPI at stage 3's settings, in
//! `report/media/`.

use super::ReportError;
use crate::render::{Entrant, RenderJob, RenderOutcome};
use crate::run::RunRecord;
use crate::scene::ObjectSpec;
use crate::settings::{ControllerKind, Settings};

/// Longest clip at the end of `codesign` (control steps, 0.02 s each): stage 3's episode length up to 4 s,
/// so the `quick` preset (100 steps) stays within its time budget.
pub const CLIP_STEPS: usize = 200;

/// The render job of a run: the chosen hand and the baseline, the first stage-3 object and seed, stage 3's MPPI
/// settings. An error for a run that has not chosen a hand yet: there is no best hand to show.
pub fn job_for_run(record: &RunRecord) -> Result<RenderJob, ReportError> {
    let cfg = record.config();
    let preset = cfg.evaluator;
    let mut settings: Settings = preset.settings();
    settings.reward = cfg.reward.clone();
    settings.mppi = cfg.stage3.mppi.clone();
    settings.threads = cfg.threads.get();
    settings.episode.steps = cfg.stage3.steps.get().min(CLIP_STEPS);
    let object = cfg.stage3.objects.first();
    let seed = *cfg.stage3.seeds.first();
    let best = record
        .chosen()
        .ok_or_else(|| ReportError::NotChosen(record.dir().display().to_string()))?
        .clone();
    let baseline = record.baseline().clone();
    let hand = record.hand().clone();
    // The best hand beside the baseline and, where stage 3 judged it, the paper's hand; a hand that is one of
    // the others is drawn once, under both names.
    let mut entrants: Vec<Entrant> = vec![Entrant {
        name: "best".into(),
        design: best.clone(),
    }];
    let mut beside = vec![("baseline", baseline.clone())];
    if cfg.stage3.paper_reference {
        beside.push((
            "paper's hand",
            crate::pipeline::paper_best(&baseline, &hand),
        ));
    }
    for (name, design) in beside {
        match entrants.iter_mut().find(|e| e.design == design) {
            Some(e) => e.name = format!("{} = {name}", e.name),
            None => entrants.push(Entrant {
                name: name.into(),
                design,
            }),
        }
    }
    Ok(RenderJob {
        hand,
        entrants,
        object: ObjectSpec::named(object)?,
        controller: ControllerKind::Mppi,
        settings,
        seed,
        preset,
        strip_frames: crate::render::STRIP_FRAMES,
    })
}

/// Renders the run's clips into `report/media/` and rewrites `index.html` with them. Never fails the run: a
/// machine without ffmpeg or EGL gets one line saying what to install, and the page says so too.
pub fn render_for_run(record: &RunRecord, progress: &mut dyn FnMut(&str)) {
    let media = record.dir().join("report").join("media");
    let _ = std::fs::create_dir_all(&media);
    let _ = std::fs::remove_file(media.join("missing.txt"));
    let outcome: Result<RenderOutcome, ReportError> = job_for_run(record).and_then(|job| {
        let out = crate::render::render(&job, &media, progress)?;
        let caption = format!(
            "{} on {} (seed {}), MPPI at stage 3's settings (K = {}, H = {}), {} control steps ({:.1} s){}.",
            job.entrants
                .iter()
                .map(|e| e.name.as_str())
                .collect::<Vec<_>>()
                .join(" and "),
            job.object.name,
            job.seed,
            job.settings.mppi.samples,
            job.settings.mppi.horizon,
            job.settings.episode.steps,
            job.settings.episode.steps as f64 * 0.02,
            if job.entrants.len() > 1 {
                ", side by side"
            } else {
                ""
            }
        );
        let _ = std::fs::write(media.join("caption.txt"), caption);
        Ok(out)
    });
    match outcome {
        Ok(o) => progress(&format!(
            "rendered {} frames into {} ({:.1} ms per frame, {:.0} % of episodes + rendering)",
            o.frames,
            media.display(),
            o.ms_per_frame,
            100.0 * o.render_share()
        )),
        Err(why) => {
            progress(&format!(
                "warning: the report has no rendered episode: {why}"
            ));
            let _ = std::fs::write(media.join("missing.txt"), why.to_string());
        }
    }
    if let Err(e) = super::html::write(record) {
        progress(&format!("warning: could not write report/index.html: {e}"));
    }
}
