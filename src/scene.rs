//! Objects, the scene (hand + object + contacts) and its settled initial state.
//!
//! Hand–object contacts are explicit contact pairs whose friction is the geometric mean √(μ_hand·μ_object):
//! MuJoCo's default rule takes the larger of the two geoms' frictions, which would hide the fingertip friction
//! behind a grippy object. Every geom has `contype = conaffinity = 0`, so the pairs listed here are the only
//! contacts MuJoCo ever tests (collision filtering).

use crate::allegro::fmt_num;
use crate::design::{Design, JointName};
use crate::hands::HandSpec;
use crate::sim::{Model, ObjKind, Sim, SimError};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::fmt::Write;
use std::ops::Range;

/// The default class the hand's own defaults go into in a scene (the scene's root defaults turn off every
/// contact but the explicit pairs).
const HAND_CLASS: &str = "dexco_hand";

/// Physics time step (s).
pub const PHYSICS_DT: f64 = 0.005;
/// Default object friction of the built-in objects.
pub const DEFAULT_OBJECT_FRICTION: f64 = 0.5;
/// Default object mass (kg).
pub const DEFAULT_OBJECT_MASS: f64 = 0.1;

/// Object shapes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A cube of the given edge (m).
    Cube { edge: f64 },
    /// A cylinder, axis vertical.
    Cylinder { radius: f64, height: f64 },
    /// A flat square box.
    Prism { side: f64, height: f64 },
}

impl Shape {
    /// Half of the object's height: its centre's height above the palm when it rests there.
    pub fn half_height(&self) -> f64 {
        match *self {
            Shape::Cube { edge } => edge / 2.0,
            Shape::Cylinder { height, .. } | Shape::Prism { height, .. } => height / 2.0,
        }
    }

    /// Distance from a point in the object frame to the object's surface (0 inside).
    pub fn distance_outside(&self, p: [f64; 3]) -> f64 {
        match *self {
            Shape::Cube { edge } => box_distance(p, [edge / 2.0; 3]),
            Shape::Prism { side, height } => {
                box_distance(p, [side / 2.0, side / 2.0, height / 2.0])
            }
            Shape::Cylinder { radius, height } => {
                let radial = (p[0].hypot(p[1]) - radius).max(0.0);
                let axial = (p[2].abs() - height / 2.0).max(0.0);
                radial.hypot(axial)
            }
        }
    }

    fn mjcf(&self) -> String {
        match *self {
            Shape::Cube { edge } => {
                format!("type=\"box\" size=\"{0} {0} {0}\"", fmt_num(edge / 2.0))
            }
            Shape::Prism { side, height } => {
                format!(
                    "type=\"box\" size=\"{0} {0} {1}\"",
                    fmt_num(side / 2.0),
                    fmt_num(height / 2.0)
                )
            }
            Shape::Cylinder { radius, height } => {
                format!(
                    "type=\"cylinder\" size=\"{} {}\"",
                    fmt_num(radius),
                    fmt_num(height / 2.0)
                )
            }
        }
    }
}

fn box_distance(p: [f64; 3], half: [f64; 3]) -> f64 {
    let d: Vec<f64> = (0..3).map(|i| (p[i].abs() - half[i]).max(0.0)).collect();
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// An object to rotate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectSpec {
    pub name: String,
    pub shape: Shape,
    pub mass: f64,
    pub friction: f64,
}

/// Names of the built-in single objects.
pub const BUILTIN_OBJECTS: [&str; 3] = ["cube", "cylinder", "prism"];
/// Names of the built-in object sets.
pub const OBJECT_SETS: [&str; 3] = ["set10", "heldout10", "replica10"];

/// Errors in naming objects.
#[derive(Debug, thiserror::Error)]
pub enum ObjectError {
    #[error(
        "unknown object '{}': choose cube, cylinder, prism, a custom SHAPE:key=value,... or a member of a set such as set10:3 (sets: set10, heldout10, replica10)", crate::design::printable(.0)
    )]
    Unknown(String),
    #[error(
        "unknown object set '{}': choose set10 (the search set), heldout10 (held out for the final test) or replica10 (held out for a replication)", crate::design::printable(.0)
    )]
    UnknownSet(String),
    /// A custom object spec (`cube:edge=0.055,mass=0.1`) with a bad entry.
    #[error("object '{}': {}", crate::design::printable(.spec), crate::design::printable(.problem))]
    BadSpec { spec: String, problem: String },
}

/// Range of a custom object's sizes (edge, radius, side, height; m).
pub const OBJECT_SIZE_RANGE: (f64, f64) = (0.02, 0.10);
/// Range of a custom object's mass (kg).
pub const OBJECT_MASS_RANGE: (f64, f64) = (0.02, 0.5);
/// Range of a custom object's friction.
pub const OBJECT_FRICTION_RANGE: (f64, f64) = (0.05, 1.5);

/// Parses `SHAPE:key=value,...` over the built-in shape's values: the keys are the shape's sizes (`edge`;
/// `radius`, `height`; `side`, `height`), `friction` and `mass`, each once.
fn custom_object(spec: &str, shape: &str, entries: &str) -> Result<ObjectSpec, ObjectError> {
    let bad = |problem: String| ObjectError::BadSpec {
        spec: spec.to_string(),
        problem,
    };
    let mut object = ObjectSpec::named(shape)?;
    object.name = spec.to_string();
    let keys: &[&str] = match shape {
        "cube" => &["edge", "friction", "mass"],
        "cylinder" => &["radius", "height", "friction", "mass"],
        _ => &["side", "height", "friction", "mass"],
    };
    let mut seen: Vec<&str> = Vec::new();
    for entry in entries.split(',') {
        let (key, value) = entry
            .split_once('=')
            .ok_or_else(|| bad(format!("'{}' is not key=value", entry.trim())))?;
        let key = key.trim();
        if !keys.contains(&key) {
            return Err(bad(format!(
                "unknown key '{key}' for a {shape} (keys: {})",
                keys.join(", ")
            )));
        }
        if seen.contains(&key) {
            return Err(bad(format!("'{key}' is given twice")));
        }
        seen.push(key);
        let v: f64 = value
            .trim()
            .parse()
            .map_err(|_| bad(format!("{key} = '{}' is not a number", value.trim())))?;
        let ((lo, hi), unit) = match key {
            "friction" => (OBJECT_FRICTION_RANGE, ""),
            "mass" => (OBJECT_MASS_RANGE, " kg"),
            _ => (OBJECT_SIZE_RANGE, " m"),
        };
        if !(lo..=hi).contains(&v) {
            return Err(bad(format!(
                "{key} = {v}{unit} is out of range [{lo}, {hi}]"
            )));
        }
        match (&mut object.shape, key) {
            (_, "friction") => object.friction = v,
            (_, "mass") => object.mass = v,
            (Shape::Cube { edge }, _) => *edge = v,
            (Shape::Cylinder { radius, .. }, "radius") => *radius = v,
            (Shape::Prism { side, .. }, "side") => *side = v,
            (Shape::Cylinder { height, .. } | Shape::Prism { height, .. }, _) => *height = v,
        }
    }
    Ok(object)
}

