//! predict.svg: position error against horizon, one panel per robot, one curve per predictor
//! (the median, with a band up to the 95th percentile); the one-sample `exact-twist` is a point
//! with a bar to its 95th percentile.

use plotters::prelude::*;

use super::{legend, lin_axis, line_key, Res, COLORS};
use crate::results::predict::{Prediction, Predictor, Row};
use crate::results::GroupKind;

const PANEL: (u32, u32) = (560, 380);

fn colour(p: Predictor) -> RGBColor {
    match p {
        Predictor::Euler => COLORS[0],
        Predictor::Exact => COLORS[1],
        Predictor::ExactTwist | Predictor::DerivedTwist | Predictor::DerivedTwistEnd => COLORS[2],
    }
}

/// The robot rows with a position error, grouped by robot: the robots with horizon curves
/// (commands) first, then those with the one-sample point only.
fn panels(p: &Prediction) -> Vec<(String, Vec<&Row>)> {
    let mut out: Vec<(String, Vec<&Row>)> = Vec::new();
    for r in p.rows.iter().filter(|r| {
        r.group_kind == GroupKind::Robot
            && !r.predictor.is_twist_check()
            && r.windows > 0
            && r.position_m.p95.is_finite()
    }) {
        match out.iter_mut().find(|(g, _)| *g == r.group) {
            Some((_, v)) => v.push(r),
            None => out.push((r.group.clone(), vec![r])),
        }
    }
    out.sort_by_key(|(_, rs)| !rs.iter().any(|r| r.predictor != Predictor::ExactTwist));
    out
}

/// The figure's SVG text (an empty figure with a note when nothing was measured).
pub(crate) fn draw(p: &Prediction) -> Res<String> {
    let groups = panels(p);
    let cols = groups.len().clamp(1, 2) as u32;
    let rows = groups.len().div_ceil(2).max(1) as u32;
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (PANEL.0 * cols, PANEL.1 * rows)).into_drawing_area();
        root.fill(&WHITE)?;
        if groups.is_empty() {
            root.draw(&Text::new(
                "no windows: nothing to draw",
                (20, 20),
                ("sans-serif", 16),
            ))?;
        }
        let areas = root.split_evenly((rows as usize, cols as usize));
        let x_max = p.horizons_s.iter().copied().fold(0.0, f64::max);
        for (area, (robot, rs)) in areas.iter().zip(&groups) {
            let total = p.recordings.iter().filter(|r| r.robot == *robot).count();
            panel(area, robot, rs, (x_max, total))?;
        }
        root.present()?;
    }
    Ok(svg)
}

fn panel(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    robot: &str,
    rs: &[&Row],
    (x_max, total): (f64, usize),
) -> Res<()> {
    let x_hi = rs.iter().map(|r| r.horizon_s).fold(x_max, f64::max) * 1.05;
    let y_hi = rs.iter().map(|r| r.position_m.p95).fold(0.0, f64::max) * 1.1;
    let used = rs.iter().map(|r| r.recordings).max().unwrap_or(0);
    let curves = rs.iter().any(|r| r.predictor != Predictor::ExactTwist);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{robot}: {used} of {total} recording(s)"),
            ("sans-serif", 15),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(lin_axis(0.0, x_hi), lin_axis(0.0, y_hi))?;
    chart
        .configure_mesh()
        .x_desc("horizon [s]")
        .y_desc("position error [m]")
        .draw()?;
    for pred in [Predictor::Euler, Predictor::Exact, Predictor::ExactTwist] {
        let mut pts: Vec<&&Row> = rs.iter().filter(|r| r.predictor == pred).collect();
        if pts.is_empty() {
            continue;
        }
        pts.sort_by(|a, b| a.horizon_s.total_cmp(&b.horizon_s));
        let c = colour(pred);
        let label = format!("{}: median, band to p95", pred.name());
        if pred == Predictor::ExactTwist {
            for r in &pts {
                let (x, m, hi) = (r.horizon_s, r.position_m.median, r.position_m.p95);
                chart.draw_series(LineSeries::new(vec![(x, m), (x, hi)], c.stroke_width(2)))?;
            }
            chart
                .draw_series(
                    pts.iter()
                        .map(|r| Circle::new((r.horizon_s, r.position_m.median), 4, c.filled())),
                )?
                .label(format!("{} (1 sample): median, bar to p95", pred.name()))
                .legend(move |(x, y)| Circle::new((x + 9, y), 4, c.filled()));
            continue;
        }
        let mut band: Vec<(f64, f64)> = pts
            .iter()
            .map(|r| (r.horizon_s, r.position_m.median))
            .collect();
        band.extend(pts.iter().rev().map(|r| (r.horizon_s, r.position_m.p95)));
        chart.draw_series(std::iter::once(Polygon::new(band, c.mix(0.18).filled())))?;
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|r| (r.horizon_s, r.position_m.median)),
                c.stroke_width(2),
            ))?
            .label(label)
            .legend(line_key(c.stroke_width(2)));
        chart.draw_series(LineSeries::new(
            pts.iter().map(|r| (r.horizon_s, r.position_m.p95)),
            c.mix(0.6).stroke_width(1),
        ))?;
        chart.draw_series(
            pts.iter()
                .map(|r| Circle::new((r.horizon_s, r.position_m.median), 3, c.filled())),
        )?;
    }
    legend(
        &mut chart,
        Some(if curves {
            SeriesLabelPosition::UpperLeft
        } else {
            SeriesLabelPosition::UpperRight
        }),
        None,
    )?;
    Ok(())
}
