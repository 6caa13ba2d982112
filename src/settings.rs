//! Run settings: controllers, episode, task and threads, with `--set key=value` parsed once into types.

use crate::control::dial::DialConfig;
use crate::control::mppi::MppiConfig;
use crate::episode::EpisodeConfig;
use crate::rollout::PlanConfig;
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
    /// The planning model the controllers' rollouts simulate.
    pub plan: PlanConfig,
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
            plan: PlanConfig::default(),
            threads: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
        }
    }
}

/// A bad `key=value` setting.
#[derive(Debug, thiserror::Error)]
#[error("setting '{}': {}", crate::design::printable(.key), crate::design::printable(.problem))]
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
    "mppi.home_tail",
    "mppi.regrasp_gap",
    "mppi.regrasp_after",
    "mppi.regrasp_lift",
    "mppi.regrasp_far_side",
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
    "plan.dt",
    "plan.iterations",
    "plan.ls_iterations",
    "threads",
    "reward.w_center",
    "reward.w_ang",
    "reward.w_force",
    "reward.w_smooth",
    "reward.w_finger",
    "reward.w_contact",
    "reward.w_twist",
    "reward.w_goal",
    "reward.w_offset",
    "reward.w_slide",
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
            "mppi.home_tail" => self.mppi.home_tail = real(key, v, 0.0, 1.0)?,
            "mppi.regrasp_gap" => self.mppi.regrasp_gap = real(key, v, 0.0, 0.1)?,
            "mppi.regrasp_after" => self.mppi.regrasp_after = int(key, v, 1, 100_000)?,
            "mppi.regrasp_lift" => self.mppi.regrasp_lift = real(key, v, 0.0, 1.0)?,
            "mppi.regrasp_far_side" => self.mppi.regrasp_far_side = real(key, v, 0.0, 0.1)?,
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
            "plan.dt" => {
                let dt = real(key, v, 0.0005, crate::rollout::CONTROL_DT)?;
                check_plan_dt(dt, key)?;
                self.plan.dt = dt
            }
            "plan.iterations" => self.plan.iterations = int(key, v, 1, 1000)?,
            "plan.ls_iterations" => self.plan.ls_iterations = int(key, v, 1, 1000)?,
            "threads" => self.threads = int(key, v, 1, 256)?,
            "reward.w_center" => self.reward.w_center = weight(v)?,
            "reward.w_ang" => self.reward.w_ang = weight(v)?,
            "reward.w_force" => self.reward.w_force = weight(v)?,
            "reward.w_smooth" => self.reward.w_smooth = weight(v)?,
            "reward.w_finger" => self.reward.w_finger = weight(v)?,
            "reward.w_contact" => self.reward.w_contact = weight(v)?,
            "reward.w_twist" => self.reward.w_twist = weight(v)?,
            "reward.w_goal" => self.reward.w_goal = weight(v)?,
            "reward.w_offset" => self.reward.w_offset = weight(v)?,
            "reward.w_slide" => self.reward.w_slide = weight(v)?,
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

/// The accepted range of every numeric setting, by its `--set` key: what [`Settings::check`] and the codesign
/// config's checks enforce on values from TOML, and what `--set` accepts (test
/// `set_and_check_accept_the_same_values`). Integers and reals alike; NaN is never in range.
pub const LIMITS: &[(&str, f64, f64)] = &[
    ("mppi.samples", 1.0, 100_000.0),
    ("mppi.horizon", 1.0, 2000.0),
    ("mppi.iterations", 1.0, 100.0),
    ("mppi.sigma", 1e-6, 2.0),
    ("mppi.temperature", 1e-6, 1e6),
    ("mppi.knots", 0.0, 2000.0),
    ("mppi.control_cost", 0.0, 1e6),
    ("mppi.home_tail", 0.0, 1.0),
    ("mppi.regrasp_gap", 0.0, 0.1),
    ("mppi.regrasp_after", 1.0, 100_000.0),
    ("mppi.regrasp_lift", 0.0, 1.0),
    ("mppi.regrasp_far_side", 0.0, 0.1),
    ("dial.samples", 1.0, 1_000_000.0),
    ("dial.horizon", 1.0, 2000.0),
    ("dial.nodes", 1.0, 2000.0),
    ("dial.iterations", 1.0, 1000.0),
    ("dial.iterations_init", 1.0, 1000.0),
    ("dial.temperature", 1e-6, 1e6),
    ("dial.horizon_factor", 1e-6, 10.0),
    ("dial.trajectory_factor", 1e-6, 10.0),
    ("dial.sigma", 1e-6, 10.0),
    ("episode.steps", 1.0, 1_000_000.0),
    ("plan.dt", 0.0005, crate::rollout::CONTROL_DT),
    ("plan.iterations", 1.0, 1000.0),
    ("plan.ls_iterations", 1.0, 1000.0),
    ("threads", 1.0, 256.0),
    ("reward.w_center", -1e6, 1e6),
    ("reward.w_ang", -1e6, 1e6),
    ("reward.w_force", -1e6, 1e6),
    ("reward.w_smooth", -1e6, 1e6),
    ("reward.w_finger", -1e6, 1e6),
    ("reward.w_contact", -1e6, 1e6),
    ("reward.w_twist", -1e6, 1e6),
    ("reward.w_goal", -1e6, 1e6),
    ("reward.w_offset", -1e6, 1e6),
    ("reward.w_slide", -1e6, 1e6),
    ("reward.twist_cap", 0.0, f64::INFINITY),
    ("reward.goal_max_lead", 0.0, f64::INFINITY),
    ("reward.omega_target", -100.0, 100.0),
    ("reward.finger_margin", 0.0, 1.0),
    ("reward.drop_radius", 0.01, 10.0),
];

