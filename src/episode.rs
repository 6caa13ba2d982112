//! Closed-loop episodes and their outcome metrics.

use crate::control::Controller;
use crate::rollout::RolloutEngine;
use crate::scene::Scene;
use crate::sim::Sim;
use crate::task::{RewardTerms, Task};
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::time::Instant;

/// Rotation increment of the in-hand rotation literature (rad).
pub const ROTATION_INCREMENT: f64 = 0.4;

/// Episode settings (`episode.*` keys).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpisodeConfig {
    /// Control steps (0.02 s each).
    pub steps: usize,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        EpisodeConfig { steps: 200 }
    }
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Ran to the end, or stopped by a drop.
    Ok,
    /// The simulation diverged; the metrics cover the steps before.
    Diverged,
    /// Could not run (for example the scene did not settle).
    Failed,
}

/// One episode's metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub object: String,
    pub seed: u64,
    pub status: Status,
    /// Σ r over the episode, a drop's remaining steps counted at the episode's worst step.
    #[serde(rename = "return")]
    pub return_: f64,
    pub mean_reward: f64,
    /// ∫ ω_obj·ẑ dt (rad, signed; + is the target direction).
    pub rotation_z_rad: f64,
    pub mean_omega_z: f64,
    /// Whole 0.4 rad increments turned in the + direction.
    pub rotations_04: i64,
    pub dropped: bool,
    pub time_to_drop_s: Option<f64>,
    pub mean_contacts: f64,
    /// Control steps that ran.
    pub steps: usize,
    /// Physics steps of the episode and of every rollout the controller ran (rollout steps on the planning model).
    pub sim_steps: u64,
    pub wall_s: f64,
    /// Each reward term summed over the steps that ran.
    pub terms: RewardTerms,
    /// What a drop's remaining steps added to the return.
    pub drop_fill: f64,
    /// Error text for failed episodes.
    pub error: Option<String>,
}

impl EpisodeResult {
    /// An episode that could not run.
    pub fn failed(object: &str, seed: u64, error: String) -> EpisodeResult {
        EpisodeResult {
            object: object.into(),
            seed,
            status: Status::Failed,
            return_: 0.0,
            mean_reward: 0.0,
            rotation_z_rad: 0.0,
            mean_omega_z: 0.0,
            rotations_04: 0,
            dropped: false,
            time_to_drop_s: None,
            mean_contacts: 0.0,
            steps: 0,
            sim_steps: 0,
            wall_s: 0.0,
            terms: RewardTerms::default(),
            drop_fill: 0.0,
            error: Some(error),
        }
    }
}

/// An episode stopped between two control steps: what [`run_episode_from`] needs to go on from there as if it
/// had not stopped. `dexco evaluate --out` writes one now and then, so that a killed evaluation loses minutes, not
/// an hour-long DIAL-MPC episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeCheckpoint {
    pub object: String,
    pub seed: u64,
    /// Control steps done.
    pub steps: usize,
    /// The world's simulation state (MuJoCo's integration state, `mjSTATE_INTEGRATION`).
    pub sim_state: Vec<f64>,
    /// The control applied at the last step done.
    pub u_prev: Vec<f64>,
    /// The controller's [`Controller::save`].
    pub controller: serde_json::Value,
    /// The yaw goal's anchor ([`Task::goal_anchor`]).
    pub goal: (f64, f64),
    pub terms: RewardTerms,
    /// Σ r so far.
    pub total: f64,
    /// The worst step reward so far (what a drop's remaining steps would be counted at).
    pub worst: f64,
    /// ∫ ω_z dt so far (rad).
    pub rotation: f64,
    /// Σ fingertip contacts over the steps done.
    pub contacts: f64,
    /// Physics steps so far, the rollouts' included.
    pub sim_steps: u64,
    /// Wall time so far (s).
    pub wall_s: f64,
}

/// Watches an episode's world as it runs: for recording trajectories (the Python package returns them) and for
/// stopping an episode early (an interrupted caller). Observing does not change the episode: it sees the
/// simulation read-only, after the step.
pub trait EpisodeObserver {
    /// The world before the first control step: the settled state, or where a resumed episode goes on from.
    fn start(&mut self, sim: &Sim) {
        let _ = sim;
    }
    /// The world after control step `steps` (counted from 1), `u` the control held over it. `Break` stops the
    /// episode there: it ends `failed`, its error saying where.
    fn step(&mut self, steps: usize, u: &[f64], sim: &Sim) -> ControlFlow<()>;
}

