//! The stage-2 figure: the score of each Bayesian-optimisation step and the best so far.

use super::{GREY_LINE, NAME_FONT, count_tick, e, pair_count, range_of, score_name, tick};
use crate::report::{R, TEXT, TITLE};
use crate::store::Evaluation;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Stage-2 score per evaluation and the best so far.
pub(crate) fn convergence<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    rows: &[Evaluation],
    baseline: Option<f64>,
    dims: &str,
) -> R {
    let pen = crate::bayesopt::penalty(&rows.iter().filter_map(|r| r.score).collect::<Vec<_>>());
    let scores: Vec<f64> = rows.iter().map(|r| r.score.unwrap_or(pen)).collect();
    let mut best = f64::NEG_INFINITY;
    let so_far: Vec<(f64, f64)> = scores
        .iter()
        .enumerate()
        .map(|(i, s)| {
            best = best.max(*s);
            (i as f64, best)
        })
        .collect();
    let (ylo, yhi) = range_of(scores.iter().copied().chain(baseline));
    let pairs = rows.iter().find_map(pair_count).unwrap_or(0);
    let (head, root) =
        root.split_vertically(86 + 22 * dims.len().div_ceil(44).saturating_sub(1) as u32 + 26);
    head.draw(&Text::new(
        "Stage 2: Bayesian optimisation",
        (10, 6),
        ("sans-serif", TITLE),
    ))
    .map_err(e)?;
    head.draw(&Text::new(
        format!("{} evaluations × {pairs} pairs, over", rows.len()),
        (10, 36),
        ("sans-serif", TEXT),
    ))
    .map_err(e)?;
    // The searched parameters, wrapped to the column's width (about 44 monospaced characters).
    let mut y = 60;
    let mut line = String::new();
    for word in dims.split(' ') {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > 44 {
            head.draw(&Text::new(line.clone(), (10, y), (NAME_FONT, TEXT)))
                .map_err(e)?;
            y += 22;
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    head.draw(&Text::new(line, (10, y), (NAME_FONT, TEXT)))
        .map_err(e)?;
    // The key, above the chart so that it covers no point.
    let ky = y + 34;
    head.draw(&Circle::new((16, ky), 4, BLUE.filled()))
        .map_err(e)?;
    head.draw(&PathElement::new(
        [(150, ky), (170, ky)],
        BLACK.stroke_width(2),
    ))
    .map_err(e)?;
    head.draw(&PathElement::new(
        [(290, ky), (310, ky)],
        GREY_LINE.stroke_width(2),
    ))
    .map_err(e)?;
    for (x, text) in [
        (26, "each evaluation"),
        (176, "best so far"),
        (316, "baseline hand"),
    ] {
        head.draw(&Text::new(text, (x, ky - 9), ("sans-serif", TEXT)))
            .map_err(e)?;
    }
    let n = rows.len().max(1);
    let mut chart = ChartBuilder::on(&root)
        .margin(10)
        .margin_right(16)
        .x_label_area_size(52)
        .y_label_area_size(72)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), ylo..yhi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("stage-2 step (from 0, as summary.md counts)")
        .y_desc(score_name(rows).trim_start_matches("mean ").to_string())
        .x_labels(n.min(10) + 1)
        .x_label_formatter(&count_tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", TEXT))
        .axis_desc_style(("sans-serif", TEXT))
        .draw()
        .map_err(e)?;
    chart
        .draw_series(
            scores
                .iter()
                .enumerate()
                .map(|(i, s)| Circle::new((i as f64, *s), 4, BLUE.filled())),
        )
        .map_err(e)?;
    chart
        .draw_series(LineSeries::new(so_far, BLACK.stroke_width(2)))
        .map_err(e)?;
    if let Some(b) = baseline {
        chart
            .draw_series(LineSeries::new(
                [(-0.5, b), (rows.len().max(1) as f64 - 0.5, b)],
                GREY_LINE.stroke_width(2),
            ))
            .map_err(e)?;
    }
    Ok(())
}
