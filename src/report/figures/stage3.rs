//! Stage 3's figures, from its held-out pairs: each hand's paired difference per comparison (`stage3`) and
//! each hand's return and rotation score per controller (`stage3_hands`).

use super::{Hands, e, legend, range_of, tick, vertical_reference};
use crate::protocol::{SearchId, Stage3Hand, controller_name};
use crate::report::{LABEL, R, TEXT, TITLE};
use crate::run;
use crate::run::RunRows;
use crate::settings::ControllerKind;
use plotters::coord::Shift;
use plotters::prelude::*;

/// One stage-3 cell: label, returns, rotations, drops, episodes.
pub(crate) type Cell = (String, Vec<f64>, Vec<f64>, usize, usize);

/// The stage-3 cells: (label, summary over the cell's episodes).
pub(crate) fn stage3_cells(store: &RunRows) -> Vec<Cell> {
    let mut out = Vec::new();
    for kind in [ControllerKind::Mppi, ControllerKind::Dial] {
        for hand in [
            Stage3Hand::Baseline,
            Stage3Hand::Best,
            Stage3Hand::Paper,
            Stage3Hand::SearchBest,
        ] {
            let rows = store.search(SearchId::stage3(hand, kind));
            if rows.is_empty() {
                continue;
            }
            let eps: Vec<serde_json::Value> = rows
                .iter()
                .filter_map(|r| r.episodes.clone())
                .flat_map(|v| v.as_array().cloned().unwrap_or_default())
                .collect();
            // A cell with no finished episode yet (an interrupted run's DIAL-MPC check) is left out.
            if eps.is_empty() {
                continue;
            }
            let ret: Vec<f64> = eps.iter().filter_map(|e| e["return"].as_f64()).collect();
            // The rotation score, as every search and verdict counts it: a drop keeps only negative rotation.
            let rot: Vec<f64> = eps
                .iter()
                .filter_map(|e| {
                    let r = e["rotation_z_rad"].as_f64()?;
                    Some(if e["dropped"].as_bool() == Some(true) {
                        r.min(0.0)
                    } else {
                        r
                    })
                })
                .collect();
            let drops = eps
                .iter()
                .filter(|e| e["dropped"].as_bool() == Some(true))
                .count();
            out.push((
                format!("{} {}", controller_name(kind).to_uppercase(), hand.name()),
                ret,
                rot,
                drops,
                eps.len(),
            ));
        }
    }
    out
}

/// Mean and sample standard deviation (n − 1, as the DIAL-MPC against MPPI table's spreads) over the pairs; the
/// sd is NaN for one pair.
pub(crate) fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = crate::metrics::MeanStd::of(v);
    (m.mean, crate::stats::sample_sd(v))
}

/// One bar of the per-hand figure: controller, hand, mean, std, episodes.
type HandBar = (String, String, f64, f64, usize);

