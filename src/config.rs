//! Run settings: controllers, episode, task and threads, with `--set key=value` parsed once into types.

use crate::control::dial::DialConfig;
use crate::control::mppi::MppiConfig;
use crate::episode::EpisodeConfig;
use crate::task::TaskConfig;
use serde::{Deserialize, Serialize};

/// Which controller drives the episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// MPPI, the paper's Algorithm 2: the evaluator of hand designs.
    Mppi,
    /// DIAL-MPC: annealed MPPI over spline nodes, the final controller.
    Dial,
}

/// A named evaluator: the hand it starts from, its reward and its controller settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// dexco's evaluator: the baseline hand (with armature) and the reward with a moving yaw goal.
    Default,
    /// The paper read literally: the Menagerie reference hand and eq. 1 with the Table I weights.
    Paper,
}

impl Preset {
    /// The preset's name in outputs.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Default => "default",
            Preset::Paper => "paper",
        }
    }

    /// The hand designs start from.
    pub fn hand(self) -> crate::design::Design {
        match self {
            Preset::Default => crate::design::Design::baseline(),
            Preset::Paper => crate::design::Design::reference(),
        }
    }

    /// The reward and controller settings.
    pub fn settings(self) -> Settings {
        match self {
            Preset::Default => Settings::default(),
            Preset::Paper => Settings {
                reward: TaskConfig::paper(),
                ..Settings::default()
            },
        }
    }
}

/// Everything an evaluation needs besides the design and the objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    pub mppi: MppiConfig,
    pub dial: DialConfig,
    pub episode: EpisodeConfig,
    pub reward: TaskConfig,
    /// Worker threads for rollouts (default: all cores).
    pub threads: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            mppi: MppiConfig::default(),
            dial: DialConfig::default(),
            episode: EpisodeConfig::default(),
            reward: TaskConfig::default(),
            threads: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
        }
    }
}

/// A bad `key=value` setting.
#[derive(Debug, thiserror::Error)]
#[error("setting '{key}': {problem}")]
pub struct SettingError {
    pub key: String,
    pub problem: String,
}

fn err(key: &str, problem: impl Into<String>) -> SettingError {
    SettingError {
        key: key.into(),
        problem: problem.into(),
    }
}

fn int(key: &str, v: &str, lo: usize, hi: usize) -> Result<usize, SettingError> {
    let n: usize = v
        .parse()
        .map_err(|_| err(key, format!("'{v}' is not a whole number")))?;
    if n < lo || n > hi {
        return Err(err(key, format!("{n} is out of range [{lo}, {hi}]")));
    }
    Ok(n)
}

fn real(key: &str, v: &str, lo: f64, hi: f64) -> Result<f64, SettingError> {
    let x: f64 = v
        .parse()
        .map_err(|_| err(key, format!("'{v}' is not a number")))?;
    if x.is_nan() || (x.is_infinite() && hi.is_finite()) || x < lo || x > hi {
        return Err(err(key, format!("{v} is out of range [{lo}, {hi}]")));
    }
    Ok(x)
}

/// The keys `--set` accepts, for help and error messages.
pub const SETTING_KEYS: &[&str] = &[
    "mppi.samples",
    "mppi.horizon",
    "mppi.iterations",
    "mppi.sigma",
    "mppi.temperature",
    "mppi.knots",
    "mppi.interpolation",
    "mppi.control_cost",
    "dial.samples",
    "dial.horizon",
    "dial.nodes",
    "dial.iterations",
    "dial.iterations_init",
    "dial.temperature",
    "dial.horizon_factor",
    "dial.trajectory_factor",
    "dial.sigma",
    "episode.steps",
    "threads",
    "reward.w_center",
    "reward.w_ang",
    "reward.w_force",
    "reward.w_smooth",
    "reward.w_finger",
    "reward.w_contact",
    "reward.w_twist",
    "reward.w_goal",
    "reward.twist_cap",
    "reward.goal_max_lead",
    "reward.omega_target",
    "reward.finger_margin",
    "reward.drop_radius",
];