impl ObjectSpec {
    /// The 5 cm, 0.1 kg cube.
    pub fn cube() -> ObjectSpec {
        ObjectSpec {
            name: "cube".into(),
            shape: Shape::Cube { edge: 0.05 },
            mass: DEFAULT_OBJECT_MASS,
            friction: DEFAULT_OBJECT_FRICTION,
        }
    }

    /// A built-in object (`cube`, `cylinder`, `prism`), a set member (`set10:3`), or a custom object over a
    /// built-in shape (`cube:edge=0.055,friction=0.35,mass=0.1`; metres, kg; unspecified keys keep the shape's
    /// values; sizes 0.02–0.10 m, mass 0.02–0.5 kg, friction 0.05–1.5).
    pub fn named(name: &str) -> Result<ObjectSpec, ObjectError> {
        if let Some((shape, entries)) = name.split_once(':')
            && BUILTIN_OBJECTS.contains(&shape.trim())
        {
            return custom_object(name.trim(), shape.trim(), entries);
        }
        match name {
            "cube" => Ok(ObjectSpec::cube()),
            "cylinder" => Ok(ObjectSpec {
                name: name.into(),
                shape: Shape::Cylinder {
                    radius: 0.03,
                    height: 0.05,
                },
                mass: DEFAULT_OBJECT_MASS,
                friction: DEFAULT_OBJECT_FRICTION,
            }),
            "prism" => Ok(ObjectSpec {
                name: name.into(),
                shape: Shape::Prism {
                    side: 0.06,
                    height: 0.03,
                },
                mass: DEFAULT_OBJECT_MASS,
                friction: DEFAULT_OBJECT_FRICTION,
            }),
            _ => {
                let (set, index) = name
                    .split_once(':')
                    .ok_or_else(|| ObjectError::Unknown(name.into()))?;
                let index: usize = index
                    .parse()
                    .map_err(|_| ObjectError::Unknown(name.into()))?;
                object_set(set)
                    .map_err(|_| ObjectError::Unknown(name.into()))?
                    .into_iter()
                    .nth(index)
                    .ok_or_else(|| ObjectError::Unknown(name.into()))
            }
        }
    }
}

/// A named, seeded set of 10 objects: shapes in turn cube, cylinder, prism; cube edges 5–7 cm; friction drawn
/// uniformly in [0.15, 0.8]. `set10` serves the friction study and the search; `heldout10` (another seed) is
/// kept for the final comparison on objects the search never saw; `replica10` (a third seed) is held out for a
/// replication of that comparison. A member of a later set that equals a member of an earlier one (same shape,
/// sizes, mass and friction) is drawn again, so the three sets are disjoint by construction.
pub fn object_set(name: &str) -> Result<Vec<ObjectSpec>, ObjectError> {
    let order = OBJECT_SETS
        .iter()
        .position(|s| *s == name)
        .ok_or_else(|| ObjectError::UnknownSet(name.into()))?;
    let mut earlier: Vec<ObjectSpec> = Vec::new();
    for set in &OBJECT_SETS[..order] {
        earlier.extend(draw_object_set(set, &earlier));
    }
    Ok(draw_object_set(name, &earlier))
}

/// The seed of a built-in set's draw.
fn object_set_seed(name: &str) -> u64 {
    match name {
        "set10" => 10,
        "heldout10" => 1010,
        _ => 2010,
    }
}

/// Draws set `name`, each member drawn again while it equals one of `avoid` (the earlier sets' members).
fn draw_object_set(name: &str, avoid: &[ObjectSpec]) -> Vec<ObjectSpec> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(object_set_seed(name));
    (0..10)
        .map(|i| {
            loop {
                let shape = match i % 3 {
                    0 => Shape::Cube {
                        edge: rng.random_range(0.05..=0.07),
                    },
                    1 => Shape::Cylinder {
                        radius: rng.random_range(0.025..=0.035),
                        height: rng.random_range(0.05..=0.07),
                    },
                    _ => Shape::Prism {
                        side: rng.random_range(0.05..=0.07),
                        height: rng.random_range(0.025..=0.035),
                    },
                };
                let object = ObjectSpec {
                    name: format!("{name}:{i}"),
                    shape,
                    mass: DEFAULT_OBJECT_MASS,
                    friction: rng.random_range(0.15..=0.8),
                };
                if !avoid.iter().any(|o| o.same_object(&object)) {
                    break object;
                }
            }
        })
        .collect()
}

impl ObjectSpec {
    /// Whether `other` is the same physical object (shape, sizes, mass, friction), whatever its name.
    pub fn same_object(&self, other: &ObjectSpec) -> bool {
        self.shape == other.shape && self.mass == other.mass && self.friction == other.friction
    }
}

/// The hand–object friction rule: the geometric mean of the two frictions.
pub fn contact_friction(hand: f64, object: f64) -> f64 {
    (hand * object).sqrt()
}

fn pair_friction_text(mu: f64) -> String {
    format!("{} {} 0.005 0.0001 0.0001", fmt_num(mu), fmt_num(mu))
}

/// The settled initial state: hand at the home posture, object resting on it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HomeState {
    pub qpos: Vec<f64>,
    pub ctrl: Vec<f64>,
}

