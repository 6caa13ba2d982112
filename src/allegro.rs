//! The hand model generator: an Allegro right hand in MJCF, as a function of the [`Design`].
//!
//! Kinematics and collision primitives are the Allegro hand's published figures as the MuJoCo Menagerie model
//! gives them (`wonik_allegro/right_hand.xml`: body offsets, joint axes and ranges, collision boxes and capsules).
//! Masses are the Allegro URDF's link masses (SimLab `allegro_hand_description`), with the inertia of a solid box
//! of the collision primitive's size, since the Menagerie model takes its masses from meshes dexco does not have.
//! Names follow the Menagerie model (`palm`, `ff_base` … `th_tip`, `ffj0` … `thj3`, `ffa0` … `tha3`).

use crate::design::{
    ALLEGRO_FINGERS, ALLEGRO_JOINTS, Design, FingerName, JointName, Param, Segment,
};
use std::fmt::Write;

/// One link of a finger: a body with one hinge joint (or none, for the tip) and one collision geom.
#[derive(Debug, Clone, Copy)]
pub struct Link {
    /// Suffix of the body and geom name (`base`, `proximal`, `medial`, `distal`, `tip`).
    pub suffix: &'static str,
    /// Body offset in the parent body frame.
    pub pos: [f64; 3],
    /// Body orientation in the parent frame (w, x, y, z); identity for most links.
    pub quat: [f64; 4],
    /// Hinge axis, or `None` for the welded tip.
    pub axis: Option<[f64; 3]>,
    /// Original joint range (rad).
    pub range: (f64, f64),
    /// Collision geom: box half-sizes, or capsule (radius, half-length, 0).
    pub geom_size: [f64; 3],
    /// Collision geom centre in the body frame.
    pub geom_pos: [f64; 3],
    /// Capsule (tip) or box.
    pub capsule: bool,
    /// Link mass (kg), Allegro URDF.
    pub mass: f64,
}

const ID: [f64; 4] = [1.0, 0.0, 0.0, 0.0];
const Y: Option<[f64; 3]> = Some([0.0, 1.0, 0.0]);

const fn finger_links(base_pos: [f64; 3], base_quat: [f64; 4]) -> [Link; 5] {
    [
        Link {
            suffix: "base",
            pos: base_pos,
            quat: base_quat,
            axis: Some([0.0, 0.0, 1.0]),
            range: (-0.47, 0.47),
            geom_size: [0.0098, 0.01375, 0.0082],
            geom_pos: [0.0, 0.0, 0.0082],
            capsule: false,
            mass: 0.0119,
        },
        Link {
            suffix: "proximal",
            pos: [0.0, 0.0, 0.0164],
            quat: ID,
            axis: Y,
            range: (-0.196, 1.61),
            geom_size: [0.0098, 0.01375, 0.027],
            geom_pos: [0.0, 0.0, 0.027],
            capsule: false,
            mass: 0.065,
        },
        Link {
            suffix: "medial",
            pos: [0.0, 0.0, 0.054],
            quat: ID,
            axis: Y,
            range: (-0.174, 1.709),
            geom_size: [0.0098, 0.01375, 0.0192],
            geom_pos: [0.0, 0.0, 0.0192],
            capsule: false,
            mass: 0.0355,
        },
        Link {
            suffix: "distal",
            pos: [0.0, 0.0, 0.0384],
            quat: ID,
            axis: Y,
            range: (-0.227, 1.618),
            geom_size: [0.0098, 0.01375, 0.008],
            geom_pos: [0.0, 0.0, 0.008],
            capsule: false,
            mass: 0.0096,
        },
        Link {
            suffix: "tip",
            pos: [0.0, 0.0, 0.0],
            quat: ID,
            axis: None,
            range: (0.0, 0.0),
            geom_size: [0.012, 0.01, 0.0],
            geom_pos: [0.0, 0.0, 0.019],
            capsule: true,
            mass: 0.0168,
        },
    ]
}

