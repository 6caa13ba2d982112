//! Helpers shared by the integration tests: every test file takes them with `mod common;` (each uses a part,
//! hence `allow(dead_code)`).
#![allow(dead_code)]

pub mod pg_server;
pub mod reference;
pub mod tiny;

use dexco::control::Controller;
use dexco::rollout::{PlanConfig, PlanModel, RolloutEngine, StepReward, substeps_for};
use dexco::scene::Scene;
use dexco::sim::{Model, Sim};
use std::process::Command;

/// The coarse planning model the tests plan on: `model` stepped at dt 0.01 (2 physics steps per control step), its
/// solver limits the world's. Spelled out rather than `PlanConfig::default()` so that the tests keep testing this
/// model whatever the default becomes.
pub fn coarse_plan(model: &Model) -> PlanModel {
    let config = PlanConfig {
        dt: 0.01,
        ..PlanConfig::world()
    };
    PlanModel::new(model, &config).unwrap()
}

/// The baseline hand holding the 5 cm cube: the scene most tests start from.
pub fn cube_scene() -> Scene {
    Scene::build(
        &dexco::design::Design::baseline(),
        &dexco::scene::ObjectSpec::cube(),
    )
    .unwrap()
}

/// A pending row of stage 2 (step `step`): the baseline hand under MPPI at `settings` on the cube, seed
/// `seed` — for tests that fill a store by hand for workers to evaluate.
pub fn pending_cube_row(
    step: i64,
    seed: u64,
    settings: &dexco::settings::Settings,
) -> dexco::store::Evaluation {
    pending_cube_row_of(step, seed, settings, &dexco::design::Design::baseline())
}

/// [`pending_cube_row`] of another design (a hand file's baseline, say).
pub fn pending_cube_row_of(
    step: i64,
    seed: u64,
    settings: &dexco::settings::Settings,
    design: &dexco::design::Design,
) -> dexco::store::Evaluation {
    dexco::store::Evaluation {
        search: dexco::protocol::SearchId::Stage2,
        step,
        stage: 1,
        design: design.clone(),
        seeds: vec![seed],
        objects: vec!["cube".into()],
        controller: dexco::protocol::ControllerJob {
            kind: dexco::settings::ControllerKind::Mppi,
            settings: settings.clone(),
        },
        objective: dexco::protocol::Objective::Rotation,
        ..dexco::store::Evaluation::default()
    }
}

