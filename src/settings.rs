//! Run settings: controllers, episode, task and threads, with `--set key=value` parsed once into types.

use crate::control::dial::DialConfig;
use crate::control::mppi::MppiConfig;
use crate::metrics::EpisodeConfig;
use crate::rollout::PlanConfig;
use crate::task::TaskConfig;
use serde::{Deserialize, Serialize};

/// Which controller drives the episode.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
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
    /// The preset's settings with the `KEY=VALUE` assignments `set` over them (a `--set` command line), checked
    /// as a whole: the first assignment or check that fails, naming its key.
    pub fn settings_with(self, set: &[String]) -> Result<Settings, SettingError> {
        let base = self.settings();
        let mut settings = base.clone();
        for s in set {
            settings.set(s)?;
        }
        settings.check()?;
        for spec in SETTINGS {
            let value = spec.get(&settings);
            if value != spec.get(&base) {
                tracing::debug!(
                    "setting {} = {value} (the {} preset's is {})",
                    spec.key,
                    self.name(),
                    spec.get(&base)
                );
            }
        }
        Ok(settings)
    }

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

/// Where a setting lives in [`Settings`], by its type: what `--set` parses the text as and what the range checks.
enum Field<'a> {
    /// A whole number.
    Count(&'a mut usize),
    /// A real number.
    Real(&'a mut f64),
    /// The planning time step: a real that must also split the control period into whole physics steps.
    PlanDt(&'a mut f64),
    /// The target angular velocity: `--set` gives its z component (x and y become 0); every component is checked.
    Yaw(&'a mut [f64; 3]),
    /// A knot interpolation, by name.
    Interpolation(&'a mut crate::control::spline::Interpolation),
}

/// One setting: its `--set` key, accepted range, where it lives and its help. [`SETTINGS`] lists them all, and
/// everything about settings (the keys `--set` knows, its parsing and range check, the range checks of a loaded
/// settings or codesign config, the help of `evaluate`) is derived from that table.
pub struct SettingSpec {
    /// The `--set` key: `group.field` (`mppi.samples`), or the field alone (`threads`).
    pub key: &'static str,
    /// The closed range of accepted values (integers and reals alike; NaN never in range); `None` for a name.
    pub range: Option<(f64, f64)>,
    /// What the setting means, for `evaluate --help`.
    pub help: &'static str,
    field: for<'a> fn(&'a mut Settings) -> Field<'a>,
}

const fn count(
    key: &'static str,
    lo: usize,
    hi: usize,
    help: &'static str,
    field: for<'a> fn(&'a mut Settings) -> Field<'a>,
) -> SettingSpec {
    SettingSpec {
        key,
        range: Some((lo as f64, hi as f64)),
        help,
        field,
    }
}

const fn real(
    key: &'static str,
    lo: f64,
    hi: f64,
    help: &'static str,
    field: for<'a> fn(&'a mut Settings) -> Field<'a>,
) -> SettingSpec {
    SettingSpec {
        key,
        range: Some((lo, hi)),
        help,
        field,
    }
}

/// The range of every reward weight.
const WEIGHT: (f64, f64) = (-1e6, 1e6);

/// Every setting `--set` accepts, in the order help lists them.
pub static SETTINGS: &[SettingSpec] = &[
    count(
        "mppi.samples",
        1,
        100_000,
        "K: sampled sequences per iteration",
        |s| Field::Count(&mut s.mppi.samples),
    ),
    count("mppi.horizon", 1, 2000, "H: horizon, control steps", |s| {
        Field::Count(&mut s.mppi.horizon)
    }),
    count(
        "mppi.iterations",
        1,
        100,
        "N: iterations per control step",
        |s| Field::Count(&mut s.mppi.iterations),
    ),
    real(
        "mppi.sigma",
        1e-6,
        2.0,
        "noise std as a fraction of each joint's range",
        |s| Field::Real(&mut s.mppi.sigma),
    ),
    real(
        "mppi.temperature",
        1e-6,
        1e6,
        "λ as a multiple of the cost std",
        |s| Field::Real(&mut s.mppi.temperature),
    ),
    count(
        "mppi.knots",
        0,
        2000,
        "knots over the horizon (0 = per step)",
        |s| Field::Count(&mut s.mppi.knots),
    ),
    SettingSpec {
        key: "mppi.interpolation",
        range: None,
        help: "zero|linear|cubic|quadratic, between knots",
        field: |s| Field::Interpolation(&mut s.mppi.interpolation),
    },
    real(
        "mppi.control_cost",
        0.0,
        1e6,
        "R: weight of the control cost",
        |s| Field::Real(&mut s.mppi.control_cost),
    ),
    real(
        "mppi.home_tail",
        0.0,
        1.0,
        "the plan's end pulled toward the home grasp",
        |s| Field::Real(&mut s.mppi.home_tail),
    ),
    real(
        "mppi.regrasp_gap",
        0.0,
        0.1,
        "m, 0 = off: re-grasp the object where it lies once the fingertips' mean distance to it has stayed \
         above this for mppi.regrasp_after control steps",
        |s| Field::Real(&mut s.mppi.regrasp_gap),
    ),
    count(
        "mppi.regrasp_after",
        1,
        100_000,
        "control steps beyond the gap before a re-grasp",
        |s| Field::Count(&mut s.mppi.regrasp_after),
    ),
    real(
        "mppi.regrasp_lift",
        0.0,
        1.0,
        "how far the fingers lift toward the open posture on the way",
        |s| Field::Real(&mut s.mppi.regrasp_lift),
    ),
    real(
        "mppi.regrasp_far_side",
        0.0,
        0.1,
        "m, the new grasp's preference for contacts away from the palm centre",
        |s| Field::Real(&mut s.mppi.regrasp_far_side),
    ),
    count(
        "dial.samples",
        1,
        1_000_000,
        "DIAL-MPC Nsample: sampled plans per iteration",
        |s| Field::Count(&mut s.dial.samples),
    ),
    count(
        "dial.horizon",
        1,
        2000,
        "Hsample: horizon, control steps",
        |s| Field::Count(&mut s.dial.horizon),
    ),
    count(
        "dial.nodes",
        1,
        2000,
        "Hnode: the plan has Hnode+1 nodes",
        |s| Field::Count(&mut s.dial.nodes),
    ),
    count(
        "dial.iterations",
        1,
        1000,
        "Ndiffuse: annealing iterations per control step",
        |s| Field::Count(&mut s.dial.iterations),
    ),
    count(
        "dial.iterations_init",
        1,
        1000,
        "Ndiffuse at the first control step",
        |s| Field::Count(&mut s.dial.iterations_init),
    ),
    real(
        "dial.temperature",
        1e-6,
        1e6,
        "softmax temperature of the normalised rewards",
        |s| Field::Real(&mut s.dial.temperature),
    ),
    real(
        "dial.horizon_factor",
        1e-6,
        10.0,
        "node j's noise scaled by this^(Hnode−j)",
        |s| Field::Real(&mut s.dial.horizon_factor),
    ),
    real(
        "dial.trajectory_factor",
        1e-6,
        10.0,
        "noise shrinks by this factor per iteration",
        |s| Field::Real(&mut s.dial.trajectory_factor),
    ),
    real(
        "dial.sigma",
        1e-6,
        10.0,
        "noise scale in normalised control units",
        |s| Field::Real(&mut s.dial.sigma),
    ),
    count(
        "episode.steps",
        1,
        1_000_000,
        "episode length, control steps of 0.02 s",
        |s| Field::Count(&mut s.episode.steps),
    ),
    SettingSpec {
        key: "plan.dt",
        range: Some((0.0005, crate::rollout::CONTROL_DT)),
        help: "s, the planning model's time step (must divide the control period)",
        field: |s| Field::PlanDt(&mut s.plan.dt),
    },
    count(
        "plan.iterations",
        1,
        1000,
        "the planning model's solver iterations",
        |s| Field::Count(&mut s.plan.iterations),
    ),
    count(
        "plan.ls_iterations",
        1,
        1000,
        "the planning model's line-search iterations",
        |s| Field::Count(&mut s.plan.ls_iterations),
    ),
    count("threads", 1, 256, "rollout worker threads", |s| {
        Field::Count(&mut s.threads)
    }),
    real(
        "reward.w_center",
        WEIGHT.0,
        WEIGHT.1,
        "weight of eq. 1's centre term",
        |s| Field::Real(&mut s.reward.w_center),
    ),
    real(
        "reward.w_ang",
        WEIGHT.0,
        WEIGHT.1,
        "weight of eq. 1's angular-velocity term",
        |s| Field::Real(&mut s.reward.w_ang),
    ),
    real(
        "reward.w_force",
        WEIGHT.0,
        WEIGHT.1,
        "weight of eq. 1's force term",
        |s| Field::Real(&mut s.reward.w_force),
    ),
    real(
        "reward.w_smooth",
        WEIGHT.0,
        WEIGHT.1,
        "weight of eq. 1's smoothness term",
        |s| Field::Real(&mut s.reward.w_smooth),
    ),
    real(
        "reward.w_finger",
        WEIGHT.0,
        WEIGHT.1,
        "weight of eq. 1's fingertip-distance term",
        |s| Field::Real(&mut s.reward.w_finger),
    ),
    real(
        "reward.w_contact",
        WEIGHT.0,
        WEIGHT.1,
        "weight of eq. 1's contact term",
        |s| Field::Real(&mut s.reward.w_contact),
    ),
    real(
        "reward.w_twist",
        WEIGHT.0,
        WEIGHT.1,
        "weight of eq. 1's twist term",
        |s| Field::Real(&mut s.reward.w_twist),
    ),
    real(
        "reward.w_goal",
        WEIGHT.0,
        WEIGHT.1,
        "weight of the moving yaw goal",
        |s| Field::Real(&mut s.reward.w_goal),
    ),
    real(
        "reward.w_offset",
        WEIGHT.0,
        WEIGHT.1,
        "weight of the linear centre term",
        |s| Field::Real(&mut s.reward.w_offset),
    ),
    real(
        "reward.w_slide",
        WEIGHT.0,
        WEIGHT.1,
        "weight of the object's horizontal speed",
        |s| Field::Real(&mut s.reward.w_slide),
    ),
    real(
        "reward.twist_cap",
        0.0,
        f64::INFINITY,
        "rad/s, the twist term's cap",
        |s| Field::Real(&mut s.reward.twist_cap),
    ),
    real(
        "reward.goal_max_lead",
        0.0,
        f64::INFINITY,
        "rad, the yaw goal's lead over the object",
        |s| Field::Real(&mut s.reward.goal_max_lead),
    ),
    SettingSpec {
        key: "reward.omega_target",
        range: Some((-100.0, 100.0)),
        help: "rad/s about z, the target rotation rate",
        field: |s| Field::Yaw(&mut s.reward.omega_target),
    },
    real(
        "reward.finger_margin",
        0.0,
        1.0,
        "m, fingertip distance without penalty",
        |s| Field::Real(&mut s.reward.finger_margin),
    ),
    real(
        "reward.drop_radius",
        0.01,
        10.0,
        "m, distance from the palm target that counts as a drop",
        |s| Field::Real(&mut s.reward.drop_radius),
    ),
];

impl SettingSpec {
    /// The setting by its key.
    pub fn find(key: &str) -> Option<&'static SettingSpec> {
        SETTINGS.iter().find(|s| s.key == key)
    }

    /// The group the key is in (`mppi` of `mppi.samples`; empty for `threads`) and the field's name in it.
    fn group_and_field(&self) -> (&'static str, &'static str) {
        self.key.split_once('.').unwrap_or(("", self.key))
    }

    /// The setting's value in `s`, as `--set` would write it.
    pub fn get(&self, s: &Settings) -> String {
        let mut s = s.clone();
        match (self.field)(&mut s) {
            Field::Count(n) => n.to_string(),
            Field::Real(x) | Field::PlanDt(x) => x.to_string(),
            Field::Yaw(w) => w[2].to_string(),
            Field::Interpolation(i) => i.name().to_string(),
        }
    }

    /// Parses `v` into the setting in `s`, checking its range under `key` (what the error names).
    fn parse_into(&self, s: &mut Settings, v: &str) -> Result<(), SettingError> {
        let key = self.key;
        let (lo, hi) = self.range.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        let real = || {
            let x: f64 = v
                .parse()
                .map_err(|_| err(key, format!("'{v}' is not a number")))?;
            if !(lo..=hi).contains(&x) {
                return Err(err(key, format!("{v} is out of range [{lo}, {hi}]")));
            }
            Ok(x)
        };
        match (self.field)(s) {
            Field::Count(n) => {
                let m: usize = v
                    .parse()
                    .map_err(|_| err(key, format!("'{v}' is not a whole number")))?;
                if !(lo..=hi).contains(&(m as f64)) {
                    return Err(err(key, format!("{m} is out of range [{lo}, {hi}]")));
                }
                *n = m;
            }
            Field::Real(x) => *x = real()?,
            Field::PlanDt(x) => {
                let dt = real()?;
                check_plan_dt(dt, key)?;
                *x = dt;
            }
            Field::Yaw(w) => *w = [0.0, 0.0, real()?],
            Field::Interpolation(i) => *i = v.parse().map_err(|e| err(key, format!("{e}")))?,
        }
        Ok(())
    }

    /// Checks the setting's value in `s` (a value read from a file) against its range; `at` is the name its
    /// group has where it was read (`mppi`, or `stage1.mppi` in a codesign config), which the error gives.
    fn check(&self, s: &mut Settings, at: &str) -> Result<(), SettingError> {
        let (_, field) = self.group_and_field();
        let name = || {
            if at.is_empty() {
                field.to_string()
            } else {
                format!("{at}.{field}")
            }
        };
        let Some((lo, hi)) = self.range else {
            return Ok(());
        };
        let in_range = |v: f64| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(err(&name(), format!("{v} is out of range [{lo}, {hi}]")))
            }
        };
        match (self.field)(s) {
            Field::Count(n) => in_range(*n as f64),
            Field::Real(x) => in_range(*x),
            Field::PlanDt(x) => {
                in_range(*x)?;
                check_plan_dt(*x, &name())
            }
            Field::Yaw(w) => w.iter().try_for_each(|v| in_range(*v)),
            Field::Interpolation(_) => Ok(()),
        }
    }
}

