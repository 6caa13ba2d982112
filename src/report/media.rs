//! The rendered episodes of a run's report: the best hand, the baseline and the paper's hand side by side (one
//! camera), on the first held-out object and seed of stage 3, with MPPI at stage 3's settings, in
//! `report/media/`.

use super::ReportError;
use crate::render::{Entrant, RenderJob, RenderOutcome};
use crate::scene::ObjectSpec;
use crate::settings::{ControllerKind, Preset, Settings};
use crate::store::Store;
use std::path::Path;

/// Longest clip at the end of `codesign` (control steps, 0.02 s each): stage 3's episode length up to 4 s,
/// so the `quick` preset (100 steps) stays within its time budget.
pub const CLIP_STEPS: usize = 200;

/// The render job of a run: best and baseline, the first stage-3 object and seed, stage 3's MPPI settings.
pub fn job_for_run(store: &Store, dir: &Path) -> Result<RenderJob, ReportError> {
    let text = store
        .config()?
        .ok_or(crate::run::StoredConfigError::Missing)?;
    let cfg: toml::Value = toml::from_str(&text)?;
    let get = |path: &[&str]| {
        path.iter()
            .try_fold(&cfg, |v, k| v.get(k))
            .cloned()
            .ok_or_else(|| ReportError::MissingKey(path.join(".")))
    };
    let preset: Preset = get(&["evaluator"])
        .and_then(|v| {
            v.try_into()
                .map_err(|e: toml::de::Error| ReportError::from(e))
        })
        .unwrap_or(Preset::Default);
    let mut settings: Settings = preset.settings();
    if let Ok(v) = get(&["reward"]) {
        settings.reward = v
            .try_into()
            .map_err(|e: toml::de::Error| ReportError::from(e))?;
    }
    settings.mppi = get(&["stage3", "mppi"])?
        .try_into()
        .map_err(|e: toml::de::Error| ReportError::from(e))?;
    if let Some(t) = get(&["threads"]).ok().and_then(|v| v.as_integer()) {
        settings.threads = t.max(1) as usize;
    }
    let steps = get(&["stage3", "steps"])?
        .as_integer()
        .unwrap_or(100)
        .max(1) as usize;
    settings.episode.steps = steps.min(CLIP_STEPS);
    let object = get(&["stage3", "objects"])?
        .as_array()
        .and_then(|a| a.first().and_then(|o| o.as_str().map(String::from)))
        .unwrap_or_else(|| "cube".into());
    let seed = get(&["stage3", "seeds"])?
        .as_array()
        .and_then(|a| a.first().and_then(|s| s.as_integer()))
        .unwrap_or(0)
        .max(0) as u64;
    let best = crate::run::best_design(store, dir)?;
    let baseline = preset
        .hand()
        .onto(&crate::design::Design::baseline_in(&best.space()))
        .unwrap_or_else(|_| crate::design::Design::baseline_in(&best.space()));
    // The run's hand: the file its store recorded, the config's, or the built-in hand.
    let path_of = |key: &str| {
        cfg.get(key)
            .and_then(|v| v.as_str())
            .map(std::path::PathBuf::from)
    };
    let (hand_path, map_path) = (path_of("hand"), path_of("hand_map"));
    let hand = crate::run::hand_file::run_hand(store, (hand_path.as_deref(), map_path.as_deref()))?;
    // The best hand beside the baseline and, where stage 3 judged it, the paper's hand; a hand that is one of
    // the others is drawn once, under both names.
    let mut entrants: Vec<Entrant> = vec![Entrant {
        name: "best".into(),
        design: best.clone(),
    }];
    let mut beside = vec![("baseline", baseline.clone())];
    let paper_judged = get(&["stage3", "paper_reference"])
        .ok()
        .and_then(|v| v.as_bool())
        .unwrap_or(true);
    if paper_judged {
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
        object: ObjectSpec::named(&object)?,
        controller: ControllerKind::Mppi,
        settings,
        seed,
        preset,
        strip_frames: crate::render::STRIP_FRAMES,
    })
}

/// Renders the run's clips into `report/media/` and rewrites `index.html` with them. Never fails the run: a
/// machine without ffmpeg or EGL gets one line saying what to install, and the page says so too.
pub fn render_for_run(store: &Store, dir: &Path, progress: &mut dyn FnMut(&str)) {
    let media = dir.join("report").join("media");
    let _ = std::fs::create_dir_all(&media);
    let _ = std::fs::remove_file(media.join("missing.txt"));
    let outcome: Result<RenderOutcome, ReportError> = job_for_run(store, dir).and_then(|job| {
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
            eprintln!("dexco: the report has no rendered episode: {why}");
            let _ = std::fs::write(media.join("missing.txt"), why.to_string());
        }
    }
    if let Err(e) = super::html::write(store, dir) {
        eprintln!("dexco: could not write report/index.html: {e}");
    }
}
