//! The hand description: a hand's MJCF and the names dexco cannot guess (palm, fingers, joints, actuators,
//! fingertips, the palm's facing direction, the home grasp's postures, the joints held still).
//!
//! Any hand is an MJCF file with a mapping TOML beside it (`FILE.toml`, [`mapping`]); the built-in Allegro hand
//! is one too, its MJCF generated for each design by [`crate::allegro`] and its mapping `hands/allegro.toml`, read
//! by the same loader ([`describe`]). A hand has any number of fingers (two or more), each with any number of
//! joints, driven by position actuators on its joints or on fixed tendons over them. The scene, the home grasp,
//! the contacts, the task and the controllers read the hand only through [`HandSpec`], which every command passes
//! down from its `--hand` or its run's config.

mod describe;
pub mod geometry;
pub mod mapping;
pub mod mjcf;
mod tips;

use crate::allegro;
use crate::design::{Design, DesignSpace, FingerName, JointName};
use crate::sim::SimError;
pub use geometry::Pose;
use geometry::{add, num3};
use mapping::Mapping;
pub use mjcf::MalformedMjcf;
use mjcf::{after_worldbody, body_open_end, inner, scene_compiler, top_elements};
use std::fmt::Write;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use tips::{TipShape, stretch_tip};

/// A hand that cannot be used: one line naming the input and the problem.
#[derive(Debug, thiserror::Error)]
pub enum HandError {
    #[error("hand {}: {}", .path.display(), crate::design::printable(.problem))]
    Bad { path: PathBuf, problem: String },
    #[error("hand mapping {}: {}", .path.display(), crate::design::printable(.problem))]
    Mapping { path: PathBuf, problem: String },
}

/// A design that sets a parameter family the hand cannot take.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{param} cannot apply to hand '{hand}': {why}")]
pub struct UnsupportedDesign {
    /// The family's name.
    pub param: String,
    /// The hand's name.
    pub hand: String,
    /// Why the family cannot apply.
    pub why: String,
}

/// One finger of a hand description.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerSpec {
    /// Its name in the mapping (for messages).
    pub name: String,
    /// The id its design parameters carry.
    pub id: FingerName,
    /// Whether it is a thumb, which opposes the other fingers.
    pub thumb: bool,
    /// Its joints, from the palm outward: a range of [`HandSpec::joints`].
    pub joints: Range<usize>,
    /// The position actuators that drive it.
    pub actuators: Vec<String>,
    /// The collision geoms moved by each joint (link k: those joint k moves and joint k+1 does not), tip excluded.
    pub links: Vec<Vec<String>>,
    /// The fingertip's collision geom.
    pub tip: String,
    /// The site at the fingertip (the point whose distance to the object says whether the finger touches it).
    pub tip_site: String,
}

impl FingerSpec {
    /// The collision geoms of link `k` (0 at the palm), or of the tip for `k` = the joint count.
    fn part(&self, k: usize) -> Vec<String> {
        match k.cmp(&self.links.len()) {
            std::cmp::Ordering::Less => self.links[k].clone(),
            std::cmp::Ordering::Equal => vec![self.tip.clone()],
            std::cmp::Ordering::Greater => Vec::new(),
        }
    }
}

/// One joint of a hand: a finger's, or one held still.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSpec {
    /// Its name in the hand's MJCF.
    pub name: String,
    /// The same name as a design parameter's key.
    pub key: JointName,
    /// The finger it belongs to; `None` for a held joint.
    pub finger: Option<usize>,
    /// Its range at the baseline (no range expansion).
    pub range: (f64, f64),
    /// Its value in the open hand (a held joint's posture).
    pub open: f64,
    /// Its value in the grasp the home posture closes toward (a held joint's posture).
    pub grasp: f64,
}

/// One actuator of a hand, and what it moves.
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorSpec {
    /// Its name in the hand's MJCF.
    pub name: String,
    /// The finger it drives; `None` for one that holds held joints.
    pub finger: Option<usize>,
    /// The joints it moves, as indices into [`HandSpec::joints`], each with its coefficient: its length is
    /// Σ coefficient · joint position (gear × 1 on a joint, gear × the tendon's coefficients on a fixed tendon).
    pub drives: Vec<(usize, f64)>,
}

/// Where a hand's MJCF comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum HandSource {
    /// The built-in Allegro hand: its MJCF generated for each design ([`allegro::hand_mjcf`]), with the design's
    /// values written in.
    Allegro,
    /// An MJCF file, read once; the design's values are applied to the compiled scene.
    File(HandFile),
}

