//! The files of an evaluation: the JSON report `dexco evaluate --out` writes, the checkpoint an evaluation
//! under way keeps, and the journal that keeps it in a file.

use super::EvaluationError;
use super::job::{Job, Outcome};
use super::observer::Observer;
use crate::design::Design;
use crate::metrics::{EpisodeCheckpoint, EpisodeResult, Summary};
use crate::scene::ObjectSpec;
use crate::settings::{ControllerKind, Settings};
use crate::sim::Sim;
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The JSON document `dexco evaluate --out` writes.
pub fn report_json(
    preset: crate::settings::Preset,
    hand: &crate::hands::HandSpec,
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
        "hand": { "name": hand.name, "sha256": hand.hash },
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
    hand: &crate::hands::HandSpec,
    design: &Design,
    kind: ControllerKind,
    settings: &Settings,
    objects: &[ObjectSpec],
    (episodes, seed): (usize, u64),
) -> serde_json::Value {
    let mut request = report_json(preset, hand, design, kind, settings, &[], &Summary::of(&[]));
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

/// An evaluation's progress kept in a checkpoint file ([`checkpoint_path`] of `dexco evaluate --out`), so that
/// the same evaluation run again after a kill or crash goes on from it, to the same results: the finished
/// episodes after each one, and the episode under way at most every `every_s` seconds of it. What the store's
/// journal (`row.rs`) is to a stored row, tagged with the request ([`request_json`]) instead of the row.
pub struct FileJournal {
    path: PathBuf,
    request: serde_json::Value,
    every_s: f64,
    /// The checkpoint found and checked by [`FileJournal::open`], until the evaluation takes it up.
    kept: Option<EvaluationCheckpoint>,
    last_write: Instant,
    /// The first checkpoint that could not be written: it ends the evaluation.
    error: Option<EvaluationError>,
}

impl FileJournal {
    /// The journal of `job`, asked for as `request`, in the file `path`. A checkpoint already there is gone on
    /// from; one that cannot be read, is not dexco's, is of another request or lists episodes `job` does not
    /// run in that order is refused (and left in place: the user decides whether to delete it).
    pub fn open(
        path: PathBuf,
        request: serde_json::Value,
        job: &Job,
        every_s: f64,
    ) -> Result<FileJournal, EvaluationError> {
        let kept = EvaluationCheckpoint::read(&path)?;
        if let Some(found) = &kept {
            if let Some(key) = found.mismatch(&request) {
                return Err(EvaluationError::CheckpointOfAnotherRequest { path, key });
            }
            // The same request lists the same episodes, so the finished ones are a prefix of the job's pairs.
            if !found.fits(&job.pairs()) {
                return Err(EvaluationError::CheckpointOutOfOrder { path });
            }
        }
        Ok(FileJournal {
            path,
            request,
            every_s,
            kept,
            last_write: Instant::now(),
            error: None,
        })
    }

    /// The checkpoint file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The checkpoint the evaluation goes on from, until [`FileJournal::run`] takes it up.
    pub fn kept(&self) -> Option<&EvaluationCheckpoint> {
        self.kept.as_ref()
    }

    /// Runs `job` (the one the journal was opened for) from the kept checkpoint, keeping its progress in the
    /// file; `progress` is told the progress too. A checkpoint that cannot be written stops the evaluation
    /// after the episode under way, with its error.
    pub fn run(
        &mut self,
        job: &Job,
        progress: &mut dyn Observer,
    ) -> Result<Outcome, EvaluationError> {
        let outcome = job.run(&mut Journaled {
            journal: self,
            progress,
        });
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(outcome),
        }
    }

    /// Removes the file once the evaluation's result is written: a checkpoint left behind would resume a
    /// finished evaluation.
    pub fn clear(self) {
        let _ = std::fs::remove_file(&self.path);
    }

    /// Keeps `done` and `current` in place of what the file held; the first failure is kept in `error`.
    fn write(&mut self, done: &[EpisodeResult], current: Option<EpisodeCheckpoint>) {
        let checkpoint = EvaluationCheckpoint {
            request: self.request.clone(),
            done: done.to_vec(),
            current,
        };
        if let Err(source) = checkpoint.write(&self.path) {
            self.error = Some(EvaluationError::CheckpointUnwritable {
                path: self.path.clone(),
                source,
            });
        }
    }
}

/// A job run by a [`FileJournal`]: the journal keeps the checkpoints, `progress` is told everything else.
struct Journaled<'j, 'p> {
    journal: &'j mut FileJournal,
    progress: &'p mut dyn Observer,
}

impl Observer for Journaled<'_, '_> {
    fn load(&mut self) -> Option<EvaluationCheckpoint> {
        self.journal.kept.take()
    }

