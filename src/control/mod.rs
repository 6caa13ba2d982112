//! Controllers: MPPI (the evaluator of hand designs) and DIAL-MPC (the final controller).
//!
//! A controller sees the current state (a saved simulation state), the control applied before, and a
//! [`RolloutEngine`] to try candidate control sequences with; it returns the next control, inside the control
//! range. Each controller owns its random stream, seeded by the episode.

pub mod dial;
pub mod mppi;
pub mod spline;

use crate::rollout::RolloutEngine;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A receding-horizon controller.
pub trait Controller {
    /// A short name for outputs (`mppi`, `dial`).
    fn name(&self) -> &'static str;
    /// Starts an episode: the plan starts at the home controls, the random stream at `seed`.
    fn reset(&mut self, home_ctrl: &[f64], seed: u64);
    /// Plans from `state` and returns the control to apply now.
    fn act(&mut self, engine: &RolloutEngine, state: &[f64], u_prev: &[f64]) -> Vec<f64>;
    /// What the controller carries from one control step to the next (its plan, random stream and counters), for
    /// an episode checkpoint: [`Controller::load`] of it continues the episode as if it had not stopped.
    fn save(&self) -> serde_json::Value;
    /// Takes up the state [`Controller::save`] wrote, after [`Controller::reset`] for the same episode.
    fn load(&mut self, state: &serde_json::Value) -> Result<(), StateError>;
}

/// Why a controller's saved state cannot be taken up.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// The state is not the controller's JSON.
    #[error("{controller} state: {source}")]
    Unreadable {
        controller: &'static str,
        source: serde_json::Error,
    },
    /// The saved plan has another size than this controller's.
    #[error("{controller} state: the plan has {got} values, this controller's has {want}")]
    PlanSize {
        controller: &'static str,
        got: usize,
        want: usize,
    },
    /// The saved plan holds NaN or an infinity.
    #[error("{controller} state: the plan has a non-finite value")]
    NonFinitePlan { controller: &'static str },
    /// MPPI's saved home controls are not one finite value per actuator.
    #[error("mppi state: the home controls must be {0} finite values")]
    Home(usize),
    /// The random stream's position is not a number.
    #[error("random stream position {0:?} is not a number")]
    RngPosition(String),
}

/// A ChaCha8 random stream's position, exactly: the stream continues from it bit for bit. The word position is a
/// string because JSON numbers stop at 2⁵³.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RngState {
    pub seed: [u8; 32],
    pub stream: u64,
    pub word_pos: String,
}

