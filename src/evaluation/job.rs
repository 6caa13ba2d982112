//! Evaluating one design on (object, seed) pairs: what `dexco evaluate`, the coordinator and every worker run.

use super::observer::Observer;
use super::runner::{ObjectScene, Runner, Unbuilt};
use crate::design::Design;
use crate::hands::HandSpec;
use crate::metrics::{EpisodeCheckpoint, EpisodeResult, Status, Summary};
use crate::run::config::Objective;
use crate::scene::{ObjectSpec, Scene};
use crate::settings::{ControllerKind, Settings};
use crate::sim::Sim;
use crate::store::EvalStatus;
use std::ops::ControlFlow;
use std::sync::Arc;
use std::time::Instant;

/// The rotation score of one episode (rad): ∫ω_z dt, or min(0, ∫ω_z dt) if the object dropped.
pub fn rotation_score(e: &EpisodeResult) -> f64 {
    if e.dropped {
        e.rotation_z_rad.min(0.0)
    } else {
        e.rotation_z_rad
    }
}

/// An evaluation to run: a design on every (object, seed) pair of `objects` × `seeds`, object by object, seed
/// by seed, one episode each, under `controller` as `settings` describe it. Both objectives are computed;
/// `objective` names the score.
#[derive(Debug, Clone, Copy)]
pub struct Job<'a> {
    /// The hand the design is built on.
    pub hand: &'a Arc<HandSpec>,
    pub design: &'a Design,
    /// Object names ([`ObjectSpec::named`]).
    pub objects: &'a [String],
    pub seeds: &'a [u64],
    pub controller: ControllerKind,
    pub settings: &'a Settings,
    pub objective: Objective,
}

/// What evaluating a design on its pairs returned.
pub struct Outcome {
    pub status: Status,
    /// The objective's mean over the pairs (none if any pair failed or diverged).
    pub score: Option<f64>,
    pub score_se: Option<f64>,
    /// (mean, SE) of the return and of the rotation score over the pairs that ran.
    pub return_: (Option<f64>, Option<f64>),
    pub rotation: (Option<f64>, Option<f64>),
    /// Per pair: object, seed, return, rotation score, status.
    pub pair_values: Vec<crate::store::PairValue>,
    pub summary: Summary,
    /// The episodes in the job's order (fewer if the observer stopped the evaluation).
    pub episodes: Vec<EpisodeResult>,
    pub wall_s: f64,
    pub error: Option<String>,
}

/// One episode of a job seen by the job's observer.
struct Watched<'o, 'd> {
    observer: &'o mut dyn Observer,
    done: &'d [EpisodeResult],
}

impl Observer for Watched<'_, '_> {
    fn start(&mut self, sim: &Sim) {
        self.observer.start(sim);
    }
    fn step(&mut self, steps: usize, u: &[f64], sim: &Sim) -> ControlFlow<()> {
        self.observer.step(steps, u, sim)
    }
    fn checkpoint(&mut self, _done: &[EpisodeResult], current: &dyn Fn() -> EpisodeCheckpoint) {
        self.observer.checkpoint(self.done, current);
    }
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl Job<'_> {
    /// The job's (object, seed) pairs in the order they run: object by object, seed by seed.
    pub fn pairs(&self) -> Vec<(&str, u64)> {
        self.objects
            .iter()
            .flat_map(|o| self.seeds.iter().map(move |s| (o.as_str(), *s)))
            .collect()
    }

