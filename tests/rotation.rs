//! The evaluator turns every shape: MPPI at the stage-2 settings (and DIAL-MPC at its defaults) on the baseline
//! hand, `default` preset.

use dexco::config::{ControllerKind, Preset};
use dexco::episode::EpisodeResult;
use dexco::evaluate;
use dexco::scene::{ObjectSpec, Scene};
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
    let r = evaluate::episode_on(&scene, controller, &settings, seed, &mut |_| {});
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

/// The every-shape target: cube, cylinder and prism, 3 verdict seeds each (40–42, never tuned on), 10 s: each ≥ 2.5 rad
/// without a drop and the mean ≥ 4 rad. About 4–10 minutes on two cores:
/// `cargo test --release --test rotation every_shape -- --ignored --nocapture`. On the default of 2026-12-15
/// (σ 0.1, w_finger 500, w_center 100) it failed, 5/9 and a mean of 2.61 rad; on the default of 2026-12-16
/// (w_center 10⁵, ω_target 0.7) it passes, 9/9 and 5.40 rad (docs/rotation-log.md, part 6).
#[test]
#[ignore]
fn every_shape_turns_for_ten_seconds() {
    assert_every_shape_turns(ControllerKind::Mppi);
}

/// DIAL-MPC at the reference implementation's defaults (2048 samples, σ 1.0, on the planning model) held to the
/// every-shape target on
/// the same 9 episodes. About 7 hours on two cores (each episode ~83 M physics steps):
/// `cargo test --release --test rotation dial_turns -- --ignored --nocapture`. On the default of 2026-12-16 it
/// fails: the cube and the prism stall below 1.4 rad on all six of their episodes (docs/rotation-log.md, parts 7
/// to 9), while the cylinder turns further than under MPPI.
#[test]
#[ignore]
fn dial_turns_cube_cylinder_and_prism_for_ten_seconds() {
    assert_every_shape_turns(ControllerKind::Dial);
}

/// The every-shape verdict for `controller`: cube, cylinder and prism × seeds 40–42, 10 s each, every episode ≥ 2.5 rad
/// without a drop and the mean ≥ 4 rad.
fn assert_every_shape_turns(controller: ControllerKind) {
    let mut results = Vec::new();
    for object in ["cube", "cylinder", "prism"] {
        for seed in 40..43 {
            results.push(episode_of(controller, object, 500, seed, &[]));
        }
    }
    let mean = results.iter().map(|r| r.rotation_z_rad).sum::<f64>() / results.len() as f64;
    let passes = results
        .iter()
        .filter(|r| !r.dropped && r.rotation_z_rad >= 2.5)
        .count();
    assert!(
        passes == results.len() && mean >= 4.0,
        "{controller:?}: {passes}/9 episodes turned ≥ 2.5 rad without a drop; mean {mean:.2} rad"
    );
}

/// The planning-model check: planning on the planning model is not worse than planning on the world model, paired on the
/// same 9 episodes of 10 s (cube, cylinder, prism × seeds 40–42). About 15 minutes on two cores:
/// `cargo test --release --test rotation planning_model -- --ignored --nocapture`.
#[test]
#[ignore]
fn planning_model_is_not_worse_than_the_world_model() {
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
    assert!(d.not_worse(), "{d:?}");
}
