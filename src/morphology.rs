//! The hand's shape as a design: which shapes can exist.
//!
//! The morphology families themselves are design parameters ([`crate::design::Param::is_morphology`]); the
//! generator applies them ([`crate::allegro::scaled_links`]) and refuses a finger base off the palm before
//! compiling ([`crate::allegro::impossible`]). What needs the compiled hand is here: a shape whose links
//! intersect at rest, or whose fingers cannot reach the object, is no hand to rotate with. Either makes
//! the design fail with the reason, as a scene that does not settle does, and the search goes on.

use crate::scene::{ObjectSpec, SceneIds, home_posture, tip_gap};
use crate::sim::{Model, ObjKind, Sim};

/// Two hand links interpenetrating by more than this at the open posture (m) make the shape impossible. Contact
/// softness lets touching links overlap by a fraction of a millimetre.
pub const MAX_LINK_OVERLAP: f64 = 0.002;

/// A fingertip within this distance of the object's surface at the home grasp (m) reaches it.
pub const REACH: f64 = 0.01;

/// The fewest fingertips that must reach the object at the home grasp: two, to hold it between them.
pub const MIN_REACHING: usize = 2;

/// Why the hand of a compiled scene cannot rotate the object, if it cannot: links that intersect at the open
/// posture (through the hand–hand contact pairs), or fewer than [`MIN_REACHING`] fingertips within [`REACH`] of
/// the object resting on the palm centre.
pub fn check_home(model: &Model, ids: &SceneIds, object: &ObjectSpec) -> Result<(), String> {
    let mut sim = Sim::new(model);
    let q = ids.object_qpos;
    let h = object.shape.half_height();
    let place = |sim: &mut Sim, posture: &[f64]| {
        for (&q, &v) in ids.hand_qpos.iter().zip(posture) {
            sim.qpos_mut()[q] = v;
        }
        sim.qpos_mut()[q..q + 7].copy_from_slice(&[0.0, 0.0, h, 1.0, 0.0, 0.0, 0.0]);
        sim.forward();
    };
    // At the open posture: the home grasp closes each finger onto the object alone, so long fingertips may
    // cross there and be pushed apart by the first steps, as the paper's hand's are.
    place(&mut sim, &ids.open);
    let floor = model.find(ObjKind::Geom, "floor");
    let not_hand = |g: usize| g == ids.object_geom || Some(g) == floor;
    let deepest = sim
        .contacts()
        .filter(|c| !not_hand(c.geom1) && !not_hand(c.geom2))
        .min_by(|a, b| a.dist.total_cmp(&b.dist));
    if let Some(c) = deepest
        && -c.dist > MAX_LINK_OVERLAP
    {
        let name = |g: usize| {
            model
                .name(ObjKind::Geom, g)
                .unwrap_or_else(|| format!("geom {g}"))
        };
        return Err(format!(
            "its links {} and {} intersect by {:.1} mm at the open posture",
            name(c.geom1),
            name(c.geom2),
            -1e3 * c.dist
        ));
    }
    place(&mut sim, &home_posture(model, ids, object));
    let gaps: Vec<f64> = (0..ids.tip_sites.len())
        .map(|f| tip_gap(&sim, ids, object.shape, f, ids.tip_radius[f]))
        .collect();
    if gaps.iter().filter(|&&g| g <= REACH).count() < MIN_REACHING {
        let mm: Vec<String> = gaps.iter().map(|g| format!("{:.0}", 1e3 * g)).collect();
        return Err(format!(
            "it cannot reach the {}: at the home grasp fewer than {MIN_REACHING} fingertips come within {:.0} mm of it (their gaps: {} mm)",
            object.name,
            1e3 * REACH,
            mm.join(", ")
        ));
    }
    Ok(())
}
