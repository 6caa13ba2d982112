//! One closed-loop episode: the only code that runs one. Everything else that evaluates (a design on its pairs,
//! `dexco render`, the Python package, the tests) describes an [`Episode`] and calls [`Episode::run`].

use super::observer::Observer;
use crate::control::Controller;
use crate::control::dial::Dial;
use crate::control::mppi::Mppi;
use crate::metrics::{EpisodeCheckpoint, EpisodeConfig, EpisodeResult, ROTATION_INCREMENT, Status};
use crate::rollout::{PlanModel, RolloutEngine};
use crate::scene::{Scene, SceneError};
use crate::settings::{ControllerKind, Settings};
use crate::task::{RewardTerms, Task};
use std::time::Instant;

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

/// The status of an episode whose scene could not be built.
pub(super) fn scene_status(error: &SceneError) -> Status {
    if matches!(error, SceneError::Diverged { .. }) {
        Status::Diverged
    } else {
        Status::Failed
    }
}

/// Who drives an episode: a controller made from the settings, or one the caller holds.
enum Driver<'a> {
    Made(ControllerKind),
    Given(&'a mut dyn Controller),
}

/// One episode to run: a built scene, a controller, the settings and seed, and where to start from. (`'e` is
/// the lifetime of a given engine's scene and task, if one is given.)
pub struct Episode<'a, 'e> {
    scene: &'a Scene,
    driver: Driver<'a>,
    settings: &'a Settings,
    seed: u64,
    resume: Option<&'a EpisodeCheckpoint>,
    parts: Option<(&'a Task, &'a RolloutEngine<'e>)>,
}

impl<'a, 'e> Episode<'a, 'e> {
    /// An episode on `scene` under the controller `kind` as `settings` describe it, from the settled state.
    pub fn new(scene: &'a Scene, kind: ControllerKind, settings: &'a Settings, seed: u64) -> Self {
        Episode {
            scene,
            driver: Driver::Made(kind),
            settings,
            seed,
            resume: None,
            parts: None,
        }
    }

    /// An episode driven by a controller the caller holds (`dexco render` passes one that records the states
    /// it is shown; a test reads the controller afterwards). `settings` give the rest.
    pub fn with_controller(
        scene: &'a Scene,
        controller: &'a mut dyn Controller,
        settings: &'a Settings,
        seed: u64,
    ) -> Self {
        Episode {
            driver: Driver::Given(controller),
            ..Episode::new(scene, ControllerKind::Mppi, settings, seed)
        }
    }

    /// Goes on from `checkpoint` (one of this very episode), if given, instead of the settled state.
    pub fn resume(mut self, checkpoint: Option<&'a EpisodeCheckpoint>) -> Self {
        self.resume = checkpoint;
        self
    }

    /// Plans with this task and engine instead of the ones the settings describe (the tests that compare
    /// engines). The episode still takes its length from the settings.
    pub fn on_engine<'f>(self, task: &'a Task, engine: &'a RolloutEngine<'f>) -> Episode<'a, 'f> {
        Episode {
            scene: self.scene,
            driver: self.driver,
            settings: self.settings,
            seed: self.seed,
            resume: self.resume,
            parts: Some((task, engine)),
        }
    }

    /// Runs the episode, showing `observer` its progress, world and checkpoints. Unless the observer stops it,
    /// the result is the one an unobserved, uninterrupted episode gives, to the bit, but for the wall time. A
    /// MuJoCo error inside it (`mju_error`) makes the episode `failed` with MuJoCo's message; the simulations it
    /// left mid-step are dropped with the episode's engine.
    pub fn run(self, observer: &mut dyn Observer) -> EpisodeResult {
        let Episode {
            scene,
            driver,
            settings,
            seed,
            resume,
            parts,
        } = self;
        let mut made;
        let controller: &mut dyn Controller = match driver {
            Driver::Made(kind) => {
                made = make_controller(kind, settings, scene.model.nu());
                made.as_mut()
            }
            Driver::Given(c) => c,
        };
        let config = &settings.episode;
        crate::sim::contain(|| match parts {
            Some((task, engine)) => closed_loop(
                scene, task, engine, controller, config, seed, resume, observer,
            ),
            None => {
                let task = Task::new(scene, settings.reward.clone());
                // The planning model is copied from this scene's model, so a design's in-place edits are in both.
                let plan = match PlanModel::new(&scene.model, &settings.plan) {
                    Ok(p) => p,
                    Err(e) => {
                        return EpisodeResult::failed(&scene.object.name, seed, e.to_string());
                    }
                };
                let engine = RolloutEngine::with_plan(scene, &plan, &task, settings.threads);
                closed_loop(
                    scene, &task, &engine, controller, config, seed, resume, observer,
                )
            }
        })
        .unwrap_or_else(|e| EpisodeResult::failed(&scene.object.name, seed, e.to_string()))
    }
}

