//! MPPI, the paper's Algorithm 2, with per-step or knot (spline) parameterization of the control sequence.
//!
//! Per iteration: K noise sequences ε_k ~ N(0, Σ) (Σ diagonal, σ a fraction of each joint's control range), the
//! cost S_k = −Σ_t r_t of u + ε_k from the current state, w_k = softmax(−(S_k − min S)/λ), u ← u + Σ_k w_k ε_k.
//! λ is `temperature × std(S)`, so one temperature works whatever the reward's scale. Sample 0 is the nominal
//! itself (ε = 0), so an update never loses a plan that was already the best. After N iterations `u[0]` is applied
//! and the plan shifts by one control step (the last step repeats, or with `home_tail` moves toward the home
//! controls).
//!
//! Re-grasp (`regrasp_gap` > 0, off by default): the home grasp is made for the object at the palm centre; once
//! the fingers have pushed the object away or wandered off it, no sample reaches it and MPPI stalls. When the
//! fingertips' mean distance to the object has stayed above `regrasp_gap` for `regrasp_after` control steps,
//! the controller asks the scene for the grasp of the object where it lies ([`crate::scene::Scene::grasp_at`]: the home
//! grasp's closure, or for a finger that no longer reaches the object that way, the posture of its joints that
//! puts its tip on the object) and rewrites its plan to go there, optionally lifting the fingers toward the open
//! posture on the way (`regrasp_lift`); it follows that plan without sampling until the fingers arrive (one knot
//! interval, two after a lift: the noise would scatter them on the way), and MPPI resumes from a posture that
//! touches the object again. Palm up, the object rests on the palm meanwhile. `regrasp_far_side` makes the new
//! grasp prefer contacts away from the palm centre. Measured in docs/rotation-log.md (part 4):
//! it does not help, so it is off.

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
    /// Re-grasp gap (m; 0, the default: off): when the fingertips' mean distance to the object's surface has
    /// stayed above this for `regrasp_after` control steps, the plan is rewritten to the grasp of the object
    /// where it lies, which also becomes the home that `home_tail` pulls toward.
    pub regrasp_gap: f64,
    /// Control steps the fingertips must stay beyond `regrasp_gap` before a re-grasp (and between re-grasps).
    pub regrasp_after: usize,
    /// Re-grasp lift (0–1): the rewritten plan's second knot lies this fraction of the way from the new grasp to
    /// the open posture (the fingers lift, then close on the object); 0 goes straight to the new grasp.
    pub regrasp_lift: f64,
    /// Re-grasp far-side preference (m; 0, the default: the nearest contacts): with the object off the palm
    /// centre, a fingertip contact on its near side (where pressing pushes it farther off) counts as this much
    /// extra gap when the new grasp is chosen ([`crate::scene::Scene::grasp_at`]).
    pub regrasp_far_side: f64,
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
            regrasp_gap: 0.0,
            regrasp_after: 10,
            regrasp_lift: 0.0,
            regrasp_far_side: 0.0,
        }
    }
}

/// Diagnostics of the last control step.
#[derive(Debug, Clone, Copy, Default)]
pub struct MppiStats {
    pub best_cost: f64,
    pub mean_cost: f64,
}

