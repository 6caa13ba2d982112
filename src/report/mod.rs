//! The report of a run: figures (PNG and SVG) and `summary.md`, made from the run store alone.

pub mod figures;
pub mod html;
pub mod media;

use crate::design::{Design, Param};
use crate::run::{self, ParamResult, RunView};
use crate::store::{Evaluation, Store};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

type R = Result<(), String>;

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

fn e<E: std::fmt::Debug>(err: E) -> String {
    format!("{err:?}")
}

/// Draws a figure to `report/NAME.png` and `report/NAME.svg`.
fn both(
    dir: &Path,
    name: &str,
    size: (u32, u32),
    draw: &dyn Fn(DrawingArea<BitMapBackend, Shift>) -> R,
    draw_svg: &dyn Fn(DrawingArea<SVGBackend, Shift>) -> R,
) -> R {
    let png = dir.join(format!("{name}.png"));
    let svg = dir.join(format!("{name}.svg"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        draw(root.clone())?;
        root.present().map_err(e)?;
    }
    let root = SVGBackend::new(&svg, size).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    draw_svg(root.clone())?;
    root.present().map_err(e)
}

macro_rules! figure {
    ($dir:expr, $name:expr, $size:expr, $f:expr) => {
        both($dir, $name, $size, &|a| $f(a), &|a| $f(a))
    };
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
    let pad = ((hi - lo) * 0.08).max(1e-6 * hi.abs().max(1.0));
    (lo - pad, hi + pad)
}

fn unit_label(p: Param) -> String {
    let u = p.info().unit;
    if u == "—" {
        p.name()
    } else {
        format!("{} ({u})", p.name())
    }
}

/// Stage-1 score against value, one panel per parameter, with the baseline and the δ threshold.
fn stage1_panels<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    store: &Store,
    results: &[ParamResult],
    delta: f64,
) -> R {
    let n = results.len().max(1);
    let cols = (n as f64).sqrt().ceil() as usize;
    let rows = n.div_ceil(cols);
    let (title, body) = root.split_vertically(40);
    title
        .draw(&Text::new(
            format!("Stage 1: each parameter alone (MPPI). Grey: baseline; red: baseline + δ·|baseline|, δ = {delta}"),
            (10, 10),
            ("sans-serif", 20),
        ))
        .map_err(e)?;
    for (area, r) in body.split_evenly((rows, cols)).into_iter().zip(results) {
        let Ok(p) = Param::parse(&r.param) else {
            continue;
        };
        let evals = store.search(&format!("stage1/{}", r.param)).map_err(e)?;
        let pts: Vec<(f64, f64)> = evals
            .iter()
            .filter_map(|ev| ev.score.map(|s| (run::design_from_row(ev).get(p), s)))
            .collect();
        let failed: Vec<f64> = evals
            .iter()
            .filter(|ev| ev.score.is_none() && ev.status != "pending")
            .map(|ev| run::design_from_row(ev).get(p))
            .collect();
        let threshold = r.baseline_score + delta * r.baseline_score.abs();
        let (ylo, yhi) = range_of(pts.iter().map(|p| p.1).chain([r.baseline_score, threshold]));
        let info = p.info();
        let mut chart = ChartBuilder::on(&area)
            .margin(8)
            .caption(
                format!("{}{}", r.param, if r.active { " (active)" } else { "" }),
                ("sans-serif", 15),
            )
            .x_label_area_size(32)
            .y_label_area_size(58)
            .build_cartesian_2d(info.lo..info.hi, ylo..yhi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(unit_label(p))
            .y_desc("mean return")
            .x_labels(5)
            .y_labels(5)
            .label_style(("sans-serif", 11))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                [(info.lo, r.baseline_score), (info.hi, r.baseline_score)],
                GREY_LINE.stroke_width(2),
            ))
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                [(info.lo, threshold), (info.hi, threshold)],
                RED.stroke_width(1),
            ))
            .map_err(e)?;
        chart
            .draw_series(
                pts.iter()
                    .map(|&(x, y)| Circle::new((x, y), 4, BLUE.filled())),
            )
            .map_err(e)?;
        chart
            .draw_series(
                failed
                    .iter()
                    .map(|&x| Cross::new((x, ylo), 5, RED.stroke_width(2))),
            )
            .map_err(e)?;
    }
    Ok(())
}