impl RngState {
    /// Where `rng` stands.
    pub fn of(rng: &ChaCha8Rng) -> RngState {
        RngState {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    /// The stream at this position.
    pub fn to_rng(&self) -> Result<ChaCha8Rng, StateError> {
        let pos: u128 = self
            .word_pos
            .parse()
            .map_err(|_| StateError::RngPosition(self.word_pos.clone()))?;
        let mut rng = ChaCha8Rng::from_seed(self.seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(pos);
        Ok(rng)
    }
}

/// Reads a controller's saved state, checking that its plan has `plan_len` finite values.
pub fn parse_state<T: for<'de> Deserialize<'de>>(
    controller: &'static str,
    state: &serde_json::Value,
    plan: impl Fn(&T) -> &[f64],
    plan_len: usize,
) -> Result<T, StateError> {
    let parsed: T = serde_json::from_value(state.clone())
        .map_err(|source| StateError::Unreadable { controller, source })?;
    let p = plan(&parsed);
    if p.len() != plan_len {
        return Err(StateError::PlanSize {
            controller,
            got: p.len(),
            want: plan_len,
        });
    }
    if p.iter().any(|v| !v.is_finite()) {
        return Err(StateError::NonFinitePlan { controller });
    }
    Ok(parsed)
}

/// The actuators' control ranges as (lo, hi) per actuator.
pub fn control_ranges(engine: &RolloutEngine) -> Vec<(f64, f64)> {
    let r = engine.scene().model.actuator_ctrlrange();
    (0..r.len() / 2).map(|a| (r[2 * a], r[2 * a + 1])).collect()
}

/// Whether a rollout's score may enter a controller's normalisation: a diverged rollout (scored
/// [`DIVERGED_RETURN`](crate::rollout::DIVERGED_RETURN), −10⁹) or a non-finite one would inflate std(S) by orders of
/// magnitude and turn every other sample's weight uniform, so it is left out and gets weight 0.
pub fn usable(r: &crate::rollout::Rollout) -> bool {
    !r.diverged && r.total_reward.is_finite()
}

/// MPPI's weights of sample costs: λ = temperature·std(S) over the finite costs, then [`softmax_weights`]. Mark
/// diverged samples with an infinite cost: they are left out of std(S) and of the softmax.
pub fn mppi_weights(costs: &[f64], temperature: f64) -> Vec<f64> {
    let spread = std_dev(costs);
    let lambda = if spread > 0.0 {
        temperature * spread
    } else {
        1.0
    };
    softmax_weights(costs, lambda)
}

/// Softmax weights of costs: w_k ∝ exp(−(S_k − min S)/λ). Non-finite costs get weight 0; if no cost is finite,
/// every weight is 0 (the plan stays as it is). Both controllers' softmax: DIAL-MPC's
/// ([`dial::normalized_weights`]) passes its negated normalised rewards at λ = 1.
pub fn softmax_weights(costs: &[f64], lambda: f64) -> Vec<f64> {
    let min = costs
        .iter()
        .copied()
        .filter(|c| c.is_finite())
        .fold(f64::INFINITY, f64::min);
    let mut w: Vec<f64> = costs
        .iter()
        .map(|&c| {
            if c.is_finite() {
                (-(c - min) / lambda).exp()
            } else {
                0.0
            }
        })
        .collect();
    let sum: f64 = w.iter().sum();
    if !min.is_finite() {
        return vec![0.0; costs.len()];
    }
    if sum > 0.0 && sum.is_finite() {
        w.iter_mut().for_each(|x| *x /= sum);
    } else {
        let n = w.len() as f64;
        w.iter_mut().for_each(|x| *x = 1.0 / n);
    }
    w
}

/// Standard deviation of finite values (0 for fewer than two).
pub fn std_dev(values: &[f64]) -> f64 {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.len() < 2 {
        return 0.0;
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_random_stream_continues_bit_for_bit() {
        use rand::RngCore;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // Stop mid-block, at an odd word, so that the next u64 straddles two words of the buffer.
        for _ in 0..37 {
            rng.next_u32();
        }
        let saved = serde_json::to_value(RngState::of(&rng)).unwrap();
        let mut resumed = serde_json::from_value::<RngState>(saved)
            .unwrap()
            .to_rng()
            .unwrap();
        for _ in 0..200 {
            assert_eq!(rng.next_u64(), resumed.next_u64());
        }
    }

    #[test]
    fn weights_of_known_costs_equal_the_softmax_by_hand() {
        let w = softmax_weights(&[1.0, 2.0, 4.0], 0.5);
        let e = [1.0f64, (-2.0f64).exp(), (-6.0f64).exp()];
        let s: f64 = e.iter().sum();
        for k in 0..3 {
            assert!((w[k] - e[k] / s).abs() < 1e-15, "{w:?}");
        }
        let w = softmax_weights(&[3.0, f64::NAN], 1.0);
        assert_eq!(w, vec![1.0, 0.0]);
        assert_eq!(softmax_weights(&[f64::INFINITY; 3], 1.0), vec![0.0; 3]);
    }

    #[test]
    fn a_diverged_sample_is_left_out_of_mppis_normalisation() {
        let r = |total_reward: f64, diverged: bool| crate::rollout::Rollout {
            total_reward,
            steps: 10,
            dropped: false,
            diverged,
        };
        let rollouts = [
            r(-10.0, false),
            r(-12.0, false),
            r(-11.0, false),
            r(crate::rollout::DIVERGED_RETURN, true),
        ];
        // The costs MPPI forms (−return, diverged → ∞) weigh the three real samples exactly as if the
        // diverged one had not been drawn.
        let costs: Vec<f64> = rollouts
            .iter()
            .map(|r| {
                if usable(r) {
                    -r.total_reward
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        let w = mppi_weights(&costs, 0.1);
        let without = mppi_weights(&costs[..3], 0.1);
        assert_eq!(w[3], 0.0);
        for k in 0..3 {
            assert!((w[k] - without[k]).abs() < 1e-15, "{w:?} vs {without:?}");
        }
        // The best sample dominates at temperature 0.1 (λ = 0.1·std ≈ 0.08): what a −10⁹ cost inside std(S)
        // (λ ≈ 4·10⁷, weights ≈ ¼ each, the diverged plan's included) would have undone.
        assert!(w[0] > 0.99, "{w:?}");
        let naive = mppi_weights(
            &rollouts.iter().map(|r| -r.total_reward).collect::<Vec<_>>(),
            0.1,
        );
        assert!(naive[0] < 0.5, "{naive:?}");
    }
}
