//! The foundation: the generated hand against the reference model, the scene at rest, the design space in the
//! compiled model, the MuJoCo boundary, and the command line's handling of bad input.

mod common;
use common::dexco;
use common::reference::{
    ReferenceFigures, figures_of, fixture_path, poses, reference_model, reference_path,
};
use dexco::design::{Design, Finger, Param};
use dexco::hand;
use dexco::scene::{self, ObjectSpec, Scene};
use dexco::sim::{Model, ObjKind, Sim};
use std::process::Command;

/// The generated hand against the reference's figures: always against the committed fixture, and, where the
/// reference model itself is present, the fixture against the model (so a stale fixture fails too).
#[test]
fn generated_hand_matches_the_reference_kinematics_and_ranges() {
    let fixture: ReferenceFigures =
        serde_json::from_str(&std::fs::read_to_string(fixture_path()).unwrap()).unwrap();
    assert_eq!(
        fixture.poses,
        poses(),
        "the fixture was computed at other poses"
    );
    let ours = Scene::build(&Design::baseline(), &ObjectSpec::cube())
        .unwrap()
        .model;
    let mine = figures_of(&ours, serde_json::Value::Null);
    let compare = |a: &ReferenceFigures, b: &ReferenceFigures, what: &str| {
        for (p, (ta, tb)) in a.fingertips.iter().zip(&b.fingertips).enumerate() {
            for f in 0..4 {
                let dev = (0..3)
                    .map(|k| (ta[f][k] - tb[f][k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                eprintln!(
                    "{what}: pose {p} fingertip {} deviation {dev:.2e} m",
                    Finger::ALL[f].prefix()
                );
                assert!(
                    dev < 1e-9,
                    "{what}: fingertip {f} is {dev} m off at pose {p}"
                );
            }
        }
        assert_eq!(a.fingertips.len(), 3);
        assert_eq!(a.joint_range, b.joint_range, "{what}: joint ranges");
        assert_eq!(a.ctrl_range, b.ctrl_range, "{what}: control ranges");
        assert_eq!(a.kp, b.kp, "{what}: kp");
    };
    compare(&mine, &fixture, "generated vs fixture");
    // The fixture's poses move every fingertip (a pose that left them all at zero would check nothing).
    for f in 0..4 {
        assert_ne!(fixture.fingertips[0][f], fixture.fingertips[1][f]);
        assert_ne!(fixture.fingertips[1][f], fixture.fingertips[2][f]);
    }
    match reference_model() {
        Some(reference) => compare(
            &figures_of(&reference, serde_json::Value::Null),
            &fixture,
            "reference model vs fixture",
        ),
        None => eprintln!(
            "{} not found: checked against the fixture only",
            reference_path().display()
        ),
    }
}

#[test]
fn model_has_the_hand_sizes_and_names() {
    let s = Scene::build(&Design::baseline(), &ObjectSpec::cube()).unwrap();
    assert_eq!(s.model.nu(), 16);
    assert_eq!(s.model.nq(), 16 + 7);
    assert_eq!(s.model.nv(), 16 + 6);
    for f in Finger::ALL {
        for part in ["base", "proximal", "medial", "distal", "tip"] {
            assert!(
                s.model
                    .find(ObjKind::Body, &format!("{}_{part}", f.prefix()))
                    .is_some()
            );
        }
        assert!(
            s.model
                .find(ObjKind::Site, &hand::tip_site_name(f))
                .is_some()
        );
    }
}

fn max_deviation_over(scene: &Scene, seconds: f64) -> (f64, f64) {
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

#[test]
fn every_shape_stays_put_for_ten_seconds_at_home() {
    for name in scene::BUILTIN_OBJECTS {
        let s = Scene::build(&Design::baseline(), &ObjectSpec::named(name).unwrap()).unwrap();
        let (d, a) = max_deviation_over(&s, 10.0);
        eprintln!(
            "{name}: moved {:.2} mm, turned {:.4} rad in 10 s",
            d * 1e3,
            a
        );
        assert!(d < 0.002 && a < 0.05, "{name} moved {d} m / {a} rad");
    }
}

#[test]
fn object_set_is_seeded_and_within_the_spec() {
    let a = scene::object_set("set10").unwrap();
    assert_eq!(a, scene::object_set("set10").unwrap());
    assert_ne!(a, scene::object_set("heldout10").unwrap());
    assert_eq!(a.len(), 10);
    for o in &a {
        assert!((0.15..=0.8).contains(&o.friction), "{o:?}");
        if let scene::Shape::Cube { edge } = o.shape {
            assert!((0.05..=0.07).contains(&edge));
        }
        let s = Scene::build(&Design::baseline(), o).unwrap();
        let (d, _) = max_deviation_over(&s, 2.0);
        assert!(d < 0.002, "{} moved {d} m", o.name);
    }
    let shapes: std::collections::BTreeSet<_> = a
        .iter()
        .map(|o| {
            format!("{:?}", o.shape)
                .split(' ')
                .next()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(shapes.len(), 3);
    assert_eq!(ObjectSpec::named("set10:3").unwrap(), a[3]);
}

fn compiled(design: &Design) -> Scene {
    Scene::build(design, &ObjectSpec::cube()).unwrap()
}

fn tip_at_zero(scene: &Scene, f: Finger) -> [f64; 3] {
    let mut sim = Sim::new(&scene.model);
    sim.forward();
    sim.site_pos(scene.ids.tip_sites[f.index()])
}

#[test]
fn tip_length_scale_moves_one_fingertip_by_the_scaled_length() {
    let base = compiled(&Design::baseline());
    let long = compiled(
        &Design::baseline()
            .with(Param::TipLengthScale(Finger::Ff), 2.0)
            .unwrap(),
    );
    for f in Finger::ALL {
        let (a, b) = (tip_at_zero(&base, f), tip_at_zero(&long, f));
        let moved = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        // The ff tip site sits 0.019 + 0.010 m beyond the distal joint; doubling the length adds that again.
        let expected = if f == Finger::Ff { 0.029 } else { 0.0 };
        assert!((moved - expected).abs() < 1e-9, "{f:?} moved {moved}");
    }
}

#[test]
fn runtime_parameters_land_in_the_compiled_arrays() {
    let base = compiled(&Design::baseline());
    let mut d = Design::baseline();
    for (name, v) in [
        ("kp", 25.0),
        ("kv", 0.5),
        ("joint_damping", 0.7),
        ("armature", 0.008),
        ("frictionloss", 0.1),
        ("mass_scale", 2.0),
        ("tip_friction", 0.7),
        ("link_friction", 0.2),
        ("tip_solref_timeconst", 0.075),
        ("tip_solref_dampratio", 0.5),
        ("tip_solimp", 0.8),
        ("range_expand.thj2", 1.0),
    ] {
        d.set(Param::parse(name).unwrap(), v).unwrap();
    }
    let s = compiled(&d);
    let m = &s.model;
    for a in 0..16 {
        assert_eq!(m.actuator_gainprm()[10 * a], 25.0);
        assert_eq!(m.actuator_biasprm()[10 * a + 1], -25.0);
        assert_eq!(m.actuator_biasprm()[10 * a + 2], -0.5);
    }
    for &dof in &s.ids.hand_dof {
        assert_eq!(
            (
                m.dof_damping()[dof],
                m.dof_armature()[dof],
                m.dof_frictionloss()[dof]
            ),
            (0.7, 0.008, 0.1)
        );
    }
    // Every value set above is off the baseline, so the test fails if an edit is ignored.
    let b = Design::baseline();
    for p in Param::all() {
        let edited = d.get(p) != b.get(p);
        let listed = [
            "kp",
            "kv",
            "joint_damping",
            "armature",
            "frictionloss",
            "mass_scale",
            "tip_friction",
            "link_friction",
            "tip_solref_timeconst",
            "tip_solref_dampratio",
            "tip_solimp",
            "range_expand.thj2",
        ]
        .contains(&p.name().as_str());
        assert_eq!(
            edited, listed,
            "{p}: set to its baseline value, or changed without being listed"
        );
    }
    for &b in &s.ids.finger_bodies {
        assert!((m.body_mass()[b] / base.model.body_mass()[b] - 2.0).abs() < 1e-12);
        for k in 0..3 {
            assert!(
                (m.body_inertia()[3 * b + k] / base.model.body_inertia()[3 * b + k] - 2.0).abs()
                    < 1e-9
            );
        }
    }
    let object_mass_body = s.ids.object_body;
    assert_eq!(
        m.body_mass()[object_mass_body],
        base.model.body_mass()[object_mass_body]
    );
    for &p in &s.ids.tip_pairs {
        assert!((m.pair_friction()[5 * p] - (0.7f64 * 0.5).sqrt()).abs() < 1e-12);
        assert_eq!(&m.pair_solref()[2 * p..2 * p + 2], &[0.075, 0.5]);
        assert_eq!(&m.pair_solimp()[5 * p..5 * p + 2], &[0.8, 0.95]);
    }
    for &p in &s.ids.link_pairs {
        assert!((m.pair_friction()[5 * p] - (0.2f64 * 0.5).sqrt()).abs() < 1e-12);
        assert_eq!(&m.pair_solref()[2 * p..2 * p + 2], &[0.02, 1.0]);
    }
    let j = s.ids.hand_joint[14];
    let pi = std::f64::consts::PI;
    assert_eq!(&m.jnt_range()[2 * j..2 * j + 2], &[-pi, pi]);
    assert_eq!(&m.actuator_ctrlrange()[2 * 14..2 * 14 + 2], &[-pi, pi]);
    let j0 = s.ids.hand_joint[0];
    assert_eq!(&m.jnt_range()[2 * j0..2 * j0 + 2], &[-0.47, 0.47]);
}

#[test]
fn editing_in_place_equals_regenerating() {
    let base = compiled(&Design::baseline());
    let mut d = Design::baseline();
    d.kp = 40.0;
    d.kv = 1.0;
    d.mass_scale = 0.7;
    d.tip_friction = 0.8;
    d.tip_solimp = 0.97;
    d.armature = 0.01;
    d.joint_damping = 1.7;
    d.frictionloss = 0.4;
    d.link_friction = 0.3;
    d.tip_solref_timeconst = 0.05;
    d.tip_solref_dampratio = 0.6;
    d.range_expand[5] = 0.5;
    // Every field edited here is off the baseline (else the comparison would pass with the edit ignored).
    let changed = d.differences();
    for name in [
        "kp",
        "kv",
        "mass_scale",
        "tip_friction",
        "tip_solimp",
        "armature",
        "joint_damping",
        "frictionloss",
        "link_friction",
        "tip_solref_timeconst",
        "tip_solref_dampratio",
        "range_expand.mfj1",
    ] {
        assert!(
            changed.contains_key(name),
            "{name} is at its baseline value"
        );
    }
    let edited = base.with_design(&d).unwrap();
    let fresh = compiled(&d);
    let (a, b) = (&edited.model, &fresh.model);
    let close = |x: &[f64], y: &[f64], what: &str| {
        assert_eq!(x.len(), y.len());
        for (i, (u, v)) in x.iter().zip(y).enumerate() {
            assert!(
                (u - v).abs() <= 1e-9 * (1.0 + v.abs()),
                "{what}[{i}]: {u} vs {v}"
            );
        }
    };
    close(a.actuator_gainprm(), b.actuator_gainprm(), "gainprm");
    close(a.actuator_biasprm(), b.actuator_biasprm(), "biasprm");
    close(a.actuator_ctrlrange(), b.actuator_ctrlrange(), "ctrlrange");
    close(a.jnt_range(), b.jnt_range(), "jnt_range");
    close(a.body_mass(), b.body_mass(), "body_mass");
    close(a.body_inertia(), b.body_inertia(), "body_inertia");
    close(a.dof_armature(), b.dof_armature(), "armature");
    close(a.pair_friction(), b.pair_friction(), "pair_friction");
    close(a.pair_solimp(), b.pair_solimp(), "pair_solimp");
    close(a.geom_friction(), b.geom_friction(), "geom_friction");
    close(a.dof_damping(), b.dof_damping(), "dof_damping");
    close(
        a.dof_frictionloss(),
        b.dof_frictionloss(),
        "dof_frictionloss",
    );
    close(a.pair_solref(), b.pair_solref(), "pair_solref");
    close(a.geom_solref(), b.geom_solref(), "geom_solref");
    close(a.geom_solimp(), b.geom_solimp(), "geom_solimp");
    close(&edited.home.qpos, &fresh.home.qpos, "home qpos");
    // And the edit did change each of them from the model it was made from.
    let o = &base.model;
    for (what, x, y) in [
        ("gainprm", a.actuator_gainprm(), o.actuator_gainprm()),
        ("biasprm", a.actuator_biasprm(), o.actuator_biasprm()),
        ("ctrlrange", a.actuator_ctrlrange(), o.actuator_ctrlrange()),
        ("jnt_range", a.jnt_range(), o.jnt_range()),
        ("body_mass", a.body_mass(), o.body_mass()),
        ("armature", a.dof_armature(), o.dof_armature()),
        ("dof_damping", a.dof_damping(), o.dof_damping()),
        (
            "dof_frictionloss",
            a.dof_frictionloss(),
            o.dof_frictionloss(),
        ),
        ("pair_friction", a.pair_friction(), o.pair_friction()),
        ("pair_solref", a.pair_solref(), o.pair_solref()),
        ("pair_solimp", a.pair_solimp(), o.pair_solimp()),
    ] {
        assert_ne!(x, y, "{what} was not edited");
    }
}

/// Steps joint mfj1's target by 0.3 rad and returns the time (s) the joint takes to cover 90% of it.
fn rise_time(kp: f64) -> f64 {
    let s = compiled(&Design::baseline().with(Param::Kp, kp).unwrap());
    let mut sim = s.sim_at_home();
    let j = 5;
    let q0 = sim.qpos()[s.ids.hand_qpos[j]];
    sim.ctrl_mut()[j] = q0 - 0.3;
    for i in 0..400 {
        sim.step();
        if q0 - sim.qpos()[s.ids.hand_qpos[j]] >= 0.27 {
            return i as f64 * s.model.timestep();
        }
    }
    f64::INFINITY
}

#[test]
fn higher_kp_tracks_a_step_faster() {
    let (slow, fast) = (rise_time(5.0), rise_time(40.0));
    eprintln!("90% rise time: kp 5 → {slow} s, kp 40 → {fast} s");
    assert!(fast < slow, "kp 40 took {fast} s, kp 5 took {slow} s");
    assert!(fast.is_finite());
}

#[test]
fn saved_states_replay_identically() {
    let s = compiled(&Design::baseline());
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
    let s = compiled(&Design::baseline());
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

#[test]
fn written_scene_loads_with_its_home_keyframe() {
    let s = compiled(&Design::baseline().with(Param::TipFriction, 0.7).unwrap());
    let xml = s.to_xml();
    let m = Model::from_xml(&xml).unwrap();
    let key = m.id(ObjKind::Key, "home").unwrap();
    assert_eq!(m.key_qpos(key), s.home.qpos.as_slice());
    assert_eq!(m.key_ctrl(key), s.home.ctrl.as_slice());
    let mut sim = Sim::new(&m);
    sim.reset_to_key(key).unwrap();
    assert!(sim.reset_to_key(99).is_err());
}

#[test]
fn params_lists_every_parameter() {
    let (code, out, _) = dexco(&["params"]);
    assert_eq!(code, 0);
    for p in Param::all() {
        assert!(out.contains(&format!("| {} |", p.name())), "{p} missing");
    }
}

#[test]
fn bad_input_gets_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.xml");
    let out = out.to_str().unwrap();
    let bad_toml = dir.path().join("bad.toml");
    std::fs::write(&bad_toml, "kp = = 3\n").unwrap();
    let range_toml = dir.path().join("range.toml");
    std::fs::write(&range_toml, "kp = 900\n").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["scene", "--out", out, "--param", "tip_fricton=0.5"],
            "tip_fricton",
        ),
        (
            vec!["scene", "--out", out, "--param", "kp=900"],
            "out of range",
        ),
        (
            vec![
                "scene",
                "--out",
                out,
                "--design",
                bad_toml.to_str().unwrap(),
            ],
            "not valid TOML",
        ),
        (
            vec![
                "scene",
                "--out",
                out,
                "--design",
                range_toml.to_str().unwrap(),
            ],
            "'kp' = 900",
        ),
        (
            vec!["scene", "--out", out, "--design", "/no/such/design.toml"],
            "/no/such/design.toml",
        ),
        (
            vec!["scene", "--out", out, "--object", "ball"],
            "unknown object 'ball'",
        ),
    ];
    for (args, needle) in cases {
        let (code, _, err) = dexco(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn scene_command_writes_a_loadable_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scene.xml");
    let (code, _, err) = dexco(&[
        "scene",
        "--object",
        "cylinder",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let m = Model::from_xml(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(m.find(ObjKind::Key, "home").is_some());
    // MuJoCo's own Python bindings, where installed, load it too.
    let py = Command::new("python3")
        .args(["-c", "import sys, mujoco; m = mujoco.MjModel.from_xml_path(sys.argv[1]); print(m.nkey, mujoco.__version__)"])
        .arg(&out)
        .output();
    match py {
        Ok(o) if o.status.success() => {
            assert!(String::from_utf8_lossy(&o.stdout).starts_with("1 3.17"))
        }
        _ => eprintln!("SKIPPED the Python check: the mujoco Python package is not installed"),
    }
}

/// `--verbose` (or `RUST_LOG=debug`) sends the library's debug events to standard error; without either a short
/// evaluation writes nothing there, so its normal output is unchanged.
#[test]
fn verbose_logs_debug_events_to_stderr_and_quiet_logs_none() {
    let run = |verbose: bool, rust_log: Option<&str>| {
        let mut cmd = common::dexco_command();
        if verbose {
            cmd.arg("--verbose");
        }
        cmd.args([
            "evaluate",
            "--object",
            "cube",
            "--set",
            "episode.steps=1",
            "--set",
            "mppi.samples=4",
        ]);
        cmd.env_remove("RUST_LOG");
        if let Some(filter) = rust_log {
            cmd.env("RUST_LOG", filter);
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{out:?}");
        (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let event = "setting mppi.samples = 4 (the default preset's is 20)";
    let (quiet_out, quiet) = run(false, None);
    assert_eq!(quiet, "", "stderr without --verbose");
    for (verbose, rust_log) in [(true, None), (false, Some("debug"))] {
        let (out, err) = run(verbose, rust_log);
        assert!(
            err.contains(event),
            "--verbose {verbose}, RUST_LOG {rust_log:?}: {err:?}"
        );
        // Logging goes to stderr only: stdout is what it is without it (but for the wall time).
        let table = |s: &str| s.lines().next().map(str::to_string);
        assert_eq!(table(&out), table(&quiet_out));
    }
}
