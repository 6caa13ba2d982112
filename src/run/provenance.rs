//! A run's provenance: which evaluator it was made on (and by which binary), and whether that is today's.
//!
//! A score means something only on the evaluator that produced it: the hand the search starts from, the reward
//! weights and task numbers, and the controller and planning-model defaults that no run config names. A run
//! records them (store meta `evaluators`, one entry per binary that worked on it) with a fingerprint of those
//! settings and the git commit the binary was built from. The report compares the record with what this dexco
//! would use for the same named evaluator and flags the run as stale when they differ, so that a committed result
//! made before a default changed does not speak for the current dexco.

use super::config::CodesignConfig;
use crate::settings::{Preset, Settings};
use crate::store::{Store, StoreError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The store's meta key of a run's evaluator records.
pub const META_KEY: &str = "evaluators";

/// What the commit of a binary built from a checkout with uncommitted changes (to its sources, hands or
/// manifest) ends with.
const DIRTY: &str = "-dirty";

/// A commit's first 12 hex digits, with its `-dirty` mark kept.
fn short_commit(c: &str) -> String {
    match c.strip_suffix(DIRTY) {
        Some(clean) => clean.chars().take(12).collect::<String>() + DIRTY,
        None => c.chars().take(12).collect(),
    }
}

/// The git commit this binary was built from, `-dirty` when the checkout had uncommitted changes to what it
/// builds (`None` when it was built outside a git checkout).
pub fn build_commit() -> Option<&'static str> {
    option_env!("DEXCO_GIT_COMMIT").filter(|c| !c.is_empty())
}

/// The evaluator settings that decide results, with their fingerprint and the binary's commit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluatorRecord {
    /// The named evaluator (`default` or `paper`).
    pub evaluator: String,
    /// FNV-1a (hex) of the part of `settings` that decides a run's results (all but DIAL-MPC's defaults) as JSON: equal
    /// fingerprints, equal evaluators.
    pub fingerprint: String,
    /// `hand` (every design parameter of the starting hand), `reward` (the reward weights and task numbers),
    /// `defaults` (the controller, episode and planning-model settings that a run's config leaves to dexco).
    pub settings: serde_json::Value,
    /// The git commit of the binary that wrote the record, when it was known at build time.
    #[serde(default)]
    pub commit: Option<String>,
}

impl EvaluatorRecord {
    fn new(evaluator: Preset, reward: &crate::task::TaskConfig) -> EvaluatorRecord {
        let mut defaults = serde_json::to_value(Settings::default()).unwrap_or_default();
        if let Some(m) = defaults.as_object_mut() {
            // Rollout threads do not change results; the reward is recorded on its own.
            m.remove("threads");
            m.remove("reward");
        }
        let settings = serde_json::json!({
            "hand": evaluator.hand().to_map(),
            "reward": reward,
            "defaults": defaults,
        });
        EvaluatorRecord {
            evaluator: evaluator.name().into(),
            fingerprint: fingerprint(&deciding(&settings)),
            settings,
            commit: build_commit().map(String::from),
        }
    }

    /// The evaluator a run of `cfg` is made on by this binary: its named evaluator's hand, the run's reward and
    /// this dexco's controller and planning defaults.
    pub fn of_run(cfg: &CodesignConfig) -> EvaluatorRecord {
        EvaluatorRecord::new(cfg.evaluator, &cfg.reward)
    }

    /// Today's evaluator of that name, as this dexco defines it.
    pub fn today(evaluator: Preset) -> EvaluatorRecord {
        EvaluatorRecord::new(evaluator, &evaluator.settings().reward)
    }

    /// The fingerprint of this record's deciding settings, computed now: a record written by an older dexco
    /// stored a fingerprint over all of its settings, DIAL-MPC's defaults included.
    pub fn deciding_fingerprint(&self) -> String {
        fingerprint(&deciding(&self.settings))
    }