/// A hand given as an MJCF file.
#[derive(Debug, Clone, PartialEq)]
pub struct HandFile {
    /// The MJCF file.
    pub path: PathBuf,
    /// Its mapping TOML.
    pub map_path: PathBuf,
    /// The file's text.
    text: String,
    /// The file's directory, absolute: where its meshes and textures are found from.
    dir: PathBuf,
}

/// The pieces of a hand's MJCF that go into a scene, for one design.
#[derive(Debug, Clone, PartialEq)]
pub struct MjcfHand {
    /// The `<compiler>` element for the scene: the hand's, its directories made absolute.
    pub compiler: String,
    /// The inner text of the hand's root `<default>`.
    pub defaults: String,
    /// The inner text of `<asset>`.
    pub assets: String,
    /// The inner text of `<worldbody>`, with dexco's palm and fingertip sites inserted and the fingertips
    /// stretched to the design's length.
    pub worldbody: String,
    /// `<actuator>`, `<tendon>` and `<equality>` elements, verbatim.
    pub after: String,
}

/// A site dexco adds to a hand that has none where it needs one.
#[derive(Debug, Clone, PartialEq)]
struct AddedSite {
    /// The body it goes on.
    body: String,
    name: String,
    /// Its position in the body frame (m).
    pos: [f64; 3],
    size: f64,
    /// The finger whose fingertip it marks (it moves with that fingertip's length), if any.
    finger: Option<usize>,
}

/// A hand: its MJCF and what dexco needs to know about it.
#[derive(Debug, Clone, PartialEq)]
pub struct HandSpec {
    /// A short name for messages and the scene's model name (`allegro`, or the file's stem).
    pub name: String,
    pub source: HandSource,
    /// SHA-256 of the MJCF and mapping files (`builtin:allegro` for the built-in hand): what a run records.
    pub hash: String,
    /// The palm body.
    pub palm_body: String,
    /// The site at the centre of the palm's grasping face.
    pub palm_site: String,
    /// The palm's collision geoms.
    pub palm_geoms: Vec<String>,
    /// The fingers, in the mapping's order.
    pub fingers: Vec<FingerSpec>,
    /// Every joint of the hand: the fingers' in finger order, then the held ones.
    pub joints: Vec<JointSpec>,
    /// Every actuator of the hand, in the file's order.
    pub actuators: Vec<ActuatorSpec>,
    /// The per-joint and per-finger names of the hand's designs.
    pub space: DesignSpace,
    /// How far past the grasp a finger may close (1 = the grasp itself).
    pub max_closure: f64,
    /// The palm body's mass at mass scale 1 (kg).
    pub palm_mass: f64,
    /// Why the fingertip length cannot be scaled on this hand, if it cannot.
    pub no_tip_length: Option<String>,
    /// A hand file's own values of the runtime families dexco's design replaces (gains, joint values, frictions):
    /// each family's smallest and largest value over the mapped joints, actuators or geoms. Empty for the
    /// built-in hand, whose values are the design's.
    pub own_values: Vec<(crate::design::Param, f64, f64)>,
    /// The mount frame's pose (position, quaternion w x y z) that turns the palm up with its centre at the
    /// origin; `None` when the hand is already so.
    mount: Option<Pose>,
    /// The sites dexco adds.
    added_sites: Vec<AddedSite>,
    /// The fingertips' shapes, for stretching (a hand file's; the generator stretches the built-in hand's).
    tips: Option<Vec<TipShape>>,
}

/// The fingertip site name dexco adds to a file hand's tip body.
fn added_tip_site(tip: &str) -> String {
    format!("{tip}_dexco_tip")
}

/// The palm-centre site name dexco adds to a file hand's palm.
const ADDED_PALM_SITE: &str = "dexco_palm_center";

impl HandSpec {
    /// The built-in Allegro hand: the baseline MJCF of [`allegro::hand_mjcf`] read with its mapping
    /// ([`allegro::MAPPING`]) by the loader every hand file goes through.
    pub fn allegro() -> Arc<HandSpec> {
        static ALLEGRO: OnceLock<Arc<HandSpec>> = OnceLock::new();
        ALLEGRO
            .get_or_init(|| Arc::new(HandSpec::generated(&Design::baseline())))
            .clone()
    }

