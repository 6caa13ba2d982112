//! Hands from MJCF: the LEAP hand (hands/leap) settles with each built-in shape and MPPI turns the cube; bad hand
//! files are bad input (one line naming the input, exit code 2); a run refuses a resume on another hand file and
//! records where its hand is, for its workers.

mod common;
use common::{dexco, max_deviation_over};
use dexco::design::{Design, Param};
use dexco::hands::HandSpec;
use dexco::run::hand_file::RunHandError;
use dexco::scene::{self, ObjectSpec, Scene};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn leap_xml() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/leap/right_hand.xml")
}

fn leap() -> Arc<HandSpec> {
    Arc::new(HandSpec::from_file(&leap_xml(), None).unwrap())
}

#[test]
fn the_leap_hand_holds_every_shape_at_home_for_ten_seconds() {
    let hand = leap();
    for name in scene::BUILTIN_OBJECTS {
        let s = Scene::build_on(
            hand.clone(),
            &hand.baseline(),
            &ObjectSpec::named(name).unwrap(),
        )
        .unwrap();
        // The object rests on the palm, in contact with the hand.
        let sim = s.sim_at_home();
        let touching = sim
            .contacts()
            .filter(|c| c.geom1 == s.ids.object_geom || c.geom2 == s.ids.object_geom)
            .count();
        assert!(touching >= 2, "{name}: {touching} contacts at home");
        let (d, a) = max_deviation_over(&s, 10.0);
        eprintln!(
            "LEAP {name}: moved {:.2} mm, turned {:.4} rad in 10 s",
            d * 1e3,
            a
        );
        assert!(d < 0.002 && a < 0.05, "{name} moved {d} m / {a} rad");
    }
}

#[test]
fn the_leap_hand_takes_the_runtime_design_values() {
    let hand = leap();
    let mut d = hand.baseline();
    d.kp = 7.0;
    d.joint_damping = 0.2;
    d.mass_scale = 1.5;
    let s = Scene::build_on(hand.clone(), &d, &ObjectSpec::cube()).unwrap();
    let m = &s.model;
    for a in 0..16 {
        assert_eq!(m.actuator_gainprm()[10 * a], 7.0);
    }
    for &dof in &s.ids.hand_dof {
        assert_eq!(m.dof_damping()[dof], 0.2);
    }
    assert!((m.body_mass()[s.ids.palm_body] - 1.5 * hand.palm_mass).abs() < 1e-12);
    // Fingertip length cannot apply to a mesh tip: an error, never ignored.
    d.set(Param::TipLengthScaleAll, 1.5).unwrap();
    let e = Scene::build_on(hand, &d, &ObjectSpec::cube())
        .err()
        .expect("a mesh tip cannot be lengthened");
    assert!(e.to_string().contains("tip_length_scale"), "{e}");
}

#[test]
fn mppi_turns_the_cube_on_the_leap_hand() {
    let (rot, dropped) = common::mppi_on_the_cube(&leap_xml(), 500);
    // Measured 4.63 rad, no drop.
    assert!(rot >= 2.5, "turned {rot} rad");
    assert!(!dropped);
}

/// A copy of the LEAP hand in `dir` with `edit` applied to its MJCF and `edit_map` to its mapping.
fn leap_copy(
    dir: &Path,
    name: &str,
    edit: impl Fn(String) -> String,
    edit_map: impl Fn(String) -> String,
) -> String {
    let src = leap_xml();
    let src_dir = src.parent().unwrap();
    let d = dir.join(name);
    std::fs::create_dir_all(d.join("assets")).unwrap();
    for mesh in ["tip.obj", "thumb_tip.obj"] {
        std::fs::copy(
            src_dir.join("assets").join(mesh),
            d.join("assets").join(mesh),
        )
        .unwrap();
    }
    let xml = edit(std::fs::read_to_string(&src).unwrap());
    let map = edit_map(std::fs::read_to_string(src.with_extension("toml")).unwrap());
    std::fs::write(d.join("hand.xml"), xml).unwrap();
    std::fs::write(d.join("hand.toml"), map).unwrap();
    d.join("hand.xml").to_str().unwrap().to_string()
}

