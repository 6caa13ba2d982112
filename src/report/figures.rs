//! The paper's figures of a run, from the store alone: Fig. 1 (damping × friction), Fig. 2 (fingertip length ×
//! contact time constant), Fig. 4 (per-finger length sweeps), parameter importance, the friction study per
//! object and shape, and stage 3's paired differences. A figure drawn from fewer points than it needs says so.

use super::{Paired, R, e, mean_ci, ramp};
use crate::design::{Finger, Param};
use crate::run::{self, ParamResult};
use crate::scene::{ObjectSpec, Shape};
use crate::store::{EvalStatus, Evaluation, Store};
use plotters::coord::Shift;
use plotters::prelude::*;

const FAILED: RGBColor = RGBColor(190, 190, 190);

/// A note in red-brown at the top of an area, for figures drawn from too few points.
fn note<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str, y: i32) -> R {
    area.draw(&Text::new(
        text.to_string(),
        (12, y),
        ("sans-serif", 15).into_font().color(&RGBColor(150, 60, 0)),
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
    xlabel: &str,
    ylabel: &str,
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
    let (plot, legend) = root.split_horizontally(root.dim_in_pixel().0.saturating_sub(120));
    let scores: Vec<f64> = cells.iter().filter_map(|c| c.score).collect();
    let lo = scores.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let (nx, ny) = (xs.len().max(1), ys.len().max(1));
    let mut chart = ChartBuilder::on(&plot)
        .margin(15)
        .caption(title, ("sans-serif", 19))
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..nx as f64, 0f64..ny as f64)
        .map_err(e)?;
    let fmt = |v: f64| {
        if v.abs() >= 10.0 {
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
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(e)?;
    let cell_px =
        (plot.dim_in_pixel().0 as f64 / nx as f64).min(plot.dim_in_pixel().1 as f64 / ny as f64);
    let font = (cell_px / 5.0).clamp(10.0, 22.0) as u32;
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
            (Some(s), Some(t)) => (format!("{s:.0}"), if t < 0.6 { WHITE } else { BLACK }),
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
    // The colour scale: exactly the data's range.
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
    let small = ("sans-serif", 13);
    if !scores.is_empty() {
        legend
            .draw(&Text::new(format!("{hi:.0}"), (50, top - 6), small))
            .map_err(e)?;
        legend
            .draw(&Text::new(format!("{lo:.0}"), (50, bottom - 6), small))
            .map_err(e)?;
    }
    legend
        .draw(&Text::new("mean return", (5, 30), small))
        .map_err(e)?;
    let failed = cells.iter().filter(|c| c.score.is_none()).count();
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
            let d = run::design_from_row(r);
            GridCell {
                x: d.joint_damping,
                y: d.tip_friction,
                score: r.score,
            }
        })
        .collect();
    grid_heatmap(
        root,
        "Fig. 1: joint damping × fingertip friction (MPPI mean return)",
        "joint_damping (N·m·s/rad)",
        "tip_friction",
        &cells,
    )
}

/// A scatter of designs on two parameters, coloured by score, failed ones marked ×.
fn scatter_by_score<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    (px, py): (Param, Param),
    points: &[(f64, f64, Option<f64>)],
) -> R {
    let (xi, yi) = (px.info(), py.info());
    let scores: Vec<f64> = points.iter().filter_map(|p| p.2).collect();
    let lo = scores.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut chart = ChartBuilder::on(area)
        .margin(15)
        .caption(title, ("sans-serif", 18))
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(xi.lo..xi.hi, yi.lo..yi.hi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(super::unit_label(px))
        .y_desc(super::unit_label(py))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    chart
        .draw_series(points.iter().filter_map(|&(x, y, s)| {
            s.map(|s| Circle::new((x, y), 9, ramp((s - lo) / span).filled()))
        }))
        .map_err(e)?;
    chart
        .draw_series(
            points
                .iter()
                .filter(|p| p.2.is_none())
                .map(|&(x, y, _)| Cross::new((x, y), 7, BLACK.stroke_width(2))),
        )
        .map_err(e)?;
    chart
        .draw_series(points.iter().filter_map(|&(x, y, s)| {
            s.map(|s| {
                Text::new(
                    format!("{s:.0}"),
                    (x, y),
                    ("sans-serif", 12).into_font().color(&BLACK),
                )
            })
        }))
        .map_err(e)?;
    if !scores.is_empty() {
        area.draw(&Text::new(
            format!("colour: mean return {lo:.0} (dark) … {hi:.0} (yellow); × failed"),
            (80, area.dim_in_pixel().1 as i32 - 18),
            ("sans-serif", 13),
        ))
        .map_err(e)?;
    }
    Ok(())
}

/// Fig. 2: fingertip length scale × contact time constant, from every stored design that varies them (stage 2,
/// and the stage-1 sweeps of each, the other at baseline).
pub fn tip_damping<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, store: &Store) -> R {
    let (px, py) = (Param::TipLengthScaleAll, Param::TipSolrefTimeconst);
    let mut points = Vec::new();
    let mut n2 = 0;
    for search in [
        "stage2",
        "stage1/tip_length_scale",
        "stage1/tip_solref_timeconst",
    ] {
        for r in store.search(search).map_err(e)? {
            if r.status == EvalStatus::Pending || (search == "stage2" && r.search != "stage2") {
                continue;
            }
            if search == "stage2" {
                n2 += 1;
            }
            let d = run::design_from_row(&r);
            points.push((d.get(px), d.get(py), r.score));
        }
    }
    let (body, foot) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(40));
    scatter_by_score(
        &body,
        "Fig. 2: fingertip length scale × fingertip contact time constant",
        (px, py),
        &points,
    )?;
    let varied_x = points.iter().any(|p| (p.0 - 1.0).abs() > 1e-9);
    let varied_y = points.iter().any(|p| (p.1 - 0.02).abs() > 1e-9);
    let text = if points.len() < 6 || !varied_x || !varied_y {
        format!(
            "Only {} designs ({} from stage 2), {}: too few to read a joint effect.",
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
            "{} designs: {} from stage 2 (other active parameters vary too), the rest stage-1 sweeps of one parameter.",
            points.len(),
            n2
        )
    };
    note(&foot, &text, 10)
}

