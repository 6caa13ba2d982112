//! The report of a run: figures (PNG and SVG) and `summary.md`, made from the run alone, as
//! [`RunRecord`](crate::run::RunRecord) reads it from its store. This module
//! writes them and says which figures a run cannot fill; the figures are drawn in [`figures`], `summary.md`'s
//! text is made in `summary`, and `index.html` in [`html`].

pub mod figures;
pub mod html;
pub mod media;
mod summary;

pub use figures::Hands;
pub use summary::{STAGE3_COLUMNS, bounds, conclusion, stage3_row};

use crate::protocol::SearchId;
use crate::run::{self, RunRecord};
use figures::{
    STAGE1_HEAD, STAGE1_PANEL_H, convergence, e, stage1_columns, stage1_panels, stage3_cells,
    stage3_differences, stage3_figure,
};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use summary::{controller_summary, importance_summary, stage3_summary, summary};

type R = Result<(), ReportError>;

/// Why the report, or a part of it, could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{0}")]
    Store(#[from] crate::store::StoreError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    #[error("{0}")]
    Toml(#[from] toml::de::Error),
    /// The run cannot be read back.
    #[error(transparent)]
    Record(#[from] crate::run::RecordError),
    #[error(transparent)]
    Object(#[from] crate::scene::ObjectError),
    /// The episode could not be rendered.
    #[error(transparent)]
    Render(#[from] crate::render::RenderFailure),
    /// The run's hand file cannot be used.
    #[error(transparent)]
    Hand(#[from] crate::hands::HandError),
    /// The run's hand record cannot be read.
    #[error(transparent)]
    RunHand(#[from] crate::run::hand_file::RunHandError),
    /// The run has not chosen a hand yet (it stopped before the race), so there is no best hand to render.
    #[error("{0}: the run has not chosen a hand yet (it stopped before the race)")]
    NotChosen(String),
    /// A figure could not be drawn: plotters' error, generic over its backend, as its debug text.
    #[error("{0}")]
    Draw(String),
}

/// Draws a figure to `report/NAME.png` and `report/NAME.svg`.
fn both(
    dir: &Path,
    name: &str,
    size: (u32, u32),
    draw: &dyn Fn(DrawingArea<BitMapBackend, Shift>) -> R,
    draw_svg: &dyn Fn(DrawingArea<SVGBackend, Shift>) -> R,
) -> R {
    let png = dir.join(format!("{name}.png"));
    let svg = dir.join(format!("{name}.svg"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        draw(root.clone())?;
        root.present().map_err(e)?;
    }
    let root = SVGBackend::new(&svg, size).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    draw_svg(root.clone())?;
    root.present().map_err(e)
}

macro_rules! figure {
    ($dir:expr, $name:expr, $size:expr, $f:expr) => {
        both($dir, $name, $size, &|a| $f(a), &|a| $f(a))
    };
}

/// Figures are drawn for print, at a stated width: one column of a page (3.5 in) or two (7 in), at 144 px per
/// inch, i.e. 2 px per typographic point. Every text is at least 7 pt at that width: 14 px. (plotters draws a
/// font of size s at an em of s / 1.24 px, in the PNG and in the SVG's `font-size`, so the sizes below are
/// 1.24 × the em they give.)
pub const PX_PER_INCH: u32 = 144;

/// One column: 3.5 in.
pub const ONE_COLUMN: u32 = 504;

/// Two columns: 7 in.
pub const TWO_COLUMNS: u32 = 1008;

/// The smallest text of any figure (tick labels, legends, notes): an em of 14.5 px, 7.3 pt at the print width.
pub const TEXT: u32 = 18;

/// Panel headings: 8.1 pt.
pub const LABEL: u32 = 20;

/// Figure titles: 8.9 pt.
pub const TITLE: u32 = 22;

/// Each figure's print width, px ([`ONE_COLUMN`] or [`TWO_COLUMNS`]), as `index.html` and the docs state it.
pub const PRINT_WIDTH: [(&str, u32); 9] = [
    ("stage1", TWO_COLUMNS),
    ("convergence", ONE_COLUMN),
    ("damping_friction", TWO_COLUMNS),
    ("tip_damping", TWO_COLUMNS),
    ("fingertips", TWO_COLUMNS),
    ("importance", TWO_COLUMNS),
    ("friction_objects", TWO_COLUMNS),
    ("stage3", TWO_COLUMNS),
    ("stage3_hands", TWO_COLUMNS),
];

/// The print width of figure `name` in inches.
pub fn print_inches(name: &str) -> f64 {
    let px = PRINT_WIDTH
        .iter()
        .find(|(n, _)| *n == name)
        .map_or(TWO_COLUMNS, |(_, w)| *w);
    px as f64 / PX_PER_INCH as f64
}

/// The importance figure's height (px): its stage-1 panel keeps about 20 px a bar when stage 1 screened more
/// than eight parameters (the morphology preset screens twenty), and 860 px otherwise.
fn importance_height(stage1_params: usize) -> u32 {
    860 + 36 * stage1_params.saturating_sub(8) as u32
}

/// Writes every figure and `summary.md` into `dir/report/`.
pub fn write(record: &RunRecord) -> Result<(), ReportError> {
    let (store, cfg) = (record.rows(), record.config());
    let out = record.dir().join("report");
    std::fs::create_dir_all(&out)?;
    let results = record.stage1();
    let cols = stage1_columns(results.len());
    let rows_n = (results.len().max(1) as u32).div_ceil(cols as u32);
    let stage1_size = (TWO_COLUMNS, STAGE1_HEAD + STAGE1_PANEL_H * rows_n);
    figure!(&out, "stage1", stage1_size, |a| {
        stage1_panels(a, store, results, cfg.delta)
    })?;
    let rows2 = store.search(SearchId::Stage2);
    let base2 = store.get(SearchId::Stage2Baseline, 0).and_then(|r| r.score);
    let active: Vec<String> = results
        .iter()
        .filter(|r| r.active)
        .map(|r| r.param.clone())
        .collect();
    let searched_params: Vec<String> = store
        .dimensions(SearchId::Stage2)
        .params()
        .into_iter()
        .flatten()
        .map(|p| p.name())
        .collect();
    let searched = match (searched_params.is_empty(), active.is_empty()) {
        (false, true) => format!(
            "{} (none active: the two most improved)",
            searched_params.join(", ")
        ),
        (false, false) => searched_params.join(", "),
        (true, _) => active.join(", "),
    };
    let omitted = left_out(record);
    let skip = |name: &str| -> bool {
        let out_of_it = omitted.iter().any(|(n, _)| *n == name);
        if out_of_it {
            // A figure a previous report drew from data this one lacks would be stale: remove it.
            for ext in ["png", "svg"] {
                let _ = std::fs::remove_file(out.join(format!("{name}.{ext}")));
            }
        }
        out_of_it
    };
    if !skip("convergence") {
        figure!(&out, "convergence", (ONE_COLUMN, 520), |a| convergence(
            a, rows2, base2, &searched
        ))?;
    }
    let grid = store.search(SearchId::Grid);
    if !skip("damping_friction") {
        figure!(&out, "damping_friction", (TWO_COLUMNS, 720), |a| {
            figures::damping_friction(a, grid)
        })?;
    }
    let hands = Hands::of(record);
    if !skip("tip_damping") {
        figure!(&out, "tip_damping", (TWO_COLUMNS, 620), |a| {
            figures::tip_damping(a, store, hands)
        })?;
    }
    if !skip("fingertips") {
        figure!(&out, "fingertips", (TWO_COLUMNS, 720), |a| {
            figures::fingertips(a, store)
        })?;
    }
    let imp = figures::stage2_importance(store);
    figure!(
        &out,
        "importance",
        (TWO_COLUMNS, importance_height(results.len())),
        |a| { figures::importance(a, &imp, results) }
    )?;
    if !skip("friction_objects") {
        figure!(&out, "friction_objects", (TWO_COLUMNS, 720), |a| {
            figures::friction_objects(a, store)
        })?;
    }
    let cells = stage3_cells(store);
    let tests = record.stage3();
    if !skip("stage3") {
        figure!(
            &out,
            "stage3",
            (
                TWO_COLUMNS,
                88 + 2 * (70 + 80 * (tests.len() as u32 / 2).max(1))
            ),
            |a| { stage3_differences(a, tests, hands) }
        )?;
    }
    if !skip("stage3_hands") {
        figure!(&out, "stage3_hands", (TWO_COLUMNS, 520), |a| stage3_figure(
            a, &cells, hands
        ))?;
    }
    let mut text = summary(record, &cells, &omitted)?;
    text.push_str(&importance_summary(&imp));
    text.push_str(&stage3_summary(cfg, tests, record.stage3_missing()));
    text.push_str(&controller_summary(&run::controller_comparisons(store)));
    std::fs::write(out.join("summary.md"), text)?;
    html::write(record)
}

/// The figures a run's rows cannot fill, each with the reason (said in `summary.md` and on the page instead
/// of drawing an empty figure).
pub fn left_out(record: &RunRecord) -> Vec<(&'static str, String)> {
    let store = record.rows();
    let mut out = Vec::new();
    if store.search(SearchId::Stage2).is_empty() {
        out.push(("convergence", "stage 2 has not run".to_string()));
    }
    if store.search(SearchId::Grid).is_empty() {
        out.push((
            "damping_friction",
            "no joint damping × fingertip friction grid in this run (`grid.points` is 0)"
                .to_string(),
        ));
    }
    if !figures::tip_damping_drawn(store) {
        out.push((
            "tip_damping",
            "no design in this run moved the fingertip length or the contact time constant"
                .to_string(),
        ));
    }
    if !figures::fingertips_drawn(store) {
        out.push((
            "fingertips",
            "no single finger's length was swept in this run (`fingertips.values` is empty and stage 1 searched no `tip_length_scale.<finger>`)".to_string(),
        ));
    }
    if !figures::friction_objects_drawn(store) {
        out.push((
            "friction_objects",
            "stage 1 did not sweep `tip_friction` in this run".to_string(),
        ));
    }
    if record.stage3().is_empty() {
        out.push(("stage3", "stage 3 has no finished pair yet".to_string()));
    }
    if stage3_cells(store).is_empty() {
        out.push((
            "stage3_hands",
            "stage 3 has no finished episode yet".to_string(),
        ));
    }
    out
}
