//! The hand description: a hand's MJCF and the names dexco cannot guess (palm, fingers, joints, actuators,
//! fingertips, the palm's facing direction, the home grasp's postures).
//!
//! Any hand is an MJCF file with a mapping TOML beside it (`FILE.toml`); the built-in Allegro hand is one too, its
//! MJCF generated for each design by [`crate::allegro`] and its mapping `hands/allegro.toml`, read by the same
//! loader. The scene, the home grasp, the contacts, the task and the controllers read the hand only through
//! [`HandSpec`], which every command passes down from its `--hand` or its run's config.

use crate::allegro;
use crate::design::Design;
use crate::sim::{Model, ObjKind, SimError};
use serde::Deserialize;
use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// The fingers and joints per finger that dexco's design space has (ff, mf, rf, th × 4 joints).
pub const FINGER_JOINTS: usize = 4;

/// A hand that cannot be used: one line naming the input and the problem.
#[derive(Debug, thiserror::Error)]
pub enum HandError {
    #[error("hand {}: {}", .path.display(), crate::design::printable(.problem))]
    Bad { path: PathBuf, problem: String },
    #[error("hand mapping {}: {}", .path.display(), crate::design::printable(.problem))]
    Mapping { path: PathBuf, problem: String },
}

/// What the small tag scanner found wrong with a hand file's XML.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct MalformedMjcf(&'static str);

/// A design that sets a parameter family the hand cannot take.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{param} cannot apply to hand '{hand}': {why}")]
pub struct UnsupportedDesign {
    /// The family's name.
    pub param: &'static str,
    /// The hand's name.
    pub hand: String,
    /// Why the family cannot apply.
    pub why: String,
}

/// One finger of a hand description.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerSpec {
    /// The finger's four joints, from the palm outward.
    pub joints: [String; FINGER_JOINTS],
    /// The position actuator of each joint.
    pub actuators: [String; FINGER_JOINTS],
    /// The collision geoms moved by each joint (link k: those joint k moves and joint k+1 does not), tip excluded.
    pub links: [Vec<String>; FINGER_JOINTS],
    /// The fingertip's collision geom.
    pub tip: String,
    /// The site at the fingertip (the point whose distance to the object says whether the finger touches it).
    pub tip_site: String,
}

/// A frame's pose: position (m) and orientation quaternion (w, x, y, z).
pub type Pose = ([f64; 3], [f64; 4]);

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