/// Bars per hand grouped by controller, each hand in its colour everywhere, with mean ± sd (n − 1) and each group's n.
fn hand_bars<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    ylabel: &str,
    cells: &[HandBar],
    identity: Hands,
) -> R {
    let mut controllers: Vec<String> = Vec::new();
    for c in cells {
        if !controllers.contains(&c.0) {
            controllers.push(c.0.clone());
        }
    }
    let hands = ["baseline", "best", "paper"];
    let (lo, hi) = range_of(
        cells
            .iter()
            .flat_map(|c| [c.2 - c.3.max(0.0), c.2 + c.3.max(0.0), 0.0]),
    );
    let groups = controllers.len().max(1);
    let names: Vec<String> = controllers
        .iter()
        .map(|ctrl| {
            let n: Vec<usize> = cells.iter().filter(|c| &c.0 == ctrl).map(|c| c.4).collect();
            let same = n.windows(2).all(|w| w[0] == w[1]);
            match (n.first(), same) {
                (Some(k), true) => format!("{ctrl}, n = {k} per hand"),
                _ => format!("{ctrl} (n = {n:?})"),
            }
        })
        .collect();
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .caption(title, ("sans-serif", LABEL))
        .x_label_area_size(48)
        .y_label_area_size(84)
        .build_cartesian_2d(-0.5..(groups as f64 - 0.5), lo..hi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(groups * 2 + 1)
        .x_label_formatter(&|x| {
            names
                .get(x.round() as usize)
                .filter(|_| (x - x.round()).abs() < 0.01)
                .cloned()
                .unwrap_or_default()
        })
        .y_label_formatter(&tick)
        .y_desc(ylabel)
        .label_style(("sans-serif", TEXT))
        .axis_desc_style(("sans-serif", TEXT))
        .draw()
        .map_err(e)?;
    let width = 0.8 / hands.len() as f64;
    for (k, hand) in hands.iter().enumerate() {
        let colour = identity.colour(hand);
        let mine: Vec<(f64, &HandBar)> = cells
            .iter()
            .filter(|c| c.1 == *hand)
            .filter_map(|c| {
                let g = controllers.iter().position(|x| x == &c.0)? as f64;
                Some((g - 0.4 + width * (k as f64 + 0.5), c))
            })
            .collect();
        if mine.is_empty() {
            continue;
        }
        chart
            .draw_series(mine.iter().map(|(x, c)| {
                Rectangle::new(
                    [(x - width * 0.42, 0.0), (x + width * 0.42, c.2)],
                    colour.filled(),
                )
            }))
            .map_err(e)?
            .label(identity.label(hand))
            .legend(move |(x, y)| {
                Rectangle::new([(x - 8, y - 5), (x + 8, y + 5)], colour.filled())
            });
        chart
            .draw_series(mine.iter().filter(|(_, c)| c.3.is_finite()).map(|(x, c)| {
                PathElement::new([(*x, c.2 - c.3), (*x, c.2 + c.3)], BLACK.stroke_width(2))
            }))
            .map_err(e)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft, TEXT, 0.85)
}

pub(crate) fn stage3_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    cells: &[Cell],
    hands: Hands,
) -> R {
    let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
    let bar = |c: &Cell, v: &[f64]| -> HandBar {
        let (ctrl, hand) = c.0.split_once(' ').unwrap_or((c.0.as_str(), ""));
        let (m, sd) = mean_std(v);
        // One pair has no spread to draw.
        (ctrl.to_string(), hand.to_string(), m, sd.max(0.0), v.len())
    };
    let ret: Vec<HandBar> = cells.iter().map(|c| bar(c, &c.1)).collect();
    let rot: Vec<HandBar> = cells.iter().map(|c| bar(c, &c.2)).collect();
    hand_bars(
        &left,
        "Held-out pairs: return (mean ± sd)",
        "return",
        &ret,
        hands,
    )?;
    hand_bars(
        &right,
        "Held-out pairs: rotation score (mean ± sd)",
        "rotation score (rad)",
        &rot,
        hands,
    )
}

