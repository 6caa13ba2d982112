//! The task's reward on hand-made states, MPPI's behaviour, determinism, and closed-loop evaluation.

mod common;
use common::dexco;
use dexco::control::Controller;
use dexco::control::mppi::{Mppi, MppiConfig};
use dexco::design::Design;
use dexco::evaluation::{Episode, Unobserved};
use dexco::metrics::Status;
use dexco::rollout::{PlanConfig, PlanModel, RolloutEngine};
use dexco::settings::{ControllerKind, Settings};
use dexco::task::{Task, TaskConfig};

#[test]
fn object_at_rest_on_the_palm_scores_only_the_velocity_gap() {
    let scene = common::cube_scene();
    let task = Task::new(&scene, TaskConfig::paper());
    let sim = scene.sim_at_home();
    let obs = task.observe(&sim);
    let u = scene.home.ctrl.clone();
    let r = task.reward(&obs, &u, &u);
    // Resting: the contact forces carry the weight, so the unbalanced force is ~0 (the weight alone is 0.98 N).
    let f = (obs.f_ext[0].powi(2) + obs.f_ext[1].powi(2) + obs.f_ext[2].powi(2)).sqrt();
    assert!(f < 0.05, "unbalanced force at rest: {f} N");
    assert!(r.center > -0.01, "center term {}", r.center);
    assert!(
        (r.ang + 50.0).abs() < 0.5,
        "ω = 0 against a 0.5 rad/s target costs 100·0.5: {}",
        r.ang
    );
    assert_eq!(r.smooth, 0.0);
    assert!(r.twist.abs() < 0.1);
    assert!(!task.dropped(&obs));
    // At home every fingertip is within the margin, so the finger term is zero.
    assert_eq!(r.finger, 0.0, "tip distances {:?}", obs.tip_distance);
}

#[test]
fn a_spinning_object_earns_the_twist_and_pays_the_gap() {
    let scene = common::cube_scene();
    let task = Task::new(&scene, TaskConfig::paper());
    let mut sim = scene.sim_at_home();
    let d = scene.ids.object_dof;
    sim.qvel_mut()[d + 3..d + 6].copy_from_slice(&[0.0, 0.0, 2.0]);
    sim.forward();
    let obs = task.observe(&sim);
    assert!((obs.omega[2] - 2.0).abs() < 0.02, "{:?}", obs.omega);
    let u = scene.home.ctrl.clone();
    let mut u2 = u.clone();
    u2[0] += 0.3;
    u2[1] -= 0.4;
    let r = task.reward(&obs, &u2, &u);
    assert!((r.twist - 100.0).abs() < 1.0, "twist {}", r.twist);
    assert!((r.ang + 150.0).abs() < 2.0, "ang {}", r.ang);
    assert!(
        (r.smooth + 10.0 * 0.5).abs() < 1e-9,
        "‖(0.3, −0.4)‖ = 0.5 → −5: {}",
        r.smooth
    );
}

#[test]
fn fingertips_touching_count_and_far_fingertips_pay() {
    let scene = common::cube_scene();
    let task = Task::new(&scene, TaskConfig::paper());
    let mut sim = scene.sim_at_home();
    // Put the cube against the first finger's tip: its −x face 1 mm into the tip capsule.
    let tip = sim.site_pos(scene.ids.tip_sites[0]);
    let o = scene.ids.object_qpos;
    sim.qpos_mut()[o..o + 3].copy_from_slice(&[
        tip[0] - 0.012 + 0.001 + 0.025 + 0.0,
        tip[1],
        tip[2],
    ]);
    sim.forward();
    let obs = task.observe(&sim);
    assert!(obs.n_contact >= 1, "{obs:?}");
    assert_eq!(obs.tip_distance[0], 0.0);
    let u = scene.home.ctrl.clone();
    assert!(task.reward(&obs, &u, &u).contact >= 50.0);
    // Lift the cube 10 cm: every tip is ~10 cm away and pays 20 per metre beyond the 1 cm margin.
    sim.qpos_mut()[o..o + 3].copy_from_slice(&[0.0, 0.0, 0.3]);
    sim.forward();
    let obs = task.observe(&sim);
    let expected: f64 = obs.tip_distance.iter().map(|d| -20.0 * (d - 0.01)).sum();
    let r = task.reward(&obs, &u, &u);
    assert!(obs.tip_distance.iter().all(|d| *d > 0.15));
    assert!((r.finger - expected).abs() < 1e-12);
    assert_eq!(obs.n_contact, 0);
    // 0.3 m up is not a drop (drops are below the palm or far sideways); 0.2 m sideways is.
    assert!(!task.dropped(&obs));
    sim.qpos_mut()[o..o + 3].copy_from_slice(&[0.2, 0.0, 0.03]);
    sim.forward();
    assert!(task.dropped(&task.observe(&sim)));
}

