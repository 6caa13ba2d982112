//! The design space: the hand's physical parameters, typed, parsed once at the edge.
//!
//! Users name parameters as strings (`tip_friction`, `tip_length_scale.ff`, `range_expand.thj2`); [`Param`] is the
//! parsed form and [`Design`] a full assignment. Every value is checked against its range when it is set: an
//! unknown name or an out-of-range value is an error, never a clamp.

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::Path;
use std::sync::{Mutex, OnceLock};

/// The built-in Allegro hand's joints, in its actuator order: the names of its `range_expand.*` parameters.
pub const ALLEGRO_JOINTS: [&str; 16] = [
    "ffj0", "ffj1", "ffj2", "ffj3", "mfj0", "mfj1", "mfj2", "mfj3", "rfj0", "rfj1", "rfj2", "rfj3",
    "thj0", "thj1", "thj2", "thj3",
];

/// The built-in Allegro hand's fingers (index, middle, ring, thumb): the names of its `tip_length_scale.*`
/// parameters.
pub const ALLEGRO_FINGERS: [&str; 4] = ["ff", "mf", "rf", "th"];

/// A name kept for the life of the process, so that a parameter that carries one stays `Copy`. Hands and
/// designs name a few dozen joints and fingers; each distinct name is stored once.
fn intern(name: &str) -> &'static str {
    static NAMES: OnceLock<Mutex<BTreeSet<&'static str>>> = OnceLock::new();
    let mut names = NAMES
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(&known) = names.get(name) {
        return known;
    }
    let kept: &'static str = Box::leak(name.to_owned().into_boxed_str());
    names.insert(kept);
    kept
}

/// A hand joint, by its name in the hand's MJCF: what a `range_expand.<joint>` parameter acts on.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct JointName(&'static str);

/// A finger, by the id its hand's mapping gives it (`ff`): what a `tip_length_scale.<finger>` parameter acts on.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FingerName(&'static str);

macro_rules! hand_name {
    ($t:ident) => {
        impl $t {
            /// The name.
            pub fn new(name: &str) -> $t {
                $t(intern(name))
            }

            /// The name as text.
            pub fn as_str(self) -> &'static str {
                self.0
            }
        }

        impl fmt::Debug for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{:?}", self.0)
            }
        }

        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.0)
            }
        }
    };
}
hand_name!(JointName);
hand_name!(FingerName);

/// The per-joint and per-finger names of a hand's design space: which `range_expand.*` and `tip_length_scale.*`
/// parameters its designs have, each in name order (so that a design read back from its names alone, a stored
/// row's, has the same space as its hand).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DesignSpace {
    /// The hand's finger joints.
    pub joints: Vec<JointName>,
    /// The hand's fingers.
    pub fingers: Vec<FingerName>,
}

impl DesignSpace {
    /// The space of these joints and fingers.
    pub fn new(
        joints: impl IntoIterator<Item = JointName>,
        fingers: impl IntoIterator<Item = FingerName>,
    ) -> DesignSpace {
        let joints: BTreeSet<JointName> = joints.into_iter().collect();
        let fingers: BTreeSet<FingerName> = fingers.into_iter().collect();
        DesignSpace {
            joints: joints.into_iter().collect(),
            fingers: fingers.into_iter().collect(),
        }
    }

    /// The built-in Allegro hand's space.
    pub fn allegro() -> DesignSpace {
        DesignSpace::new(
            ALLEGRO_JOINTS.iter().map(|j| JointName::new(j)),
            ALLEGRO_FINGERS.iter().map(|f| FingerName::new(f)),
        )
    }

    /// The space whose names a `name → value` map of a whole design holds ([`Design::to_map`]).
    pub fn of_names<'a>(names: impl IntoIterator<Item = &'a String>) -> DesignSpace {
        let (mut joints, mut fingers) = (Vec::new(), Vec::new());
        for name in names {
            match Param::parse(name) {
                Ok(Param::RangeExpand(j)) => joints.push(j),
                Ok(Param::TipLengthScale(f)) => fingers.push(f),
                _ => {}
            }
        }
        DesignSpace::new(joints, fingers)
    }

    /// Every parameter of the space, in table order (per-joint and per-finger entries expanded).
    pub fn params(&self) -> Vec<Param> {
        let mut v = vec![Param::JointDamping, Param::Kp, Param::Kv];
        v.extend(self.joints.iter().map(|&j| Param::RangeExpand(j)));
        v.extend([
            Param::Frictionloss,
            Param::TipSolrefDampratio,
            Param::TipSolrefTimeconst,
            Param::TipSolimp,
            Param::TipFriction,
            Param::LinkFriction,
            Param::MassScale,
            Param::Armature,
            Param::TipLengthScaleAll,
        ]);
        v.extend(self.fingers.iter().map(|&f| Param::TipLengthScale(f)));
        v
    }

    /// Every morphology family of the space (the hand's shape), in table order: per finger its links' lengths,
    /// its base's place and yaw, then the hand-wide ones. None is in [`DesignSpace::params`]: a search takes them
    /// when its configuration names them.
    pub fn morphology_params(&self) -> Vec<Param> {
        let mut v = Vec::new();
        for &f in &self.fingers {
            v.extend(Segment::ALL.map(|s| Param::LinkLength(f, s)));
            v.extend([
                Param::FingerBaseAlong(f),
                Param::FingerBaseAcross(f),
                Param::FingerYaw(f),
            ]);
        }
        v.extend(HAND_MORPHOLOGY);
        v
    }
}

