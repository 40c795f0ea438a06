//! What a recording shows of the realised motion: its segments and, per segment, the mean
//! rates of v and ω derived from the logged poses.
//!
//! The poses are read over consecutive windows, each from a sample to the first sample at least
//! the span later (0.2 s by default: the Waffle's stamps are the logging node's wall clock, and
//! over single sample intervals their jitter swamps the motion).
//!
//! - v over each window: the displacement projected on the mean heading of its two ends, over
//!   the window's length.
//! - ω, where yaw is logged: the yaw change over each window, over its length. Where it is not
//!   (the Waffle runs): the direction of each window's chord (at least [`CHORD_MIN_M`] long) is
//!   the heading at the chord's middle time, so the change between two consecutive chords over
//!   the time between their middles is the mean ω there.
//!
//! Where a recording logs a twist, the fit observes it instead (the rate at each sample, before
//! that sample's command acts), unless told to observe the poses; the pose noise always comes
//! from the pose-derived rates.
//!
//! A recording is cut into segments at every gap, time reversal and missing command (never
//! bridged; counted); a segment of fewer than [`MIN_INTERVALS`] intervals is dropped (counted).

use super::fit::{Channel, Obs, Segment};
use crate::dataset::Trajectory;
use crate::model::wrap_heading;
use crate::results::identify::Left;

/// The shortest chord whose direction is read as the heading [m].
pub const CHORD_MIN_M: f64 = 0.005;

/// The fewest sample intervals a segment must have to be fitted.
pub const MIN_INTERVALS: usize = 10;

/// A logged twist below these (|v| [m/s], |ω| [rad/s]) at a segment's first sample means the
/// robot starts it at rest.
pub const REST_TWIST: [f64; 2] = [0.01, 0.05];

/// How a segment's start is decided.
pub const START_RULE: &str = "a segment starts at rest (zero command before it) when the \
    logged twist at its first sample is below 0.01 m/s and 0.05 rad/s, or, without a logged \
    twist, when the speed derived over its first interval is below half the first commanded \
    speed (and below 0.01 m/s when that command is smaller); otherwise the robot is taken to \
    be moving steadily under the last command logged before the segment (its first command \
    when there is none)";

impl Left {
    /// Adds the counts of `o`.
    pub fn merge(&mut self, o: &Left) {
        self.gap += o.gap;
        self.time_reversal += o.time_reversal;
        self.missing_command += o.missing_command;
        self.short_segment += o.short_segment;
    }
}

/// A recording made ready for the fit.
#[derive(Clone, Debug)]
pub(crate) struct Prepared {
    pub segments: Vec<Segment>,
    /// Clustering units (blocks of time, or 1).
    pub units: usize,
    pub left: Left,
    /// Segments taken to start at rest, and moving.
    pub starts: [usize; 2],
}

/// The segments of `tr` under its commands `cmd`; with `block_s`, observations fall into units
/// of that many seconds from the recording's start (else all into one); with `twist`, the fit
/// observes the logged twist (the poses still give the noise).
pub(crate) fn prepare(
    tr: &Trajectory,
    cmd: &[[f64; 2]],
    gap_s: f64,
    block_s: Option<f64>,
    span_s: f64,
    twist: bool,
) -> Prepared {
    let n = tr.len();
    let mut left = Left::default();
    let mut runs: Vec<(usize, usize)> = Vec::new(); // [s, e] sample ranges
    let mut s = 0;
    for k in 0..n.saturating_sub(1) {
        let dt = tr.t[k + 1] - tr.t[k];
        let fault = if dt < 0.0 {
            Some(&mut left.time_reversal)
        } else if dt > gap_s {
            Some(&mut left.gap)
        } else if !(cmd[k][0].is_finite() && cmd[k][1].is_finite()) {
            Some(&mut left.missing_command)
        } else {
            None
        };
        if let Some(count) = fault {
            *count += 1;
            if k > s {
                runs.push((s, k));
            }
            s = k + 1;
        }
    }
    if n > 0 && n - 1 > s {
        runs.push((s, n - 1));
    }
    let t0 = tr.t.first().copied().unwrap_or(0.0);
    let unit_of = |t: f64| block_s.map_or(0, |b| (((t - t0) / b).floor().max(0.0)) as usize);
    let mut out = Prepared {
        segments: Vec::new(),
        units: 1,
        left,
        starts: [0, 0],
    };
    for (s, e) in runs {
        if e - s < MIN_INTERVALS {
            out.left.short_segment += e - s;
            continue;
        }
        let mut seg = segment(tr, cmd, (s, e), span_s, &unit_of);
        if let (true, Some(tw)) = (twist, &tr.twist) {
            let ch = [0, 1].map(|c| twist_channel(tr, tw, s, e, c, &unit_of));
            seg.pose_ch = Some(std::mem::replace(&mut seg.ch, ch));
        }
        out.starts[usize::from(seg.pre != [0.0, 0.0])] += 1;
        for c in &seg.ch {
            if let Some(o) = c.obs.last() {
                out.units = out.units.max(o.unit + 1);
            }
        }
        out.segments.push(seg);
    }
    out
}

