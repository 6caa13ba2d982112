//! The friction study: the score against fingertip friction per object and shape, with each object's slope.

use super::{e, legend, note, range_of, score_name, tick, wrap};
use crate::design::Param;
use crate::protocol::SearchId;
use crate::report::{LABEL, R, TEXT};
use crate::run::RunRows;
use crate::scene::{ObjectSpec, Shape};
use crate::store::EvalStatus;
use plotters::coord::Shift;
use plotters::prelude::*;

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
pub fn friction_series(store: &RunRows) -> (Vec<FrictionSeries>, &'static str) {
    let rows = store.search(SearchId::stage1(Param::TipFriction));
    let score = score_name(rows);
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
    (out, score)
}

/// The friction study per object (lines coloured by shape): the run's objective against fingertip friction, each
/// object's least-squares slope with its 95 % interval and n, and how many slopes are shown above zero.
pub fn friction_objects<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, store: &RunRows) -> R {
    let (series, score) = friction_series(store);
    let (body, foot) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(80));
    let fits: Vec<Vec<(f64, f64)>> = series.iter().map(|s| fit_line(&s.3)).collect();
    let (ylo, yhi) = range_of(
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
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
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
pub fn friction_objects_drawn(store: &RunRows) -> bool {
    friction_series(store).0.iter().any(|s| !s.3.is_empty())
}