    /// The built-in hand with the fingers of a design's finger count ([`allegro::slots`]): the hand itself for
    /// four, else the hand generated with three or five, read with its mapping changed to match, by the same
    /// loader. Its design space is the four-finger hand's, so that one design space serves every count (a
    /// three-finger hand ignores the middle finger's values, the little finger takes the ring finger's).
    pub fn allegro_with_fingers(design: &Design) -> Arc<HandSpec> {
        let count = design.get(crate::design::Param::FingerCount);
        if Some(count) == crate::design::Param::FingerCount.morphology_neutral() {
            return HandSpec::allegro();
        }
        // Each count's hand, by the count's bits, made once.
        type Variants = Mutex<Vec<(u64, Arc<HandSpec>)>>;
        static VARIANTS: OnceLock<Variants> = OnceLock::new();
        let variants = VARIANTS.get_or_init(Default::default);
        let key = count.to_bits();
        let mut known = variants.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, h)) = known.iter().find(|(k, _)| *k == key) {
            return h.clone();
        }
        let mut shape = Design::baseline();
        let _ = shape.set(crate::design::Param::FingerCount, count);
        let hand = Arc::new(HandSpec::generated(&shape));
        known.push((key, hand.clone()));
        hand
    }

    /// The hand of a design on this hand: the built-in hand with the design's finger count, or this hand.
    pub fn for_design(self: &Arc<Self>, design: &Design) -> Arc<HandSpec> {
        if self.is_generated() {
            HandSpec::allegro_with_fingers(design)
        } else {
            self.clone()
        }
    }

    /// The built-in hand generated for `shape` (its finger count; the rest at the baseline), described by the
    /// built-in mapping with the fingers the count leaves out removed and the one it adds copied from its source.
    fn generated(shape: &Design) -> HandSpec {
        let text = allegro::hand_mjcf(shape);
        let here = Path::new("src/allegro.rs");
        let mut mapping: Mapping =
            toml::from_str(allegro::MAPPING).expect("the built-in mapping parses");
        let slots = allegro::slots(shape);
        let source = |f: usize| {
            mapping
                .finger
                .iter()
                .position(|m| m.id() == crate::design::ALLEGRO_FINGERS[f])
                .expect("the built-in mapping names every finger")
        };
        let mut fingers = Vec::new();
        for slot in &slots {
            let of = &mapping.finger[source(slot.source)];
            let rename = |n: &String| n.replacen(of.id(), slot.prefix, 1);
            let renamed = mapping::FingerMapping {
                name: if slot.prefix == of.id() {
                    of.name.clone()
                } else {
                    allegro::ADDED_FINGER.1.into()
                },
                id: Some(slot.prefix.into()),
                thumb: of.thumb,
                joints: of.joints.iter().map(rename).collect(),
                actuators: of.actuators.iter().map(rename).collect(),
                tip: rename(&of.tip),
                tip_site: of.tip_site.as_ref().map(rename),
                open: of.open.clone(),
                grasp: of.grasp.clone(),
            };
            fingers.push(renamed);
        }
        mapping.finger = fingers;
        let count = slots.len();
        let name = if count == allegro::FINGERS.len() {
            "allegro".to_string()
        } else {
            format!("allegro-{count}")
        };
        let mut spec = describe::describe(
            name,
            HandSource::Allegro,
            "builtin:allegro".into(),
            &text,
            here,
            Path::new("hands/allegro.toml"),
            mapping,
        )
        .unwrap_or_else(|e| panic!("the built-in hand is described by its mapping: {e}"));
        if count == allegro::FINGERS.len() {
            assert_eq!(
                spec.space,
                DesignSpace::allegro(),
                "the built-in mapping names the design's joints and fingers"
            );
        }
        spec.space = DesignSpace::allegro();
        spec
    }

    /// Whether the hand's MJCF is generated from the design (so the design's values are written into it).
    pub fn is_generated(&self) -> bool {
        matches!(self.source, HandSource::Allegro)
    }

    /// The hand's baseline design ([`Design::baseline_in`] on its joints and fingers).
    pub fn baseline(&self) -> Design {
        Design::baseline_in(&self.space)
    }

    /// The reference values on this hand ([`Design::reference_in`]).
    pub fn reference(&self) -> Design {
        Design::reference_in(&self.space)
    }

    /// The fingers' joints, finger by finger.
    pub fn finger_joints(&self) -> impl Iterator<Item = &JointSpec> {
        self.joints.iter().filter(|j| j.finger.is_some())
    }

    /// Every hand collision geom: the palm's, then each finger's links from base to tip, then its tip.
    pub fn geom_names(&self) -> Vec<String> {
        let mut v = self.palm_geoms.clone();
        for f in &self.fingers {
            for link in &f.links {
                v.extend(link.iter().cloned());
            }
            v.push(f.tip.clone());
        }
        v
    }

    /// Whether a hand geom is a fingertip.
    pub fn is_tip(&self, geom: &str) -> bool {
        self.fingers.iter().any(|f| f.tip == geom)
    }

    /// The hand–hand contacts that real fingers can make: neighbouring fingertips and distal links (fingers other
    /// than the thumbs, in the mapping's order), each thumb's tip and distal link against each other finger's tip,
    /// distal and medial links, and the fingertips against the palm. Every other hand–hand pair is left out: it
    /// costs time in every rollout and a real hand rarely makes it.
    pub fn hand_hand_pairs(&self) -> Vec<(String, String)> {
        let mut pairs = Vec::new();
        let mut cross = |a: Vec<String>, b: Vec<String>| {
            for x in &a {
                for y in &b {
                    pairs.push((x.clone(), y.clone()));
                }
            }
        };
        // A finger's parts counted back from its tip: 0 the tip, 1 the distal link, 2 the medial link.
        let back = |f: &FingerSpec, k: usize| match f.links.len().checked_sub(k) {
            Some(part) => f.part(part),
            None => Vec::new(),
        };
        let others: Vec<&FingerSpec> = self.fingers.iter().filter(|f| !f.thumb).collect();
        for w in others.windows(2) {
            cross(back(w[0], 0), back(w[1], 0));
            cross(back(w[0], 0), back(w[1], 1));
            cross(back(w[0], 1), back(w[1], 0));
        }
        for f in &others {
            for thumb in self.fingers.iter().filter(|f| f.thumb) {
                for t in [0, 1] {
                    for i in [0, 1, 2] {
                        cross(back(thumb, t), back(f, i));
                    }
                }
            }
        }
        for f in &self.fingers {
            cross(self.palm_geoms.clone(), back(f, 0));
        }
        pairs
    }

    /// Loads a hand from an MJCF file and its mapping (`map`, or `FILE.toml` beside the MJCF).
    pub fn from_file(path: &Path, map: Option<&Path>) -> Result<HandSpec, HandError> {
        let bad = |problem: String| HandError::Bad {
            path: path.to_path_buf(),
            problem,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let map_path = map
            .map(Path::to_path_buf)
            .unwrap_or_else(|| path.with_extension("toml"));
        let map_text = std::fs::read_to_string(&map_path).map_err(|e| HandError::Mapping {
            path: map_path.clone(),
            problem: format!(
                "cannot read ({e}); a hand file needs a mapping TOML beside it or --hand-map"
            ),
        })?;
        let mapping: Mapping = toml::from_str(&map_text).map_err(|e| HandError::Mapping {
            path: map_path.clone(),
            problem: e.message().to_string(),
        })?;
        let hash = {
            use sha2::Digest;
            let mut h = sha2::Sha256::new();
            h.update(text.as_bytes());
            h.update(map_text.as_bytes());
            h.finalize().iter().fold(String::new(), |mut s, b| {
                let _ = write!(s, "{b:02x}");
                s
            })
        };
        let dir = std::fs::canonicalize(path)
            .map_err(|e| bad(format!("cannot resolve its directory: {e}")))?
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "hand".into());
        let source = HandSource::File(HandFile {
            path: path.to_path_buf(),
            map_path: map_path.clone(),
            text: text.clone(),
            dir,
        });
        describe::describe(name, source, hash, &text, path, &map_path, mapping)
    }
}

