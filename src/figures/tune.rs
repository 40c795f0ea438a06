//! tune's figure: accumulated cost against p95 latency per controller, the Pareto front joined.

use std::path::Path;

use plotters::prelude::*;

use super::{color, legend, lin_axis, line_key, log_axis, save, Res};
use crate::actor::Controller;
use crate::results::tune::Tune;

/// Cost against p95 latency, one colour per controller, the Pareto front joined.
pub fn tune(t: &Tune, path: &Path) -> Res<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (700, 440)).into_drawing_area();
        root.fill(&WHITE)?;
        let (xl, xh) = t.points.iter().fold((f64::INFINITY, 0.0f64), |(l, h), p| {
            (l.min(p.latency_p95_s), h.max(p.latency_p95_s))
        });
        let (yl, yh) = t.points.iter().fold((f64::INFINITY, 0.0f64), |(l, h), p| {
            (l.min(p.cost_mean), h.max(p.cost_mean))
        });
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Accumulated cost against p95 latency (budget {} ms dashed)",
                    t.latency_budget_s * 1e3
                ),
                ("sans-serif", 15),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(
                log_axis(xl / 1.5, xh * 1.5).log_scale(),
                lin_axis(yl * 0.9, yh * 1.1),
            )?;
        chart
            .configure_mesh()
            .x_desc("p95 per-step latency [s]")
            .y_desc("mean accumulated cost")
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()?;
        for c in Controller::ALL {
            let col = color(c);
            let pts: Vec<(f64, f64)> = t
                .points
                .iter()
                .filter(|p| p.controller == c)
                .map(|p| (p.latency_p95_s, p.cost_mean))
                .collect();
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 4, col.filled())))?
                .label(c.name())
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, col.filled()));
        }
        let mut front: Vec<(f64, f64)> = t
            .points
            .iter()
            .filter(|p| p.pareto)
            .map(|p| (p.latency_p95_s, p.cost_mean))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(front, BLACK.stroke_width(1)))?
            .label("Pareto front")
            .legend(line_key(BLACK));
        let b = t.latency_budget_s;
        if b > xl / 1.5 && b < xh * 1.5 {
            chart.draw_series(DashedLineSeries::new(
                vec![(b, yl * 0.9), (b, yh * 1.1)],
                5,
                5,
                BLACK.stroke_width(1),
            ))?;
        }
        legend(&mut chart, None, None)?;
        root.present()?;
    }
    save(path, svg)
}