/// A copy of the Shadow hand in `dir` with `edit` applied to its MJCF.
fn shadow_copy(dir: &Path, edit: impl Fn(String) -> String) -> String {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/shadow_hand/right_hand.xml");
    let d = dir.join("shadow");
    std::fs::create_dir_all(&d).unwrap();
    let xml = edit(std::fs::read_to_string(&src).unwrap());
    std::fs::write(d.join("hand.xml"), xml).unwrap();
    std::fs::copy(src.with_extension("toml"), d.join("hand.toml")).unwrap();
    d.join("hand.xml").to_str().unwrap().to_string()
}

#[test]
fn bad_hands_get_one_line_and_exit_code_2() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let out = t.join("s.xml");
    let same = |s: String| s;
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "MJCF that does not compile",
            leap_copy(
                t,
                "broken",
                |s| s.replacen("range=\"-0.314 2.23\"", "range=\"oops\"", 1),
                same,
            ),
            "does not compile",
        ),
        (
            "a missing joint",
            leap_copy(t, "nojoint", same, |s| {
                s.replacen("\"if_pip\"", "\"if_pipx\"", 1)
            }),
            "joint 'if_pipx' is not in",
        ),
        (
            "a missing fingertip geom",
            leap_copy(t, "nogeom", same, |s| {
                s.replacen("tip = \"if_tip\"", "tip = \"if_tipx\"", 1)
            }),
            "fingertip geom 'if_tipx' is not in",
        ),
        (
            "a missing palm body",
            leap_copy(t, "nopalm", same, |s| {
                s.replacen("palm = \"palm\"", "palm = \"hand\"", 1)
            }),
            "palm body 'hand' is not in",
        ),
        (
            "no position actuators",
            leap_copy(
                t,
                "motors",
                |s| {
                    s.replace("<position name=", "<motor name=")
                        .replace("<position kp=\"3.0\" kv=\"0.01\"/>", "")
                },
                same,
            ),
            "is not a position actuator",
        ),
        (
            "a fingertip geom on another finger",
            leap_copy(t, "wrongtip", same, |s| {
                s.replacen("tip = \"if_tip\"", "tip = \"mf_tip\"", 1)
            }),
            "fingertip geom 'mf_tip' is not on finger 'index'",
        ),
        (
            "a fingertip site that is not in the file",
            leap_copy(t, "nosite", same, |s| {
                s.replacen(
                    "tip = \"if_tip\"",
                    "tip = \"if_tip\"\ntip_site = \"if_nosuch\"",
                    1,
                )
            }),
            "fingertip site 'if_nosuch' is not in",
        ),
        (
            "a palm site on a finger",
            leap_copy(
                t,
                "fingersite",
                |s| {
                    s.replacen(
                        "<geom name=\"if_tip\"",
                        "<site name=\"on_finger\"/><geom name=\"if_tip\"",
                        1,
                    )
                },
                |s| {
                    s.replacen(
                        "palm = \"palm\"",
                        "palm = \"palm\"\npalm_site = \"on_finger\"",
                        1,
                    )
                },
            ),
            "palm site 'on_finger' is not on body 'palm'",
        ),
        (
            "a finger without joints",
            leap_copy(t, "nojoints", same, |s| {
                s.replacen(
                    "joints = [\"if_mcp\", \"if_rot\", \"if_pip\", \"if_dip\"]",
                    "joints = []",
                    1,
                )
            }),
            "finger 'index' has no joints",
        ),
        (
            "an actuator that drives no mapped joint",
            leap_copy(
                t,
                "extra",
                |s| {
                    s.replacen(
                        "<geom name=\"if_tip\"",
                        "<body name=\"extra\"><joint name=\"extra\" range=\"0 1\"/><geom size=\"0.001\" contype=\"0\" conaffinity=\"0\"/></body><geom name=\"if_tip\"",
                        1,
                    )
                    .replacen(
                        "</actuator>",
                        "<position name=\"extra_act\" joint=\"extra\" kp=\"1\"/></actuator>",
                        1,
                    )
                },
                same,
            ),
            "actuator 'extra_act' drives no mapped joint",
        ),
        (
            "a one-finger hand",
            leap_copy(t, "onefinger", same, |s| {
                s.split("\n[[finger]]")
                    .take(2)
                    .collect::<Vec<_>>()
                    .join("\n[[finger]]")
            }),
            "1 [[finger]] entry; a hand needs at least two fingers",
        ),
        (
            "a mapping that names a finger twice",
            leap_copy(t, "twice", same, |s| {
                s.replacen("name = \"middle\"", "name = \"index\"", 1)
            }),
            "finger 'index' is named twice",
        ),
        (
            "a number that is not finite",
            leap_copy(
                t,
                "nan",
                |s| {
                    s.replacen(
                        "<body name=\"palm\"",
                        "<body name=\"palm\" pos=\"nan 0 0\"",
                        1,
                    )
                },
                same,
            ),
            "<body name=\"palm\"> has a number that is not finite: pos=\"nan 0 0\"",
        ),
        (
            "an <include>",
            leap_copy(
                t,
                "include",
                |s| s.replacen("<compiler", "<include file=\"/etc/passwd\"/>\n<compiler", 1),
                same,
            ),
            "<include file=\"/etc/passwd\"> is not read by dexco",
        ),
        (
            "a tendon actuator whose tendon is missing",
            shadow_copy(t, |s| {
                s.replacen("tendon=\"rh_FFJ0\"", "tendon=\"rh_FFJ9\"", 1)
            }),
            "does not compile",
        ),
        (
            "a missing mapping file",
            {
                let p = leap_copy(t, "nomap", same, same);
                std::fs::remove_file(Path::new(&p).with_extension("toml")).unwrap();
                p
            },
            "needs a mapping TOML",
        ),
    ];
    // A design that sets a family the hand cannot take, before any episode runs.
    let (code, stdout, err) = dexco(&[
        "evaluate",
        "--hand",
        leap_xml().to_str().unwrap(),
        "--param",
        "tip_length_scale.if=1.5",
    ]);
    assert_eq!((code, stdout.as_str()), (2, ""), "{err}");
    assert!(
        err.trim().lines().count() == 1 && err.contains("tip_length_scale cannot apply to hand"),
        "{err}"
    );
    for (what, hand, expect) in cases {
        let (code, stdout, err) =
            dexco(&["scene", "--hand", &hand, "--out", out.to_str().unwrap()]);
        assert_eq!(code, 2, "{what}: exit {code}, stderr {err}");
        assert!(stdout.is_empty(), "{what}: stdout {stdout}");
        assert_eq!(err.trim().lines().count(), 1, "{what}: {err}");
        assert!(err.contains(expect), "{what}: {err}");
        assert!(
            err.contains("hand"),
            "{what}: the line names the hand input: {err}"
        );
    }
}