impl HandSpec {
    /// The pieces of the hand's MJCF for a design: the built-in hand generated for it, a hand file with its
    /// fingertips stretched to the design's lengths; dexco's sites added either way.
    pub fn mjcf(&self, design: &Design) -> MjcfHand {
        let generated;
        let (text, dir) = match &self.source {
            HandSource::Allegro => {
                generated = allegro::hand_mjcf(design);
                (generated.as_str(), None)
            }
            HandSource::File(f) => (f.text.as_str(), Some(f.dir.as_path())),
        };
        let elements = top_elements(text).expect("the hand's MJCF was scanned when it was read");
        let worldbody = self
            .worldbody(&inner(text, &elements, "worldbody"), design)
            .expect("the hand's sites were placed when it was read");
        MjcfHand {
            compiler: scene_compiler(text, &elements, dir),
            defaults: inner(text, &elements, "default"),
            assets: inner(text, &elements, "asset"),
            worldbody,
            after: after_worldbody(text, &elements),
        }
    }

    /// The mount frame's pose that puts the palm up at the origin, if the hand needs one.
    pub fn mount(&self) -> Option<Pose> {
        self.mount
    }

    /// Where the hand's MJCF comes from, for a scene's comment and messages.
    pub fn origin(&self) -> String {
        match &self.source {
            HandSource::Allegro => "the built-in Allegro right hand".into(),
            HandSource::File(f) => format!("the hand of {}", f.path.display()),
        }
    }

