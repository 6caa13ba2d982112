//! Custom objects (`SHAPE:key=value,...`): they build with the values given, settle and stay put; each bad spec
//! is refused with its own message.

mod common;
use common::max_deviation_over;
use dexco::design::Design;
use dexco::scene::{self, ObjectSpec, Scene, Shape, contact_friction};

#[test]
fn custom_objects_build_settle_and_stay_put() {
    let cases = [
        (
            "cube:edge=0.055,friction=0.35,mass=0.1",
            Shape::Cube { edge: 0.055 },
            0.35,
            0.1,
        ),
        (
            "cylinder:radius=0.03,height=0.05,friction=0.4,mass=0.09",
            Shape::Cylinder {
                radius: 0.03,
                height: 0.05,
            },
            0.4,
            0.09,
        ),
        // Unspecified keys keep the built-in prism's values (side 0.06, friction 0.5).
        (
            "prism:height=0.035,mass=0.2",
            Shape::Prism {
                side: 0.06,
                height: 0.035,
            },
            0.5,
            0.2,
        ),
    ];
    let design = Design::baseline();
    for (spec, shape, friction, mass) in cases {
        let object = ObjectSpec::named(spec).unwrap();
        assert_eq!(
            (object.shape, object.friction, object.mass),
            (shape, friction, mass),
            "{spec}"
        );
        assert_eq!(object.name, spec);
        let scene = Scene::build(&design, &object).unwrap();
        let m = &scene.model;
        // The values reach the compiled model: mass, size, and the friction rule of the fingertip pairs.
        assert!(
            (m.body_mass()[scene.ids.object_body] - mass).abs() < 1e-12,
            "{spec}: mass"
        );
        let size = &m.geom_size()[3 * scene.ids.object_geom..3 * scene.ids.object_geom + 3];
        let expected: [f64; 2] = match shape {
            Shape::Cube { edge } => [edge / 2.0, edge / 2.0],
            Shape::Cylinder { radius, height } => [radius, height / 2.0],
            Shape::Prism { side, height } => [side / 2.0, height / 2.0],
        };
        let got = match shape {
            Shape::Prism { .. } => [size[0], size[2]],
            _ => [size[0], size[1]],
        };
        assert!(
            (got[0] - expected[0]).abs() < 1e-12 && (got[1] - expected[1]).abs() < 1e-12,
            "{spec}: {size:?}"
        );
        for &p in &scene.ids.tip_pairs {
            let want = contact_friction(design.tip_friction, friction);
            assert!(
                (m.pair_friction()[5 * p] - want).abs() < 1e-12,
                "{spec}: pair friction"
            );
        }
        let (d, a) = max_deviation_over(&scene, 5.0);
        eprintln!("{spec}: moved {:.2} mm, turned {a:.4} rad in 5 s", d * 1e3);
        assert!(d < 0.002 && a < 0.05, "{spec} moved {d} m / {a} rad");
    }
}

#[test]
fn each_bad_object_spec_gives_its_message() {
    for (spec, needle) in [
        ("cube:edge=0.5", "edge = 0.5 m is out of range [0.02, 0.1]"),
        ("cube:edge=0.01", "edge = 0.01 m is out of range"),
        ("cylinder:radius=0.2", "radius = 0.2 m is out of range"),
        (
            "prism:side=0.06,height=0.001",
            "height = 0.001 m is out of range",
        ),
        ("cube:mass=0.6", "mass = 0.6 kg is out of range [0.02, 0.5]"),
        ("cube:mass=0.001", "mass = 0.001 kg is out of range"),
        (
            "cube:friction=0.01",
            "friction = 0.01 is out of range [0.05, 1.5]",
        ),
        ("cube:friction=2", "friction = 2 is out of range"),
        ("cube:friction=nan", "friction = NaN is out of range"),
        ("cube:mass=inf", "mass = inf kg is out of range"),
        (
            "cube:radius=0.03",
            "unknown key 'radius' for a cube (keys: edge, friction, mass)",
        ),
        (
            "cylinder:edge=0.05",
            "unknown key 'edge' for a cylinder (keys: radius, height, friction, mass)",
        ),
        (
            "prism:colour=1",
            "unknown key 'colour' for a prism (keys: side, height, friction, mass)",
        ),
        ("cube:edge=0.05,edge=0.06", "'edge' is given twice"),
        ("cube:edge", "'edge' is not key=value"),
        ("cube:", "'' is not key=value"),
        ("cube:edge=0.05,", "'' is not key=value"),
        ("cube:edge=big", "edge = 'big' is not a number"),
        ("sphere:radius=0.03", "unknown object 'sphere:radius=0.03'"),
    ] {
        let e = ObjectSpec::named(spec).unwrap_err().to_string();
        assert!(e.contains(needle), "{spec}: {e}");
        if !spec.starts_with("sphere") {
            assert!(e.starts_with(&format!("object '{spec}': ")), "{spec}: {e}");
        }
    }
    // Set members keep working next to the custom syntax.
    assert_eq!(ObjectSpec::named("set10:3").unwrap().name, "set10:3");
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

#[test]
fn the_replication_set_is_disjoint_from_the_search_and_held_out_sets_and_settles() {
    let replica = scene::object_set("replica10").unwrap();
    assert_eq!(replica.len(), 10);
    // The earlier sets are drawn as before: a third set does not move them.
    assert_eq!(
        scene::object_set("heldout10").unwrap()[0],
        ObjectSpec::named("heldout10:0").unwrap()
    );
    for set in ["set10", "heldout10"] {
        for other in scene::object_set(set).unwrap() {
            for o in &replica {
                assert!(!o.same_object(&other), "{} equals {}", o.name, other.name);
            }
        }
    }
    for (i, o) in replica.iter().enumerate() {
        assert_eq!(o.name, format!("replica10:{i}"));
        assert_eq!(ObjectSpec::named(&o.name).unwrap(), *o);
        assert!((0.15..=0.8).contains(&o.friction), "{o:?}");
        let s = Scene::build(&Design::baseline(), o).unwrap();
        let (d, _) = max_deviation_over(&s, 2.0);
        assert!(d < 0.002, "{} moved {d} m", o.name);
    }
    let e = scene::object_set("replica11").unwrap_err().to_string();
    assert!(e.contains("replica10"), "{e}");
}