/// A finger link whose length a [`Param::LinkLength`] scales (the distal link is
/// [`Param::TipLengthScale`]'s, with the tip).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Segment {
    /// The link after the finger's base: the first phalanx.
    Proximal,
    /// The link after it: the middle phalanx.
    Medial,
}

impl Segment {
    /// Both, base to tip.
    pub const ALL: [Segment; 2] = [Segment::Proximal, Segment::Medial];

    /// The name in a parameter's name (`link_length.ff.proximal`).
    pub fn as_str(self) -> &'static str {
        match self {
            Segment::Proximal => "proximal",
            Segment::Medial => "medial",
        }
    }
}

/// The hand-wide morphology families, in table order (the per-finger ones are [`DesignSpace::morphology_params`]'s).
const HAND_MORPHOLOGY: [Param; 5] = [
    Param::FingerCount,
    Param::ThumbOpposition,
    Param::PalmLengthScale,
    Param::PalmWidthScale,
    Param::TipRadiusScale,
];

/// A per-finger family, from its finger.
type PerFinger = fn(FingerName) -> Param;

/// The built-in hand's finger count, the thumb counted: [`Param::FingerCount`]'s neutral value.
const FOUR_FINGERS: f64 = 4.0;

/// One design parameter: one of the paper's physical parameters, or a morphology family (the hand's shape,
/// [`Param::morphology_neutral`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Param {
    JointDamping,
    Kp,
    Kv,
    /// Range expansion of one joint.
    RangeExpand(JointName),
    Frictionloss,
    TipSolrefDampratio,
    TipSolrefTimeconst,
    TipSolimp,
    TipFriction,
    LinkFriction,
    MassScale,
    Armature,
    /// Distal link + tip length of every finger together.
    TipLengthScaleAll,
    /// Distal link + tip length of one finger.
    TipLengthScale(FingerName),
    /// Length of one finger's proximal or medial link.
    LinkLength(FingerName, Segment),
    /// A finger base moved along the palm (toward the fingertips).
    FingerBaseAlong(FingerName),
    /// A finger base moved across the palm (toward the index side).
    FingerBaseAcross(FingerName),
    /// A finger base turned about the palm normal (its splay).
    FingerYaw(FingerName),
    /// The thumb base turned about the palm's long axis.
    ThumbOpposition,
    /// The palm's length, about its centre.
    PalmLengthScale,
    /// The palm's width.
    PalmWidthScale,
    /// Every fingertip's radius.
    TipRadiusScale,
    /// How many fingers the hand has, the thumb counted (a whole number).
    FingerCount,
}

/// Static facts about a parameter: for the table and for checks.
#[derive(Debug, Clone, Copy)]
pub struct ParamInfo {
    pub lo: f64,
    pub hi: f64,
    pub unit: &'static str,
    pub applied_to: &'static str,
}

impl Param {
    /// Every parameter of the built-in Allegro hand, in table order ([`DesignSpace::params`]).
    pub fn all() -> Vec<Param> {
        DesignSpace::allegro().params()
    }

    /// The canonical name users type.
    pub fn name(self) -> String {
        match self {
            Param::JointDamping => "joint_damping".into(),
            Param::Kp => "kp".into(),
            Param::Kv => "kv".into(),
            Param::RangeExpand(j) => format!("range_expand.{j}"),
            Param::Frictionloss => "frictionloss".into(),
            Param::TipSolrefDampratio => "tip_solref_dampratio".into(),
            Param::TipSolrefTimeconst => "tip_solref_timeconst".into(),
            Param::TipSolimp => "tip_solimp".into(),
            Param::TipFriction => "tip_friction".into(),
            Param::LinkFriction => "link_friction".into(),
            Param::MassScale => "mass_scale".into(),
            Param::Armature => "armature".into(),
            Param::TipLengthScaleAll => "tip_length_scale".into(),
            Param::TipLengthScale(f) => format!("tip_length_scale.{f}"),
            Param::LinkLength(f, s) => format!("link_length.{f}.{}", s.as_str()),
            Param::FingerBaseAlong(f) => format!("finger_base_along.{f}"),
            Param::FingerBaseAcross(f) => format!("finger_base_across.{f}"),
            Param::FingerYaw(f) => format!("finger_yaw.{f}"),
            Param::ThumbOpposition => "thumb_opposition".into(),
            Param::PalmLengthScale => "palm_length_scale".into(),
            Param::PalmWidthScale => "palm_width_scale".into(),
            Param::TipRadiusScale => "tip_radius_scale".into(),
            Param::FingerCount => "finger_count".into(),
        }
    }