/// The links of each finger, in [`ALLEGRO_FINGERS`] order, at the baseline geometry.
pub const FINGERS: [[Link; 5]; 4] = [
    finger_links([0.0, 0.0435, -0.001542], [0.999048, -0.0436194, 0.0, 0.0]),
    finger_links([0.0, 0.0, 0.0007], ID),
    finger_links([0.0, -0.0435, -0.001542], [0.999048, 0.0436194, 0.0, 0.0]),
    [
        Link {
            suffix: "base",
            pos: [-0.0182, 0.019333, -0.045987],
            quat: [0.477714, -0.521334, -0.521334, -0.477714],
            axis: Some([-1.0, 0.0, 0.0]),
            range: (0.263, 1.396),
            geom_size: [0.0179, 0.017, 0.02275],
            geom_pos: [-0.0179, 0.009, 0.0145],
            capsule: false,
            mass: 0.0176,
        },
        Link {
            suffix: "proximal",
            pos: [-0.027, 0.005, 0.0399],
            quat: ID,
            axis: Some([0.0, 0.0, 1.0]),
            range: (-0.105, 1.163),
            geom_size: [0.0098, 0.01375, 0.00885],
            geom_pos: [0.0, 0.0, 0.00885],
            capsule: false,
            mass: 0.0119,
        },
        Link {
            suffix: "medial",
            pos: [0.0, 0.0, 0.0177],
            quat: ID,
            axis: Y,
            range: (-0.189, 1.644),
            geom_size: [0.0098, 0.01375, 0.0257],
            geom_pos: [0.0, 0.0, 0.0257],
            capsule: false,
            mass: 0.038,
        },
        Link {
            suffix: "distal",
            pos: [0.0, 0.0, 0.0514],
            quat: ID,
            axis: Y,
            range: (-0.162, 1.719),
            geom_size: [0.0098, 0.01375, 0.0157],
            geom_pos: [0.0, 0.0, 0.0157],
            capsule: false,
            mass: 0.0388,
        },
        Link {
            suffix: "tip",
            pos: [0.0, 0.0, 0.0],
            quat: ID,
            axis: None,
            range: (0.0, 0.0),
            geom_size: [0.012, 0.008, 0.0],
            geom_pos: [0.0, 0.0, 0.035],
            capsule: true,
            mass: 0.0168,
        },
    ],
];

/// Palm collision box: half-sizes and centre in the palm frame.
pub const PALM_BOX: ([f64; 3], [f64; 3]) = ([0.0204, 0.0565, 0.0475], [-0.0093, 0.0, -0.0475]);
/// Palm mass (kg), Allegro URDF. The palm is fixed; its mass matters only for the scene's total.
pub const PALM_MASS: f64 = 0.4154;
/// Centre of the palm's grasping surface in the palm frame (the +x face of the palm box, at its middle).
pub const PALM_SURFACE: [f64; 3] = [0.0111, 0.0, -0.0475];
/// Palm orientation in the world: −90° about y, so the palm's +x (its grasping face) points up (+z) and the
/// fingers point along −x.
pub const PALM_QUAT: [f64; 4] = [
    std::f64::consts::FRAC_1_SQRT_2,
    0.0,
    -std::f64::consts::FRAC_1_SQRT_2,
    0.0,
];
/// Palm position: chosen so that [`PALM_SURFACE`] is the world origin.
pub const PALM_POS: [f64; 3] = [-0.0475, 0.0, -0.0111];

/// The built-in hand's mapping (palm, fingers, joints, actuators, tips, home-grasp postures): the same description
/// a hand file gives, read by the same loader ([`crate::hands::HandSpec::allegro`]).
pub const MAPPING: &str = include_str!("../hands/allegro.toml");

/// Names of finger `f`'s collision geoms (of [`ALLEGRO_FINGERS`]), from base to tip: 20 in all, 21 with the palm.
pub fn finger_geom_names(f: usize) -> [String; 5] {
    FINGERS[f].map(|l| format!("{}_{}", ALLEGRO_FINGERS[f], l.suffix))
}

/// Name of finger `f`'s fingertip site (at the centre of the tip capsule's far hemisphere).
pub fn tip_site_name(f: usize) -> String {
    format!("{}_fingertip", ALLEGRO_FINGERS[f])
}

/// The index of the thumb in [`FINGERS`].
const THUMB: usize = 3;

/// A finger the generator writes: its name prefix (its bodies `<prefix>_base` …, joints `<prefix>j0` …,
/// actuators `<prefix>a0` …), the finger of [`FINGERS`] it is built from, whose design values it takes, and
/// where its base sits across the palm when the finger count re-spaced the fingers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slot {
    pub prefix: &'static str,
    pub source: usize,
    across: Option<f64>,
}

/// The finger a five-finger hand adds: a little finger, a copy of the ring finger.
pub const ADDED_FINGER: (&str, &str, usize) = ("lf", "little", 2);

/// The finger a three-finger hand leaves out: the middle finger, so the index and ring fingers keep their places.
pub const REMOVED_FINGER: usize = 1;

