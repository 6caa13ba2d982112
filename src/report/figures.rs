//! The paper's figures of a run, from the store alone: Fig. 1 (damping × friction), Fig. 2 (fingertip length ×
//! contact time constant), Fig. 4 (per-finger length sweeps), parameter importance, the friction study per
//! object and shape, and stage 3's paired differences. A figure drawn from fewer points than it needs says so.

use super::ReportError;
use super::{LABEL, R, TEXT, TITLE, e, ramp};
use crate::design::{FingerName, Param};
use crate::protocol::{Objective, SearchId, Stage1Of};
use crate::run::{self, ParamResult};
use crate::scene::{ObjectSpec, Shape};
use crate::sensitivity::{HALF_SAMPLE_REFITS, SurrogateImportance, surrogate_importance};
use crate::store::{EvalStatus, Evaluation, Store};
use plotters::coord::Shift;
use plotters::prelude::*;

const FAILED: RGBColor = RGBColor(190, 190, 190);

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

/// A score with as many decimals as a spread of `span` needs to tell values apart (a return of 1000s: none;
/// a rotation of a fraction of a radian: two or three).
pub fn score_text(v: f64, span: f64) -> String {
    let digits = if span > 0.0 && span.is_finite() {
        (2.0 - span.log10().floor()).clamp(0.0, 4.0) as usize
    } else {
        2
    };
    format!("{v:.digits$}")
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

/// One cell of a grid heat map: the two grid values and the score (None: failed or diverged).
pub struct GridCell {
    pub x: f64,
    pub y: f64,
    pub score: Option<f64>,
}

/// A heat map on a grid: one tick per grid value, the colour ramp spanning the data's range, each cell labelled
/// with its score (white on dark cells, black on light ones), failed cells grey and marked.
pub fn grid_heatmap<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    (xlabel, ylabel): (&str, &str),
    score: &str,
    cells: &[GridCell],
) -> R {
    let mut xs: Vec<f64> = cells.iter().map(|c| c.x).collect();
    let mut ys: Vec<f64> = cells.iter().map(|c| c.y).collect();
    let dedup = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    };
    dedup(&mut xs);
    dedup(&mut ys);
    let idx = |v: &[f64], x: f64| v.iter().position(|a| (a - x).abs() < 1e-9).unwrap_or(0);
    let (plot, legend) = root.split_horizontally(root.dim_in_pixel().0.saturating_sub(150));
    let scores: Vec<f64> = cells.iter().filter_map(|c| c.score).collect();
    let lo = scores.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let (nx, ny) = (xs.len().max(1), ys.len().max(1));
    let mut chart = ChartBuilder::on(&plot)
        .margin(15)
        .caption(title, ("sans-serif", TITLE))
        .x_label_area_size(56)
        .y_label_area_size(84)
        .build_cartesian_2d(0f64..nx as f64, 0f64..ny as f64)
        .map_err(e)?;
    let fmt = |v: f64| {
        if v == 0.0 {
            "0".to_string()
        } else if v.abs() >= 10.0 {
            format!("{v:.1}")
        } else if v.abs() >= 0.1 {
            format!("{v:.3}")
        } else {
            format!("{v:.4}")
        }
    };
    let (xs2, ys2) = (xs.clone(), ys.clone());
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nx * 2 + 1)
        .y_labels(ny * 2 + 1)
        // Ticks at cell centres only, labelled with the grid value there.
        .x_label_formatter(&|x| {
            let i = x - 0.5;
            if (i - i.round()).abs() < 1e-6 && i >= -1e-6 {
                xs2.get(i.round() as usize)
                    .map(|v| fmt(*v))
                    .unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|y| {
            let i = y - 0.5;
            if (i - i.round()).abs() < 1e-6 && i >= -1e-6 {
                ys2.get(i.round() as usize)
                    .map(|v| fmt(*v))
                    .unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_desc(xlabel)
        .y_desc(ylabel)
        .label_style(("sans-serif", TEXT))
        .axis_desc_style((super::NAME_FONT, TEXT))
        .draw()
        .map_err(e)?;
    let cell_px =
        (plot.dim_in_pixel().0 as f64 / nx as f64).min(plot.dim_in_pixel().1 as f64 / ny as f64);
    let font = (cell_px / 5.0).clamp(TEXT as f64, 22.0) as u32;
    for c in cells {
        let (i, j) = (idx(&xs, c.x) as f64, idx(&ys, c.y) as f64);
        let t = c.score.map(|s| (s - lo) / span);
        let fill = t.map(ramp).unwrap_or(FAILED);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(i, j), (i + 1.0, j + 1.0)],
                fill.filled(),
            )))
            .map_err(e)?;
        let (label, colour) = match (c.score, t) {
            (Some(s), Some(t)) => (score_text(s, hi - lo), if t < 0.6 { WHITE } else { BLACK }),
            _ => ("× failed".to_string(), BLACK),
        };
        chart
            .draw_series(std::iter::once(Text::new(
                label,
                (i + 0.5, j + 0.5),
                ("sans-serif", font).into_font().color(&colour).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                ),
            )))
            .map_err(e)?;
    }
    let failed = cells.iter().filter(|c| c.score.is_none()).count();
    colour_bar(&legend, (lo, hi), score, !scores.is_empty(), failed)
}

