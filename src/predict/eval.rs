//! One recording's windows and errors (its cells), and the groups they pool into.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write;

use super::windows::{derived_twist, errors, logged_at, Samples, Target, Window};
use super::{Input, PredictOptions};
use crate::dataset::{clean, derive_heading, findings, load, LoadOptions, Trajectory};
use crate::input::InputError;
use crate::results::predict::Skipped;
use crate::results::predict::{Predictor, RecordingInfo, Row, Stats};
use crate::results::GroupKind;

/// A cell's key: the predictor and the horizon's index (`None`: one sample).
pub(crate) type Key = (Predictor, Option<usize>);

/// The errors of one predictor at one horizon.
#[derive(Clone, Debug, Default)]
pub(crate) struct Cell {
    used: usize,
    position: Vec<f64>,
    heading: Vec<f64>,
    /// Window lengths [s] (one-sample horizons).
    span: Vec<f64>,
    v: Vec<f64>,
    omega: Vec<f64>,
    interpolated: usize,
    skipped: Skipped,
}

impl Cell {
    fn merge(&mut self, o: Cell) {
        self.used += o.used;
        self.position.extend(o.position);
        self.heading.extend(o.heading);
        self.span.extend(o.span);
        self.v.extend(o.v);
        self.omega.extend(o.omega);
        self.interpolated += o.interpolated;
        self.skipped.merge(&o.skipped);
    }
}

/// The header of windows.csv.
pub(crate) fn windows_header() -> String {
    "source,robot,start,t_s,predictor,horizon,horizon_s,interpolated,position_error_m,\
     heading_error_rad,v_error_mps,omega_error_radps\n"
        .to_string()
}

/// A CSV cell of `s`, quoted when it needs to be.
pub(crate) fn csv_cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// One window's line of windows.csv.
struct Line<'a> {
    out: &'a mut Option<String>,
    prefix: String,
}

impl Line<'_> {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        tr: &Trajectory,
        w: &Window,
        p: Predictor,
        horizon: &str,
        pos_head: Option<(f64, f64)>,
        twist: Option<(f64, f64)>,
    ) {
        let Some(out) = self.out.as_mut() else {
            return;
        };
        let opt = |v: Option<f64>| v.map_or_else(String::new, |v| v.to_string());
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{}",
            self.prefix,
            w.start,
            tr.t[w.start],
            p.name(),
            horizon,
            w.t_end - tr.t[w.start],
            !w.on_sample,
            opt(pos_head.map(|e| e.0)),
            opt(pos_head.map(|e| e.1)),
            opt(twist.map(|e| e.0)),
            opt(twist.map(|e| e.1)),
        );
    }
}

/// Reads `input` and measures every predictor that applies to it; appends its windows to
/// `windows` when that holds a table.
pub(crate) fn recording(
    input: &Input,
    opts: &PredictOptions,
    windows: &mut Option<String>,
) -> Result<(RecordingInfo, BTreeMap<Key, Cell>), InputError> {
    let load_opts = LoadOptions {
        format: opts.format,
        member: input.member.clone(),
    };
    let (format, raw) = load(&input.path, &load_opts)?;
    let found = findings(&raw, &opts.limits);
    let (tr, outliers_dropped) = if opts.drop_outliers {
        let (mut segs, c) = clean(&raw, &opts.limits, true, false);
        let mut tr = segs.swap_remove(0);
        if tr.heading_derived {
            tr.yaw = derive_heading(&tr.x, &tr.y);
        }
        (tr, c.outliers_dropped)
    } else {
        (raw, 0)
    };
    let mut predictors = Vec::new();
    let mut cells = BTreeMap::new();
    let mut line = Line {
        out: windows,
        prefix: format!("{},{}", csv_cell(&tr.source), csv_cell(&input.robot)),
    };
    if let Some(cmd) = &tr.cmd {
        predictors.extend([Predictor::Euler, Predictor::Exact]);
        command_cells(&tr, cmd, opts, &mut cells, &mut line);
    }
    if let Some(tw) = &tr.twist {
        predictors.extend([
            Predictor::ExactTwist,
            Predictor::DerivedTwist,
            Predictor::DerivedTwistEnd,
        ]);
        twist_cells(&tr, tw, opts.limits.gap_s, &mut cells, &mut line);
    }
    let info = RecordingInfo {
        path: input.path.display().to_string(),
        source: tr.source.clone(),
        format,
        robot: input.robot.clone(),
        samples: tr.len(),
        duration_s: tr.duration(),
        heading: if tr.heading_derived {
            "derived"
        } else {
            "logged"
        }
        .to_string(),
        commands: tr.cmd.is_some(),
        twist: tr.twist.is_some(),
        twist_all_zero: tr.twist_all_zero,
        predictors,
        findings_by_kind: found
            .iter()
            .map(|f| {
                let kind = serde_json::to_value(f.kind)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default();
                (kind, f.count)
            })
            .collect(),
        outliers_dropped,
        repeated_stamps: tr.t.windows(2).filter(|w| w[1] == w[0]).count(),
    };
    Ok((info, cells))
}