/// The built-in hand's fingers for a design's finger count: four as the hand is; three without the middle
/// finger; five with a little finger beside the ring finger and the four spaced evenly over the span the index
/// and ring fingers had.
pub fn slots(design: &Design) -> Vec<Slot> {
    let slot = |prefix: &'static str, source: usize, across: Option<f64>| Slot {
        prefix,
        source,
        across,
    };
    let own = |f: usize| slot(ALLEGRO_FINGERS[f], f, None);
    match design.get(Param::FingerCount).round() as usize {
        3 => [0, 2, 3]
            .into_iter()
            .filter(|&f| f != REMOVED_FINGER)
            .map(own)
            .collect(),
        5 => {
            let edge = FINGERS[0][0].pos[1];
            let at = |k: f64| Some(edge * (1.0 - 2.0 * k / 3.0));
            vec![
                own(0),
                slot(ALLEGRO_FINGERS[1], 1, at(1.0)),
                slot(ALLEGRO_FINGERS[2], 2, at(2.0)),
                slot(ADDED_FINGER.0, ADDED_FINGER.2, at(3.0)),
                own(THUMB),
            ]
        }
        _ => (0..FINGERS.len()).map(own).collect(),
    }
}

/// Finger `f`'s links for the design: the tip length scale stretches the distal box and the tip capsule along
/// the finger's axis (length, offsets and mass together; the cross-section stays); the morphology families
/// lengthen the proximal and medial links the same way, move and turn the base in the palm frame (+z along the
/// palm toward the fingertips, +y across toward the index side, +x the palm normal), and scale the tip's radius
/// (its mass with its cross-section). A family at its neutral value leaves the numbers untouched, so an unedited
/// design writes today's hand digit for digit.
pub fn scaled_links(design: &Design, slot: Slot) -> [Link; 5] {
    let f = slot.source;
    let finger = FingerName::new(ALLEGRO_FINGERS[f]);
    let s = design.tip_length_scale(finger);
    let mut links = FINGERS[f];
    let distal = &mut links[3];
    distal.geom_size[2] *= s;
    distal.geom_pos[2] *= s;
    distal.mass *= s;
    let tip = &mut links[4];
    tip.geom_size[1] *= s;
    tip.geom_pos[2] *= s;
    tip.mass *= s;
    if !design.has_morphology() {
        return links;
    }

    for (i, segment) in [(1, Segment::Proximal), (2, Segment::Medial)] {
        let l = design.get(Param::LinkLength(finger, segment));
        if l != 1.0 {
            let link = &mut links[i];
            link.geom_size[2] *= l;
            link.geom_pos[2] *= l;
            link.mass *= l;
            links[i + 1].pos = links[i + 1].pos.map(|x| x * l);
        }
    }
    let r = design.get(Param::TipRadiusScale);
    if r != 1.0 {
        links[4].geom_size[0] *= r;
        links[4].mass *= r * r;
    }
    let base = &mut links[0];
    if let Some(y) = slot.across {
        base.pos[1] = y;
    }
    base.pos = palm_scaled(design, base.pos, f == THUMB);
    base.pos[2] += design.get(Param::FingerBaseAlong(finger));
    base.pos[1] += design.get(Param::FingerBaseAcross(finger));
    let yaw = design.get(Param::FingerYaw(finger));
    if yaw != 0.0 {
        // Toward +y is a turn of −yaw about the palm's +x.
        base.quat = quat_mul(axis_quat([1.0, 0.0, 0.0], -yaw), base.quat);
    }
    let opposition = design.get(Param::ThumbOpposition);
    if f == THUMB && opposition != 0.0 {
        base.quat = quat_mul(axis_quat([0.0, 0.0, 1.0], opposition), base.quat);
    }
    links
}

/// A finger base's palm-frame position on the design's palm: across with its width; along with its far edge
/// (a finger) or in proportion about its centre (the thumb).
fn palm_scaled(design: &Design, mut pos: [f64; 3], thumb: bool) -> [f64; 3] {
    let (width, length) = (
        design.get(Param::PalmWidthScale),
        design.get(Param::PalmLengthScale),
    );
    let (half, centre) = PALM_BOX;
    if width != 1.0 {
        pos[1] *= width;
    }
    if length != 1.0 {
        pos[2] = if thumb {
            centre[2] + (pos[2] - centre[2]) * length
        } else {
            pos[2] + half[2] * (length - 1.0)
        };
    }
    pos
}

/// The palm's collision box for the design: half-sizes and centre in the palm frame ([`PALM_BOX`], its length
/// and width scaled about its centre).
pub fn palm_box(design: &Design) -> ([f64; 3], [f64; 3]) {
    let (mut half, centre) = PALM_BOX;
    let (width, length) = (
        design.get(Param::PalmWidthScale),
        design.get(Param::PalmLengthScale),
    );
    if width != 1.0 {
        half[1] *= width;
    }
    if length != 1.0 {
        half[2] *= length;
    }
    (half, centre)
}