#[test]
fn params_names_the_families_a_hand_cannot_take() {
    let (code, stdout, err) = dexco(&["params", "--hand", leap_xml().to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains(
            "not applicable to hand right_hand: tip_length_scale (fingertip 'if_tip' is a mesh"
        ),
        "{stdout}"
    );
    let (_, allegro, _) = dexco(&["params"]);
    assert!(!allegro.contains("not applicable") && !allegro.contains("own values"));
    // The file's own values, which the baseline design replaces, beside the baseline and as a design file that
    // keeps them: the Menagerie LEAP hand's gains, joint values and frictions.
    assert!(stdout.contains("  kp: 3, baseline 10\n"), "{stdout}");
    let file = stdout
        .split("as a design file (--design FILE, or codesign --start FILE):\n")
        .nth(1)
        .expect("the design file's text");
    let tmp = tempfile::tempdir().unwrap();
    let own = tmp.path().join("own.toml");
    std::fs::write(&own, file).unwrap();
    let hand = leap();
    let d = Design::from_file_over(&own, &hand.baseline()).unwrap();
    let expected = [
        (d.kp, 3.0),
        (d.kv, 0.01),
        (d.joint_damping, 0.03),
        (d.armature, 0.0),
        (d.frictionloss, 0.001),
        (d.tip_friction, 0.5),
        (d.link_friction, 0.2),
    ];
    assert!(expected.iter().all(|(a, b)| a == b), "{expected:?}");
    // Evaluated on the hand, that design is the file's own numbers in the compiled scene.
    let s = Scene::build_on(hand, &d, &ObjectSpec::cube()).unwrap();
    assert_eq!(s.model.actuator_gainprm()[0], 3.0);
}

#[test]
fn a_run_refuses_a_resume_on_another_hand_file() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let store = dexco::store::Store::open(t).unwrap();
    let first = leap();
    dexco::run::hand_file::record(&store, &first).unwrap();
    dexco::run::hand_file::record(&store, &first).unwrap();
    let other = leap_copy(
        t,
        "other",
        |s| s.replacen("mass=\"0.237\"", "mass=\"0.3\"", 1),
        |s| s,
    );
    let other = HandSpec::from_file(Path::new(&other), None).unwrap();
    assert_ne!(other.hash, first.hash);
    let e = dexco::run::hand_file::record(&store, &other).unwrap_err();
    assert!(
        matches!(&e, RunHandError::AnotherHandFile { had, .. } if *had == first.hash)
            && e.is_input(),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .contains("resuming with another hand is refused"),
        "{e}"
    );
    // The built-in hand on a run begun on a file hand is refused too.
    assert!(matches!(
        dexco::run::hand_file::record(&store, &HandSpec::allegro()),
        Err(RunHandError::AnotherHandFile { .. })
    ));
}

