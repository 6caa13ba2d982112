//! Evaluating one design on a stage's (object, seed) pairs: what the coordinator and every worker run for a
//! stored row.

use crate::design::Design;
use crate::episode::{EpisodeCheckpoint, EpisodeResult, Status, Summary};
use crate::evaluate::EvaluationCheckpoint;
use crate::run::config::Objective;
use crate::scene::{ObjectSpec, Scene};
use crate::settings::{ControllerKind, Settings};
use crate::store::{EvalStatus, Evaluation};
use std::time::Instant;

/// The rotation score of one episode (rad): ∫ω_z dt, or min(0, ∫ω_z dt) if the object dropped.
pub fn rotation_score(e: &EpisodeResult) -> f64 {
    if e.dropped {
        e.rotation_z_rad.min(0.0)
    } else {
        e.rotation_z_rad
    }
}

/// What evaluating one design on a list of (object, seed) pairs returned.
pub struct Outcome {
    pub status: Status,
    /// The objective's mean over the pairs (none if any pair failed or diverged).
    pub score: Option<f64>,
    pub score_se: Option<f64>,
    /// (mean, SE) of the return and of the rotation score over the pairs that ran.
    pub return_: (Option<f64>, Option<f64>),
    pub rotation: (Option<f64>, Option<f64>),
    /// Per pair: object, seed, return, rotation score, status.
    pub pair_values: serde_json::Value,
    pub summary: Summary,
    pub episodes: Vec<EpisodeResult>,
    pub wall_s: f64,
    pub error: Option<String>,
}

/// Where an evaluation under way keeps its progress (the episodes it finished and the one under way), so that a
/// killed evaluation goes on from there, bit for bit, instead of starting over: a DIAL-MPC evaluation takes
/// minutes.
pub trait Journal {
    /// The progress kept for this very evaluation, if any.
    fn progress(&self) -> Option<EvaluationCheckpoint>;
    /// Keeps `progress` in place of what was kept before.
    fn keep(&self, progress: &EvaluationCheckpoint);
    /// Seconds of work between two checkpoints of an episode under way.
    fn every_s(&self) -> f64;
}

/// No journal: every evaluation starts from its beginning.
pub struct NoJournal;

impl Journal for NoJournal {
    fn progress(&self) -> Option<EvaluationCheckpoint> {
        None
    }
    fn keep(&self, _: &EvaluationCheckpoint) {}
    fn every_s(&self) -> f64 {
        f64::INFINITY
    }
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Evaluates a design on every (object, seed) pair of `objects` × `seeds`: one episode each, the same pairs for
/// every design of a stage and its baseline (common random numbers). Both objectives are computed; `objective`
/// names the score. Any failed episode makes the design failed, any diverged one diverged (score: none).
/// `journal` holds the progress of an earlier, interrupted run of the same evaluation (taken up where it was) and
/// is given this run's, so that a kill loses at most `journal.every_s()` of work.
pub fn evaluate_design(
    design: &Design,
    objects: &[String],
    seeds: &[u64],
    kind: ControllerKind,
    settings: &Settings,
    objective: Objective,
    journal: &dyn Journal,
) -> Outcome {
    let began = Instant::now();
    let order: Vec<(&String, u64)> = objects
        .iter()
        .flat_map(|o| seeds.iter().map(move |s| (o, *s)))
        .collect();
    // Progress of another evaluation (or in another order) is not this one's: start over.
    let kept = journal.progress().filter(|k| {
        k.done.len() <= order.len()
            && k.done
                .iter()
                .zip(&order)
                .all(|(d, (o, s))| &d.object == *o && d.seed == *s)
    });
    let (mut episodes, mut current) = kept.map_or((Vec::new(), None), |k| (k.done, k.current));
    let keep = |done: &[EpisodeResult], current: Option<EpisodeCheckpoint>| {
        journal.keep(&EvaluationCheckpoint {
            request: serde_json::Value::Null,
            done: done.to_vec(),
            current,
        })
    };
    // The finished episodes are a prefix of `order`; each object's scene is built only if one of its pairs is left.
    for (o, name) in objects.iter().enumerate() {
        let left: Vec<u64> = seeds
            .iter()
            .enumerate()
            .filter(|(k, _)| o * seeds.len() + k >= episodes.len())
            .map(|(_, s)| *s)
            .collect();
        if left.is_empty() {
            continue;
        }
        let failed_all = |episodes: &mut Vec<EpisodeResult>, error: String, status: Status| {
            for &seed in &left {
                let mut r = EpisodeResult::failed(name, seed, error.clone());
                r.status = status;
                episodes.push(r);
            }
        };
        let object = match ObjectSpec::named(name) {
            Ok(o) => o,
            Err(e) => {
                failed_all(&mut episodes, e.to_string(), Status::Failed);
                continue;
            }
        };
        let scene = match Scene::build(design, &object) {
            Ok(scene) => scene,
            Err(e) => {
                let status = if matches!(e, crate::scene::SceneError::Diverged { .. }) {
                    Status::Diverged
                } else {
                    Status::Failed
                };
                failed_all(&mut episodes, e.to_string(), status);
                continue;
            }
        };
        for &seed in &left {
            let resume = current
                .take()
                .filter(|c| &c.object == name && c.seed == seed);
            let mut controller = crate::evaluate::make_controller(kind, settings, scene.model.nu());
            let mut last = Instant::now();
            let r = crate::evaluate::episode_with_from(
                &scene,
                controller.as_mut(),
                settings,
                seed,
                resume.as_ref(),
                &mut |_| {},
                &mut |make| {
                    if last.elapsed().as_secs_f64() >= journal.every_s() {
                        keep(&episodes, Some(make()));
                        last = Instant::now();
                    }
                },
            );
            episodes.push(r);
            if began.elapsed().as_secs_f64() >= journal.every_s() {
                keep(&episodes, None);
            }
        }
    }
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
    let (score, score_se) = match (status, objective) {
        (Status::Ok, Objective::Return) => return_,
        (Status::Ok, Objective::Rotation) => rotation,
        _ => (None, None),
    };
    let pair_values = serde_json::Value::Array(
        episodes
            .iter()
            .map(|e| {
                serde_json::json!({
                    "object": e.object,
                    "seed": e.seed,
                    "return": finite(e.return_),
                    "rotation": finite(rotation_score(e)),
                    "status": EvalStatus::from(e.status).as_str(),
                })
            })
            .collect(),
    );
    Outcome {
        status,
        score,
        score_se,
        return_,
        rotation,
        pair_values,
        summary,
        episodes,
        wall_s: began.elapsed().as_secs_f64(),
        error,
    }
}

/// Copies an outcome into a row's result fields.
pub fn apply_outcome(row: &mut Evaluation, out: Outcome) {
    row.status = out.status.into();
    row.score = out.score;
    row.score_se = out.score_se;
    (row.return_mean, row.return_se) = out.return_;
    (row.rotation_mean, row.rotation_se) = out.rotation;
    row.pair_values = Some(out.pair_values);
    row.metrics = serde_json::to_value(&out.summary).ok();
    row.episodes = serde_json::to_value(&out.episodes).ok();
    row.wall_s = Some(out.wall_s);
    row.error = out.error;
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
}
