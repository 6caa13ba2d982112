//! The evaluator turns every shape: MPPI at the stage-2 settings and DIAL-MPC on the baseline hand, `default`
//! preset.

use dexco::evaluation::{Episode, Unobserved};
use dexco::metrics::EpisodeResult;
use dexco::scene::{ObjectSpec, Scene};
use dexco::settings::{ControllerKind, Preset};
use dexco::stats::paired_t;
use dexco::task::Task;

/// One episode of MPPI on the baseline hand.
fn episode(object: &str, steps: usize, seed: u64, set: &[&str]) -> EpisodeResult {
    episode_of(ControllerKind::Mppi, object, steps, seed, set)
}

/// One episode of `controller` on the baseline hand, the `default` preset with `set` on top.
fn episode_of(
    controller: ControllerKind,
    object: &str,
    steps: usize,
    seed: u64,
    set: &[&str],
) -> EpisodeResult {
    let scene = Scene::build(&Preset::Default.hand(), &ObjectSpec::named(object).unwrap()).unwrap();
    let mut settings = Preset::Default.settings();
    settings.episode.steps = steps;
    for s in set {
        settings.set(s).unwrap();
    }
    let r = Episode::new(&scene, controller, &settings, seed).run(&mut Unobserved);
    eprintln!(
        "{controller:?} {object} seed {seed}, {steps} steps {set:?}: rotation_z {:+.2} rad, dropped {}, contacts {:.2}, {:.0} s",
        r.rotation_z_rad, r.dropped, r.mean_contacts, r.wall_s
    );
    r
}

/// A short check of the same behaviour (1.5 s, one seed, ≈ 5 s of wall time): the cube turns the +z way and stays.
#[test]
fn the_default_evaluator_starts_turning_the_cube() {
    let r = episode("cube", 75, 0, &[]);
    assert!(
        !r.dropped && r.rotation_z_rad > 0.3,
        "rotation {} rad, dropped {}",
        r.rotation_z_rad,
        r.dropped
    );
}

/// The home grasp adapts to the object's width: on the 6 cm cylinder and prism the thumb closes onto the object
/// (it stayed open, 11 cm off, when the object resting against the thumb's base stopped its closure).
#[test]
fn the_thumb_closes_on_objects_wider_than_the_cube() {
    for object in ["cube", "cylinder", "prism"] {
        let scene =
            Scene::build(&Preset::Default.hand(), &ObjectSpec::named(object).unwrap()).unwrap();
        let task = Task::new(&scene, Preset::Default.settings().reward);
        let tips = task.observe(&scene.sim_at_home()).tip_distance;
        assert!(
            tips.iter().all(|&d| d < 0.006),
            "{object}: fingertip distances at home {tips:?} m (ff, mf, rf, th)"
        );
    }
}

/// MPPI on cube, cylinder and prism, 3 verdict seeds each (40–42, never tuned on), 10 s: each ≥ 2.5 rad without a
/// drop and the mean ≥ 4 rad. About 4–10 minutes on two cores:
/// `cargo test --release --test rotation every_shape -- --ignored --nocapture`. With w_center 100 and ω_target
/// 0.5 it failed, 5/9 and a mean of 2.61 rad; with today's w_center 10⁵ and ω_target 0.7 it passes, 9/9 and
/// 5.40 rad (docs/rotation-log.md).
#[test]
#[ignore]
fn every_shape_turns_for_ten_seconds() {
    assert_every_shape_turns(ControllerKind::Mppi, 40..43, &[], 9);
}

/// DIAL-MPC at its default (128 samples, σ 0.5) on the tuning seeds 40–42, 10 s: ≥ 2.5 rad without a drop in 8
/// of 9 and a mean ≥ 4 rad. About 20–30 minutes on two cores:
/// `cargo test --release --test rotation dial_turns -- --ignored --nocapture`. Measured 9/9, mean 5.76 rad; at
/// the reference's settings (2048 samples, σ 1.0) the same nine give 3/9 and a mean of 2.82 rad
/// (docs/dial-default.md).
#[test]
#[ignore]
fn dial_turns_cube_cylinder_and_prism_for_ten_seconds() {
    assert_every_shape_turns(ControllerKind::Dial, 40..43, &[], 8);
}

