//! The forest plot of the claims: one panel per hypothesis, one row per cell, the estimate
//! with its 95 % interval (green: holds, red: fails, grey: undecided; filled when the verdict
//! survives Holm's correction) and each start's own estimate as a small hollow dot.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::claims::{ClaimRow, Claims, Hypothesis, Verdict};

/// Draws the forest plot of `hypotheses` over the cells `cells` (labelled `labels`) to `path`.
pub fn forest(
    claims: &Claims,
    hypotheses: &[Hypothesis],
    cells: &[String],
    labels: &[String],
    path: &Path,
) -> Result<(), String> {
    let n = cells.len();
    let panels = hypotheses.len().max(1);
    let (pw, lw) = (420u32, 200u32);
    let h = (80 + 24 * n) as u32;
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (lw + pw * panels as u32, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut rest = root.clone();
        for (panel, &hyp) in hypotheses.iter().enumerate() {
            let width = if panel == 0 { lw + pw } else { pw };
            let (area, r) = rest.split_horizontally(width);
            rest = r;
            let rows: Vec<Option<&ClaimRow>> = cells
                .iter()
                .map(|c| {
                    claims
                        .rows
                        .iter()
                        .find(|r| r.hypothesis == hyp && &r.cell == c)
                })
                .collect();
            let label_area = (panel == 0).then_some((labels, lw));
            draw_panel(&area, hyp, &rows, label_area)?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    crate::io::write_atomic(path, svg.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))
}

/// The chart of one panel: differences across, rows (the first at the top) down.
type Panel<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws the panel of `hyp` on `area`, one row per cell (`None`: no claim for the cell); the
/// first panel carries the cells' `labels` in a label area of the given width.
fn draw_panel(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    hyp: Hypothesis,
    rows: &[Option<&ClaimRow>],
    labels: Option<(&[String], u32)>,
) -> Result<(), String> {
    let n = rows.len();
    let (lo, hi) = span(rows);
    let pad = 0.05 * (hi - lo).max(1.0);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{} (< 0: holds)", hyp.statement().1),
            ("sans-serif", 12),
        )
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(labels.map_or(10, |(_, lw)| lw))
        .build_cartesian_2d(super::lin_axis(lo - pad, hi + pad), -0.5..(n as f64 - 0.5))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(n.max(1))
        .y_label_formatter(&|y| {
            let i = y.round();
            match labels {
                Some((labels, _)) if (y - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n => {
                    labels.get(n - 1 - i as usize).cloned().unwrap_or_default()
                }
                _ => String::new(),
            }
        })
        .x_desc("difference")
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(LineSeries::new(
            vec![(0.0, -0.5), (0.0, n as f64 - 0.5)],
            BLACK.stroke_width(1),
        ))
        .map_err(|e| e.to_string())?;
    for (k, r) in rows.iter().enumerate() {
        let Some(r) = r else { continue };
        draw_row(&mut chart, r, (n - 1 - k) as f64)?;
    }
    Ok(())
}

/// The smallest and largest finite interval end or per-start estimate of `rows` (0 included).
fn span(rows: &[Option<&ClaimRow>]) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for r in rows.iter().flatten() {
        let i = &r.interval;
        for v in [i.lo, i.hi]
            .into_iter()
            .chain(r.per_start.iter().map(|p| p.1))
            .filter(|v| v.is_finite())
        {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    (lo, hi)
}

/// Draws one claim at height `y`: each start's estimate, then the interval and its estimate.
fn draw_row(chart: &mut Panel, r: &ClaimRow, y: f64) -> Result<(), String> {
    let i = &r.interval;
    let colour = match r.verdict {
        Verdict::Holds => RGBColor(44, 160, 44),
        Verdict::Fails => RGBColor(214, 39, 40),
        Verdict::Undecided => RGBColor(120, 120, 120),
        Verdict::NotTestable => RGBColor(200, 200, 200),
    };
    for p in r.per_start.iter().filter(|p| p.1.is_finite()) {
        chart
            .draw_series(std::iter::once(Circle::new(
                (p.1, y + 0.25),
                2,
                colour.mix(0.6).stroke_width(1),
            )))
            .map_err(|e| e.to_string())?;
    }
    if i.lo.is_finite() && i.hi.is_finite() && i.estimate.is_finite() {
        chart
            .draw_series(LineSeries::new(
                vec![(i.lo, y), (i.hi, y)],
                colour.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?;
        let dot =
            if r.corrected == r.verdict && matches!(r.verdict, Verdict::Holds | Verdict::Fails) {
                colour.filled()
            } else {
                colour.stroke_width(2)
            };
        chart
            .draw_series(std::iter::once(Circle::new((i.estimate, y), 4, dot)))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}
