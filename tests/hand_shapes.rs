//! Hands of other shapes through the one loader: the five-finger Shadow hand (a wrist held still, J1 and J2 of
//! four fingers coupled by fixed tendons with actuators on the tendons) and the three-finger DEX-EE. Each holds
//! every shape at home, turns the cube under MPPI, runs a co-design to its report and lists its own families.

mod common;
use common::{dexco, max_deviation_over};
use dexco::design::Param;
use dexco::hands::HandSpec;
use dexco::scene::{self, ObjectSpec, Scene};
use dexco::sim::Sim;
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn shadow_xml() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/shadow_hand/right_hand.xml")
}

fn dexee_xml() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/shadow_dexee/shadow_dexee.xml")
}

fn hand(xml: &Path) -> Arc<HandSpec> {
    Arc::new(HandSpec::from_file(xml, None).unwrap())
}

#[test]
fn the_shadow_hand_is_five_fingers_with_tendon_coupled_joints_and_a_held_wrist() {
    let h = hand(&shadow_xml());
    let fingers: Vec<(&str, usize)> = h
        .fingers
        .iter()
        .map(|f| (f.id.as_str(), f.joints.len()))
        .collect();
    assert_eq!(
        fingers,
        [("ff", 4), ("mf", 4), ("rf", 4), ("lf", 5), ("th", 5)]
    );
    assert_eq!(
        h.joints.len(),
        24,
        "22 finger joints and the two wrist joints"
    );
    let held: Vec<&str> = h
        .joints
        .iter()
        .filter(|j| j.finger.is_none())
        .map(|j| j.name.as_str())
        .collect();
    assert_eq!(held, ["rh_WRJ1", "rh_WRJ2"]);
    let s = Scene::build_on(h.clone(), &h.baseline(), &ObjectSpec::cube()).unwrap();
    let m = &s.model;
    let posture = scene::home_posture(m, &s.ids, &s.object);
    // The top of J1's and J2's range in the file (1.5708 rad).
    let top = h
        .joints
        .iter()
        .find(|j| j.name == "rh_FFJ1")
        .unwrap()
        .range
        .1;
    for a in &s.ids.actuators {
        let name = m.name(dexco::sim::ObjKind::Actuator, a.id).unwrap();
        let (lo, hi) = (
            m.actuator_ctrlrange()[2 * a.id],
            m.actuator_ctrlrange()[2 * a.id + 1],
        );
        if a.held {
            // A wrist actuator holds its posture with its own gain (WRJ1's is 8): no controller can move it.
            assert_eq!((lo, hi), (0.0, 0.0), "{name}");
            let own = if name == "rh_A_WRJ1" { 8.0 } else { 10.0 };
            assert_eq!(
                m.actuator_gainprm()[10 * a.id],
                own,
                "{name} keeps its own gain"
            );
            continue;
        }
        assert_eq!(
            m.actuator_gainprm()[10 * a.id],
            10.0,
            "{name}: the design's kp"
        );
        // The home control is the actuator's length at the home posture: J1 + J2 for a tendon actuator.
        let length: f64 = a.drives.iter().map(|&(j, c)| c * posture[j]).sum();
        assert!((s.home.ctrl[a.id] - length).abs() < 1e-12, "{name}");
        if name.ends_with("J0") {
            assert_eq!(a.drives.len(), 2, "{name} pulls a tendon over J1 and J2");
            // Its control range is the tendon's over the two joints' ranges, [0, top] + [0, top].
            assert!(
                lo == 0.0 && (hi - 2.0 * top).abs() < 1e-12,
                "{name}: {lo} {hi}"
            );
        }
    }
    // The tendons reach the scene: at the home posture MuJoCo's actuator lengths are the home controls.
    let mut sim = Sim::new(m);
    for (&q, &v) in s.ids.hand_qpos.iter().zip(&posture) {
        sim.qpos_mut()[q] = v;
    }
    sim.forward();
    for a in &s.ids.actuators {
        assert!((sim.actuator_length()[a.id] - s.home.ctrl[a.id]).abs() < 1e-9);
    }
    // The range expansion of a coupled joint widens the tendon actuator's control range.
    let wider = h
        .baseline()
        .with(Param::parse("range_expand.rh_FFJ1").unwrap(), 1.0)
        .unwrap();
    let w = Scene::build_on(h.clone(), &wider, &ObjectSpec::cube()).unwrap();
    let a = w
        .model
        .find(dexco::sim::ObjKind::Actuator, "rh_A_FFJ0")
        .unwrap();
    let r = &w.model.actuator_ctrlrange()[2 * a..2 * a + 2];
    let pi = std::f64::consts::PI;
    assert!(
        (r[0] + pi).abs() < 1e-12 && (r[1] - (pi + top)).abs() < 1e-12,
        "{r:?}"
    );
}

