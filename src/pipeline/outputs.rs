//! A run's outputs beside its store: the chosen hand (`best_design.toml`, `best_scene.xml`) and the report.

use super::PipelineError;
use crate::run::RunRecord;
use crate::scene::{ObjectSpec, Scene};
use std::path::Path;

/// `best_design.toml`, `best_scene.xml`, `report/` (figures, `summary.md`), from the run as `record` reads it.
/// Before the race has chosen a hand, the files hold the run's baseline: the hand the search would start from.
/// A scene that cannot be built is a warning told to `warn`, not an error: the report is still written.
pub fn write_outputs(record: &RunRecord, warn: &mut dyn FnMut(&str)) -> Result<(), PipelineError> {
    let dir: &Path = record.dir();
    let best = record.chosen().unwrap_or(record.baseline());
    std::fs::write(dir.join("best_design.toml"), best.to_toml())?;
    match Scene::build_on(record.hand().clone(), best, &ObjectSpec::cube()) {
        Ok(scene) => std::fs::write(dir.join("best_scene.xml"), scene.to_xml())?,
        Err(e) => warn(&format!(
            "warning: the best design's scene could not be built: {e}"
        )),
    }
    Ok(crate::report::write(record)?)
}