/// A vertical colour bar spanning exactly the data's range `lo..hi`, titled with what the colour is, with a grey
/// swatch counting the failed designs when there are any.
fn colour_bar<DB: DrawingBackend>(
    legend: &DrawingArea<DB, Shift>,
    (lo, hi): (f64, f64),
    score: &str,
    any: bool,
    failed: usize,
) -> R {
    let h = legend.dim_in_pixel().1 as i32;
    let (top, bottom) = (60, h - 80);
    for k in 0..100 {
        let t = k as f64 / 99.0;
        let y0 = top + ((1.0 - t) * (bottom - top) as f64) as i32;
        legend
            .draw(&Rectangle::new(
                [(20, y0), (45, y0 + (bottom - top) / 99 + 1)],
                ramp(t).filled(),
            ))
            .map_err(e)?;
    }
    let small = ("sans-serif", TEXT);
    if any {
        for k in 0..=4 {
            let t = k as f64 / 4.0;
            let v = lo + t * (hi - lo);
            let y = top + ((1.0 - t) * (bottom - top) as f64) as i32;
            legend
                .draw(&PathElement::new([(45, y), (50, y)], BLACK))
                .map_err(e)?;
            legend
                .draw(&Text::new(score_text(v, hi - lo), (53, y - 8), small))
                .map_err(e)?;
        }
    }
    // The bar's title, on two lines when long: "rotation score (rad)".
    let name = score.trim_start_matches("mean ").to_string();
    let (first, second) = match name.find(" (") {
        Some(i) => (name[..i].to_string(), name[i + 1..].to_string()),
        None => (name, String::new()),
    };
    legend.draw(&Text::new(first, (5, 14), small)).map_err(e)?;
    legend.draw(&Text::new(second, (5, 36), small)).map_err(e)?;
    if failed > 0 {
        legend
            .draw(&Rectangle::new(
                [(20, bottom + 20), (45, bottom + 40)],
                FAILED.filled(),
            ))
            .map_err(e)?;
        legend
            .draw(&Text::new(
                format!("failed ({failed})"),
                (50, bottom + 24),
                small,
            ))
            .map_err(e)?;
    }
    Ok(())
}

/// Fig. 1: the damping × friction grid.
pub fn damping_friction<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    rows: &[Evaluation],
) -> R {
    let cells: Vec<GridCell> = rows
        .iter()
        .filter(|r| r.status != EvalStatus::Pending)
        .map(|r| {
            let d = &r.design;
            GridCell {
                x: d.joint_damping,
                y: d.tip_friction,
                score: r.score,
            }
        })
        .collect();
    let score = score_name(rows);
    let pairs = rows.iter().find_map(super::pair_count).unwrap_or(0);
    grid_heatmap(
        root,
        &format!("Fig. 1: damping × fingertip friction, MPPI, each cell the mean of {pairs} pairs"),
        ("joint_damping (N·m·s/rad)", "tip_friction"),
        score,
        &cells,
    )
}

/// A design on two parameters: x, y, its score (None: failed) and whether stage 2 proposed it (otherwise a
/// stage-1 sweep of one of the two).
type ScatterPoint = (f64, f64, Option<f64>, bool);

/// A scatter of designs on two parameters, coloured by score on a colour bar; stage-2 designs as circles,
/// stage-1 sweeps as triangles, failed ones marked ×.
fn scatter_by_score<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    (px, py): (Param, Param),
    score: &str,
    points: &[ScatterPoint],
) -> R {
    let (xi, yi) = (px.info(), py.info());
    let scores: Vec<f64> = points.iter().filter_map(|p| p.2).collect();
    let lo = scores.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let (plot, bar) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(150));
    let mut chart = ChartBuilder::on(&plot)
        .margin(15)
        .caption(title, ("sans-serif", TITLE))
        .x_label_area_size(52)
        .y_label_area_size(80)
        .build_cartesian_2d(xi.lo..xi.hi, yi.lo..yi.hi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(super::unit_label(px))
        .y_desc(super::unit_label(py))
        .x_label_formatter(&super::tick)
        .y_label_formatter(&super::tick)
        .light_line_style(WHITE.mix(0.0))
        .label_style(("sans-serif", TEXT))
        .axis_desc_style((super::NAME_FONT, TEXT))
        .draw()
        .map_err(e)?;
    let colour = |s: f64| ramp((s - lo) / span);
    chart
        .draw_series(
            points
                .iter()
                .filter(|p| p.3)
                .filter_map(|&(x, y, s, _)| s.map(|s| Circle::new((x, y), 8, colour(s).filled()))),
        )
        .map_err(e)?
        .label("stage 2 (the other searched parameters vary too)")
        .legend(|(x, y)| Circle::new((x, y), 6, ramp(0.5).filled()));
    chart
        .draw_series(points.iter().filter(|p| !p.3).filter_map(|&(x, y, s, _)| {
            s.map(|s| TriangleMarker::new((x, y), 9, colour(s).filled()))
        }))
        .map_err(e)?
        .label("stage 1 (one parameter swept, the other at the baseline)")
        .legend(|(x, y)| TriangleMarker::new((x, y), 7, ramp(0.5).filled()));
    chart
        .draw_series(
            points
                .iter()
                .filter(|p| p.2.is_none())
                .map(|&(x, y, _, _)| Cross::new((x, y), 7, BLACK.stroke_width(2))),
        )
        .map_err(e)?;
    let paper = super::hand_colour("paper");
    chart
        .draw_series(std::iter::once(
            EmptyElement::at(PAPER_HAND)
                + Polygon::new(star_points(12), paper.filled())
                + PathElement::new(star_outline(12), BLACK),
        ))
        .map_err(e)?
        .label("the paper's hand (2.1×, 0.075 s; not a search point)")
        .legend(move |(x, y)| {
            EmptyElement::at((x, y))
                + Polygon::new(star_points(8), paper.filled())
                + PathElement::new(star_outline(8), BLACK)
        });
    legend(&mut chart, SeriesLabelPosition::UpperRight, TEXT, 0.85)?;
    let failed = points.iter().filter(|p| p.2.is_none()).count();
    colour_bar(&bar, (lo, hi), score, !scores.is_empty(), failed)
}