#[test]
fn the_shadow_hand_and_the_dexee_hold_every_shape_at_home_for_ten_seconds() {
    for xml in [shadow_xml(), dexee_xml()] {
        let h = hand(&xml);
        for name in scene::BUILTIN_OBJECTS {
            let s = Scene::build_on(h.clone(), &h.baseline(), &ObjectSpec::named(name).unwrap())
                .unwrap_or_else(|e| panic!("{} {name}: {e}", h.name));
            // The object rests on the hand, in contact with it.
            let sim = s.sim_at_home();
            let touching = sim
                .contacts()
                .filter(|c| c.geom1 == s.ids.object_geom || c.geom2 == s.ids.object_geom)
                .count();
            assert!(
                touching > 0,
                "{} {name}: nothing touches the object",
                h.name
            );
            let (d, a) = max_deviation_over(&s, 10.0);
            eprintln!(
                "{} {name}: moved {:.2} mm, turned {:.4} rad in 10 s",
                h.name,
                d * 1e3,
                a
            );
            // Measured at most 1.21 mm and 0.073 rad (the DEX-EE's cube, which rests on the fingers' housings).
            assert!(
                d < 0.003 && a < 0.1,
                "{} {name} moved {d} m / {a} rad",
                h.name
            );
        }
    }
}

#[test]
fn mppi_turns_the_cube_on_the_shadow_hand_and_the_dexee() {
    for xml in [shadow_xml(), dexee_xml()] {
        let (rot, dropped) = common::mppi_on_the_cube(&xml, 200);
        // Measured 1.60 rad (Shadow) and 2.28 rad (DEX-EE), no drop.
        assert!(rot >= 0.8, "{}: turned {rot} rad", xml.display());
        assert!(!dropped, "{}", xml.display());
    }
}

#[test]
fn params_lists_each_hands_own_families() {
    for (xml, has, lacks) in [
        (
            shadow_xml(),
            [
                "range_expand.rh_THJ5",
                "range_expand.rh_LFJ5",
                "tip_length_scale.lf",
            ],
            [
                "range_expand.rh_WRJ1",
                "range_expand.ffj0",
                "tip_length_scale.if",
            ],
        ),
        (
            dexee_xml(),
            [
                "range_expand.F2/J3",
                "tip_length_scale.f0",
                "tip_length_scale.f2",
            ],
            [
                "tip_length_scale.f3",
                "range_expand.ffj0",
                "tip_length_scale.th",
            ],
        ),
    ] {
        let (code, stdout, err) = dexco(&["params", "--hand", xml.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
        for name in has {
            assert!(stdout.contains(&format!("| {name} |")), "{name}: {stdout}");
        }
        for name in lacks {
            assert!(!stdout.contains(&format!("| {name} |")), "{name}: {stdout}");
        }
    }
}

#[test]
fn a_codesign_on_the_shadow_hand_and_the_dexee_runs_to_its_report() {
    let tiny = common::tiny::Tiny {
        threads: 2,
        parallel_designs: 1,
        friction_objects: &["set10:0", "set10:1"],
        params: &["kp", "tip_length_scale"],
        steps: 10,
        stage3_steps: 5,
        fingertips: &[1.5],
    };
    for xml in [shadow_xml(), dexee_xml()] {
        let dir = tempfile::tempdir().unwrap();
        let toml = format!("hand = {:?}\n{}", xml.to_str().unwrap(), tiny.toml());
        let (run, _) =
            common::tiny::run_config_in(&toml, &dir.path().join("c.toml"), &dir.path().join("run"));
        let h = hand(&xml);
        let summary = std::fs::read_to_string(run.join("report/summary.md")).unwrap();
        assert!(summary.contains(&h.hash), "{summary}");
        // The fingertip sweep ran on each of the hand's own fingers.
        let store = dexco::store::Store::open(&run).unwrap();
        for f in &h.fingers {
            let rows = store
                .search(dexco::protocol::SearchId::Fingertips(f.id))
                .unwrap();
            assert_eq!(rows.len(), 1, "finger {}", f.id);
        }
        let best = std::fs::read_to_string(run.join("best_scene.xml")).unwrap();
        let m = dexco::sim::Model::from_xml(&best).unwrap();
        assert_eq!(m.nu(), h.actuators.len());
        let mut sim = Sim::new(&m);
        sim.reset_to_key(0).unwrap();
        assert!(run.join("report/index.html").is_file());
    }
}