/// What MPPI carries between control steps (the rest of [`Mppi`] is scratch, settings or statistics).
#[derive(Serialize, Deserialize)]
struct MppiState {
    plan: Vec<f64>,
    home: Vec<f64>,
    rng: super::RngState,
    far_steps: usize,
    gait_left: usize,
    regrasps: usize,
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
    /// Control steps in a row the fingertips have been beyond `regrasp_gap`.
    far_steps: usize,
    /// Control steps left of a re-grasp's move, during which the plan is followed without sampling.
    gait_left: usize,
    /// Re-grasps in this episode.
    pub regrasps: usize,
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
            far_steps: 0,
            gait_left: 0,
            regrasps: 0,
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

impl Mppi {
    /// The re-grasp check before planning: if the fingertips in `state` have been `regrasp_gap` or more (mean)
    /// from the object for `regrasp_after` control steps, the plan is rewritten to the grasp of the object where
    /// it is (knot 0, the control being applied, stays; with `regrasp_lift` knot 1 lifts toward the open posture).
    fn maybe_regrasp(&mut self, engine: &RolloutEngine, state: &[f64], ranges: &[(f64, f64)]) {
        let scene = engine.scene();
        let nu = self.nu;
        let open = scene.open_posture();
        if open.len() != nu || ranges.len() != nu {
            return;
        }
        // The gaps are read in the world model's state (the engine's scratch simulation, reused every step).
        let looked = engine.with_world_sim(|sim| {
            sim.restore_state(state).ok()?;
            let pose = scene.object_pose(sim);
            if pose.iter().any(|v| !v.is_finite()) {
                return None;
            }
            sim.forward();
            Some((pose, scene.mean_tip_gap(sim)))
        });
        let Some((pose, gap)) = looked else {
            return;
        };
        if gap < self.config.regrasp_gap {
            self.far_steps = 0;
            return;
        }
        self.far_steps += 1;
        if self.far_steps < self.config.regrasp_after.max(1) {
            return;
        }
        let grasp = scene.grasp_at(&pose, self.config.regrasp_far_side);
        let lift = self.config.regrasp_lift;
        let nk = self.spline.knots;
        for k in 1.min(nk - 1)..nk {
            let knot = &mut self.plan[k * nu..(k + 1) * nu];
            for (j, v) in knot.iter_mut().enumerate() {
                *v = if k == 1 && nk > 2 {
                    grasp[j] + lift * (open[j] - grasp[j])
                } else {
                    grasp[j]
                };
            }
        }
        clip(&mut self.plan, ranges);
        self.home = grasp;
        clip(&mut self.home, ranges);
        self.far_steps = 0;
        // Until the plan reaches the grasp knot (knot 1, or knot 2 after a lift), one knot interval each.
        let interval = (self.config.horizon.max(2) - 1) as f64 / (nk.max(2) - 1) as f64;
        let reach = if lift > 0.0 && nk > 2 { 2.0 } else { 1.0 };
        self.gait_left = (reach * interval).ceil() as usize;
        self.regrasps += 1;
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
        self.far_steps = 0;
        self.gait_left = 0;
        self.regrasps = 0;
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
        if self.config.regrasp_gap > 0.0 && self.gait_left == 0 {
            self.maybe_regrasp(engine, state, &ranges);
        }
        if self.gait_left > 0 {
            // A re-grasp's move: the fingers follow the rewritten plan to the new grasp; no sample would turn the
            // object meanwhile, and the noise would scatter the fingers before they arrive.
            self.gait_left -= 1;
            let mut full = vec![0.0; h * nu];
            self.spline.expand(&self.plan, nu, &mut full);
            let mut first = full[..nu].to_vec();
            clip(&mut first, &ranges);
            self.plan = self.spline.shifted(&self.plan, nu, 1.0);
            return first;
        }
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
    fn save(&self) -> serde_json::Value {
        serde_json::to_value(MppiState {
            plan: self.plan.clone(),
            home: self.home.clone(),
            rng: super::RngState::of(&self.rng),
            far_steps: self.far_steps,
            gait_left: self.gait_left,
            regrasps: self.regrasps,
        })
        .unwrap_or_default()
    }

    fn load(&mut self, state: &serde_json::Value) -> Result<(), super::StateError> {
        let s: MppiState = super::parse_state(
            "mppi",
            state,
            |s: &MppiState| &s.plan,
            self.spline.knots * self.nu,
        )?;
        if s.home.len() != self.nu || s.home.iter().any(|v| !v.is_finite()) {
            return Err(super::StateError::Home(self.nu));
        }
        self.rng = s.rng.to_rng()?;
        (self.plan, self.home) = (s.plan, s.home);
        (self.far_steps, self.gait_left, self.regrasps) = (s.far_steps, s.gait_left, s.regrasps);
        Ok(())
    }
}