    /// The runner of the job's episodes, `workers` pairs at once.
    pub fn runner(&self, workers: usize) -> Runner<'_> {
        Runner {
            controller: self.controller,
            settings: self.settings,
            workers,
        }
    }

    /// Runs the job: one episode per pair, the same pairs for every design of a stage and its baseline (common
    /// random numbers). Any failed episode makes the design failed, any diverged one diverged (score: none). An
    /// object whose scene cannot be built fails its pairs without running them; its scene is built once for
    /// all its seeds. `observer` is given the progress and offered checkpoints, and what it loads is taken up.
    pub fn run(&self, observer: &mut dyn Observer) -> Outcome {
        let began = Instant::now();
        let order = self.pairs();
        // Progress of another evaluation (or in another order) is not this one's: start over.
        let kept = observer.load().filter(|k| k.fits(&order));
        let (mut episodes, mut current) = kept.map_or((Vec::new(), None), |k| (k.done, k.current));
        let seeds = self.seeds;
        let runner = self.runner(1);
        // The finished episodes are a prefix of `order`; each object's scene is built only if one of its pairs
        // is left.
        'objects: for (o, name) in self.objects.iter().enumerate() {
            let left: Vec<u64> = seeds
                .iter()
                .enumerate()
                .filter(|(k, _)| o * seeds.len() + k >= episodes.len())
                .map(|(_, s)| *s)
                .collect();
            if left.is_empty() {
                continue;
            }
            let scene = ObjectSpec::named(name)
                .map_err(|e| Unbuilt {
                    error: e.to_string(),
                    status: Status::Failed,
                })
                .and_then(|object| {
                    Scene::build_on(self.hand.clone(), self.design, &object)
                        .map_err(|e| Unbuilt::of(&e))
                });
            let object = ObjectScene {
                object: name,
                scene: scene.as_ref(),
            };
            for &seed in &left {
                // Only an episode that runs goes on from a checkpoint.
                let resume = current
                    .take()
                    .filter(|c| object.scene.is_ok() && &c.object == name && c.seed == seed);
                let from_step = resume.as_ref().map_or(0, |c| c.steps);
                observer.episode(episodes.len(), name, seed, from_step);
                let r = runner.run_one(
                    object,
                    seed,
                    resume.as_ref(),
                    &mut Watched {
                        observer: &mut *observer,
                        done: &episodes,
                    },
                );
                episodes.push(r);
                if observer.finished(&episodes).is_break() {
                    break 'objects;
                }
            }
        }
        self.outcome(episodes, began.elapsed().as_secs_f64())
    }

    /// The outcome of the job's episodes.
    fn outcome(&self, episodes: Vec<EpisodeResult>, wall_s: f64) -> Outcome {
        let summary = Summary::of(&episodes);
        let status = if episodes.iter().any(|e| e.status == Status::Failed) {
            Status::Failed
        } else if episodes.iter().any(|e| e.status == Status::Diverged) {
            Status::Diverged
        } else {
            Status::Ok
        };
        let error = episodes.iter().find_map(|e| e.error.clone());
        let ran: Vec<&EpisodeResult> = episodes.iter().filter(|e| e.status == Status::Ok).collect();
        let stat = |v: Vec<f64>| {
            let (m, se) = crate::stats::mean_se(&v);
            (finite(m), finite(se))
        };
        let return_ = stat(ran.iter().map(|e| e.return_).collect());
        let rotation = stat(ran.iter().map(|e| rotation_score(e)).collect());
        let (score, score_se) = match (status, self.objective) {
            (Status::Ok, Objective::Return) => return_,
            (Status::Ok, Objective::Rotation) => rotation,
            _ => (None, None),
        };
        let pair_values = episodes
            .iter()
            .map(|e| crate::store::PairValue {
                object: e.object.clone(),
                seed: e.seed,
                return_: finite(e.return_),
                rotation: finite(rotation_score(e)),
                status: EvalStatus::from(e.status),
            })
            .collect();
        Outcome {
            status,
            score,
            score_se,
            return_,
            rotation,
            pair_values,
            summary,
            episodes,
            wall_s,
            error,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rotation_score_counts_a_drop_as_no_rotation_unless_negative() {
        let mut e = EpisodeResult::failed("cube", 0, String::new());
        e.rotation_z_rad = 1.5;
        assert_eq!(rotation_score(&e), 1.5);
        e.dropped = true;
        assert_eq!(rotation_score(&e), 0.0);
        e.rotation_z_rad = -0.4;
        assert_eq!(rotation_score(&e), -0.4);
    }

    /// Records the episodes it is told of and stops the evaluation after `stop_after` finished ones.
    struct Stopper {
        told: Vec<(usize, String, u64, usize)>,
        stop_after: usize,
    }

    impl Observer for Stopper {
        fn episode(&mut self, index: usize, object: &str, seed: u64, from_step: usize) {
            self.told.push((index, object.into(), seed, from_step));
        }
        fn finished(&mut self, done: &[EpisodeResult]) -> ControlFlow<()> {
            if done.len() >= self.stop_after {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        }
    }

    /// An object that has no scene fails its pairs without running them, each one told to the observer in the
    /// job's order; an observer that says stop ends the evaluation there.
    #[test]
    fn pairs_without_a_scene_fail_in_order_and_the_observer_can_stop_the_job() {
        let (design, settings) = (Design::baseline(), Settings::default());
        let objects = ["nonesuch".to_string(), "cube:edge=9".to_string()];
        let hand = HandSpec::allegro();
        let job = Job {
            hand: &hand,
            design: &design,
            objects: &objects,
            seeds: &[4, 5],
            controller: ControllerKind::Mppi,
            settings: &settings,
            objective: Objective::Rotation,
        };
        let mut all = Stopper {
            told: Vec::new(),
            stop_after: usize::MAX,
        };
        let out = job.run(&mut all);
        let order: Vec<(usize, &str, u64)> = all
            .told
            .iter()
            .map(|(i, o, s, from)| {
                assert_eq!(*from, 0);
                (*i, o.as_str(), *s)
            })
            .collect();
        assert_eq!(
            order,
            [
                (0, "nonesuch", 4),
                (1, "nonesuch", 5),
                (2, "cube:edge=9", 4),
                (3, "cube:edge=9", 5)
            ]
        );
        assert_eq!(out.status, Status::Failed);
        assert_eq!((out.score, out.episodes.len()), (None, 4));
        assert!(
            out.episodes
                .iter()
                .all(|e| e.status == Status::Failed && e.steps == 0)
        );
        let mut one = Stopper {
            told: Vec::new(),
            stop_after: 1,
        };
        assert_eq!(job.run(&mut one).episodes.len(), 1);
        assert_eq!(one.told.len(), 1);
    }
}