    /// The worldbody text with the design's fingertip lengths (a hand file's) and dexco's sites; the body a
    /// site could not go on, if any.
    fn worldbody(&self, text: &str, design: &Design) -> Result<String, String> {
        let mut w = text.to_string();
        let mut tip_shift = vec![[0.0; 3]; self.fingers.len()];
        if let Some(tips) = &self.tips {
            for (f, (finger, shape)) in self.fingers.iter().zip(tips).enumerate() {
                let s = design.tip_length_scale(finger.id);
                if s != 1.0 && self.no_tip_length.is_none() {
                    stretch_tip(&mut w, &finger.tip, shape, s).ok_or_else(|| finger.tip.clone())?;
                    tip_shift[f] = shape.centre_shift(s);
                }
            }
        }
        for site in &self.added_sites {
            let pos = match site.finger {
                Some(f) => add(site.pos, tip_shift[f], 1.0),
                None => site.pos,
            };
            let at = body_open_end(&w, &site.body).ok_or_else(|| site.body.clone())?;
            w.insert_str(
                at,
                &format!(
                    "\n<site name=\"{}\" pos=\"{}\" size=\"{}\"/>",
                    site.name,
                    num3(pos),
                    allegro::fmt_num(site.size)
                ),
            );
        }
        Ok(w)
    }

    /// Why `design` cannot be built on this hand, if it cannot: it is a design of another hand's joints and
    /// fingers, or it sets a family that does not apply.
    pub fn check_design(&self, design: &Design) -> Result<(), UnsupportedDesign> {
        if design.space() != self.space {
            return Err(UnsupportedDesign {
                param: "the design".into(),
                hand: self.name.clone(),
                why: format!(
                    "it is a design of another hand's joints and fingers ({}), not of this hand's ({})",
                    space_names(&design.space()),
                    space_names(&self.space)
                ),
            });
        }
        if let Some(why) = &self.no_tip_length
            && design.tip_length_scales().any(|(_, s)| s != 1.0)
        {
            return Err(UnsupportedDesign {
                param: "tip_length_scale".into(),
                hand: self.name.clone(),
                why: why.clone(),
            });
        }
        if let Some((p, why)) = design
            .morphology()
            .find_map(|(p, _)| self.why_not(p).map(|why| (p, why)))
        {
            return Err(UnsupportedDesign {
                param: p.name(),
                hand: self.name.clone(),
                why: why.to_string(),
            });
        }
        Ok(())
    }

    /// Whether a design parameter applies to this hand.
    pub fn applies(&self, p: crate::design::Param) -> bool {
        self.why_not(p).is_none()
    }

    /// Why a design parameter cannot apply to this hand, if it cannot.
    pub fn why_not(&self, p: crate::design::Param) -> Option<&str> {
        use crate::design::Param;
        match p {
            Param::TipLengthScaleAll | Param::TipLengthScale(_) => self.no_tip_length.as_deref(),
            Param::ThumbOpposition if !self.fingers.iter().any(|f| f.thumb) => {
                Some("the hand has no thumb")
            }
            p if p.is_morphology() && !self.is_generated() => Some(
                "a hand file's shape is its own: the morphology families edit the built-in hand, whose MJCF dexco generates",
            ),
            _ => None,
        }
    }
}

/// A design space's fingers and first joints, for a message.
fn space_names(space: &DesignSpace) -> String {
    let fingers: Vec<&str> = space.fingers.iter().map(|f| f.as_str()).collect();
    format!(
        "fingers {}, {} joints",
        fingers.join("/"),
        space.joints.len()
    )
}

/// The hand of a command: a hand file with its mapping (`map`, or `FILE.toml` beside it), or the built-in
/// Allegro hand when no file is given.
pub fn load(path: Option<&Path>, map: Option<&Path>) -> Result<Arc<HandSpec>, HandError> {
    match path {
        Some(path) => Ok(Arc::new(HandSpec::from_file(path, map)?)),
        None => Ok(HandSpec::allegro()),
    }
}

/// Maps a compile error of a model to a [`SimError`] naming the hand (for the scene).
pub fn scene_compile_error(hand: &HandSpec, e: SimError) -> SimError {
    match (&hand.source, e) {
        (HandSource::File(f), SimError::Compile(msg)) => {
            SimError::Compile(format!("{} (hand {})", msg, f.path.display()))
        }
        (_, e) => e,
    }
}