/// Why the design's hand cannot be built, if its shape is impossible before it is compiled: a finger base off
/// the palm (beyond its face's edges by more than 2 mm, the baseline's middle finger sits 0.7 mm past it).
pub fn impossible(design: &Design) -> Option<String> {
    if !design.has_morphology() {
        return None;
    }
    let (half, centre) = palm_box(design);
    const SLACK: f64 = 0.002;
    slots(design).into_iter().find_map(|slot| {
        let p = scaled_links(design, slot)[0].pos;
        let across = p[1].abs() - half[1];
        let along = (p[2] - centre[2]).abs() - half[2];
        (across > SLACK || along > SLACK).then(|| {
            format!(
                "finger {}'s base is off the palm ({:.1} mm past its {} edge)",
                slot.prefix,
                1e3 * across.max(along),
                if across > along { "side" } else { "end" }
            )
        })
    })
}

/// The rotation of `angle` about the unit `axis`, as a quaternion (w, x, y, z).
fn axis_quat(axis: [f64; 3], angle: f64) -> [f64; 4] {
    let (s, c) = (0.5 * angle).sin_cos();
    [c, s * axis[0], s * axis[1], s * axis[2]]
}

/// The Hamilton product `a·b`: `b`'s rotation, then `a`'s.
fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Fingertip site position in the tip body frame.
pub fn tip_site_pos(link: &Link) -> [f64; 3] {
    [
        link.geom_pos[0],
        link.geom_pos[1],
        link.geom_pos[2] + link.geom_size[1],
    ]
}

fn v3(v: [f64; 3]) -> String {
    format!("{} {} {}", fmt_num(v[0]), fmt_num(v[1]), fmt_num(v[2]))
}

/// Numbers in MJCF: shortest round-trip text, so the written scene reproduces the compiled one exactly.
pub fn fmt_num(x: f64) -> String {
    let s = format!("{x}");
    if s == "-0" { "0".into() } else { s }
}

/// Diagonal inertia of a solid box with half-sizes `h`.
fn box_inertia(mass: f64, h: [f64; 3]) -> [f64; 3] {
    let (a, b, c) = (h[0] * h[0], h[1] * h[1], h[2] * h[2]);
    [
        mass * (b + c) / 3.0,
        mass * (a + c) / 3.0,
        mass * (a + b) / 3.0,
    ]
}

fn inertial(link: &Link, mass_scale: f64) -> String {
    let half = if link.capsule {
        let (r, l) = (link.geom_size[0], link.geom_size[1]);
        [r, r, l + r]
    } else {
        link.geom_size
    };
    let m = link.mass * mass_scale;
    format!(
        "<inertial pos=\"{}\" mass=\"{}\" diaginertia=\"{}\"/>",
        v3(link.geom_pos),
        fmt_num(m),
        v3(box_inertia(m, half))
    )
}