/// Generates the scene's MJCF on `hand`: the hand's MJCF for the design ([`HandSpec::mjcf`]) spliced in with
/// its defaults in a class of their own, mounted palm up, with the object and the explicit contact pairs. With
/// `home`, the settled state is written as keyframe `home`. A hand file carries its own values, and the design's
/// runtime values are applied to the compiled model ([`apply_runtime`]); the built-in hand has them written in.
pub fn scene_xml(
    hand: &HandSpec,
    design: &Design,
    object: &ObjectSpec,
    home: Option<&HomeState>,
) -> String {
    let mut x = String::new();
    let _ = writeln!(
        x,
        "<mujoco model=\"dexco_{}_{}\">",
        hand.name
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect::<String>(),
        object
            .name
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() || c == '.' {
                c
            } else {
                '_'
            })
            .collect::<String>()
    );
    let m = hand.mjcf(design);
    let _ = writeln!(
        x,
        "  <!-- Generated by dexco: {}, palm up, and one object. -->",
        hand.origin()
    );
    let _ = writeln!(x, "  {}", m.compiler);
    let _ = writeln!(
        x,
        "  <option timestep=\"{PHYSICS_DT}\" integrator=\"implicitfast\"/>"
    );
    x.push_str("  <visual><global offwidth=\"640\" offheight=\"480\"/></visual>\n");
    // Only the explicit pairs below make contacts; the hand's own defaults sit in a class of their own.
    x.push_str("  <default>\n    <geom contype=\"0\" conaffinity=\"0\"/>\n");
    let _ = writeln!(
        x,
        "    <default class=\"{HAND_CLASS}\">{}</default>\n  </default>",
        m.defaults
    );
    if !m.assets.trim().is_empty() {
        let _ = writeln!(x, "  <asset>{}</asset>", m.assets);
    }
    x.push_str("  <worldbody>\n");
    x.push_str("    <light pos=\"0 0 1\" dir=\"0 0 -1\" directional=\"true\"/>\n");
    x.push_str("    <geom name=\"floor\" type=\"plane\" size=\"0.5 0.5 0.01\" pos=\"0 0 -0.15\" rgba=\"0.8 0.85 0.9 1\"/>\n");
    let pose = match hand.mount() {
        Some((p, q)) => format!(
            " pos=\"{} {} {}\" quat=\"{} {} {} {}\"",
            fmt_num(p[0]),
            fmt_num(p[1]),
            fmt_num(p[2]),
            fmt_num(q[0]),
            fmt_num(q[1]),
            fmt_num(q[2]),
            fmt_num(q[3])
        ),
        None => String::new(),
    };
    let _ = writeln!(
        x,
        "    <frame childclass=\"{HAND_CLASS}\"{pose}>{}\n    </frame>",
        m.worldbody
    );
    let h = object.shape.half_height();
    let _ = writeln!(
        x,
        "    <body name=\"object\" pos=\"0 0 {}\">",
        fmt_num(h + 0.002)
    );
    x.push_str("      <freejoint name=\"object\"/>\n");
    let _ = writeln!(
        x,
        "      <geom name=\"object\" {} mass=\"{}\" friction=\"{} 0.005 0.0001\" rgba=\"0.85 0.35 0.2 1\"/>",
        object.shape.mjcf(),
        fmt_num(object.mass),
        fmt_num(object.friction)
    );
    x.push_str("      <site name=\"object_center\" size=\"0.003\"/>\n");
    x.push_str("    </body>\n");
    x.push_str("  </worldbody>\n");

    x.push_str("  <contact>\n");
    x.push_str("    <!-- hand–object: friction √(μ_hand·μ_object); fingertips carry the design's contact softness -->\n");
    let tip_solref = format!(
        "{} {}",
        fmt_num(design.tip_solref_timeconst),
        fmt_num(design.tip_solref_dampratio)
    );
    let tip_solimp = format!(
        "{} {} 0.001 0.5 2",
        fmt_num(design.tip_solimp),
        fmt_num(design.tip_solimp.max(0.95))
    );
    for geom in hand.geom_names() {
        let is_tip = hand.is_tip(&geom);
        let mu_hand = if is_tip {
            design.tip_friction
        } else {
            design.link_friction
        };
        let soft = if is_tip {
            format!(" solref=\"{tip_solref}\" solimp=\"{tip_solimp}\"")
        } else {
            String::new()
        };
        let _ = writeln!(
            x,
            "    <pair name=\"{geom}-object\" geom1=\"{geom}\" geom2=\"object\" condim=\"3\" friction=\"{}\"{soft}/>",
            pair_friction_text(contact_friction(mu_hand, object.friction))
        );
    }
    x.push_str("    <!-- object–floor -->\n");
    let _ = writeln!(
        x,
        "    <pair name=\"object-floor\" geom1=\"object\" geom2=\"floor\" condim=\"3\" friction=\"{}\"/>",
        pair_friction_text(contact_friction(1.0, object.friction))
    );
    x.push_str("    <!-- hand–hand contacts that real fingers can make -->\n");
    for (a, b) in hand.hand_hand_pairs() {
        let mu = |g: &str| {
            if hand.is_tip(g) {
                design.tip_friction
            } else {
                design.link_friction
            }
        };
        let _ = writeln!(
            x,
            "    <pair name=\"{a}-{b}\" geom1=\"{a}\" geom2=\"{b}\" condim=\"3\" friction=\"{}\"/>",
            pair_friction_text(contact_friction(mu(&a), mu(&b)))
        );
    }
    x.push_str("  </contact>\n");
    x.push_str(&m.after);
    if let Some(home) = home {
        let join = |v: &[f64]| v.iter().map(|x| fmt_num(*x)).collect::<Vec<_>>().join(" ");
        let _ = writeln!(
            x,
            "  <keyframe>\n    <key name=\"home\" qpos=\"{}\" ctrl=\"{}\"/>\n  </keyframe>",
            join(&home.qpos),
            join(&home.ctrl)
        );
    }
    x.push_str("</mujoco>\n");
    x
}

/// An actuator of the hand in a compiled scene.
#[derive(Debug, Clone)]
pub struct SceneActuator {
    /// Its id in the model.
    pub id: usize,
    /// The hand joints it moves (indices into [`SceneIds::hand_joint`]) with their coefficients.
    pub drives: Vec<(usize, f64)>,
    /// Whether it holds held joints (rather than driving a finger).
    pub held: bool,
}