/// The paper's hand on Fig. 2's axes: fingertips 2.1× their length, contact time constant 0.075 s.
const PAPER_HAND: (f64, f64) = (2.1, 0.075);

/// A five-pointed star's corners around the origin, `r` px to its points (pixel offsets for a marker).
fn star_points(r: i32) -> Vec<(i32, i32)> {
    (0..10)
        .map(|k| {
            let a = std::f64::consts::PI * (k as f64 / 5.0 - 0.5);
            let rr = if k % 2 == 0 {
                r as f64
            } else {
                0.42 * r as f64
            };
            ((rr * a.cos()).round() as i32, (rr * a.sin()).round() as i32)
        })
        .collect()
}

/// The star's outline, closed.
fn star_outline(r: i32) -> Vec<(i32, i32)> {
    let mut p = star_points(r);
    p.push(p[0]);
    p
}

/// Fig. 2: fingertip length scale × contact time constant, from every stored design that varies them (stage 2,
/// and the stage-1 sweeps of each, the other at baseline). It draws what varied: the two-parameter scatter when
/// stage 2 moved both; otherwise the score against each parameter that moved (a plane with designs on two lines
/// only reads as one-dimensional). The paper's hand (2.1×, 0.075 s) is marked either way.
pub fn tip_damping<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    store: &Store,
    hands: super::Hands,
) -> R {
    let (px, py) = (Param::TipLengthScaleAll, Param::TipSolrefTimeconst);
    let points = tip_damping_points(store)?;
    let n2 = points.iter().filter(|p| p.3).count();
    let objective = store.search(SearchId::Stage2)?.first().map(|r| r.objective);
    let (body, foot) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(44));
    let moved = |f: &dyn Fn(&ScatterPoint) -> bool, stage2: bool| {
        points.iter().filter(|p| p.3 == stage2 || !stage2).any(f)
    };
    let off_x = |p: &ScatterPoint| (p.0 - 1.0).abs() > 1e-9;
    let off_y = |p: &ScatterPoint| (p.1 - 0.02).abs() > 1e-9;
    let (varied_x, varied_y) = (moved(&off_x, false), moved(&off_y, false));
    let joint = moved(&off_x, true) && moved(&off_y, true);
    if joint {
        scatter_by_score(
            &body,
            "Fig. 2: fingertip length scale × fingertip contact time constant",
            (px, py),
            objective_name(objective),
            &points,
        )?;
    } else {
        let (head, panels) = body.split_vertically(92);
        head.draw(&Text::new(
            "Fig. 2: fingertip length scale, fingertip contact time constant",
            (10, 6),
            ("sans-serif", TITLE),
        ))
        .map_err(e)?;
        head.draw(&Text::new(
            "Stage 2 did not move both together: each parameter that varied, against the score",
            (10, 34),
            ("sans-serif", TEXT),
        ))
        .map_err(e)?;
        // One key for both panels, above them, so that no legend covers a point.
        let (paper, blue, purple) = (
            hands.colour("paper"),
            RGBColor(31, 119, 180),
            RGBColor(148, 103, 189),
        );
        let y = 74;
        head.draw(&PathElement::new([(12, y), (20, y)], paper.stroke_width(2)))
            .map_err(e)?;
        head.draw(&PathElement::new([(24, y), (32, y)], paper.stroke_width(2)))
            .map_err(e)?;
        head.draw(&PathElement::new(
            [(290, y), (318, y)],
            super::GREY_LINE.stroke_width(2),
        ))
        .map_err(e)?;
        head.draw(&Circle::new((600, y), 5, blue.filled()))
            .map_err(e)?;
        head.draw(&TriangleMarker::new((700, y), 7, purple.filled()))
            .map_err(e)?;
        for (x, text) in [
            (40, "the paper's hand (dashed)"),
            (324, "baseline on stage 1's pairs"),
            (610, "stage 2"),
            (712, "stage-1 sweep"),
        ] {
            head.draw(&Text::new(text, (x, y - 10), ("sans-serif", TEXT)))
                .map_err(e)?;
        }
        let shown: Vec<(Param, f64, usize)> = [(px, PAPER_HAND.0, 0), (py, PAPER_HAND.1, 1)]
            .into_iter()
            .filter(|(_, _, k)| if *k == 0 { varied_x } else { varied_y })
            .collect();
        let base = store
            .get(SearchId::Stage1(Stage1Of::Baseline), 0)?
            .and_then(|r| r.score);
        let cols = shown.len().max(1);
        for (area, (p, paper_at, k)) in panels.split_evenly((1, cols)).into_iter().zip(&shown) {
            let pts: Vec<(f64, f64, bool)> = points
                .iter()
                .filter_map(|q| q.2.map(|s| (if *k == 0 { q.0 } else { q.1 }, s, q.3)))
                .collect();
            let info = p.info();
            let (ylo, yhi) = super::range_of(pts.iter().map(|q| q.1).chain(base));
            let mut chart = ChartBuilder::on(&area)
                .margin(12)
                .margin_right(20)
                .x_label_area_size(52)
                .y_label_area_size(80)
                .build_cartesian_2d(info.lo..info.hi, ylo..yhi)
                .map_err(e)?;
            chart
                .configure_mesh()
                .x_desc(super::unit_label(*p))
                .y_desc(objective_name(objective).trim_start_matches("mean "))
                .x_labels(5)
                .x_label_formatter(&super::tick)
                .y_label_formatter(&super::tick)
                .light_line_style(WHITE.mix(0.0))
                .label_style(("sans-serif", TEXT))
                .axis_desc_style((super::NAME_FONT, TEXT))
                .draw()
                .map_err(e)?;
            chart
                .draw_series(DashedLineSeries::new(
                    [(*paper_at, ylo), (*paper_at, yhi)],
                    6,
                    4,
                    paper.stroke_width(2),
                ))
                .map_err(e)?;
            // The label on the side of the line with room for it.
            let right_half = *paper_at > 0.5 * (info.lo + info.hi);
            let anchor = plotters::style::text_anchor::Pos::new(
                if right_half {
                    plotters::style::text_anchor::HPos::Right
                } else {
                    plotters::style::text_anchor::HPos::Left
                },
                plotters::style::text_anchor::VPos::Top,
            );
            chart
                .draw_series(std::iter::once(Text::new(
                    format!(" the paper's hand, {} ", super::tick(paper_at)),
                    (*paper_at, yhi),
                    ("sans-serif", TEXT).into_font().color(&paper).pos(anchor),
                )))
                .map_err(e)?;
            if let Some(b) = base {
                chart
                    .draw_series(LineSeries::new(
                        [(info.lo, b), (info.hi, b)],
                        super::GREY_LINE.stroke_width(2),
                    ))
                    .map_err(e)?;
            }
            chart
                .draw_series(
                    pts.iter()
                        .filter(|q| q.2)
                        .map(|q| Circle::new((q.0, q.1), 5, blue.mix(0.8).filled())),
                )
                .map_err(e)?;
            chart
                .draw_series(
                    pts.iter()
                        .filter(|q| !q.2)
                        .map(|q| TriangleMarker::new((q.0, q.1), 7, purple.filled())),
                )
                .map_err(e)?;
        }
    }
    let text = if points.len() < 6 || !varied_x || !varied_y {
        format!(
            "Only {} designs ({} from stage 2), {}.",
            points.len(),
            n2,
            if varied_x && varied_y {
                "both parameters varied"
            } else {
                "one parameter never varied (not active in stage 2, not swept in stage 1)"
            }
        )
    } else {
        format!(
            "n = {} designs: {} from stage 2, {} from the stage-1 sweeps; each the mean over its search pairs.",
            points.len(),
            n2,
            points.len() - n2
        )
    };
    note(&foot, &text, 10)
}