/// A config file's `hand` is found beside the file, wherever dexco runs; an absolute path is kept.
#[test]
fn a_configs_hand_path_is_relative_to_the_config_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("configs");
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("leap.toml");
    std::fs::write(&config, "hand = \"../hands/leap.xml\"\n").unwrap();
    let cfg = dexco::pipeline::CodesignConfig::load("quick", Some(&config)).unwrap();
    assert_eq!(cfg.hand, Some(dir.join("../hands/leap.xml")));
    let absolute = leap_xml();
    std::fs::write(
        &config,
        format!("hand = {:?}\n", absolute.to_str().unwrap()),
    )
    .unwrap();
    let cfg = dexco::pipeline::CodesignConfig::load("quick", Some(&config)).unwrap();
    assert_eq!(cfg.hand, Some(absolute));
    // A mapping named apart is found the same way; without a hand it is bad input.
    std::fs::write(
        &config,
        "hand = \"h/leap.xml\"\nhand_map = \"m/leap.toml\"\n",
    )
    .unwrap();
    let cfg = dexco::pipeline::CodesignConfig::load("quick", Some(&config)).unwrap();
    assert_eq!(cfg.hand_map, Some(dir.join("m/leap.toml")));
    std::fs::write(&config, "hand_map = \"m/leap.toml\"\n").unwrap();
    let e = dexco::pipeline::CodesignConfig::load("quick", Some(&config)).unwrap_err();
    assert!(e.to_string().contains("hand_map"), "{e}");
}

