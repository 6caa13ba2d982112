//! The hand's shape as a design: the morphology families at their neutral values leave every hand as it is, bit
//! for bit; each family changes the built-in hand as `dexco params` says; an impossible shape fails as a design,
//! with its reason; a hand file reports the families as not applicable.

mod common;
use common::dexco;
use dexco::design::{Design, DesignSpace, FingerName, Param, Segment};
use dexco::hands::HandSpec;
use dexco::scene::{self, ObjectSpec, Scene, SceneError};
use dexco::sim::{Model, ObjKind};
use std::path::Path;
use std::sync::Arc;

fn leap() -> Arc<HandSpec> {
    let xml = Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/leap/right_hand.xml");
    Arc::new(HandSpec::from_file(&xml, None).unwrap())
}

fn finger(f: &str) -> FingerName {
    FingerName::new(f)
}

/// The baseline with the given families set.
fn shaped(values: &[(Param, f64)]) -> Design {
    let mut d = Design::baseline();
    for &(p, v) in values {
        d.set(p, v).unwrap_or_else(|e| panic!("{p} = {v}: {e}"));
    }
    d
}

/// The compiled scene of a design on the cube, without the checks a built scene makes: for reading what the
/// generator wrote.
fn compiled(design: &Design) -> Model {
    let hand = HandSpec::allegro().for_design(design);
    let xml = scene::scene_xml(&hand, design, &ObjectSpec::cube(), None);
    Model::from_xml(&xml).unwrap()
}

fn body(m: &Model, name: &str) -> ([f64; 3], [f64; 4]) {
    let b = m.id(ObjKind::Body, name).unwrap();
    let p = &m.body_pos()[3 * b..3 * b + 3];
    let q = &m.body_quat()[4 * b..4 * b + 4];
    ([p[0], p[1], p[2]], [q[0], q[1], q[2], q[3]])
}

fn geom_size(m: &Model, name: &str) -> [f64; 3] {
    let g = m.id(ObjKind::Geom, name).unwrap();
    let s = &m.geom_size()[3 * g..3 * g + 3];
    [s[0], s[1], s[2]]
}

/// The unit vector `v` turned by the quaternion `q` (w, x, y, z).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let (w, u) = (q[0], [q[1], q[2], q[3]]);
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|x| 2.0 * x);
    let c = cross(u, t);
    [0, 1, 2].map(|i| v[i] + w * t[i] + c[i])
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

#[test]
fn at_their_neutral_values_the_families_leave_every_hand_as_it_is_bit_for_bit() {
    let allegro = HandSpec::allegro();
    for hand in [allegro.clone(), leap()] {
        let base = hand.baseline();
        let mut neutral = base.clone();
        for p in hand.space.morphology_params() {
            neutral.set(p, p.morphology_neutral().unwrap()).unwrap();
        }
        assert_eq!(neutral, base, "{}", hand.name);
        assert!(!neutral.has_morphology());
        // A stored row of an unedited design names no family: rows written before the families read the same.
        assert!(
            neutral
                .to_map()
                .keys()
                .all(|k| !Param::parse(k).unwrap().is_morphology())
        );
        hand.check_design(&neutral).unwrap();
        let cube = ObjectSpec::cube();
        assert_eq!(
            scene::scene_xml(&hand, &neutral, &cube, None),
            scene::scene_xml(&hand, &base, &cube, None)
        );
    }
    // Set away and back again, the design is the baseline once more.
    let p = Param::PalmWidthScale;
    let back = shaped(&[(p, 1.2)]).with(p, 1.0).unwrap();
    assert_eq!(back, Design::baseline());
    // The paper's parameters are not the shape's, and no search takes a family unless it is named.
    assert!(
        DesignSpace::allegro()
            .params()
            .iter()
            .all(|p| !p.is_morphology())
    );
    assert_eq!(DesignSpace::allegro().morphology_params().len(), 4 * 5 + 5);
}

