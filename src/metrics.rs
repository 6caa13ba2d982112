//! An episode's metrics and the summary of several, with its settings and checkpoint: what the evaluation layer
//! ([`crate::evaluation`]) produces, kept below it because the settings and the store name them too.

use crate::task::RewardTerms;
use serde::{Deserialize, Serialize};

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

/// An episode stopped between two control steps: what [`Episode::run`](crate::evaluation::Episode::run) needs to go on from there as if it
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
    /// The controller's [`Controller::save`](crate::control::Controller::save).
    pub controller: serde_json::Value,
    /// The yaw goal's anchor ([`Task::goal_anchor`](crate::task::Task::goal_anchor)).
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