/// The keys `--set` accepts, for help and error messages.
pub fn setting_keys() -> impl Iterator<Item = &'static str> {
    SETTINGS.iter().map(|s| s.key)
}

/// `evaluate --help`'s list of settings: each key with its range, default and meaning.
pub fn settings_help() -> String {
    let defaults = Settings::default();
    let width = SETTINGS.iter().map(|s| s.key.len()).max().unwrap_or(0);
    let mut out = String::from("Settings (--set KEY=VALUE):\n");
    for s in SETTINGS {
        let range = match s.range {
            Some((lo, hi)) => format!("[{lo}, {hi}]"),
            None => "name".to_string(),
        };
        out.push_str(&format!(
            "  {:width$}  {range}, default {}: {}\n",
            s.key,
            s.get(&defaults),
            s.help
        ));
    }
    out
}

impl Settings {
    /// Applies one `key=value`.
    pub fn set(&mut self, text: &str) -> Result<(), SettingError> {
        let (key, v) = text
            .split_once('=')
            .ok_or_else(|| err(text, "expected key=value"))?;
        let (key, v) = (key.trim(), v.trim());
        let spec = SettingSpec::find(key).ok_or_else(|| {
            err(
                key,
                format!(
                    "unknown key; known keys: {}",
                    setting_keys().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
        spec.parse_into(self, v)
    }

    /// Checks every numeric setting against its range (NaN and out-of-range infinities rejected), naming the key.
    pub fn check(&self) -> Result<(), SettingError> {
        let mut s = self.clone();
        for spec in SETTINGS {
            spec.check(&mut s, spec.group_and_field().0)?;
        }
        Ok(())
    }

    /// Checks the settings of one group (`mppi`) held in `self`, naming them `at` in the error.
    fn check_group(mut self, group: &str, at: &str) -> Result<(), SettingError> {
        for spec in SETTINGS.iter().filter(|s| s.group_and_field().0 == group) {
            spec.check(&mut self, at)?;
        }
        Ok(())
    }
}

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

/// Checks MPPI settings read from a file against [`SETTINGS`]; `at` names them in the error (`stage2.mppi`).
pub fn check_mppi(m: &MppiConfig, at: &str) -> Result<(), SettingError> {
    Settings {
        mppi: m.clone(),
        ..Settings::default()
    }
    .check_group("mppi", at)
}

/// Checks DIAL-MPC settings read from a file against [`SETTINGS`].
pub fn check_dial(d: &DialConfig, at: &str) -> Result<(), SettingError> {
    Settings {
        dial: d.clone(),
        ..Settings::default()
    }
    .check_group("dial", at)
}

/// Checks reward settings read from a file against [`SETTINGS`] (every component of `omega_target`).
pub fn check_reward(r: &TaskConfig, at: &str) -> Result<(), SettingError> {
    Settings {
        reward: r.clone(),
        ..Settings::default()
    }
    .check_group("reward", at)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A value in the setting's range other than its default, as `--set` text.
    fn another_value(spec: &SettingSpec) -> String {
        let default = spec.get(&Settings::default());
        if spec.key == "mppi.interpolation" {
            return if default == "linear" {
                "zero"
            } else {
                "linear"
            }
            .into();
        }
        if spec.key == "plan.dt" {
            return if default == "0.01" { "0.005" } else { "0.01" }.into();
        }
        let (lo, hi) = spec.range.unwrap();
        let pick = if lo.to_string() == default {
            if hi.is_finite() { hi } else { lo + 1.0 }
        } else {
            lo
        };
        pick.to_string()
    }

    #[test]
    fn every_setting_can_be_set_and_read_back() {
        for spec in SETTINGS {
            let mut s = Settings::default();
            let v = another_value(spec);
            s.set(&format!("{}={v}", spec.key))
                .unwrap_or_else(|e| panic!("{}={v}: {e}", spec.key));
            assert_eq!(spec.get(&s), v, "{}", spec.key);
            assert_ne!(s, Settings::default(), "{}={v} changed nothing", spec.key);
            s.check().unwrap();
        }
    }

    #[test]
    fn an_unknown_key_names_the_known_ones() {
        let e = Settings::default()
            .set("mppi.samplez=3")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("setting 'mppi.samplez': unknown key; known keys: mppi.samples, "),
            "{e}"
        );
        assert!(setting_keys().all(|k| e.contains(k)), "{e}");
        assert!(
            Settings::default()
                .set("threads")
                .unwrap_err()
                .to_string()
                .contains("expected key=value")
        );
    }

    #[test]
    fn out_of_range_values_name_the_key_and_its_range() {
        let mut s = Settings::default();
        for (text, message) in [
            (
                "mppi.samples=0",
                "setting 'mppi.samples': 0 is out of range [1, 100000]",
            ),
            (
                "mppi.sigma=nan",
                "setting 'mppi.sigma': nan is out of range [0.000001, 2]",
            ),
            (
                "mppi.sigma=abc",
                "setting 'mppi.sigma': 'abc' is not a number",
            ),
            (
                "mppi.knots=1.5",
                "setting 'mppi.knots': '1.5' is not a whole number",
            ),
            (
                "reward.w_goal=inf",
                "setting 'reward.w_goal': inf is out of range [-1000000, 1000000]",
            ),
            (
                "plan.dt=0.03",
                "setting 'plan.dt': 0.03 is out of range [0.0005, 0.02]",
            ),
            (
                "plan.dt=0.007",
                "setting 'plan.dt': 0.007 s does not divide the control period 0.02 s into whole steps",
            ),
        ] {
            let e = s.set(text).unwrap_err().to_string();
            assert!(e.starts_with(message), "{text}: {e}");
        }
        assert_eq!(
            s,
            Settings::default(),
            "a refused value leaves the settings as they were"
        );
        // Values read from a file: the same ranges, under the name the file gives the group.
        let m = MppiConfig {
            horizon: 0,
            ..MppiConfig::default()
        };
        assert_eq!(
            check_mppi(&m, "stage1.mppi").unwrap_err().to_string(),
            "setting 'stage1.mppi.horizon': 0 is out of range [1, 2000]"
        );
        let mut r = TaskConfig::default();
        r.omega_target[0] = f64::NAN;
        assert!(
            check_reward(&r, "reward")
                .unwrap_err()
                .to_string()
                .contains("'reward.omega_target'")
        );
        let s = Settings {
            threads: 0,
            ..Default::default()
        };
        assert!(s.check().unwrap_err().to_string().contains("'threads'"));
        assert!(Settings::default().check().is_ok());
        assert!(Preset::Paper.settings().check().is_ok());
    }

    /// `--set` accepts exactly the values the checks of a loaded config accept: both ends of each range, not
    /// just outside them.
    #[test]
    fn set_and_check_accept_the_same_values() {
        for spec in SETTINGS {
            let Some((lo, hi)) = spec.range else { continue };
            let integer = matches!((spec.field)(&mut Settings::default()), Field::Count(_));
            let step = |x: f64| {
                if integer {
                    1.0
                } else {
                    1e-9f64.max(x.abs() * 1e-6)
                }
            };
            let mut probes = vec![lo, lo - step(lo), f64::NAN];
            if hi.is_finite() {
                probes.extend([hi, hi + step(hi), f64::INFINITY]);
            }
            for v in probes {
                if integer && (v < 0.0 || !v.is_finite()) {
                    continue; // not representable in the integer field
                }
                let text = if integer {
                    format!("{}={}", spec.key, v as u64)
                } else {
                    format!("{}={v}", spec.key)
                };
                let mut s = Settings::default();
                let by_set = s.set(&text).is_ok();
                assert_eq!(by_set, (lo..=hi).contains(&v), "--set {text}");
                let mut t = Settings::default();
                match (spec.field)(&mut t) {
                    Field::Count(n) => *n = v as usize,
                    Field::Real(x) | Field::PlanDt(x) => *x = v,
                    Field::Yaw(w) => *w = [0.0, 0.0, v],
                    Field::Interpolation(_) => unreachable!(),
                }
                assert_eq!(t.check().is_ok(), by_set, "check of {text}");
            }
        }
    }
}