    /// The value at which a morphology family leaves the hand as it is (a scale's 1, an offset's or angle's 0);
    /// `None` for the paper's parameters.
    pub fn morphology_neutral(self) -> Option<f64> {
        match self {
            Param::LinkLength(..)
            | Param::PalmLengthScale
            | Param::PalmWidthScale
            | Param::TipRadiusScale => Some(1.0),
            Param::FingerBaseAlong(_)
            | Param::FingerBaseAcross(_)
            | Param::FingerYaw(_)
            | Param::ThumbOpposition => Some(0.0),
            Param::FingerCount => Some(FOUR_FINGERS),
            _ => None,
        }
    }

    /// Whether the parameter takes whole numbers only (a search rounds its proposals).
    pub fn is_integer(self) -> bool {
        matches!(self, Param::FingerCount)
    }

    /// Whether this is a morphology family (the hand's shape) rather than one of the paper's parameters.
    pub fn is_morphology(self) -> bool {
        self.morphology_neutral().is_some()
    }

    /// Parses a canonical name. A joint or finger name is taken as written: whether the hand has it is the
    /// design's to say ([`Design::set`]).
    pub fn parse(name: &str) -> Result<Param, DesignError> {
        let unknown = || DesignError::UnknownParameter {
            name: name.to_string(),
            hint: suggest(
                name,
                &[Param::all(), DesignSpace::allegro().morphology_params()].concat(),
            ),
        };
        let hand_name = |rest: &str| {
            (!rest.is_empty() && !rest.contains(|c: char| c.is_whitespace() || c.is_control()))
                .then_some(())
                .ok_or_else(unknown)
        };
        if let Some(joint) = name.strip_prefix("range_expand.") {
            hand_name(joint)?;
            return Ok(Param::RangeExpand(JointName::new(joint)));
        }
        if let Some(finger) = name.strip_prefix("tip_length_scale.") {
            hand_name(finger)?;
            return Ok(Param::TipLengthScale(FingerName::new(finger)));
        }
        if let Some(rest) = name.strip_prefix("link_length.") {
            let (finger, segment) = rest.rsplit_once('.').ok_or_else(unknown)?;
            hand_name(finger)?;
            let segment = Segment::ALL
                .into_iter()
                .find(|s| s.as_str() == segment)
                .ok_or_else(unknown)?;
            return Ok(Param::LinkLength(FingerName::new(finger), segment));
        }
        let per_finger: [(&str, PerFinger); 3] = [
            ("finger_base_along.", Param::FingerBaseAlong),
            ("finger_base_across.", Param::FingerBaseAcross),
            ("finger_yaw.", Param::FingerYaw),
        ];
        for (prefix, family) in per_finger {
            if let Some(finger) = name.strip_prefix(prefix) {
                hand_name(finger)?;
                return Ok(family(FingerName::new(finger)));
            }
        }
        Param::all()
            .into_iter()
            .chain(HAND_MORPHOLOGY)
            .find(|p| {
                !matches!(p, Param::RangeExpand(_) | Param::TipLengthScale(_)) && p.name() == name
            })
            .ok_or_else(unknown)
    }

    /// Range, unit and what the parameter changes in the model.
    pub fn info(self) -> ParamInfo {
        let (lo, hi, unit, applied_to) = match self {
            Param::JointDamping => (0.0, 10.0, "N·m·s/rad", "dof damping of the finger joints"),
            Param::Kp => (
                0.0,
                200.0,
                "N·m/rad",
                "position gain of the finger actuators",
            ),
            Param::Kv => (
                0.0,
                300.0,
                "N·m·s/rad",
                "velocity gain of the finger actuators",
            ),
            Param::RangeExpand(_) => (
                0.0,
                1.0,
                "—",
                "joint and control range: 0 = original, 1 = [−π, π]",
            ),
            Param::Frictionloss => (0.0, 20.0, "N·m", "dof frictionloss of the hand joints"),
            Param::TipSolrefDampratio => (
                0.1,
                2.0,
                "—",
                "solref damping ratio of fingertip–object contacts",
            ),
            Param::TipSolrefTimeconst => (
                0.005,
                0.1,
                "s",
                "solref time constant of fingertip–object contacts",
            ),
            Param::TipSolimp => (
                0.5,
                0.99,
                "—",
                "solimp dmin of fingertip contacts; dmax = max(dmin, 0.95)",
            ),
            Param::TipFriction => (0.1, 0.85, "—", "sliding friction of the fingertip geoms"),
            Param::LinkFriction => (0.1, 0.85, "—", "sliding friction of the other hand geoms"),
            Param::MassScale => (0.5, 2.0, "—", "hand link masses and inertias together"),
            Param::Armature => (0.0, 0.02, "kg·m²", "joint armature of the finger joints"),
            Param::TipLengthScaleAll => (0.5, 2.5, "—", "distal link + tip length of every finger"),
            Param::TipLengthScale(_) => (0.5, 2.5, "—", "distal link + tip length of one finger"),
            Param::LinkLength(_, Segment::Proximal) => (
                0.6,
                1.6,
                "—",
                "length of one finger's proximal link (its geom, mass and the next link's offset)",
            ),
            Param::LinkLength(_, Segment::Medial) => (
                0.6,
                1.6,
                "—",
                "length of one finger's medial link (its geom, mass and the next link's offset)",
            ),
            // The fingers' bases sit on the palm's far edge: moving them toward the wrist is the way that stays on it.
            Param::FingerBaseAlong(_) => (
                -0.03,
                0.0,
                "m",
                "one finger base moved along the palm (− toward the wrist)",
            ),
            Param::FingerBaseAcross(_) => (
                -0.02,
                0.02,
                "m",
                "one finger base moved across the palm (+ toward the index side)",
            ),
            Param::FingerYaw(_) => (
                -0.35,
                0.35,
                "rad",
                "one finger base turned about the palm normal (splay; + toward the index side)",
            ),
            Param::ThumbOpposition => (
                -0.5,
                0.5,
                "rad",
                "the thumb base turned about the palm's long axis (opposition)",
            ),
            Param::PalmLengthScale => (
                0.7,
                1.4,
                "—",
                "palm length about its centre; finger bases move with its far edge, the thumb's in proportion",
            ),
            Param::PalmWidthScale => (
                0.7,
                1.4,
                "—",
                "palm width; finger and thumb bases move across with it",
            ),
            Param::TipRadiusScale => (0.6, 1.6, "—", "radius of every fingertip"),
            Param::FingerCount => (
                3.0,
                5.0,
                "fingers",
                "fingers, the thumb counted: 3 leaves out the middle finger; 5 adds a little finger (a copy of the ring finger) and spaces the four evenly where three were",
            ),
        };
        ParamInfo {
            lo,
            hi,
            unit,
            applied_to,
        }
    }

