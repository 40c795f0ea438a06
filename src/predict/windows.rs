//! The prediction windows of one recording and the open-loop roll-outs over them.
//!
//! A window starts at a logged sample `i` and ends at the target time `T = tᵢ + H` (or, for the
//! one-sample horizon, at the next sample with a later time stamp). It is usable when every
//! sample interval from `i` up to the first sample at or after `T` is free of a backward time
//! step, of a gap and of a missing command; the first fault met, in time order, is the reason
//! it is skipped. A repeated time stamp (Δt = 0) is kept: its command holds for no time.

use crate::dataset::Trajectory;
use crate::model::{euler_step, wrap_heading, zoh_step, Pose};
use crate::results::predict::Skipped;

/// Why a window was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skip {
    /// The recording ends before the target time.
    EndOfRecording,
    /// A time stamp inside the window lies before the one it follows.
    TimeReversal,
    /// A sample interval inside the window is longer than the gap threshold.
    Gap,
    /// A command (the twist, for the twist predictors) inside the window is missing.
    MissingCommand,
}

impl Skipped {
    /// Counts one skipped window.
    pub fn add(&mut self, s: Skip) {
        match s {
            Skip::EndOfRecording => self.end_of_recording += 1,
            Skip::TimeReversal => self.time_reversal += 1,
            Skip::Gap => self.gap += 1,
            Skip::MissingCommand => self.missing_command += 1,
        }
    }

    /// Adds the counts of `o`.
    pub fn merge(&mut self, o: &Skipped) {
        self.gap += o.gap;
        self.missing_command += o.missing_command;
        self.end_of_recording += o.end_of_recording;
        self.time_reversal += o.time_reversal;
    }

    /// All skipped windows.
    pub fn total(&self) -> usize {
        self.gap + self.missing_command + self.end_of_recording + self.time_reversal
    }
}

/// Where a window ends.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Target {
    /// At the start time plus this horizon [s].
    Horizon(f64),
    /// At the next sample with a later time stamp.
    NextSample,
}

/// A usable window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Window {
    /// Index of the start sample.
    pub start: usize,
    /// Index of the first sample at or after the target time.
    pub end: usize,
    /// The target time [s].
    pub t_end: f64,
    /// Whether the target time is sample `end`'s (else the logged pose is interpolated).
    pub on_sample: bool,
}

/// How close a sample's time must be to the target time to count as on it [s].
fn tolerance(t: f64) -> f64 {
    1e-9 * (1.0 + t.abs())
}

/// One recording's samples prepared for windows: the time stamps `t`, the command of each sample
/// (`inputs`, NaN where missing) and the gap threshold, with two indices made in one backward
/// pass so that a window is found in O(log n) and rolled out over its distinct time stamps
/// only, whatever the runs of repeated stamps (a run of 10⁶ equal stamps once made the
/// sample-by-sample scan quadratic).
pub(crate) struct Samples<'a> {
    t: &'a [f64],
    inputs: &'a [[f64; 2]],
    gap_s: f64,
    /// `fault[k]`: the first sample interval j ≥ k (from sample j to j + 1) with a fault, or
    /// n − 1 (the end of the recording) when there is none.
    fault: Vec<usize>,
    /// `later[k]`: the first sample after k whose time stamp differs from `t[k]` (n if none).
    later: Vec<usize>,
    /// Time stamps looked at by the searches and roll-outs (the cost, for tests).
    visits: std::cell::Cell<usize>,
}

impl<'a> Samples<'a> {
    /// The indices of `t` and `inputs` (equal lengths) with intervals longer than `gap_s` a gap.
    pub(crate) fn new(t: &'a [f64], inputs: &'a [[f64; 2]], gap_s: f64) -> Self {
        let n = t.len();
        let mut fault = vec![n.saturating_sub(1); n];
        let mut later = vec![n; n];
        for k in (0..n.saturating_sub(1)).rev() {
            let faulty = interval_fault(t, inputs, gap_s, k).is_some();
            fault[k] = if faulty { k } else { fault[k + 1] };
            later[k] = if t[k + 1] != t[k] {
                k + 1
            } else {
                later[k + 1]
            };
        }
        Samples {
            t,
            inputs,
            gap_s,
            fault,
            later,
            visits: std::cell::Cell::new(0),
        }
    }

    /// Time stamps looked at so far.
    #[cfg(test)]
    pub(crate) fn visits(&self) -> usize {
        self.visits.get()
    }

    fn visit(&self, k: usize) {
        self.visits.set(self.visits.get() + k);
    }