/// The closed loop: from the scene's settled state (or `resume`), `config.steps` control steps of `controller`
/// planning on `engine`, scored by `task`.
#[allow(clippy::too_many_arguments)]
fn closed_loop(
    scene: &Scene,
    task: &Task,
    engine: &RolloutEngine,
    controller: &mut dyn Controller,
    config: &EpisodeConfig,
    seed: u64,
    resume: Option<&EpisodeCheckpoint>,
    observer: &mut dyn Observer,
) -> EpisodeResult {
    let started = Instant::now();
    let physics_before = engine.physics_steps();
    let mut sim = scene.sim_at_home();
    // The world steps at its own time step whatever model the controller plans on.
    let world_substeps = crate::rollout::substeps_for(scene.model.timestep());
    let dt = scene.model.timestep() * world_substeps as f64;
    controller.reset(&scene.home.ctrl, seed);
    task.reset_goal();
    let mut u_prev = scene.home.ctrl.clone();
    let mut state = Vec::new();
    let (mut terms, mut total, mut worst) = (RewardTerms::default(), 0.0, f64::INFINITY);
    let (mut rotation, mut contacts, mut steps) = (0.0, 0.0, 0);
    let (mut sim_steps_before, mut wall_before) = (0, 0.0);
    if let Some(c) = resume {
        let fail =
            |e: String| EpisodeResult::failed(&scene.object.name, seed, format!("checkpoint: {e}"));
        if c.object != scene.object.name || c.seed != seed || c.steps > config.steps {
            return fail(format!(
                "it is of {} seed {} at control step {}, not of this episode ({} seed {seed}, {} steps)",
                c.object, c.seed, c.steps, scene.object.name, config.steps
            ));
        }
        if c.u_prev.len() != u_prev.len() || c.u_prev.iter().any(|v| !v.is_finite()) {
            return fail(format!("u_prev must be {} finite controls", u_prev.len()));
        }
        if c.sim_state.iter().any(|v| !v.is_finite()) {
            return fail("the simulation state has a non-finite value".into());
        }
        if let Err(e) = sim.restore_state(&c.sim_state) {
            return fail(e.to_string());
        }
        if let Err(e) = controller.load(&c.controller) {
            return fail(e.to_string());
        }
        task.set_goal_anchor(c.goal);
        u_prev.clone_from(&c.u_prev);
        (terms, total, worst) = (c.terms, c.total, c.worst);
        (rotation, contacts, steps) = (c.rotation, c.contacts, c.steps);
        (sim_steps_before, wall_before) = (c.sim_steps, c.wall_s);
    }
    let first = steps;
    observer.start(&sim);
    // Physics steps and wall time of the whole episode after `steps` control steps, the part before a resume
    // included.
    let physics_so_far = |steps: usize| {
        sim_steps_before + ((steps - first) * world_substeps) as u64 + engine.physics_steps()
            - physics_before
    };
    let wall_so_far = || wall_before + started.elapsed().as_secs_f64();
    let mut status = Status::Ok;
    let mut error = None;
    let mut dropped_at = None;
    for t in first..config.steps {
        sim.save_state(&mut state);
        let u = controller.act(engine, &state, &u_prev);
        sim.ctrl_mut().copy_from_slice(&u);
        sim.step_n(world_substeps);
        steps = t + 1;
        if observer.step(steps, &u, &sim).is_break() {
            status = Status::Failed;
            error = Some(format!("stopped at control step {steps} by its observer"));
            break;
        }
        if let Some(kind) = sim.divergence() {
            status = Status::Diverged;
            error = Some(format!(
                "the simulation diverged at control step {steps} ({kind:?})"
            ));
            break;
        }
        let obs = task.observe(&sim);
        let r = task.reward(&obs, &u, &u_prev);
        terms.add(&r);
        total += r.total();
        worst = worst.min(r.total());
        rotation += obs.omega[2] * dt;
        task.pace_goal(rotation, sim.time());
        contacts += obs.n_contact as f64;
        u_prev = u;
        if task.dropped(&obs) {
            dropped_at = Some(steps as f64 * dt);
            break;
        }
        if steps < config.steps {
            observer.checkpoint(&[], &|| {
                let mut sim_state = Vec::new();
                sim.save_state(&mut sim_state);
                EpisodeCheckpoint {
                    object: scene.object.name.clone(),
                    seed,
                    steps,
                    sim_state,
                    u_prev: u_prev.clone(),
                    controller: controller.save(),
                    goal: task.goal_anchor(),
                    terms,
                    total,
                    worst,
                    rotation,
                    contacts,
                    sim_steps: physics_so_far(steps),
                    wall_s: wall_so_far(),
                }
            });
        }
    }
    let drop_fill = if dropped_at.is_some() {
        worst * (config.steps - steps) as f64
    } else {
        0.0
    };
    let return_ = total + drop_fill;
    EpisodeResult {
        object: scene.object.name.clone(),
        seed,
        status,
        return_,
        mean_reward: return_ / config.steps.max(1) as f64,
        rotation_z_rad: rotation,
        mean_omega_z: rotation / (steps.max(1) as f64 * dt),
        rotations_04: (rotation / ROTATION_INCREMENT).trunc() as i64,
        dropped: dropped_at.is_some(),
        time_to_drop_s: dropped_at,
        mean_contacts: contacts / steps.max(1) as f64,
        steps,
        sim_steps: physics_so_far(steps),
        wall_s: wall_so_far(),
        terms,
        drop_fill,
        error,
    }
}