    fn episode(&mut self, index: usize, object: &str, seed: u64, from_step: usize) {
        self.progress.episode(index, object, seed, from_step);
        self.journal.last_write = Instant::now();
    }

    fn start(&mut self, sim: &Sim) {
        self.progress.start(sim);
    }

    fn step(&mut self, steps: usize, u: &[f64], sim: &Sim) -> ControlFlow<()> {
        self.progress.step(steps, u, sim)
    }

    fn checkpoint(&mut self, done: &[EpisodeResult], current: &dyn Fn() -> EpisodeCheckpoint) {
        self.progress.checkpoint(done, current);
        let journal = &mut *self.journal;
        if journal.error.is_some() || journal.last_write.elapsed().as_secs_f64() < journal.every_s {
            return;
        }
        journal.write(done, Some(current()));
        journal.last_write = Instant::now();
    }

    fn finished(&mut self, done: &[EpisodeResult]) -> ControlFlow<()> {
        let progress = self.progress.finished(done);
        if self.journal.error.is_none() {
            self.journal.write(done, None);
        }
        if self.journal.error.is_some() {
            ControlFlow::Break(())
        } else {
            progress
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::Unobserved;
    use crate::run::Objective;

    /// The built-in hand, for jobs that borrow it.
    fn allegro() -> &'static std::sync::Arc<crate::hands::HandSpec> {
        static HAND: std::sync::OnceLock<std::sync::Arc<crate::hands::HandSpec>> =
            std::sync::OnceLock::new();
        HAND.get_or_init(crate::hands::HandSpec::allegro)
    }

    /// A job whose object has no scene: its pairs fail at once, with no simulation, each told as finished.
    fn sceneless<'a>(design: &'a Design, settings: &'a Settings, objects: &'a [String]) -> Job<'a> {
        Job {
            hand: allegro(),
            design,
            objects,
            seeds: &[4, 5],
            controller: ControllerKind::Mppi,
            settings,
            objective: Objective::Rotation,
        }
    }

    #[test]
    fn a_file_journal_keeps_the_finished_episodes_and_refuses_what_it_cannot_go_on_from() {
        let (design, settings) = (Design::baseline(), Settings::default());
        let objects = ["nonesuch".to_string()];
        let job = sceneless(&design, &settings, &objects);
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("e.checkpoint.json");
        let request = serde_json::json!({ "seeds": [4, 5] });

        let mut journal = FileJournal::open(path.clone(), request.clone(), &job, 0.0).unwrap();
        assert!(journal.kept().is_none());
        let out = journal.run(&job, &mut Unobserved).unwrap();
        let kept = EvaluationCheckpoint::read(&path).unwrap().unwrap();
        assert_eq!((kept.done, kept.current), (out.episodes, None));
        let journal = FileJournal::open(path.clone(), request.clone(), &job, 0.0).unwrap();
        assert_eq!(journal.kept().map(|k| k.done.len()), Some(2));

        let other = FileJournal::open(path.clone(), serde_json::json!({ "seeds": [6] }), &job, 0.0);
        assert!(
            matches!(&other, Err(EvaluationError::CheckpointOfAnotherRequest { key, .. }) if key == "seeds"),
            "{:?}",
            other.err()
        );
        let reordered = ["cube".to_string(), "nonesuch".to_string()];
        let other = FileJournal::open(
            path.clone(),
            request,
            &sceneless(&design, &settings, &reordered),
            0.0,
        );
        assert!(
            matches!(other, Err(EvaluationError::CheckpointOutOfOrder { .. })),
            "{:?}",
            other.err()
        );
        assert!(path.exists(), "a refused checkpoint was deleted");
        journal.clear();
        assert!(!path.exists());
    }

    #[test]
    fn a_checkpoint_that_cannot_be_written_stops_the_evaluation_with_its_error() {
        let (design, settings) = (Design::baseline(), Settings::default());
        let objects = ["nonesuch".to_string()];
        let job = sceneless(&design, &settings, &objects);
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("no such folder").join("e.checkpoint.json");
        let mut journal = FileJournal::open(path, serde_json::Value::Null, &job, 0.0).unwrap();
        let mut told = Vec::new();
        struct Told<'a>(&'a mut Vec<usize>);
        impl Observer for Told<'_> {
            fn episode(&mut self, index: usize, _object: &str, _seed: u64, _from_step: usize) {
                self.0.push(index);
            }
        }
        let error = journal.run(&job, &mut Told(&mut told)).err();
        assert!(
            matches!(&error, Some(e @ EvaluationError::CheckpointUnwritable { .. }) if e.is_input()),
            "{error:?}"
        );
        assert_eq!(
            told,
            [0],
            "the evaluation went on past the checkpoint it could not write"
        );
    }
}