    /// The first index in `lo..hi` at which `pred` turns false (`pred` true on a prefix of the
    /// non-decreasing stamps there), by bisection.
    fn first_not(&self, lo: usize, hi: usize, pred: impl Fn(f64) -> bool) -> usize {
        lo + self.t[lo..hi].partition_point(|&x| {
            self.visit(1);
            pred(x)
        })
    }

    /// The window from sample `i` to `target`: the first sample at or after the target time
    /// met before the first faulty interval, else that fault (the end of the recording when
    /// none), exactly as a sample-by-sample scan in time order finds them.
    pub(crate) fn scan(&self, i: usize, target: Target) -> Result<Window, Skip> {
        let t = self.t;
        // samples i + 1 ..= f are reached through fault-free intervals, so their stamps do
        // not decrease
        let f = self.fault[i];
        let found = match target {
            Target::Horizon(h) => {
                let t_target = t[i] + h;
                let tol = tolerance(t_target);
                let k = self.first_not(i + 1, f + 1, |x| x < t_target - tol);
                (k <= f).then(|| {
                    let on_sample = t[k] <= t_target + tol;
                    Window {
                        start: i,
                        end: k,
                        t_end: if on_sample { t[k] } else { t_target },
                        on_sample,
                    }
                })
            }
            Target::NextSample => {
                self.visit(1);
                let k = self.later[i];
                (k <= f).then(|| Window {
                    start: i,
                    end: k,
                    t_end: t[k],
                    on_sample: true,
                })
            }
        };
        found.ok_or_else(|| {
            interval_fault(t, self.inputs, self.gap_s, f).unwrap_or(Skip::EndOfRecording)
        })
    }

    /// The plant's exact step: each sample's input held (zero-order hold) over its interval,
    /// the last interval cut at the target time, from `pose`. Intervals of zero length are
    /// stepped over a run at a time.
    pub(crate) fn roll_exact(&self, w: &Window, pose: Pose) -> Pose {
        let (t, inputs) = (self.t, self.inputs);
        let mut p = pose;
        let mut k = w.start;
        while k < w.end {
            // the run of stamps equal to t[k] ends at j; only the interval j → j + 1 has length
            let j = self.later[k] - 1;
            self.visit(1);
            if j >= w.end {
                break;
            }
            let dt = t[j + 1].min(w.t_end) - t[j];
            if dt > 0.0 {
                p = zoh_step(p, inputs[j], dt);
            }
            k = j + 1;
        }
        p
    }

    /// The actor's prediction: `steps` Euler steps of length `h` from `pose`, each under the
    /// input in effect at the step's start (the last sample at or before it).
    pub(crate) fn roll_euler(&self, w: &Window, pose: Pose, h: f64, steps: usize) -> Pose {
        let t = self.t;
        let mut p = pose;
        let mut k = w.start;
        for s in 0..steps {
            let tau = t[w.start] + s as f64 * h;
            let lim = tau + tolerance(tau);
            // the last sample before the window's end at or before the step's start
            k = self.first_not(k + 1, w.end.max(k + 1), |x| x <= lim) - 1;
            p = euler_step(p, self.inputs[k], h);
        }
        p
    }
}

/// The fault of the sample interval from `k` to `k + 1`, checked in this order: the end of the
/// recording, a backward time step, a gap, a missing command.
fn interval_fault(t: &[f64], inputs: &[[f64; 2]], gap_s: f64, k: usize) -> Option<Skip> {
    if k + 1 >= t.len() {
        return Some(Skip::EndOfRecording);
    }
    let dt = t[k + 1] - t[k];
    if dt < 0.0 {
        return Some(Skip::TimeReversal);
    }
    if dt > gap_s {
        return Some(Skip::Gap);
    }
    if !(inputs[k][0].is_finite() && inputs[k][1].is_finite()) {
        return Some(Skip::MissingCommand);
    }
    None
}

/// The logged pose at the window's end: sample `end`, or linear between the two samples around
/// the target time (heading on the unwrapped angle).
pub(crate) fn logged_at(tr: &Trajectory, w: &Window) -> Pose {
    if w.on_sample {
        return tr.pose(w.end);
    }
    let (a, b) = (w.end - 1, w.end);
    let s = (w.t_end - tr.t[a]) / (tr.t[b] - tr.t[a]);
    let (pa, pb) = (tr.pose(a), tr.pose(b));
    [0, 1, 2].map(|i| pa[i] + s * (pb[i] - pa[i]))
}