/// Ids the task and controllers need, resolved once per compiled model, and the hand's facts they go with.
#[derive(Debug, Clone)]
pub struct SceneIds {
    pub palm_body: usize,
    pub palm_site: usize,
    pub object_body: usize,
    pub object_geom: usize,
    /// First qpos index of the object's free joint (3 position + 4 quaternion).
    pub object_qpos: usize,
    /// First dof index of the object's free joint (3 linear + 3 angular, angular in the body frame).
    pub object_dof: usize,
    /// qpos index of each hand joint ([`HandSpec::joints`]: the fingers' joints, then the held ones).
    pub hand_qpos: Vec<usize>,
    /// dof index of each hand joint.
    pub hand_dof: Vec<usize>,
    /// Joint id of each hand joint.
    pub hand_joint: Vec<usize>,
    /// The design key of each finger joint (the first `finger_joint_keys.len()` hand joints).
    pub finger_joint_keys: Vec<JointName>,
    /// Each finger's joints, as a range of the hand joints.
    pub finger_joints: Vec<Range<usize>>,
    pub tip_sites: Vec<usize>,
    pub tip_geoms: Vec<usize>,
    /// Radius of each fingertip (m): the capsule's or sphere's, else the smallest half-size of its bounding box.
    pub tip_radius: Vec<f64>,
    /// All hand collision geoms (the palm's first).
    pub hand_geoms: Vec<usize>,
    /// Each finger's collision geoms with the index (within the finger) of the last of its joints that moves each.
    pub finger_geoms: Vec<Vec<(usize, usize)>>,
    /// Pair ids of fingertip–object contacts.
    pub tip_pairs: Vec<usize>,
    /// Pair ids of the other hand-geom–object contacts.
    pub link_pairs: Vec<usize>,
    /// Pair ids of hand–hand contacts, with whether each side is a fingertip.
    pub hand_hand_pairs: Vec<(usize, bool, bool)>,
    /// Bodies of the hand that move (all but the palm).
    pub finger_bodies: Vec<usize>,
    /// The hand's open posture and the grasp the home posture closes toward, per hand joint ([`HandSpec`]).
    pub open: Vec<f64>,
    pub grasp: Vec<f64>,
    pub max_closure: f64,
    /// Each hand joint's baseline range, before range expansion.
    pub base_ranges: Vec<(f64, f64)>,
    /// Each actuator of the hand.
    pub actuators: Vec<SceneActuator>,
    /// The controls of the open posture, one per actuator.
    pub open_controls: Vec<f64>,
    /// The palm's mass at mass scale 1 (kg).
    pub palm_mass: f64,
}

impl SceneIds {
    /// Resolves every id by name.
    pub fn resolve(m: &Model, hand: &HandSpec) -> Result<SceneIds, SimError> {
        let joint = |j: &str| m.id(ObjKind::Joint, j);
        let hand_joint = hand
            .joints
            .iter()
            .map(|j| joint(&j.name))
            .collect::<Result<Vec<_>, _>>()?;
        let hand_qpos = hand_joint
            .iter()
            .map(|&id| m.jnt_qposadr()[id] as usize)
            .collect();
        let hand_dof = hand_joint
            .iter()
            .map(|&id| m.jnt_dofadr()[id] as usize)
            .collect();
        let obj_joint = joint("object")?;
        let fingers = hand.fingers.len();
        let mut tip_sites = Vec::with_capacity(fingers);
        let mut tip_geoms = Vec::with_capacity(fingers);
        let mut tip_pairs = Vec::with_capacity(fingers);
        let mut tip_radius = Vec::with_capacity(fingers);
        for finger in &hand.fingers {
            tip_sites.push(m.id(ObjKind::Site, &finger.tip_site)?);
            let tip = &finger.tip;
            let g = m.id(ObjKind::Geom, tip)?;
            tip_geoms.push(g);
            tip_pairs.push(m.id(ObjKind::Pair, &format!("{tip}-object"))?);
            tip_radius.push(match m.geom_type()[g] {
                2 | 3 => m.geom_size()[3 * g],
                _ => m.geom_aabb()[6 * g + 3..6 * g + 6]
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min),
            });
        }
        let names = hand.geom_names();
        let hand_geoms = names
            .iter()
            .map(|g| m.id(ObjKind::Geom, g))
            .collect::<Result<Vec<_>, _>>()?;
        let mut finger_geoms = Vec::with_capacity(fingers);
        for (f, finger) in hand.fingers.iter().enumerate() {
            let mut geoms = Vec::new();
            for (k, link) in finger.links.iter().enumerate() {
                for g in link {
                    geoms.push((m.id(ObjKind::Geom, g)?, k));
                }
            }
            geoms.push((tip_geoms[f], finger.links.len() - 1));
            finger_geoms.push(geoms);
        }
        let link_pairs = names
            .iter()
            .filter(|g| !hand.is_tip(g))
            .map(|g| m.id(ObjKind::Pair, &format!("{g}-object")))
            .collect::<Result<Vec<_>, _>>()?;
        let hand_hand_pairs = hand
            .hand_hand_pairs()
            .iter()
            .map(|(a, b)| {
                Ok((
                    m.id(ObjKind::Pair, &format!("{a}-{b}"))?,
                    hand.is_tip(a),
                    hand.is_tip(b),
                ))
            })
            .collect::<Result<Vec<_>, SimError>>()?;
        let palm_body = m.id(ObjKind::Body, &hand.palm_body)?;
        let finger_bodies = (0..m.nbody())
            .filter(|&b| b != 0 && b != palm_body && is_hand_body(m, b, palm_body))
            .collect();
        let actuators = hand
            .actuators
            .iter()
            .map(|a| {
                Ok(SceneActuator {
                    id: m.id(ObjKind::Actuator, &a.name)?,
                    drives: a.drives.clone(),
                    held: a.finger.is_none(),
                })
            })
            .collect::<Result<Vec<_>, SimError>>()?;
        let open: Vec<f64> = hand.joints.iter().map(|j| j.open).collect();
        let mut ids = SceneIds {
            palm_body,
            palm_site: m.id(ObjKind::Site, &hand.palm_site)?,
            object_body: m.id(ObjKind::Body, "object")?,
            object_geom: m.id(ObjKind::Geom, "object")?,
            object_qpos: m.jnt_qposadr()[obj_joint] as usize,
            object_dof: m.jnt_dofadr()[obj_joint] as usize,
            hand_qpos,
            hand_dof,
            hand_joint,
            finger_joint_keys: hand.finger_joints().map(|j| j.key).collect(),
            finger_joints: hand.fingers.iter().map(|f| f.joints.clone()).collect(),
            tip_sites,
            tip_geoms,
            tip_radius,
            hand_geoms,
            finger_geoms,
            tip_pairs,
            link_pairs,
            hand_hand_pairs,
            finger_bodies,
            grasp: hand.joints.iter().map(|j| j.grasp).collect(),
            open,
            max_closure: hand.max_closure,
            base_ranges: hand.joints.iter().map(|j| j.range).collect(),
            actuators,
            open_controls: Vec::new(),
            palm_mass: hand.palm_mass,
        };
        ids.open_controls = ids.controls(m, &ids.open);
        Ok(ids)
    }

    /// The controls (one per actuator of the model) that hold the hand at `posture` (one value per hand joint):
    /// a position actuator holds its joints where its length, Σ coefficient · position, equals its control.
    pub fn controls(&self, m: &Model, posture: &[f64]) -> Vec<f64> {
        let mut ctrl = vec![0.0; m.nu()];
        for a in &self.actuators {
            ctrl[a.id] = a.drives.iter().map(|&(j, c)| c * posture[j]).sum();
        }
        ctrl
    }
}

