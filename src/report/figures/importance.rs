//! Parameter importance: the stage-2 surrogate's Sobol' indices and length-scales and stage 1's confirmed
//! improvements, as horizontal bars with their intervals.

use super::{Chart, NAME_FONT, e, note, range_of, tick, vertical_reference, wrap};
use crate::protocol::SearchId;
use crate::report::{LABEL, R, ReportError, TEXT, TITLE};
use crate::run::RunRows;
use crate::run::{self, ParamResult};
use crate::sensitivity::{HALF_SAMPLE_REFITS, SurrogateImportance, surrogate_importance};
use crate::store::Evaluation;
use plotters::coord::Shift;
use plotters::prelude::*;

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
pub fn stage2_importance(store: &RunRows) -> Stage2Importance {
    let rows: Vec<Evaluation> = store
        .search(SearchId::Stage2)
        .iter()
        .filter(|r| r.status.is_done())
        .cloned()
        .collect();
    let params = store
        .dimensions(SearchId::Stage2)
        .params()
        .into_iter()
        .enumerate()
        .map(|(j, p)| p.map(|p| p.name()).unwrap_or_else(|| format!("x{j}")))
        .collect();
    let (xs, scores, ses) = run::training_data(&rows);
    let result = surrogate_importance(&xs, &scores, &ses, HALF_SAMPLE_REFITS, 0);
    Stage2Importance { params, result }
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
        vertical_reference(&mut chart, 0.0, params.len())?;
        vertical_reference(&mut chart, 1.0, params.len())?;
    }
    Ok(())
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
        .x_label_formatter(&tick)
        .label_style(("sans-serif", TEXT))
        .axis_desc_style(("sans-serif", TEXT))
        .draw()
        .map_err(e)?;
    vertical_reference(&mut chart, 1.0, n)?;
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
) -> Result<Chart<'a, DB>, ReportError> {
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
        .x_label_formatter(&tick)
        .x_desc(xlabel)
        .light_line_style(WHITE.mix(0.0))
        .label_style((NAME_FONT, TEXT))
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
    let (lo, hi) = range_of(bars.iter().flat_map(|b| [b.1, b.2, b.3, 0.0]));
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