/// The same on the fresh seeds 180–182, which decided the default (docs/dial-default.md):
/// `cargo test --release --test rotation dial_on_fresh -- --ignored --nocapture`.
#[test]
#[ignore]
fn dial_on_fresh_seeds_turns_cube_cylinder_and_prism_for_ten_seconds() {
    assert_every_shape_turns(ControllerKind::Dial, 180..183, &[], 8);
}

/// A short closed-loop check of DIAL-MPC at its default (2 s, one seed, ≈ 15–30 s of wall time): it
/// keeps fingertips on the cube and turns it the +z way without dropping it — where the reference's settings on
/// the planning model let the fingers leave the cube (0.05 mean contacts over 10 s). Measured +1.44 rad with
/// 1.51 mean contacts; 2 s rather than 1 because the 128-sample default has only begun to turn at 1 s (+0.23 rad,
/// 0.80 contacts on this seed).
#[test]
fn dial_starts_turning_the_cube() {
    let r = episode_of(ControllerKind::Dial, "cube", 100, 0, &[]);
    assert!(
        !r.dropped && r.rotation_z_rad > 0.3 && r.mean_contacts >= 1.0,
        "rotation {} rad, dropped {}, mean contacts {}",
        r.rotation_z_rad,
        r.dropped,
        r.mean_contacts
    );
}

/// Cube, cylinder and prism × `seeds`, 10 s each, `controller` at the default settings with `set` on top: at least
/// `passing` of the episodes ≥ 2.5 rad without a drop, and the mean ≥ 4 rad.
fn assert_every_shape_turns(
    controller: ControllerKind,
    seeds: std::ops::Range<u64>,
    set: &[&str],
    passing: usize,
) {
    let mut results = Vec::new();
    for object in ["cube", "cylinder", "prism"] {
        for seed in seeds.clone() {
            results.push(episode_of(controller, object, 500, seed, set));
        }
    }
    let mean = results.iter().map(|r| r.rotation_z_rad).sum::<f64>() / results.len() as f64;
    let passes = results
        .iter()
        .filter(|r| !r.dropped && r.rotation_z_rad >= 2.5)
        .count();
    assert!(
        passes >= passing && mean >= 4.0,
        "{controller:?}: {passes}/{} episodes turned ≥ 2.5 rad without a drop (needed {passing}); mean {mean:.2} rad",
        results.len()
    );
}

/// Non-inferiority margin of the planning model against the world model (rad over 10 s): a tenth of MPPI's
/// mean rotation on these episodes (5.4 rad).
const PLANNING_MARGIN_RAD: f64 = 0.54;

/// Planning on the planning model is non-inferior to planning on the world model at [`PLANNING_MARGIN_RAD`]
/// (the paired 95 % interval's lower end above −margin), on the same 9 episodes of 10 s (cube, cylinder,
/// prism × seeds 40–42). About 15 minutes on two cores:
/// `cargo test --release --test rotation planning_model -- --ignored --nocapture`. It does not hold today: every
/// recorded 10-s comparison's lower end lies between −0.97 and −1.46 rad (docs/method.md), so the planning model
/// is a cost saving with a measured price, not a free one.
#[test]
#[ignore]
fn planning_model_is_non_inferior_to_the_world_model() {
    let (mut world, mut plan) = (Vec::new(), Vec::new());
    for object in ["cube", "cylinder", "prism"] {
        for seed in 40..43 {
            let world_options = [
                "plan.dt=0.005",
                "plan.iterations=100",
                "plan.ls_iterations=50",
            ];
            world.push(episode(object, 500, seed, &world_options).rotation_z_rad);
            plan.push(episode(object, 500, seed, &["plan.dt=0.01"]).rotation_z_rad);
        }
    }
    let d = paired_t(&plan, &world).unwrap();
    eprintln!("planning − world model: {d:?}");
    assert!(
        d.non_inferior(PLANNING_MARGIN_RAD),
        "worse by up to {:.2} rad, margin {PLANNING_MARGIN_RAD}: {d:?}",
        -d.lo
    );
}