/// The designs Fig. 2 draws: stage 2's and the stage-1 sweeps of either parameter.
fn tip_damping_points(store: &Store) -> Result<Vec<ScatterPoint>, ReportError> {
    let (px, py) = (Param::TipLengthScaleAll, Param::TipSolrefTimeconst);
    let mut points = Vec::new();
    for search in [SearchId::Stage2, SearchId::stage1(px), SearchId::stage1(py)] {
        for r in store.search(search)? {
            if r.status == EvalStatus::Pending {
                continue;
            }
            let d = &r.design;
            points.push((d.get(px), d.get(py), r.score, search == SearchId::Stage2));
        }
    }
    Ok(points)
}

/// Whether Fig. 2 has anything to show: some design that moves either parameter off the baseline.
pub fn tip_damping_drawn(store: &Store) -> Result<bool, ReportError> {
    Ok(tip_damping_points(store)?
        .iter()
        .any(|p| (p.0 - 1.0).abs() > 1e-9 || (p.1 - 0.02).abs() > 1e-9))
}

/// Fig. 4: one panel per finger, the score against `tip_length_scale.<finger>` (the other fingers and every
/// other parameter at the baseline), from the finger's own sweep (`fingertips/…`) and any stage-1 search of
/// it, all on stage 1's pairs, so the baseline (grey line and diamond at 1) is the paired reference.
pub fn fingertips<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, store: &Store) -> R {
    let base_row = store.get(SearchId::Stage1(Stage1Of::Baseline), 0)?;
    let base = base_row.as_ref().and_then(|r| r.score);
    let (title, body) = root.split_vertically(44);
    let fingers = hand_fingers(store)?;
    let swept: Vec<Vec<Evaluation>> = fingers
        .iter()
        .map(|&f| -> Result<Vec<Evaluation>, ReportError> {
            let p = Param::TipLengthScale(f);
            let mut rows = store.search(SearchId::Fingertips(f))?;
            rows.extend(store.search(SearchId::stage1(p))?);
            rows.retain(|r| r.status.is_done());
            Ok(rows)
        })
        .collect::<Result<_, _>>()?;
    let score = score_name(
        &swept
            .iter()
            .flatten()
            .cloned()
            .chain(base_row.clone())
            .collect::<Vec<_>>(),
    );
    title
        .draw(&Text::new(
            format!(
                "Fig. 4: each fingertip's length alone (MPPI; each point the mean of {} of stage 1's pairs; grey: baseline)",
                base_row.as_ref().and_then(super::pair_count).unwrap_or(0)
            ),
            (10, 10),
            ("sans-serif", TEXT),
        ))
        .map_err(e)?;
    let (ylo, yhi) = super::range_of(swept.iter().flatten().filter_map(|r| r.score).chain(base));
    let blue = RGBColor(31, 119, 180);
    for (area, (&f, rows)) in body
        .split_evenly(panel_grid(fingers.len()))
        .into_iter()
        .zip(fingers.iter().zip(&swept))
    {
        let p = Param::TipLengthScale(f);
        let info = p.info();
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| r.score.map(|s| (r.design.get(p), s)))
            .collect();
        let failed: Vec<f64> = rows
            .iter()
            .filter(|r| r.score.is_none())
            .map(|r| r.design.get(p))
            .collect();
        let mut chart = ChartBuilder::on(&area)
            .margin(12)
            .caption(p.name(), (super::NAME_FONT, LABEL))
            .x_label_area_size(52)
            .y_label_area_size(80)
            .build_cartesian_2d(info.lo..info.hi, ylo..yhi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("length scale (× the original)")
            .y_desc(score)
            .x_label_formatter(&super::tick)
            .y_label_formatter(&super::tick)
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", TEXT))
            .axis_desc_style(("sans-serif", TEXT))
            .draw()
            .map_err(e)?;
        let mut line = pts.clone();
        if let Some(b) = base {
            chart
                .draw_series(LineSeries::new(
                    [(info.lo, b), (info.hi, b)],
                    super::GREY_LINE,
                ))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Polygon::new(
                    {
                        let (dx, dy) = (0.04, (yhi - ylo) * 0.025);
                        vec![(1.0 - dx, b), (1.0, b + dy), (1.0 + dx, b), (1.0, b - dy)]
                    },
                    super::GREY_LINE.filled(),
                )))
                .map_err(e)?;
            line.push((1.0, b));
        }
        line.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart.draw_series(LineSeries::new(line, blue)).map_err(e)?;
        chart
            .draw_series(pts.iter().map(|&q| Circle::new(q, 4, blue.filled())))
            .map_err(e)?;
        super::failed_marks(&mut chart, &failed, ylo)?;
        // With the baseline, two swept values give three points: the fewest that show a trend's shape.
        if pts.len() < 2 {
            note(
                &area,
                &format!(
                    "{} points: {}",
                    pts.len(),
                    if pts.is_empty() {
                        "no sweep (set fingertips.values)".to_string()
                    } else {
                        "too few for a trend".into()
                    }
                ),
                60,
            )?;
        }
    }
    Ok(())
}

