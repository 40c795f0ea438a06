//! The report's figures (SVG, plotters): the paper's four — distance to the goal and orientation
//! over time per controller, accumulated cost per controller and horizon, XY trajectories — and a
//! latency histogram per backend — and, from [`accuracy`], the performance profiles and
//! convergence curves of the comparisons at equal accuracy; and the figures of the other
//! commands: the claims' forest plot, the learning curve, the bench's scaling, tune's Pareto
//! plot, the prediction error and the identified start step. One palette ([`COLORS`]), one
//! error type ([`Res`]).

pub mod accuracy;
pub mod claims;
pub mod identify;
pub mod learning;
pub mod peers;
pub mod predict;
pub mod scaling;
pub mod tune;

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::actor::Controller;
use crate::io::write_atomic;
use crate::results::report::Report;
use crate::results::{CriticMode, EpisodeFile, RunData};

pub(crate) type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// The largest magnitude an axis end may take: a span of two of them is still finite.
const AXIS_MAX: f64 = 1e300;

/// A linear axis from `lo` to `hi` that plotters can always draw: non-finite ends replaced (by the
/// other end ± 1, or 0..1), ends clamped to ±10³⁰⁰, and an empty range widened. Data holding
/// `inf` or `NaN` (a diverged run) then draws on a finite axis instead of hanging the tick search.
pub(crate) fn lin_axis(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = match (lo.is_finite(), hi.is_finite()) {
        (true, true) => (lo, hi),
        (true, false) => (lo, lo + 1.0),
        (false, true) => (hi - 1.0, hi),
        (false, false) => (0.0, 1.0),
    };
    lo = lo.clamp(-AXIS_MAX, AXIS_MAX);
    hi = hi.clamp(-AXIS_MAX, AXIS_MAX);
    if hi <= lo {
        let pad = lo.abs().max(1.0) * 0.5;
        (lo, hi) = (lo - pad, lo + pad);
    }
    lo..hi
}

/// A logarithmic axis from `lo` to `hi` that plotters can always draw: ends not finite and > 0
/// replaced, clamped to [10⁻³⁰⁰, 10³⁰⁰], an empty range widened to a decade each way.
pub(crate) fn log_axis(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    let (lo, hi) = match (ok(lo), ok(hi)) {
        (true, true) => (lo, hi),
        (true, false) => (lo, lo * 10.0),
        (false, true) => (hi / 10.0, hi),
        (false, false) => (1e-6, 1.0),
    };
    let (lo, hi) = (
        lo.clamp(1.0 / AXIS_MAX, AXIS_MAX),
        hi.clamp(1.0 / AXIS_MAX, AXIS_MAX),
    );
    if hi > lo {
        lo..hi
    } else {
        (lo / 10.0).max(1.0 / AXIS_MAX)..(lo * 10.0).min(AXIS_MAX)
    }
}

pub(crate) const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

pub(crate) fn color(c: Controller) -> RGBColor {
    COLORS[c as usize % COLORS.len()]
}

/// The legend of every figure: on white at 80 % inside a black border, at `at` (plotters'
/// default place when None), its labels in sans-serif of `font` px (the default when None).
pub(crate) fn legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    at: Option<SeriesLabelPosition>,
    font: Option<u32>,
) -> Res<()>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: plotters::coord::CoordTranslate,
{
    let mut style = chart.configure_series_labels();
    style.background_style(WHITE.mix(0.8)).border_style(BLACK);
    if let Some(at) = at {
        style.position(at);
    }
    if let Some(px) = font {
        style.label_font(("sans-serif", px));
    }
    style.draw()?;
    Ok(())
}

/// The legend's key of a line series: a short stroke in `style`.
pub(crate) fn line_key<S: Into<ShapeStyle>>(
    style: S,
) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    let style: ShapeStyle = style.into();
    move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style)
}

/// Writes the SVG text of a figure to `path` (atomically).
pub(crate) fn save(path: &Path, svg: String) -> Res<()> {
    write_atomic(path, svg.as_bytes())?;
    Ok(())
}

