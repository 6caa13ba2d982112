//! Evaluating a design: scene, task, rollout engine and controller put together for one episode, and the JSON
//! report of its outcome metrics.

use crate::control::Controller;
use crate::control::dial::Dial;
use crate::control::mppi::Mppi;
use crate::design::Design;
use crate::episode::{
    EpisodeCheckpoint, EpisodeObserver, EpisodeResult, Summary, Unobserved, run_episode_observed,
};
use crate::rollout::{PlanModel, RolloutEngine};
use crate::scene::{ObjectSpec, Scene};
use crate::settings::{ControllerKind, Settings};
use crate::task::Task;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Builds the controller a settings block describes.
pub fn make_controller(
    kind: ControllerKind,
    settings: &Settings,
    nu: usize,
) -> Box<dyn Controller> {
    match kind {
        ControllerKind::Mppi => Box::new(Mppi::new(settings.mppi.clone(), nu)),
        ControllerKind::Dial => Box::new(Dial::new(settings.dial.clone(), nu)),
    }
}

/// One episode of `design` with `object`. A scene that cannot be built is a failed episode, not an error.
pub fn episode(
    design: &Design,
    object: &ObjectSpec,
    kind: ControllerKind,
    settings: &Settings,
    seed: u64,
    progress: &mut dyn FnMut(usize),
) -> EpisodeResult {
    episode_from(
        design,
        object,
        kind,
        settings,
        seed,
        None,
        progress,
        &mut |_| {},
    )
}

/// [`episode`] going on from a checkpoint of it, and offering checkpoints as it runs
/// ([`run_episode_from`](crate::episode::run_episode_from)).
#[allow(clippy::too_many_arguments)]
pub fn episode_from(
    design: &Design,
    object: &ObjectSpec,
    kind: ControllerKind,
    settings: &Settings,
    seed: u64,
    resume: Option<&EpisodeCheckpoint>,
    progress: &mut dyn FnMut(usize),
    checkpoint: &mut dyn FnMut(&dyn Fn() -> EpisodeCheckpoint),
) -> EpisodeResult {
    let scene = match Scene::build(design, object) {
        Ok(s) => s,
        Err(e) => return scene_failure(object, seed, &e),
    };
    let mut controller = make_controller(kind, settings, scene.model.nu());
    episode_with_from(
        &scene,
        controller.as_mut(),
        settings,
        seed,
        resume,
        progress,
        checkpoint,
    )
}

/// The result of an episode whose scene could not be built: failed, or diverged if settling diverged.
pub fn scene_failure(
    object: &ObjectSpec,
    seed: u64,
    error: &crate::scene::SceneError,
) -> EpisodeResult {
    let mut r = EpisodeResult::failed(&object.name, seed, error.to_string());
    if matches!(error, crate::scene::SceneError::Diverged { .. }) {
        r.status = crate::episode::Status::Diverged;
    }
    r
}

/// One episode on an already built scene. A MuJoCo error inside it (`mju_error`) makes the episode `failed` with
/// MuJoCo's message; the simulations it left mid-step are dropped with the episode's engine.
pub fn episode_on(
    scene: &Scene,
    kind: ControllerKind,
    settings: &Settings,
    seed: u64,
    progress: &mut dyn FnMut(usize),
) -> EpisodeResult {
    let mut controller = make_controller(kind, settings, scene.model.nu());
    episode_with(scene, controller.as_mut(), settings, seed, progress)
}

/// One episode on an already built scene with a given controller: the task, planning model and engine as
/// [`episode_on`] makes them (`dexco render` passes a controller that records the states it is shown).
pub fn episode_with(
    scene: &Scene,
    controller: &mut dyn Controller,
    settings: &Settings,
    seed: u64,
    progress: &mut dyn FnMut(usize),
) -> EpisodeResult {
    episode_with_from(
        scene,
        controller,
        settings,
        seed,
        None,
        progress,
        &mut |_| {},
    )
}

/// [`episode_with`] going on from a checkpoint, and offering checkpoints as it runs.
pub fn episode_with_from(
    scene: &Scene,
    controller: &mut dyn Controller,
    settings: &Settings,
    seed: u64,
    resume: Option<&EpisodeCheckpoint>,
    progress: &mut dyn FnMut(usize),
    checkpoint: &mut dyn FnMut(&dyn Fn() -> EpisodeCheckpoint),
) -> EpisodeResult {
    episode_observed(
        scene,
        controller,
        settings,
        seed,
        resume,
        progress,
        checkpoint,
        &mut Unobserved,
    )
}

