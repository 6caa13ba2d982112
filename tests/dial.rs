//! DIAL-MPC: the annealing schedule, the frozen first node, the normalised weights, and control of a small problem.

mod common;
use dexco::control::Controller;
use dexco::control::dial::{Dial, DialConfig, normalized_weights};
use dexco::rollout::{RolloutEngine, StepReward};
use dexco::settings::{ControllerKind, Settings};
use dexco::task::{Task, TaskConfig};

#[test]
fn sigma_schedule_equals_the_formula() {
    let c = DialConfig {
        sigma: 0.8,
        horizon_factor: 0.9,
        trajectory_factor: 0.5,
        nodes: 4,
        ..DialConfig::default()
    };
    for node in 0..=4 {
        for it in 0..4 {
            let expected = 0.8 * 0.9f64.powi(4 - node as i32) * 0.5f64.powi(it as i32);
            assert!((c.sigma_at(node, it) - expected).abs() < 1e-15);
        }
    }
    // The defaults: hdf 1 gives the same σ on every node; tdf 0.5 halves it per iteration; dexco's σ is half
    // the reference's.
    let d = DialConfig::default();
    assert_eq!(
        (d.sigma_at(0, 0), d.sigma_at(4, 1), d.sigma_at(2, 2)),
        (0.5, 0.25, 0.125)
    );
    let r = DialConfig::reference();
    assert_eq!((r.samples, r.sigma_at(0, 0)), (2048, 1.0));
    assert_eq!(
        DialConfig {
            samples: 2048,
            sigma: 1.0,
            ..d
        },
        r,
        "the default differs from the reference's settings in more than samples and σ"
    );
}

#[test]
fn weights_of_known_rewards_equal_the_normalised_softmax() {
    let r = [1.0, 2.0, 3.0];
    let (mean, std) = (2.0, (2.0f64 / 3.0).sqrt());
    let logits: Vec<f64> = r.iter().map(|x| (x - mean) / std / 0.5).collect();
    let z: f64 = logits.iter().map(|l| l.exp()).sum();
    let w = normalized_weights(&r, 0.5);
    for k in 0..3 {
        assert!((w[k] - logits[k].exp() / z).abs() < 1e-12, "{w:?}");
    }
    assert_eq!(normalized_weights(&[4.0, 4.0], 0.05), vec![0.5, 0.5]);
}

#[test]
fn a_diverged_sample_is_left_out_of_dials_normalisation() {
    // DIAL passes a diverged rollout's reward as NaN: the others are weighed as if it had not been drawn.
    let with = normalized_weights(&[1.0, 2.0, 3.0, f64::NAN], 0.5);
    let without = normalized_weights(&[1.0, 2.0, 3.0], 0.5);
    assert_eq!(with[3], 0.0);
    for k in 0..3 {
        assert!((with[k] - without[k]).abs() < 1e-15, "{with:?}");
    }
    // Scored at −1e9 inside the normalisation instead, it would flatten the others' weights to near-uniform.
    let inflated = normalized_weights(&[1.0, 2.0, 3.0, -1.0e9], 0.5);
    assert!(
        (inflated[2] - inflated[0]).abs() < 1e-6 && without[2] > 0.8,
        "{inflated:?}"
    );
    assert_eq!(normalized_weights(&[f64::NAN; 2], 0.5), vec![0.0, 0.0]);
}

