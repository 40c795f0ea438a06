//! identify.svg: the start step, one panel per robot. Over the first [`SPAN_S`] of every
//! segment that starts at rest, the mean observed speed of its first, second, … observation
//! (at their mean time), beside the mean speed the identified actuator predicts there under the
//! same commands and the default model plant's (no delay, lag 0.05 s, unit gain).

use plotters::prelude::*;

use super::fit::responses;
use super::group::Point;
use super::{Identification, Loaded, DEFAULT_PLANT_LAG_S};
use crate::figures::{lin_axis, Res, COLORS};

/// How long after a start the figure shows [s].
pub const SPAN_S: f64 = 2.0;
/// The most observations of a start the figure shows.
const MAX_BINS: usize = 400;

const PANEL: (u32, u32) = (560, 380);

/// One robot's curves.
#[derive(Clone, Debug)]
pub(crate) struct StepCurve {
    pub robot: String,
    /// Segments behind it.
    pub starts: usize,
    /// Bin middles [s], and per bin: observed, fitted, default mean v [m/s].
    pub t: Vec<f64>,
    pub curves: [Vec<f64>; 3],
}

/// The curves of the robot group `members`, at its fit `p`.
pub(crate) fn step_curve(
    loaded: &[Loaded],
    members: &[usize],
    robot: &str,
    p: &Point,
) -> StepCurve {
    // per observation index: Σ observed, Σ fitted, Σ default, count, Σ time
    let mut acc = vec![[0.0; 5]; MAX_BINS];
    let mut starts = 0;
    let (mut scratch, mut fitted, mut default) = (Vec::new(), Vec::new(), Vec::new());
    for &m in members {
        for seg in loaded[m]
            .prepared
            .segments
            .iter()
            .filter(|s| s.pre == [0.0, 0.0])
        {
            starts += 1;
            let ch = &seg.ch[0];
            responses(seg, ch, 0, (p.delay, p.lag[0]), &mut scratch, &mut fitted);
            responses(
                seg,
                ch,
                0,
                (0.0, DEFAULT_PLANT_LAG_S),
                &mut scratch,
                &mut default,
            );
            for (k, o) in ch.obs.iter().enumerate() {
                let mid = 0.5 * (ch.q[o.ia] + ch.q[o.ib]) - seg.t[0];
                if mid > SPAN_S || k >= MAX_BINS {
                    break;
                }
                let a = &mut acc[k];
                a[0] += o.z;
                a[1] += p.gain[0] * fitted[k];
                a[2] += default[k];
                a[3] += 1.0;
                a[4] += mid;
            }
        }
    }
    let mut c = StepCurve {
        robot: robot.to_string(),
        starts,
        t: Vec::new(),
        curves: Default::default(),
    };
    for a in acc.iter().filter(|a| a[3] > 0.0) {
        c.t.push(a[4] / a[3]);
        for j in 0..3 {
            c.curves[j].push(a[j] / a[3]);
        }
    }
    c
}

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
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    Ok(())
}
