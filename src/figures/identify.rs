//! identify.svg: the start step, one panel per robot ([`crate::results::identify::StepCurve`]): the mean
//! observed speed after a start from rest beside the identified actuator's and the default
//! model plant's.

use plotters::prelude::*;

use super::{legend, lin_axis, line_key, Res, COLORS};
use crate::results::identify::{Identification, StepCurve, SPAN_S};

const PANEL: (u32, u32) = (560, 380);

/// The figure's SVG text.
pub(crate) fn draw(id: &Identification) -> Res<String> {
    let curves: Vec<&StepCurve> = id.steps.iter().filter(|c| !c.t.is_empty()).collect();
    let cols = curves.len().clamp(1, 2) as u32;
    let rows = curves.len().div_ceil(2).max(1) as u32;
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (PANEL.0 * cols, PANEL.1 * rows)).into_drawing_area();
        root.fill(&WHITE)?;
        if curves.is_empty() {
            root.draw(&Text::new(
                "no segment starts at rest: nothing to draw",
                (20, 20),
                ("sans-serif", 16),
            ))?;
        }
        let areas = root.split_evenly((rows as usize, cols as usize));
        for (area, c) in areas.iter().zip(&curves) {
            panel(area, c)?;
        }
        root.present()?;
    }
    Ok(svg)
}

fn panel(area: &DrawingArea<SVGBackend, plotters::coord::Shift>, c: &StepCurve) -> Res<()> {
    let y_max = c
        .curves
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.01, f64::max)
        * 1.15;
    let y_min = c
        .curves
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::min);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{} ({} starts from rest)", c.robot, c.starts),
            ("sans-serif", 15),
        )
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(lin_axis(0.0, SPAN_S), y_min..y_max)?;
    chart
        .configure_mesh()
        .x_desc("time since the start [s]")
        .y_desc("mean speed [m/s]")
        .draw()?;
    let names = [
        "observed (poses)",
        "identified actuator",
        "default model plant",
    ];
    for (j, name) in names.iter().enumerate() {
        let colour = COLORS[j % COLORS.len()];
        let pts: Vec<(f64, f64)> =
            c.t.iter()
                .zip(&c.curves[j])
                .map(|(&t, &v)| (t, v))
                .filter(|p| p.1.is_finite())
                .collect();
        let style = if j == 0 {
            colour.stroke_width(2)
        } else {
            colour.stroke_width(1)
        };
        chart
            .draw_series(LineSeries::new(pts, style))?
            .label(*name)
            .legend(line_key(colour));
    }
    legend(&mut chart, Some(SeriesLabelPosition::LowerRight), None)?;
    Ok(())
}