fn is_hand_body(m: &Model, mut b: usize, palm: usize) -> bool {
    let parent = m.body_parentid();
    while b != 0 {
        if b == palm {
            return true;
        }
        b = parent[b] as usize;
    }
    false
}

/// Errors in building a scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error(transparent)]
    Sim(#[from] SimError),
    /// MuJoCo raised an error while the scene was compiled or settled.
    #[error("{0} (while the scene settled)")]
    Mujoco(#[from] crate::sim::MujocoError),
    /// The design sets a parameter family that cannot apply to the hand.
    #[error(transparent)]
    Unsupported(#[from] crate::hands::UnsupportedDesign),
    /// The design's hand cannot exist: its shape is impossible ([`crate::morphology`]).
    #[error("the hand of this design is impossible: {0}")]
    Impossible(String),
    #[error("the {object} does not settle on the hand of this design ({problem})")]
    Unsettled { object: String, problem: String },
    #[error(
        "the simulation diverged ({kind:?}) while the {object} settled on the hand of this design"
    )]
    Diverged {
        object: String,
        kind: crate::sim::Divergence,
    },
}

/// A compiled scene: the model for one design and one object on one hand, its ids and its settled initial state.
pub struct Scene {
    /// The hand the scene is built on.
    pub hand: std::sync::Arc<HandSpec>,
    pub model: Model,
    pub ids: SceneIds,
    pub design: Design,
    pub object: ObjectSpec,
    pub home: HomeState,
}

/// How long the object is left to settle on the hand at the home posture (s).
pub const SETTLE_TIME: f64 = 2.0;

impl Scene {
    /// Generates, compiles and settles the scene for a design and an object on the built-in Allegro hand.
    pub fn build(design: &Design, object: &ObjectSpec) -> Result<Scene, SceneError> {
        Scene::build_on(HandSpec::allegro(), design, object)
    }

    /// Generates, compiles and settles the scene for a design and an object on `hand`.
    pub fn build_on(
        hand: std::sync::Arc<HandSpec>,
        design: &Design,
        object: &ObjectSpec,
    ) -> Result<Scene, SceneError> {
        hand.check_design(design)?;
        // The built-in hand with another finger count is another hand of the same design space.
        let hand = hand.for_design(design);
        if hand.is_generated()
            && let Some(why) = crate::allegro::impossible(design)
        {
            return Err(SceneError::Impossible(why));
        }
        let xml = scene_xml(&hand, design, object, None);
        let mut model =
            Model::from_xml(&xml).map_err(|e| crate::hands::scene_compile_error(&hand, e))?;
        if !hand.is_generated() {
            // A file hand carries its own values: the design's runtime values go into the compiled model.
            let ids = SceneIds::resolve(&model, &hand)?;
            crate::sim::contain(|| apply_runtime(&mut model, &ids, design, object))?;
        }
        Scene::settle_into(hand, model, design.clone(), object.clone())
    }

    /// A compiled model settled into a scene (what [`Scene::build`] does after compiling): for models that are not
    /// generated from a design, e.g. one with a different `<size memory>`.
    pub fn from_model(
        hand: std::sync::Arc<HandSpec>,
        model: Model,
        design: &Design,
        object: &ObjectSpec,
    ) -> Result<Scene, SceneError> {
        Scene::settle_into(hand, model, design.clone(), object.clone())
    }

    /// The same scene with another design: the compiled model is copied and its arrays edited in place when the
    /// geometry is unchanged; otherwise the model is regenerated. The initial state is settled again.
    pub fn with_design(&self, design: &Design) -> Result<Scene, SceneError> {
        if !self.design.same_geometry(design) {
            return Scene::build_on(self.hand.clone(), design, &self.object);
        }
        let mut model = self.model.duplicate();
        crate::sim::contain(|| apply_runtime(&mut model, &self.ids, design, &self.object))?;
        Scene::settle_into(
            self.hand.clone(),
            model,
            design.clone(),
            self.object.clone(),
        )
    }

    /// The controls of the hand's open posture (one per actuator), toward which a re-grasp lifts the fingers.
    pub fn open_posture(&self) -> &[f64] {
        &self.ids.open_controls
    }

    /// The object's pose (position, quaternion) in `sim`.
    pub fn object_pose(&self, sim: &Sim) -> [f64; 7] {
        let q = self.ids.object_qpos;
        std::array::from_fn(|k| sim.qpos()[q + k])
    }