    /// Whether changing this parameter changes the model's geometry (regeneration) rather than its arrays.
    pub fn is_geometry(self) -> bool {
        matches!(self, Param::TipLengthScaleAll | Param::TipLengthScale(_)) || self.is_morphology()
    }

    /// Checks a value against the range.
    pub fn check(self, value: f64) -> Result<f64, DesignError> {
        let info = self.info();
        if !value.is_finite() || value < info.lo || value > info.hi {
            return Err(DesignError::OutOfRange {
                name: self.name(),
                value,
                lo: info.lo,
                hi: info.hi,
            });
        }
        if self.is_integer() && value.fract() != 0.0 {
            return Err(DesignError::BadValue {
                name: self.name(),
                problem: format!("{value} is not a whole number"),
            });
        }
        Ok(value)
    }
}

impl fmt::Display for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// As its canonical name, which [`Param::parse`] reads back: a list of parameters in a config is a list of the
/// names users type.
impl Serialize for Param {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

impl<'de> Deserialize<'de> for Param {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Param::parse(&name).map_err(serde::de::Error::custom)
    }
}

/// The closest of `params`' names, for "did you mean".
fn suggest(name: &str, params: &[Param]) -> Option<String> {
    params
        .iter()
        .map(|p| p.name())
        .map(|n| (edit_distance(name, &n), n))
        .filter(|(d, _)| *d <= 3)
        .min()
        .map(|(_, n)| n)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            cur.push(
                (prev[j] + usize::from(ca != *cb))
                    .min(prev[j + 1] + 1)
                    .min(cur[j] + 1),
            );
        }
        prev = cur;
    }
    prev[b.len()]
}

/// User text as an error message shows it: control characters (a newline in a quoted TOML key, say) escaped,
/// so that every message stays one line.
pub fn printable(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// Errors in a design or a design file.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    #[error("unknown design parameter '{}'{}; `dexco params` lists them", printable(.name), hint.as_ref().map(|h| format!(" (did you mean '{h}'?)")).unwrap_or_default())]
    UnknownParameter { name: String, hint: Option<String> },
    #[error("design parameter '{name}' = {value} is out of range [{lo}, {hi}]")]
    OutOfRange {
        name: String,
        value: f64,
        lo: f64,
        hi: f64,
    },
    #[error("design parameter '{}': {}", printable(.name), printable(.problem))]
    BadValue { name: String, problem: String },
    #[error("design file {}: {}", printable(.path), printable(.problem))]
    File { path: String, problem: String },
}

/// A full hand design: every parameter of its hand's design space has a value.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    pub joint_damping: f64,
    pub kp: f64,
    pub kv: f64,
    /// Per joint of the hand.
    range_expand: BTreeMap<JointName, f64>,
    pub frictionloss: f64,
    pub tip_solref_dampratio: f64,
    pub tip_solref_timeconst: f64,
    pub tip_solimp: f64,
    pub tip_friction: f64,
    pub link_friction: f64,
    pub mass_scale: f64,
    pub armature: f64,
    /// Per finger of the hand.
    tip_length_scale: BTreeMap<FingerName, f64>,
    /// The morphology families away from their neutral value (a family at it is absent, so that an unedited
    /// design is the same value, row and scene as before the families existed).
    morphology: BTreeMap<Param, f64>,
}

/// As its `name → value` map ([`Design::to_map`]): what files, stores and reports hold.
impl Serialize for Design {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_map().serialize(s)
    }
}

impl Default for Design {
    fn default() -> Self {
        Design::baseline()
    }
}