fn small_settings() -> Settings {
    let mut s = Settings {
        mppi: MppiConfig {
            samples: 8,
            horizon: 10,
            ..MppiConfig::default()
        },
        ..Settings::default()
    };
    s.episode.steps = 6;
    s
}

#[test]
fn results_are_identical_whatever_the_thread_count() {
    common::assert_thread_count_independent(
        &common::cube_scene(),
        ControllerKind::Mppi,
        &small_settings(),
    );
}

#[test]
fn controls_stay_in_the_control_range_even_with_wild_noise() {
    let scene = common::cube_scene();
    let task = Task::new(&scene, TaskConfig::default());
    let engine = RolloutEngine::new(&scene, &task, 2);
    for knots in [0, 4] {
        let mut mppi = Mppi::new(
            MppiConfig {
                samples: 8,
                horizon: 8,
                sigma: 1.5,
                knots,
                ..MppiConfig::default()
            },
            16,
        );
        mppi.reset(&scene.home.ctrl, 1);
        let mut sim = scene.sim_at_home();
        let mut state = Vec::new();
        let mut u_prev = scene.home.ctrl.clone();
        let range = scene.model.actuator_ctrlrange();
        for _ in 0..5 {
            sim.save_state(&mut state);
            let u = mppi.act(&engine, &state, &u_prev);
            for (a, v) in u.iter().enumerate() {
                assert!(
                    *v >= range[2 * a] && *v <= range[2 * a + 1],
                    "actuator {a}: {v}"
                );
            }
            for (i, v) in mppi.nominal_controls().iter().enumerate() {
                let a = i % 16;
                assert!(*v >= range[2 * a] - 1e-12 && *v <= range[2 * a + 1] + 1e-12);
            }
            sim.ctrl_mut().copy_from_slice(&u);
            sim.step_n(4);
            u_prev = u;
        }
    }
}

#[test]
fn mppi_drives_one_joint_to_its_target() {
    let scene = common::cube_scene();
    let config = MppiConfig {
        samples: 16,
        horizon: 15,
        sigma: 0.1,
        knots: 4,
        ..MppiConfig::default()
    };
    let cost = common::drive_joint(&scene, &mut Mppi::new(config, scene.model.nu()));
    assert!(
        cost < 2.5,
        "cost {cost} (error {} rad)",
        (cost / 1000.0).sqrt()
    );
}