/// A fingertip geom as compiled, for stretching it along its axis: its body-frame pose and half-length, and
/// the named bodies and sites that hang beyond its centre (they move with its far end).
#[derive(Debug, Clone, PartialEq)]
struct TipShape {
    radius: f64,
    half_length: f64,
    pos: [f64; 3],
    quat: [f64; 4],
    /// The capsule's axis in the body frame.
    axis: [f64; 3],
    /// Child bodies of the tip's body beyond its centre: name and body-frame position.
    bodies: Vec<(String, [f64; 3])>,
    /// Sites of the tip's body beyond its centre (dexco's own excepted): name and position.
    sites: Vec<(String, [f64; 3])>,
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
    /// The fingers, in [`crate::design::Finger::ALL`] order (the thumb last).
    pub fingers: [FingerSpec; 4],
    /// The open hand (joint targets, rad, finger by finger).
    pub open: [f64; 16],
    /// The grasp the home posture closes toward.
    pub grasp: [f64; 16],
    /// How far past the grasp a finger may close (1 = the grasp itself).
    pub max_closure: f64,
    /// Each joint's range at the baseline (no range expansion).
    pub ranges: [(f64, f64); 16],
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
    tips: Option<[TipShape; 4]>,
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
            .get_or_init(|| {
                let text = allegro::hand_mjcf(&Design::baseline());
                let here = Path::new("src/allegro.rs");
                let mapping: Mapping =
                    toml::from_str(allegro::MAPPING).expect("the built-in mapping parses");
                let spec = describe(
                    "allegro".into(),
                    HandSource::Allegro,
                    "builtin:allegro".into(),
                    &text,
                    here,
                    Path::new("hands/allegro.toml"),
                    mapping,
                )
                .unwrap_or_else(|e| panic!("the built-in hand is described by its mapping: {e}"));
                Arc::new(spec)
            })
            .clone()
    }

    /// Whether the hand's MJCF is generated from the design (so the design's values are written into it).
    pub fn is_generated(&self) -> bool {
        matches!(self.source, HandSource::Allegro)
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

    /// The hand–hand contacts that real fingers can make: neighbouring fingertips and distal links, the thumb's tip
    /// and distal link against each finger's tip, distal and medial links, and the fingertips against the palm.
    /// Every other hand–hand pair is left out: it costs time in every rollout and a real hand rarely makes it.
    pub fn hand_hand_pairs(&self) -> Vec<(String, String)> {
        // Part 4 is the tip, parts 0–3 the links.
        let g = |f: usize, part: usize| -> Vec<String> {
            if part == 4 {
                vec![self.fingers[f].tip.clone()]
            } else {
                self.fingers[f].links[part].clone()
            }
        };
        let mut pairs = Vec::new();
        let mut cross = |a: Vec<String>, b: Vec<String>| {
            for x in &a {
                for y in &b {
                    pairs.push((x.clone(), y.clone()));
                }
            }
        };
        for (a, b) in [(0, 1), (1, 2)] {
            cross(g(a, 4), g(b, 4));
            cross(g(a, 4), g(b, 3));
            cross(g(a, 3), g(b, 4));
        }
        for f in 0..3 {
            for t in [4, 3] {
                for i in [4, 3, 2] {
                    cross(g(3, t), g(f, i));
                }
            }
        }
        for f in 0..4 {
            cross(self.palm_geoms.clone(), g(f, 4));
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
        describe(name, source, hash, &text, path, &map_path, mapping)
    }
}

/// The mapping file of a hand given as MJCF.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Mapping {
    /// The palm body.
    palm: String,
    /// The centre of the palm's grasping face, in the palm body's frame (m).
    palm_center: [f64; 3],
    /// The direction the grasping face faces, in the palm frame.
    palm_normal: [f64; 3],
    /// The direction from the wrist toward the fingers, in the palm frame.
    finger_direction: [f64; 3],
    /// How far past the grasp a finger may close (default 1.15).
    #[serde(default)]
    max_closure: Option<f64>,
    /// A site of the palm at its grasping face's centre, if the hand has one (else dexco adds one).
    #[serde(default)]
    palm_site: Option<String>,
    /// The four fingers: index (ff), middle (mf), ring (rf), thumb (th), in this order.
    finger: Vec<FingerMapping>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FingerMapping {
    /// The finger's name in the hand (for messages only).
    name: String,
    joints: Vec<String>,
    actuators: Vec<String>,
    tip: String,
    /// A site at the fingertip, if the hand has one (else dexco adds one at the tip geom's centre).
    #[serde(default)]
    tip_site: Option<String>,
    /// The open posture of this finger's joints (rad).
    open: Vec<f64>,
    /// The grasp this finger closes toward (rad).
    grasp: Vec<f64>,
}

/// A top-level element of an MJCF text: its tag and byte range (start tag to end tag), and its inner range.
#[derive(Debug, Clone)]
struct Element {
    tag: String,
    start: usize,
    end: usize,
    inner: Option<(usize, usize)>,
}

/// The children of the root element, found by a small tag scanner (comments and declarations skipped). MuJoCo
/// parses the result, so a scanner that is wrong about odd XML gives a compile error, never a silent change.
fn top_elements(text: &str) -> Result<Vec<Element>, MalformedMjcf> {
    let b = text.as_bytes();
    let mut i = 0;
    let mut depth = 0usize;
    let mut out: Vec<Element> = Vec::new();
    let mut open: Option<(String, usize, usize)> = None;
    while let Some(off) = text[i..].find('<') {
        let at = i + off;
        if text[at..].starts_with("<!--") {
            i = at
                + text[at..]
                    .find("-->")
                    .ok_or(MalformedMjcf("an unclosed comment"))?
                + 3;
            continue;
        }
        if text[at..].starts_with("<?") || text[at..].starts_with("<!") {
            i = at
                + text[at..]
                    .find('>')
                    .ok_or(MalformedMjcf("an unclosed declaration"))?
                + 1;
            continue;
        }
        let close = at + tag_end(&text[at..]).ok_or(MalformedMjcf("an unclosed tag"))?;
        let closing = b.get(at + 1) == Some(&b'/');
        let self_closing = b[close - 1] == b'/';
        let name: String = text[at + 1 + closing as usize..close]
            .chars()
            .take_while(|c| !c.is_whitespace() && *c != '/' && *c != '>')
            .collect();
        if closing {
            depth = depth
                .checked_sub(1)
                .ok_or(MalformedMjcf("a stray end tag"))?;
            if depth == 1
                && let Some((tag, start, inner)) = open.take()
            {
                out.push(Element {
                    tag,
                    start,
                    end: close + 1,
                    inner: Some((inner, at)),
                });
            }
        } else if self_closing {
            if depth == 1 {
                out.push(Element {
                    tag: name,
                    start: at,
                    end: close + 1,
                    inner: None,
                });
            }
        } else {
            if depth == 1 {
                open = Some((name, at, close + 1));
            }
            depth += 1;
        }
        i = close + 1;
    }
    if depth != 0 {
        return Err(MalformedMjcf("unbalanced tags"));
    }
    Ok(out)
}

/// The index of the `>` that ends the tag starting at `s[0]`, quotes respected.
fn tag_end(s: &str) -> Option<usize> {
    let mut quote = None;
    for (k, c) in s.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '>') => return Some(k),
            _ => {}
        }
    }
    None
}