    /// The fingertips' mean distance (m) to the object's surface, in a simulation whose kinematics are current:
    /// how far the hand has lost the object.
    pub fn mean_tip_gap(&self, sim: &Sim) -> f64 {
        let fingers = self.ids.tip_geoms.len();
        (0..fingers)
            .map(|f| {
                let radius = self.ids.tip_radius[f];
                tip_gap(sim, &self.ids, self.object.shape, f, radius)
            })
            .sum::<f64>()
            / fingers as f64
    }

    /// The controls (one per actuator) of the grasp of the object at `pose`, for a re-grasp: [`reach_posture`].
    pub fn grasp_at(&self, pose: &[f64; 7], far_side: f64) -> Vec<f64> {
        let posture = reach_posture(&self.model, &self.ids, &self.object, pose, far_side);
        self.ids.controls(&self.model, &posture)
    }

    fn settle_into(
        hand: std::sync::Arc<HandSpec>,
        model: Model,
        design: Design,
        object: ObjectSpec,
    ) -> Result<Scene, SceneError> {
        let ids = SceneIds::resolve(&model, &hand)?;
        if design.has_morphology() {
            crate::sim::contain(|| crate::morphology::check_home(&model, &ids, &object))?
                .map_err(SceneError::Impossible)?;
        }
        // A MuJoCo error while settling leaves only the settling simulation mid-step; it is dropped inside.
        let home = crate::sim::contain(|| settle(&model, &ids, &object))??;
        Ok(Scene {
            hand,
            model,
            ids,
            design,
            object,
            home,
        })
    }

    /// The scene's MJCF with the settled state as keyframe `home`.
    pub fn to_xml(&self) -> String {
        scene_xml(&self.hand, &self.design, &self.object, Some(&self.home))
    }

    /// A simulation at the settled initial state.
    pub fn sim_at_home(&self) -> Sim<'_> {
        let mut sim = Sim::new(&self.model);
        self.reset_to_home(&mut sim);
        sim
    }

    /// Puts a simulation of this scene at the settled initial state.
    pub fn reset_to_home(&self, sim: &mut Sim<'_>) {
        sim.reset();
        sim.qpos_mut().copy_from_slice(&self.home.qpos);
        sim.ctrl_mut().copy_from_slice(&self.home.ctrl);
        sim.forward();
    }

    /// The palm target point: the palm surface centre raised by the object's resting height.
    pub fn rest_height(&self) -> f64 {
        self.object.shape.half_height()
    }
}

/// Edits the runtime parameters of a design into a compiled model of the same geometry.
pub fn apply_runtime(model: &mut Model, ids: &SceneIds, design: &Design, object: &ObjectSpec) {
    let fingers = ids.finger_joint_keys.len();
    for &dof in &ids.hand_dof[..fingers] {
        model.dof_damping_mut()[dof] = design.joint_damping;
        model.dof_armature_mut()[dof] = design.armature;
        model.dof_frictionloss_mut()[dof] = design.frictionloss;
    }
    // Each finger joint's range after expansion; a held joint keeps its own.
    let ranges: Vec<(f64, f64)> = (0..ids.hand_joint.len())
        .map(|j| {
            let (lo, hi) = ids.base_ranges[j];
            match ids.finger_joint_keys.get(j) {
                Some(&key) => design.expanded_range(key, lo, hi),
                None => (lo, hi),
            }
        })
        .collect();
    for (j, &jid) in ids.hand_joint.iter().enumerate().take(fingers) {
        model.jnt_range_mut()[2 * jid] = ranges[j].0;
        model.jnt_range_mut()[2 * jid + 1] = ranges[j].1;
    }
    for actuator in &ids.actuators {
        let a = actuator.id;
        // The control range is the range of the actuator's length over its joints' ranges; a held actuator's is
        // its held posture's control alone, so that no controller moves it.
        let (lo, hi) = if actuator.held {
            let v = actuator.drives.iter().map(|&(j, c)| c * ids.open[j]).sum();
            (v, v)
        } else {
            actuator
                .drives
                .iter()
                .fold((0.0, 0.0), |(lo, hi), &(j, c)| {
                    let (a, b) = (c * ranges[j].0, c * ranges[j].1);
                    (lo + a.min(b), hi + a.max(b))
                })
        };
        model.actuator_ctrlrange_mut()[2 * a] = lo;
        model.actuator_ctrlrange_mut()[2 * a + 1] = hi;
        if actuator.held {
            continue;
        }
        // MuJoCo's position actuator: force = kp·ctrl − kp·length − kv·velocity.
        model.actuator_gainprm_mut()[10 * a] = design.kp;
        model.actuator_biasprm_mut()[10 * a + 1] = -design.kp;
        model.actuator_biasprm_mut()[10 * a + 2] = -design.kv;
    }
    // Masses and inertias: the compiled values are the baseline's times the old scale.
    let ratio = design.mass_scale / current_mass_scale(model, ids);
    for &b in ids
        .finger_bodies
        .iter()
        .chain(std::iter::once(&ids.palm_body))
    {
        model.body_mass_mut()[b] *= ratio;
        for k in 0..3 {
            model.body_inertia_mut()[3 * b + k] *= ratio;
        }
    }
    for &gid in &ids.hand_geoms {
        model.geom_friction_mut()[3 * gid] = if ids.tip_geoms.contains(&gid) {
            design.tip_friction
        } else {
            design.link_friction
        };
    }
    let tip_mu = contact_friction(design.tip_friction, object.friction);
    let link_mu = contact_friction(design.link_friction, object.friction);
    for &p in &ids.tip_pairs {
        set_pair_friction(model, p, tip_mu);
        model.pair_solref_mut()[2 * p] = design.tip_solref_timeconst;
        model.pair_solref_mut()[2 * p + 1] = design.tip_solref_dampratio;
        model.pair_solimp_mut()[5 * p] = design.tip_solimp;
        model.pair_solimp_mut()[5 * p + 1] = design.tip_solimp.max(0.95);
    }
    for &p in &ids.link_pairs {
        set_pair_friction(model, p, link_mu);
    }
    for &(p, a_tip, b_tip) in &ids.hand_hand_pairs {
        let mu = |tip: bool| {
            if tip {
                design.tip_friction
            } else {
                design.link_friction
            }
        };
        set_pair_friction(model, p, contact_friction(mu(a_tip), mu(b_tip)));
    }
    model.recompute_constants();
}