#[test]
fn evaluate_writes_the_metrics_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.json");
    let (code, stdout, err) = dexco(&[
        "evaluate",
        "--object",
        "prism",
        "--episodes",
        "2",
        "--seed",
        "5",
        "--set",
        "mppi.samples=4",
        "--set",
        "mppi.horizon=6",
        "--set",
        "episode.steps=5",
        "--param",
        "tip_friction=0.7",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("summary (default preset):"), "{stdout}");
    assert_eq!(v_preset(&out), "default");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["design"]["tip_friction"], 0.7);
    assert_eq!(v["controller"]["name"], "mppi");
    assert_eq!(v["controller"]["settings"]["samples"], 4);
    let eps = v["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 2);
    assert_eq!(eps[1]["seed"], 6);
    for key in [
        "return",
        "mean_reward",
        "rotation_z_rad",
        "mean_omega_z",
        "dropped",
        "time_to_drop_s",
        "mean_contacts",
        "sim_steps",
        "wall_s",
        "terms",
        "status",
    ] {
        assert!(eps[0].get(key).is_some(), "missing {key}");
    }
    // The episode's own 5 × 4 physics steps plus the rollouts' (at most 4 samples × 6 steps × 4 per control step;
    // fewer when a rollout drops the object and stops early).
    let sim_steps = eps[0]["sim_steps"].as_u64().unwrap();
    assert!(
        sim_steps > 5 * 4 * 5 && sim_steps <= 5 * 4 * (4 * 6 + 1),
        "{sim_steps}"
    );
    assert_eq!(v["summary"]["episodes"], 2);
}

fn v_preset(path: &std::path::Path) -> String {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v["preset"].as_str().unwrap_or_default().to_string()
}

/// The paper's reference hand (no armature) diverges at kp = 200 without damping; with the baseline's armature
/// the same gains stay stable, so the test uses the `paper` preset's hand.
#[test]
fn a_diverging_design_is_reported_not_fatal() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.json");
    let (code, _, err) = dexco(&[
        "evaluate",
        "--preset",
        "paper",
        "--param",
        "kp=200",
        "--param",
        "kv=0",
        "--param",
        "joint_damping=0",
        "--set",
        "mppi.samples=4",
        "--set",
        "mppi.horizon=5",
        "--set",
        "episode.steps=20",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["episodes"][0]["status"], "diverged", "{v}");
    assert_eq!(v["summary"]["diverged"], 1);
}

#[test]
fn bad_settings_get_one_line_and_exit_code_2() {
    for (args, needle) in [
        (vec!["evaluate", "--set", "mppi.samples=0"], "mppi.samples"),
        (vec!["evaluate", "--set", "mppi.smaples=3"], "unknown key"),
        (vec!["evaluate", "--objects", "set99"], "unknown object set"),
        (vec!["evaluate", "--param", "kv=-1"], "out of range"),
    ] {
        let (code, _, err) = dexco(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains(needle) && err.trim().lines().count() == 1,
            "{args:?}: {err}"
        );
    }
}

#[test]
fn status_of_a_normal_episode_is_ok() {
    let scene = common::cube_scene();
    let r = Episode::new(&scene, ControllerKind::Mppi, &small_settings(), 0).run(&mut Unobserved);
    assert_eq!(r.status, Status::Ok);
    assert_eq!(r.steps, 6);
    let sum = r.terms.total() + r.drop_fill;
    assert!((sum - r.return_).abs() < 1e-9 * r.return_.abs().max(1.0));
}

/// Planning on a copy of the world model with the world's own options is planning on the world model: the same
/// episode to the last bit. (So any difference a coarser planning model makes is the options', not the copy's.)
#[test]
fn a_planning_model_with_the_world_options_plans_exactly_as_the_world() {
    let scene = common::cube_scene();
    let mut s = small_settings();
    s.plan = PlanConfig::world();
    let via_plan = Episode::new(&scene, ControllerKind::Mppi, &s, 5).run(&mut Unobserved);
    let task = Task::new(&scene, s.reward.clone());
    let engine = RolloutEngine::new(&scene, &task, 2);
    let mut mppi = Mppi::new(s.mppi.clone(), 16);
    let direct = Episode::with_controller(&scene, &mut mppi, &s, 5)
        .on_engine(&task, &engine)
        .run(&mut Unobserved);
    assert_eq!(via_plan.return_, direct.return_);
    assert_eq!(via_plan.rotation_z_rad, direct.rotation_z_rad);
    assert_eq!(via_plan.sim_steps, direct.sim_steps);
}