/// The attributes of a start tag's text (`<tag a="1" b='2'>`).
fn attributes(tag: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = tag;
    while let Some(eq) = rest.find('=') {
        let key = rest[..eq]
            .rsplit(|c: char| c.is_whitespace())
            .next()
            .unwrap_or("")
            .to_string();
        let after = rest[eq + 1..].trim_start();
        let Some(q) = after.chars().next().filter(|c| *c == '"' || *c == '\'') else {
            break;
        };
        let Some(len) = after[1..].find(q) else { break };
        out.push((key, after[1..1 + len].to_string()));
        rest = &after[len + 2..];
    }
    out
}

/// The position just after the start tag of `<body name="{name}" ...>` in `text`.
fn body_open_end(text: &str, name: &str) -> Option<usize> {
    let mut i = 0;
    while let Some(off) = text[i..].find("<body") {
        let at = i + off;
        let end = at + tag_end(&text[at..])?;
        if attributes(&text[at..end])
            .iter()
            .any(|(k, v)| k == "name" && v == name)
            && text.as_bytes()[end - 1] != b'/'
        {
            return Some(end + 1);
        }
        i = end;
    }
    None
}

fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (n > 1e-9).then(|| v.map(|x| x / n))
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Rotation matrix (rows) of a unit quaternion (w, x, y, z).
fn quat_mat(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Unit quaternion (w, x, y, z) of a rotation matrix (rows).
fn mat_quat(m: [[f64; 3]; 3]) -> [f64; 4] {
    let t = m[0][0] + m[1][1] + m[2][2];
    let q = if t > 0.0 {
        let s = (t + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [
            (m[2][1] - m[1][2]) / s,
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [
            (m[0][2] - m[2][0]) / s,
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
        ]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [
            (m[1][0] - m[0][1]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
        ]
    };
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    q.map(|x| x / n)
}

fn matmul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn transpose(a: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]))
}

fn apply(m: [[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| (0..3).map(|k| m[i][k] * v[k]).sum())
}

fn num3(v: [f64; 3]) -> String {
    v.map(allegro::fmt_num).join(" ")
}

fn num4(v: [f64; 4]) -> String {
    v.map(allegro::fmt_num).join(" ")
}

/// The `<compiler>` for the scene: the hand's attributes, directories absolute (relative to the file's `dir`,
/// for a hand file), the angle unit explicit (MJCF's default is degrees) and `autolimits` on.
fn scene_compiler(text: &str, elements: &[Element], dir: Option<&Path>) -> String {
    let mut attrs: Vec<(String, String)> = elements
        .iter()
        .filter(|e| e.tag == "compiler")
        .flat_map(|e| attributes(&text[e.start..e.end]))
        .collect();
    if let Some(dir) = dir {
        for key in ["meshdir", "texturedir", "assetdir"] {
            if let Some((_, v)) = attrs.iter_mut().find(|(k, _)| k == key) {
                *v = dir.join(v.as_str()).display().to_string();
            }
        }
        if !attrs.iter().any(|(k, _)| k == "assetdir" || k == "meshdir") {
            attrs.push(("assetdir".into(), dir.display().to_string()));
        }
    }
    if !attrs.iter().any(|(k, _)| k == "angle") {
        attrs.push(("angle".into(), "degree".into()));
    }
    if !attrs.iter().any(|(k, _)| k == "autolimits") {
        attrs.push(("autolimits".into(), "true".into()));
    }
    let mut s = String::from("<compiler");
    for (k, v) in attrs {
        let _ = write!(s, " {k}=\"{v}\"");
    }
    s.push_str("/>");
    s
}

fn inner<'a>(text: &'a str, elements: &[Element], tag: &str) -> String {
    elements
        .iter()
        .filter(|e| e.tag == tag)
        .filter_map(|e| e.inner.map(|(a, b)| &text[a..b]))
        .collect::<Vec<&'a str>>()
        .join("\n")
}

/// The hand's MJCF alone, as the scene will see it (its compiler, defaults, assets, worldbody, tendons,
/// equalities and actuators), with `worldbody` in place of the file's.
fn alone_mjcf(text: &str, elements: &[Element], compiler: &str, worldbody: &str) -> String {
    let mut x = String::from("<mujoco>\n");
    x.push_str(compiler);
    let _ = write!(
        x,
        "\n<default>{}</default>\n<asset>{}</asset>\n<worldbody>{worldbody}</worldbody>\n",
        inner(text, elements, "default"),
        inner(text, elements, "asset"),
    );
    x.push_str(&after_worldbody(text, elements));
    x.push_str("</mujoco>\n");
    x
}

/// The `<tendon>`, `<equality>` and `<actuator>` elements of a hand's MJCF, verbatim.
fn after_worldbody(text: &str, elements: &[Element]) -> String {
    let mut after = String::new();
    for tag in ["tendon", "equality", "actuator"] {
        for e in elements.iter().filter(|e| e.tag == tag) {
            after.push_str("  ");
            after.push_str(&text[e.start..e.end]);
            after.push('\n');
        }
    }
    after
}

/// The byte range of the start tag `<{tag} ... name="{name}" ...>` in `text` (from `<` to just past `>`).
fn start_tag(text: &str, tag: &str, name: &str) -> Option<(usize, usize)> {
    let open = format!("<{tag}");
    let mut i = 0;
    while let Some(off) = text[i..].find(&open) {
        let at = i + off;
        let end = at + tag_end(&text[at..])?;
        let whole_word = text[at + open.len()..]
            .chars()
            .next()
            .is_some_and(|c| c.is_whitespace() || c == '/' || c == '>');
        if whole_word
            && attributes(&text[at..end])
                .iter()
                .any(|(k, v)| k == "name" && v == name)
        {
            return Some((at, end + 1));
        }
        i = end;
    }
    None
}

/// Rewrites the start tag `<{tag} name="{name}" ...>` in `text`: the attributes in `drop` are removed and
/// `set` are written (in place of any the tag had).
fn rewrite_tag(
    text: &mut String,
    tag: &str,
    name: &str,
    drop: &[&str],
    set: &[(&str, String)],
) -> Option<()> {
    let (a, b) = start_tag(text, tag, name)?;
    let old = &text[a..b];
    let self_closing = old.trim_end_matches('>').ends_with('/');
    let mut new = format!("<{tag}");
    for (k, v) in attributes(old) {
        if !drop.contains(&k.as_str()) && !set.iter().any(|(s, _)| *s == k) {
            let _ = write!(new, " {k}=\"{v}\"");
        }
    }
    for (k, v) in set {
        let _ = write!(new, " {k}=\"{v}\"");
    }
    new.push_str(if self_closing { "/>" } else { ">" });
    text.replace_range(a..b, &new);
    Some(())
}

/// The orientation attributes MJCF offers for a geom, a body or a site; a rewrite gives `quat` alone.
const ORIENTATION: [&str; 5] = ["quat", "axisangle", "euler", "xyaxes", "zaxis"];

fn add(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    std::array::from_fn(|k| a[k] + s * b[k])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| a[k] * b[k]).sum()
}