#[test]
fn a_shaped_design_reads_back_from_its_row_and_its_file() {
    let d = shaped(&[
        (Param::LinkLength(finger("mf"), Segment::Medial), 1.25),
        (Param::FingerYaw(finger("rf")), -0.1),
        (Param::TipRadiusScale, 0.8),
    ]);
    assert_eq!(Design::from_map(&d.to_map()).unwrap(), d);
    assert_eq!(Design::from_text(&d.to_toml(), false).unwrap(), d);
    assert!(d.to_toml().contains("\"link_length.mf.medial\" = 1.25"));
    for (name, problem) in [
        ("link_length.mf.distal=1.2", "unknown design parameter"),
        ("finger_yaw.pinky=0.1", "unknown design parameter"),
        ("palm_width_scale=2", "out of range"),
        ("finger_base_along.ff=0.01", "out of range"),
    ] {
        let e = Design::parse_assignment(name)
            .and_then(|(p, v)| Design::baseline().with(p, v))
            .unwrap_err()
            .to_string();
        assert!(e.contains(problem), "{name}: {e}");
    }
    // Carried to a hand file, an edited shape is refused by name.
    let on_leap = d.onto(&leap().baseline()).unwrap();
    let e = leap().check_design(&on_leap).unwrap_err().to_string();
    assert!(
        e.contains("link_length.mf.medial") && e.contains("built-in hand"),
        "{e}"
    );
}

#[test]
fn each_family_changes_the_built_in_hand_as_documented() {
    let base = compiled(&Design::baseline());
    let (ff_medial, _) = body(&base, "ff_medial");
    let (ff_base, _) = body(&base, "ff_base");
    let (mf_base, mf_quat) = body(&base, "mf_base");
    let (_, th_quat) = body(&base, "th_base");
    let (th_distal, _) = body(&base, "th_distal");

    let m = compiled(&shaped(&[(
        Param::LinkLength(finger("ff"), Segment::Proximal),
        1.3,
    )]));
    assert!(close(body(&m, "ff_medial").0[2], 1.3 * ff_medial[2]));
    assert!(close(
        geom_size(&m, "ff_proximal")[2],
        1.3 * geom_size(&base, "ff_proximal")[2]
    ));
    assert_eq!(
        body(&m, "mf_medial"),
        body(&base, "mf_medial"),
        "one finger only"
    );

    let m = compiled(&shaped(&[(
        Param::LinkLength(finger("th"), Segment::Medial),
        0.8,
    )]));
    assert!(close(body(&m, "th_distal").0[2], 0.8 * th_distal[2]));

    let m = compiled(&shaped(&[
        (Param::FingerBaseAlong(finger("ff")), -0.01),
        (Param::FingerBaseAcross(finger("mf")), 0.005),
    ]));
    assert!(close(body(&m, "ff_base").0[2], ff_base[2] - 0.01));
    assert!(close(body(&m, "mf_base").0[1], mf_base[1] + 0.005));

    // Yaw turns the finger about the palm normal (+x), its tip toward +y.
    let m = compiled(&shaped(&[(Param::FingerYaw(finger("mf")), 0.2)]));
    let dir = rotate(body(&m, "mf_base").1, [0.0, 0.0, 1.0]);
    let was = rotate(mf_quat, [0.0, 0.0, 1.0]);
    assert!(close(dir[0], was[0]) && close(dir[1], 0.2f64.sin()) && close(dir[2], 0.2f64.cos()));

    // Opposition turns the thumb base about the palm's long axis (+z): its z axis component stays.
    let m = compiled(&shaped(&[(Param::ThumbOpposition, 0.3)]));
    for v in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        let (a, b) = (rotate(th_quat, v), rotate(body(&m, "th_base").1, v));
        assert!(close(a[2], b[2]));
        let angle = (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1]);
        assert!(close(angle, 0.3), "{angle}");
    }

    let m = compiled(&shaped(&[
        (Param::PalmLengthScale, 1.2),
        (Param::PalmWidthScale, 0.9),
    ]));
    let (palm, was) = (geom_size(&m, "palm"), geom_size(&base, "palm"));
    assert!(close(palm[2], 1.2 * was[2]) && close(palm[1], 0.9 * was[1]) && palm[0] == was[0]);
    let (moved, _) = body(&m, "ff_base");
    assert!(close(moved[2], ff_base[2] + 0.2 * was[2]) && close(moved[1], 0.9 * ff_base[1]));

    let m = compiled(&shaped(&[(Param::TipRadiusScale, 1.3)]));
    for f in ["ff", "mf", "rf", "th"] {
        let tip = format!("{f}_tip");
        assert!(close(
            geom_size(&m, &tip)[0],
            1.3 * geom_size(&base, &tip)[0]
        ));
    }

    // Each family at a moderate value is a hand that holds the cube at home.
    for (p, v) in [
        (Param::LinkLength(finger("mf"), Segment::Proximal), 1.15),
        (Param::LinkLength(finger("th"), Segment::Medial), 0.8),
        (Param::FingerBaseAlong(finger("mf")), -0.01),
        (Param::FingerBaseAcross(finger("th")), -0.01),
        (Param::FingerYaw(finger("rf")), 0.15),
        (Param::ThumbOpposition, 0.3),
        (Param::PalmLengthScale, 0.8),
        (Param::PalmWidthScale, 1.2),
        (Param::TipRadiusScale, 1.2),
    ] {
        Scene::build(&shaped(&[(p, v)]), &ObjectSpec::cube())
            .unwrap_or_else(|e| panic!("{p} = {v}: {e}"));
    }
}

