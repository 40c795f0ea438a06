//! Quality findings of a trajectory, and the optional cleaning steps.
//!
//! Findings are reported, never fixed silently. Cleaning is opt-in (`drop_outliers`,
//! `split_at_gaps`) and every action is counted in [`Cleaning`].

use serde::{Deserialize, Serialize};

use super::Trajectory;

/// Kinds of fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FindingKind {
    /// A single sample far from both neighbours (a spike out and back).
    Outlier,
    /// A position change faster than the robot can drive (not an isolated spike).
    PositionJump,
    /// A time step longer than the gap threshold.
    Gap,
    /// A time step ≤ 0.
    NonIncreasingTime,
    /// A heading change between samples faster than the robot can turn.
    HeadingJump,
    /// A logged (twist) turn rate beyond what the robot can turn, e.g. a driver's yaw-wrap artefact.
    TurnRateSpike,
    /// A twist present in the log but zero throughout (the driver did not fill it).
    ZeroTwist,
}

impl FindingKind {
    /// The kind in words.
    pub fn describe(self) -> &'static str {
        match self {
            FindingKind::Outlier => "outlier: one sample far from both neighbours",
            FindingKind::PositionJump => "position jump faster than the robot can drive",
            FindingKind::Gap => "gap in time",
            FindingKind::NonIncreasingTime => "non-increasing time stamp",
            FindingKind::HeadingJump => "heading jump faster than the robot can turn",
            FindingKind::TurnRateSpike => {
                "logged turn rate beyond what the robot can turn (yaw-wrap artefact)"
            }
            FindingKind::ZeroTwist => "twist logged but all zero (not filled by the driver)",
        }
    }
}

/// One kind of fault with its count and where it first occurs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Finding {
    /// Kind.
    pub kind: FindingKind,
    /// The kind in words.
    pub description: String,
    /// How many samples (or steps) show it.
    pub count: usize,
    /// Sample indices of the first few occurrences (0-based data rows).
    pub first_indices: Vec<usize>,
    /// Times [s] of the first few occurrences.
    pub first_times: Vec<f64>,
    /// The largest value seen (a speed, a gap length, a turn rate, …), where meaningful.
    pub worst: Option<f64>,
}

/// Thresholds for the findings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QualityLimits {
    /// Fastest plausible speed [m/s] (default 1.0: four times a TurtleBot3's).
    pub max_speed: f64,
    /// Fastest plausible turn rate [rad/s] (default 3: just above the Burger's 2.84).
    pub max_turn_rate: f64,
    /// A time step longer than this is a gap [s] (default 0.5).
    pub gap_s: f64,
}

impl Default for QualityLimits {
    fn default() -> Self {
        QualityLimits {
            max_speed: 1.0,
            max_turn_rate: 3.0,
            gap_s: 0.5,
        }
    }
}

struct Acc {
    kind: FindingKind,
    idx: Vec<usize>,
    times: Vec<f64>,
    count: usize,
    worst: Option<f64>,
}

impl Acc {
    fn new(kind: FindingKind) -> Self {
        Acc {
            kind,
            idx: Vec::new(),
            times: Vec::new(),
            count: 0,
            worst: None,
        }
    }
    fn add(&mut self, k: usize, t: f64, value: Option<f64>) {
        self.count += 1;
        if self.idx.len() < 5 {
            self.idx.push(k);
            self.times.push(t);
        }
        if let Some(v) = value {
            self.worst = Some(self.worst.map_or(v, |w: f64| w.max(v)));
        }
    }
    fn finish(self) -> Option<Finding> {
        (self.count > 0).then(|| Finding {
            kind: self.kind,
            description: self.kind.describe().to_string(),
            count: self.count,
            first_indices: self.idx,
            first_times: self.times,
            worst: self.worst,
        })
    }
}

/// Indices of isolated spikes: sample k is far (beyond what the robot can drive) from both
/// neighbours while the neighbours are close to each other (within reach, or within a tenth of
/// the spike).
fn outliers(tr: &Trajectory, lim: &QualityLimits) -> Vec<usize> {
    let n = tr.len();
    let dist = |a: usize, b: usize| (tr.x[a] - tr.x[b]).hypot(tr.y[a] - tr.y[b]);
    let reach = |a: usize, b: usize| lim.max_speed * (tr.t[b] - tr.t[a]).abs().max(0.05) + 0.05;
    let mut out = Vec::new();
    for k in 0..n {
        let far_prev = k > 0 && dist(k - 1, k) > reach(k - 1, k);
        let far_next = k + 1 < n && dist(k, k + 1) > reach(k, k + 1);
        // the neighbours are close to each other compared with the spike (a real move or an
        // odometry correction may still separate them)
        let neighbours_close = k > 0
            && k + 1 < n
            && dist(k - 1, k + 1)
                <= reach(k - 1, k + 1).max(0.1 * dist(k - 1, k).min(dist(k, k + 1)));
        let edge = (k == 0 && far_next) || (k + 1 == n && far_prev);
        if (far_prev && far_next && neighbours_close) || edge {
            out.push(k);
        }
    }
    out
}

