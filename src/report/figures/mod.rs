//! The report's figures, one file per family, and what they share: plotters' errors as [`ReportError`], the
//! colour ramp and each hand's colour, axis ranges, tick labels, notes, legends and wrapped text. A figure
//! drawn from fewer points than it needs says so.

use crate::design::Param;
use crate::protocol::Objective;
use crate::report::{R, ReportError, TEXT};
use crate::store::Evaluation;
use plotters::coord::Shift;
use plotters::prelude::*;

mod convergence;
mod fingertips;
mod friction;
mod grid;
mod importance;
mod stage1;
mod stage3;
mod tip_damping;

pub use fingertips::{fingertips, fingertips_drawn};
pub use friction::{FrictionSeries, friction_objects, friction_objects_drawn, friction_series};
pub use grid::{GridCell, damping_friction, grid_heatmap, score_text};
pub use importance::{Stage2Importance, importance, importance_method, stage2_importance};
pub use tip_damping::{tip_damping, tip_damping_drawn};

pub(crate) use convergence::convergence;
pub(crate) use stage1::{STAGE1_HEAD, STAGE1_PANEL_H, stage1_columns, stage1_panels};
pub(crate) use stage3::{Cell, mean_std, stage3_cells, stage3_differences, stage3_figure};

const GREY_LINE: RGBColor = RGBColor(140, 140, 140);

/// A perceptually ordered colour ramp (dark blue → green → yellow, viridis's anchor colours), for heat maps.
fn ramp(t: f64) -> RGBColor {
    const ANCHORS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let x = t.clamp(0.0, 1.0) * (ANCHORS.len() - 1) as f64;
    let i = (x.floor() as usize).min(ANCHORS.len() - 2);
    let u = x - i as f64;
    let (a, b) = (ANCHORS[i], ANCHORS[i + 1]);
    let mix = |p: f64, q: f64| (p + u * (q - p)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A drawing error of any backend as a [`ReportError`].
pub(super) fn e<E: std::error::Error + Send + Sync>(err: DrawingAreaErrorKind<E>) -> ReportError {
    ReportError::Draw(format!("{err:?}"))
}

/// A chart on two `f64` axes, as the report's figures draw them.
type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A grey vertical reference line at `x` (stage 3's zero difference; a GP length-scale of the whole searched
/// range) across a chart of `rows` rows at y = 0 … rows − 1, whose y axis runs from −0.5 to rows − 0.5.
fn vertical_reference<'a, DB: DrawingBackend + 'a, CT: CoordTranslate<From = (f64, f64)>>(
    chart: &mut ChartContext<'a, DB, CT>,
    x: f64,
    rows: usize,
) -> R {
    chart
        .draw_series(LineSeries::new(
            [(x, -0.5), (x, rows as f64 - 0.5)],
            GREY_LINE.stroke_width(2),
        ))
        .map_err(e)?;
    Ok(())
}

/// Failed evaluations as red crosses at their parameter value `x`, on the bottom of the axis (`y`).
fn failed_marks<DB: DrawingBackend>(chart: &mut Chart<'_, DB>, xs: &[f64], y: f64) -> R {
    chart
        .draw_series(
            xs.iter()
                .map(|&x| Cross::new((x, y), 5, RED.stroke_width(2))),
        )
        .map_err(e)?;
    Ok(())
}

fn range_of(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    // A flat series still gets an axis a reader can label: at least 5 % of its magnitude either side, so ticks
    // differ in their first decimals rather than their fifth.
    let pad = ((hi - lo) * 0.08).max(0.05 * hi.abs().max(lo.abs()).max(1.0));
    (lo - pad, hi + pad)
}

/// A tick label: whole numbers without decimals (2, not 2.0; −40000, not −40000.0), others with at most four
/// significant decimals and no trailing zeros.
pub(crate) fn tick(v: &f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    if r == 0.0 {
        return "0".into();
    }
    if r.fract() == 0.0 {
        return format!("{r:.0}");
    }
    let s = format!("{r:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A tick label on an axis of counts: the whole numbers only.
pub(crate) fn count_tick(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-6 && *v >= 0.0 {
        format!("{v:.0}")
    } else {
        String::new()
    }
}

/// Parameter names are code identifiers, drawn in a monospaced face. (plotters rasterises each glyph from its
/// origin, which cuts off the descender of a sans-serif `j`: "joint_damping" read ",oint_damping".)
pub(crate) const NAME_FONT: &str = "monospace";

/// The colour of each hand wherever a figure shows it: the baseline grey, the co-design's best blue, the paper's
/// hand orange, the search's own best green. A colour follows the hand, not its role: when the race chose the
/// paper's hand, "best" is the paper's hand and is drawn orange (see [`Hands`]).
pub(crate) fn hand_colour(hand: &str) -> RGBColor {
    match hand {
        "best" => RGBColor(31, 119, 180),
        "paper" => RGBColor(230, 120, 20),
        "search" | "search-best" => RGBColor(44, 160, 44),
        _ => RGBColor(120, 120, 120),
    }
}

/// Which hand each stage-3 role is: whether the race chose the paper's published hand as the best.
#[derive(Debug, Clone, Copy, Default)]
pub struct Hands {
    pub best_is_paper: bool,
}

impl Hands {
    /// From the run's record of the race.
    pub fn of(record: &crate::run::RunRecord) -> Hands {
        Hands {
            best_is_paper: record.chosen_is_paper(),
        }
    }

    /// The colour of role `hand` (`best`, `baseline`, `paper`): the paper's orange for a best that is the
    /// paper's hand.
    pub fn colour(self, hand: &str) -> RGBColor {
        if hand == "best" && self.best_is_paper {
            hand_colour("paper")
        } else {
            hand_colour(hand)
        }
    }

    /// How a figure names role `hand`.
    pub fn label(self, hand: &str) -> String {
        match hand {
            "best" if self.best_is_paper => "best (= the paper's hand)".into(),
            "paper" => "the paper's hand".into(),
            h => format!("{h} hand"),
        }
    }
}

fn unit_label(p: Param) -> String {
    let u = p.info().unit;
    if u == "—" {
        p.name()
    } else {
        format!("{} ({u})", p.name())
    }
}

/// The number of (object, seed) pairs a stored evaluation ran, from its per-pair values.
pub(crate) fn pair_count(ev: &Evaluation) -> Option<usize> {
    ev.pair_values.as_ref().map(Vec::len)
}

/// What the rows' scores are (the run's objective), for titles and legends.
pub fn score_name(rows: &[Evaluation]) -> &'static str {
    objective_name(rows.first().map(|r| r.objective))
}

fn objective_name(objective: Option<Objective>) -> &'static str {
    match objective {
        Some(Objective::Rotation) => "mean rotation score (rad)",
        _ => "mean return",
    }
}

/// A note in red-brown at the top of an area, for figures drawn from too few points.
fn note<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str, y: i32) -> R {
    area.draw(&Text::new(
        text.to_string(),
        (12, y),
        ("sans-serif", TEXT)
            .into_font()
            .color(&RGBColor(150, 60, 0)),
    ))
    .map_err(e)
}

/// Splits `text` into lines of at most `width` characters at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// Draws a chart's legend (its series' labels) at `position`: `size`-point labels on a white box of opacity
/// `opacity` that lets the data behind it show faintly, with a black border. The paper's figures use 0.85; the
/// convergence figure, drawn before this was shared, 0.8 (kept so that its pixels did not change).
pub(super) fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    size: u32,
    opacity: f64,
) -> R {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(opacity))
        .border_style(BLACK)
        .label_font(("sans-serif", size.max(TEXT)))
        .draw()
        .map_err(e)
}