/// Position error [m] and absolute heading error [rad, wrapped to [0, π]] of `pred` against
/// `logged`.
pub(crate) fn errors(pred: Pose, logged: Pose) -> (f64, f64) {
    (
        (pred[0] - logged[0]).hypot(pred[1] - logged[1]),
        wrap_heading(pred[2] - logged[2]).abs(),
    )
}

/// The twist derived from the pose over the window (one sample interval): the displacement
/// projected on the start heading, and the heading change, each over the interval.
pub(crate) fn derived_twist(tr: &Trajectory, w: &Window) -> [f64; 2] {
    let (a, b) = (w.start, w.end);
    let dt = tr.t[b] - tr.t[a];
    let (s, c) = tr.yaw[a].sin_cos();
    let (dx, dy) = (tr.x[b] - tr.x[a], tr.y[b] - tr.y[a]);
    [(c * dx + s * dy) / dt, (tr.yaw[b] - tr.yaw[a]) / dt]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t_grid(n: usize, dt: f64) -> Vec<f64> {
        (0..n).map(|k| k as f64 * dt).collect()
    }

    #[test]
    fn a_window_ends_at_the_first_sample_at_or_after_the_target() {
        let t = [0.0, 0.04, 0.11, 0.2, 0.29];
        let u = [[0.1, 0.0]; 5];
        let s = Samples::new(&t, &u, 0.5);
        let w = s.scan(0, Target::Horizon(0.2)).unwrap();
        assert_eq!((w.end, w.on_sample), (3, true));
        let w = s.scan(1, Target::Horizon(0.2)).unwrap();
        assert_eq!((w.end, w.on_sample), (4, false));
        assert!((w.t_end - 0.24).abs() < 1e-15);
        assert_eq!(s.scan(2, Target::Horizon(0.2)), Err(Skip::EndOfRecording));
    }

    #[test]
    fn the_first_fault_in_time_order_is_the_reason() {
        let t = [0.0, 0.1, 0.05, 0.2, 0.9, 1.0];
        let mut u = [[0.1, 0.0]; 6];
        u[0][1] = f64::NAN;
        let s = Samples::new(&t, &u, 0.5);
        assert_eq!(s.scan(0, Target::Horizon(0.3)), Err(Skip::MissingCommand));
        assert_eq!(s.scan(1, Target::Horizon(0.3)), Err(Skip::TimeReversal));
        assert_eq!(s.scan(3, Target::Horizon(0.3)), Err(Skip::Gap));
        // a repeated stamp is stepped over by the one-sample window
        let t = [0.0, 0.0, 0.05];
        let u = [[0.1, 0.0]; 3];
        let w = Samples::new(&t, &u, 0.5)
            .scan(0, Target::NextSample)
            .unwrap();
        assert_eq!((w.end, w.t_end), (2, 0.05));
    }

    #[test]
    fn roll_outs_by_hand() {
        let t = t_grid(5, 0.05);
        let u = [[0.2, 1.0], [0.2, 1.0], [0.1, -1.0], [0.1, -1.0], [0.0, 0.0]];
        let s = Samples::new(&t, &u, 0.5);
        let w = s.scan(0, Target::Horizon(0.2)).unwrap();
        // Euler at h = 0.1: the inputs of t = 0 and t = 0.1
        let p = s.roll_euler(&w, [0.0; 3], 0.1, 2);
        let p1 = [0.02, 0.0, 0.1];
        let p2 = [p1[0] + 0.01 * 0.1f64.cos(), 0.01 * 0.1f64.sin(), 0.0];
        for i in 0..3 {
            assert!((p[i] - p2[i]).abs() < 1e-15, "{p:?} vs {p2:?}");
        }
        // exact: arcs of radius v/ω
        let p = s.roll_exact(&w, [0.0; 3]);
        let q1 = [0.2 * 0.1f64.sin(), 0.2 * (1.0 - 0.1f64.cos()), 0.1];
        let q2 = [
            q1[0] - 0.1 * (0.0f64.sin() - 0.1f64.sin()),
            q1[1] + 0.1 * (0.0f64.cos() - 0.1f64.cos()),
            0.0,
        ];
        for i in 0..3 {
            assert!((p[i] - q2[i]).abs() < 1e-12, "{p:?} vs {q2:?}");
        }
    }

    /// The sample-by-sample scan and roll-outs these indices replace, kept as the reference.
    fn scan_by_sample(
        t: &[f64],
        u: &[[f64; 2]],
        gap: f64,
        i: usize,
        target: Target,
    ) -> Result<Window, Skip> {
        let t_target = match target {
            Target::Horizon(h) => t[i] + h,
            Target::NextSample => f64::NAN,
        };
        let mut k = i;
        loop {
            if let Some(f) = interval_fault(t, u, gap, k) {
                return Err(f);
            }
            k += 1;
            let tol = tolerance(t_target);
            match target {
                Target::Horizon(_) if t[k] >= t_target - tol => {
                    let on_sample = t[k] <= t_target + tol;
                    let t_end = if on_sample { t[k] } else { t_target };
                    return Ok(Window {
                        start: i,
                        end: k,
                        t_end,
                        on_sample,
                    });
                }
                Target::NextSample if t[k] > t[i] => {
                    return Ok(Window {
                        start: i,
                        end: k,
                        t_end: t[k],
                        on_sample: true,
                    });
                }
                _ => {}
            }
        }
    }

    fn roll_exact_by_sample(t: &[f64], u: &[[f64; 2]], w: &Window, pose: Pose) -> Pose {
        let mut p = pose;
        for k in w.start..w.end {
            let dt = t[k + 1].min(w.t_end) - t[k];
            if dt > 0.0 {
                p = zoh_step(p, u[k], dt);
            }
        }
        p
    }

    fn roll_euler_by_sample(
        t: &[f64],
        u: &[[f64; 2]],
        w: &Window,
        pose: Pose,
        h: f64,
        steps: usize,
    ) -> Pose {
        let mut p = pose;
        let mut k = w.start;
        for s in 0..steps {
            let tau = t[w.start] + s as f64 * h;
            while k + 1 < w.end && t[k + 1] <= tau + tolerance(tau) {
                k += 1;
            }
            p = euler_step(p, u[k], h);
        }
        p
    }

    #[test]
    fn the_indices_find_what_a_scan_by_sample_finds_bit_for_bit() {
        // a messy log: repeated stamps, a reversal, a gap, missing commands, jitter
        let mut rng = 0x2545f4914f6cdd1du64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut t, mut u) = (vec![0.0], vec![[0.1, 0.2]]);
        for _ in 0..600 {
            let r = next();
            let dt = match r {
                r if r < 0.3 => 0.0,
                r if r < 0.33 => -0.02,
                r if r < 0.35 => 0.7,
                _ => 0.01 + 0.05 * next(),
            };
            t.push(t.last().unwrap() + dt);
            let c = if next() < 0.03 {
                f64::NAN
            } else {
                next() - 0.5
            };
            u.push([0.2 * c, 2.0 * (next() - 0.5)]);
        }
        let s = Samples::new(&t, &u, 0.5);
        for target in [
            Target::NextSample,
            Target::Horizon(0.1),
            Target::Horizon(0.4),
        ] {
            for i in 0..t.len() {
                let want = scan_by_sample(&t, &u, 0.5, i, target);
                assert_eq!(s.scan(i, target), want, "sample {i}, {target:?}");
                if let Ok(w) = want {
                    let p0 = [0.3, -0.2, 1.0];
                    let (a, b) = (s.roll_exact(&w, p0), roll_exact_by_sample(&t, &u, &w, p0));
                    assert_eq!(a, b);
                    let (a, b) = (
                        s.roll_euler(&w, p0, 0.1, 4),
                        roll_euler_by_sample(&t, &u, &w, p0, 0.1, 4),
                    );
                    assert_eq!(a, b);
                }
            }
        }
    }

    #[test]
    fn runs_of_equal_stamps_cost_n_log_n_not_n_squared() {
        // 100 000 samples at one stamp, then a few at 0.05 s: every window from the run
        // reaches past it, which the scan by sample walked sample by sample (5·10⁹ visits)
        let n = 100_000;
        let mut t = vec![1.0; n];
        t.extend((1..=20).map(|k| 1.0 + 0.05 * k as f64));
        let u = vec![[0.1, 0.5]; t.len()];
        let s = Samples::new(&t, &u, 0.5);
        let mut used = 0;
        for target in [Target::NextSample, Target::Horizon(0.2)] {
            for i in 0..t.len() {
                if let Ok(w) = s.scan(i, target) {
                    used += 1;
                    s.roll_exact(&w, [0.0; 3]);
                    s.roll_euler(&w, [0.0; 3], 0.1, 2);
                }
            }
        }
        assert!(used >= 2 * n, "windows from the run are usable ({used})");
        let m = t.len() as f64;
        let bound = 2.0 * 4.0 * m * m.log2();
        assert!(
            (s.visits() as f64) < bound,
            "{} stamps looked at, more than 8·n·log₂n = {bound:.0}",
            s.visits()
        );
    }
}
