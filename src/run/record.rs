//! A run read once: its config (parsed with this dexco's type, its version checked), its hand, its evaluator
//! records, its rows typed per search with their dimensions, the stage results the pipeline stored with it,
//! stage 3's tests and the chosen design under one rule. The report (`summary.md`, `index.html`, the figures,
//! the rendered media), `dexco compare` and Python's `open_run` all read a run through [`RunRecord`], so that
//! they cannot disagree on what the run is; a run that cannot be read is a [`RecordError`] naming the run and
//! what is wrong, never a default.

use super::hand_file::{RunHandError, run_hand};
use super::provenance::{EvaluatorRecord, Provenance, provenance, recorded};
use super::{
    Choice, CodesignConfig, ParamResult, RunRows, Stage3Test, stage1_results, stage3_missing,
    stage3_tests,
};
use crate::design::Design;
use crate::hands::HandSpec;
use crate::protocol::{CandidateSource, KnownHand};
use crate::store::{Store, StoreError};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The version of the config type ([`CodesignConfig`]) this dexco writes and reads. It is stored with the
/// pinned config (meta [`CONFIG_VERSION_KEY`]) and raised whenever a config written before no longer reads, so
/// that a run written by another dexco is refused by name rather than misread.
pub const CONFIG_VERSION: u32 = 1;

/// The meta key of the pinned config's version (absent in runs pinned before it was stored).
pub const CONFIG_VERSION_KEY: &str = "config_version";

/// The meta key of stage 1's results as the pipeline decided by them.
pub const STAGE1_KEY: &str = "stage1_results";

/// The meta key of the race's record: its candidates and the chosen design.
pub const CHOICE_KEY: &str = "choice";

/// Stores this dexco's config version beside a config it has just pinned.
pub fn pin_config_version(store: &Store) -> Result<(), StoreError> {
    store.set_meta(CONFIG_VERSION_KEY, &serde_json::json!(CONFIG_VERSION))
}

/// Why a run cannot be read: one line naming the run directory and the key or part that is wrong.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The store holds no config: no codesign run was started there.
    #[error("{run}: the run store has no config (no codesign run was started here)")]
    NoConfig { run: String },
    /// The config was pinned by a dexco of another config version.
    #[error("{run}: config version {found}, this dexco reads version {CONFIG_VERSION}; {advice}")]
    ConfigVersion {
        run: String,
        found: String,
        advice: &'static str,
    },
    /// The stored config does not parse with this dexco's config type.
    #[error(
        "{run}: the run's stored config does not parse with this dexco version ({problem}); read the run with the dexco that wrote it"
    )]
    Config { run: String, problem: String },
    /// A stored stage result (meta `key`) that this dexco cannot read.
    #[error("{run}: the stored `{key}` cannot be read ({problem})")]
    Meta {
        run: String,
        key: &'static str,
        problem: String,
    },
    /// The run's hand file cannot be loaded.
    #[error("{run}: the run's hand: {source}")]
    Hand { run: String, source: RunHandError },
    /// The stored choice names a design that is not one of the run's hand.
    #[error("{run}: the stored `choice` names a design this hand cannot take ({source})")]
    Chosen {
        run: String,
        source: crate::design::DesignError,
    },
}

impl RecordError {
    /// Whether the run (the user's input) is what is wrong, rather than the store's back end.
    pub fn is_input(&self) -> bool {
        match self {
            RecordError::Store(s) => s.is_input(),
            _ => true,
        }
    }
}

/// A codesign run as its store holds it, read once ([`RunRecord::open`]). It holds everything its readers use,
/// so none of them goes back to the store: what they show is what was read here.
pub struct RunRecord {
    dir: PathBuf,
    config: CodesignConfig,
    config_text: String,
    hand: Arc<HandSpec>,
    hand_line: String,
    evaluators: Vec<EvaluatorRecord>,
    provenance: Provenance,
    rows: RunRows,
    finished: bool,
    baseline: Design,
    stage1: Vec<ParamResult>,
    choice: Option<Choice>,
    chosen: Option<Design>,
    stage3: Vec<Stage3Test>,
    stage3_missing: Option<String>,
}