/// A run's store records where its hand files are, absolute and canonical, so that a worker started anywhere
/// finds them; a store that has only the hash (from before the paths) gets them on a resume.
#[test]
fn a_run_records_its_hand_files_paths() {
    use dexco::run::hand_file::{record, recorded_hand, recorded_paths};
    let tmp = tempfile::tempdir().unwrap();
    let store = dexco::store::Store::open(tmp.path()).unwrap();
    // Relative to the cwd, which cargo sets to the package's root.
    let hand = HandSpec::from_file(Path::new("hands/leap/right_hand.xml"), None).unwrap();
    record(&store, &hand).unwrap();
    let canonical = |p: PathBuf| std::fs::canonicalize(p).unwrap();
    let paths = (
        canonical(leap_xml()),
        canonical(leap_xml().with_extension("toml")),
    );
    assert!(paths.0.is_absolute());
    assert_eq!(recorded_paths(&store).unwrap(), Some(paths.clone()));
    assert_eq!(
        store.meta("hand_path").unwrap(),
        Some(serde_json::json!(paths.0.to_str().unwrap()))
    );
    assert_eq!(
        store.meta("hand_map_path").unwrap(),
        Some(serde_json::json!(paths.1.to_str().unwrap()))
    );
    assert_eq!(recorded_hand(&store).unwrap().unwrap().hash, hand.hash);
    // An older store: only the hash. No hand to load until a resume records the paths.
    let run = |name: &str| {
        let dir = tmp.path().join(name);
        std::fs::create_dir(&dir).unwrap();
        dexco::store::Store::open(&dir).unwrap()
    };
    let old = run("old");
    old.set_meta("hand_sha256", &serde_json::json!(hand.hash))
        .unwrap();
    assert_eq!(recorded_paths(&old).unwrap(), None);
    assert!(recorded_hand(&old).unwrap().is_none());
    record(&old, &hand).unwrap();
    assert_eq!(recorded_paths(&old).unwrap(), Some(paths));
    // A recorded file that changed since: named, with both hashes.
    let copy = PathBuf::from(leap_copy(tmp.path(), "copy", |s| s, |s| s));
    let changed = run("changed");
    record(&changed, &HandSpec::from_file(&copy, None).unwrap()).unwrap();
    let xml = std::fs::read_to_string(&copy).unwrap();
    std::fs::write(&copy, xml.replacen("mass=\"0.237\"", "mass=\"0.3\"", 1)).unwrap();
    let e = recorded_hand(&changed).unwrap_err();
    assert!(
        matches!(&e, RunHandError::RecordedHandChanged { hash, .. } if *hash == hand.hash)
            && e.is_input(),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .contains(&format!("{}", canonical(copy).display())),
        "{e}"
    );
    // The built-in hand records nothing.
    let allegro = run("allegro");
    record(&allegro, &HandSpec::allegro()).unwrap();
    assert_eq!(recorded_paths(&allegro).unwrap(), None);
    assert!(recorded_hand(&allegro).unwrap().is_none());
}