/// Stage-2 score per evaluation and the best so far.
fn convergence<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    rows: &[Evaluation],
    baseline: Option<f64>,
    dims: &str,
) -> R {
    let pen = crate::search::penalty(&rows.iter().filter_map(|r| r.score).collect::<Vec<_>>());
    let scores: Vec<f64> = rows.iter().map(|r| r.score.unwrap_or(pen)).collect();
    let mut best = f64::NEG_INFINITY;
    let so_far: Vec<(f64, f64)> = scores
        .iter()
        .enumerate()
        .map(|(i, s)| {
            best = best.max(*s);
            ((i + 1) as f64, best)
        })
        .collect();
    let (ylo, yhi) = range_of(scores.iter().copied().chain(baseline));
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .caption(
            format!("Stage 2: Bayesian optimisation over {dims}"),
            // Long parameter lists get a smaller caption so they fit the figure's width.
            ("sans-serif", if dims.len() > 60 { 14 } else { 20 }),
        )
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(0.5..(rows.len().max(1) as f64 + 0.5), ylo..yhi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("evaluation")
        .y_desc("mean return")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    chart
        .draw_series(
            scores
                .iter()
                .enumerate()
                .map(|(i, s)| Circle::new(((i + 1) as f64, *s), 4, BLUE.filled())),
        )
        .map_err(e)?
        .label("each evaluation")
        .legend(|(x, y)| Circle::new((x, y), 4, BLUE.filled()));
    chart
        .draw_series(LineSeries::new(so_far, BLACK.stroke_width(2)))
        .map_err(e)?
        .label("best so far")
        .legend(|(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], BLACK));
    if let Some(b) = baseline {
        chart
            .draw_series(LineSeries::new(
                [(0.5, b), (rows.len().max(1) as f64 + 0.5, b)],
                GREY_LINE.stroke_width(2),
            ))
            .map_err(e)?
            .label("baseline hand")
            .legend(|(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], GREY_LINE));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(e)
}

/// One stage-3 cell: label, returns, rotations, drops, episodes.
type Cell = (String, Vec<f64>, Vec<f64>, usize, usize);

/// The stage-3 cells: (label, summary over the cell's episodes).
fn stage3_cells(store: &Store) -> Result<Vec<Cell>, String> {
    let mut out = Vec::new();
    for ctrl in ["mppi", "dial"] {
        for design in ["baseline", "best"] {
            let rows = store
                .search(&format!("stage3/{design}/{ctrl}"))
                .map_err(e)?;
            let eps: Vec<serde_json::Value> = rows
                .iter()
                .filter_map(|r| r.episodes.clone())
                .flat_map(|v| v.as_array().cloned().unwrap_or_default())
                .collect();
            let ret: Vec<f64> = eps.iter().filter_map(|e| e["return"].as_f64()).collect();
            let rot: Vec<f64> = eps
                .iter()
                .filter_map(|e| e["rotation_z_rad"].as_f64())
                .collect();
            let drops = eps
                .iter()
                .filter(|e| e["dropped"].as_bool() == Some(true))
                .count();
            out.push((
                format!("{} {design}", ctrl.to_uppercase()),
                ret,
                rot,
                drops,
                eps.len(),
            ));
        }
    }
    Ok(out)
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = crate::episode::MeanStd::of(v);
    (m.mean, m.std)
}

