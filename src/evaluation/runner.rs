//! The episode runner: the one place episodes of (object, seed) pairs are run, one after another or several
//! at once. [`Job::run`](super::Job::run) (`dexco evaluate`, the coordinator, every worker), the Python package
//! and `dexco render` all run their episodes through it.

use super::closed_loop::{Episode, scene_status};
use super::observer::Observer;
use crate::metrics::{EpisodeCheckpoint, EpisodeResult, Status};
use crate::scene::{Scene, SceneError};
use crate::settings::{ControllerKind, Settings};
use std::sync::atomic::{AtomicBool, Ordering};

/// Why an object has no scene: its pairs fail without running, with this error and status.
#[derive(Debug, Clone)]
pub struct Unbuilt {
    pub error: String,
    pub status: Status,
}

impl Unbuilt {
    /// An object whose scene could not be built: failed, or diverged if settling diverged.
    pub fn of(error: &SceneError) -> Unbuilt {
        Unbuilt {
            error: error.to_string(),
            status: scene_status(error),
        }
    }
}

/// An object as the runner takes it: its name and its scene, or why it has none.
#[derive(Clone, Copy)]
pub struct ObjectScene<'s> {
    pub object: &'s str,
    pub scene: Result<&'s Scene, &'s Unbuilt>,
}

/// A pair as [`Runner::run_all`] leaves it: its episode (none if it did not run) and its observer.
pub type Ran<O> = (Option<EpisodeResult>, O);

/// Runs episodes under one controller and its settings. Each episode uses `settings.threads` rollout threads,
/// so `workers` pairs at once use `workers × threads`: a caller that runs pairs at once shares its cores out
/// between the two (the Python package gives each of `workers` episodes `cores / workers` threads).
#[derive(Debug, Clone, Copy)]
pub struct Runner<'a> {
    pub controller: ControllerKind,
    pub settings: &'a Settings,
    /// Pairs run at once (at least 1: one after another).
    pub workers: usize,
}

impl Runner<'_> {
    /// One pair's episode: `seed` on `object`'s scene (from `resume`, one of this very episode, if given), or the
    /// failed episode of an object without a scene. The result does not depend on the observer, nor on what
    /// else runs at the same time.
    pub fn run_one(
        &self,
        object: ObjectScene<'_>,
        seed: u64,
        resume: Option<&EpisodeCheckpoint>,
        observer: &mut dyn Observer,
    ) -> EpisodeResult {
        match object.scene {
            Ok(scene) => Episode::new(scene, self.controller, self.settings, seed)
                .resume(resume)
                .run(observer),
            Err(unbuilt) => {
                let mut r = EpisodeResult::failed(object.object, seed, unbuilt.error.clone());
                r.status = unbuilt.status;
                r
            }
        }
    }

    /// Runs `pairs` (an index into `objects`, a seed), up to `workers` at once, each pair `i` watched by its own
    /// observer `observe(i)`: it is told [`episode`](Observer::episode) (from step 0), then sees the episode's
    /// world and checkpoints (with no finished episodes: pairs run at once have no order in which to keep
    /// them), then [`finished`](Observer::finished) with the pair's episode alone. A `Break` from `finished`
    /// runs no further pair. Returns each pair's episode in `pairs`' order (none for a pair that did not run)
    /// and its observer: the episodes are those of the pairs run one after another, to the bit.
    pub fn run_all<O: Observer + Send>(
        &self,
        objects: &[ObjectScene<'_>],
        pairs: &[(usize, u64)],
        observe: impl Fn(usize) -> O + Sync,
    ) -> Vec<Ran<O>> {
        let stop = AtomicBool::new(false);
        crate::parallel::for_each_index(self.workers, pairs.len(), |i| {
            let (o, seed) = pairs[i];
            let mut observer = observe(i);
            // Pairs claimed after a stop do not run, but keep their observer.
            let result = (!stop.load(Ordering::Relaxed)).then(|| {
                observer.episode(i, objects[o].object, seed, 0);
                let r = self.run_one(objects[o], seed, None, &mut observer);
                if observer.finished(std::slice::from_ref(&r)).is_break() {
                    stop.store(true, Ordering::Relaxed);
                }
                r
            });
            (result, observer)
        })
    }
}