#[test]
fn an_impossible_hand_fails_as_a_design_with_its_reason() {
    let short: Vec<(Param, f64)> = ["ff", "mf", "rf", "th"]
        .into_iter()
        .flat_map(|f| Segment::ALL.map(|s| (Param::LinkLength(finger(f), s), 0.6)))
        .chain([
            (Param::PalmLengthScale, 1.4),
            (Param::TipLengthScaleAll, 0.5),
        ])
        .collect();
    for (values, why) in [
        (
            vec![(Param::FingerBaseAcross(finger("ff")), 0.02)],
            "finger ff's base is off the palm",
        ),
        (
            vec![(Param::FingerBaseAcross(finger("mf")), 0.02)],
            "intersect by",
        ),
        (short, "cannot reach the cube"),
    ] {
        match Scene::build(&shaped(&values), &ObjectSpec::cube()) {
            Err(e @ SceneError::Impossible(_)) => {
                assert!(e.to_string().contains(why), "{e}")
            }
            Err(e) => panic!("{why}: another error: {e}"),
            Ok(_) => panic!("{why}: the scene was built"),
        }
    }
    // Through the command line: the episode fails with the reason, the run goes on to its summary.
    let (code, out, err) = dexco(&[
        "evaluate",
        "--param",
        "finger_base_across.ff=0.02",
        "--episodes",
        "1",
    ]);
    assert!(
        out.contains("failed") && out.contains("off the palm"),
        "{code} {out} {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn the_paper_hands_are_possible_on_every_object() {
    // The checks judge only edited shapes; the unedited hands pass them too, so that their thresholds do not
    // refuse a shape as good as the paper's.
    let paper = shaped(&[
        (Param::TipFriction, 0.7),
        (Param::TipSolrefTimeconst, 0.075),
        (Param::TipLengthScaleAll, 2.1),
    ]);
    for set in ["set10", "heldout10"] {
        for object in scene::object_set(set).unwrap() {
            for design in [Design::baseline(), paper.clone()] {
                let s = Scene::build(&design, &object).unwrap();
                dexco::morphology::check_home(&s.model, &s.ids, &object)
                    .unwrap_or_else(|e| panic!("{}: {e}", object.name));
            }
        }
    }
}

#[test]
fn a_hand_file_reports_the_families_as_not_applicable() {
    let hand = leap();
    for p in hand.space.morphology_params() {
        assert!(hand.why_not(p).is_some(), "{p}");
    }
    let mut d = hand.baseline();
    d.set(Param::TipRadiusScale, 1.2).unwrap();
    let e = Scene::build_on(hand.clone(), &d, &ObjectSpec::cube())
        .err()
        .expect("a file hand's shape is its own")
        .to_string();
    assert!(
        e.contains("tip_radius_scale") && e.contains("built-in hand"),
        "{e}"
    );
    let xml = Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/leap/right_hand.xml");
    let (code, out, _) = dexco(&["params", "--hand", xml.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(
        out.lines().any(|l| l.starts_with("not applicable")
            && l.contains("link_length")
            && l.contains("palm_width_scale")),
        "{out}"
    );
}

#[test]
fn a_tiny_morphology_co_design_runs_to_its_report() {
    let tiny = common::tiny::Tiny {
        threads: 2,
        parallel_designs: 2,
        friction_objects: &["set10:0", "set10:1"],
        params: &[
            "palm_width_scale",
            "link_length.mf.proximal",
            "tip_friction",
        ],
        steps: 10,
        stage3_steps: 5,
        fingertips: &[],
    };
    let dir = tempfile::tempdir().unwrap();
    let (run, stdout) = tiny.run_in(dir.path());
    let store = dexco::store::Store::open(&run).unwrap();
    for p in ["palm_width_scale", "link_length.mf.proximal"] {
        let of = dexco::protocol::Stage1Of::Param(Param::parse(p).unwrap());
        let rows = store.search(dexco::protocol::SearchId::Stage1(of)).unwrap();
        assert_eq!(rows.len(), 3, "{p}: {stdout}");
        // The searched shapes were built: each row is an evaluation of a design that edits that family.
        assert!(
            rows.iter().any(|r| r.design.to_map().contains_key(p)),
            "{p}"
        );
    }
    let summary = std::fs::read_to_string(run.join("report/summary.md")).unwrap();
    assert!(summary.contains("palm_width_scale"), "{summary}");
    // Stage 2's dimensions are named by their families in its importance table, not by coordinate (x0, x1).
    let rows2 = store.search(dexco::protocol::SearchId::Stage2).unwrap();
    let named = dexco::run::searched_params(&rows2);
    assert!(
        !named.is_empty() && named.iter().all(Option::is_some),
        "{named:?}"
    );
    assert!(
        named.iter().flatten().any(|p| p.is_morphology()),
        "{named:?}"
    );
    assert!(!summary.contains("| x0 |"), "{summary}");
    assert!(run.join("report/index.html").is_file());
    // The found hand opens as a scene, whatever its shape.
    let best = std::fs::read_to_string(run.join("best_scene.xml")).unwrap();
    let m = Model::from_xml(&best).unwrap();
    let mut sim = dexco::sim::Sim::new(&m);
    sim.reset_to_key(0).unwrap();
}

#[test]
fn the_morphology_preset_searches_the_shape_and_judges_on_a_hundred_held_out_pairs() {
    let cfg = dexco::run::config::CodesignConfig::preset("morphology").unwrap();
    cfg.check().unwrap();
    let shape: Vec<&Param> = cfg
        .stage1
        .params
        .iter()
        .filter(|p| p.is_morphology())
        .collect();
    assert!(shape.len() >= 10, "{shape:?}");
    assert!(cfg.stage1.params.contains(&Param::TipLengthScaleAll));
    assert_eq!(cfg.stage3.objects.len() * cfg.stage3.seeds.len(), 100);
    // An unknown preset is refused with the list of presets, this one among them.
    let (code, _, err) = dexco(&["codesign", "--preset", "nope", "--out", "/nonexistent"]);
    assert_eq!(code, 2);
    assert!(err.contains("morphology"), "{err}");
}

#[test]
fn the_finger_count_removes_the_middle_finger_or_adds_a_little_finger() {
    let cube = ObjectSpec::cube();
    let three = shaped(&[(Param::FingerCount, 3.0)]);
    let m = compiled(&three);
    assert_eq!(m.nu(), 12);
    assert!(m.find(ObjKind::Body, "mf_base").is_none());
    assert_eq!(
        body(&m, "rf_base"),
        body(&compiled(&Design::baseline()), "rf_base")
    );
    let five = shaped(&[(Param::FingerCount, 5.0)]);
    let m = compiled(&five);
    assert_eq!(m.nu(), 20);
    // The little finger is the ring finger's copy; the four are spaced evenly over the index-to-ring span.
    let ys: Vec<f64> = ["ff", "mf", "rf", "lf"]
        .iter()
        .map(|f| body(&m, &format!("{f}_base")).0[1])
        .collect();
    for w in ys.windows(2) {
        assert!(close(w[0] - w[1], 2.0 * 0.0435 / 3.0), "{ys:?}");
    }
    assert_eq!(body(&m, "lf_base").1, body(&m, "rf_base").1);
    assert_eq!(geom_size(&m, "lf_tip"), geom_size(&m, "rf_tip"));
    for (design, fingers) in [(three, 3), (five, 5)] {
        let s = Scene::build(&design, &cube).unwrap();
        assert_eq!(s.hand.fingers.len(), fingers);
        assert_eq!(s.ids.tip_sites.len(), fingers);
        assert_eq!(
            s.hand.space,
            DesignSpace::allegro(),
            "one design space for every count"
        );
        // Its scene file opens with the home keyframe.
        let again = Model::from_xml(&s.to_xml()).unwrap();
        let mut sim = dexco::sim::Sim::new(&again);
        sim.reset_to_key(0).unwrap();
    }
    // A count is a whole number; a search's proposal is rounded to one.
    let e = Design::baseline()
        .with(Param::FingerCount, 4.5)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("finger_count") && e.contains("whole number"),
        "{e}"
    );
    let dim = dexco::bayesopt::Dimension::full(Param::FingerCount);
    assert_eq!(
        (dim.value(0.0), dim.value(0.3), dim.value(0.8)),
        (3.0, 4.0, 5.0)
    );
    // Under MPPI a five-finger hand turns the cube a few steps without failing.
    let (code, out, err) = dexco(&[
        "evaluate",
        "--param",
        "finger_count=5",
        "--episodes",
        "1",
        "--set",
        "episode.steps=20",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains(" ok "), "{out}");
}

/// The search-strategies measurement, tiny: every arm spends its budget (the per-count arm a third on each count),
/// the random arm reuses the evaluations its random starts share with the BO arm, every pick and both reference
/// hands are judged, and a run cut short resumes to the same table without evaluating anything twice.
#[test]
fn the_search_strategies_bench_runs_every_arm_and_resumes_to_the_same_table() {
    use dexco::bench::search::{Plan, run};
    let dir = tempfile::tempdir().unwrap();
    let plan = Plan {
        repeats: 1,
        budget: 3,
        steps: 4,
        judge_objects: vec!["heldout10:0".into()],
        judge_seeds: vec![8200],
    };
    // The tables without their CPU-seconds column, which is measured anew by whatever runs again.
    let without_cpu = |table: &str| -> String {
        table
            .lines()
            .map(|l| match l.trim_end_matches('|').rfind('|') {
                Some(cut) if l.matches('|').count() == 6 => l[..cut].to_string(),
                _ => l.to_string(),
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let table = run(dir.path(), &plan, 1).unwrap();
    for arm in ["bo_rounded", "random", "bo_per_count"] {
        assert!(
            table.contains(&format!("| {arm} |")),
            "{arm} missing:\n{table}"
        );
    }
    // The rows without their CPU times, which differ from run to run.
    let rows = |name: &str| -> Vec<serde_json::Value> {
        std::fs::read_to_string(dir.path().join(name))
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("cpu_s");
                v
            })
            .collect()
    };
    let evaluations = rows("evaluations.jsonl");
    assert_eq!(evaluations.len(), 9, "3 per arm");
    // At a budget of 3 both full-space arms take only random starts, with the same seed: the same designs.
    let random: Vec<&serde_json::Value> = evaluations
        .iter()
        .filter(|r| r["arm"] == "random")
        .collect();
    assert!(
        random.iter().all(|r| r["reused"] == true),
        "the random arm re-ran shared designs"
    );
    assert!(
        evaluations
            .iter()
            .filter(|r| r["arm"] != "random")
            .all(|r| r["reused"] == false)
    );
    let counts: Vec<f64> = evaluations
        .iter()
        .filter(|r| r["arm"] == "bo_per_count")
        .map(|r| r["count"].as_f64().unwrap())
        .collect();
    assert_eq!(counts, [3.0, 4.0, 5.0]);
    let judged = rows("judged.jsonl");
    assert!(
        judged.len() >= 5,
        "baseline, paper and three picks: {judged:?}"
    );
    // Cut the run after its fourth evaluation and its reference hands: it resumes to the same table.
    let text = std::fs::read_to_string(dir.path().join("evaluations.jsonl")).unwrap();
    let kept: String = text.lines().take(4).map(|l| format!("{l}\n")).collect();
    std::fs::write(dir.path().join("evaluations.jsonl"), kept).unwrap();
    let text = std::fs::read_to_string(dir.path().join("judged.jsonl")).unwrap();
    let kept: String = text.lines().take(2).map(|l| format!("{l}\n")).collect();
    std::fs::write(dir.path().join("judged.jsonl"), kept).unwrap();
    assert_eq!(
        without_cpu(&run(dir.path(), &plan, 1).unwrap()),
        without_cpu(&table)
    );
    assert_eq!(rows("evaluations.jsonl"), evaluations);
    assert_eq!(
        without_cpu(&run(dir.path(), &plan, 1).unwrap()),
        without_cpu(&table),
        "a finished run reruns to its table"
    );
    assert_eq!(rows("evaluations.jsonl").len(), 9);
}