/// With plan.dt = 0.01 the rollouts take two physics steps per control step while the world keeps four; the
/// episode stays deterministic whatever the thread count, and differs from planning on the world model.
#[test]
fn a_coarse_planning_model_halves_the_rollout_steps_and_stays_deterministic() {
    let scene = common::cube_scene();
    let mut s1 = small_settings();
    s1.set("plan.dt=0.01").unwrap();
    s1.threads = 1;
    let mut s2 = s1.clone();
    s2.threads = 2;
    let a = Episode::new(&scene, ControllerKind::Mppi, &s1, 3).run(&mut Unobserved);
    let b = Episode::new(&scene, ControllerKind::Mppi, &s2, 3).run(&mut Unobserved);
    assert_eq!(
        (a.return_, a.rotation_z_rad, a.sim_steps),
        (b.return_, b.rotation_z_rad, b.sim_steps)
    );
    let mut on_world = small_settings();
    on_world.plan = PlanConfig::world();
    let world = Episode::new(&scene, ControllerKind::Mppi, &on_world, 3).run(&mut Unobserved);
    assert_ne!(
        a.return_, world.return_,
        "the planning model's rollouts are not the world's"
    );
    let plan = PlanModel::new(&scene.model, &s1.plan).unwrap();
    assert_eq!((plan.substeps, plan.model.timestep()), (2, 0.01));
    // An objective that never ends a rollout: 3 sequences × 10 control steps × 2 physics steps.
    let objective = common::JointTarget {
        qpos: scene.ids.hand_qpos[5],
        target: 0.0,
    };
    let engine = RolloutEngine::with_plan(&scene, &plan, &objective, 2);
    let mut start = Vec::new();
    scene.sim_at_home().save_state(&mut start);
    let mut out = Vec::new();
    engine.run(
        &start,
        &scene.home.ctrl,
        &scene.home.ctrl.repeat(30),
        10,
        &mut out,
    );
    assert_eq!((out.len(), engine.physics_steps()), (3, 60));
    assert_eq!(
        scene.model.timestep(),
        0.005,
        "the world keeps its time step"
    );
    assert!(
        PlanModel::new(
            &scene.model,
            &PlanConfig {
                dt: 0.003,
                ..PlanConfig::world()
            }
        )
        .is_err()
    );
}

/// A design's in-place edits reach the planning model: it is copied from the edited world model.
#[test]
fn design_edits_reach_the_planning_model() {
    let scene = common::cube_scene();
    let mut design = Design::baseline();
    design.kp = 20.0;
    design.tip_friction = 0.7;
    let edited = scene.with_design(&design).unwrap();
    let cfg = PlanConfig {
        dt: 0.01,
        iterations: 10,
        ls_iterations: 10,
    };
    let plan = PlanModel::new(&edited.model, &cfg).unwrap();
    assert_eq!(
        plan.model.actuator_gainprm(),
        edited.model.actuator_gainprm()
    );
    assert_eq!(plan.model.pair_friction(), edited.model.pair_friction());
    assert_ne!(
        plan.model.actuator_gainprm(),
        scene.model.actuator_gainprm()
    );
    assert_eq!(
        (plan.model.solver_iterations(), plan.model.ls_iterations()),
        (10, 10)
    );
    assert_eq!(edited.model.solver_iterations(), 100);
}

