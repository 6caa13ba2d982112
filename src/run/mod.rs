//! A codesign run as its directory holds it: the resolved config, the stored evaluations and what they add up to.
//!
//! The report is rebuilt from this alone (`dexco report DIR`), so it does not depend on the pipeline that
//! wrote the run (the pipeline calls the report, never the other way round): [`config`] is the run's config
//! type, [`results`] what its stored rows add up to (the rules the pipeline decides by and the report shows),
//! and [`RunView`] reads the keys of `config.toml` that the HTML page shows and ignores the rest (a run written
//! by a newer pipeline with more settings still reports).

pub mod compare;
pub mod config;
pub mod hand_file;
pub mod lock;
pub mod provenance;
pub mod race;
pub mod results;

pub use crate::protocol::is_friction;
pub use config::{CodesignConfig, Objective};
pub use lock::{DirLock, LockError};
pub use results::{
    Candidate, Choice, ControllerComparison, ParamResult, Stage3Test, controller_comparisons,
    paired, ranked_by_posterior, search_best, stage1_results, stage3_missing, stage3_tests,
    training_data,
};

use crate::design::{Design, Param};
use crate::store::{Evaluation, Store};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The settings of one search stage that the report shows.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct StageView {
    pub params: Vec<String>,
    pub samples: usize,
    pub objects: Vec<String>,
    pub seeds: Vec<u64>,
    pub steps: usize,
}

/// The grid's settings.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct GridView {
    pub points: usize,
}

/// The run's config as the report reads it (keys it does not know are ignored).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct RunView {
    pub preset: String,
    pub delta: f64,
    /// What the searches maximised (older runs: rotation).
    pub objective: Objective,
    pub friction_objects: Vec<String>,
    pub stage1: StageView,
    pub stage2: StageView,
    pub grid: GridView,
    pub stage3: StageView,
    /// The whole config text, as stored.
    #[serde(skip)]
    pub text: String,
}

/// Why a run's pinned config cannot be read from its store.
#[derive(Debug, thiserror::Error)]
pub enum StoredConfigError {
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error("the run store has no config")]
    Missing,
    /// Not TOML, or not a config's (with the parser's whole message).
    #[error("the stored config: {0}")]
    Unreadable(toml::de::Error),
    /// Not TOML (with the first line of the parser's message).
    #[error("the stored config: {}", .0.message())]
    NotToml(toml::de::Error),
}

impl RunView {
    /// Reads the config pinned in the store.
    pub fn from_store(store: &Store) -> Result<RunView, StoredConfigError> {
        let text = store.config()?.ok_or(StoredConfigError::Missing)?;
        let mut view: RunView = toml::from_str(&text).map_err(StoredConfigError::Unreadable)?;
        view.text = text;
        Ok(view)
    }

    /// The stage-1 parameters the config names that this dexco knows (a run's view is read leniently).
    pub fn stage1_params(&self) -> Vec<Param> {
        self.stage1
            .params
            .iter()
            .filter_map(|p| Param::parse(p).ok())
            .collect()
    }
}

/// The stage-1 results as the pipeline stored them with the run (meta `stage1_results`, whatever rule made
/// them active when it ran), else recomputed from the rows by [`stage1_results`].
pub fn stage1_of_run(
    store: &Store,
    params: &[Param],
    delta: f64,
    objective: Objective,
) -> Result<Vec<ParamResult>, crate::store::StoreError> {
    if let Some(v) = store.meta("stage1_results")?
        && let Ok(stored) = serde_json::from_value::<Vec<ParamResult>>(v)
    {
        return Ok(stored);
    }
    stage1_results(store, params, delta, objective)
}

/// The joints and fingers of the run's hand: those its baseline rows' designs hold (a stored design holds every
/// joint and finger of its hand), else, before any baseline row is stored, the built-in hand's.
pub fn run_space(store: &Store) -> Result<crate::design::DesignSpace, crate::store::StoreError> {
    for search in [
        crate::protocol::SearchId::Stage1(crate::protocol::Stage1Of::Baseline),
        crate::protocol::SearchId::Stage2Baseline,
    ] {
        if let Some(r) = store.get(search, 0)? {
            return Ok(r.design.space());
        }
    }
    Ok(crate::design::DesignSpace::allegro())
}

/// The best design of the run: `best_design.toml` in the run directory when it is there (the pipeline's
/// choice), else the best-scoring stage-2 row, else the baseline; on the run's hand ([`run_space`]).
pub fn best_design(store: &Store, dir: &Path) -> Result<Design, crate::store::StoreError> {
    let base = Design::baseline_in(&run_space(store)?);
    let file = dir.join("best_design.toml");
    if let Ok(d) = Design::from_file_over(&file, &base) {
        return Ok(d);
    }
    Ok(store
        .search(crate::protocol::SearchId::Stage2)?
        .into_iter()
        .filter(|r| r.score.is_some())
        .max_by(|a, b| {
            a.score
                .partial_cmp(&b.score)
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .map(|r| r.design)
        .unwrap_or(base))
}

/// The parameter behind each coordinate of a search's rows: the one whose value, normalised over its whole
/// range, equals that coordinate in every row (`tip_length_scale` only when all fingers agree). The store
/// keeps designs and coordinates, not the search's dimensions, so they are read back from the two. `None` for
/// a coordinate no parameter explains.
pub fn searched_params(rows: &[Evaluation]) -> Vec<Option<Param>> {
    let Some(dim) = rows.first().map(|r| r.x.len()) else {
        return vec![];
    };
    // The morphology families are not among a design's parameters (a search takes them by name), so they are
    // candidates after them.
    let params: Vec<Param> = rows
        .first()
        .map(|r| {
            let mut v = r.design.params();
            v.extend(r.design.space().morphology_params());
            v
        })
        .unwrap_or_default();
    (0..dim)
        .map(|j| {
            params.iter().copied().find(|&p| {
                let i = p.info();
                rows.iter().all(|r| {
                    let d = &r.design;
                    let first = d.get(Param::TipLengthScaleAll);
                    let same_fingers = p != Param::TipLengthScaleAll
                        || d.tip_length_scales().all(|(_, v)| v == first);
                    if r.x.len() != dim || !same_fingers {
                        return false;
                    }
                    let at_x = i.lo + r.x[j] * (i.hi - i.lo);
                    // An integer family's coordinate is relaxed; its design holds the rounded value.
                    let at_x = if p.is_integer() { at_x.round() } else { at_x };
                    ((d.get(p) - at_x) / (i.hi - i.lo)).abs() < 1e-9
                })
            })
        })
        .collect()
}
