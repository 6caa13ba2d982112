//! The stage-1 figure: one panel per parameter, its search and its pick's confirmation against the baseline.

use super::{GREY_LINE, NAME_FONT, e, failed_marks, pair_count, range_of, score_name, tick};
use crate::design::Param;
use crate::protocol::SearchId;
use crate::report::{LABEL, R, TEXT, TITLE};
use crate::run::ParamResult;
use crate::run::RunRows;
use crate::store::EvalStatus;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Height of the stage-1 figure's heading (title, rule and key), px.
pub(crate) const STAGE1_HEAD: u32 = 180;

/// Height of one stage-1 panel, px (its width: the figure's, shared by the columns).
pub(crate) const STAGE1_PANEL_H: u32 = 370;

/// Columns of the stage-1 figure: two at the print width (three would leave a panel too narrow for its text).
pub(crate) fn stage1_columns(params: usize) -> usize {
    params.clamp(1, 2)
}

/// Stage 1, drawn from what decided it: each parameter's search (score against value on the search pairs, with
/// the baseline on those pairs) and its pick re-run on the confirmation pairs (the pick's confirmed mean and the
/// 95 % interval of its paired improvement, the baseline on those pairs, and the activity threshold δ·|baseline|
/// above it). A parameter is active when the diamond reaches the threshold and the interval clears the baseline.
pub(crate) fn stage1_panels<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    store: &RunRows,
    results: &[ParamResult],
    delta: f64,
) -> R {
    let n = results.len().max(1);
    let cols = stage1_columns(n);
    let rows = n.div_ceil(cols);
    let (head, body) = root.split_vertically(STAGE1_HEAD);
    head.draw(&Text::new(
        "Stage 1: each parameter alone (MPPI), the others at the baseline",
        (10, 6),
        ("sans-serif", TITLE),
    ))
    .map_err(e)?;
    // The rule that decided, in full: the threshold, the interval and Holm's correction.
    for (k, line) in [
        format!(
            "Active when, on fresh confirmation pairs raced against the baseline, the pick improves on it by ≥ δ·|baseline| (δ = {delta}),"
        ),
        format!(
            "the 95 % interval of the paired difference lies above 0, and its Wilcoxon p, Holm-adjusted across the {} parameters, is < 0.05.",
            results.iter().filter(|r| r.confirmed.is_some()).count()
        ),
    ]
    .iter()
    .enumerate()
    {
        head.draw(&Text::new(
            line.clone(),
            (10, 34 + 24 * k as i32),
            ("sans-serif", TEXT),
        ))
        .map_err(e)?;
    }
    // The key: what the search shows on the first line, what decided on the second.
    let conf = RGBColor(200, 90, 0);
    let key_font = ("sans-serif", TEXT);
    type Glyph<'g, DB> = &'g dyn Fn(&DrawingArea<DB, Shift>, i32, i32) -> R;
    let entries: [(i32, i32, Glyph<DB>, &str); 5] = [
        (
            10,
            112,
            &|h, x, y| {
                h.draw(&Circle::new((x + 8, y), 4, BLUE.mix(0.7).filled()))
                    .map_err(e)
            },
            "search evaluation",
        ),
        (
            230,
            112,
            &|h, x, y| {
                h.draw(&PathElement::new(
                    [(x, y), (x + 16, y)],
                    GREY_LINE.stroke_width(2),
                ))
                .map_err(e)
            },
            "baseline on the search pairs",
        ),
        (
            10,
            146,
            &|h, x, y| {
                h.draw(&PathElement::new(
                    [(x + 8, y - 8), (x + 8, y + 8)],
                    conf.stroke_width(3),
                ))
                .map_err(e)
            },
            "pick on the confirmation pairs: mean ◆, 95 % CI",
        ),
        (
            520,
            112,
            &|h, x, y| {
                h.draw(&PathElement::new(
                    [(x, y), (x + 6, y)],
                    conf.stroke_width(1),
                ))
                .map_err(e)?;
                h.draw(&PathElement::new(
                    [(x + 10, y), (x + 16, y)],
                    conf.stroke_width(1),
                ))
                .map_err(e)
            },
            "baseline on the confirmation pairs",
        ),
        (
            520,
            146,
            &|h, x, y| {
                h.draw(&PathElement::new(
                    [(x, y), (x + 16, y)],
                    RED.stroke_width(1),
                ))
                .map_err(e)
            },
            "threshold: + δ·|baseline|",
        ),
    ];
    for (x, y, glyph, text) in entries {
        glyph(&head, x, y)?;
        head.draw(&Text::new(text.to_string(), (x + 22, y - 10), key_font))
            .map_err(e)?;
    }
    for (area, r) in body.split_evenly((rows, cols)).into_iter().zip(results) {
        let Ok(p) = Param::parse(&r.param) else {
            continue;
        };
        let evals = store.search(SearchId::stage1(p));
        let pts: Vec<(f64, f64)> = evals
            .iter()
            .filter_map(|ev| ev.score.map(|s| (ev.design.get(p), s)))
            .collect();
        let failed: Vec<f64> = evals
            .iter()
            .filter(|ev| ev.score.is_none() && ev.status != EvalStatus::Pending)
            .map(|ev| ev.design.get(p))
            .collect();
        let search_pairs = evals.iter().find_map(pair_count).unwrap_or(0);
        let decided = match (&r.confirmed, r.confirmed_baseline, r.best_value) {
            (Some(d), Some(cb), Some(x)) if d.mean.is_finite() => Some((d, cb, x)),
            _ => None,
        };
        let mut ys: Vec<f64> = pts.iter().map(|p| p.1).chain([r.baseline_score]).collect();
        if let Some((d, cb, _)) = decided {
            ys.extend([
                cb,
                cb + d.ci_lo,
                cb + d.ci_hi,
                cb + d.mean,
                cb + delta * cb.abs(),
            ]);
        }
        let (ylo, yhi) = range_of(ys.into_iter());
        let info = p.info();
        let (stats, plot) = area.split_vertically(80);
        stats
            .draw(&Text::new(
                format!(
                    "{} — {}",
                    r.param,
                    if r.active {
                        "active"
                    } else if decided.is_some() {
                        "not active"
                    } else {
                        "not confirmed"
                    }
                ),
                (12, 6),
                (NAME_FONT, LABEL).into_font().style(FontStyle::Bold),
            ))
            .map_err(e)?;
        let lines = [
            format!(
                "{} designs × {search_pairs} search pairs; pick {}",
                pts.len() + failed.len(),
                r.best_value.map(|v| tick(&v)).unwrap_or_else(|| "—".into())
            ),
            match decided {
                Some((d, _, _)) => format!(
                    "confirmed {:+.3} [{}], n = {}{}",
                    d.mean,
                    crate::stats::interval_shown(
                        d.ci_lo,
                        d.ci_hi,
                        crate::stats::why_uncomputable(d),
                        |x| format!("{x:+.3}")
                    ),
                    d.n,
                    r.p_holm
                        .map(|p| format!(", Holm p {p:.3}"))
                        .unwrap_or_default()
                ),
                None => "the pick was not confirmed".into(),
            },
        ];
        for (k, line) in lines.into_iter().enumerate() {
            stats
                .draw(&Text::new(
                    line,
                    (12, 32 + 22 * k as i32),
                    ("sans-serif", TEXT),
                ))
                .map_err(e)?;
        }
        let unit = info.unit;
        let mut chart = ChartBuilder::on(&plot)
            .margin(8)
            .margin_right(16)
            .x_label_area_size(52)
            .y_label_area_size(76)
            .build_cartesian_2d(info.lo..info.hi, ylo..yhi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(if unit == "—" {
                "value (no unit)".to_string()
            } else {
                format!("value ({unit})")
            })
            .y_desc(score_name(evals))
            .x_labels(5)
            .y_labels(6)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", TEXT))
            .axis_desc_style(("sans-serif", TEXT))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                [(info.lo, r.baseline_score), (info.hi, r.baseline_score)],
                GREY_LINE.stroke_width(2),
            ))
            .map_err(e)?;
        chart
            .draw_series(
                pts.iter()
                    .map(|&(x, y)| Circle::new((x, y), 4, BLUE.mix(0.7).filled())),
            )
            .map_err(e)?;
        failed_marks(&mut chart, &failed, ylo)?;
        if let Some((d, cb, x)) = decided {
            chart
                .draw_series(DashedLineSeries::new(
                    [(info.lo, cb), (info.hi, cb)],
                    6,
                    5,
                    conf.stroke_width(1),
                ))
                .map_err(e)?;
            let threshold = cb + delta * cb.abs();
            chart
                .draw_series(LineSeries::new(
                    [(info.lo, threshold), (info.hi, threshold)],
                    RED.stroke_width(1),
                ))
                .map_err(e)?;
            if d.ci_lo.is_finite() {
                chart
                    .draw_series(LineSeries::new(
                        [(x, cb + d.ci_lo), (x, cb + d.ci_hi)],
                        conf.stroke_width(3),
                    ))
                    .map_err(e)?;
            }
            let (dx, dy) = ((info.hi - info.lo) * 0.015, (yhi - ylo) * 0.025);
            let m = cb + d.mean;
            chart
                .draw_series([Polygon::new(
                    vec![(x - dx, m), (x, m + dy), (x + dx, m), (x, m - dy)],
                    conf.filled(),
                )])
                .map_err(e)?;
        }
    }
    Ok(())
}
