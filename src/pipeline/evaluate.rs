//! Evaluating one design on a stage's (object, seed) pairs: what the coordinator and every worker run for a
//! stored row.

use crate::config::{ControllerKind, Settings};
use crate::design::Design;
use crate::episode::{EpisodeResult, Status, Summary};
use crate::run::config::Objective;
use crate::scene::{ObjectSpec, Scene};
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

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Evaluates a design on every (object, seed) pair of `objects` × `seeds`: one episode each, the same pairs for
/// every design of a stage and its baseline (common random numbers). Both objectives are computed; `objective`
/// names the score. Any failed episode makes the design failed, any diverged one diverged (score: none).
pub fn evaluate_design(
    design: &Design,
    objects: &[String],
    seeds: &[u64],
    kind: ControllerKind,
    settings: &Settings,
    objective: Objective,
) -> Outcome {
    let began = Instant::now();
    let mut episodes = Vec::new();
    for name in objects {
        let object = match ObjectSpec::named(name) {
            Ok(o) => o,
            Err(e) => {
                for &seed in seeds {
                    episodes.push(EpisodeResult::failed(name, seed, e.to_string()));
                }
                continue;
            }
        };
        match Scene::build(design, &object) {
            Ok(scene) => {
                for &seed in seeds {
                    episodes.push(crate::evaluate::episode_on(
                        &scene,
                        kind,
                        settings,
                        seed,
                        &mut |_| {},
                    ));
                }
            }
            Err(e) => {
                for &seed in seeds {
                    let mut r = EpisodeResult::failed(name, seed, e.to_string());
                    if matches!(e, crate::scene::SceneError::Diverged { .. }) {
                        r.status = Status::Diverged;
                    }
                    episodes.push(r);
                }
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