impl Design {
    /// The baseline hand: the reference Allegro hand ([`Design::reference`]) with the joint armature of geared
    /// finger motors, 0.003 kg·m², and joint damping 0.3 N·m·s/rad. Without armature the light fingers strike the
    /// object with peak angular velocities of 80–180 rad/s under small control jitter and MPPI flicks the cube off
    /// (docs/method.md, "Baseline hand"; docs/rotation-log.md).
    pub fn baseline() -> Design {
        Design::baseline_in(&DesignSpace::allegro())
    }

    /// The baseline design of a hand with the joints and fingers of `space`.
    pub fn baseline_in(space: &DesignSpace) -> Design {
        Design {
            joint_damping: 0.3,
            armature: 0.003,
            ..Design::reference_in(space)
        }
    }

    /// The paper's reference hand: the MuJoCo Menagerie Allegro model's values.
    pub fn reference() -> Design {
        Design::reference_in(&DesignSpace::allegro())
    }

    /// The reference values on a hand with the joints and fingers of `space`.
    pub fn reference_in(space: &DesignSpace) -> Design {
        Design {
            // Menagerie: <joint damping="1"/>, <position kp="10"/>, no kv, no frictionloss, no armature.
            joint_damping: 1.0,
            kp: 10.0,
            kv: 0.0,
            range_expand: space.joints.iter().map(|&j| (j, 0.0)).collect(),
            frictionloss: 0.0,
            // MuJoCo's default contact softness: solref (0.02, 1), solimp dmin 0.9.
            tip_solref_dampratio: 1.0,
            tip_solref_timeconst: 0.02,
            tip_solimp: 0.9,
            // The Menagerie geoms inherit MuJoCo's default friction 1.0, outside the paper's range 0.1–0.85;
            // dexco takes 0.5 for both (docs/method.md, "Baseline hand").
            tip_friction: 0.5,
            link_friction: 0.5,
            mass_scale: 1.0,
            armature: 0.0,
            tip_length_scale: space.fingers.iter().map(|&f| (f, 1.0)).collect(),
            morphology: BTreeMap::new(),
        }
    }

    /// The joints and fingers this design has values for.
    pub fn space(&self) -> DesignSpace {
        DesignSpace {
            joints: self.range_expand.keys().copied().collect(),
            fingers: self.tip_length_scale.keys().copied().collect(),
        }
    }

    /// Every parameter of this design, in table order.
    pub fn params(&self) -> Vec<Param> {
        self.space().params()
    }

    /// This design on another hand: `base` (that hand's design) with every value of this design that the hand
    /// has. A per-joint or per-finger value the hand does not have is an error unless it is at its baseline (a
    /// design of the built-in hand's names, carried to a hand file, keeps every family they share).
    pub fn onto(&self, base: &Design) -> Result<Design, DesignError> {
        let mut d = base.clone();
        let defaults = Design::baseline_in(&self.space());
        // One fingertip length on every finger is the all-finger family, which every hand has.
        let lengths: Vec<f64> = self.tip_length_scale.values().copied().collect();
        let one_length = lengths.windows(2).all(|w| w[0] == w[1]);
        if one_length && let Some(&v) = lengths.first() {
            d.put(Param::TipLengthScaleAll, v);
        }
        for p in self.params() {
            if one_length && matches!(p, Param::TipLengthScale(_)) && !d.has(p) {
                continue;
            }
            if d.has(p) {
                d.put(p, self.get(p));
            } else if self.get(p) != defaults.get(p) {
                return Err(DesignError::UnknownParameter {
                    name: p.name(),
                    hint: suggest(&p.name(), &base.params()),
                });
            }
        }
        for (&p, &v) in &self.morphology {
            if !d.has(p) {
                return Err(DesignError::UnknownParameter {
                    name: p.name(),
                    hint: suggest(&p.name(), &base.space().morphology_params()),
                });
            }
            d.put(p, v);
        }
        Ok(d)
    }

    /// Whether this design has the parameter (its joint or finger is the hand's).
    pub fn has(&self, p: Param) -> bool {
        match p {
            Param::RangeExpand(j) => self.range_expand.contains_key(&j),
            Param::TipLengthScale(f)
            | Param::LinkLength(f, _)
            | Param::FingerBaseAlong(f)
            | Param::FingerBaseAcross(f)
            | Param::FingerYaw(f) => self.tip_length_scale.contains_key(&f),
            _ => true,
        }
    }

