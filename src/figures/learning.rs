//! The learning curve: accumulated cost against the episode index of the chains, one panel per
//! horizon, one line per controller (on the first backend), each point its mean over starts and
//! runs with the 95 % two-level interval as a bar.

use std::path::Path;

use plotters::prelude::*;

use super::{color, legend, lin_axis, line_key, save, Res};
use crate::results::report::Learning;

/// Draws the learning curve of `l` for `horizons` to `path`.
pub fn curve(l: &Learning, horizons: &[f64], path: &Path) -> Res<()> {
    let Some(backend) = l.points.first().map(|p| p.backend) else {
        return save(path, String::new());
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (480 * horizons.len().max(1) as u32, 360))
            .into_drawing_area();
        root.fill(&WHITE)?;
        for (area, &h) in root
            .split_evenly((1, horizons.len().max(1)))
            .iter()
            .zip(horizons)
        {
            let pts: Vec<_> = l
                .points
                .iter()
                .filter(|p| p.backend == backend && (p.horizon_s - h).abs() < 1e-9)
                .collect();
            let (lo, hi) = pts
                .iter()
                .flat_map(|p| [p.cost.lo, p.cost.hi])
                .filter(|v| v.is_finite())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                });
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("accumulated cost, horizon {h} s, {backend}"),
                    ("sans-serif", 15),
                )
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d(
                    lin_axis(0.5, l.episodes as f64 + 0.5),
                    lin_axis(0.95 * lo.min(hi), 1.05 * hi.max(lo)),
                )?;
            chart
                .configure_mesh()
                .x_desc("episode of the chain")
                .y_desc("accumulated cost")
                .draw()?;
            let mut ctls: Vec<_> = pts.iter().map(|p| p.controller).collect();
            ctls.sort();
            ctls.dedup();
            for (k, ctl) in ctls.into_iter().enumerate() {
                let c = color(ctl);
                // a small offset per controller keeps the bars apart
                let dx = (k as f64 - 1.0) * 0.08;
                let mut line: Vec<_> = pts
                    .iter()
                    .filter(|p| p.controller == ctl && p.cost.estimate.is_finite())
                    .collect();
                line.sort_by_key(|p| p.episode);
                chart
                    .draw_series(LineSeries::new(
                        line.iter()
                            .map(|p| (p.episode as f64 + 1.0 + dx, p.cost.estimate)),
                        c.stroke_width(2),
                    ))?
                    .label(ctl.name())
                    .legend(line_key(c.stroke_width(2)));
                for p in line
                    .iter()
                    .filter(|p| p.cost.lo.is_finite() && p.cost.hi.is_finite())
                {
                    let x = p.episode as f64 + 1.0 + dx;
                    chart.draw_series(LineSeries::new(
                        vec![(x, p.cost.lo), (x, p.cost.hi)],
                        c.stroke_width(1),
                    ))?;
                }
            }
            legend(&mut chart, None, None)?;
        }
        root.present()?;
    }
    save(path, svg)
}