/// The planning time step must split the control period into whole physics steps; `key` names it in the error.
fn check_plan_dt(dt: f64, key: &str) -> Result<(), SettingError> {
    let n = crate::rollout::CONTROL_DT / dt;
    if (n - n.round()).abs() > 1e-6 {
        return Err(err(
            key,
            format!(
                "{dt} s does not divide the control period {} s into whole steps (try 0.01 or 0.005)",
                crate::rollout::CONTROL_DT
            ),
        ));
    }
    Ok(())
}

/// Checks named values against [`LIMITS`]: `group` is the key prefix in [`LIMITS`] (`mppi`), `at` the name the
/// error gives (`mppi`, or `stage1.mppi` in a codesign config).
fn check_fields(group: &str, at: &str, fields: &[(&str, f64)]) -> Result<(), SettingError> {
    for &(field, v) in fields {
        let limit = if group.is_empty() {
            field.to_string()
        } else {
            format!("{group}.{field}")
        };
        let &(_, lo, hi) = LIMITS.iter().find(|(k, _, _)| *k == limit).unwrap_or(&(
            "",
            f64::NEG_INFINITY,
            f64::INFINITY,
        ));
        if !(lo..=hi).contains(&v) {
            let key = if at.is_empty() {
                field.to_string()
            } else {
                format!("{at}.{field}")
            };
            return Err(err(&key, format!("{v} is out of range [{lo}, {hi}]")));
        }
    }
    Ok(())
}

/// Checks MPPI settings read from a file; `at` names them in the error (`mppi`, `stage2.mppi`).
pub fn check_mppi(m: &MppiConfig, at: &str) -> Result<(), SettingError> {
    check_fields(
        "mppi",
        at,
        &[
            ("samples", m.samples as f64),
            ("horizon", m.horizon as f64),
            ("iterations", m.iterations as f64),
            ("sigma", m.sigma),
            ("temperature", m.temperature),
            ("knots", m.knots as f64),
            ("control_cost", m.control_cost),
            ("home_tail", m.home_tail),
            ("regrasp_gap", m.regrasp_gap),
            ("regrasp_after", m.regrasp_after as f64),
            ("regrasp_lift", m.regrasp_lift),
            ("regrasp_far_side", m.regrasp_far_side),
        ],
    )
}

/// Checks DIAL-MPC settings read from a file.
pub fn check_dial(d: &DialConfig, at: &str) -> Result<(), SettingError> {
    check_fields(
        "dial",
        at,
        &[
            ("samples", d.samples as f64),
            ("horizon", d.horizon as f64),
            ("nodes", d.nodes as f64),
            ("iterations", d.iterations as f64),
            ("iterations_init", d.iterations_init as f64),
            ("temperature", d.temperature),
            ("horizon_factor", d.horizon_factor),
            ("trajectory_factor", d.trajectory_factor),
            ("sigma", d.sigma),
        ],
    )
}

/// Checks reward settings read from a file (every component of `omega_target`).
pub fn check_reward(r: &TaskConfig, at: &str) -> Result<(), SettingError> {
    check_fields(
        "reward",
        at,
        &[
            ("w_center", r.w_center),
            ("w_ang", r.w_ang),
            ("w_force", r.w_force),
            ("w_smooth", r.w_smooth),
            ("w_finger", r.w_finger),
            ("w_contact", r.w_contact),
            ("w_twist", r.w_twist),
            ("w_goal", r.w_goal),
            ("w_offset", r.w_offset),
            ("w_slide", r.w_slide),
            ("twist_cap", r.twist_cap),
            ("goal_max_lead", r.goal_max_lead),
            ("omega_target", r.omega_target[0]),
            ("omega_target", r.omega_target[1]),
            ("omega_target", r.omega_target[2]),
            ("finger_margin", r.finger_margin),
            ("drop_radius", r.drop_radius),
        ],
    )
}