/// Writes every figure and `summary.md` into `dir/report/`.
pub fn write(store: &Store, dir: &Path) -> Result<(), String> {
    let cfg = &RunView::from_store(store)?;
    let best = &run::best_design(store, dir);
    let out = dir.join("report");
    std::fs::create_dir_all(&out).map_err(e)?;
    let results =
        run::stage1_results(store, &cfg.stage1.params, cfg.delta).map_err(|x| x.to_string())?;
    let cols = (results.len().max(1) as f64).sqrt().ceil() as u32;
    let rows_n = (results.len().max(1) as u32).div_ceil(cols);
    figure!(&out, "stage1", (330 * cols, 40 + 260 * rows_n), |a| {
        stage1_panels(a, store, &results, cfg.delta)
    })?;
    let rows2 = store.search("stage2").map_err(e)?;
    let base2 = store
        .get("stage2/baseline", 0)
        .map_err(e)?
        .and_then(|r| r.score);
    let active: Vec<String> = results
        .iter()
        .filter(|r| r.active)
        .map(|r| r.param.clone())
        .collect();
    let searched = if active.is_empty() {
        "the two most improved parameters".to_string()
    } else {
        active.join(", ")
    };
    figure!(&out, "convergence", (900, 560), |a| convergence(
        a, &rows2, base2, &searched
    ))?;
    let grid = store.search("grid/damping-friction").map_err(e)?;
    if !grid.is_empty() {
        figure!(&out, "damping_friction", (900, 720), |a| {
            figures::damping_friction(a, &grid)
        })?;
    }
    figure!(&out, "tip_damping", (900, 720), |a| figures::tip_damping(
        a, store
    ))?;
    figure!(&out, "fingertips", (1400, 420), |a| figures::fingertips(
        a, store
    ))?;
    figure!(&out, "importance", (1400, 520), |a| figures::importance(
        a, store, &results
    ))?;
    figure!(&out, "friction_objects", (1000, 680), |a| {
        figures::friction_objects(a, store)
    })?;
    let cells = stage3_cells(store)?;
    let paired = stage3_pairs(store)?;
    figure!(&out, "stage3", (1300, 560), |a| figures::stage3_paired(
        a, &paired
    ))?;
    std::fs::write(
        out.join("summary.md"),
        summary(store, cfg, &results, best, &cells)?,
    )
    .map_err(e)?;
    html::write(store, dir)
}

fn summary(
    store: &Store,
    cfg: &RunView,
    results: &[ParamResult],
    best: &Design,
    cells: &[Cell],
) -> Result<String, String> {
    let mut s = String::new();
    let all = store.all().map_err(e)?;
    let _ = writeln!(s, "# dexco codesign run ({} preset)\n", cfg.preset);
    let _ = writeln!(
        s,
        "{} evaluations ({} ok, {} failed, {} diverged), {:.0} s of evaluation time in all.\n",
        all.len(),
        all.iter().filter(|r| r.status == "ok").count(),
        all.iter().filter(|r| r.status == "failed").count(),
        all.iter().filter(|r| r.status == "diverged").count(),
        all.iter().filter_map(|r| r.wall_s).sum::<f64>()
    );
    let _ = writeln!(
        s,
        "## Stage 1: each parameter alone\n\nA parameter is active when its best mean return improves on the baseline's by at least δ = {} of |baseline|.\n",
        cfg.delta
    );
    let _ = writeln!(
        s,
        "| parameter | baseline return | best return | at value | improvement | active |\n|---|---|---|---|---|---|"
    );
    for r in results {
        let _ = writeln!(
            s,
            "| {} | {:.1} | {} | {} | {} | {} |",
            r.param,
            r.baseline_score,
            r.best_score
                .map(|v| format!("{v:.1}"))
                .unwrap_or_else(|| "—".into()),
            r.best_value
                .map(|v| format!("{v:.4}"))
                .unwrap_or_else(|| "—".into()),
            r.improvement
                .map(|v| format!("{:+.1}%", 100.0 * v))
                .unwrap_or_else(|| "—".into()),
            if r.active { "yes" } else { "no" }
        );
    }
    let _ = writeln!(
        s,
        "\n## Best design against the baseline\n\n| parameter | baseline | best |\n|---|---|---|"
    );
    let base = Design::baseline();
    let diff = best.differences();
    if diff.is_empty() {
        let _ = writeln!(s, "| (none: the baseline stayed best) | | |");
    }
    for (k, v) in &diff {
        let b = Param::parse(k).map(|p| base.get(p)).unwrap_or(f64::NAN);
        let _ = writeln!(s, "| {k} | {b} | {v:.4} |");
    }
    let _ = writeln!(
        s,
        "\n## Stage 3: held-out objects {:?}, seeds {:?}\n",
        cfg.stage3.objects, cfg.stage3.seeds
    );
    let _ = writeln!(
        s,
        "| controller, hand | return (mean ± std) | rotation_z rad (mean ± std) | drops |\n|---|---|---|---|"
    );
    for (label, ret, rot, drops, n) in cells {
        let (rm, rs) = mean_std(ret);
        let (om, os) = mean_std(rot);
        let _ = writeln!(
            s,
            "| {label} | {rm:.1} ± {rs:.1} | {om:.3} ± {os:.3} | {drops}/{n} |"
        );
    }
    let _ = writeln!(
        s,
        "\nFigures: `stage1.png`, `convergence.png`, `damping_friction.png`, `stage3.png` (and SVG). The best hand: `../best_design.toml`, `../best_scene.xml`."
    );
    Ok(s)
}

