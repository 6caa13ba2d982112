//! DIAL-MPC (Xue et al. 2024): MPPI over spline nodes with diffusion-style annealing of the noise, as the
//! reference implementation (LeCAR-Lab/dial-mpc) runs it, on dexco's CPU rollout engine.
//!
//! Controls are normalised to [−1, 1] over each actuator's range. The plan is Hnode+1 nodes interpolated by a
//! quadratic spline to Hsample+1 control steps. Each control step runs Ndiffuse annealing iterations (Ndiffuse_init
//! at the first step): σ_j = sigma_scale · hdf^(Hnode−j) · tdf^i for node j at iteration i; N samples Y + σ·ε
//! with node 0 frozen, plus the current plan itself (N+1 samples), clipped to [−1, 1]; R_n = the mean reward over
//! the horizon; w = softmax((R − mean R)/std R / temp_sample); Y ← Σ w_n Y_n. Then node 0 is applied and the
//! plan shifts by one control step. Where the reference sets the last control to 0 (mid-range) after the shift,
//! dexco holds the last control, which is what a position-controlled hand does with no new command.

use super::spline::{Interpolation, Spline};
use super::{Controller, control_ranges, softmax_weights};
use crate::rollout::{Rollout, RolloutEngine};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// DIAL-MPC settings (`dial.*` keys). The default is dexco's measured one; [`DialConfig::reference`] is the
/// reference implementation's Allegro example (`--set dial.samples=2048 --set dial.sigma=1.0`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DialConfig {
    /// Nsample: sampled plans per iteration (the current plan is added to them).
    pub samples: usize,
    /// Hsample: horizon in control steps (the spline covers Hsample+1 steps).
    pub horizon: usize,
    /// Hnode: the plan has Hnode+1 nodes.
    pub nodes: usize,
    /// Ndiffuse: annealing iterations per control step.
    pub iterations: usize,
    /// Ndiffuse at the first control step.
    pub iterations_init: usize,
    /// temp_sample: softmax temperature of the normalised rewards.
    pub temperature: f64,
    /// horizon_diffuse_factor: node j's noise is scaled by hdf^(Hnode−j), so with hdf < 1 near nodes move less.
    pub horizon_factor: f64,
    /// traj_diffuse_factor: noise shrinks by this factor per iteration (σ ∝ tdf^i).
    pub trajectory_factor: f64,
    /// sigma_scale: noise scale in normalised control units.
    pub sigma: f64,
}

/// dexco's default: the reference's settings with 128 samples and σ 0.5. Measured on the default evaluator
/// (docs/dial-default.md): it turns cube, cylinder and prism ≥ 2.5 rad in 10 s without a drop on 9 of 9 fresh
/// episodes, where the reference's settings stall the cube and the prism (3 of 9, mean 2.82), at a sixteenth of
/// the rollouts per control step: cheap enough for stage 3's DIAL-MPC check on 20 held-out pairs.
impl Default for DialConfig {
    fn default() -> Self {
        DialConfig {
            samples: 128,
            sigma: 0.5,
            ..DialConfig::reference()
        }
    }
}

impl DialConfig {
    /// The reference implementation's Allegro settings (2048 samples, σ 1.0, Hsample 20, Hnode 4, Ndiffuse 2, 10
    /// at the first step, temperature 0.05), whatever dexco's default is.
    pub fn reference() -> DialConfig {
        DialConfig {
            samples: 2048,
            horizon: 20,
            nodes: 4,
            iterations: 2,
            iterations_init: 10,
            temperature: 0.05,
            horizon_factor: 1.0,
            trajectory_factor: 0.5,
            sigma: 1.0,
        }
    }

    /// The noise of node `j` at annealing iteration `i`.
    pub fn sigma_at(&self, node: usize, iteration: usize) -> f64 {
        self.sigma
            * self.horizon_factor.powi((self.nodes - node) as i32)
            * self.trajectory_factor.powi(iteration as i32)
    }
}