/// An observer that watches nothing and never stops the episode.
pub struct Unobserved;

impl EpisodeObserver for Unobserved {
    fn step(&mut self, _steps: usize, _u: &[f64], _sim: &Sim) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// Runs one closed-loop episode from the scene's settled state. `progress` is called after each control step.
pub fn run_episode(
    scene: &Scene,
    task: &Task,
    engine: &RolloutEngine,
    controller: &mut dyn Controller,
    config: &EpisodeConfig,
    seed: u64,
    progress: &mut dyn FnMut(usize),
) -> EpisodeResult {
    run_episode_from(
        scene,
        task,
        engine,
        controller,
        config,
        seed,
        None,
        progress,
        &mut |_| {},
    )
}

/// [`run_episode`] that goes on from `resume` (a checkpoint of the same episode) if given, and offers a
/// checkpoint after each control step that does not end the episode: `checkpoint` gets a function that makes one
/// and calls it when it wants one (making one copies the simulation and controller state). The result is the one
/// an uninterrupted episode gives, to the bit, but for the wall time.
#[allow(clippy::too_many_arguments)]
pub fn run_episode_from(
    scene: &Scene,
    task: &Task,
    engine: &RolloutEngine,
    controller: &mut dyn Controller,
    config: &EpisodeConfig,
    seed: u64,
    resume: Option<&EpisodeCheckpoint>,
    progress: &mut dyn FnMut(usize),
    checkpoint: &mut dyn FnMut(&dyn Fn() -> EpisodeCheckpoint),
) -> EpisodeResult {
    run_episode_observed(
        scene,
        task,
        engine,
        controller,
        config,
        seed,
        resume,
        progress,
        checkpoint,
        &mut Unobserved,
    )
}

/// [`run_episode_from`] that shows `observer` the world at the start and after every control step. Unless the
/// observer stops it, the result is the one the episode gives unobserved.
#[allow(clippy::too_many_arguments)]
pub fn run_episode_observed(
    scene: &Scene,
    task: &Task,
    engine: &RolloutEngine,
    controller: &mut dyn Controller,
    config: &EpisodeConfig,
    seed: u64,
    resume: Option<&EpisodeCheckpoint>,
    progress: &mut dyn FnMut(usize),
    checkpoint: &mut dyn FnMut(&dyn Fn() -> EpisodeCheckpoint),
    observer: &mut dyn EpisodeObserver,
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
            return fail(e);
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
        progress(t + 1);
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
            checkpoint(&|| {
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

/// Mean and standard deviation over episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

impl MeanStd {
    /// Of a list of values.
    pub fn of(values: &[f64]) -> MeanStd {
        if values.is_empty() {
            return MeanStd {
                mean: f64::NAN,
                std: f64::NAN,
            };
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        MeanStd { mean, std }
    }
}

/// The summary of several episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub episodes: usize,
    #[serde(rename = "return")]
    pub return_: MeanStd,
    pub mean_reward: MeanStd,
    pub rotation_z_rad: MeanStd,
    pub mean_omega_z: MeanStd,
    pub drops: usize,
    pub diverged: usize,
    pub failed: usize,
    pub mean_contacts: MeanStd,
    pub wall_s: MeanStd,
    pub sim_steps: u64,
}

impl Summary {
    /// Summarises episodes (failed ones count only in `failed`).
    pub fn of(results: &[EpisodeResult]) -> Summary {
        let ran: Vec<&EpisodeResult> = results
            .iter()
            .filter(|r| r.status != Status::Failed)
            .collect();
        let f = |g: fn(&EpisodeResult) -> f64| {
            MeanStd::of(&ran.iter().map(|r| g(r)).collect::<Vec<_>>())
        };
        Summary {
            episodes: results.len(),
            return_: f(|r| r.return_),
            mean_reward: f(|r| r.mean_reward),
            rotation_z_rad: f(|r| r.rotation_z_rad),
            mean_omega_z: f(|r| r.mean_omega_z),
            drops: ran.iter().filter(|r| r.dropped).count(),
            diverged: ran.iter().filter(|r| r.status == Status::Diverged).count(),
            failed: results.len() - ran.len(),
            mean_contacts: f(|r| r.mean_contacts),
            wall_s: f(|r| r.wall_s),
            sim_steps: ran.iter().map(|r| r.sim_steps).sum(),
        }
    }
}