impl RunRecord {
    /// Reads the run in `dir` whose store is `store`: an error naming what is wrong when its config, its hand
    /// entries or hand, its evaluator records, a row or a search's dimensions, its stored stage-1 results or its
    /// stored choice cannot be read.
    pub fn open(dir: &Path, store: &Store) -> Result<RunRecord, RecordError> {
        let run = dir.display().to_string();
        let config_text = store
            .config()?
            .ok_or_else(|| RecordError::NoConfig { run: run.clone() })?;
        let version = store.meta_text(CONFIG_VERSION_KEY)?;
        let config = config_of(&run, &config_text, version.as_deref())?;
        let hand_line = super::hand_file::line(store).map_err(|source| RecordError::Hand {
            run: run.clone(),
            source,
        })?;
        let hand = run_hand(store, (config.hand.as_deref(), config.hand_map.as_deref())).map_err(
            |source| RecordError::Hand {
                run: run.clone(),
                source,
            },
        )?;
        let evaluators = recorded(store)?;
        let provenance = provenance(&evaluators, &config);
        let rows = RunRows::read(store)?;
        let finished = store.finished()?;
        let meta = |key: &'static str| -> Result<Option<serde_json::Value>, RecordError> {
            store
                .meta_text(key)?
                .map(|t| {
                    serde_json::from_str(&t).map_err(|e| RecordError::Meta {
                        run: run.clone(),
                        key,
                        problem: e.to_string(),
                    })
                })
                .transpose()
        };
        // The results the pipeline decided by; a run stopped in stage 1 has none yet, and its progress is what
        // the rows add up to so far.
        let stage1: Vec<ParamResult> = match meta(STAGE1_KEY)? {
            Some(v) => typed(&run, STAGE1_KEY, v)?,
            None => stage1_results(&rows, &config.stage1.params, config.delta, config.objective),
        };
        let choice: Option<Choice> = meta(CHOICE_KEY)?
            .map(|v| typed(&run, CHOICE_KEY, v))
            .transpose()?;
        if let Some(c) = &choice {
            let n = c.candidates.len();
            if let Some((what, k)) = [("chosen", c.chosen), ("search_best", c.search_best)]
                .into_iter()
                .find_map(|(what, k)| k.filter(|&k| k >= n).map(|k| (what, k)))
            {
                return Err(RecordError::Meta {
                    run,
                    key: CHOICE_KEY,
                    problem: format!("`{what}` is candidate {k} of {n}"),
                });
            }
        }
        let baseline = config
            .evaluator
            .hand()
            .onto(&hand.baseline())
            .map_err(|source| RecordError::Chosen {
                run: run.clone(),
                source,
            })?;
        let chosen = match &choice {
            None => None,
            Some(c) => {
                let mut d = hand.baseline();
                d.apply_assignments(&c.best)
                    .map_err(|source| RecordError::Chosen {
                        run: run.clone(),
                        source,
                    })?;
                Some(d)
            }
        };
        let stage3 = stage3_tests(&rows);
        let stage3_missing = stage3_missing(&rows, choice.as_ref());
        Ok(RunRecord {
            dir: dir.to_path_buf(),
            config,
            config_text,
            hand,
            hand_line,
            evaluators,
            provenance,
            rows,
            finished,
            baseline,
            stage1,
            choice,
            chosen,
            stage3,
            stage3_missing,
        })
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The run's config, as pinned in its store.
    pub fn config(&self) -> &CodesignConfig {
        &self.config
    }

    /// The pinned config's text, as stored.
    pub fn config_text(&self) -> &str {
        &self.config_text
    }

    /// The run's hand.
    pub fn hand(&self) -> &Arc<HandSpec> {
        &self.hand
    }

    /// The run's hand in one line: the file and hash its store recorded, or the built-in hand.
    pub fn hand_line(&self) -> &str {
        &self.hand_line
    }

    /// The evaluator records the run holds, oldest first (none for a run made before dexco recorded them).
    pub fn evaluators(&self) -> &[EvaluatorRecord] {
        &self.evaluators
    }

    /// The run's evaluator against today's.
    pub fn provenance(&self) -> &Provenance {
        &self.provenance
    }

    /// Every stored row, typed, per search.
    pub fn rows(&self) -> &RunRows {
        &self.rows
    }

    /// Whether the run was finished when it was read (a stopped or running one is not).
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// The design the run started from: its evaluator's hand on the run's hand.
    pub fn baseline(&self) -> &Design {
        &self.baseline
    }