fn set_pair_friction(model: &mut Model, pair: usize, mu: f64) {
    let f = model.pair_friction_mut();
    f[5 * pair] = mu;
    f[5 * pair + 1] = mu;
}

/// The palm's mass relative to its baseline value is the mass scale the model was compiled with.
fn current_mass_scale(model: &Model, ids: &SceneIds) -> f64 {
    model.body_mass()[ids.palm_body] / ids.palm_mass
}

/// Penetration (m) beyond which a finger is judged to push into the object rather than touch it.
const TOUCH_DEPTH: f64 = 0.0005;

/// Puts finger `f` at joint values `joints` (forward kinematics only) and says whether any of `finger_geoms`
/// then pushes into the object deeper than [`TOUCH_DEPTH`].
fn finger_pushes_at(
    sim: &mut Sim,
    ids: &SceneIds,
    f: usize,
    joints: &[f64],
    finger_geoms: &[usize],
) -> bool {
    place_finger(sim, ids, f, joints);
    sim.forward();
    let object = ids.object_geom;
    sim.contacts().any(|c| {
        let other = if c.geom1 == object {
            c.geom2
        } else if c.geom2 == object {
            c.geom1
        } else {
            return false;
        };
        finger_geoms.contains(&other) && c.dist < -TOUCH_DEPTH
    })
}

/// Writes finger `f`'s joint values into a simulation's positions.
fn place_finger(sim: &mut Sim, ids: &SceneIds, f: usize, joints: &[f64]) {
    for (j, v) in ids.finger_joints[f].clone().zip(joints) {
        sim.qpos_mut()[ids.hand_qpos[j]] = *v;
    }
}

/// The home posture for this scene (one value per hand joint): each finger closes from the hand's open posture
/// toward its grasp (bisection on the closure, forward kinematics only) until it touches the object resting at
/// the palm centre, so that rotation starts from contact whatever the object's size or the fingers' lengths.
pub fn home_posture(model: &Model, ids: &SceneIds, object: &ObjectSpec) -> Vec<f64> {
    let h = object.shape.half_height();
    grasp_posture(model, ids, &[0.0, 0.0, h, 1.0, 0.0, 0.0, 0.0])
}

/// The grasp of the object at `pose` (its free joint's qpos: position, then orientation w, x, y, z): the closure of
/// [`home_posture`] for an object wherever it lies, e.g. where the fingers pushed it. A finger that cannot touch
/// the object on its way from the open posture closes fully (the hand's `max_closure`). Held joints keep their
/// posture. `pose` must be finite (a state the simulation reached).
pub fn grasp_posture(model: &Model, ids: &SceneIds, pose: &[f64; 7]) -> Vec<f64> {
    let mut sim = Sim::new(model);
    let q = ids.object_qpos;
    sim.qpos_mut()[q..q + 7].copy_from_slice(pose);
    let ranges = model.jnt_range().to_vec();
    let mut posture = ids.open.clone();
    // The geoms that move as a finger closes: link k moves when any of joints 0..=k changes between the open
    // posture and the grasp. The Allegro thumb's base does not (its rotation is the same in both), and a wide
    // object (the 6 cm cylinder or prism) rests against it: counting that contact would stop the thumb at the open
    // posture, 11 cm off the object, so it is left out and the thumb closes onto the object instead.
    let finger_geoms: Vec<Vec<usize>> = ids
        .finger_joints
        .iter()
        .zip(&ids.finger_geoms)
        .map(|(joints, geoms)| {
            geoms
                .iter()
                .filter(|&&(_, k)| {
                    (0..=k).any(|i| ids.open[joints.start + i] != ids.grasp[joints.start + i])
                })
                .map(|&(g, _)| g)
                .collect()
        })
        .collect();
    for (f, joints) in ids.finger_joints.iter().enumerate() {
        let at = |c: f64| -> Vec<f64> {
            joints
                .clone()
                .map(|j| {
                    let jid = ids.hand_joint[j];
                    let v = ids.open[j] + c * (ids.grasp[j] - ids.open[j]);
                    v.clamp(ranges[2 * jid], ranges[2 * jid + 1])
                })
                .collect()
        };
        let mut pushes = |c: f64| finger_pushes_at(&mut sim, ids, f, &at(c), &finger_geoms[f]);
        let (mut lo, mut hi) = (0.0, ids.max_closure);
        if !pushes(hi) {
            lo = hi;
        } else {
            for _ in 0..20 {
                let mid = 0.5 * (lo + hi);
                if pushes(mid) { hi = mid } else { lo = mid }
            }
        }
        let placed = at(lo);
        posture[joints.clone()].copy_from_slice(&placed);
        // Leave this finger at its posture while the next ones are placed, so fingers do not close into each other.
        place_finger(&mut sim, ids, f, &placed);
    }
    posture
}

/// The distance (m, 0 when touching) from fingertip `f`'s surface (a sphere of `tip_radius` at its site) to the
/// object's surface, in a simulation whose kinematics are current.
pub fn tip_gap(sim: &Sim, ids: &SceneIds, shape: Shape, f: usize, tip_radius: f64) -> f64 {
    let tip = sim.site_pos(ids.tip_sites[f]);
    let r = sim.body_mat(ids.object_body);
    let o = sim.body_pos(ids.object_body);
    let d = [tip[0] - o[0], tip[1] - o[1], tip[2] - o[2]];
    // Into the object frame: Rᵀ·d.
    let local = [
        r[0] * d[0] + r[3] * d[1] + r[6] * d[2],
        r[1] * d[0] + r[4] * d[1] + r[7] * d[2],
        r[2] * d[0] + r[5] * d[1] + r[8] * d[2],
    ];
    (shape.distance_outside(local) - tip_radius).max(0.0)
}

/// Values per joint of [`reach_posture`]'s grid search for a finger of up to four joints (5⁴ = 625 postures).
const REACH_GRID: usize = 5;

/// The most postures [`reach_posture`] tries per finger: a finger of more joints gets fewer values per joint.
const REACH_BUDGET: usize = 625;