/// The `<body name="palm">` subtree: palm, four fingers, their joints, geoms and fingertip sites.
pub fn hand_body_xml(design: &Design) -> String {
    let mut x = String::new();
    let q = PALM_QUAT;
    let (palm_half, palm_pos) = palm_box(design);
    // The palm's mass follows its face's area (its thickness stays).
    let palm_mass =
        PALM_MASS * design.get(Param::PalmLengthScale) * design.get(Param::PalmWidthScale);
    let palm_inertia = box_inertia(palm_mass, palm_half);
    let _ = writeln!(
        x,
        "    <body name=\"palm\" pos=\"{}\" quat=\"{} {} {} {}\">",
        v3(PALM_POS),
        fmt_num(q[0]),
        fmt_num(q[1]),
        fmt_num(q[2]),
        fmt_num(q[3])
    );
    let _ = writeln!(
        x,
        "      <inertial pos=\"{}\" mass=\"{}\" diaginertia=\"{}\"/>",
        v3(palm_pos),
        fmt_num(palm_mass * design.mass_scale),
        v3(palm_inertia.map(|i| i * design.mass_scale))
    );
    let _ = writeln!(
        x,
        "      <geom name=\"palm\" class=\"hand\" type=\"box\" size=\"{}\" pos=\"{}\"/>",
        v3(palm_half),
        v3(palm_pos)
    );
    let _ = writeln!(
        x,
        "      <site name=\"palm_center\" pos=\"{}\" size=\"0.004\"/>",
        v3(PALM_SURFACE)
    );
    for slot in slots(design) {
        let (f, prefix) = (slot.source, slot.prefix);
        let links = scaled_links(design, slot);
        let mut depth = 3;
        for (i, link) in links.iter().enumerate() {
            let pad = "  ".repeat(depth);
            let name = format!("{prefix}_{}", link.suffix);
            let quat = if link.quat == ID {
                String::new()
            } else {
                format!(
                    " quat=\"{} {} {} {}\"",
                    link.quat[0], link.quat[1], link.quat[2], link.quat[3]
                )
            };
            let _ = writeln!(
                x,
                "{pad}<body name=\"{name}\" pos=\"{}\"{quat}>",
                v3(link.pos)
            );
            let _ = writeln!(x, "{pad}  {}", inertial(link, design.mass_scale));
            if let Some(axis) = link.axis {
                let own = ALLEGRO_JOINTS[f * 4 + i];
                let (lo, hi) =
                    design.expanded_range(JointName::new(own), link.range.0, link.range.1);
                let _ = writeln!(
                    x,
                    "{pad}  <joint name=\"{prefix}j{i}\" axis=\"{}\" range=\"{} {}\"/>",
                    v3(axis),
                    fmt_num(lo),
                    fmt_num(hi)
                );
            }
            if link.capsule {
                let class = "tip";
                let _ = writeln!(
                    x,
                    "{pad}  <geom name=\"{name}\" class=\"{class}\" type=\"capsule\" size=\"{} {}\" pos=\"{}\"/>",
                    fmt_num(link.geom_size[0]),
                    fmt_num(link.geom_size[1]),
                    v3(link.geom_pos)
                );
                let _ = writeln!(
                    x,
                    "{pad}  <site name=\"{prefix}_fingertip\" pos=\"{}\" size=\"0.003\"/>",
                    v3(tip_site_pos(link))
                );
            } else {
                let _ = writeln!(
                    x,
                    "{pad}  <geom name=\"{name}\" class=\"hand\" type=\"box\" size=\"{}\" pos=\"{}\"/>",
                    v3(link.geom_size),
                    v3(link.geom_pos)
                );
            }
            depth += 1;
        }
        for d in (3..depth).rev() {
            let _ = writeln!(x, "{}</body>", "  ".repeat(d));
        }
    }
    x.push_str("    </body>\n");
    x
}

/// The hand alone as an MJCF document for a design: its compiler settings, its defaults (the design's joint values
/// and geom frictions), the palm subtree and its actuators. The scene splices it in as it splices any hand file.
pub fn hand_mjcf(design: &Design) -> String {
    let mut x = String::from("<mujoco model=\"allegro_right\">\n");
    x.push_str("  <compiler angle=\"radian\" autolimits=\"true\"/>\n");
    x.push_str("  <default>\n");
    let _ = writeln!(
        x,
        "    <joint damping=\"{}\" armature=\"{}\" frictionloss=\"{}\"/>",
        fmt_num(design.joint_damping),
        fmt_num(design.armature),
        fmt_num(design.frictionloss)
    );
    let _ = writeln!(
        x,
        "    <default class=\"hand\"><geom friction=\"{} 0.005 0.0001\" rgba=\"0.2 0.2 0.2 1\"/></default>",
        fmt_num(design.link_friction)
    );
    let _ = writeln!(
        x,
        "    <default class=\"tip\"><geom friction=\"{} 0.005 0.0001\" rgba=\"0.9 0.9 0.9 1\"/></default>",
        fmt_num(design.tip_friction)
    );
    x.push_str("  </default>\n  <worldbody>\n");
    x.push_str(&hand_body_xml(design));
    x.push_str("  </worldbody>\n");
    x.push_str(&actuators_xml(design));
    x.push_str("</mujoco>\n");
    x
}

/// The 16 position actuators, each with the design's gains and the (expanded) joint range as control range.
pub fn actuators_xml(design: &Design) -> String {
    let mut x = String::from("  <actuator>\n");
    for slot in slots(design) {
        let (f, prefix) = (slot.source, slot.prefix);
        for (i, link) in FINGERS[f].iter().take(4).enumerate() {
            let own = ALLEGRO_JOINTS[f * 4 + i];
            let (lo, hi) = design.expanded_range(JointName::new(own), link.range.0, link.range.1);
            let _ = writeln!(
                x,
                "    <position name=\"{prefix}a{i}\" joint=\"{prefix}j{i}\" kp=\"{}\" kv=\"{}\" ctrlrange=\"{} {}\"/>",
                fmt_num(design.kp),
                fmt_num(design.kv),
                fmt_num(lo),
                fmt_num(hi)
            );
        }
    }
    x.push_str("  </actuator>\n");
    x
}
