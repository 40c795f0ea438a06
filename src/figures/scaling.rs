//! The bench's scaling figure: latency against N per backend, log–log.

use std::path::Path;

use mpcrl_solvers::BackendKind;

use plotters::prelude::*;

use super::{legend, line_key, log_axis, save, Res, COLORS};
use crate::results::bench::Bench;

/// The scaling figure (latency against N per backend, log–log).
pub fn scaling_figure(b: &Bench, path: &Path) -> Res<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        let nmax = b.scaling.iter().map(|p| p.n).max().unwrap_or(2) as f64;
        let all: Vec<f64> = b
            .scaling
            .iter()
            .flat_map(|p| {
                p.latency_s
                    .values()
                    .copied()
                    .chain(std::iter::once(p.cost_gradient_s))
            })
            .collect();
        let (lo, hi) = (
            all.iter().copied().fold(f64::INFINITY, f64::min) / 2.0,
            all.iter().copied().fold(0.0, f64::max) * 2.0,
        );
        // a label at every N measured: the log axis's own ticks skip the small ones (2, 4)
        let mut ns: Vec<f64> = b.scaling.iter().map(|p| p.n as f64).collect();
        ns.sort_by(f64::total_cmp);
        ns.dedup();
        let x_axis = log_axis(1.5, nmax * 1.2).log_scale().with_key_points(ns);
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Median per-step latency against N (MPC, replayed states)",
                ("sans-serif", 15),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(x_axis, log_axis(lo, hi).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("N (actions)")
            .y_desc("seconds")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw()?;
        let colors = &COLORS[..5];
        let mut names: Vec<Option<BackendKind>> = b
            .scaling
            .first()
            .map(|p| p.latency_s.keys().copied().map(Some).collect())
            .unwrap_or_default();
        names.push(None);
        for (i, name) in names.iter().enumerate() {
            let c = colors[i % colors.len()];
            let pts: Vec<(f64, f64)> = b
                .scaling
                .iter()
                .map(|p| {
                    (
                        p.n as f64,
                        match name {
                            None => p.cost_gradient_s,
                            Some(k) => p.latency_s[k],
                        },
                    )
                })
                .collect();
            let name = name.map_or("cost+gradient", BackendKind::name);
            let label = format!(
                "{name} (N^{:.2})",
                b.exponents.get(name).copied().unwrap_or(f64::NAN)
            );
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))?
                .label(label)
                .legend(line_key(c.stroke_width(2)));
            chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))?;
        }
        legend(&mut chart, Some(SeriesLabelPosition::UpperLeft), None)?;
        root.present()?;
    }
    save(path, svg)
}