/// The reference episodes of a figure: first backend, run 0, online critic (or none).
fn reference(data: &RunData, h: f64, start: usize) -> Vec<&EpisodeFile> {
    let b = data.config.backends[0];
    let mut v: Vec<&EpisodeFile> = data
        .episodes
        .iter()
        .filter(|e| {
            e.run == 0
                && e.start == start
                && (e.horizon_s - h).abs() < 1e-9
                && e.result.config.backend == b
                && matches!(e.mode, CriticMode::None | CriticMode::Online)
                && e.in_groups()
        })
        .collect();
    v.sort_by_key(|e| e.result.config.controller);
    v
}

fn over_time(data: &RunData, path: &Path, what: &str, f: fn(&[f64; 3]) -> f64) -> Res<()> {
    let hs = &data.config.horizons_s;
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (480 * hs.len() as u32, 360)).into_drawing_area();
        root.fill(&WHITE)?;
        for (area, &h) in root.split_evenly((1, hs.len())).iter().zip(hs) {
            let eps = reference(data, h, 0);
            let ymax = eps
                .iter()
                .flat_map(|e| e.result.records.iter().map(|r| f(&r.state)))
                .fold(0.1, f64::max)
                * 1.05;
            let ymin = eps
                .iter()
                .flat_map(|e| e.result.records.iter().map(|r| f(&r.state)))
                .fold(0.0, f64::min)
                * 1.05;
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!(
                        "{what}, horizon {h} s, start 0, run 0, {}",
                        data.config.backends[0]
                    ),
                    ("sans-serif", 15),
                )
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(50)
                .build_cartesian_2d(lin_axis(0.0, data.config.duration), lin_axis(ymin, ymax))?;
            chart.configure_mesh().x_desc("t [s]").y_desc(what).draw()?;
            for e in eps {
                let c = color(e.result.config.controller);
                chart
                    .draw_series(LineSeries::new(
                        e.result.records.iter().map(|r| (r.t, f(&r.state))),
                        c.stroke_width(2),
                    ))?
                    .label(e.result.config.controller.name())
                    .legend(line_key(c.stroke_width(2)));
            }
            legend(&mut chart, None, None)?;
        }
        root.present()?;
    }
    save(path, svg)
}

fn cost_bars(report: &Report, path: &Path) -> Res<()> {
    let backend = report.settings.experiment.backends[0];
    let rows: Vec<_> = report
        .groups
        .iter()
        .filter(|g| {
            g.backend == backend && matches!(g.critic, CriticMode::None | CriticMode::Online)
        })
        .collect();
    let ymax = rows
        .iter()
        .map(|g| g.accumulated_cost.mean + g.accumulated_cost.std)
        .fold(1.0, f64::max)
        * 1.1;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 380)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Accumulated cost (mean ± std over starts and runs), {backend}, online critic"
                ),
                ("sans-serif", 15),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..rows.len().max(1) as f64, lin_axis(0.0, ymax))?;
        let labels: Vec<String> = rows
            .iter()
            .map(|g| format!("{} {:.1}s", g.controller, g.horizon_s))
            .collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(rows.len() * 2 + 1)
            .x_label_formatter(&|x| {
                let i = x.floor() as usize;
                if (x - i as f64 - 0.5).abs() < 0.26 && i < labels.len() {
                    labels[i].clone()
                } else {
                    String::new()
                }
            })
            .y_desc("accumulated cost")
            .draw()?;
        for (i, g) in rows.iter().enumerate() {
            let c = color(g.controller);
            let x0 = i as f64 + 0.15;
            let x1 = i as f64 + 0.85;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x0, 0.0), (x1, g.accumulated_cost.mean)],
                c.filled(),
            )))?;
            let m = g.accumulated_cost.mean;
            let sd = g.accumulated_cost.std;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(i as f64 + 0.5, m - sd), (i as f64 + 0.5, m + sd)],
                BLACK.stroke_width(2),
            )))?;
        }
        root.present()?;
    }
    save(path, svg)
}