    /// Stage 1's result for each parameter: those the pipeline stored when it decided which were active, else
    /// (a run stopped in stage 1) what the rows stored so far add up to.
    pub fn stage1(&self) -> &[ParamResult] {
        &self.stage1
    }

    /// The race's record, once it has run.
    pub fn choice(&self) -> Option<&Choice> {
        self.choice.as_ref()
    }

    /// The chosen design (`best_design.toml`): the race's final incumbent on the run's hand; `None` for a run
    /// stopped before the race, which has chosen nothing yet.
    pub fn chosen(&self) -> Option<&Design> {
        self.chosen.as_ref()
    }

    /// Whether the race chose the paper's published hand.
    pub fn chosen_is_paper(&self) -> bool {
        self.choice.as_ref().is_some_and(|c| {
            c.chosen.is_some_and(|k| {
                c.candidates
                    .get(k)
                    .is_some_and(|c| c.source == CandidateSource::Known(KnownHand::Paper))
            })
        })
    }

    /// Stage 3's paired tests on the held-out pairs.
    pub fn stage3(&self) -> &[Stage3Test] {
        &self.stage3
    }

    /// What stage 3 lacks that this dexco runs ([`stage3_missing`]).
    pub fn stage3_missing(&self) -> Option<&str> {
        self.stage3_missing.as_deref()
    }
}

/// Stored document `key` of the run as this dexco's type for it.
fn typed<T: serde::de::DeserializeOwned>(
    run: &str,
    key: &'static str,
    v: serde_json::Value,
) -> Result<T, RecordError> {
    serde_json::from_value(v).map_err(|e| RecordError::Meta {
        run: run.into(),
        key,
        problem: e.to_string(),
    })
}

/// The config pinned as `text` with version `version` (as stored; `None` before versions were stored), read with
/// this dexco's type.
fn config_of(run: &str, text: &str, version: Option<&str>) -> Result<CodesignConfig, RecordError> {
    if let Some(v) = version {
        let found: Option<u32> = v.trim().parse().ok();
        match found {
            Some(CONFIG_VERSION) => {}
            Some(n) if n > CONFIG_VERSION => {
                return Err(RecordError::ConfigVersion {
                    run: run.into(),
                    found: format!("{n} (a newer dexco wrote it)"),
                    advice: "read the run with that dexco",
                });
            }
            Some(n) => {
                return Err(RecordError::ConfigVersion {
                    run: run.into(),
                    found: format!("{n} (an older dexco wrote it)"),
                    advice: "read the run with the dexco that wrote it",
                });
            }
            None => {
                return Err(RecordError::Meta {
                    run: run.into(),
                    key: CONFIG_VERSION_KEY,
                    problem: format!("{v:?} is not a version number"),
                });
            }
        }
    }
    toml::from_str(text).map_err(|e: toml::de::Error| RecordError::Config {
        run: run.into(),
        problem: e.message().trim().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text() -> String {
        CodesignConfig::preset("quick").unwrap().pinned_toml()
    }

    #[test]
    fn a_config_of_this_version_or_of_none_reads() {
        let v = CONFIG_VERSION.to_string();
        assert!(config_of("r", &text(), Some(&v)).is_ok());
        assert!(config_of("r", &text(), None).is_ok());
    }

    #[test]
    fn a_config_of_another_version_is_refused_naming_the_run_and_both_versions() {
        let newer = (CONFIG_VERSION + 1).to_string();
        let e = config_of("runs/a", &text(), Some(&newer))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("runs/a: config version"), "{e}");
        assert!(e.contains("a newer dexco wrote it"), "{e}");
        assert!(
            e.contains(&format!("this dexco reads version {CONFIG_VERSION}")),
            "{e}"
        );
        let e = config_of("runs/a", &text(), Some("0"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("an older dexco wrote it"), "{e}");
        let e = config_of("runs/a", &text(), Some("\"x\""))
            .unwrap_err()
            .to_string();
        assert!(e.contains("config_version"), "{e}");
    }

    #[test]
    fn a_config_with_a_key_this_dexco_does_not_know_is_refused_naming_it() {
        let e = config_of("runs/a", &format!("warp = 9\n{}", text()), None)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("runs/a: the run's stored config"), "{e}");
        assert!(e.contains("warp"), "{e}");
    }
}
