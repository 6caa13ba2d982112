//! The rollout engine: many candidate control sequences simulated in parallel from one state.
//!
//! One read-only [`Model`] is shared by every worker; each worker thread owns one [`Sim`] for its whole life (never
//! one per sample). That model is the scene's own (the world the episode is scored in) or a [`PlanModel`]: a copy
//! of it with coarser physics options, as judo and hydrax plan on coarser models than they simulate. Both have
//! the same bodies and joints, so a state saved in the world restores into the planning model. Every rollout starts with [`Sim::restore_state`], which
//! also restores the solver warm start, so a rollout's result depends only on its start state and controls:
//! results are identical whatever the thread count or the order the samples run in.

use crate::scene::Scene;
use crate::sim::{Model, Sim};
use serde::{Deserialize, Serialize};

/// What a rollout scores: a reward per control step, and whether the rollout must end there (a drop).
pub trait StepReward: Sync {
    /// The reward of the state `sim` is in after applying `u` (the control before was `u_prev`), and whether
    /// the episode ends.
    fn step_reward(&self, sim: &Sim, u: &[f64], u_prev: &[f64]) -> (f64, bool);
}
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

/// Physics steps per control step (0.02 s control at 0.005 s physics, zero-order hold).
pub const DEFAULT_SUBSTEPS: usize = 4;

/// The control period (s): each control is held this long, whatever model simulates it.
pub const CONTROL_DT: f64 = 0.02;

/// Physics steps per control step for a model with time step `dt`.
pub fn substeps_for(dt: f64) -> usize {
    ((CONTROL_DT / dt).round() as usize).max(1)
}

/// The planning model's physics options (`plan.*` keys): what the controllers' rollouts simulate. The world the
/// episode is scored in keeps the scene's own options (dt 0.005 s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanConfig {
    /// Physics time step of the rollouts (s); [`CONTROL_DT`] must be a whole number of them.
    pub dt: f64,
    /// Constraint solver iterations (MuJoCo's `opt.iterations`; the world uses MuJoCo's default 100).
    pub iterations: usize,
    /// Solver line-search iterations (`opt.ls_iterations`; the world uses 50).
    pub ls_iterations: usize,
}

impl PlanConfig {
    /// The world's own options: planning on this is planning on the world model.
    pub fn world() -> PlanConfig {
        PlanConfig {
            dt: crate::scene::PHYSICS_DT,
            iterations: 100,
            ls_iterations: 50,
        }
    }
}

impl Default for PlanConfig {
    /// dt 0.01 (2 physics steps per control step), MuJoCo's solver limits: half the world model's rollout cost,
    /// and paired on 9 episodes of 10 s not worse within the 95 % interval (docs/rotation-log.md, part 1).
    fn default() -> Self {
        PlanConfig {
            dt: 0.01,
            ..PlanConfig::world()
        }
    }
}

/// The model the rollouts simulate: the world model with the [`PlanConfig`]'s options.
pub struct PlanModel {
    pub model: Model,
    /// Physics steps per control step on this model.
    pub substeps: usize,
    pub config: PlanConfig,
}

/// Why a planning model cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The time step does not split the control period into whole physics steps.
    #[error("plan.dt {0} s must divide the control period {CONTROL_DT} s into whole steps")]
    TimeStep(f64),
    /// MuJoCo's options refused a value.
    #[error(transparent)]
    Options(#[from] crate::sim::SimError),
}

impl PlanModel {
    /// A copy of `world` (design edits included: it is copied after them) with the planning options.
    pub fn new(world: &Model, config: &PlanConfig) -> Result<PlanModel, PlanError> {
        let substeps = CONTROL_DT / config.dt;
        if !(substeps.is_finite()
            && substeps >= 0.999
            && (substeps - substeps.round()).abs() < 1e-6)
        {
            return Err(PlanError::TimeStep(config.dt));
        }
        let mut model = world.duplicate();
        model.set_options(config.dt, config.iterations, config.ls_iterations)?;
        Ok(PlanModel {
            model,
            substeps: substeps_for(config.dt),
            config: config.clone(),
        })
    }
}

/// Total reward given to a rollout that diverged: far below anything a real rollout scores.
pub const DIVERGED_RETURN: f64 = -1.0e9;

/// The outcome of one rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rollout {
    /// Sum of the per-step rewards over the horizon (a dropped rollout's remaining steps count as its worst step).
    pub total_reward: f64,
    /// Control steps simulated before the rollout ended.
    pub steps: usize,
    pub dropped: bool,
    pub diverged: bool,
}

/// Runs rollouts of one scene and task on a fixed pool of worker threads.
pub struct RolloutEngine<'s> {
    scene: &'s Scene,
    task: &'s dyn StepReward,
    pool: rayon::ThreadPool,
    sims: Vec<Mutex<Sim<'s>>>,
    /// A simulation of the world model for controllers to look at a state in ([`RolloutEngine::with_world_sim`]),
    /// made at its first use.
    world: OnceLock<Mutex<Sim<'s>>>,
    /// Physics steps per control step on the model the rollouts run on.
    substeps: usize,
    physics_steps: AtomicU64,
}

