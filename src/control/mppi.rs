//! MPPI, the paper's Algorithm 2, with per-step or knot (spline) parameterization of the control sequence.
//!
//! Per iteration: K noise sequences ε_k ~ N(0, Σ) (Σ diagonal, σ a fraction of each joint's control range), the
//! cost S_k = −Σ_t r_t of u + ε_k from the current state, w_k = softmax(−(S_k − min S)/λ), u ← u + Σ_k w_k ε_k.
//! λ is `temperature × std(S)`, so one temperature works whatever the reward's scale. Sample 0 is the nominal
//! itself (ε = 0), so an update never loses a plan that was already the best. After N iterations u[0] is applied
//! and the plan shifts by one control step (the last step repeats, or with `home_tail` moves toward the home
//! controls).

use super::spline::{Interpolation, Spline};
use super::{Controller, control_ranges, mppi_weights, usable};
use crate::rollout::{Rollout, RolloutEngine};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// MPPI settings (`mppi.*` keys).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MppiConfig {
    /// K: sampled sequences per iteration.
    pub samples: usize,
    /// H: horizon in control steps.
    pub horizon: usize,
    /// N: iterations per control step.
    pub iterations: usize,
    /// Noise standard deviation as a fraction of each joint's control range.
    pub sigma: f64,
    /// λ as a multiple of the standard deviation of the sample costs.
    pub temperature: f64,
    /// Knots over the horizon; 0 means one per control step.
    pub knots: usize,
    /// Interpolation between knots.
    pub interpolation: Interpolation,
    /// R: weight of the control cost R·Σ (ε/σ_j)² added to each sample's cost (knot noise in units of its own
    /// standard deviation); 0 leaves smoothness to the reward's own term.
    pub control_cost: f64,
    /// Home return (0–1): after each control step's shift, the plan's last knot moves this fraction of the way to
    /// the home controls instead of holding (0, the default: it holds). When no sample beats another (the object
    /// turned out of the fingers' reach) the update averages to ~0 and the plan drifts back to the home grasp,
    /// re-placing the fingers on the object; while turning pays, the samples hold the fingers where they push.
    pub home_tail: f64,
}

impl Default for MppiConfig {
    fn default() -> Self {
        MppiConfig {
            samples: 20,
            horizon: 60,
            iterations: 1,
            sigma: 0.1,
            temperature: 0.1,
            knots: 6,
            interpolation: Interpolation::Cubic,
            control_cost: 0.0,
            home_tail: 0.0,
        }
    }
}

/// Diagnostics of the last control step.
#[derive(Debug, Clone, Copy, Default)]
pub struct MppiStats {
    pub best_cost: f64,
    pub mean_cost: f64,
}

/// The MPPI controller's state: its plan (knots), its random stream and reusable buffers.
pub struct Mppi {
    pub config: MppiConfig,
    spline: Spline,
    nu: usize,
    plan: Vec<f64>,
    rng: ChaCha8Rng,
    noise: Vec<f64>,
    /// Control ranges, learnt at the first `act`.
    ranges: Vec<(f64, f64)>,
    /// The home controls of the episode (from `reset`), which `home_tail` pulls the plan's end toward.
    home: Vec<f64>,
    controls: Vec<f64>,
    rollouts: Vec<Rollout>,
    pub stats: MppiStats,
}

impl Mppi {
    /// A controller for `nu` actuators.
    pub fn new(config: MppiConfig, nu: usize) -> Mppi {
        let knots = if config.knots == 0 {
            config.horizon
        } else {
            config.knots.min(config.horizon)
        };
        let spline = Spline::new(knots, config.horizon, config.interpolation);
        Mppi {
            spline,
            nu,
            plan: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(0),
            noise: Vec::new(),
            ranges: Vec::new(),
            home: Vec::new(),
            controls: Vec::new(),
            rollouts: Vec::new(),
            stats: MppiStats::default(),
            config,
        }
    }

    /// The current plan expanded to one control per step (`horizon × nu`), inside the control range.
    pub fn nominal_controls(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.config.horizon * self.nu];
        self.spline.expand(&self.plan, self.nu, &mut out);
        if !self.ranges.is_empty() {
            clip(&mut out, &self.ranges);
        }
        out
    }
}