/// `euler` and `exact` at every horizon, over the same windows.
fn command_cells(
    tr: &Trajectory,
    cmd: &[[f64; 2]],
    opts: &PredictOptions,
    cells: &mut BTreeMap<Key, Cell>,
    line: &mut Line,
) {
    let samples = Samples::new(&tr.t, cmd, opts.limits.gap_s);
    for (hi, &h) in opts.horizons_s.iter().enumerate() {
        let steps = (h / opts.pred_step_s).round() as usize;
        let label = format!("{h} s");
        let (mut eu, mut ex) = (Cell::default(), Cell::default());
        for i in 0..tr.len() {
            let w = match samples.scan(i, Target::Horizon(h)) {
                Ok(w) => w,
                Err(s) => {
                    eu.skipped.add(s);
                    ex.skipped.add(s);
                    continue;
                }
            };
            let logged = logged_at(tr, &w);
            let p0 = tr.pose(i);
            let pe = samples.roll_euler(&w, p0, opts.pred_step_s, steps);
            let px = samples.roll_exact(&w, p0);
            for (cell, pred, p) in [
                (&mut eu, pe, Predictor::Euler),
                (&mut ex, px, Predictor::Exact),
            ] {
                let (dp, dh) = errors(pred, logged);
                cell.used += 1;
                cell.position.push(dp);
                cell.heading.push(dh);
                cell.interpolated += usize::from(!w.on_sample);
                line.push(tr, &w, p, &label, Some((dp, dh)), None);
            }
        }
        cells.insert((Predictor::Euler, Some(hi)), eu);
        cells.insert((Predictor::Exact, Some(hi)), ex);
    }
}

/// The twist check of one window against the logged twist `logged`: the cell's errors and
/// the window's line.
fn twist_check(
    cell: &mut Cell,
    p: Predictor,
    derived: [f64; 2],
    logged: [f64; 2],
    (tr, w, line): (&Trajectory, &Window, &mut Line),
) {
    if !(logged[0].is_finite() && logged[1].is_finite()) {
        cell.skipped.add(super::Skip::MissingCommand);
        return;
    }
    let (ev, ew) = (
        (derived[0] - logged[0]).abs(),
        (derived[1] - logged[1]).abs(),
    );
    cell.used += 1;
    cell.v.push(ev);
    cell.omega.push(ew);
    cell.span.push(w.t_end - tr.t[w.start]);
    line.push(tr, w, p, "1 sample", None, Some((ev, ew)));
}

