//! The rollout engine: many candidate control sequences simulated in parallel from one state.
//!
//! One read-only [`Model`](crate::sim::Model) is shared by every worker; each worker thread owns one
//! [`Sim`] for its whole life (never one per sample). Every rollout starts with [`Sim::restore_state`], which
//! also restores the solver warm start, so a rollout's result depends only on its start state and controls:
//! results are identical whatever the thread count or the order the samples run in.

use crate::scene::Scene;
use crate::sim::Sim;

/// What a rollout scores: a reward per control step, and whether the rollout must end there (a drop).
pub trait Objective: Sync {
    /// The reward of the state `sim` is in after applying `u` (the control before was `u_prev`), and whether
    /// the episode ends.
    fn step_reward(&self, sim: &Sim, u: &[f64], u_prev: &[f64]) -> (f64, bool);
}
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

/// Physics steps per control step (0.02 s control at 0.005 s physics, zero-order hold).
pub const DEFAULT_SUBSTEPS: usize = 4;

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
    task: &'s dyn Objective,
    pool: rayon::ThreadPool,
    sims: Vec<Mutex<Sim<'s>>>,
    substeps: usize,
    physics_steps: AtomicU64,
}

impl<'s> RolloutEngine<'s> {
    /// An engine with `threads` workers (at least 1), each with its own simulation.
    pub fn new(scene: &'s Scene, task: &'s dyn Objective, threads: usize) -> RolloutEngine<'s> {
        let threads = threads.max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("dexco-rollout-{i}"))
            .build()
            .expect("the rollout thread pool starts");
        let sims = (0..threads)
            .map(|_| Mutex::new(scene.sim_at_home()))
            .collect();
        RolloutEngine {
            scene,
            task,
            pool,
            sims,
            substeps: DEFAULT_SUBSTEPS,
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

    /// The objective the rollouts score.
    pub fn objective(&self) -> &'s dyn Objective {
        self.task
    }

    /// Physics steps per control step.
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
                // Stop early: the remaining steps count as the worst step so far (SPEC §3), so dropping never pays.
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