fn clip(values: &mut [f64], ranges: &[(f64, f64)]) {
    let nu = ranges.len();
    for (i, v) in values.iter_mut().enumerate() {
        let (lo, hi) = ranges[i % nu];
        *v = v.clamp(lo, hi);
    }
}

impl Controller for Mppi {
    fn name(&self) -> &'static str {
        "mppi"
    }

    fn reset(&mut self, home_ctrl: &[f64], seed: u64) {
        self.plan = home_ctrl.repeat(self.spline.knots);
        self.home = home_ctrl.to_vec();
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    fn act(&mut self, engine: &RolloutEngine, state: &[f64], u_prev: &[f64]) -> Vec<f64> {
        let (k_samples, h, nu, nk) = (
            self.config.samples.max(1),
            self.config.horizon,
            self.nu,
            self.spline.knots,
        );
        let ranges = control_ranges(engine);
        self.ranges.clone_from(&ranges);
        let width = nk * nu;
        self.noise.resize(k_samples * width, 0.0);
        self.controls.resize(k_samples * h * nu, 0.0);
        let mut costs = vec![0.0; k_samples];
        for _ in 0..self.config.iterations.max(1) {
            for k in 0..k_samples {
                let eps = &mut self.noise[k * width..(k + 1) * width];
                let mut knots = self.plan.clone();
                if k > 0 {
                    for (i, e) in eps.iter_mut().enumerate() {
                        let (lo, hi) = ranges[i % nu];
                        let z: f64 = StandardNormal.sample(&mut self.rng);
                        *e = z * self.config.sigma * (hi - lo);
                        knots[i] += *e;
                    }
                }
                clip(&mut knots, &ranges);
                for i in 0..width {
                    eps[i] = knots[i] - self.plan[i];
                }
                let seq = &mut self.controls[k * h * nu..(k + 1) * h * nu];
                self.spline.expand(&knots, nu, seq);
                clip(seq, &ranges);
            }
            engine.run(state, u_prev, &self.controls, h, &mut self.rollouts);
            for (k, (c, r)) in costs.iter_mut().zip(&self.rollouts).enumerate() {
                if !usable(r) {
                    // Left out of std(S) and of the softmax (weight 0).
                    *c = f64::INFINITY;
                    continue;
                }
                *c = -r.total_reward;
                if self.config.control_cost > 0.0 {
                    let eps = &self.noise[k * width..(k + 1) * width];
                    let quad: f64 = eps
                        .iter()
                        .enumerate()
                        .map(|(i, e)| {
                            let (lo, hi) = ranges[i % nu];
                            (e / (self.config.sigma * (hi - lo)).max(1e-12)).powi(2)
                        })
                        .sum();
                    *c += self.config.control_cost * quad;
                }
            }
            let w = mppi_weights(&costs, self.config.temperature);
            for (k, wk) in w.iter().enumerate() {
                if *wk > 0.0 {
                    for i in 0..width {
                        self.plan[i] += wk * self.noise[k * width + i];
                    }
                }
            }
            clip(&mut self.plan, &ranges);
            let best = costs.iter().copied().fold(f64::INFINITY, f64::min);
            let finite: Vec<f64> = costs.iter().copied().filter(|c| c.is_finite()).collect();
            self.stats = MppiStats {
                best_cost: best,
                mean_cost: finite.iter().sum::<f64>() / finite.len().max(1) as f64,
            };
        }
        let mut first = vec![0.0; nu];
        let mut full = vec![0.0; h * nu];
        self.spline.expand(&self.plan, nu, &mut full);
        first.copy_from_slice(&full[..nu]);
        clip(&mut first, &ranges);
        self.plan = self.spline.shifted(&self.plan, nu, 1.0);
        let pull = self.config.home_tail;
        if pull > 0.0 && self.home.len() == nu {
            let last = &mut self.plan[(nk - 1) * nu..];
            for (p, h) in last.iter_mut().zip(&self.home) {
                *p += pull * (h - *p);
            }
        }
        first
    }
}