    /// The morphology families this design edits, with their values (none for the paper's hands).
    pub fn morphology(&self) -> impl Iterator<Item = (Param, f64)> + '_ {
        self.morphology.iter().map(|(p, v)| (*p, *v))
    }

    /// Whether the design edits the hand's shape.
    pub fn has_morphology(&self) -> bool {
        !self.morphology.is_empty()
    }

    /// A joint's range expansion (0 for a joint the design does not have).
    pub fn range_expand(&self, joint: JointName) -> f64 {
        self.range_expand.get(&joint).copied().unwrap_or(0.0)
    }

    /// A finger's distal length scale (1 for a finger the design does not have).
    pub fn tip_length_scale(&self, finger: FingerName) -> f64 {
        self.tip_length_scale.get(&finger).copied().unwrap_or(1.0)
    }

    /// Every finger's distal length scale, in name order.
    pub fn tip_length_scales(&self) -> impl Iterator<Item = (FingerName, f64)> + '_ {
        self.tip_length_scale.iter().map(|(f, v)| (*f, *v))
    }

    /// The value of one parameter. `tip_length_scale` (all fingers) reads the first finger's value.
    pub fn get(&self, p: Param) -> f64 {
        match p {
            Param::JointDamping => self.joint_damping,
            Param::Kp => self.kp,
            Param::Kv => self.kv,
            Param::RangeExpand(j) => self.range_expand(j),
            Param::Frictionloss => self.frictionloss,
            Param::TipSolrefDampratio => self.tip_solref_dampratio,
            Param::TipSolrefTimeconst => self.tip_solref_timeconst,
            Param::TipSolimp => self.tip_solimp,
            Param::TipFriction => self.tip_friction,
            Param::LinkFriction => self.link_friction,
            Param::MassScale => self.mass_scale,
            Param::Armature => self.armature,
            Param::TipLengthScaleAll => self
                .tip_length_scale
                .values()
                .next()
                .copied()
                .unwrap_or(1.0),
            Param::TipLengthScale(f) => self.tip_length_scale(f),
            other => self
                .morphology
                .get(&other)
                .copied()
                .or(other.morphology_neutral())
                .unwrap_or_default(),
        }
    }

    /// Sets one parameter after checking its range and that the design's hand has it.
    pub fn set(&mut self, p: Param, value: f64) -> Result<(), DesignError> {
        let v = p.check(value)?;
        if !self.has(p) {
            return Err(DesignError::UnknownParameter {
                name: p.name(),
                hint: suggest(&p.name(), &self.params()),
            });
        }
        self.put(p, v);
        Ok(())
    }

    /// Writes a checked value of a parameter the design has.
    fn put(&mut self, p: Param, v: f64) {
        match p {
            Param::JointDamping => self.joint_damping = v,
            Param::Kp => self.kp = v,
            Param::Kv => self.kv = v,
            Param::RangeExpand(j) => {
                if let Some(e) = self.range_expand.get_mut(&j) {
                    *e = v;
                }
            }
            Param::Frictionloss => self.frictionloss = v,
            Param::TipSolrefDampratio => self.tip_solref_dampratio = v,
            Param::TipSolrefTimeconst => self.tip_solref_timeconst = v,
            Param::TipSolimp => self.tip_solimp = v,
            Param::TipFriction => self.tip_friction = v,
            Param::LinkFriction => self.link_friction = v,
            Param::MassScale => self.mass_scale = v,
            Param::Armature => self.armature = v,
            Param::TipLengthScaleAll => {
                for e in self.tip_length_scale.values_mut() {
                    *e = v;
                }
            }
            Param::TipLengthScale(f) => {
                if let Some(e) = self.tip_length_scale.get_mut(&f) {
                    *e = v;
                }
            }
            other => {
                if other.morphology_neutral() == Some(v) {
                    self.morphology.remove(&other);
                } else {
                    self.morphology.insert(other, v);
                }
            }
        }
    }

    /// Returns a copy with one parameter changed.
    pub fn with(&self, p: Param, value: f64) -> Result<Design, DesignError> {
        let mut d = self.clone();
        d.set(p, value)?;
        Ok(d)
    }

    /// Applies `name → value` assignments on top of this design. All-finger `tip_length_scale` is applied before
    /// per-finger entries, so `{tip_length_scale = 2, tip_length_scale.th = 1}` means "all 2 but the thumb".
    pub fn apply_assignments(&mut self, values: &BTreeMap<String, f64>) -> Result<(), DesignError> {
        let mut parsed: Vec<(Param, f64)> = values
            .iter()
            .map(|(k, v)| Param::parse(k).map(|p| (p, *v)))
            .collect::<Result<_, _>>()?;
        parsed.sort_by_key(|(p, _)| !matches!(p, Param::TipLengthScaleAll));
        for (p, v) in parsed {
            self.set(p, v)?;
        }
        Ok(())
    }

    /// Parses `name=value`.
    pub fn parse_assignment(text: &str) -> Result<(Param, f64), DesignError> {
        let (name, value) = text.split_once('=').ok_or_else(|| DesignError::BadValue {
            name: text.to_string(),
            problem: "expected name=value".into(),
        })?;
        let p = Param::parse(name.trim())?;
        let v: f64 = value.trim().parse().map_err(|_| DesignError::BadValue {
            name: p.name(),
            problem: format!("'{}' is not a number", value.trim()),
        })?;
        Ok((p, p.check(v)?))
    }

    /// A whole design from its `name → value` map ([`Design::to_map`]): the joints and fingers the names hold,
    /// their values, and the baseline's for any family the map leaves out.
    pub fn from_map(values: &BTreeMap<String, f64>) -> Result<Design, DesignError> {
        let mut d = Design::baseline_in(&DesignSpace::of_names(values.keys()));
        d.apply_assignments(values)?;
        Ok(d)
    }

    /// `base` with the design file `file` (if any) over it, then the `name=value` assignments `params` in
    /// order: the design a `--design FILE --param NAME=VALUE …` command line gives.
    pub fn load_over(
        file: Option<&Path>,
        params: &[String],
        base: &Design,
    ) -> Result<Design, DesignError> {
        let mut design = match file {
            Some(path) => Design::from_file_over(path, base)?,
            None => base.clone(),
        };
        for text in params {
            let (p, v) = Design::parse_assignment(text)?;
            design.set(p, v)?;
        }
        Ok(design)
    }

    /// "baseline", or the changed parameters as `name=value, …`: how outputs name a design.
    pub fn label(&self) -> String {
        let diff = self.differences();
        if diff.is_empty() {
            "baseline".into()
        } else {
            diff.iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    }

    /// Reads a design file (TOML, or JSON by extension `.json`). Missing names keep the baseline.
    pub fn from_file(path: &Path) -> Result<Design, DesignError> {
        Design::from_file_over(path, &Design::baseline())
    }

    /// Reads a design file; missing names keep the values of `base`.
    pub fn from_file_over(path: &Path, base: &Design) -> Result<Design, DesignError> {
        let err = |problem: String| DesignError::File {
            path: path.display().to_string(),
            problem,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let is_json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        Design::from_text_over(&text, is_json, base).map_err(|e| match e {
            DesignError::File { problem, .. } => err(problem),
            other => other,
        })
    }

    /// Parses design text (TOML or JSON). Nested tables flatten to dotted names (`[range_expand] ffj0 = 0.5`).
    pub fn from_text(text: &str, json: bool) -> Result<Design, DesignError> {
        Design::from_text_over(text, json, &Design::baseline())
    }

    /// Parses design text over `base`.
    pub fn from_text_over(text: &str, json: bool, base: &Design) -> Result<Design, DesignError> {
        let file_err = |problem: String| DesignError::File {
            path: "<text>".into(),
            problem,
        };
        let value: serde_json::Value = if json {
            serde_json::from_str(text).map_err(|e| file_err(format!("not valid JSON: {e}")))?
        } else {
            let t: toml::Table = text.parse().map_err(|e: toml::de::Error| {
                let line = e
                    .span()
                    .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
                let at = line.map(|l| format!(" (line {l})")).unwrap_or_default();
                let what = e
                    .message()
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty())
                    .collect::<Vec<_>>()
                    .join("; ");
                file_err(format!("not valid TOML{at}: {what}"))
            })?;
            // JSON has no NaN or infinity (they would arrive as null): check them here, by name, first.
            nonfinite_toml("", &toml::Value::Table(t.clone()))?;
            serde_json::to_value(t).map_err(|e| file_err(e.to_string()))?
        };
        let mut flat = BTreeMap::new();
        flatten("", &value, &mut flat)?;
        let mut d = base.clone();
        d.apply_assignments(&flat)?;
        Ok(d)
    }

    /// The parameters where this design differs from its hand's baseline, as `name → value` (for files and
    /// reports).
    pub fn differences(&self) -> BTreeMap<String, f64> {
        let base = Design::baseline_in(&self.space());
        self.params()
            .into_iter()
            .filter(|p| !matches!(p, Param::TipLengthScaleAll))
            .filter(|p| self.get(*p) != base.get(*p))
            .map(|p| (p.name(), self.get(p)))
            .chain(self.morphology().map(|(p, v)| (p.name(), v)))
            .collect()
    }

    /// Every parameter as `name → value` (the all-finger tip scale left out, the per-finger ones in), and the
    /// morphology families the design edits.
    pub fn to_map(&self) -> BTreeMap<String, f64> {
        self.params()
            .into_iter()
            .filter(|p| !matches!(p, Param::TipLengthScaleAll))
            .map(|p| (p.name(), self.get(p)))
            .chain(self.morphology().map(|(p, v)| (p.name(), v)))
            .collect()
    }

    /// The design as a TOML document with quoted dotted keys, readable back by [`Design::from_text`].
    pub fn to_toml(&self) -> String {
        let mut out = String::from(
            "# dexco hand design: parameters that differ from the baseline (see `dexco params`)\n",
        );
        for (k, v) in self.differences() {
            out.push_str(&format!("\"{k}\" = {v}\n"));
        }
        out
    }

    /// Whether two designs share the same geometry (so one compiled model serves both, with arrays edited).
    pub fn same_geometry(&self, other: &Design) -> bool {
        self.tip_length_scale == other.tip_length_scale && self.morphology == other.morphology
    }

    /// A joint's range after range expansion: 0 keeps `(lo, hi)`, 1 gives `(−π, π)`, linear in between.
    pub fn expanded_range(&self, joint: JointName, lo: f64, hi: f64) -> (f64, f64) {
        let e = self.range_expand(joint);
        let pi = std::f64::consts::PI;
        (lo + e * (-pi - lo), hi + e * (pi - hi))
    }
}