/// The stage-2 surrogate's reading of each searched parameter's importance, for the figure and `summary.md`.
pub struct Stage2Importance {
    /// The searched parameters, in the search's coordinate order.
    pub params: Vec<String>,
    /// None when no GP could be fitted (fewer than two evaluations, or degenerate data).
    pub result: Option<SurrogateImportance>,
}

/// How [`Stage2Importance`] was computed, in one sentence (on the figure and in `summary.md`).
pub fn importance_method(imp: &SurrogateImportance) -> String {
    format!(
        "Sobol' indices of the stage-2 GP's posterior mean over the searched box (the search's noise-aware GP \
         refitted to the {} stored evaluations; Saltelli 2010 first-order and Jansen total estimators, N = {} \
         base points), and the GP's ARD length-scales; intervals: 95 % delete-half jackknife over the evaluations \
         (percentiles of {} of {} GP refits, each to a random half of them)",
        imp.n, imp.sobol_points, imp.refits.0, imp.refits.1
    )
}

/// Fits the search's GP to the stored stage-2 evaluations and reads each parameter's importance from it.
pub fn stage2_importance(store: &Store) -> Result<Stage2Importance, ReportError> {
    let rows: Vec<Evaluation> = store
        .search(SearchId::Stage2)?
        .into_iter()
        .filter(|r| r.status.is_done())
        .collect();
    let params = run::searched_params(&rows)
        .into_iter()
        .enumerate()
        .map(|(j, p)| p.map(|p| p.name()).unwrap_or_else(|| format!("x{j}")))
        .collect();
    let (xs, scores, ses) = run::training_data(&rows);
    let result = surrogate_importance(&xs, &scores, &ses, HALF_SAMPLE_REFITS, 0);
    Ok(Stage2Importance { params, result })
}