/// A fingertip's worldbody text with the tip stretched `scale` times along its axis, its base end fixed, and
/// what hangs beyond its centre moved with its far end.
fn stretch_tip(worldbody: &mut String, tip: &str, shape: &TipShape, scale: f64) -> Option<()> {
    let shift = (scale - 1.0) * shape.half_length;
    let mut drop = vec!["fromto", "size", "pos"];
    drop.extend(ORIENTATION);
    rewrite_tag(
        worldbody,
        "geom",
        tip,
        &drop,
        &[
            (
                "size",
                format!(
                    "{} {}",
                    allegro::fmt_num(shape.radius),
                    allegro::fmt_num(scale * shape.half_length)
                ),
            ),
            ("pos", num3(add(shape.pos, shape.axis, shift))),
            ("quat", num4(shape.quat)),
        ],
    )?;
    for (tag, hangers) in [("body", &shape.bodies), ("site", &shape.sites)] {
        for (name, pos) in hangers {
            rewrite_tag(
                worldbody,
                tag,
                name,
                &["pos"],
                &[("pos", num3(add(*pos, shape.axis, 2.0 * shift)))],
            )?;
        }
    }
    Some(())
}

/// Reads a hand's MJCF with its mapping: checks the mapping against the compiled hand and works out what the
/// scene needs (links, ranges, the mount, the sites to add, the fingertips' shapes).
fn describe(
    name: String,
    source: HandSource,
    hash: String,
    text: &str,
    path: &Path,
    map_path: &Path,
    m: Mapping,
) -> Result<HandSpec, HandError> {
    let bad = |problem: String| HandError::Bad {
        path: path.to_path_buf(),
        problem,
    };
    let bad_map = |problem: String| HandError::Mapping {
        path: map_path.to_path_buf(),
        problem,
    };
    let dir = match &source {
        HandSource::File(f) => Some(f.dir.clone()),
        HandSource::Allegro => None,
    };
    let elements = top_elements(text).map_err(|p| bad(format!("not MJCF ({p})")))?;
    let compiler = scene_compiler(text, &elements, dir.as_deref());
    let worldbody_text = inner(text, &elements, "worldbody");
    let alone = alone_mjcf(text, &elements, &compiler, &worldbody_text);
    let model = crate::sim::contain(|| Model::from_xml(&alone))
        .map_err(|e| bad(format!("MuJoCo failed: {e}")))?
        .map_err(|e| bad(format!("does not compile: {e}")))?;
    if m.finger.len() != 4 {
        return Err(bad_map(format!(
            "{} [[finger]] entries; dexco's design space has four fingers (index, middle, ring, thumb, in this order)",
            m.finger.len()
        )));
    }
    let id = |kind: ObjKind, name: &str, what: &str| {
        model
            .find(kind, name)
            .ok_or_else(|| bad_map(format!("{what} '{name}' is not in {}", path.display())))
    };
    let palm = id(ObjKind::Body, &m.palm, "palm body")?;
    let parents = model.body_parentid().to_vec();
    if parents[palm] != 0 {
        return Err(bad_map(format!(
            "palm body '{}' is not a top-level body of the worldbody",
            m.palm
        )));
    }
    let descends = |mut b: usize, of: usize| {
        while b != 0 {
            if b == of {
                return true;
            }
            b = parents[b] as usize;
        }
        false
    };
    let geom_body = model.geom_bodyid().to_vec();
    let collides = |g: usize| model.geom_contype()[g] != 0 || model.geom_conaffinity()[g] != 0;
    let palm_geoms: Vec<String> = (0..model.ngeom())
        .filter(|&g| geom_body[g] as usize == palm && collides(g))
        .filter_map(|g| model.name(ObjKind::Geom, g))
        .collect();
    if palm_geoms.is_empty() {
        return Err(bad_map(format!(
            "palm body '{}' has no named collision geom",
            m.palm
        )));
    }
    // The mapping's site on `body`, checked, or `added` (which dexco then inserts).
    let mut added_sites: Vec<AddedSite> = Vec::new();
    let mut site_or_add = |mapped: &Option<String>,
                           body: usize,
                           what: &str,
                           added: AddedSite|
     -> Result<String, HandError> {
        let Some(site) = mapped else {
            let name = added.name.clone();
            added_sites.push(added);
            return Ok(name);
        };
        let s = id(ObjKind::Site, site, what)?;
        if model.site_bodyid()[s] as usize != body {
            return Err(bad_map(format!(
                "{what} '{site}' is not on body '{}'",
                model.name(ObjKind::Body, body).unwrap_or_default()
            )));
        }
        Ok(site.clone())
    };
    let palm_site = site_or_add(
        &m.palm_site,
        palm,
        "palm site",
        AddedSite {
            body: m.palm.clone(),
            name: ADDED_PALM_SITE.into(),
            pos: m.palm_center,
            size: 0.004,
            finger: None,
        },
    )?;
    let mut open = [0.0; 16];
    let mut grasp = [0.0; 16];
    let mut ranges = [(0.0, 0.0); 16];
    let mut no_tip_length = None;
    let mut fingers: Vec<FingerSpec> = Vec::new();
    let mut tips: Vec<TipShape> = Vec::new();
    for (f, fm) in m.finger.iter().enumerate() {
        let four = |v: &Vec<String>, what: &str| -> Result<[String; 4], HandError> {
            <[String; 4]>::try_from(v.clone()).map_err(|_| {
                bad_map(format!(
                    "finger '{}' has {} {what}; dexco's design space has four per finger",
                    fm.name,
                    v.len()
                ))
            })
        };
        let joints = four(&fm.joints, "joints")?;
        let actuators = four(&fm.actuators, "actuators")?;
        if fm.open.len() != 4 || fm.grasp.len() != 4 {
            return Err(bad_map(format!(
                "finger '{}': open and grasp need one value per joint (4)",
                fm.name
            )));
        }
        let mut joint_bodies = [0usize; 4];
        for (k, j) in joints.iter().enumerate() {
            let jid = id(ObjKind::Joint, j, "joint")?;
            joint_bodies[k] = model.jnt_bodyid()[jid] as usize;
            if !model.jnt_limited()[jid] {
                return Err(bad_map(format!("joint '{j}' has no range")));
            }
            let r = model.jnt_range();
            ranges[4 * f + k] = (r[2 * jid], r[2 * jid + 1]);
            open[4 * f + k] = fm.open[k];
            grasp[4 * f + k] = fm.grasp[k];
            let a = id(ObjKind::Actuator, &actuators[k], "actuator")?;
            if a != 4 * f + k {
                return Err(bad_map(format!(
                    "actuator '{}' is actuator {a} of the hand; dexco needs the 16 mapped actuators first, in finger and joint order",
                    actuators[k]
                )));
            }
            let trn = model.actuator_trnid()[2 * a] as usize;
            if model.actuator_trntype()[a] != 0 || trn != jid {
                return Err(bad_map(format!(
                    "actuator '{}' does not drive joint '{j}'",
                    actuators[k]
                )));
            }
            let kp = model.actuator_gainprm()[10 * a];
            let bias = &model.actuator_biasprm()[10 * a..10 * a + 3];
            if model.actuator_biastype()[a] != 1 || kp <= 0.0 || bias[1] != -kp {
                return Err(bad(format!(
                    "actuator '{}' is not a position actuator (dexco needs <position> actuators: force = kp·(ctrl − q) − kv·q̇)",
                    actuators[k]
                )));
            }
        }
        for k in 1..4 {
            if parents[joint_bodies[k]] as usize != joint_bodies[k - 1]
                && joint_bodies[k] != joint_bodies[k - 1]
                && !descends(joint_bodies[k], joint_bodies[k - 1])
            {
                return Err(bad_map(format!(
                    "finger '{}': joint '{}' is not beyond joint '{}'",
                    fm.name,
                    joints[k],
                    joints[k - 1]
                )));
            }
        }
        if !descends(joint_bodies[0], palm) {
            return Err(bad_map(format!(
                "finger '{}': joint '{}' is not on the palm '{}'",
                fm.name, joints[0], m.palm
            )));
        }
        let tip = id(ObjKind::Geom, &fm.tip, "fingertip geom")?;
        let tip_body = geom_body[tip] as usize;
        if !descends(tip_body, joint_bodies[3]) {
            return Err(bad_map(format!(
                "fingertip geom '{}' is not on finger '{}' (it does not move with joint '{}')",
                fm.tip, fm.name, joints[3]
            )));
        }
        // Link k: the collision geoms on joint k's body and below it, down to joint k+1's body.
        let link_of = |g: usize| -> Option<usize> {
            let b = geom_body[g] as usize;
            (0..4).rev().find(|&k| descends(b, joint_bodies[k]))
        };
        let mut links: [Vec<String>; 4] = Default::default();
        for g in 0..model.ngeom() {
            if g == tip || !collides(g) {
                continue;
            }
            if let Some(k) = link_of(g) {
                let name = model.name(ObjKind::Geom, g).ok_or_else(|| {
                    bad(format!(
                        "a collision geom on finger '{}' has no name (dexco names contacts by geom)",
                        fm.name
                    ))
                })?;
                links[k].push(name);
            }
        }
        let body = model
            .name(ObjKind::Body, tip_body)
            .ok_or_else(|| bad(format!("the body of fingertip '{}' has no name", fm.tip)))?;
        let p = &model.geom_pos()[3 * tip..3 * tip + 3];
        let p = [p[0], p[1], p[2]];
        let q = &model.geom_quat()[4 * tip..4 * tip + 4];
        let q = [q[0], q[1], q[2], q[3]];
        let axis = apply(quat_mat(q), [0.0, 0.0, 1.0]);
        let size = &model.geom_size()[3 * tip..3 * tip + 3];
        let beyond = |pos: [f64; 3]| dot(add(pos, p, -1.0), axis) > 0.0;
        let mut shape = TipShape {
            radius: size[0],
            half_length: size[1],
            pos: p,
            quat: q,
            axis,
            bodies: Vec::new(),
            sites: Vec::new(),
        };
        let type_ = model.geom_type()[tip];
        let mut why_not = match type_ {
            3 | 5 => None,
            2 => Some("a sphere"),
            6 => Some("a box"),
            7 => Some("a mesh"),
            _ => Some("not a capsule or a cylinder"),
        }
        .map(|what| {
            format!(
                "fingertip '{}' is {what} (only a capsule or cylinder tip is stretched along its axis)",
                fm.tip
            )
        });
        let children: Vec<usize> = (0..model.nbody())
            .filter(|&b| parents[b] as usize == tip_body)
            .collect();
        let sites: Vec<usize> = (0..model.nsite())
            .filter(|&s| model.site_bodyid()[s] as usize == tip_body)
            .collect();
        for (kind, what, ids, all, hangers) in [
            (
                ObjKind::Body,
                "body",
                children,
                model.body_pos(),
                &mut shape.bodies,
            ),
            (
                ObjKind::Site,
                "site",
                sites,
                model.site_pos(),
                &mut shape.sites,
            ),
        ] {
            for id in ids {
                let pos = [all[3 * id], all[3 * id + 1], all[3 * id + 2]];
                if !beyond(pos) {
                    continue;
                }
                match model.name(kind, id) {
                    Some(n) => hangers.push((n, pos)),
                    None => {
                        why_not.get_or_insert(format!(
                            "an unnamed {what} hangs from fingertip '{}'",
                            fm.tip
                        ));
                    }
                }
            }
        }
        if no_tip_length.is_none() {
            no_tip_length = why_not;
        }
        let tip_site = site_or_add(
            &fm.tip_site,
            tip_body,
            "fingertip site",
            AddedSite {
                body,
                name: added_tip_site(&fm.tip),
                pos: p,
                size: 0.003,
                finger: Some(f),
            },
        )?;
        tips.push(shape);
        fingers.push(FingerSpec {
            joints,
            actuators,
            links,
            tip: fm.tip.clone(),
            tip_site,
        });
    }
    let mount = mount_pose(&m, &model, palm).map_err(bad_map)?;
    let fingers: [FingerSpec; 4] = fingers.try_into().expect("four fingers checked above");
    let tips: [TipShape; 4] = tips.try_into().expect("four fingers checked above");
    let mut spec = HandSpec {
        name,
        source,
        hash,
        palm_body: m.palm,
        palm_site,
        palm_geoms,
        fingers,
        open,
        grasp,
        max_closure: m.max_closure.unwrap_or(DEFAULT_MAX_CLOSURE),
        ranges,
        palm_mass: model.body_mass()[palm],
        no_tip_length,
        own_values: Vec::new(),
        mount,
        added_sites,
        tips: None,
    };
    if !spec.is_generated() {
        spec.own_values = own_values(&model, &spec);
        spec.tips = Some(tips);
        if spec.no_tip_length.is_none() {
            spec.no_tip_length = stretch_check(&spec, text, &elements, &compiler, &model);
        }
    }
    // Every site dexco adds must find its body's start tag.
    let worldbody = spec.worldbody(&worldbody_text, &Design::baseline());
    if let Err(body) = worldbody {
        return Err(bad(format!("cannot find the start tag of body '{body}'")));
    }
    Ok(spec)
}