/// Rejects a NaN or infinite value in a TOML design with the range error of its parameter.
fn nonfinite_toml(prefix: &str, v: &toml::Value) -> Result<(), DesignError> {
    match v {
        toml::Value::Table(t) => {
            for (k, child) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                nonfinite_toml(&key, child)?;
            }
            Ok(())
        }
        toml::Value::Float(x) if !x.is_finite() => Param::parse(prefix)?.check(*x).map(|_| ()),
        _ => Ok(()),
    }
}

fn flatten(
    prefix: &str,
    v: &serde_json::Value,
    out: &mut BTreeMap<String, f64>,
) -> Result<(), DesignError> {
    match v {
        serde_json::Value::Object(map) => {
            for (k, child) in map {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, child, out)?;
            }
            Ok(())
        }
        serde_json::Value::Number(n) => {
            let name = Param::parse(prefix)?.name();
            out.insert(name, n.as_f64().unwrap_or(f64::NAN));
            Ok(())
        }
        other => {
            Param::parse(prefix)?;
            Err(DesignError::BadValue {
                name: prefix.to_string(),
                problem: format!("expected a number, got {other}"),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_round_trips_and_baseline_is_in_range() {
        let base = Design::baseline();
        for p in Param::all() {
            assert_eq!(Param::parse(&p.name()).unwrap(), p);
            // Serialised as the name, read back from it.
            let json = serde_json::to_value(p).unwrap();
            assert_eq!(json, serde_json::Value::String(p.name()));
            assert_eq!(serde_json::from_value::<Param>(json).unwrap(), p);
            p.check(base.get(p))
                .unwrap_or_else(|e| panic!("baseline of {p}: {e}"));
        }
        assert_eq!(Param::all().len(), 3 + 16 + 9 + 4);
        assert_eq!(base.params(), Param::all());
    }

    #[test]
    fn unknown_names_and_bad_values_are_errors_with_the_name() {
        let e = Param::parse("tip_fricton").unwrap_err().to_string();
        assert!(
            e.contains("tip_fricton") && e.contains("did you mean 'tip_friction'"),
            "{e}"
        );
        // A joint or finger the hand does not have is refused by the design, with the closest name.
        for (name, hint) in [
            ("range_expand.ffj9", "range_expand.ffj0"),
            ("tip_length_scale.pinky", ""),
        ] {
            let p = Param::parse(name).unwrap();
            let e = Design::baseline().with(p, 0.5).unwrap_err().to_string();
            assert!(
                e.contains(name) && e.contains("unknown design parameter") && e.contains(hint),
                "{e}"
            );
        }
        assert!(Param::parse("range_expand.").is_err());
        assert!(Param::parse("tip_length_scale.a b").is_err());
        let e = Design::parse_assignment("kp=500").unwrap_err().to_string();
        assert!(
            e.contains("kp") && e.contains("500") && e.contains("[0, 200]"),
            "{e}"
        );
        assert!(
            Design::parse_assignment("kp=abc")
                .unwrap_err()
                .to_string()
                .contains("not a number")
        );
        assert!(Design::parse_assignment("kp").is_err());
        assert!(Design::parse_assignment("kp=NaN").is_err());
    }

    #[test]
    fn files_parse_nested_and_dotted_and_reject_garbage() {
        let d = Design::from_text(
            "tip_friction = 0.7\n\"tip_length_scale.ff\" = 2.1\n[range_expand]\nthj2 = 0.5\n",
            false,
        )
        .unwrap();
        assert_eq!(d.tip_friction, 0.7);
        let scales = |d: &Design| d.tip_length_scales().map(|(_, v)| v).collect::<Vec<_>>();
        assert_eq!(scales(&d), [2.1, 1.0, 1.0, 1.0]);
        assert_eq!(d.range_expand(JointName::new("thj2")), 0.5);
        let d = Design::from_text(
            r#"{"kp": 20, "tip_length_scale": 2, "tip_length_scale.th": 1}"#,
            true,
        )
        .unwrap();
        assert_eq!(d.kp, 20.0);
        assert_eq!(scales(&d), [2.0, 2.0, 2.0, 1.0]);
        assert!(
            Design::from_text("kp = = 3", false)
                .unwrap_err()
                .to_string()
                .contains("not valid TOML")
        );
        assert!(
            Design::from_text("kp = \"high\"", false)
                .unwrap_err()
                .to_string()
                .contains("expected a number")
        );
        assert!(
            Design::from_text("foo = 1", false)
                .unwrap_err()
                .to_string()
                .contains("unknown design parameter 'foo'")
        );
        let round = Design::from_text(&d.to_toml(), false).unwrap();
        assert_eq!(round, d);
    }

    #[test]
    fn range_expansion_interpolates_to_pi() {
        let j = JointName::new("ffj0");
        let mut d = Design::baseline();
        assert_eq!(d.expanded_range(j, -0.47, 0.47), (-0.47, 0.47));
        d.set(Param::RangeExpand(j), 1.0).unwrap();
        let (lo, hi) = d.expanded_range(j, -0.47, 0.47);
        assert!(
            (lo + std::f64::consts::PI).abs() < 1e-12 && (hi - std::f64::consts::PI).abs() < 1e-12
        );
    }
}