impl<'s> RolloutEngine<'s> {
    /// An engine with `threads` workers (at least 1), each with its own simulation of the world model.
    pub fn new(scene: &'s Scene, task: &'s dyn StepReward, threads: usize) -> RolloutEngine<'s> {
        Self::on_model(
            scene,
            &scene.model,
            substeps_for(scene.model.timestep()),
            task,
            threads,
        )
    }

    /// An engine whose rollouts simulate `plan` (made from this scene's model) instead of the world model.
    pub fn with_plan(
        scene: &'s Scene,
        plan: &'s PlanModel,
        task: &'s dyn StepReward,
        threads: usize,
    ) -> RolloutEngine<'s> {
        Self::on_model(scene, &plan.model, plan.substeps, task, threads)
    }

    fn on_model(
        scene: &'s Scene,
        model: &'s Model,
        substeps: usize,
        task: &'s dyn StepReward,
        threads: usize,
    ) -> RolloutEngine<'s> {
        let threads = threads.max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("dexco-rollout-{i}"))
            .build()
            .expect("the rollout thread pool starts");
        let sims = (0..threads)
            .map(|_| {
                let mut sim = Sim::new(model);
                scene.reset_to_home(&mut sim);
                Mutex::new(sim)
            })
            .collect();
        RolloutEngine {
            scene,
            task,
            pool,
            sims,
            world: OnceLock::new(),
            substeps,
            physics_steps: AtomicU64::new(0),
        }
    }

    /// Worker threads.
    pub fn threads(&self) -> usize {
        self.sims.len()
    }

    /// The scene the engine simulates.
    pub fn scene(&self) -> &'s Scene {
        self.scene
    }

    /// Runs `f` on the engine's scratch simulation of the world model (the scene's, not the planning model): made
    /// at the first call and kept for the engine's life, so a controller that inspects each state in the world (the
    /// MPPI re-grasp check reads the fingertips' gaps) does not allocate an `mjData` every control step. The
    /// controllers do not hold it themselves because a [`Sim`] borrows its model, which a controller never sees
    /// outside `act`. Callers share it in turn (a lock) and find whatever state the last one left: restore a state
    /// before reading it.
    pub fn with_world_sim<T>(&self, f: impl FnOnce(&mut Sim<'s>) -> T) -> T {
        let world = self
            .world
            .get_or_init(|| Mutex::new(Sim::new(&self.scene.model)));
        let mut sim = world.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut sim)
    }

    /// The step reward the rollouts score.
    pub fn step_reward(&self) -> &'s dyn StepReward {
        self.task
    }

    /// Physics steps per control step of the rollouts (on the planning model when there is one).
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Physics steps simulated by all rollouts so far.
    pub fn physics_steps(&self) -> u64 {
        self.physics_steps.load(Ordering::Relaxed)
    }

    /// Simulates `controls.len() / (horizon·nu)` candidate sequences (each `horizon × nu`, already inside the
    /// control range) from `start`, with `u_prev` the control applied just before, and writes one [`Rollout`]
    /// per candidate into `out`.
    pub fn run(
        &self,
        start: &[f64],
        u_prev: &[f64],
        controls: &[f64],
        horizon: usize,
        out: &mut Vec<Rollout>,
    ) {
        let nu = self.scene.model.nu();
        let n = controls.len() / (horizon * nu);
        out.clear();
        out.resize(
            n,
            Rollout {
                total_reward: 0.0,
                steps: 0,
                dropped: false,
                diverged: false,
            },
        );
        // Dynamic split: each worker claims the next unclaimed sample from a shared counter, so a worker that drew
        // cheap (contact-free) rollouts takes more of them and the batch ends with at most one rollout's wait.
        // Each rollout depends only on its start state and controls, so which worker ran it does not matter.
        let next = AtomicUsize::new(0);
        let parts: Vec<Vec<(usize, Rollout)>> = self.pool.broadcast(|ctx| {
            let mut sim = self.sims[ctx.index()]
                .lock()
                .unwrap_or_else(|e| e.into_inner());
            let mut mine = Vec::new();
            loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                if k >= n {
                    break mine;
                }
                let seq = &controls[k * horizon * nu..(k + 1) * horizon * nu];
                mine.push((k, self.rollout(&mut sim, start, u_prev, seq, horizon)));
            }
        });
        for (k, r) in parts.into_iter().flatten() {
            out[k] = r;
        }
        let steps: usize = out.iter().map(|r| r.steps).sum();
        self.physics_steps
            .fetch_add((steps * self.substeps) as u64, Ordering::Relaxed);
    }

    /// One rollout on a worker's simulation.
    pub fn rollout(
        &self,
        sim: &mut Sim<'s>,
        start: &[f64],
        u_prev: &[f64],
        seq: &[f64],
        horizon: usize,
    ) -> Rollout {
        let nu = u_prev.len();
        sim.restore_state(start)
            .expect("rollout start state comes from this model");
        let mut total = 0.0;
        let mut worst = f64::INFINITY;
        let mut prev = u_prev;
        let mut result = Rollout {
            total_reward: 0.0,
            steps: horizon,
            dropped: false,
            diverged: false,
        };
        for t in 0..horizon {
            let u = &seq[t * nu..(t + 1) * nu];
            sim.ctrl_mut().copy_from_slice(u);
            sim.step_n(self.substeps);
            if sim.divergence().is_some() {
                sim.clear_warnings();
                return Rollout {
                    total_reward: DIVERGED_RETURN,
                    steps: t + 1,
                    dropped: false,
                    diverged: true,
                };
            }
            let (r, ended) = self.task.step_reward(sim, u, prev);
            total += r;
            worst = worst.min(r);
            if ended {
                // Stop early: the remaining steps count as the worst step so far, as in the episode, so dropping never pays.
                total += worst * (horizon - t - 1) as f64;
                result.steps = t + 1;
                result.dropped = true;
                break;
            }
            prev = u;
        }
        result.total_reward = total;
        result
    }
}