/// The hand's own values of the runtime families, from its compiled model: per family the range over the
/// mapped actuators (kp, kv), the mapped joints' dofs (damping, armature, frictionloss), the fingertips and the
/// other hand geoms (sliding friction).
fn own_values(model: &Model, spec: &HandSpec) -> Vec<(crate::design::Param, f64, f64)> {
    use crate::design::Param;
    let dofs: Vec<usize> = spec
        .fingers
        .iter()
        .flat_map(|f| f.joints.iter())
        .filter_map(|j| model.find(ObjKind::Joint, j))
        .map(|j| model.jnt_dofadr()[j] as usize)
        .collect();
    let geoms = |tips: bool| -> Vec<usize> {
        spec.geom_names()
            .iter()
            .filter(|g| spec.is_tip(g) == tips)
            .filter_map(|g| model.find(ObjKind::Geom, g))
            .collect()
    };
    let actuators: Vec<usize> = (0..16).collect();
    // The smallest and largest of column `k` of a `width`-wide model array over the rows `ids`.
    let range = |array: &[f64], width: usize, k: usize, ids: &[usize]| {
        ids.iter()
            .map(|&i| array[width * i + k])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            })
    };
    // kv is the negated velocity bias.
    let (bias_lo, bias_hi) = range(model.actuator_biasprm(), 10, 2, &actuators);
    [
        (
            Param::Kp,
            range(model.actuator_gainprm(), 10, 0, &actuators),
        ),
        (Param::Kv, (-bias_hi, -bias_lo)),
        (Param::JointDamping, range(model.dof_damping(), 1, 0, &dofs)),
        (Param::Armature, range(model.dof_armature(), 1, 0, &dofs)),
        (
            Param::Frictionloss,
            range(model.dof_frictionloss(), 1, 0, &dofs),
        ),
        (
            Param::TipFriction,
            range(model.geom_friction(), 3, 0, &geoms(true)),
        ),
        (
            Param::LinkFriction,
            range(model.geom_friction(), 3, 0, &geoms(false)),
        ),
    ]
    .into_iter()
    .filter(|(_, (lo, _))| lo.is_finite())
    .map(|(p, (lo, hi))| (p, lo, hi))
    .collect()
}

