//! The one way to watch an evaluation: what a caller sees of the episodes [`Episode::run`](super::Episode::run)
//! and [`Job::run`](super::Job::run) run, and how it keeps their checkpoints.

use super::files::EvaluationCheckpoint;
use crate::metrics::{EpisodeCheckpoint, EpisodeResult};
use crate::sim::Sim;
use std::ops::ControlFlow;

/// Watches episodes as they run: which pair is under way, the world after each control step (`dexco render`
/// draws its frames from it, the Python package records trajectories), the checkpoints (`dexco evaluate --out`
/// and the store keep them, so that a killed evaluation goes on from there bit for bit), and whether to stop.
/// Observing does not change an episode: the observer sees the simulation read-only, after the step. Every
/// method does nothing by default. An episode run on its own ([`Episode::run`](super::Episode::run)) calls
/// only [`start`](Observer::start), [`step`](Observer::step) and [`checkpoint`](Observer::checkpoint), with no
/// finished episodes.
pub trait Observer {
    /// The progress an earlier, interrupted run of this very evaluation kept (its finished episodes and the one
    /// under way), if any. Progress of other pairs, or in another order, is not taken up.
    fn load(&mut self) -> Option<EvaluationCheckpoint> {
        None
    }
    /// Episode `index` (of the job's pairs) is about to run on `object` with `seed`, from control step
    /// `from_step` (0, or where a checkpoint left it).
    fn episode(&mut self, index: usize, object: &str, seed: u64, from_step: usize) {
        let _ = (index, object, seed, from_step);
    }
    /// The world before the episode's first control step: the settled state, or where a resumed episode goes
    /// on from.
    fn start(&mut self, sim: &Sim) {
        let _ = sim;
    }
    /// The world after control step `steps` (counted from 1), `u` the control held over it. `Break` stops the
    /// episode there: it ends `failed`, its error saying where.
    fn step(&mut self, steps: usize, u: &[f64], sim: &Sim) -> ControlFlow<()> {
        let _ = (steps, u, sim);
        ControlFlow::Continue(())
    }
    /// Offered after each control step that does not end an episode: `done` the finished episodes of the job,
    /// `current` makes a checkpoint of the one under way (making one copies the simulation and controller
    /// state, so call it only when one is wanted).
    fn checkpoint(&mut self, done: &[EpisodeResult], current: &dyn Fn() -> EpisodeCheckpoint) {
        let _ = (done, current);
    }
    /// An episode of a job ended; `done` are the finished ones so far. `Break` stops the evaluation there.
    fn finished(&mut self, done: &[EpisodeResult]) -> ControlFlow<()> {
        let _ = done;
        ControlFlow::Continue(())
    }
}

/// An observer that watches and keeps nothing and never stops: every evaluation starts from its beginning.
pub struct Unobserved;

impl Observer for Unobserved {}
