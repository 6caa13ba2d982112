//! Fig. 4: the score against each finger's fingertip length, one panel per finger.

use super::{GREY_LINE, NAME_FONT, e, failed_marks, note, pair_count, range_of, score_name, tick};
use crate::design::{FingerName, Param};
use crate::protocol::{SearchId, Stage1Of};
use crate::report::{LABEL, R, TEXT};
use crate::run::RunRows;
use crate::store::Evaluation;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Fig. 4: one panel per finger, the score against `tip_length_scale.<finger>` (the other fingers and every
/// other parameter at the baseline), from the finger's own sweep (`fingertips/…`) and any stage-1 search of
/// it, all on stage 1's pairs, so the baseline (grey line and diamond at 1) is the paired reference.
pub fn fingertips<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, store: &RunRows) -> R {
    let base_row = store.get(SearchId::Stage1(Stage1Of::Baseline), 0);
    let base = base_row.and_then(|r| r.score);
    let (title, body) = root.split_vertically(44);
    let fingers = hand_fingers(store);
    let swept: Vec<Vec<Evaluation>> = fingers.iter().map(|&f| swept_rows(store, f)).collect();
    let score = score_name(
        &swept
            .iter()
            .flatten()
            .cloned()
            .chain(base_row.cloned())
            .collect::<Vec<_>>(),
    );
    title
        .draw(&Text::new(
            format!(
                "Fig. 4: each fingertip's length alone (MPPI; each point the mean of {} of stage 1's pairs; grey: baseline)",
                base_row.and_then(pair_count).unwrap_or(0)
            ),
            (10, 10),
            ("sans-serif", TEXT),
        ))
        .map_err(e)?;
    let (ylo, yhi) = range_of(swept.iter().flatten().filter_map(|r| r.score).chain(base));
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
            .caption(p.name(), (NAME_FONT, LABEL))
            .x_label_area_size(52)
            .y_label_area_size(80)
            .build_cartesian_2d(info.lo..info.hi, ylo..yhi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("length scale (× the original)")
            .y_desc(score)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", TEXT))
            .axis_desc_style(("sans-serif", TEXT))
            .draw()
            .map_err(e)?;
        let mut line = pts.clone();
        if let Some(b) = base {
            chart
                .draw_series(LineSeries::new([(info.lo, b), (info.hi, b)], GREY_LINE))
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Polygon::new(
                    {
                        let (dx, dy) = (0.04, (yhi - ylo) * 0.025);
                        vec![(1.0 - dx, b), (1.0, b + dy), (1.0 + dx, b), (1.0, b - dy)]
                    },
                    GREY_LINE.filled(),
                )))
                .map_err(e)?;
            line.push((1.0, b));
        }
        line.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart.draw_series(LineSeries::new(line, blue)).map_err(e)?;
        chart
            .draw_series(pts.iter().map(|&q| Circle::new(q, 4, blue.filled())))
            .map_err(e)?;
        failed_marks(&mut chart, &failed, ylo)?;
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

/// Rows and columns of a grid of `n` panels, about square (four fingers: 2 × 2; five: 2 × 3).
fn panel_grid(n: usize) -> (usize, usize) {
    let cols = (1..=n.max(1)).find(|c| c * c >= n).unwrap_or(1);
    (n.max(1).div_ceil(cols), cols)
}

/// The fingers of the run's hand: those of its stage-1 baseline row's design (a stored design holds every
/// finger of its hand), else the built-in hand's.
fn hand_fingers(store: &RunRows) -> Vec<FingerName> {
    store
        .get(SearchId::Stage1(Stage1Of::Baseline), 0)
        .map(|r| r.design.space().fingers)
        .unwrap_or_else(|| crate::design::DesignSpace::allegro().fingers)
}

/// The done rows that swept finger `f`'s length: its own sweep's, then its stage-1 search's.
fn swept_rows(store: &RunRows, f: FingerName) -> Vec<Evaluation> {
    let p = Param::TipLengthScale(f);
    store
        .search(SearchId::Fingertips(f))
        .iter()
        .chain(store.search(SearchId::stage1(p)))
        .filter(|r| r.status.is_done())
        .cloned()
        .collect()
}

/// Whether Fig. 4 has anything to draw: some finger's length swept (its own sweep or a stage-1 search).
pub fn fingertips_drawn(store: &RunRows) -> bool {
    hand_fingers(store)
        .into_iter()
        .any(|f| !swept_rows(store, f).is_empty())
}
