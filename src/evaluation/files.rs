//! The files of an evaluation: the JSON report `dexco evaluate --out` writes, and the checkpoint an evaluation
//! under way keeps.

use super::EvaluationError;
use crate::design::Design;
use crate::episode::{EpisodeCheckpoint, EpisodeResult, Summary};
use crate::scene::ObjectSpec;
use crate::settings::{ControllerKind, Settings};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The JSON document `dexco evaluate --out` writes.
pub fn report_json(
    preset: crate::settings::Preset,
    design: &Design,
    kind: ControllerKind,
    settings: &Settings,
    results: &[EpisodeResult],
    summary: &Summary,
) -> serde_json::Value {
    let controller_settings = match kind {
        ControllerKind::Mppi => serde_json::to_value(&settings.mppi),
        ControllerKind::Dial => serde_json::to_value(&settings.dial),
    }
    .unwrap_or_default();
    serde_json::json!({
        "preset": preset.name(),
        "design": design.to_map(),
        "design_changes": design.differences(),
        "controller": { "name": format!("{kind:?}").to_lowercase(), "settings": controller_settings },
        "episode": settings.episode,
        "plan": settings.plan,
        "reward": settings.reward,
        "threads": settings.threads,
        "episodes": results,
        "summary": summary,
    })
}

/// What `dexco evaluate` was asked to run, as its checkpoint records it: a checkpoint is taken up only by the same
/// request. The thread count is left out: results do not depend on it (tests/control.rs, tests/dial.rs), so a run
/// may resume on a machine with other cores.
pub fn request_json(
    preset: crate::settings::Preset,
    design: &Design,
    kind: ControllerKind,
    settings: &Settings,
    objects: &[ObjectSpec],
    (episodes, seed): (usize, u64),
) -> serde_json::Value {
    let mut request = report_json(preset, design, kind, settings, &[], &Summary::of(&[]));
    if let Some(map) = request.as_object_mut() {
        for key in ["episodes", "summary", "threads"] {
            map.remove(key);
        }
        map.insert("objects".into(), serde_json::json!(objects));
        map.insert("episodes_per_object".into(), episodes.into());
        map.insert("first_seed".into(), seed.into());
    }
    request
}

/// The file `dexco evaluate --out FILE` keeps while it runs: `FILE` with the extension `checkpoint.json`.
pub fn checkpoint_path(out: &Path) -> PathBuf {
    out.with_extension("checkpoint.json")
}

/// An evaluation part-way: the episodes that ran to their end and the one under way.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluationCheckpoint {
    /// What the evaluation was asked to run: [`request_json`] for `dexco evaluate`, the row's design, pairs,
    /// controller and objective in the store.
    pub request: serde_json::Value,
    /// The finished episodes, in the evaluation's order (object by object, seed by seed).
    pub done: Vec<EpisodeResult>,
    /// The episode under way, between two control steps.
    pub current: Option<EpisodeCheckpoint>,
}

impl EvaluationCheckpoint {
    /// Reads a checkpoint file; `Ok(None)` if there is none. The error names the file.
    pub fn read(path: &Path) -> Result<Option<EvaluationCheckpoint>, EvaluationError> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(EvaluationError::CheckpointUnreadable {
                    path: path.to_owned(),
                    source,
                });
            }
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|source| EvaluationError::CheckpointForeign {
                path: path.to_owned(),
                source,
            })
    }

    /// Whether the finished episodes are a prefix of `pairs` (object, seed), the order an evaluation runs in:
    /// progress of other pairs, or in another order, is not an evaluation's to go on from.
    pub fn fits(&self, pairs: &[(&str, u64)]) -> bool {
        self.done.len() <= pairs.len()
            && self
                .done
                .iter()
                .zip(pairs)
                .all(|(d, (o, s))| d.object == *o && d.seed == *s)
    }

    /// Why this checkpoint cannot resume `request` (the first top-level setting that differs), if it cannot.
    pub fn mismatch(&self, request: &serde_json::Value) -> Option<String> {
        if &self.request == request {
            return None;
        }
        let (Some(ours), Some(theirs)) = (self.request.as_object(), request.as_object()) else {
            return Some("request".into());
        };
        let key = ours
            .keys()
            .chain(theirs.keys())
            .find(|k| ours.get(*k) != theirs.get(*k))
            .cloned();
        Some(key.unwrap_or_else(|| "request".into()))
    }

    /// Writes the checkpoint with [`write_whole`], so that a kill mid-write leaves the last checkpoint.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        write_whole(path, &serde_json::to_vec(self)?)
    }
}

/// The temporary file [`write_whole`] writes before renaming it: `path` with `.tmp` appended.
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    PathBuf::from(tmp)
}

/// Writes a file whole or not at all: to [`temporary_path`] beside it, then renamed over it, so that a kill
/// mid-write leaves the file as it was (or absent), never cut short or empty.
pub fn write_whole(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temporary_path(path);
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}