/// `dexco evaluate --hand HAND --object cube --set episode.steps=STEPS`, seed 0: the episode's rotation (rad)
/// and whether it dropped the cube.
pub fn mppi_on_the_cube(hand: &std::path::Path, steps: usize) -> (f64, bool) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("e.json");
    let (code, _, err) = dexco(&[
        "evaluate",
        "--hand",
        hand.to_str().unwrap(),
        "--object",
        "cube",
        "--set",
        &format!("episode.steps={steps}"),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let e = &v["episodes"][0];
    let (rot, dropped) = (
        e["rotation_z_rad"].as_f64().unwrap(),
        e["dropped"].as_bool().unwrap(),
    );
    eprintln!(
        "{}: cube, MPPI {steps} steps, seed 0: {rot:+.2} rad, dropped {dropped}",
        hand.display()
    );
    (rot, dropped)
}

/// The `dexco` binary built with the tests.
pub const DEXCO_BIN: &str = env!("CARGO_BIN_EXE_dexco");

/// A command running the `dexco` binary, for tests that set its environment, stdin or kill it.
pub fn dexco_command() -> Command {
    Command::new(DEXCO_BIN)
}

/// Runs the `dexco` binary to the end: (exit code, stdout, stderr).
pub fn dexco(args: &[&str]) -> (i32, String, String) {
    let out = dexco_command().args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// Runs `steps` control steps of `controller` in closed loop on `sim`, as an episode does: each step the
/// controller plans from the saved state (`u_prev` the control applied before the first) and its control is held
/// for the world's physics steps of one control period. Returns the last control applied (`u_prev` if none).
pub fn closed_loop(
    sim: &mut Sim,
    controller: &mut dyn Controller,
    engine: &RolloutEngine,
    u_prev: &[f64],
    steps: usize,
) -> Vec<f64> {
    let substeps = substeps_for(sim.model().timestep());
    let mut state = Vec::new();
    let mut u_prev = u_prev.to_vec();
    for _ in 0..steps {
        sim.save_state(&mut state);
        let u = controller.act(engine, &state, &u_prev);
        sim.ctrl_mut().copy_from_slice(&u);
        sim.step_n(substeps);
        u_prev = u;
    }
    u_prev
}

/// A small problem: drive one joint to a target; reward −1000·(q − target)² per control step.
pub struct JointTarget {
    pub qpos: usize,
    pub target: f64,
}

impl StepReward for JointTarget {
    fn step_reward(&self, sim: &Sim, _u: &[f64], _p: &[f64]) -> (f64, bool) {
        (
            -1000.0 * (sim.qpos()[self.qpos] - self.target).powi(2),
            false,
        )
    }
}

/// Drives joint mfj1 0.5 rad from home with `controller` for 40 control steps; returns the final cost
/// (250 at the start).
pub fn drive_joint(scene: &Scene, controller: &mut dyn Controller) -> f64 {
    let j = 5;
    let home = scene.home.qpos[scene.ids.hand_qpos[j]];
    let objective = JointTarget {
        qpos: scene.ids.hand_qpos[j],
        target: home - 0.5,
    };
    let engine = RolloutEngine::new(scene, &objective, 2);
    controller.reset(&scene.home.ctrl, 0);
    let mut sim = scene.sim_at_home();
    let u = closed_loop(&mut sim, controller, &engine, &scene.home.ctrl, 40);
    // The cost reads only the joint's position, not the controls.
    let cost = -objective.step_reward(&sim, &u, &u).0;
    eprintln!("joint-target cost: start 250, after 40 steps {cost}");
    cost
}

/// Checks that a controller gives one episode whatever the thread count: the same episode at 1 and 2 threads has
/// the same return, rotation, terms and physics steps, and another seed samples other noise.
pub fn assert_thread_count_independent(
    scene: &Scene,
    kind: dexco::settings::ControllerKind,
    settings: &dexco::settings::Settings,
) {
    let episode = |threads: usize, seed: u64| {
        let mut s = settings.clone();
        s.threads = threads;
        dexco::evaluation::Episode::new(scene, kind, &s, seed)
            .run(&mut dexco::evaluation::Unobserved)
    };
    let (a, b) = (episode(1, 3), episode(2, 3));
    assert_eq!(a.return_, b.return_);
    assert_eq!(a.rotation_z_rad, b.rotation_z_rad);
    assert_eq!(a.terms, b.terms);
    assert_eq!(a.sim_steps, b.sim_steps);
    let c = episode(1, 4);
    assert_ne!(a.return_, c.return_, "another seed samples other noise");
}

/// The object's largest displacement (m) and rotation (rad) over `seconds` from the settled state, the hand
/// holding its home posture; asserts the simulation did not diverge.
pub fn max_deviation_over(scene: &Scene, seconds: f64) -> (f64, f64) {
    let mut sim = scene.sim_at_home();
    let o = scene.ids.object_qpos;
    let q0 = sim.qpos()[o..o + 7].to_vec();
    let (mut dmax, mut amax) = (0.0f64, 0.0f64);
    for _ in 0..(seconds / scene.model.timestep()).round() as usize {
        sim.step();
        let q = &sim.qpos()[o..o + 7];
        dmax = dmax
            .max(((q[0] - q0[0]).powi(2) + (q[1] - q0[1]).powi(2) + (q[2] - q0[2]).powi(2)).sqrt());
        let dot = (q[3] * q0[3] + q[4] * q0[4] + q[5] * q0[5] + q[6] * q0[6])
            .abs()
            .min(1.0);
        amax = amax.max(2.0 * dot.acos());
    }
    assert!(sim.divergence().is_none());
    (dmax, amax)
}
