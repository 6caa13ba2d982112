//! A codesign run as its directory holds it: the resolved config, the stored evaluations and what they add up to.
//!
//! The report is rebuilt from this alone (`dexco report DIR`), so it does not depend on the pipeline that
//! wrote the run (the pipeline calls the report, never the other way round): [`config`] is the run's config
//! type, [`results`] what its stored rows add up to (the rules the pipeline decides by and the report shows),
//! [`RunRows`] its stored rows read once, and [`RunRecord`] the run read once, as the report, `dexco compare`
//! and Python read it.

pub mod compare;
pub mod config;
pub mod hand_file;
pub mod lock;
pub mod provenance;
pub mod race;
pub mod record;
pub mod results;
pub mod rows;

pub use crate::protocol::is_friction;
pub use config::{CodesignConfig, Objective};
pub use lock::{DirLock, LockError};
pub use record::{RecordError, RunRecord};
pub use results::{
    Candidate, Choice, ControllerComparison, ParamResult, Stage3Test, controller_comparisons,
    paired, ranked_by_posterior, search_best, stage1_results, stage3_missing, stage3_tests,
    training_data,
};
pub use rows::{RunRows, SearchDimensions};

use crate::design::Param;
use crate::store::Evaluation;

/// The parameter behind each coordinate of a search's rows: the one whose value, normalised over its whole
/// range, equals that coordinate in every row (`tip_length_scale` only when all fingers agree). A search stored
/// before dexco stored its dimensions with it keeps only designs and coordinates, so for such a run they are
/// read back from the two ([`RunRows::dimensions`]). `None` for a coordinate no parameter explains.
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
