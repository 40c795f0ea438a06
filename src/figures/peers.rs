//! The peers' figures: time against N for every peer and backend (log–log, cold and warm panels,
//! fitted exponents in the legend), and the Dolan–Moré performance profile of the cold fine-step
//! solves with the peers in it (an unverified answer is a failure).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::{legend, line_key, log_axis, save, Res, COLORS};
use crate::results::peers::{cold_time, per_n, series, warm_time, PeerComparison, RTI_PEER};

type Series = Vec<(String, Vec<(f64, f64)>, f64)>;

fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

/// Draws one log–log panel of `lines` (label, points, exponent).
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    lines: &Series,
    ns: &[f64],
) -> Res<()>
where
    DB::ErrorType: 'static,
{
    let all: Vec<f64> = lines
        .iter()
        .flat_map(|l| l.1.iter().map(|p| p.1))
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min) / 2.0;
    let hi = all.iter().copied().fold(0.0, f64::max) * 3.0;
    let nmax = ns.iter().copied().fold(1.0, f64::max);
    let nmin = ns.iter().copied().fold(f64::INFINITY, f64::min);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 14))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(
            log_axis(nmin / 1.2, nmax * 1.2)
                .log_scale()
                .with_key_points(ns.to_vec()),
            log_axis(lo, hi).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("N (actions)")
        .y_desc("seconds")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .draw()?;
    for (i, (label, pts, p)) in lines.iter().enumerate() {
        let c = color(i);
        let pts: Vec<(f64, f64)> = pts
            .iter()
            .copied()
            .filter(|q| q.1.is_finite() && q.1 > 0.0)
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))?
            .label(format!("{label} (N^{p:.2})"))
            .legend(line_key(c.stroke_width(2)));
        chart.draw_series(pts.iter().map(|q| Circle::new(*q, 3, c.filled())))?;
    }
    legend(&mut chart, Some(SeriesLabelPosition::UpperLeft), Some(11))?;
    Ok(())
}

/// Time against N, cold and warm.
fn scaling(c: &PeerComparison, path: &Path) -> Res<()> {
    let names = series(c);
    let ns: Vec<f64> = c.ns().iter().map(|&n| n as f64).collect();
    let cold: Series = names
        .iter()
        .filter(|n| n.as_str() != RTI_PEER && n.as_str() != "sqp-rti")
        .map(|n| {
            let pts = per_n(&c.cold, |r| r.horizon_steps, |r| cold_time(r, n));
            let p = c.cold_exponents.get(n).copied().unwrap_or(f64::NAN);
            (
                n.clone(),
                pts.iter().map(|&(a, b)| (a as f64, b)).collect(),
                p,
            )
        })
        .collect();
    let warm: Series = names
        .iter()
        .map(|n| {
            let pts = per_n(&c.warm, |r| r.horizon_steps, |r| warm_time(r, n));
            let p = c.warm_exponents.get(n).copied().unwrap_or(f64::NAN);
            (
                n.clone(),
                pts.iter().map(|&(a, b)| (a as f64, b)).collect(),
                p,
            )
        })
        .collect();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1100, 460)).into_drawing_area();
        root.fill(&WHITE)?;
        let areas = root.split_evenly((1, 2));
        panel(
            &areas[0],
            "Cold solve from zero (median over each N's cases)",
            &cold,
            &ns,
        )?;
        panel(
            &areas[1],
            "Warm step in closed loop (median over each N's loops)",
            &warm,
            &ns,
        )?;
        root.present()?;
    }
    save(path, svg)
}

/// The performance profile of the cold solves: the fraction of cases each peer or backend solves
/// (verified) within τ × the fastest verified time.
fn profile(c: &PeerComparison, path: &Path) -> Res<()> {
    let names: Vec<String> = series(c)
        .into_iter()
        .filter(|n| n.as_str() != RTI_PEER && n.as_str() != "sqp-rti")
        .collect();
    let verified = |r: &crate::results::peers::PeerCase, n: &str| -> bool {
        r.peer_verified.get(n).copied().unwrap_or_else(|| {
            mpcrl_solvers::BackendKind::named(n)
                .and_then(|k| r.backend_verified.get(&k).copied())
                .unwrap_or(false)
        })
    };
    let cases = c.cold.len().max(1) as f64;
    let mut ratios: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for r in &c.cold {
        let best = names
            .iter()
            .filter(|n| verified(r, n))
            .filter_map(|n| cold_time(r, n))
            .fold(f64::INFINITY, f64::min);
        for (i, n) in names.iter().enumerate() {
            if let Some(t) = cold_time(r, n).filter(|_| verified(r, n)) {
                ratios[i].push(t / best);
            }
        }
    }
    let tau_max = ratios
        .iter()
        .flatten()
        .copied()
        .filter(|t| t.is_finite())
        .fold(2.0, f64::max)
        .min(1e6)
        * 1.5;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Cold fine-step solves, {} cases: peers and backends (unverified = failure)",
                    c.cold.len()
                ),
                ("sans-serif", 13),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(log_axis(1.0, tau_max).log_scale(), 0.0..1.05)?;
        chart
            .configure_mesh()
            .x_desc("τ (time ÷ fastest verified time)")
            .y_desc("fraction solved within τ")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw()?;
        for (i, (n, r)) in names.iter().zip(ratios.iter_mut()).enumerate() {
            r.sort_by(f64::total_cmp);
            let c = color(i);
            let mut pts = vec![(1.0, 0.0)];
            let mut last = 0.0;
            for (j, t) in r.iter().enumerate() {
                let t = t.clamp(1.0, tau_max);
                let y = (j + 1) as f64 / cases;
                pts.push((t, last));
                pts.push((t, y));
                last = y;
            }
            pts.push((tau_max, last));
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
                .label(format!("{n} ({}/{})", r.len(), c_len(cases)))
                .legend(line_key(c.stroke_width(2)));
        }
        legend(&mut chart, Some(SeriesLabelPosition::LowerRight), Some(11))?;
        root.present()?;
    }
    save(path, svg)
}

fn c_len(cases: f64) -> usize {
    cases as usize
}

/// Writes `peers_scaling.svg` and `peers_profile.svg` into `dir`; returns their paths.
pub fn write(dir: &Path, c: &PeerComparison) -> Result<Vec<PathBuf>, String> {
    let a = dir.join("peers_scaling.svg");
    let b = dir.join("peers_profile.svg");
    scaling(c, &a).map_err(|e| format!("{}: {e}", a.display()))?;
    profile(c, &b).map_err(|e| format!("{}: {e}", b.display()))?;
    Ok(vec![a, b])
}