fn trajectories(data: &RunData, path: &Path) -> Res<()> {
    let hs = &data.config.horizons_s;
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (440 * hs.len() as u32, 440)).into_drawing_area();
        root.fill(&WHITE)?;
        for (area, &h) in root.split_evenly((1, hs.len())).iter().zip(hs) {
            let mut eps = Vec::new();
            for s in 0..data.config.starts.len() {
                eps.extend(reference(data, h, s));
            }
            let lim = eps
                .iter()
                .flat_map(|e| {
                    e.result
                        .records
                        .iter()
                        .map(|r| r.state[0].abs().max(r.state[1].abs()))
                })
                .fold(0.5, f64::max)
                * 1.1;
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!(
                        "XY (goal frame), horizon {h} s, run 0, {}",
                        data.config.backends[0]
                    ),
                    ("sans-serif", 15),
                )
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(45)
                .build_cartesian_2d(lin_axis(-lim, lim), lin_axis(-lim, lim))?;
            chart
                .configure_mesh()
                .x_desc("x [m]")
                .y_desc("y [m]")
                .draw()?;
            let mut labelled = std::collections::BTreeSet::new();
            for e in eps {
                let ctl = e.result.config.controller;
                let c = color(ctl);
                let s = chart.draw_series(LineSeries::new(
                    e.result.records.iter().map(|r| (r.state[0], r.state[1])),
                    c.stroke_width(2),
                ))?;
                if labelled.insert(ctl) {
                    s.label(ctl.name()).legend(line_key(c.stroke_width(2)));
                }
            }
            chart.draw_series(std::iter::once(Circle::new((0.0, 0.0), 4, BLACK.filled())))?;
            legend(&mut chart, None, None)?;
        }
        root.present()?;
    }
    save(path, svg)
}

fn latency_histogram(data: &RunData, path: &Path) -> Res<()> {
    let bs = &data.config.backends;
    let lo = -6.0_f64; // 1 µs
    let hi = 0.0_f64; // 1 s
    let bins = 60;
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (420 * bs.len() as u32, 340)).into_drawing_area();
        root.fill(&WHITE)?;
        for (i, (area, b)) in root.split_evenly((1, bs.len())).iter().zip(bs).enumerate() {
            let mut counts = vec![0usize; bins];
            for e in data
                .episodes
                .iter()
                .filter(|e| e.result.config.backend == *b)
            {
                for r in &e.result.records {
                    let l = r.solve.solve_time_s.max(1e-9).log10();
                    let k = (((l - lo) / (hi - lo)) * bins as f64)
                        .floor()
                        .clamp(0.0, (bins - 1) as f64) as usize;
                    counts[k] += 1;
                }
            }
            let ymax = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{b}: solve time, all episodes"), ("sans-serif", 15))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d(lo..hi, lin_axis(0.0, ymax))?;
            chart
                .configure_mesh()
                .x_desc("log10(solve time [s])")
                .y_desc("solves")
                .draw()?;
            let c = COLORS[(i + 3) % COLORS.len()];
            let w = (hi - lo) / bins as f64;
            chart.draw_series(counts.iter().enumerate().map(|(k, &n)| {
                let x0 = lo + k as f64 * w;
                Rectangle::new([(x0, 0.0), (x0 + w, n as f64)], c.filled())
            }))?;
        }
        root.present()?;
    }
    save(path, svg)
}

/// Writes the figures into `dir`; returns their paths.
pub fn write_all(dir: &Path, data: &RunData, report: &Report) -> Result<Vec<PathBuf>, String> {
    let files = [
        ("distance.svg", 0),
        ("orientation.svg", 1),
        ("accumulated_cost.svg", 2),
        ("trajectories.svg", 3),
        ("latency_histogram.svg", 4),
    ];
    let mut out = Vec::new();
    for (name, which) in files {
        let p = dir.join(name);
        let r = match which {
            0 => over_time(data, &p, "distance to goal [m]", |s| s[0].hypot(s[1])),
            1 => over_time(data, &p, "heading error [rad]", |s| s[2]),
            2 => cost_bars(report, &p),
            3 => trajectories(data, &p),
            _ => latency_histogram(data, &p),
        };
        r.map_err(|e| format!("{}: {e}", p.display()))?;
        out.push(p);
    }
    out.extend(accuracy::write(dir, &report.accuracy)?);
    if let Some(l) = &report.learning {
        let p = dir.join("learning.svg");
        learning::curve(l, &data.config.horizons_s, &p)
            .map_err(|e| format!("{}: {e}", p.display()))?;
        out.push(p);
    }
    Ok(out)
}
