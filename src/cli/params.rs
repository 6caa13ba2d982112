//! `dexco params`: print the design space: each parameter's range, unit and baseline.

use super::Failure;
use crate::design::{Design, Param};

/// Runs `dexco params`: the table, then (on a hand given with `--hand`) each family that cannot apply to it.
pub fn run(hand: &super::HandArgs) -> Result<(), Failure> {
    let hand = hand.load()?;
    print!("{}", params_table());
    let mut seen = Vec::new();
    for p in Param::all() {
        if let Some(why) = hand.why_not(p)
            && !seen.contains(&why)
        {
            seen.push(why);
            println!(
                "\nnot applicable to hand {}: {} ({why})",
                hand.name,
                family(p)
            );
        }
    }
    Ok(())
}

/// A parameter's family name (`tip_length_scale` for all its per-finger entries).
fn family(p: Param) -> String {
    let name = p.name();
    name.split('.').next().unwrap_or(&name).to_string()
}

/// The design-space table as Markdown.
pub fn params_table() -> String {
    let base = Design::baseline();
    let mut out =
        String::from("| name | range | unit | baseline | applied to |\n|---|---|---|---|---|\n");
    for p in Param::all() {
        let i = p.info();
        out.push_str(&format!(
            "| {} | {} – {} | {} | {} | {} |\n",
            p.name(),
            i.lo,
            i.hi,
            i.unit,
            base.get(p),
            i.applied_to
        ));
    }
    out
}