#[test]
fn node_zero_is_unchanged_by_an_update_and_controls_stay_in_range() {
    let scene = common::cube_scene();
    let task = Task::new(&scene, TaskConfig::default());
    let engine = RolloutEngine::new(&scene, &task, 2);
    let mut dial = Dial::new(
        DialConfig {
            samples: 16,
            iterations_init: 1,
            ..DialConfig::default()
        },
        16,
    );
    dial.reset(&scene.home.ctrl, 9);
    let mut sim = scene.sim_at_home();
    let mut state = Vec::new();
    sim.save_state(&mut state);
    let u = dial.act(&engine, &state, &scene.home.ctrl);
    let range = scene.model.actuator_ctrlrange();
    for (a, v) in u.iter().enumerate() {
        assert!(*v >= range[2 * a] && *v <= range[2 * a + 1]);
    }
    sim.ctrl_mut().copy_from_slice(&u);
    sim.step_n(4);
    sim.save_state(&mut state);
    let before = dial.plan()[..16].to_vec();
    let w = dial.diffuse(&engine, &state, &u, 0);
    assert_eq!(&dial.plan()[..16], before.as_slice(), "node 0 moved");
    assert_ne!(
        &dial.plan()[16..],
        &before.repeat(4)[..],
        "later nodes should move"
    );
    assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    assert_eq!(w.len(), 17, "N samples plus the current plan");
}

#[test]
fn dial_drives_one_joint_to_its_target() {
    let scene = common::cube_scene();
    let config = DialConfig {
        samples: 32,
        horizon: 10,
        sigma: 0.3,
        iterations_init: 3,
        ..DialConfig::default()
    };
    let cost = common::drive_joint(&scene, &mut Dial::new(config, scene.model.nu()));
    assert!(cost < 2.5, "cost {cost}");
}

#[test]
fn evaluate_runs_dial_and_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.json");
    let o = common::dexco_command()
        .args([
            "evaluate",
            "--controller",
            "dial",
            "--set",
            "dial.samples=8",
            "--set",
            "dial.iterations_init=2",
        ])
        .args(["--set", "episode.steps=4", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["controller"]["name"], "dial");
    assert_eq!(v["controller"]["settings"]["samples"], 8);
    // 4 control steps × 2 iterations (the first step's iterations_init is 2 here too) of 9 rollouts × 21 steps ×
    // 4 physics steps at most (fewer when a rollout drops the cube and stops early).
    let steps = v["episodes"][0]["sim_steps"].as_u64().unwrap();
    assert!(steps > 16 && steps <= 16 + 8 * 9 * 21 * 4, "{steps}");
}

/// DIAL-MPC planning on the coarse planning model (dt 0.01, 2 physics steps per control step) still controls the
/// world (dt 0.005): it drives one joint 0.5 rad to its target, as on the world model.
#[test]
fn dial_on_the_planning_model_drives_the_world_joint_to_its_target() {
    let scene = common::cube_scene();
    let plan = common::coarse_plan(&scene.model);
    let j = scene.ids.hand_qpos[5];
    let objective = common::JointTarget {
        qpos: j,
        target: scene.home.qpos[j] - 0.5,
    };
    let engine = RolloutEngine::with_plan(&scene, &plan, &objective, 2);
    assert_eq!(engine.substeps(), 2);
    let mut dial = Dial::new(
        DialConfig {
            samples: 32,
            horizon: 10,
            sigma: 0.3,
            iterations_init: 3,
            ..DialConfig::default()
        },
        scene.model.nu(),
    );
    dial.reset(&scene.home.ctrl, 0);
    let mut sim = scene.sim_at_home();
    let u = common::closed_loop(&mut sim, &mut dial, &engine, &scene.home.ctrl, 40);
    let cost = -objective.step_reward(&sim, &u, &u).0;
    assert!(cost < 2.5, "cost {cost} (250 at the start)");
}

/// DIAL-MPC draws all its samples' noise from one seeded generator before the rollouts run, so an episode does not
/// depend on how many threads share the rollouts: long studies run one process per core (`--set threads=1`) and must
/// compare with runs at the default thread count.
#[test]
fn dial_results_are_identical_whatever_the_thread_count() {
    let mut settings = Settings {
        dial: DialConfig {
            samples: 16,
            horizon: 8,
            iterations_init: 2,
            ..DialConfig::default()
        },
        ..Settings::default()
    };
    settings.episode.steps = 6;
    common::assert_thread_count_independent(&common::cube_scene(), ControllerKind::Dial, &settings);
}