/// Weights of rewards: softmax of the rewards normalised by their mean and standard deviation, over `temp`.
/// Non-finite rewards (diverged rollouts are passed as NaN) are left out of the mean and standard deviation and
/// get weight 0; if none is finite every weight is 0.
pub fn normalized_weights(rewards: &[f64], temp: f64) -> Vec<f64> {
    let ok: Vec<f64> = rewards.iter().copied().filter(|r| r.is_finite()).collect();
    if ok.is_empty() {
        return vec![0.0; rewards.len()];
    }
    let n = ok.len() as f64;
    let mean = ok.iter().sum::<f64>() / n;
    let std = (ok.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    let std = if std > 0.0 && std.is_finite() {
        std
    } else {
        1.0
    };
    // softmax(l) for the logits l = (R − mean R)/std R/temp is MPPI's softmax of the costs −l at λ = 1:
    // exp(−(−l − min(−l))) = exp(l − max l), bit for bit (negation is exact).
    let costs: Vec<f64> = rewards.iter().map(|r| -((r - mean) / std / temp)).collect();
    softmax_weights(&costs, 1.0)
}

/// What DIAL-MPC carries between control steps (the rest of [`Dial`] is scratch or settings).
#[derive(Serialize, Deserialize)]
struct DialState {
    plan: Vec<f64>,
    rng: super::RngState,
    first_step: bool,
}

/// The DIAL-MPC controller's state.
pub struct Dial {
    pub config: DialConfig,
    spline: Spline,
    nu: usize,
    /// The plan: (Hnode+1) × nu nodes in normalised units.
    plan: Vec<f64>,
    rng: ChaCha8Rng,
    first_step: bool,
    home: Vec<f64>,
    samples: Vec<f64>,
    controls: Vec<f64>,
    normalised: Vec<f64>,
    rollouts: Vec<Rollout>,
}

impl Dial {
    /// A controller for `nu` actuators.
    pub fn new(config: DialConfig, nu: usize) -> Dial {
        let spline = Spline::new(
            config.nodes + 1,
            config.horizon + 1,
            Interpolation::Quadratic,
        );
        Dial {
            spline,
            nu,
            plan: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(0),
            first_step: true,
            home: Vec::new(),
            samples: Vec::new(),
            controls: Vec::new(),
            normalised: Vec::new(),
            rollouts: Vec::new(),
            config,
        }
    }

    /// The plan's nodes (normalised units).
    pub fn plan(&self) -> &[f64] {
        &self.plan
    }

    /// One annealing iteration from `state`; returns the weights it used.
    pub fn diffuse(
        &mut self,
        engine: &RolloutEngine,
        state: &[f64],
        u_prev: &[f64],
        iteration: usize,
    ) -> Vec<f64> {
        let (n, nu, nodes) = (self.config.samples.max(1), self.nu, self.spline.knots);
        let steps = self.spline.steps;
        let width = nodes * nu;
        let ranges = control_ranges(engine);
        self.samples.resize((n + 1) * width, 0.0);
        self.normalised.resize(steps * nu, 0.0);
        self.controls.resize((n + 1) * steps * nu, 0.0);
        let sigmas: Vec<f64> = (0..nodes)
            .map(|j| self.config.sigma_at(j, iteration))
            .collect();
        for k in 0..=n {
            let y = &mut self.samples[k * width..(k + 1) * width];
            y.copy_from_slice(&self.plan);
            // Sample n is the current plan; node 0 is frozen in every sample.
            if k < n {
                for j in 1..nodes {
                    for a in 0..nu {
                        let z: f64 = StandardNormal.sample(&mut self.rng);
                        y[j * nu + a] += sigmas[j] * z;
                    }
                }
            }
            y.iter_mut().for_each(|v| *v = v.clamp(-1.0, 1.0));
            self.spline.expand(y, nu, &mut self.normalised);
            let seq = &mut self.controls[k * steps * nu..(k + 1) * steps * nu];
            for (i, v) in self.normalised.iter().enumerate() {
                let (lo, hi) = ranges[i % nu];
                seq[i] = (0.5 * (lo + hi) + 0.5 * (hi - lo) * v.clamp(-1.0, 1.0)).clamp(lo, hi);
            }
        }
        engine.run(state, u_prev, &self.controls, steps, &mut self.rollouts);
        let rewards: Vec<f64> = self
            .rollouts
            .iter()
            .map(|r| {
                if super::usable(r) {
                    r.total_reward / steps as f64
                } else {
                    f64::NAN
                }
            })
            .collect();
        let w = normalized_weights(&rewards, self.config.temperature);
        if w.iter().all(|x| *x == 0.0) {
            // Every sample diverged: keep the plan.
            return w;
        }
        let mut next = vec![0.0; width];
        for (k, wk) in w.iter().enumerate() {
            for (o, y) in next
                .iter_mut()
                .zip(&self.samples[k * width..(k + 1) * width])
            {
                *o += wk * y;
            }
        }
        // Node 0 is frozen: keep it bit for bit (the weighted sum of equal values can differ in the last bit).
        next[..nu].copy_from_slice(&self.plan[..nu]);
        self.plan = next;
        w
    }

    fn to_control(&self, normalised: &[f64], ranges: &[(f64, f64)]) -> Vec<f64> {
        normalised
            .iter()
            .zip(ranges)
            .map(|(v, (lo, hi))| {
                (0.5 * (lo + hi) + 0.5 * (hi - lo) * v.clamp(-1.0, 1.0)).clamp(*lo, *hi)
            })
            .collect()
    }
}

impl Controller for Dial {
    fn name(&self) -> &'static str {
        "dial"
    }

    fn reset(&mut self, home_ctrl: &[f64], seed: u64) {
        self.plan = Vec::new();
        self.home = home_ctrl.to_vec();
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.first_step = true;
    }

    fn act(&mut self, engine: &RolloutEngine, state: &[f64], u_prev: &[f64]) -> Vec<f64> {
        let ranges = control_ranges(engine);
        if self.plan.is_empty() {
            let home: Vec<f64> = self
                .home
                .iter()
                .zip(&ranges)
                .map(|(u, (lo, hi))| {
                    if hi > lo {
                        (2.0 * (u - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0)
                    } else {
                        0.0
                    }
                })
                .collect();
            self.plan = home.repeat(self.spline.knots);
        }
        let iterations = if self.first_step {
            self.config.iterations_init
        } else {
            self.config.iterations
        };
        self.first_step = false;
        for i in 0..iterations.max(1) {
            self.diffuse(engine, state, u_prev, i);
        }
        let u = self.to_control(&self.plan[..self.nu], &ranges);
        self.plan = self.spline.shifted(&self.plan, self.nu, 1.0);
        u
    }

    fn save(&self) -> serde_json::Value {
        serde_json::to_value(DialState {
            plan: self.plan.clone(),
            rng: super::RngState::of(&self.rng),
            first_step: self.first_step,
        })
        .unwrap_or_default()
    }

    fn load(&mut self, state: &serde_json::Value) -> Result<(), super::StateError> {
        let s: DialState = super::parse_state(
            "dial",
            state,
            |s: &DialState| &s.plan,
            self.spline.knots * self.nu,
        )?;
        self.rng = s.rng.to_rng()?;
        self.plan = s.plan;
        self.first_step = s.first_step;
        Ok(())
    }
}