/// Fig. 4: one panel per finger, stage-1 score against `tip_length_scale.<finger>`.
pub fn fingertips<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, store: &Store) -> R {
    let base = store
        .get("stage1/baseline", 0)
        .map_err(e)?
        .and_then(|r| r.score);
    let fingers = [
        ("ff", Param::TipLengthScale(Finger::Ff)),
        ("mf", Param::TipLengthScale(Finger::Mf)),
        ("rf", Param::TipLengthScale(Finger::Rf)),
        ("th", Param::TipLengthScale(Finger::Th)),
    ];
    let (title, body) = root.split_vertically(40);
    title
        .draw(&Text::new(
            "Fig. 4: each fingertip's length alone (stage 1, MPPI mean return; grey: baseline)",
            (10, 10),
            ("sans-serif", 19),
        ))
        .map_err(e)?;
    let swept: Vec<Vec<Evaluation>> = fingers
        .iter()
        .map(|(f, _)| store.search(&format!("stage1/tip_length_scale.{f}")))
        .collect::<Result<_, _>>()
        .map_err(e)?;
    let all_scores = swept.iter().flatten().filter_map(|r| r.score).chain(base);
    let (ylo, yhi) = super::range_of(all_scores);
    for (area, ((f, p), rows)) in body
        .split_evenly((1, 4))
        .into_iter()
        .zip(fingers.iter().zip(&swept))
    {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| r.score.map(|s| (run::design_from_row(r).get(*p), s)))
            .collect();
        let mut chart = ChartBuilder::on(&area)
            .margin(12)
            .caption(format!("tip_length_scale.{f}"), ("sans-serif", 16))
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.5f64..2.5, ylo..yhi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("length scale")
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(e)?;
        if let Some(b) = base {
            chart
                .draw_series(LineSeries::new([(0.5, b), (2.5, b)], super::GREY_LINE))
                .map_err(e)?;
        }
        let mut sorted = pts.clone();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(sorted, RGBColor(31, 119, 180)))
            .map_err(e)?;
        chart
            .draw_series(
                pts.iter()
                    .map(|&q| Circle::new(q, 4, RGBColor(31, 119, 180).filled())),
            )
            .map_err(e)?;
        if pts.len() < 3 {
            note(
                &area,
                &format!(
                    "{} points: {}",
                    pts.len(),
                    if pts.is_empty() {
                        format!("no sweep (add tip_length_scale.{f} to stage1.params)")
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

/// Standardised least-squares coefficients of score on the parameters (each scaled to [0, 1] over its
/// range) with their standard errors; None when there are not more points than coefficients.
fn regression(x: &[Vec<f64>], y: &[f64]) -> Option<Vec<(f64, f64)>> {
    let (n, k) = (y.len(), x.first()?.len() + 1);
    if n <= k {
        return None;
    }
    // Normal equations with an intercept: (XᵀX) β = Xᵀy, solved by Gauss–Jordan with partial pivoting.
    let row = |i: usize| {
        std::iter::once(1.0)
            .chain(x[i].iter().copied())
            .collect::<Vec<f64>>()
    };
    let mut a = vec![vec![0.0; 2 * k]; k];
    let mut b = vec![0.0; k];
    for (i, &yi) in y.iter().enumerate() {
        let r = row(i);
        for p in 0..k {
            b[p] += r[p] * yi;
            for q in 0..k {
                a[p][q] += r[p] * r[q];
            }
        }
    }
    for (p, a_row) in a.iter_mut().enumerate() {
        a_row[k + p] = 1.0;
    }
    for c in 0..k {
        let piv = (c..k).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[piv][c].abs() < 1e-12 {
            return None;
        }
        a.swap(c, piv);
        let d = a[c][c];
        a[c].iter_mut().for_each(|v| *v /= d);
        for r in 0..k {
            if r != c {
                let f = a[r][c];
                let src = a[c].clone();
                a[r].iter_mut().zip(&src).for_each(|(v, s)| *v -= f * s);
            }
        }
    }
    let inv: Vec<Vec<f64>> = a.iter().map(|r| r[k..].to_vec()).collect();
    let beta: Vec<f64> = (0..k)
        .map(|p| (0..k).map(|q| inv[p][q] * b[q]).sum())
        .collect();
    let rss: f64 = (0..n)
        .map(|i| {
            let r = row(i);
            let fit: f64 = (0..k).map(|p| r[p] * beta[p]).sum();
            (y[i] - fit).powi(2)
        })
        .sum();
    let s2 = rss / (n - k) as f64;
    Some((1..k).map(|p| (beta[p], (s2 * inv[p][p]).sqrt())).collect())
}

/// Parameter importance: stage 1's relative improvement per parameter (one design's mean over the stage's
/// episodes, no interval), and stage 2's least-squares effect of each active parameter across its range with
/// a 95 % t-interval (the method named on the figure).
pub fn importance<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    store: &Store,
    results: &[ParamResult],
) -> R {
    let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
    // Stage 1.
    let vals: Vec<(String, f64)> = results
        .iter()
        .map(|r| (r.param.clone(), 100.0 * r.improvement.unwrap_or(f64::NAN)))
        .collect();
    hbars(
        &left,
        "Stage 1: best improvement over the baseline (%), one parameter at a time",
        &vals
            .iter()
            .map(|(n, v)| (n.clone(), *v, f64::NAN))
            .collect::<Vec<_>>(),
        "improvement of mean return (%)",
    )?;
    // Stage 2: regression of score on the searched parameters, scaled to [0, 1].
    let rows: Vec<Evaluation> = store
        .search("stage2")
        .map_err(e)?
        .into_iter()
        .filter(|r| r.search == "stage2" && r.score.is_some())
        .collect();
    // The parameters stage 2 searched: the active ones, else the two most improved (as the pipeline does).
    let mut ranked: Vec<&ParamResult> = results.iter().collect();
    ranked.sort_by(|a, b| {
        b.improvement
            .unwrap_or(f64::NEG_INFINITY)
            .total_cmp(&a.improvement.unwrap_or(f64::NEG_INFINITY))
    });
    let active: Vec<&ParamResult> = results.iter().filter(|r| r.active).collect();
    let searched = if active.is_empty() {
        ranked.into_iter().take(2).collect()
    } else {
        active
    };
    let params: Vec<Param> = searched
        .iter()
        .filter_map(|r| Param::parse(&r.param).ok())
        .collect();
    let x: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            let d = run::design_from_row(r);
            params
                .iter()
                .map(|p| {
                    let i = p.info();
                    (d.get(*p) - i.lo) / (i.hi - i.lo)
                })
                .collect()
        })
        .collect();
    let y: Vec<f64> = rows.iter().filter_map(|r| r.score).collect();
    match regression(&x, &y) {
        Some(coef) => {
            let df = y.len() - params.len() - 1;
            let t = super::t975(df);
            let bars: Vec<(String, f64, f64)> = params
                .iter()
                .zip(&coef)
                .map(|(p, (b, se))| (p.name(), *b, t * se))
                .collect();
            hbars(
                &right,
                &format!(
                    "Stage 2: least-squares effect over each range, 95 % interval ({} designs)",
                    y.len()
                ),
                &bars,
                "Δ mean return from range low to high",
            )
        }
        None => {
            right
                .draw(&Text::new(
                    "Stage 2: least-squares effects",
                    (15, 15),
                    ("sans-serif", 16),
                ))
                .map_err(e)?;
            note(
                &right,
                &format!(
                    "{} scored designs for {} parameters: too few for a regression (needs more than {}).",
                    y.len(),
                    params.len(),
                    params.len() + 1
                ),
                60,
            )
        }
    }
}

/// Horizontal bars with optional ± half-widths.
fn hbars<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    bars: &[(String, f64, f64)],
    xlabel: &str,
) -> R {
    let (lo, hi) = super::range_of(bars.iter().flat_map(|(_, v, h)| {
        let h = if h.is_finite() { *h } else { 0.0 };
        [v - h, v + h, 0.0]
    }));
    let n = bars.len().max(1);
    let names: Vec<String> = bars.iter().map(|b| b.0.clone()).collect();
    let mut chart = ChartBuilder::on(area)
        .margin(15)
        .caption(title, ("sans-serif", 15))
        .x_label_area_size(40)
        .y_label_area_size(150)
        .build_cartesian_2d(lo..hi, -0.5..(n as f64 - 0.5))
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(n * 2 + 1)
        .y_label_formatter(&|y| {
            if (y - y.round()).abs() < 1e-6 {
                names.get(y.round() as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_desc(xlabel)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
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
                    Rectangle::new([(0.0, y - 0.3), (b.1, y + 0.3)], c.filled())
                }),
        )
        .map_err(e)?;
    chart
        .draw_series(
            bars.iter()
                .enumerate()
                .filter(|(_, b)| b.2.is_finite())
                .map(|(i, b)| {
                    let y = i as f64;
                    PathElement::new([(b.1 - b.2, y), (b.1 + b.2, y)], BLACK.stroke_width(2))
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

/// Least-squares slope of y on x.
fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return f64::NAN;
    }
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx > 0.0 { sxy / sxx } else { f64::NAN }
}

/// Per-object results of the fingertip friction sweep: (object, shape, object friction, [(tip friction, return)]).
pub type FrictionSeries = (String, &'static str, f64, Vec<(f64, f64)>);

/// The stage-1 `tip_friction` sweep split by object.
pub fn friction_series(store: &Store) -> Result<Vec<FrictionSeries>, String> {
    let rows = store.search("stage1/tip_friction").map_err(e)?;
    let mut out: Vec<FrictionSeries> = Vec::new();
    for r in rows.iter().filter(|r| r.status == EvalStatus::Ok) {
        let mu = run::design_from_row(r).tip_friction;
        for ep in r
            .episodes
            .as_ref()
            .and_then(|v| v.as_array())
            .into_iter()
            .flatten()
        {
            let (Some(name), Some(ret)) = (ep["object"].as_str(), ep["return"].as_f64()) else {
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
            out[i].3.push((mu, ret));
        }
    }
    for s in &mut out {
        s.3.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(out)
}

/// The friction study per object (lines coloured by shape) with each object's least-squares slope.
pub fn friction_objects<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, store: &Store) -> R {
    let series = friction_series(store)?;
    let (body, foot) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(70));
    let (ylo, yhi) = super::range_of(series.iter().flat_map(|s| s.3.iter().map(|p| p.1)));
    let info = Param::TipFriction.info();
    let mut chart = ChartBuilder::on(&body)
        .margin(15)
        .caption(
            "Fingertip friction per object (stage 1, one episode per object and design)",
            ("sans-serif", 18),
        )
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(info.lo..info.hi, ylo..yhi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("tip_friction")
        .y_desc("episode return")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    let colour = |shape: &str| match shape {
        "cube" => RGBColor(31, 119, 180),
        "cylinder" => RGBColor(255, 127, 14),
        "prism" => RGBColor(44, 160, 44),
        _ => RGBColor(100, 100, 100),
    };
    let mut up = 0;
    for (name, shape, mu, pts) in &series {
        let c = colour(shape);
        let k = slope(pts);
        if k > 0.0 {
            up += 1;
        }
        chart
            .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
            .map_err(e)?
            .label(format!(
                "{name} ({shape}, μ {mu:.2}): slope {k:+.0} per unit friction"
            ))
            .legend(move |(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], c.stroke_width(2)));
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
            .map_err(e)?;
    }
    if !series.is_empty() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(e)?;
    }
    let shapes: std::collections::BTreeSet<&str> = series.iter().map(|s| s.1).collect();
    let points = series.first().map(|s| s.3.len()).unwrap_or(0);
    let verdict = format!(
        "Return rises with fingertip friction on {up} of {} objects ({} shapes: {}).{}",
        series.len(),
        shapes.len(),
        shapes.iter().copied().collect::<Vec<_>>().join(", "),
        if series.len() < 3 || points < 4 || shapes.len() < 3 {
            format!(
                " Only {} objects × {points} friction values: too few to test the paper's claim for every shape.",
                series.len()
            )
        } else {
            String::new()
        }
    );
    note(&foot, &verdict, 10)
}

/// Stage 3: paired differences best − baseline per controller, each pair a dot, mean with 95 % t-interval.
pub fn stage3_paired<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, paired: &[Paired]) -> R {
    let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
    for (area, (title, pick)) in [left, right].iter().zip([
        ("Δ return, best − baseline", 2usize),
        ("Δ rotation_z (rad), best − baseline", 3usize),
    ]) {
        let values: Vec<Vec<f64>> = paired
            .iter()
            .map(|p| {
                p.pairs
                    .iter()
                    .map(|x| if pick == 2 { x.2 } else { x.3 })
                    .collect()
            })
            .collect();
        let cis: Vec<(f64, f64)> = values.iter().map(|v| mean_ci(v)).collect();
        let (lo, hi) = super::range_of(
            values
                .iter()
                .flatten()
                .copied()
                .chain(cis.iter().flat_map(|(m, c)| {
                    let c = if c.is_finite() { *c } else { 0.0 };
                    [m - c, m + c]
                }))
                .chain([0.0]),
        );
        let n = paired.len().max(1);
        let names: Vec<String> = paired
            .iter()
            .map(|p| format!("{} ({} pairs)", p.controller, p.pairs.len()))
            .collect();
        let mut chart = ChartBuilder::on(area)
            .margin(15)
            .caption(format!("Stage 3: {title}"), ("sans-serif", 17))
            .x_label_area_size(40)
            .y_label_area_size(75)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), lo..hi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n * 2 + 1)
            .x_label_formatter(&|x| {
                if (x - x.round()).abs() < 1e-6 {
                    names.get(x.round() as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new([(-0.5, 0.0), (n as f64 - 0.5, 0.0)], BLACK))
            .map_err(e)?;
        for (i, (v, (m, c))) in values.iter().zip(&cis).enumerate() {
            let x = i as f64;
            chart
                .draw_series(v.iter().enumerate().map(|(j, &d)| {
                    let jitter = (j as f64 / v.len().max(1) as f64 - 0.5) * 0.2;
                    Circle::new((x - 0.15 + jitter, d), 4, RGBColor(120, 120, 120).filled())
                }))
                .map_err(e)?;
            if m.is_finite() {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (x + 0.15, *m),
                        6,
                        RGBColor(214, 39, 40).filled(),
                    )))
                    .map_err(e)?;
            }
            if c.is_finite() {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        [(x + 0.15, m - c), (x + 0.15, m + c)],
                        RGBColor(214, 39, 40).stroke_width(2),
                    )))
                    .map_err(e)?;
            }
        }
        let few = paired.iter().any(|p| p.pairs.len() < 5);
        if few {
            note(
                area,
                "Fewer than 5 pairs per controller: the interval (red) is wide or absent.",
                area.dim_in_pixel().1 as i32 - 22,
            )?;
        }
    }
    Ok(())
}