/// `exact-twist` and the twist checks from each sample to the next.
fn twist_cells(
    tr: &Trajectory,
    tw: &[[f64; 2]],
    gap_s: f64,
    cells: &mut BTreeMap<Key, Cell>,
    line: &mut Line,
) {
    let mut et = Cell::default();
    let (mut start, mut end) = (Cell::default(), Cell::default());
    let samples = Samples::new(&tr.t, tw, gap_s);
    for i in 0..tr.len() {
        let w = match samples.scan(i, Target::NextSample) {
            Ok(w) => w,
            Err(s) => {
                for c in [&mut et, &mut start, &mut end] {
                    c.skipped.add(s);
                }
                continue;
            }
        };
        let (dp, dh) = errors(samples.roll_exact(&w, tr.pose(i)), tr.pose(w.end));
        et.used += 1;
        et.position.push(dp);
        et.heading.push(dh);
        et.span.push(w.t_end - tr.t[i]);
        line.push(
            tr,
            &w,
            Predictor::ExactTwist,
            "1 sample",
            Some((dp, dh)),
            None,
        );
        let d = derived_twist(tr, &w);
        // the logged twist in effect over the interval: the last sample at its start
        let held = tw[w.end - 1];
        twist_check(&mut start, Predictor::DerivedTwist, d, held, (tr, &w, line));
        let at_end = tw[w.end];
        twist_check(
            &mut end,
            Predictor::DerivedTwistEnd,
            d,
            at_end,
            (tr, &w, line),
        );
    }
    cells.insert((Predictor::ExactTwist, None), et);
    cells.insert((Predictor::DerivedTwist, None), start);
    cells.insert((Predictor::DerivedTwistEnd, None), end);
}

/// One cell pooled over recordings.
#[derive(Default)]
struct Pooled {
    cell: Cell,
    recordings: usize,
    headings: BTreeSet<String>,
}

/// The rows of the recordings so far, and the robots' pooled cells.
pub(crate) struct Groups {
    horizons: Vec<f64>,
    robots: BTreeMap<String, BTreeMap<Key, Pooled>>,
    recordings: Vec<Row>,
}

impl Groups {
    /// No groups yet, for `horizons` [s].
    pub(crate) fn new(horizons: &[f64]) -> Self {
        Groups {
            horizons: horizons.to_vec(),
            robots: BTreeMap::new(),
            recordings: Vec::new(),
        }
    }

    /// Adds one recording's cells: its rows, and its errors to its robot's.
    pub(crate) fn add(&mut self, info: &RecordingInfo, cells: BTreeMap<Key, Cell>) {
        let robot = self.robots.entry(info.robot.clone()).or_default();
        for (key, mut cell) in cells {
            let g = (
                GroupKind::Recording,
                info.source.clone(),
                info.robot.clone(),
            );
            let r = row(g, key, &mut cell, 1, info.heading.clone(), &self.horizons);
            self.recordings.push(r);
            let pooled = robot.entry(key).or_default();
            pooled.recordings += 1;
            pooled.headings.insert(info.heading.clone());
            pooled.cell.merge(cell);
        }
    }

    /// Robot rows (sorted by robot), then recording rows (in input order).
    pub(crate) fn rows(self) -> Vec<Row> {
        let mut rows = Vec::new();
        for (robot, cells) in self.robots {
            for (key, mut p) in cells {
                let heading = p.headings.into_iter().collect::<Vec<_>>().join("+");
                let g = (GroupKind::Robot, robot.clone(), robot.clone());
                rows.push(row(
                    g,
                    key,
                    &mut p.cell,
                    p.recordings,
                    heading,
                    &self.horizons,
                ));
            }
        }
        rows.extend(self.recordings);
        rows
    }
}

/// The row of one cell.
fn row(
    (group_kind, group, robot): (GroupKind, String, String),
    (predictor, h): Key,
    c: &mut Cell,
    recordings: usize,
    heading: String,
    horizons: &[f64],
) -> Row {
    let twist_check = predictor.is_twist_check();
    Row {
        group_kind,
        group,
        robot,
        recordings,
        predictor,
        horizon: h.map_or_else(|| "1 sample".to_string(), |i| format!("{} s", horizons[i])),
        horizon_s: h.map_or_else(|| Stats::of(&mut c.span).median, |i| horizons[i]),
        windows: c.used,
        interpolated: c.interpolated,
        skipped: c.skipped,
        heading,
        position_m: Stats::of(&mut c.position),
        heading_rad: Stats::of(&mut c.heading),
        v_mps: twist_check.then(|| Stats::of(&mut c.v)),
        omega_radps: twist_check.then(|| Stats::of(&mut c.omega)),
    }
}