/// [`episode_with_from`] showing `observer` the world at the start and after every control step
/// ([`run_episode_observed`]); the result is the one the episode gives unobserved.
#[allow(clippy::too_many_arguments)]
pub fn episode_observed(
    scene: &Scene,
    controller: &mut dyn Controller,
    settings: &Settings,
    seed: u64,
    resume: Option<&EpisodeCheckpoint>,
    progress: &mut dyn FnMut(usize),
    checkpoint: &mut dyn FnMut(&dyn Fn() -> EpisodeCheckpoint),
    observer: &mut dyn EpisodeObserver,
) -> EpisodeResult {
    crate::sim::contain(|| {
        let task = Task::new(scene, settings.reward.clone());
        // The planning model is copied from this scene's model, so a design's in-place edits are in both.
        let plan = match PlanModel::new(&scene.model, &settings.plan) {
            Ok(p) => p,
            Err(e) => return EpisodeResult::failed(&scene.object.name, seed, e),
        };
        let engine = RolloutEngine::with_plan(scene, &plan, &task, settings.threads);
        run_episode_observed(
            scene,
            &task,
            &engine,
            controller,
            &settings.episode,
            seed,
            resume,
            progress,
            checkpoint,
            observer,
        )
    })
    .unwrap_or_else(|e| EpisodeResult::failed(&scene.object.name, seed, e.to_string()))
}

/// The JSON document `dexco evaluate --out` writes.
pub fn report_json(
    preset: crate::settings::Preset,
    design: &Design,
    kind: ControllerKind,
    settings: &Settings,
    results: &[EpisodeResult],
    summary: &Summary,
) -> serde_json::Value {
    let controller_settings = match kind {
        ControllerKind::Mppi => serde_json::to_value(&settings.mppi),
        ControllerKind::Dial => serde_json::to_value(&settings.dial),
    }
    .unwrap_or_default();
    serde_json::json!({
        "preset": preset.name(),
        "design": design.to_map(),
        "design_changes": design.differences(),
        "controller": { "name": format!("{kind:?}").to_lowercase(), "settings": controller_settings },
        "episode": settings.episode,
        "plan": settings.plan,
        "reward": settings.reward,
        "threads": settings.threads,
        "episodes": results,
        "summary": summary,
    })
}

/// What `dexco evaluate` was asked to run, as its checkpoint records it: a checkpoint is taken up only by the same
/// request. The thread count is left out: results do not depend on it (tests/control.rs, tests/dial.rs), so a run
/// may resume on a machine with other cores.
pub fn request_json(
    preset: crate::settings::Preset,
    design: &Design,
    kind: ControllerKind,
    settings: &Settings,
    objects: &[ObjectSpec],
    (episodes, seed): (usize, u64),
) -> serde_json::Value {
    let mut request = report_json(preset, design, kind, settings, &[], &Summary::of(&[]));
    if let Some(map) = request.as_object_mut() {
        for key in ["episodes", "summary", "threads"] {
            map.remove(key);
        }
        map.insert("objects".into(), serde_json::json!(objects));
        map.insert("episodes_per_object".into(), episodes.into());
        map.insert("first_seed".into(), seed.into());
    }
    request
}

/// The file `dexco evaluate --out FILE` keeps while it runs: `FILE` with the extension `checkpoint.json`.
pub fn checkpoint_path(out: &Path) -> PathBuf {
    out.with_extension("checkpoint.json")
}

/// An evaluation part-way: the episodes that ran to their end and the one under way.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluationCheckpoint {
    /// [`request_json`] of the evaluation.
    pub request: serde_json::Value,
    /// The finished episodes, in the evaluation's order (object by object, seed by seed).
    pub done: Vec<EpisodeResult>,
    /// The episode under way, between two control steps.
    pub current: Option<EpisodeCheckpoint>,
}

impl EvaluationCheckpoint {
    /// Reads a checkpoint file; `Ok(None)` if there is none. The error names the file.
    pub fn read(path: &Path) -> Result<Option<EvaluationCheckpoint>, String> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => {
                return Err(format!(
                    "cannot read the checkpoint {}: {e}",
                    path.display()
                ));
            }
        };
        serde_json::from_str(&text).map(Some).map_err(|e| {
            format!(
                "the checkpoint {} is not one dexco wrote ({e}); delete it to start over",
                path.display()
            )
        })
    }

    /// Why this checkpoint cannot resume `request` (the first top-level setting that differs), if it cannot.
    pub fn mismatch(&self, request: &serde_json::Value) -> Option<String> {
        if &self.request == request {
            return None;
        }
        let (Some(ours), Some(theirs)) = (self.request.as_object(), request.as_object()) else {
            return Some("request".into());
        };
        let key = ours
            .keys()
            .chain(theirs.keys())
            .find(|k| ours.get(*k) != theirs.get(*k))
            .cloned();
        Some(key.unwrap_or_else(|| "request".into()))
    }

    /// Writes the checkpoint with [`write_whole`], so that a kill mid-write leaves the last checkpoint.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        write_whole(path, &serde_json::to_vec(self)?)
    }
}

/// The temporary file [`write_whole`] writes before renaming it: `path` with `.tmp` appended.
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    PathBuf::from(tmp)
}

/// Writes a file whole or not at all: to [`temporary_path`] beside it, then renamed over it, so that a kill
/// mid-write leaves the file as it was (or absent), never cut short or empty.
pub fn write_whole(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temporary_path(path);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}