/// The stage-3 figure: per controller and comparison, every held-out pair's difference (dots in the first hand's
/// colour), the mean (diamond) and its 95 % interval (bar, cluster bootstrap-t by object), each row's mean, interval, n and verdict
/// printed above it; rotation on top and return below.
pub(crate) fn stage3_differences<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    tests: &[run::Stage3Test],
    hands: Hands,
) -> R {
    let (title, body) = root.split_vertically(88);
    title
        .draw(&Text::new(
            "Stage 3: hand − baseline on each held-out pair",
            (10, 6),
            ("sans-serif", TITLE),
        ))
        .map_err(e)?;
    for (k, line) in [
        format!(
            "Dots: one pair each, in the hand's colour{}",
            if hands.best_is_paper {
                " (best is the paper's hand: orange)"
            } else {
                ""
            }
        ),
        "◆ and bar: the mean and its 95 % interval (cluster bootstrap-t, by object); the verdict by the Holm-adjusted p"
            .into(),
    ]
    .into_iter()
    .enumerate()
    {
        title
            .draw(&Text::new(
                line,
                (10, 34 + 22 * k as i32),
                ("sans-serif", TEXT),
            ))
            .map_err(e)?;
    }
    let (top, bottom) = body.split_vertically(body.dim_in_pixel().1 / 2);
    for (area, metric, label, digits) in [
        (
            top,
            "rotation",
            "rotation difference, hand − baseline (rad)",
            3,
        ),
        (bottom, "return", "return difference, hand − baseline", 0),
    ] {
        let rows: Vec<&run::Stage3Test> = tests.iter().filter(|t| t.metric == metric).collect();
        let names: Vec<String> = rows
            .iter()
            .map(|t| {
                format!(
                    "{} {}",
                    controller_name(t.controller).to_uppercase(),
                    t.comparison
                )
            })
            .collect();
        let (lo, hi) = range_of(
            rows.iter()
                .flat_map(|t| {
                    t.diff
                        .diffs
                        .iter()
                        .copied()
                        .chain([t.diff.ci_lo, t.diff.ci_hi])
                })
                .chain([0.0]),
        );
        let n = rows.len().max(1);
        // Each row is one unit high; its numbers sit in the upper part, its dots in the lower.
        let mut chart = ChartBuilder::on(&area)
            .margin(10)
            .margin_right(20)
            .x_label_area_size(52)
            .y_label_area_size(250)
            .build_cartesian_2d(lo..hi, -0.5..(n as f64 - 0.5))
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .light_line_style(WHITE.mix(0.0))
            .y_labels(n * 2 + 1)
            .y_label_formatter(&|y| {
                names
                    .get(y.round() as usize)
                    .filter(|_| (y - y.round()).abs() < 0.01)
                    .cloned()
                    .unwrap_or_default()
            })
            .x_desc(label)
            .x_label_formatter(&tick)
            .label_style(("sans-serif", TEXT))
            .axis_desc_style(("sans-serif", TEXT))
            .draw()
            .map_err(e)?;
        vertical_reference(&mut chart, 0.0, n)?;
        for (i, t) in rows.iter().enumerate() {
            let y = i as f64 - 0.12;
            // Each pair in its hand's colour (as in every figure); the mean and interval in black.
            let hand = hands.colour(t.comparison.split(' ').next().unwrap_or(""));
            let colour = BLACK;
            let m = t.diff.diffs.len().max(1) as f64;
            chart
                .draw_series(t.diff.diffs.iter().enumerate().map(|(k, d)| {
                    // A small deterministic vertical spread so coincident pairs stay visible.
                    let jitter = 0.22 * ((k as f64 + 0.5) / m - 0.5);
                    Circle::new((*d, y + jitter), 3, hand.mix(0.6).filled())
                }))
                .map_err(e)?;
            if t.diff.ci_lo.is_finite() {
                chart
                    .draw_series(LineSeries::new(
                        [(t.diff.ci_lo, y), (t.diff.ci_hi, y)],
                        colour.stroke_width(4),
                    ))
                    .map_err(e)?;
            }
            if t.diff.mean.is_finite() {
                chart
                    .draw_series([Polygon::new(
                        {
                            let (dx, dy) = ((hi - lo) * 0.008, 0.1);
                            vec![
                                (t.diff.mean - dx, y),
                                (t.diff.mean, y + dy),
                                (t.diff.mean + dx, y),
                                (t.diff.mean, y - dy),
                            ]
                        },
                        colour.filled(),
                    )])
                    .map_err(e)?;
            }
            // The row's numbers, printed: mean [interval], n, Holm p and the verdict.
            let text = if t.diff.mean.is_finite() && t.diff.ci_lo.is_finite() {
                format!(
                    "{:+.digits$} [{:+.digits$}, {:+.digits$}], n = {}, Holm p {:.3}: {}",
                    t.diff.mean,
                    t.diff.ci_lo,
                    t.diff.ci_hi,
                    t.diff.n,
                    t.p_holm,
                    t.verdict.text()
                )
            } else {
                format!("n = {}: {}", t.diff.n, t.verdict.text())
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    text,
                    (lo + 0.01 * (hi - lo), i as f64 + 0.42),
                    ("sans-serif", TEXT),
                )))
                .map_err(e)?;
        }
    }
    Ok(())
}
