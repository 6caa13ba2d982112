//! Fig. 1: the joint damping × fingertip friction grid, a heat map with its colour bar.

use super::{NAME_FONT, e, pair_count, ramp, score_name};
use crate::report::{R, TEXT, TITLE};
use crate::store::{EvalStatus, Evaluation};
use plotters::coord::Shift;
use plotters::prelude::*;

const FAILED: RGBColor = RGBColor(190, 190, 190);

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
        .axis_desc_style((NAME_FONT, TEXT))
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
pub(super) fn colour_bar<DB: DrawingBackend>(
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
    let pairs = rows.iter().find_map(pair_count).unwrap_or(0);
    grid_heatmap(
        root,
        &format!("Fig. 1: damping × fingertip friction, MPPI, each cell the mean of {pairs} pairs"),
        ("joint_damping (N·m·s/rad)", "tip_friction"),
        score,
        &cells,
    )
}