/// Finds the faults of `tr`.
pub fn findings(tr: &Trajectory, lim: &QualityLimits) -> Vec<Finding> {
    let n = tr.len();
    let spikes = outliers(tr, lim);
    let mut is_spike = vec![false; n];
    let mut acc_out = Acc::new(FindingKind::Outlier);
    for &k in &spikes {
        is_spike[k] = true;
        let d = if k > 0 {
            (tr.x[k] - tr.x[k - 1]).hypot(tr.y[k] - tr.y[k - 1])
        } else {
            0.0
        };
        acc_out.add(k, tr.t[k], Some(d));
    }
    let mut jump = Acc::new(FindingKind::PositionJump);
    let mut gap = Acc::new(FindingKind::Gap);
    let mut nonincr = Acc::new(FindingKind::NonIncreasingTime);
    let mut heading = Acc::new(FindingKind::HeadingJump);
    let mut spike = Acc::new(FindingKind::TurnRateSpike);
    for k in 1..n {
        let dt = tr.t[k] - tr.t[k - 1];
        if dt <= 0.0 {
            nonincr.add(k, tr.t[k], Some(-dt));
        }
        if dt > lim.gap_s {
            gap.add(k, tr.t[k - 1], Some(dt));
        }
        if !is_spike[k] && !is_spike[k - 1] {
            let d = (tr.x[k] - tr.x[k - 1]).hypot(tr.y[k] - tr.y[k - 1]);
            if d > lim.max_speed * dt.max(0.05) + 0.05 {
                jump.add(k, tr.t[k], Some(d / dt.max(1e-9)));
            }
        }
        if !tr.heading_derived {
            let dy = (tr.yaw[k] - tr.yaw[k - 1]).abs();
            if dy > lim.max_turn_rate * dt.max(0.05) + 0.05 {
                heading.add(k, tr.t[k], Some(dy / dt.max(1e-9)));
            }
        }
    }
    if let Some(tw) = &tr.twist {
        for (k, w) in tw.iter().enumerate() {
            if w[1].abs() > lim.max_turn_rate {
                spike.add(k, tr.t[k], Some(w[1].abs()));
            }
        }
    }
    let mut zero = Acc::new(FindingKind::ZeroTwist);
    if tr.twist_all_zero {
        zero.count = n;
    }
    [acc_out, jump, gap, nonincr, heading, spike, zero]
        .into_iter()
        .filter_map(Acc::finish)
        .collect()
}

/// What cleaning did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Cleaning {
    /// Outlier samples removed.
    pub outliers_dropped: usize,
    /// Samples removed because their time did not increase.
    pub non_increasing_dropped: usize,
    /// Segments after splitting at gaps (1 when not split).
    pub segments: usize,
}

/// Optionally drops outliers, then optionally splits at gaps. Returns the segments and counts.
pub fn clean(
    tr: &Trajectory,
    lim: &QualityLimits,
    drop_outliers: bool,
    split_at_gaps: bool,
) -> (Vec<Trajectory>, Cleaning) {
    let mut tr = tr.clone();
    let mut c = Cleaning::default();
    if drop_outliers {
        let spikes = outliers(&tr, lim);
        if !spikes.is_empty() {
            let mut keep = vec![true; tr.len()];
            for k in &spikes {
                keep[*k] = false;
            }
            c.outliers_dropped = spikes.len();
            tr.retain_indices(&keep);
        }
    }
    let segments = if split_at_gaps {
        let mut segs = Vec::new();
        let mut start = 0;
        for k in 1..tr.len() {
            if tr.t[k] - tr.t[k - 1] > lim.gap_s {
                segs.push(tr.slice(start..k));
                start = k;
            }
        }
        segs.push(tr.slice(start..tr.len()));
        segs
    } else {
        vec![tr]
    };
    c.segments = segments.len();
    (segments, c)
}

#[cfg(test)]
mod tests;