/// The planning model predicts the world: holding the home posture for 1 s from the settled state, the object
/// ends within 2 mm of where the world puts it, though the planning model steps twice as coarsely.
#[test]
fn the_coarse_planning_model_tracks_the_world_at_rest() {
    let scene = common::cube_scene();
    let plan = common::coarse_plan(&scene.model);
    let mut world = scene.sim_at_home();
    let mut coarse = dexco::sim::Sim::new(&plan.model);
    let mut state = Vec::new();
    world.save_state(&mut state);
    coarse.restore_state(&state).unwrap();
    world.step_n(200);
    coarse.step_n(100);
    assert!((world.time() - coarse.time()).abs() < 1e-9);
    let q = scene.ids.object_qpos;
    let gap: f64 = (0..3)
        .map(|k| (world.qpos()[q + k] - coarse.qpos()[q + k]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(gap < 0.002, "object 1 s apart by {gap} m");
}

#[test]
fn evaluate_writes_the_planning_model_and_refuses_a_bad_time_step() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.json");
    let out_s = out.to_str().unwrap();
    let (code, _, err) = dexco(&[
        "evaluate",
        "--set",
        "plan.dt=0.01",
        "--set",
        "episode.steps=2",
        "--set",
        "mppi.samples=4",
        "--out",
        out_s,
    ]);
    assert_eq!(code, 0, "{err}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(json["plan"]["dt"], 0.01);
    assert_eq!(json["plan"]["iterations"], 100);
    let (code, _, err) = dexco(&["evaluate", "--set", "plan.dt=0.007"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("plan.dt") && err.trim().lines().count() == 1,
        "{err}"
    );
}

/// `mppi.home_tail = 1`: after every control step the plan ends at the home controls, wherever the samples took
/// it (so a plan that no sample improves drifts back to the home grasp); at the default 0 the end holds where
/// the samples left it.
#[test]
fn home_tail_returns_the_end_of_the_plan_to_the_home_grasp() {
    let scene = common::cube_scene();
    let task = Task::new(&scene, TaskConfig::default());
    let engine = RolloutEngine::new(&scene, &task, 2);
    let home = &scene.home.ctrl;
    assert_eq!(MppiConfig::default().home_tail, 0.0);
    let end_gap = |home_tail: f64| {
        let mut mppi = Mppi::new(
            MppiConfig {
                samples: 8,
                horizon: 10,
                sigma: 0.3,
                home_tail,
                ..MppiConfig::default()
            },
            16,
        );
        // Three control steps from home with seed 3 (the episode resets the controller to home and the seed).
        let mut three = Settings::default();
        three.episode.steps = 3;
        Episode::with_controller(&scene, &mut mppi, &three, 3)
            .on_engine(&task, &engine)
            .run(&mut Unobserved);
        let plan = mppi.nominal_controls();
        plan[plan.len() - 16..]
            .iter()
            .zip(home)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let (pulled, held) = (end_gap(1.0), end_gap(0.0));
    assert!(pulled < 1e-12, "the plan ends {pulled} from home");
    assert!(
        held > 1e-3,
        "without the pull the plan's end moved only {held}"
    );
}

/// The re-grasp posture reaches an object the fingers pushed toward the wrist and away from the thumb (3 cm each
/// way, the corner the cube stalls in): every fingertip ends within 5 mm of its surface, where the home grasp's
/// closure leaves them 2–4 cm away.
#[test]
fn the_regrasp_posture_touches_an_object_pushed_out_of_the_home_grasps_reach() {
    let scene = common::cube_scene();
    let task = Task::new(&scene, TaskConfig::default());
    let q = scene.ids.object_qpos;
    let mut pose: [f64; 7] = std::array::from_fn(|k| scene.home.qpos[q + k]);
    pose[0] += 0.03;
    pose[1] -= 0.03;
    let tips = |posture: &[f64]| {
        let mut sim = scene.sim_at_home();
        for (j, v) in posture.iter().take(16).enumerate() {
            sim.qpos_mut()[scene.ids.hand_qpos[j]] = *v;
        }
        sim.qpos_mut()[q..q + 7].copy_from_slice(&pose);
        sim.forward();
        task.observe(&sim).tip_distance
    };
    let home = tips(&scene.home.ctrl);
    let closure = tips(&dexco::scene::grasp_posture(
        &scene.model,
        &scene.ids,
        &pose,
    ));
    let reach = tips(&dexco::scene::reach_posture(
        &scene.model,
        &scene.ids,
        &scene.object,
        &pose,
        0.0,
    ));
    assert!(
        home.iter().all(|d| *d > 0.02) && closure.iter().all(|d| *d > 0.02),
        "home {home:?}, closure {closure:?}"
    );
    assert!(reach.iter().all(|d| *d < 0.005), "re-grasp tips {reach:?}");
    // At the palm centre the re-grasp is the home grasp itself.
    let centre: [f64; 7] = std::array::from_fn(|k| scene.home.qpos[q + k]);
    let at_home =
        dexco::scene::reach_posture(&scene.model, &scene.ids, &scene.object, &centre, 0.0);
    let gap: f64 = at_home
        .iter()
        .zip(&scene.home.ctrl)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(gap < 0.05, "re-grasp at home differs by {gap} rad");
}

/// With `mppi.regrasp_gap` set, MPPI facing an object out of its fingers' reach (pushed 3 cm toward the wrist and
/// 3 cm away from the thumb) re-grasps it: after 16 control steps the fingertips' mean gap to it is less than half
/// what the same controller leaves without the re-grasp (measured: 14 mm against 36 mm; the posture it moves to
/// is within 3 mm kinematically, the rest is the position servo's lag and the push of the closing fingers). Off by
/// default. The reward has centre weight 100, which the lever was made for: under today's centre weight 10⁵
/// MPPI alone pulls the fingers back to 18 mm (re-grasp 14 mm).
#[test]
fn mppi_regrasps_an_object_out_of_reach() {
    let scene = common::cube_scene();
    let reward = TaskConfig {
        w_center: 100.0,
        omega_target: [0.0, 0.0, 0.5],
        ..TaskConfig::default()
    };
    let task = Task::new(&scene, reward);
    let engine = RolloutEngine::new(&scene, &task, 2);
    assert_eq!(MppiConfig::default().regrasp_gap, 0.0);
    let run = |regrasp_gap: f64| {
        let mut mppi = Mppi::new(
            MppiConfig {
                samples: 4,
                regrasp_gap,
                regrasp_after: 1,
                ..MppiConfig::default()
            },
            16,
        );
        mppi.reset(&scene.home.ctrl, 5);
        let mut sim = scene.sim_at_home();
        let q = scene.ids.object_qpos;
        sim.qpos_mut()[q] += 0.03;
        sim.qpos_mut()[q + 1] -= 0.03;
        sim.forward();
        common::closed_loop(&mut sim, &mut mppi, &engine, &scene.home.ctrl, 16);
        let gaps = task.observe(&sim).tip_distance;
        (gaps.iter().sum::<f64>() / 4.0, mppi.regrasps)
    };
    let (with, regrasps) = run(0.015);
    let (without, none) = run(0.0);
    assert!(regrasps >= 1 && none == 0, "{regrasps} re-grasps, {none}");
    assert!(
        with < 0.5 * without,
        "after the re-grasp the tips are {with} m off, without it {without} m"
    );
}

/// The engine's scratch world simulation (the re-grasp check reads every control step's fingertip gaps in it) is
/// the world model's even when the rollouts plan on the coarser planning model, and it is made once: what one
/// control step leaves in it, the next finds, so no step allocates an `mjData` of its own.
#[test]
fn the_engines_world_simulation_is_the_worlds_and_is_kept_between_steps() {
    let scene = common::cube_scene();
    let task = Task::new(&scene, TaskConfig::default());
    let plan = common::coarse_plan(&scene.model);
    let engine = RolloutEngine::with_plan(&scene, &plan, &task, 1);
    engine.with_world_sim(|sim| {
        assert!(
            std::ptr::eq(sim.model(), &scene.model),
            "not the world model"
        );
        sim.qpos_mut()[0] = 0.123;
    });
    assert_eq!(engine.with_world_sim(|sim| sim.qpos()[0]), 0.123);
}