/// The segment of samples `s..=e`.
fn segment(
    tr: &Trajectory,
    cmd: &[[f64; 2]],
    (s, e): (usize, usize),
    span: f64,
    unit_of: &dyn Fn(f64) -> usize,
) -> Segment {
    let t: Vec<f64> = tr.t[s..=e].to_vec();
    let u = [0, 1].map(|c| cmd[s..e].iter().map(|u| u[c]).collect::<Vec<_>>());
    // the windows: from each boundary to the first sample at least `span` later
    let mut bounds = vec![s];
    let mut cur = s;
    for k in s + 1..=e {
        if tr.t[k] - tr.t[cur] >= span - 1e-9 * (1.0 + span) {
            bounds.push(k);
            cur = k;
        }
    }
    let windows: Vec<(usize, usize)> = bounds.windows(2).map(|w| (w[0], w[1])).collect();
    let rate = |(a, b): (usize, usize), z: f64, first: bool| Obs {
        ia: a - s,
        ib: b - s,
        z,
        unit: unit_of(tr.t[a]),
        follows: !first,
    };
    let mut v = Channel {
        q: t.clone(),
        obs: Vec::new(),
    };
    for (j, &(a, b)) in windows.iter().enumerate() {
        let th = 0.5 * (tr.yaw[a] + tr.yaw[b]);
        let (sn, cs) = th.sin_cos();
        let z = ((tr.x[b] - tr.x[a]) * cs + (tr.y[b] - tr.y[a]) * sn) / (tr.t[b] - tr.t[a]);
        v.obs.push(rate((a, b), z, j == 0));
    }
    let w = if tr.heading_derived {
        chord_rates(tr, &windows, unit_of)
    } else {
        let mut w = Channel {
            q: t.clone(),
            obs: Vec::new(),
        };
        for (j, &(a, b)) in windows.iter().enumerate() {
            let z = (tr.yaw[b] - tr.yaw[a]) / (tr.t[b] - tr.t[a]);
            w.obs.push(rate((a, b), z, j == 0));
        }
        w
    };
    let pre = if starts_at_rest(tr, cmd, s, &v) {
        [0.0, 0.0]
    } else if s > 0 && cmd[s - 1].iter().all(|c| c.is_finite()) {
        cmd[s - 1]
    } else {
        cmd[s]
    };
    Segment {
        t,
        cmd: u,
        pre,
        ch: [v, w],
        pose_ch: None,
    }
}

/// Velocity `c` of the logged twist at every sample of `s..=e` where it is finite (point
/// observations: the rate at the sample's time, before that sample's command acts).
fn twist_channel(
    tr: &Trajectory,
    tw: &[[f64; 2]],
    s: usize,
    e: usize,
    c: usize,
    unit_of: &dyn Fn(f64) -> usize,
) -> Channel {
    let mut ch = Channel {
        q: tr.t[s..=e].to_vec(),
        obs: Vec::new(),
    };
    for k in s..=e {
        if tw[k][c].is_finite() {
            ch.obs.push(Obs {
                ia: k - s,
                ib: k - s,
                z: tw[k][c],
                unit: unit_of(tr.t[k]),
                follows: false,
            });
        }
    }
    ch
}

/// Whether the segment starting at sample `s` starts at rest ([`START_RULE`]).
fn starts_at_rest(tr: &Trajectory, cmd: &[[f64; 2]], s: usize, v: &Channel) -> bool {
    if let Some(tw) = &tr.twist {
        let [a, b] = tw[s];
        if a.is_finite() && b.is_finite() {
            return a.abs() < REST_TWIST[0] && b.abs() < REST_TWIST[1];
        }
    }
    let Some(first) = v.obs.first() else {
        return true;
    };
    let limit = (0.5 * cmd[s][0].abs()).max(REST_TWIST[0]);
    first.z.abs() < limit
}

/// ω from the directions of the chords of consecutive windows (no logged yaw).
fn chord_rates(
    tr: &Trajectory,
    windows: &[(usize, usize)],
    unit_of: &dyn Fn(f64) -> usize,
) -> Channel {
    // each usable chord: (its window's index, middle time, direction)
    let mut chords: Vec<(usize, f64, f64)> = Vec::new();
    for (j, &(a, b)) in windows.iter().enumerate() {
        let (dx, dy) = (tr.x[b] - tr.x[a], tr.y[b] - tr.y[a]);
        if dx.hypot(dy) >= CHORD_MIN_M {
            chords.push((j, 0.5 * (tr.t[a] + tr.t[b]), dy.atan2(dx)));
        }
    }
    let mut ch = Channel::default();
    let mut last: Option<usize> = None; // the chord the previous observation ended on
    for p in chords.windows(2) {
        let ((ja, ma, ca), (jb, mb, cb)) = (p[0], p[1]);
        let turn = wrap_heading(cb - ca);
        if jb != ja + 1 || mb <= ma || turn.abs() >= std::f64::consts::FRAC_PI_2 {
            last = None;
            continue;
        }
        if ch.q.last() != Some(&ma) {
            ch.q.push(ma);
        }
        let ia = ch.q.len() - 1;
        ch.q.push(mb);
        ch.obs.push(Obs {
            ia,
            ib: ia + 1,
            z: turn / (mb - ma),
            unit: unit_of(ma),
            follows: last == Some(ja),
        });
        last = Some(jb);
    }
    ch
}