/// Values per joint of the reach grid for a finger of `joints` joints: [`REACH_GRID`], or the most (two at least)
/// whose grid stays within [`REACH_BUDGET`].
fn reach_points(joints: usize) -> usize {
    (2..=REACH_GRID)
        .rev()
        .find(|p| {
            p.checked_pow(joints as u32)
                .is_some_and(|n| n <= REACH_BUDGET)
        })
        .unwrap_or(2)
}

/// A fingertip closer than this to the object's surface (m) counts as touching it for [`reach_posture`].
const REACH_TOUCH: f64 = 0.002;

/// The grasp of the object at `pose` for fingers that may leave the closure path: [`grasp_posture`] first; each
/// finger whose tip stays more than 2 mm from the object there (the object was pushed beyond the closure's reach,
/// e.g. toward the wrist) instead takes the posture of a grid over its joints' ranges (forward kinematics only)
/// that brings its tip nearest the object's surface without any of its links pushing into the object, ties going
/// to the posture nearest the closure's. This is where a finger is re-placed when the object has moved.
///
/// `far_side` (m, 0 for none): with the object off the palm centre, every finger is placed by the grid, and a
/// contact on the object's near side (between it and the palm centre, where pressing pushes it farther away) costs
/// up to this much extra gap, so fingers prefer the top and the far side, from where they can bring it back.
pub fn reach_posture(
    model: &Model,
    ids: &SceneIds,
    object: &ObjectSpec,
    pose: &[f64; 7],
    far_side: f64,
) -> Vec<f64> {
    let mut posture = grasp_posture(model, ids, pose);
    let mut sim = Sim::new(model);
    let q = ids.object_qpos;
    sim.qpos_mut()[q..q + 7].copy_from_slice(pose);
    let ranges = model.jnt_range().to_vec();
    let shape = object.shape;
    let centre = {
        sim.forward();
        sim.site_pos(ids.palm_site)
    };
    // Unit vector (horizontal) from the object toward the palm centre, weighted up to 1 at 2 cm off centre.
    let toward = [centre[0] - pose[0], centre[1] - pose[1]];
    let off = toward[0].hypot(toward[1]);
    let side = if off > 1e-6 {
        far_side * (off / 0.02).min(1.0)
    } else {
        0.0
    };
    let toward = if off > 1e-6 {
        [toward[0] / off, toward[1] / off]
    } else {
        [0.0, 0.0]
    };
    for (f, joints) in ids.finger_joints.iter().enumerate() {
        let tip_radius = ids.tip_radius[f];
        let finger: Vec<usize> = ids.finger_geoms[f].iter().map(|&(g, _)| g).collect();
        // (tip distance to the surface, or ∞ if a link pushes into the object) at finger posture `p`.
        let mut gap = |p: &[f64]| -> f64 {
            if finger_pushes_at(&mut sim, ids, f, p, &finger) {
                return f64::INFINITY;
            }
            let g = tip_gap(&sim, ids, shape, f, tip_radius);
            if side > 0.0 {
                let tip = sim.site_pos(ids.tip_sites[f]);
                let c = [tip[0] - pose[0], tip[1] - pose[1]];
                let n = c[0].hypot(c[1]).max(1e-9);
                let near = ((c[0] * toward[0] + c[1] * toward[1]) / n).max(0.0);
                g + side * near
            } else {
                g
            }
        };
        let closure: Vec<f64> = posture[joints.clone()].to_vec();
        if side == 0.0 && gap(&closure) <= REACH_TOUCH {
            continue;
        }
        let n_joints = joints.len();
        let points = reach_points(n_joints);
        let mut best = (f64::INFINITY, closure.clone());
        let axis = |k: usize, i: usize| {
            let jid = ids.hand_joint[joints.start + k];
            let (lo, hi) = (ranges[2 * jid], ranges[2 * jid + 1]);
            lo + (hi - lo) * i as f64 / (points - 1) as f64
        };
        let mut p = vec![0.0; n_joints];
        for n in 0..points.pow(n_joints as u32) {
            for (k, v) in p.iter_mut().enumerate() {
                *v = axis(k, n / points.pow(k as u32) % points);
            }
            let g = gap(&p);
            if !g.is_finite() {
                continue;
            }
            // Within the touch tolerance every posture is as good; then the one nearest the closure wins.
            let moved: f64 = p
                .iter()
                .zip(&closure)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            let score = g.max(REACH_TOUCH) + 1e-3 * moved;
            if score < best.0 {
                best = (score, p.clone());
            }
        }
        posture[joints.clone()].copy_from_slice(&best.1);
        place_finger(&mut sim, ids, f, &best.1);
    }
    posture
}

/// Computes the settled initial state: the hand holds its home posture ([`home_posture`]) and the object is let
/// fall from just above the palm centre and settle for [`SETTLE_TIME`]; the final positions (velocities dropped)
/// are the state.
pub fn settle(model: &Model, ids: &SceneIds, object: &ObjectSpec) -> Result<HomeState, SceneError> {
    let posture = home_posture(model, ids, object);
    let mut sim = Sim::new(model);
    for (&q, &v) in ids.hand_qpos.iter().zip(&posture) {
        sim.qpos_mut()[q] = v;
    }
    let ctrl = ids.controls(model, &posture);
    let h = object.shape.half_height();
    let q = ids.object_qpos;
    let start = [0.0, 0.0, h + 0.001, 1.0, 0.0, 0.0, 0.0];
    sim.qpos_mut()[q..q + 7].copy_from_slice(&start);
    sim.ctrl_mut().copy_from_slice(&ctrl);
    sim.forward();
    let steps = (SETTLE_TIME / model.timestep()).round() as usize;
    sim.step_n(steps);
    let unsettled = |problem: String| SceneError::Unsettled {
        object: object.name.clone(),
        problem,
    };
    if let Some(kind) = sim.divergence() {
        return Err(SceneError::Diverged {
            object: object.name.clone(),
            kind,
        });
    }
    let p = &sim.qpos()[q..q + 3];
    if p[0].hypot(p[1]) > 0.03 || (p[2] - h).abs() > 0.02 {
        return Err(unsettled(format!(
            "it came to rest at ({:.3}, {:.3}, {:.3}) m, not on the palm centre",
            p[0], p[1], p[2]
        )));
    }
    Ok(HomeState {
        qpos: sim.qpos().to_vec(),
        ctrl,
    })
}
