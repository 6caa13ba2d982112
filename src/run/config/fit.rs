//! A config fitted to the hand it runs on: a preset names the built-in hand's joints, fingers and shape.

use super::CodesignConfig;
use crate::design::Param;

impl CodesignConfig {
    /// Fits stage 1's parameters to the hand: a per-joint or per-finger parameter of a joint or finger the hand does
    /// not have (a preset names the built-in hand's) gives way to the same family on each of the hand's own, and on a
    /// hand whose fingertips cannot be lengthened the fingertip-length parameters and the sweep are left out, as are
    /// the morphology families on a hand whose shape they cannot edit. Returns a line for each such change.
    pub fn fit_to_hand(&mut self, hand: &crate::hands::HandSpec) -> Vec<String> {
        let cfg = self;
        let mut notes = Vec::new();
        let base = hand.baseline();
        let foreign: Vec<Param> = cfg
            .stage1
            .params
            .iter()
            .copied()
            .filter(|p| !base.has(*p))
            .collect();
        if !foreign.is_empty() {
            cfg.stage1.params.retain(|p| base.has(*p));
            let families = |p: &Param| match p {
                Param::RangeExpand(_) => 0,
                _ => 1,
            };
            for p in base.params() {
                let wanted = matches!(p, Param::RangeExpand(_) | Param::TipLengthScale(_))
                    && foreign.iter().any(|f| families(f) == families(&p))
                    && !cfg.stage1.params.contains(&p);
                if wanted {
                    cfg.stage1.params.push(p);
                }
            }
            notes.push(format!(
                "hand {}: stage 1 searches its own joints and fingers ({} parameters in place of {})",
                hand.name,
                cfg.stage1
                    .params
                    .iter()
                    .filter(|p| matches!(p, Param::RangeExpand(_) | Param::TipLengthScale(_)))
                    .count(),
                foreign.len()
            ));
        }
        // Stage 2's always-searched parameters the hand has and can take; the fingertip length's family rule
        // below applies to them too.
        cfg.stage2
            .params
            .retain(|p| base.has(*p) && (!p.is_morphology() || hand.applies(*p)));
        let shape: Vec<Param> = cfg
            .stage1
            .params
            .iter()
            .copied()
            .filter(|p| p.is_morphology() && !hand.applies(*p))
            .collect();
        if let Some(why) = shape.first().and_then(|p| hand.why_not(*p)) {
            cfg.stage1.params.retain(|p| !shape.contains(p));
            notes.push(format!(
                "hand {}: no search of its shape ({} morphology parameters left out: {why})",
                hand.name,
                shape.len()
            ));
        }
        if let Some(why) = &hand.no_tip_length {
            let before = cfg.stage1.params.len() + cfg.fingertips.values.len();
            cfg.stage1
                .params
                .retain(|p| !matches!(p, Param::TipLengthScaleAll | Param::TipLengthScale(_)));
            cfg.stage2
                .params
                .retain(|p| !matches!(p, Param::TipLengthScaleAll | Param::TipLengthScale(_)));
            cfg.fingertips.values.clear();
            if cfg.stage1.params.len() + cfg.fingertips.values.len() != before {
                notes.push(format!(
                    "hand {}: no fingertip-length search ({why})",
                    hand.name
                ));
            }
        }
        notes
    }
}