/// A worker joins a study made on a file hand on that hand: given no `--hand`, it loads the file the study
/// recorded; where that file has moved, one line naming it and exit code 2, and `--hand` with where it is now.
/// A study whose store recorded only the hash needs `--hand`, as one on the built-in hand refuses a file hand
/// (PostgreSQL, where workers run).
#[test]
fn a_worker_takes_a_file_hands_study_on_its_hand() {
    use dexco::settings::Settings;
    use dexco::store::{EvalStatus, Store};
    let pg = common::pg_server::PgServer::start();
    let url = pg.url();
    let tmp = tempfile::tempdir().unwrap();
    let mut settings = Settings::default();
    (
        settings.mppi.samples,
        settings.mppi.horizon,
        settings.episode.steps,
    ) = (8, 8, 5);
    let study = |name: &str, hand: Option<&HandSpec>| -> Store {
        let store = Store::connect(&url, name, std::time::Duration::from_secs(60)).unwrap();
        store.pin_config("test study").unwrap();
        if let Some(hand) = hand {
            dexco::run::hand_file::record(&store, hand).unwrap();
        }
        let design = hand.map_or_else(Design::baseline, |h| h.baseline());
        store
            .insert_pending(&common::pending_cube_row_of(0, 0, &settings, &design))
            .unwrap();
        store
    };
    let leap = leap();
    let on_leap = study("leap", Some(&leap));
    let on_allegro = study("allegro", None);
    // A study from before the paths were recorded.
    let on_old = study("old", None);
    on_old
        .set_meta("hand_sha256", &serde_json::json!(leap.hash))
        .unwrap();
    // A study on a copy of the LEAP hand that then moves away.
    let copy = PathBuf::from(leap_copy(tmp.path(), "copy", |s| s, |s| s));
    let on_moved = study("moved", Some(&HandSpec::from_file(&copy, None).unwrap()));
    let recorded = std::fs::canonicalize(&copy).unwrap();
    std::fs::rename(tmp.path().join("copy"), tmp.path().join("moved")).unwrap();
    let moved = tmp.path().join("moved/hand.xml");
    let worker = |name: &str, hand: &[&str]| {
        common::dexco_command()
            .args([
                "worker",
                "--store",
                &url,
                "--study",
                name,
                "--max-evaluations",
                "1",
            ])
            .args(hand)
            .output()
            .unwrap()
    };
    let refused = |name: &str, hand: &[&str], says: &[&str]| {
        let out = worker(name, hand);
        let err = String::from_utf8_lossy(&out.stderr);
        eprintln!("{name}: {}", err.trim());
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{name}: {err}");
        for s in says {
            assert!(err.contains(s), "{name}: {err} does not say {s}");
        }
    };
    // The old study: the worker is on the built-in hand, refused.
    refused("old", &[], &["give its --hand", &leap.hash]);
    refused(
        "allegro",
        &["--hand", leap_xml().to_str().unwrap()],
        &["built-in"],
    );
    refused(
        "moved",
        &[],
        &[recorded.to_str().unwrap(), &leap.hash, "pass --hand"],
    );
    // A worker for every study of the store has one hand: refused while a study runs on a hand file.
    let out = common::dexco_command()
        .args(["worker", "--store", &url, "--max-evaluations", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.trim().lines().count() == 1 && err.contains("start it with --study leap"),
        "{err}"
    );
    for s in [&on_old, &on_allegro, &on_moved] {
        assert_eq!(s.all().unwrap()[0].status, EvalStatus::Pending);
    }
    for (store, name, hand) in [
        (&on_leap, "leap", vec![]),
        (&on_moved, "moved", vec!["--hand", moved.to_str().unwrap()]),
        (&on_allegro, "allegro", vec![]),
    ] {
        let out = worker(name, &hand);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(store.all().unwrap()[0].status, EvalStatus::Ok, "{name}");
    }
    // The same row: the same returns on the LEAP hand and its copy, others on the built-in hand.
    let returns = |s: &Store| -> Vec<serde_json::Value> {
        let episodes = s.all().unwrap()[0].episodes.clone().unwrap();
        let episodes = episodes.as_array().unwrap();
        episodes.iter().map(|e| e["return"].clone()).collect()
    };
    assert_eq!(returns(&on_leap), returns(&on_moved));
    assert_ne!(returns(&on_leap), returns(&on_allegro));
}

/// The built-in hand written out as a hand file (its generated MJCF and `hands/allegro.toml`) and read back by
/// `--hand`: at the baseline its scene is the built-in hand's scene bit for bit; its capsule fingertips stretch
/// along their axis, base end fixed, the fingertip site carried with the far end. Where that differs from the
/// generator's fingertip length (which stretches the distal link and the tip from the distal joint and scales
/// their masses), the differences are these assertions' (docs/hands.md lists them).
#[test]
fn the_built_in_hand_as_a_hand_file_gives_its_scene_and_stretches_its_capsule_tips() {
    let dir = tempfile::tempdir().unwrap();
    let xml = dir.path().join("allegro.xml");
    std::fs::write(&xml, dexco::allegro::hand_mjcf(&Design::baseline())).unwrap();
    std::fs::write(dir.path().join("allegro.toml"), dexco::allegro::MAPPING).unwrap();
    let file = Arc::new(HandSpec::from_file(&xml, None).unwrap());
    assert_eq!(file.no_tip_length, None, "capsule tips can be stretched");
    let cube = ObjectSpec::cube();
    let builtin = Scene::build_on(HandSpec::allegro(), &Design::baseline(), &cube).unwrap();
    let from_file = Scene::build_on(file.clone(), &Design::baseline(), &cube).unwrap();
    assert!(
        builtin.model.to_mjb() == from_file.model.to_mjb(),
        "the baseline hand read as a file compiles to the built-in hand's scene"
    );
    assert_eq!(builtin.home, from_file.home);

    let longer = Design::baseline()
        .with(Param::parse("tip_length_scale.ff").unwrap(), 1.6)
        .unwrap();
    let gen_scene = Scene::build_on(HandSpec::allegro(), &longer, &cube).unwrap();
    let file_scene = Scene::build_on(file, &longer, &cube).unwrap();
    let (g, m) = (&gen_scene.model, &file_scene.model);
    let tip = file_scene.ids.tip_geoms[0];
    let site = file_scene.ids.tip_sites[0];
    let (h, z, site_z) = (0.01, 0.019, 0.029);
    // The file route: half-length 1.6×, base end (z − h) fixed, the site at the far end moved by 2·0.6·h.
    assert!((m.geom_size()[3 * tip + 1] - 1.6 * h).abs() < 1e-12);
    assert!((m.geom_pos()[3 * tip + 2] - (z + 0.6 * h)).abs() < 1e-12);
    assert!((m.site_pos()[3 * site + 2] - (site_z + 1.2 * h)).abs() < 1e-12);
    // The generator: the same half-length, the tip and its site scaled from the distal joint instead.
    assert!((g.geom_size()[3 * tip + 1] - 1.6 * h).abs() < 1e-12);
    assert!((g.geom_pos()[3 * tip + 2] - 1.6 * z).abs() < 1e-12);
    // The other fingers are untouched on both routes.
    for f in 1..4 {
        let t = file_scene.ids.tip_geoms[f];
        let base = builtin.model.geom_size()[3 * t + 1];
        assert_eq!(m.geom_size()[3 * t + 1], base);
        assert_eq!(g.geom_size()[3 * t + 1], base);
    }
    // The generator also stretches the distal box and scales the two links' masses; the file route does not.
    let distal = m.geom_bodyid()[tip] as usize;
    assert!(g.body_mass()[distal] > m.body_mass()[distal]);

    // A tip inside a <frame> cannot be rewritten in its body's frame: the family is refused, with the reason.
    let framed = dir.path().join("framed.xml");
    let text = dexco::allegro::hand_mjcf(&Design::baseline());
    let at = text.find("<geom name=\"ff_tip\"").unwrap();
    let end = at + text[at..].find("/>").unwrap() + 2;
    let text = format!(
        "{}<frame pos=\"0 0 0.001\">{}</frame>{}",
        &text[..at],
        &text[at..end],
        &text[end..]
    );
    std::fs::write(&framed, text).unwrap();
    std::fs::write(dir.path().join("framed.toml"), dexco::allegro::MAPPING).unwrap();
    let framed = HandSpec::from_file(&framed, None).unwrap();
    let why = framed.no_tip_length.expect("a framed tip is not stretched");
    assert!(why.contains("<frame>"), "{why}");
}

/// A co-design on the LEAP hand, as small as a run gets, goes through every stage to its report: the report and
/// the best scene are the LEAP hand's, and the fingertip length (mesh tips) is left out of the search.
#[test]
fn a_codesign_on_the_leap_hand_runs_to_its_report() {
    let tiny = common::tiny::Tiny {
        threads: 2,
        parallel_designs: 1,
        friction_objects: &["set10:0", "set10:1"],
        params: &["kp", "tip_length_scale"],
        steps: 10,
        stage3_steps: 5,
        fingertips: &[1.5],
    };
    // A copy of the hand with its mapping moved away: the config names both, relative to the config file.
    let dir = tempfile::tempdir().unwrap();
    leap_copy(dir.path(), "leap", |s| s, |s| s);
    std::fs::rename(
        dir.path().join("leap/hand.toml"),
        dir.path().join("mapping.toml"),
    )
    .unwrap();
    let toml = format!(
        "hand = \"leap/hand.xml\"\nhand_map = \"mapping.toml\"\n{}",
        tiny.toml()
    );
    let (run, stdout) = common::tiny::run_config_in(
        &toml,
        &dir.path().join("leap.toml"),
        &dir.path().join("run"),
    );
    assert!(
        stdout.contains("hand hand: no fingertip-length search"),
        "{stdout}"
    );
    let summary = std::fs::read_to_string(run.join("report/summary.md")).unwrap();
    let hash = leap().hash.clone();
    assert!(
        summary.contains(&format!("leap/hand.xml (sha256 {hash})")),
        "{summary}"
    );
    let cfg: toml::Value =
        toml::from_str(&std::fs::read_to_string(run.join("config.toml")).unwrap()).unwrap();
    assert_eq!(
        cfg["stage1"]["params"].as_array().unwrap().len(),
        1,
        "kp alone"
    );
    let sweep = cfg.get("fingertips").and_then(|f| f.get("values"));
    assert!(
        sweep
            .and_then(|v| v.as_array())
            .is_none_or(|v| v.is_empty()),
        "{sweep:?}"
    );
    let best = std::fs::read_to_string(run.join("best_scene.xml")).unwrap();
    assert!(best.contains("<mujoco model=\"dexco_hand_cube\">"));
    assert_eq!(dexco::sim::Model::from_xml(&best).unwrap().nu(), 16);
    assert!(run.join("report/index.html").is_file());
}
