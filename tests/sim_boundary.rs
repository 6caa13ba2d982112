//! The MuJoCo boundary (src/sim/): saved states replay bit for bit, a diverging simulation is detected and
//! cleared, and MuJoCo's `mju_error` inside an evaluation becomes that evaluation's `failed` status with MuJoCo's
//! message while the process goes on.

mod common;
use dexco::design::Design;
use dexco::evaluation::{Episode, Unobserved};
use dexco::metrics::Status;
use dexco::scene::{ObjectSpec, Scene};
use dexco::settings::{ControllerKind, Settings};
use dexco::sim::{Model, Sim};

/// The baseline cube scene's MJCF with MuJoCo's arena cut to `memory`: too small for the contacts' solver stack.
fn small_memory_model(scene: &Scene, memory: &str) -> Model {
    let xml = scene.to_xml().replacen(
        "<compiler",
        &format!("<size memory=\"{memory}\"/>\n  <compiler"),
        1,
    );
    Model::from_xml(&xml).expect("the small-memory scene compiles")
}

fn short_settings() -> Settings {
    let mut s = Settings::default();
    for kv in [
        "mppi.samples=6",
        "mppi.horizon=8",
        "episode.steps=5",
        "threads=2",
    ] {
        s.set(kv).unwrap();
    }
    s
}

#[test]
fn mujoco_errors_are_contained_and_leave_no_trace() {
    let scene = Scene::build(&Design::baseline(), &ObjectSpec::cube()).unwrap();
    let settings = short_settings();
    let before = Episode::new(&scene, ControllerKind::Mppi, &settings, 3).run(&mut Unobserved);
    assert_eq!(before.status, Status::Ok, "{:?}", before.error);

    // A raw step: the error comes back as MuJoCo's message instead of ending the process.
    let small = small_memory_model(&scene, "20K");
    let err = dexco::sim::contain(|| {
        let mut sim = Sim::new(&small);
        scene.reset_to_home(&mut sim);
        sim.step_n(50);
    })
    .expect_err("a 20 KB arena cannot hold the contact solver's stack");
    assert!(err.0.contains("mj_stackAlloc"), "{err}");

    // Settling a scene on it: the build fails with the message, no panic.
    let built = Scene::from_model(
        dexco::hands::HandSpec::allegro(),
        small_memory_model(&scene, "20K"),
        &Design::baseline(),
        &ObjectSpec::cube(),
    );
    let e = built
        .err()
        .expect("the scene cannot settle in 20 KB")
        .to_string();
    assert!(
        e.contains("MuJoCo error") && e.contains("mj_stackAlloc"),
        "{e}"
    );

    // Whole episodes, on two rollout threads, again and again: each is `failed` with MuJoCo's message.
    let mut broken = Scene::build(&Design::baseline(), &ObjectSpec::cube()).unwrap();
    broken.model = small_memory_model(&scene, "20K");
    for seed in 0..10 {
        let r = Episode::new(&broken, ControllerKind::Mppi, &settings, seed).run(&mut Unobserved);
        assert_eq!(r.status, Status::Failed);
        let msg = r.error.unwrap_or_default();
        assert!(msg.contains("mj_stackAlloc"), "{msg}");
    }

    // Nothing is left behind: the same episode as before the errors gives exactly the same result.
    let after = Episode::new(&scene, ControllerKind::Mppi, &settings, 3).run(&mut Unobserved);
    assert_eq!(after.status, Status::Ok);
    assert_eq!(before.return_, after.return_);
    assert_eq!(before.rotation_z_rad, after.rotation_z_rad);
}

#[test]
fn saved_states_replay_identically() {
    let s = common::cube_scene();
    let mut sim = s.sim_at_home();
    let mut start = Vec::new();
    sim.save_state(&mut start);
    let run = |sim: &mut Sim| {
        for i in 0..200 {
            sim.ctrl_mut()[i % 16] += 0.01;
            sim.step();
        }
        sim.qpos().to_vec()
    };
    let first = run(&mut sim);
    sim.restore_state(&start).unwrap();
    let second = run(&mut sim);
    assert_eq!(first, second);
    assert!(sim.restore_state(&start[1..]).is_err());
}

#[test]
fn divergence_is_detected_and_cleared() {
    let s = common::cube_scene();
    let mut sim = s.sim_at_home();
    assert!(sim.divergence().is_none());
    sim.qvel_mut()[0] = f64::NAN;
    sim.step();
    assert!(
        sim.divergence().is_some(),
        "a NaN velocity must be reported"
    );
    sim.clear_warnings();
    s.reset_to_home(&mut sim);
    sim.step();
    assert!(sim.divergence().is_none());
}