/// Parameter importance: the Sobol' indices of the stage-2 surrogate's posterior mean (first order and total)
/// and its ARD length-scales, both with delete-half jackknife intervals, and stage 1's confirmed improvement per parameter
/// (no interval on the figure; the stage-1 table has it). The method is written on the figure.
pub fn importance<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    imp: &Stage2Importance,
    results: &[ParamResult],
) -> R {
    let (title, rest) = root.split_vertically(44);
    let (body, foot) = rest.split_vertically(rest.dim_in_pixel().1.saturating_sub(200));
    title
        .draw(&Text::new(
            "Parameter importance: stage 2's surrogate (top) and stage 1 alone (bottom)",
            (10, 8),
            ("sans-serif", TITLE),
        ))
        .map_err(e)?;
    let (upper, right) = body.split_vertically(body.dim_in_pixel().1 * 11 / 20);
    let w = upper.dim_in_pixel().0;
    let (left, middle) = upper.split_horizontally(w * 11 / 20);
    // Stage 1's confirmed improvement in % of |baseline| with its 95 % interval, on the confirmation pairs.
    let vals: Vec<HBar> = results
        .iter()
        .map(|r| {
            let scale = r
                .confirmed_baseline
                .map(|b| 100.0 / b.abs())
                .unwrap_or(f64::NAN);
            let (lo, hi, n) = match &r.confirmed {
                Some(d) => (scale * d.ci_lo, scale * d.ci_hi, d.n),
                None => (f64::NAN, f64::NAN, 0),
            };
            (
                format!("{} (n = {n})", r.param),
                100.0 * r.improvement.unwrap_or(f64::NAN),
                lo,
                hi,
            )
        })
        .collect();
    hbars(
        &right,
        "Stage 1: confirmed improvement, 95 % CI",
        &vals,
        "% of |baseline|",
    )?;
    let Some(s) = &imp.result else {
        left.draw(&Text::new(
            "Stage 2: Sobol' indices of the GP's posterior mean",
            (15, 15),
            ("sans-serif", LABEL),
        ))
        .map_err(e)?;
        return note(
            &foot,
            "No stage-2 surrogate: fewer than two stage-2 evaluations, or none the GP could be fitted to.",
            8,
        );
    };
    sobol_bars(&left, &imp.params, s)?;
    length_scales(&middle, &imp.params, s)?;
    let d = imp.params.len();
    let mut text = importance_method(s);
    text.push('.');
    // About 8.5 px per character at the note's size.
    let per_line = (foot.dim_in_pixel().0 as usize * 2 / 17).max(40);
    let lines = wrap(&text, per_line);
    for (k, line) in lines.iter().enumerate() {
        note(&foot, line, 2 + 24 * k as i32)?;
    }
    let below = 2 + 24 * lines.len() as i32;
    // A GP over d parameters wants about 10·d points (Loeppky, Sacks & Welch 2009): say when it has fewer.
    let uninformative = s
        .total
        .iter()
        .all(|x| x.lo.is_finite() && x.hi.min(1.0) - x.lo.max(0.0) > 0.8);
    let warn = if s.n < 10 * d {
        format!(
            "Only {} evaluations for {d} parameters (fewer than 10·d = {}): the surrogate and its indices rest on few points.{}",
            s.n,
            10 * d,
            if uninformative {
                " Every total index's interval spans most of [0, 1]: the surrogate does not rank the parameters."
            } else {
                ""
            }
        )
    } else {
        format!(
            "{} evaluations for {d} parameters; GP nugget {:.3}.",
            s.n, s.nugget
        )
    };
    for (k, line) in wrap(&warn, per_line).iter().enumerate() {
        note(&foot, line, below + 24 * k as i32)?;
    }
    Ok(())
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

/// Sobol' first-order (light) and total (dark) indices per parameter with their intervals.
fn sobol_bars<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    params: &[String],
    s: &SurrogateImportance,
) -> R {
    let ends: Vec<f64> = s
        .first
        .iter()
        .chain(&s.total)
        .flat_map(|x| [x.value, x.lo, x.hi])
        .filter(|v| v.is_finite())
        .collect();
    // Indices are shares of a variance, so the axis spans [0, 1]; it extends past that where an estimate or its
    // interval does (a jackknife interval of a share can), so that no interval is cut off.
    let lo = ends.iter().copied().fold(0.0, f64::min);
    let hi = ends.iter().copied().fold(1.0, f64::max);
    let pad = 0.02 * (hi - lo);
    let (lo, hi) = (
        if lo < 0.0 { lo - pad } else { lo },
        if hi > 1.0 { hi + pad } else { hi },
    );
    let title = format!(
        "Sobol' indices, 95 % CI (n = {}): light S_i, dark S_Ti",
        s.n
    );
    let mut chart = hbar_axes(
        area,
        &title,
        params,
        (lo, hi),
        "share of the posterior mean's variance",
        Some(5),
    )?;
    let light = RGBColor(158, 202, 225);
    let dark = RGBColor(31, 119, 180);
    for (estimates, offset, colour, label) in [
        (&s.first, 0.17, light, "first order S_i"),
        (&s.total, -0.17, dark, "total S_Ti"),
    ] {
        chart
            .draw_series(estimates.iter().enumerate().map(|(i, x)| {
                let y = i as f64 + offset;
                Rectangle::new([(0.0, y - 0.14), (x.value, y + 0.14)], colour.filled())
            }))
            .map_err(e)?
            .label(label)
            .legend(move |(x, y)| {
                Rectangle::new([(x - 8, y - 5), (x + 8, y + 5)], colour.filled())
            });
        chart
            .draw_series(
                estimates
                    .iter()
                    .enumerate()
                    .filter(|(_, x)| x.lo.is_finite())
                    .map(|(i, x)| {
                        let y = i as f64 + offset;
                        PathElement::new([(x.lo, y), (x.hi, y)], BLACK.stroke_width(2))
                    }),
            )
            .map_err(e)?;
    }
    if lo < 0.0 || hi > 1.0 {
        super::vertical_reference(&mut chart, 0.0, params.len())?;
        super::vertical_reference(&mut chart, 1.0, params.len())?;
    }
    Ok(())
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

/// The GP's ARD length-scale per parameter (log axis; 1 = the whole searched range) with its interval.
fn length_scales<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    params: &[String],
    s: &SurrogateImportance,
) -> R {
    let n = params.len().max(1);
    // The log axis covers every estimate and interval: 0.01 … 100 of the searched range, wider where needed.
    let ends: Vec<f64> = s
        .length_scale
        .iter()
        .flat_map(|x| [x.value, x.lo, x.hi])
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let axis_lo = ends.iter().copied().fold(0.01, f64::min) / 1.2;
    let axis_hi = ends.iter().copied().fold(100.0, f64::max) * 1.2;
    let clamp = |v: f64| v.clamp(axis_lo, axis_hi);
    let mut chart = ChartBuilder::on(area)
        .margin(15)
        .caption(
            format!("GP length-scales, 95 % CI (n = {})", s.n),
            ("sans-serif", LABEL),
        )
        .x_label_area_size(52)
        .y_label_area_size(20)
        .build_cartesian_2d((axis_lo..axis_hi).log_scale(), -0.5..(n as f64 - 0.5))
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(0)
        .x_desc("× searched range (short = steep)")
        .x_label_formatter(&super::tick)
        .label_style(("sans-serif", TEXT))
        .axis_desc_style(("sans-serif", TEXT))
        .draw()
        .map_err(e)?;
    super::vertical_reference(&mut chart, 1.0, n)?;
    chart
        .draw_series(
            s.length_scale
                .iter()
                .enumerate()
                .filter(|(_, x)| x.lo.is_finite())
                .map(|(i, x)| {
                    PathElement::new(
                        [(clamp(x.lo), i as f64), (clamp(x.hi), i as f64)],
                        BLACK.stroke_width(2),
                    )
                }),
        )
        .map_err(e)?;
    chart
        .draw_series(s.length_scale.iter().enumerate().map(|(i, x)| {
            Circle::new(
                (clamp(x.value), i as f64),
                5,
                RGBColor(31, 119, 180).filled(),
            )
        }))
        .map_err(e)?;
    Ok(())
}