    /// Every deciding setting in which `self` differs from `other`, as `key: this → other` (keys flattened
    /// with dots; a key only one side has shows `—` on the other).
    pub fn differences(&self, other: &EvaluatorRecord) -> Vec<String> {
        let (mut a, mut b) = (BTreeMap::new(), BTreeMap::new());
        flatten("", &deciding(&self.settings), &mut a);
        flatten("", &deciding(&other.settings), &mut b);
        let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
        keys.into_iter()
            .filter(|k| a.get(*k) != b.get(*k))
            .map(|k| {
                let show = |m: &BTreeMap<String, String>| m.get(k).cloned().unwrap_or("—".into());
                format!("{k}: {} → {}", show(&a), show(&b))
            })
            .collect()
    }
}

/// The settings of a record that decide a co-design run's results: all of them but DIAL-MPC's defaults
/// (`defaults.dial`). No run reads those: stage 3 runs DIAL-MPC on the settings its config pins (`stage3.dial`),
/// and a run whose pinned DIAL-MPC settings change is another config, refused or rerun
/// (`--redo-dial-check`). So a new DIAL-MPC default leaves the MPPI stages of earlier runs current.
fn deciding(settings: &serde_json::Value) -> serde_json::Value {
    let mut s = settings.clone();
    if let Some(d) = s.get_mut("defaults").and_then(|d| d.as_object_mut()) {
        d.remove("dial");
    }
    s
}

/// FNV-1a (hex) of a JSON value's text (serde_json orders object keys, so equal settings give equal text).
fn fingerprint(v: &serde_json::Value) -> String {
    format!("{:016x}", super::results::fxhash(&v.to_string()))
}

fn flatten(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// The evaluator records a run holds, oldest first: none for a run written before dexco recorded them, an
/// error naming [`META_KEY`] when they are stored but do not read (a run whose evaluator cannot be shown is
/// not taken for one that records none).
pub fn recorded(store: &Store) -> Result<Vec<EvaluatorRecord>, StoreError> {
    Ok(store.meta_as(META_KEY)?.unwrap_or_default())
}

/// Adds this binary's record of the evaluator of `cfg` to the run, unless the last record is the same
/// (fingerprint and commit). Returns the record and whether it differs in settings from the run's earlier
/// records (a run resumed by a dexco whose evaluator changed).
pub fn record(store: &Store, cfg: &CodesignConfig) -> Result<(EvaluatorRecord, bool), StoreError> {
    let now = EvaluatorRecord::of_run(cfg);
    let mut all = recorded(store)?;
    let changed = all
        .iter()
        .any(|r| r.deciding_fingerprint() != now.fingerprint);
    if all.last() != Some(&now) {
        all.push(now.clone());
        store.set_meta(
            META_KEY,
            &serde_json::to_value(&all).unwrap_or(serde_json::Value::Null),
        )?;
    }
    Ok((now, changed))
}

/// Whether a run's evaluator is today's.
#[derive(Debug, Clone, PartialEq)]
pub enum Freshness {
    /// Every record matches today's evaluator of the run's name.
    Current { fingerprint: String },
    /// The run records no evaluator (made before dexco recorded one): it cannot be shown to be today's.
    /// `differences` are those its stored config already shows (its reward against today's).
    Unrecorded { differences: Vec<String> },
    /// A record differs from today's evaluator in `differences`.
    Stale {
        fingerprint: String,
        differences: Vec<String>,
    },
}

impl Freshness {
    /// Whether the run's results may not speak for today's dexco.
    pub fn is_stale(&self) -> bool {
        !matches!(self, Freshness::Current { .. })
    }

    /// One line for the summary, the page and the terminal.
    pub fn line(&self, evaluator: &str) -> String {
        let shown = |d: &[String]| {
            const SHOWN: usize = 6;
            let mut s = d.iter().take(SHOWN).cloned().collect::<Vec<_>>().join("; ");
            if d.len() > SHOWN {
                s.push_str(&format!("; and {} more", d.len() - SHOWN));
            }
            s
        };
        match self {
            Freshness::Current { fingerprint } => {
                format!("Evaluator: today's `{evaluator}` evaluator (fingerprint {fingerprint}).")
            }
            Freshness::Unrecorded { differences } if differences.is_empty() => format!(
                "STALE: this run records no evaluator (it was made before dexco recorded one), so its results cannot be shown to be those of today's `{evaluator}` evaluator."
            ),
            Freshness::Unrecorded { differences } => format!(
                "STALE: this run was made on an older `{evaluator}` evaluator (it records none; its config differs from today's in {}); its results do not speak for today's dexco.",
                shown(differences)
            ),
            Freshness::Stale {
                fingerprint,
                differences,
            } => format!(
                "STALE: this run was made on evaluator {fingerprint}, not today's `{evaluator}` evaluator (run → today: {}); its results do not speak for today's dexco.",
                shown(differences)
            ),
        }
    }
}

/// A run's evaluator as its store shows it, against today's.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// The run's named evaluator.
    pub evaluator: Preset,
    pub freshness: Freshness,
    /// The git commits of the binaries that worked on the run (as recorded; unknown ones left out).
    pub commits: Vec<String>,
    /// What draws this report: this binary's commit (short; none when built outside a git checkout) and its
    /// evaluator of the run's name, by fingerprint.
    pub reported_by: (Option<String>, String),
}