impl Settings {
    /// Applies one `key=value`.
    pub fn set(&mut self, text: &str) -> Result<(), SettingError> {
        let (key, v) = text
            .split_once('=')
            .ok_or_else(|| err(text, "expected key=value"))?;
        let (key, v) = (key.trim(), v.trim());
        let weight = |v| real(key, v, -1e6, 1e6);
        match key {
            "mppi.samples" => self.mppi.samples = int(key, v, 1, 100_000)?,
            "mppi.horizon" => self.mppi.horizon = int(key, v, 1, 2000)?,
            "mppi.iterations" => self.mppi.iterations = int(key, v, 1, 100)?,
            "mppi.sigma" => self.mppi.sigma = real(key, v, 1e-6, 2.0)?,
            "mppi.temperature" => self.mppi.temperature = real(key, v, 1e-6, 1e6)?,
            "mppi.knots" => self.mppi.knots = int(key, v, 0, 2000)?,
            "mppi.interpolation" => {
                self.mppi.interpolation = v.parse().map_err(|e: String| err(key, e))?
            }
            "mppi.control_cost" => self.mppi.control_cost = real(key, v, 0.0, 1e6)?,
            "dial.samples" => self.dial.samples = int(key, v, 1, 1_000_000)?,
            "dial.horizon" => self.dial.horizon = int(key, v, 1, 2000)?,
            "dial.nodes" => self.dial.nodes = int(key, v, 1, 2000)?,
            "dial.iterations" => self.dial.iterations = int(key, v, 1, 1000)?,
            "dial.iterations_init" => self.dial.iterations_init = int(key, v, 1, 1000)?,
            "dial.temperature" => self.dial.temperature = real(key, v, 1e-6, 1e6)?,
            "dial.horizon_factor" => self.dial.horizon_factor = real(key, v, 1e-6, 10.0)?,
            "dial.trajectory_factor" => self.dial.trajectory_factor = real(key, v, 1e-6, 10.0)?,
            "dial.sigma" => self.dial.sigma = real(key, v, 1e-6, 10.0)?,
            "episode.steps" => self.episode.steps = int(key, v, 1, 1_000_000)?,
            "threads" => self.threads = int(key, v, 1, 256)?,
            "reward.w_center" => self.reward.w_center = weight(v)?,
            "reward.w_ang" => self.reward.w_ang = weight(v)?,
            "reward.w_force" => self.reward.w_force = weight(v)?,
            "reward.w_smooth" => self.reward.w_smooth = weight(v)?,
            "reward.w_finger" => self.reward.w_finger = weight(v)?,
            "reward.w_contact" => self.reward.w_contact = weight(v)?,
            "reward.w_twist" => self.reward.w_twist = weight(v)?,
            "reward.w_goal" => self.reward.w_goal = weight(v)?,
            "reward.twist_cap" => self.reward.twist_cap = real(key, v, 0.0, f64::INFINITY)?,
            "reward.goal_max_lead" => self.reward.goal_max_lead = real(key, v, 0.0, f64::INFINITY)?,
            "reward.omega_target" => {
                self.reward.omega_target = [0.0, 0.0, real(key, v, -100.0, 100.0)?]
            }
            "reward.finger_margin" => self.reward.finger_margin = real(key, v, 0.0, 1.0)?,
            "reward.drop_radius" => self.reward.drop_radius = real(key, v, 0.01, 10.0)?,
            _ => {
                return Err(err(
                    key,
                    format!("unknown key; known keys: {}", SETTING_KEYS.join(", ")),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_and_reject_with_the_key() {
        let mut s = Settings::default();
        s.set("mppi.samples=64").unwrap();
        s.set("mppi.interpolation=linear").unwrap();
        assert_eq!(s.mppi.samples, 64);
        assert!(
            s.set("mppi.samples=0")
                .unwrap_err()
                .to_string()
                .contains("mppi.samples")
        );
        assert!(
            s.set("mppi.sigma=abc")
                .unwrap_err()
                .to_string()
                .contains("not a number")
        );
        assert!(
            s.set("mppi.samplez=3")
                .unwrap_err()
                .to_string()
                .contains("unknown key")
        );
        assert!(s.set("threads").is_err());
    }

    #[test]
    fn every_listed_key_is_accepted() {
        // Each key the help lists parses a plausible value (mppi.control_cost was listed and then rejected).
        for key in SETTING_KEYS {
            let value = match *key {
                "mppi.interpolation" => "cubic",
                k if k.starts_with("reward.w_") || k == "mppi.control_cost" => "0.5",
                k if k.contains("sigma")
                    || k.contains("temperature")
                    || k.contains("factor")
                    || k.contains("margin")
                    || k.contains("cap")
                    || k.contains("lead")
                    || k.contains("radius")
                    || k.contains("omega") =>
                {
                    "0.5"
                }
                _ => "3",
            };
            let mut s = Settings::default();
            s.set(&format!("{key}={value}"))
                .unwrap_or_else(|e| panic!("{key}={value}: {e}"));
        }
        let mut s = Settings::default();
        s.set("mppi.control_cost=2.5").unwrap();
        assert_eq!(s.mppi.control_cost, 2.5);
        assert!(s.set("mppi.control_cost=-1").is_err());
    }
}