/// A chart's axes for horizontal bars: one row per name (row i at y = i, named on the left), x over `lo..hi`
/// with `x_labels` ticks (plotters' default for none).
fn hbar_axes<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    names: &[String],
    (lo, hi): (f64, f64),
    xlabel: &str,
    x_labels: Option<usize>,
) -> Result<super::Chart<'a, DB>, ReportError> {
    let n = names.len().max(1);
    // Room for the longest name in the monospaced face (0.6 em a character, an em of TEXT / 1.24 px).
    let widest = names.iter().map(|s| s.chars().count()).max().unwrap_or(8) as f64;
    let name_area = (widest * 0.6 * TEXT as f64 / 1.24 + 24.0).clamp(80.0, 320.0) as u32;
    let mut chart = ChartBuilder::on(area)
        .margin(15)
        .caption(title, ("sans-serif", LABEL))
        .x_label_area_size(52)
        .y_label_area_size(name_area)
        .build_cartesian_2d(lo..hi, -0.5..(n as f64 - 0.5))
        .map_err(e)?;
    let name_of = |y: &f64| {
        if (y - y.round()).abs() < 1e-6 {
            names.get(y.round() as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.disable_y_mesh()
        .y_labels(n * 2 + 1)
        .y_label_formatter(&name_of)
        .x_label_formatter(&super::tick)
        .x_desc(xlabel)
        .light_line_style(WHITE.mix(0.0))
        .label_style((super::NAME_FONT, TEXT))
        .axis_desc_style(("sans-serif", TEXT));
    if let Some(k) = x_labels {
        mesh.x_labels(k);
    }
    mesh.draw().map_err(e)?;
    Ok(chart)
}

/// One horizontal bar: name, value, and its interval (NaN: none).
type HBar = (String, f64, f64, f64);

/// Horizontal bars with optional intervals.
fn hbars<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    bars: &[HBar],
    xlabel: &str,
) -> R {
    let (lo, hi) = super::range_of(bars.iter().flat_map(|b| [b.1, b.2, b.3, 0.0]));
    let names: Vec<String> = bars.iter().map(|b| b.0.clone()).collect();
    let mut chart = hbar_axes(area, title, &names, (lo, hi), xlabel, Some(6))?;
    chart
        .draw_series(
            bars.iter()
                .enumerate()
                .filter(|(_, b)| b.1.is_finite())
                .map(|(i, b)| {
                    let y = i as f64;
                    let c = if b.1 >= 0.0 {
                        RGBColor(31, 119, 180)
                    } else {
                        RGBColor(214, 39, 40)
                    };
                    Rectangle::new([(0.0, y - 0.3), (b.1, y + 0.3)], c.mix(0.75).filled())
                }),
        )
        .map_err(e)?;
    chart
        .draw_series(
            bars.iter()
                .enumerate()
                .filter(|(_, b)| b.2.is_finite() && b.3.is_finite())
                .map(|(i, b)| {
                    let y = i as f64;
                    PathElement::new([(b.2, y), (b.3, y)], BLACK.stroke_width(2))
                }),
        )
        .map_err(e)?;
    Ok(())
}

fn shape_name(s: &Shape) -> &'static str {
    match s {
        Shape::Cube { .. } => "cube",
        Shape::Cylinder { .. } => "cylinder",
        Shape::Prism { .. } => "prism",
    }
}

/// Least-squares slope of y on x with its 95 % t-interval half-width (NaN with fewer than three points).
fn slope_ci(pts: &[(f64, f64)]) -> (f64, f64) {
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return (f64::NAN, f64::NAN);
    }
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return (f64::NAN, f64::NAN);
    }
    let k = sxy / sxx;
    if pts.len() < 3 {
        return (k, f64::NAN);
    }
    let ssr: f64 = pts
        .iter()
        .map(|p| (p.1 - my - k * (p.0 - mx)).powi(2))
        .sum();
    let se = (ssr / (n - 2.0) / sxx).sqrt();
    (k, crate::stats::t95(pts.len() - 2) * se)
}