/// Stage 3's episodes of one controller paired by (object, seed): best − baseline.
#[derive(Debug, Clone, Default)]
pub struct Paired {
    pub controller: String,
    /// (object, seed, Δreturn, Δrotation_z rad) per pair.
    pub pairs: Vec<(String, u64, f64, f64)>,
}

/// The stage-3 pairs per controller (episodes without a partner are left out).
pub fn stage3_pairs(store: &Store) -> Result<Vec<Paired>, String> {
    let episodes = |design: &str, ctrl: &str| -> Result<Vec<serde_json::Value>, String> {
        Ok(store
            .search(&format!("stage3/{design}/{ctrl}"))
            .map_err(e)?
            .iter()
            .filter_map(|r| r.episodes.clone())
            .flat_map(|v| v.as_array().cloned().unwrap_or_default())
            .collect())
    };
    let key = |ep: &serde_json::Value| {
        (
            ep["object"].as_str().unwrap_or("").to_string(),
            ep["seed"].as_u64().unwrap_or(0),
        )
    };
    let mut out = Vec::new();
    for ctrl in ["mppi", "dial"] {
        let base = episodes("baseline", ctrl)?;
        let best = episodes("best", ctrl)?;
        let mut p = Paired {
            controller: ctrl.to_uppercase(),
            pairs: Vec::new(),
        };
        for b in &best {
            let Some(a) = base.iter().find(|a| key(a) == key(b)) else {
                continue;
            };
            let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
            let (object, seed) = key(b);
            p.pairs.push((
                object,
                seed,
                f(b, "return") - f(a, "return"),
                f(b, "rotation_z_rad") - f(a, "rotation_z_rad"),
            ));
        }
        out.push(p);
    }
    Ok(out)
}

/// The 97.5 % quantile of Student's t with `df` degrees of freedom (for 95 % intervals of small samples).
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        d if d <= 30 => T[d - 1],
        _ => 1.96,
    }
}

/// Mean and 95 % t-interval half-width of values (NaN half-width for fewer than two).
pub fn mean_ci(v: &[f64]) -> (f64, f64) {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (m, f64::NAN);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    (m, t975(n - 1) * (var / n as f64).sqrt())
}

/// Stage 3 as HTML: each cell's mean ± std, then the paired differences best − baseline per controller.
fn stage3_html(store: &Store) -> Result<String, String> {
    let mut h = String::from(
        "<table><tr><th>controller, hand</th><th>return (mean ± std)</th><th>rotation_z rad (mean ± std)</th><th>drops</th></tr>\n",
    );
    for (label, ret, rot, drops, n) in stage3_cells(store)? {
        let (rm, rs) = mean_std(&ret);
        let (om, os) = mean_std(&rot);
        let _ = writeln!(
            h,
            "<tr><td>{label}</td><td>{rm:.1} ± {rs:.1}</td><td>{om:.3} ± {os:.3}</td><td>{drops}/{n}</td></tr>"
        );
    }
    h.push_str("</table>\n<p>Paired differences best − baseline (same object and seed), mean with 95 % t-interval:</p>\n<table><tr><th>controller</th><th>pairs</th><th>Δ return</th><th>Δ rotation_z rad</th><th>verdict on rotation</th></tr>\n");
    for p in stage3_pairs(store)? {
        let dr: Vec<f64> = p.pairs.iter().map(|x| x.2).collect();
        let dz: Vec<f64> = p.pairs.iter().map(|x| x.3).collect();
        let (rm, rc) = mean_ci(&dr);
        let (zm, zc) = mean_ci(&dz);
        let verdict = if !zc.is_finite() {
            "too few pairs for an interval".to_string()
        } else if zm - zc > 0.0 {
            "best turns more (interval above 0)".into()
        } else if zm + zc < 0.0 {
            "best turns less (interval below 0)".into()
        } else {
            "no difference shown (interval spans 0)".into()
        };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{rm:+.1} ± {rc:.1}</td><td>{zm:+.3} ± {zc:.3}</td><td>{verdict}</td></tr>",
            p.controller,
            p.pairs.len()
        );
    }
    h.push_str("</table>\n");
    Ok(h)
}