impl Settings {
    /// Checks every numeric setting against [`LIMITS`] (NaN and out-of-range infinities rejected), naming the key.
    pub fn check(&self) -> Result<(), SettingError> {
        check_mppi(&self.mppi, "mppi")?;
        check_dial(&self.dial, "dial")?;
        check_reward(&self.reward, "reward")?;
        check_fields(
            "episode",
            "episode",
            &[("steps", self.episode.steps as f64)],
        )?;
        check_fields(
            "plan",
            "plan",
            &[
                ("dt", self.plan.dt),
                ("iterations", self.plan.iterations as f64),
                ("ls_iterations", self.plan.ls_iterations as f64),
            ],
        )?;
        check_plan_dt(self.plan.dt, "plan.dt")?;
        check_fields("", "", &[("threads", self.threads as f64)])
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
        s.set("mppi.control_cost=0.5").unwrap();
        assert_eq!(s.mppi.control_cost, 0.5);
    }

    /// `--set` and [`Settings::check`] agree on every key, at both ends of its range and just outside them, and
    /// both reject NaN and (where the range is finite) infinity.
    #[test]
    fn set_and_check_accept_the_same_values() {
        for &(key, lo, hi) in LIMITS {
            let integer = Settings::default()
                .set(&format!("{key}=0.5"))
                .is_err_and(|e| e.problem.contains("whole number"));
            let step = if integer {
                1.0
            } else {
                1e-9f64.max(lo.abs() * 1e-6)
            };
            let mut probes = vec![lo, lo - step, f64::NAN, f64::NEG_INFINITY];
            if hi.is_finite() {
                let hstep = if integer {
                    1.0
                } else {
                    1e-9f64.max(hi.abs() * 1e-6)
                };
                probes.extend([hi, hi + hstep, f64::INFINITY]);
            } else {
                probes.push(f64::INFINITY);
            }
            for v in probes {
                if integer && (v < 0.0 || !v.is_finite()) {
                    continue; // not representable in the integer field
                }
                let text = if integer {
                    format!("{key}={}", v as u64)
                } else {
                    format!("{key}={v}")
                };
                let mut s = Settings::default();
                let by_set = s.set(&text).is_ok();
                let in_range = (lo..=hi).contains(&v);
                assert_eq!(by_set, in_range, "--set {text}");
                if by_set {
                    assert!(
                        s.check().is_ok(),
                        "check rejects what --set {text} accepted"
                    );
                }
            }
        }
        let mut s = Settings::default();
        s.mppi.horizon = 0;
        assert!(s.check().unwrap_err().to_string().contains("mppi.horizon"));
        let mut s = Settings::default();
        s.reward.w_goal = f64::NAN;
        assert!(s.check().unwrap_err().to_string().contains("reward.w_goal"));
        let s = Settings {
            threads: 0,
            ..Default::default()
        };
        assert!(s.check().unwrap_err().to_string().contains("'threads'"));
        assert!(Settings::default().check().is_ok());
        assert!(Preset::Paper.settings().check().is_ok());
    }

    #[test]
    fn plan_time_step_must_divide_the_control_period() {
        let mut s = Settings::default();
        s.set("plan.dt=0.01").unwrap();
        s.set("plan.iterations=4").unwrap();
        assert_eq!((s.plan.dt, s.plan.iterations), (0.01, 4));
        for bad in [
            "plan.dt=0.007",
            "plan.dt=0.03",
            "plan.dt=0",
            "plan.dt=nan",
            "plan.iterations=0",
        ] {
            let e = s.set(bad).unwrap_err().to_string();
            assert!(e.contains(bad.split('=').next().unwrap()), "{bad}: {e}");
        }
        assert_eq!(
            s.plan.dt, 0.01,
            "a refused value leaves the setting as it was"
        );
    }

    #[test]
    fn every_listed_key_is_accepted() {
        // Each key the help lists parses a plausible value (mppi.control_cost was listed and then rejected).
        for key in SETTING_KEYS {
            let value = match *key {
                "mppi.interpolation" => "cubic",
                "plan.dt" => "0.01",
                "mppi.regrasp_after" => "10",
                k if k.starts_with("mppi.regrasp") => "0.05",
                k if k.starts_with("reward.w_") || k == "mppi.control_cost" => "0.5",
                k if k.contains("sigma")
                    || k.contains("temperature")
                    || k.contains("factor")
                    || k.contains("margin")
                    || k.contains("cap")
                    || k.contains("lead")
                    || k.contains("tail")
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
