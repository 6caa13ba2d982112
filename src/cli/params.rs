//! `dexco params`: print the design space: each parameter's range, unit and baseline.

use super::Failure;
use crate::design::{Design, Param};

/// Runs `dexco params`.
pub fn run() -> Result<(), Failure> {
    print!("{}", params_table());
    Ok(())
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
