//! `dexco params`: print the design space: each parameter's range, unit and baseline.

use super::Failure;
use crate::design::Param;

/// Runs `dexco params`: the table, then (on a hand given with `--hand`) each family that cannot apply to it.
pub fn run(hand: &super::HandArgs) -> Result<(), Failure> {
    let hand = hand.load()?;
    print!("{}", params_table(&hand));
    print!("{}", morphology_table(&hand));
    // Each reason once, with every family it stops.
    let mut reasons: Vec<(&str, Vec<String>)> = Vec::new();
    for p in hand
        .space
        .params()
        .into_iter()
        .chain(hand.space.morphology_params())
    {
        if let Some(why) = hand.why_not(p) {
            let at = match reasons.iter().position(|(w, _)| *w == why) {
                Some(at) => at,
                None => {
                    reasons.push((why, Vec::new()));
                    reasons.len() - 1
                }
            };
            if !reasons[at].1.contains(&family(p)) {
                reasons[at].1.push(family(p));
            }
        }
    }
    for (why, families) in reasons {
        println!(
            "\nnot applicable to hand {}: {} ({why})",
            hand.name,
            families.join(", ")
        );
    }
    if !hand.own_values.is_empty() {
        print!("{}", own_values_text(&hand));
    }
    Ok(())
}

/// A hand file's own values beside dexco's baseline, and as a design file that keeps them: the baseline design
/// replaces them in every scene, so a study of the hand as it is starts from these.
fn own_values_text(hand: &crate::hands::HandSpec) -> String {
    let base = hand.baseline();
    let mut lines = format!(
        "\nhand {}'s own values (the baseline design replaces them; the middle of the range where they vary):\n",
        hand.name
    );
    let mut design = String::new();
    for &(p, lo, hi) in &hand.own_values {
        let spread = if lo == hi {
            String::new()
        } else {
            format!(" (varies {lo} – {hi})")
        };
        lines.push_str(&format!(
            "  {}: {}{spread}, baseline {}\n",
            p.name(),
            crate::allegro::fmt_num((lo + hi) / 2.0),
            crate::allegro::fmt_num(base.get(p))
        ));
        let info = p.info();
        let v = ((lo + hi) / 2.0).clamp(info.lo, info.hi);
        design.push_str(&format!("{} = {}\n", p.name(), crate::allegro::fmt_num(v)));
    }
    format!("{lines}as a design file (--design FILE, or codesign --start FILE):\n{design}")
}

/// A parameter's family name (`tip_length_scale` for all its per-finger entries).
fn family(p: Param) -> String {
    let name = p.name();
    name.split('.').next().unwrap_or(&name).to_string()
}

/// The morphology families of a hand as Markdown: the hand's shape, searched when a configuration names them (the
/// `morphology` preset does), each at its neutral value on the hand as it is.
pub fn morphology_table(hand: &crate::hands::HandSpec) -> String {
    let rows = hand
        .space
        .morphology_params()
        .into_iter()
        .map(|p| (p, p.morphology_neutral().unwrap_or_default()));
    format!(
        "\nmorphology (the hand's shape; at the neutral value the hand is as it is):\n\n{}",
        table("neutral", rows)
    )
}

/// The design-space table of a hand as Markdown: its families, per joint and per finger its own.
pub fn params_table(hand: &crate::hands::HandSpec) -> String {
    let base = hand.baseline();
    table(
        "baseline",
        base.params().into_iter().map(|p| (p, base.get(p))),
    )
}

/// Parameters with a value each (`value`: what the column calls it) as a Markdown table.
fn table(value: &str, rows: impl Iterator<Item = (Param, f64)>) -> String {
    let mut out =
        format!("| name | range | unit | {value} | applied to |\n|---|---|---|---|---|\n");
    for (p, v) in rows {
        let i = p.info();
        out.push_str(&format!(
            "| {} | {} – {} | {} | {} | {} |\n",
            p.name(),
            i.lo,
            i.hi,
            i.unit,
            v,
            i.applied_to
        ));
    }
    out
}
