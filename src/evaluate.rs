//! Evaluating a design: scene, task, rollout engine and controller put together for one episode, and the JSON
//! report of SPEC §4.

use crate::config::{ControllerKind, Settings};
use crate::control::Controller;
use crate::control::dial::Dial;
use crate::control::mppi::Mppi;
use crate::design::Design;
use crate::episode::{EpisodeResult, Summary, run_episode};
use crate::rollout::{PlanModel, RolloutEngine};
use crate::scene::{ObjectSpec, Scene};
use crate::task::Task;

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
    let scene = match Scene::build(design, object) {
        Ok(s) => s,
        Err(e) => {
            let mut r = EpisodeResult::failed(&object.name, seed, e.to_string());
            if matches!(e, crate::scene::SceneError::Diverged { .. }) {
                r.status = crate::episode::Status::Diverged;
            }
            return r;
        }
    };
    episode_on(&scene, kind, settings, seed, progress)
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
    crate::sim::contain(|| {
        let task = Task::new(scene, settings.reward.clone());
        // The planning model is copied from this scene's model, so a design's in-place edits are in both.
        let plan = match PlanModel::new(&scene.model, &settings.plan) {
            Ok(p) => p,
            Err(e) => return EpisodeResult::failed(&scene.object.name, seed, e),
        };
        let engine = RolloutEngine::with_plan(scene, &plan, &task, settings.threads);
        let mut controller = make_controller(kind, settings, scene.model.nu());
        run_episode(
            scene,
            &task,
            &engine,
            controller.as_mut(),
            &settings.episode,
            seed,
            progress,
        )
    })
    .unwrap_or_else(|e| EpisodeResult::failed(&scene.object.name, seed, e.to_string()))
}

/// The JSON document `dexco evaluate --out` writes.
pub fn report_json(
    preset: crate::config::Preset,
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