/// How far past the grasp a finger may close when the mapping does not say (1 = the grasp itself).
const DEFAULT_MAX_CLOSURE: f64 = 1.15;

/// The mount that puts the palm up (its normal along +z, its fingers along −x) with its centre at the origin;
/// `None` when the hand already stands so (within 1e-12), so that its numbers go into the scene untouched.
fn mount_pose(m: &Mapping, model: &Model, palm: usize) -> Result<Option<Pose>, String> {
    let n = unit(m.palm_normal).ok_or("palm_normal is zero")?;
    let d = unit(m.finger_direction).ok_or("finger_direction is zero")?;
    let side = unit(cross(n, d)).ok_or("palm_normal and finger_direction are parallel")?;
    let d = cross(side, n);
    // A palm vector v goes to world (−(d·v), −(side·v), n·v), a proper rotation since side = n × d.
    let palm_to_world = [d.map(|x| -x), side.map(|x| -x), n];
    let bp = &model.body_pos()[3 * palm..3 * palm + 3];
    let bq = &model.body_quat()[4 * palm..4 * palm + 4];
    let file_rot = quat_mat([bq[0], bq[1], bq[2], bq[3]]);
    // mount ∘ file = desired: mount = desired · fileᵀ; positions: mount_pos + mount·bp = −desired·centre.
    let mount_rot = matmul(palm_to_world, transpose(file_rot));
    let c = apply(palm_to_world, m.palm_center);
    let mb = apply(mount_rot, [bp[0], bp[1], bp[2]]);
    let mount_pos = [-c[0] - mb[0], -c[1] - mb[1], -c[2] - mb[2]];
    let identity = (0..3).all(|i| {
        mount_pos[i].abs() < 1e-12
            && (0..3).all(|j| (mount_rot[i][j] - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12)
    });
    Ok((!identity).then(|| (mount_pos, mat_quat(mount_rot))))
}

/// Why the fingertips of a hand file cannot be stretched faithfully, if they cannot: its worldbody rewritten
/// at scale 1 must compile to the same tip geoms and hanging bodies and sites (a tip inside a `<frame>`, for
/// one, would not).
fn stretch_check(
    spec: &HandSpec,
    text: &str,
    elements: &[Element],
    compiler: &str,
    model: &Model,
) -> Option<String> {
    let tips = spec.tips.as_ref()?;
    let mut worldbody = inner(text, elements, "worldbody");
    for (f, shape) in spec.fingers.iter().zip(tips) {
        if stretch_tip(&mut worldbody, &f.tip, shape, 1.0).is_none() {
            return Some(format!(
                "fingertip '{}' or what hangs from it has no start tag of its own in the file",
                f.tip
            ));
        }
    }
    let again = Model::from_xml(&alone_mjcf(text, elements, compiler, &worldbody)).ok()?;
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
    let same = close(again.geom_pos(), model.geom_pos())
        && close(again.geom_size(), model.geom_size())
        && close(again.body_pos(), model.body_pos())
        && close(again.site_pos(), model.site_pos())
        && again
            .geom_quat()
            .chunks(4)
            .zip(model.geom_quat().chunks(4))
            .all(|(a, b)| close(a, b) || a.iter().zip(b).all(|(x, y)| (x + y).abs() < 1e-9));
    (!same).then(|| {
        "its fingertips, rewritten at their own length, do not compile to the same geometry (a tip inside a <frame>?)"
            .to_string()
    })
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
        let mut tip_shift = [[0.0; 3]; 4];
        if let Some(tips) = &self.tips {
            for (f, shape) in tips.iter().enumerate() {
                let s = design.tip_length_scale[f];
                if s != 1.0 && self.no_tip_length.is_none() {
                    stretch_tip(&mut w, &self.fingers[f].tip, shape, s)
                        .ok_or_else(|| self.fingers[f].tip.clone())?;
                    tip_shift[f] = shape.axis.map(|a| a * (s - 1.0) * shape.half_length);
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
}

impl HandSpec {
    /// Why `design` cannot be built on this hand, if it cannot (a family that does not apply is set).
    pub fn check_design(&self, design: &Design) -> Result<(), UnsupportedDesign> {
        if let Some(why) = &self.no_tip_length
            && design.tip_length_scale != [1.0; 4]
        {
            return Err(UnsupportedDesign {
                param: "tip_length_scale",
                hand: self.name.clone(),
                why: why.clone(),
            });
        }
        Ok(())
    }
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

impl HandSpec {
    /// Whether a design parameter applies to this hand.
    pub fn applies(&self, p: crate::design::Param) -> bool {
        self.why_not(p).is_none()
    }

    /// Why a design parameter cannot apply to this hand, if it cannot.
    pub fn why_not(&self, p: crate::design::Param) -> Option<&str> {
        use crate::design::Param;
        match p {
            Param::TipLengthScaleAll | Param::TipLengthScale(_) => self.no_tip_length.as_deref(),
            _ => None,
        }
    }
}