/// The least-squares line of y on x over the points' x range (empty when it is undefined).
fn fit_line(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let (k, _) = slope_ci(pts);
    if !k.is_finite() {
        return vec![];
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let (x0, x1) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    vec![(x0, my + k * (x0 - mx)), (x1, my + k * (x1 - mx))]
}

/// Per-object results of the fingertip friction sweep: (object, shape, object friction, [(tip friction, the
/// run's objective on that object's pairs)]).
pub type FrictionSeries = (String, &'static str, f64, Vec<(f64, f64)>);

/// The stage-1 `tip_friction` sweep split by object, on the run's objective (each pair's score as the search
/// saw it: rotation with a drop counted only when negative, or return), and the objective's name.
pub fn friction_series(store: &Store) -> Result<(Vec<FrictionSeries>, &'static str), ReportError> {
    let rows = store.search(SearchId::stage1(Param::TipFriction))?;
    let score = score_name(&rows);
    let rotation = score.contains("rotation");
    let mut out: Vec<FrictionSeries> = Vec::new();
    for r in rows.iter().filter(|r| r.status == EvalStatus::Ok) {
        let mu = r.design.tip_friction;
        for pair in r.pair_values.iter().flatten() {
            let (name, Some(v)) = (pair.object.as_str(), pair.metric(rotation)) else {
                continue;
            };
            let i = match out.iter().position(|s| s.0 == name) {
                Some(i) => i,
                None => {
                    let spec = ObjectSpec::named(name).ok();
                    out.push((
                        name.to_string(),
                        spec.as_ref().map(|s| shape_name(&s.shape)).unwrap_or("?"),
                        spec.map(|s| s.friction).unwrap_or(f64::NAN),
                        Vec::new(),
                    ));
                    out.len() - 1
                }
            };
            out[i].3.push((mu, v));
        }
    }
    for s in &mut out {
        s.3.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok((out, score))
}

/// The friction study per object (lines coloured by shape): the run's objective against fingertip friction, each
/// object's least-squares slope with its 95 % interval and n, and how many slopes are shown above zero.
pub fn friction_objects<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, store: &Store) -> R {
    let (series, score) = friction_series(store)?;
    let (body, foot) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(80));
    let fits: Vec<Vec<(f64, f64)>> = series.iter().map(|s| fit_line(&s.3)).collect();
    let (ylo, yhi) = super::range_of(
        series
            .iter()
            .flat_map(|s| s.3.iter().map(|p| p.1))
            .chain(fits.iter().flatten().map(|p| p.1)),
    );
    let info = Param::TipFriction.info();
    let mut chart = ChartBuilder::on(&body)
        .margin(15)
        .caption(
            "Fingertip friction per object (stage 1's sweep; dots: (object, seed) pairs; lines: least squares)",
            ("sans-serif", LABEL),
        )
        .x_label_area_size(52)
        .y_label_area_size(84)
        .build_cartesian_2d(info.lo..info.hi, ylo..yhi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("tip_friction (fingertip sliding friction, no unit)")
        .y_desc(score.trim_start_matches("mean "))
        .x_label_formatter(&super::tick)
        .y_label_formatter(&super::tick)
        .light_line_style(WHITE.mix(0.0))
        .label_style(("sans-serif", TEXT))
        .axis_desc_style(("sans-serif", TEXT))
        .draw()
        .map_err(e)?;
    let colour = |shape: &str| match shape {
        // Not the hands' blue, grey or orange: these are objects.
        "cube" => RGBColor(214, 39, 40),
        "cylinder" => RGBColor(148, 103, 189),
        "prism" => RGBColor(44, 160, 44),
        _ => RGBColor(100, 100, 100),
    };
    let unit = if score.contains("rad") { " rad" } else { "" };
    let mut up = 0;
    for (i, (name, shape, mu, pts)) in series.iter().enumerate() {
        let c = colour(shape);
        let (k, half) = slope_ci(pts);
        if half.is_finite() && k - half > 0.0 {
            up += 1;
        }
        let interval = if half.is_finite() {
            format!(" [{:+.2}, {:+.2}]", k - half, k + half)
        } else {
            String::new()
        };
        // The least-squares line over the sweep's range, not a polyline: the search repeats nearby values,
        // and joining noisy repeats draws vertical zigzags that read as structure.
        let fit = fits[i].clone();
        chart
            .draw_series(LineSeries::new(fit, c.stroke_width(2)))
            .map_err(e)?
            .label(format!(
                "{name} ({shape}, μ {mu:.2}): slope {k:+.2}{interval}{unit}, n = {}",
                pts.len()
            ))
            .legend(move |(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], c.stroke_width(2)));
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.mix(0.7).filled())))
            .map_err(e)?;
    }
    if !series.is_empty() {
        legend(&mut chart, SeriesLabelPosition::UpperLeft, TEXT, 0.85)?;
    }
    let shapes: std::collections::BTreeSet<&str> = series.iter().map(|s| s.1).collect();
    let values: std::collections::BTreeSet<u64> = series
        .iter()
        .flat_map(|s| s.3.iter().map(|p| p.0.to_bits()))
        .collect();
    let verdict = format!(
        "The paper: higher fingertip friction helps on every object. Here the slope ({}per unit of friction) has its 95 % interval above zero on {up} of {} objects ({} shapes: {}).{}",
        if unit.is_empty() {
            String::new()
        } else {
            format!("{} ", unit.trim())
        },
        series.len(),
        shapes.len(),
        shapes.iter().copied().collect::<Vec<_>>().join(", "),
        if series.len() < 3 || values.len() < 4 || shapes.len() < 3 {
            format!(
                " Only {} objects × {} friction values: too few to test the claim for every shape.",
                series.len(),
                values.len()
            )
        } else {
            String::new()
        }
    );
    let per_line = (foot.dim_in_pixel().0 as usize * 2 / 17).max(40);
    for (k, line) in wrap(&verdict, per_line).iter().enumerate() {
        note(&foot, line, 6 + 24 * k as i32)?;
    }
    Ok(())
}

/// Whether the friction study has anything to draw: a `tip_friction` sweep with per-pair values.
pub fn friction_objects_drawn(store: &Store) -> Result<bool, ReportError> {
    Ok(friction_series(store)?.0.iter().any(|s| !s.3.is_empty()))
}

/// Rows and columns of a grid of `n` panels, about square (four fingers: 2 × 2; five: 2 × 3).
fn panel_grid(n: usize) -> (usize, usize) {
    let cols = (1..=n.max(1)).find(|c| c * c >= n).unwrap_or(1);
    (n.max(1).div_ceil(cols), cols)
}

/// The fingers of the run's hand: those of its stage-1 baseline row's design (a stored design holds every
/// finger of its hand), else the built-in hand's.
fn hand_fingers(store: &Store) -> Result<Vec<FingerName>, ReportError> {
    Ok(store
        .get(SearchId::Stage1(Stage1Of::Baseline), 0)?
        .map(|r| r.design.space().fingers)
        .unwrap_or_else(|| crate::design::DesignSpace::allegro().fingers))
}

/// Whether Fig. 4 has anything to draw: some finger's length swept (its own sweep or a stage-1 search).
pub fn fingertips_drawn(store: &Store) -> Result<bool, ReportError> {
    for f in hand_fingers(store)? {
        let p = Param::TipLengthScale(f);
        let mut rows = store.search(SearchId::Fingertips(f))?;
        rows.extend(store.search(SearchId::stage1(p))?);
        if rows.iter().any(|r| r.status.is_done()) {
            return Ok(true);
        }
    }
    Ok(false)
}
