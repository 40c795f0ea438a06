//! The pictures of a comparison at equal accuracy: Dolan–Moré performance profiles (one panel
//! per ε) and convergence curves (gap against time, one panel per representative problem).

use std::path::{Path, PathBuf};

use mpcrl_solvers::BackendKind;
use plotters::prelude::*;

use super::{legend, line_key, save, Res, COLORS};
use crate::accuracy::EqualAccuracy;

fn backend_color(k: BackendKind) -> RGBColor {
    // by declaration order (sqp, lbfgs, nelder-mead, panoc, sqp-rti): the colours of every figure
    COLORS[k.index() % COLORS.len()]
}

/// The performance profiles of `a`: fraction of problems solved within τ × the best time.
fn profiles(a: &EqualAccuracy, path: &Path) -> Res<()> {
    let tau_max = a
        .epsilons
        .iter()
        .flat_map(|r| r.backends.values())
        .flat_map(|b| b.profile.iter().map(|p| p[0]))
        .filter(|t| t.is_finite())
        .fold(2.0, f64::max)
        .min(1e6)
        * 1.5;
    let mut svg = String::new();
    {
        let n = a.epsilons.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (440 * n, 360)).into_drawing_area();
        root.fill(&WHITE)?;
        for (area, row) in root
            .split_evenly((1, a.epsilons.len().max(1)))
            .iter()
            .zip(&a.epsilons)
        {
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{} problems, ε = {:.0e}", a.problems, row.epsilon),
                    ("sans-serif", 14),
                )
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(45)
                .build_cartesian_2d(super::log_axis(1.0, tau_max).log_scale(), 0.0..1.05)?;
            chart
                .configure_mesh()
                .x_desc("τ (time ÷ fastest backend's time)")
                .y_desc("fraction solved within τ")
                .x_label_formatter(&|v| format!("{v:.0}"))
                .draw()?;
            for (k, b) in &row.backends {
                let c = backend_color(*k);
                // a step function: 0 before the first ratio, then up by 1/problems at each
                let mut pts = vec![(1.0, 0.0)];
                let mut last = 0.0;
                for p in &b.profile {
                    let t = p[0].clamp(1.0, tau_max);
                    pts.push((t, last));
                    pts.push((t, p[1]));
                    last = p[1];
                }
                pts.push((tau_max, last));
                chart
                    .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
                    .label(format!("{k} ({}/{})", b.solved, a.problems))
                    .legend(line_key(c.stroke_width(2)));
            }
            legend(&mut chart, Some(SeriesLabelPosition::LowerRight), None)?;
        }
        root.present()?;
    }
    save(path, svg)
}

/// The convergence curves of `a`: relative gap of the best objective so far against time.
fn curves(a: &EqualAccuracy, path: &Path) -> Res<()> {
    let mut problems: Vec<usize> = a.curves.iter().map(|c| c.problem).collect();
    problems.dedup();
    let (mut tmin, mut tmax) = (f64::INFINITY, 0.0f64);
    for p in a.curves.iter().flat_map(|c| &c.points) {
        tmin = tmin.min(p[0].max(1e-8));
        tmax = tmax.max(p[0]);
    }
    if !tmin.is_finite() || tmax <= 0.0 {
        (tmin, tmax) = (1e-6, 1e-3);
    }
    let mut svg = String::new();
    {
        let n = problems.len().max(1);
        let root = SVGBackend::with_string(&mut svg, (400 * n as u32, 360)).into_drawing_area();
        root.fill(&WHITE)?;
        for (area, &prob) in root.split_evenly((1, n)).iter().zip(&problems) {
            let mut chart = ChartBuilder::on(area)
                .caption(format!("problem {prob}"), ("sans-serif", 14))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d(
                    super::log_axis(tmin / 2.0, tmax * 2.0).log_scale(),
                    (1e-16..10.0).log_scale(),
                )?;
            chart
                .configure_mesh()
                .x_desc("seconds since the solve started")
                .y_desc("relative gap to the best known")
                .x_label_formatter(&|v| format!("{v:.0e}"))
                .y_label_formatter(&|v| format!("{v:.0e}"))
                .draw()?;
            for c in a.curves.iter().filter(|c| c.problem == prob) {
                let col = backend_color(c.backend);
                let mut pts = Vec::with_capacity(2 * c.points.len());
                for w in c.points.windows(2) {
                    pts.push((w[0][0].max(tmin), w[0][1]));
                    pts.push((w[1][0].max(tmin), w[0][1]));
                }
                if let Some(last) = c.points.last() {
                    pts.push((last[0].max(tmin), last[1]));
                }
                chart
                    .draw_series(LineSeries::new(pts, col.stroke_width(2)))?
                    .label(c.backend.name())
                    .legend(line_key(col.stroke_width(2)));
            }
            legend(&mut chart, Some(SeriesLabelPosition::LowerLeft), None)?;
        }
        root.present()?;
    }
    save(path, svg)
}

/// Writes `profile_<id>.svg` and `convergence_<id>.svg` for every comparison into `dir`.
pub fn write(dir: &Path, list: &[EqualAccuracy]) -> Result<Vec<PathBuf>, String> {
    let mut out = Vec::new();
    for a in list {
        let p = dir.join(format!("profile_{}.svg", a.id));
        profiles(a, &p).map_err(|e| format!("{}: {e}", p.display()))?;
        out.push(p);
        let c = dir.join(format!("convergence_{}.svg", a.id));
        curves(a, &c).map_err(|e| format!("{}: {e}", c.display()))?;
        out.push(c);
    }
    Ok(out)
}