impl Provenance {
    /// Whether the run's results may not speak for today's dexco.
    pub fn is_stale(&self) -> bool {
        self.freshness.is_stale()
    }

    /// One line for the summary, the page and the terminal.
    pub fn line(&self) -> String {
        let mut line = self.freshness.line(self.evaluator.name());
        if !self.commits.is_empty() {
            line.push_str(&format!(" Made by dexco {}.", self.commits.join(", ")));
        }
        let (commit, fingerprint) = &self.reported_by;
        line.push_str(&format!(
            " This report was drawn by dexco {} (its `{}` evaluator: fingerprint {fingerprint}).",
            commit.as_deref().unwrap_or("of an unknown commit"),
            self.evaluator.name()
        ));
        line
    }
}

/// Whether the run pinned with config `cfg`, whose evaluator records ([`recorded`]) are `records`, was made on
/// today's evaluator of its name.
pub fn provenance(records: &[EvaluatorRecord], cfg: &CodesignConfig) -> Provenance {
    let evaluator = cfg.evaluator;
    let today = EvaluatorRecord::today(evaluator);
    let reported_by = (build_commit().map(short_commit), today.fingerprint.clone());
    let freshness = if records.is_empty() {
        // What the config shows: the reward it pinned against today's.
        let differences = EvaluatorRecord::of_run(cfg)
            .differences(&today)
            .into_iter()
            .filter(|d| d.starts_with("reward."))
            .collect();
        Freshness::Unrecorded { differences }
    } else {
        match records
            .iter()
            .find(|r| r.deciding_fingerprint() != today.fingerprint)
        {
            Some(r) => Freshness::Stale {
                fingerprint: r.deciding_fingerprint(),
                differences: r.differences(&today),
            },
            None => Freshness::Current {
                fingerprint: today.fingerprint,
            },
        }
    };
    let mut commits: Vec<String> = Vec::new();
    for c in records.iter().filter_map(|r| r.commit.as_ref()) {
        let short = short_commit(c);
        if !commits.contains(&short) {
            commits.push(short);
        }
    }
    Provenance {
        evaluator,
        freshness,
        commits,
        reported_by,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The report's short commit keeps the mark of a build from uncommitted changes.
    #[test]
    fn a_dirty_builds_short_commit_says_so() {
        let c = "6b00e605e88632ec30099856be8167c022f7a0c7";
        assert_eq!(short_commit(c), "6b00e605e886");
        assert_eq!(short_commit(&format!("{c}-dirty")), "6b00e605e886-dirty");
    }

    fn quick() -> CodesignConfig {
        CodesignConfig::preset("quick").unwrap()
    }

    #[test]
    fn the_fingerprint_follows_the_settings_that_decide_results() {
        let a = EvaluatorRecord::of_run(&quick());
        assert_eq!(a, EvaluatorRecord::today(Preset::Default));
        assert_eq!(a.fingerprint.len(), 16);
        let mut cfg = quick();
        cfg.reward.w_center = 100.0;
        let b = EvaluatorRecord::of_run(&cfg);
        assert_ne!(a.fingerprint, b.fingerprint);
        assert_eq!(b.differences(&a), ["reward.w_center: 100.0 → 100000.0"]);
        // Threads do not decide results.
        let mut cfg = quick();
        cfg.threads = crate::run::config::Count::of(1);
        assert_eq!(EvaluatorRecord::of_run(&cfg).fingerprint, a.fingerprint);
        // The paper's evaluator is another evaluator.
        let paper = EvaluatorRecord::today(Preset::Paper);
        assert_ne!(paper.fingerprint, a.fingerprint);
        assert!(paper.differences(&a).iter().any(|d| d.starts_with("hand.")));
    }

    #[test]
    fn a_run_on_an_older_evaluator_is_stale_and_todays_is_current() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let cfg = quick();
        store.pin_config(&cfg.pinned_toml()).unwrap();
        // No record yet: stale, with no config difference to name.
        let f = provenance(&recorded(&store).unwrap(), &cfg);
        assert_eq!(
            f.freshness,
            Freshness::Unrecorded {
                differences: vec![]
            }
        );
        assert!(f.is_stale() && f.line().starts_with("STALE"));
        let (rec, changed) = record(&store, &cfg).unwrap();
        assert!(!changed);
        let f = provenance(&recorded(&store).unwrap(), &cfg);
        assert!(!f.is_stale(), "{f:?}");
        assert!(f.line().contains(&rec.fingerprint));
        // Recording again with the same binary adds nothing.
        record(&store, &cfg).unwrap();
        assert_eq!(recorded(&store).unwrap().len(), 1);
        // A record of another evaluator (as an older dexco wrote it) makes the run stale, naming the keys.
        let mut old = rec.clone();
        old.settings["defaults"]["plan"]["dt"] = serde_json::json!(0.005);
        old.fingerprint = old.deciding_fingerprint();
        store
            .set_meta(META_KEY, &serde_json::to_value([&old, &rec]).unwrap())
            .unwrap();
        let f = provenance(&recorded(&store).unwrap(), &cfg);
        assert!(f.is_stale());
        let line = f.line();
        assert!(line.contains("defaults.plan.dt: 0.005 → 0.01"), "{line}");
        // Resuming on the current binary says the evaluator changed during the run.
        let (_, changed) = record(&store, &cfg).unwrap();
        assert!(changed);
    }

    #[test]
    fn another_dial_default_leaves_a_run_current() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let cfg = quick();
        store.pin_config(&cfg.pinned_toml()).unwrap();
        // A record as a dexco with another DIAL-MPC default wrote it, its fingerprint over all its settings.
        let mut old = EvaluatorRecord::of_run(&cfg);
        old.settings["defaults"]["dial"]["samples"] = serde_json::json!(2048);
        old.fingerprint = fingerprint(&old.settings);
        store
            .set_meta(META_KEY, &serde_json::to_value([&old]).unwrap())
            .unwrap();
        let f = provenance(&recorded(&store).unwrap(), &cfg);
        assert!(!f.is_stale(), "{f:?}");
        assert!(old.differences(&EvaluatorRecord::of_run(&cfg)).is_empty());
        let (_, changed) = record(&store, &cfg).unwrap();
        assert!(!changed);
        // Any other default still makes it stale.
        old.settings["defaults"]["mppi"]["samples"] = serde_json::json!(7);
        store
            .set_meta(META_KEY, &serde_json::to_value([&old]).unwrap())
            .unwrap();
        assert!(provenance(&recorded(&store).unwrap(), &cfg).is_stale());
    }

    #[test]
    fn an_unrecorded_run_names_its_configs_differences_from_today() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let mut cfg = quick();
        (cfg.reward.w_center, cfg.reward.omega_target) = (100.0, [0.0, 0.0, 0.5]);
        store.pin_config(&cfg.pinned_toml()).unwrap();
        let line = provenance(&recorded(&store).unwrap(), &cfg).line();
        assert!(
            line.contains("reward.w_center: 100.0 → 100000.0")
                && line.contains("reward.omega_target"),
            "{line}"
        );
        // The line names what drew the report: this binary's commit and today's evaluator.
        let today = EvaluatorRecord::today(Preset::Default).fingerprint;
        assert!(
            line.contains(&format!(
                "This report was drawn by dexco {} (its `default` evaluator: fingerprint {today}).",
                build_commit().map_or("of an unknown commit".into(), short_commit)
            )),
            "{line}"
        );
    }
}
