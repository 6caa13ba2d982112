//! Fig. 2: fingertip length scale × contact time constant, the designs coloured by score (or the score against
//! each parameter that moved) with the paper's hand starred.

use super::grid::colour_bar;
use super::{
    GREY_LINE, Hands, NAME_FONT, e, hand_colour, legend, note, objective_name, ramp, range_of,
    tick, unit_label,
};
use crate::design::Param;
use crate::protocol::{SearchId, Stage1Of};
use crate::report::{R, TEXT, TITLE};
use crate::run::RunRows;
use crate::store::EvalStatus;
use plotters::coord::Shift;
use plotters::prelude::*;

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
        .x_desc(unit_label(px))
        .y_desc(unit_label(py))
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .light_line_style(WHITE.mix(0.0))
        .label_style(("sans-serif", TEXT))
        .axis_desc_style((NAME_FONT, TEXT))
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
    let paper = hand_colour("paper");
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
    store: &RunRows,
    hands: Hands,
) -> R {
    let (px, py) = (Param::TipLengthScaleAll, Param::TipSolrefTimeconst);
    let points = tip_damping_points(store);
    let n2 = points.iter().filter(|p| p.3).count();
    let objective = store.search(SearchId::Stage2).first().map(|r| r.objective);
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
            GREY_LINE.stroke_width(2),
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
            .get(SearchId::Stage1(Stage1Of::Baseline), 0)
            .and_then(|r| r.score);
        let cols = shown.len().max(1);
        for (area, (p, paper_at, k)) in panels.split_evenly((1, cols)).into_iter().zip(&shown) {
            let pts: Vec<(f64, f64, bool)> = points
                .iter()
                .filter_map(|q| q.2.map(|s| (if *k == 0 { q.0 } else { q.1 }, s, q.3)))
                .collect();
            let info = p.info();
            let (ylo, yhi) = range_of(pts.iter().map(|q| q.1).chain(base));
            let mut chart = ChartBuilder::on(&area)
                .margin(12)
                .margin_right(20)
                .x_label_area_size(52)
                .y_label_area_size(80)
                .build_cartesian_2d(info.lo..info.hi, ylo..yhi)
                .map_err(e)?;
            chart
                .configure_mesh()
                .x_desc(unit_label(*p))
                .y_desc(objective_name(objective).trim_start_matches("mean "))
                .x_labels(5)
                .x_label_formatter(&tick)
                .y_label_formatter(&tick)
                .light_line_style(WHITE.mix(0.0))
                .label_style(("sans-serif", TEXT))
                .axis_desc_style((NAME_FONT, TEXT))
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
                    format!(" the paper's hand, {} ", tick(paper_at)),
                    (*paper_at, yhi),
                    ("sans-serif", TEXT).into_font().color(&paper).pos(anchor),
                )))
                .map_err(e)?;
            if let Some(b) = base {
                chart
                    .draw_series(LineSeries::new(
                        [(info.lo, b), (info.hi, b)],
                        GREY_LINE.stroke_width(2),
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
fn tip_damping_points(store: &RunRows) -> Vec<ScatterPoint> {
    let (px, py) = (Param::TipLengthScaleAll, Param::TipSolrefTimeconst);
    let mut points = Vec::new();
    for search in [SearchId::Stage2, SearchId::stage1(px), SearchId::stage1(py)] {
        for r in store.search(search) {
            if r.status == EvalStatus::Pending {
                continue;
            }
            let d = &r.design;
            points.push((d.get(px), d.get(py), r.score, search == SearchId::Stage2));
        }
    }
    points
}

/// Whether Fig. 2 has anything to show: some design that moves either parameter off the baseline.
pub fn tip_damping_drawn(store: &RunRows) -> bool {
    tip_damping_points(store)
        .iter()
        .any(|p| (p.0 - 1.0).abs() > 1e-9 || (p.1 - 0.02).abs() > 1e-9)
}
