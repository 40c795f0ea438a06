//! The measures of an episode beside its accumulated cost: the control effort and the
//! stabilisation time, kept in the result (also of streamed episodes, which keep no records) and
//! recomputed from the records by the report.

use super::EpisodeResult;
use crate::model::Pose;

/// Distance [m] within which the robot counts as at the goal.
pub const STABLE_DISTANCE_M: f64 = 0.05;
/// Heading tolerance [rad] of the stabilisation test.
pub const STABLE_HEADING_RAD: f64 = 0.1;
/// Hold time [s]: an episode is stabilised only when it stays within the tolerances for at least
/// this long up to its end; an entry later than the episode's length − `HOLD_S` is censored (an
/// episode that entered in its last second is not counted as stabilised).
pub const HOLD_S: f64 = 2.0;

/// A time of entry into the tolerances (stayed in to the end) of an episode of `length` seconds,
/// kept only when it leaves the hold time [`HOLD_S`] before the end (round-off of 1e-9 s allowed).
pub fn held(entry: Option<f64>, length: f64) -> Option<f64> {
    entry.filter(|t| *t <= length - HOLD_S + 1e-9)
}

/// Whether a state in the goal frame is within the stabilisation tolerances.
pub fn within_tolerance(s: &Pose) -> bool {
    s[0].hypot(s[1]) <= STABLE_DISTANCE_M && s[2].abs() <= STABLE_HEADING_RAD
}

/// First time after which the robot stays within the tolerances to the end, provided that leaves
/// at least the hold time [`HOLD_S`] before the end (None otherwise: never entered, or entered too
/// late, censored): from the records when the episode kept them, else (a streamed episode) the
/// time the episode measured while it ran.
pub fn stabilisation_time(e: &EpisodeResult) -> Option<f64> {
    let length = e.steps as f64 * e.config.dt;
    if e.records.is_empty() && e.steps > 0 {
        return held(e.stabilisation_time_s, length);
    }
    if !within_tolerance(&e.final_state) {
        return None;
    }
    let mut t = length;
    for r in e.records.iter().rev() {
        if !within_tolerance(&r.state) {
            break;
        }
        t = r.t;
    }
    held(Some(t), length)
}

/// The largest distance to the goal [m] over the hold window (the last [`HOLD_S`] seconds: the
/// states recorded at t ≥ length − `HOLD_S`, and the final state), or infinity when the heading
/// leaves its tolerance there: the episode is stabilised at a position tolerance d (heading
/// tolerance fixed) exactly when this is at most d, which gives the stabilised share as a curve
/// over d. NaN for a streamed episode (no records).
pub fn hold_distance(e: &EpisodeResult) -> f64 {
    if e.records.is_empty() && e.steps > 0 {
        return f64::NAN;
    }
    let from = e.steps as f64 * e.config.dt - HOLD_S - 1e-9;
    let tail = e.records.iter().filter(|r| r.t >= from).map(|r| &r.state);
    let mut worst = 0.0f64;
    for s in tail.chain(std::iter::once(&e.final_state)) {
        if s[2].abs() > STABLE_HEADING_RAD {
            return f64::INFINITY;
        }
        worst = worst.max(s[0].hypot(s[1]));
    }
    worst
}

/// The effort and stabilisation of an episode measured step by step, without keeping the steps:
/// the same values as [`EpisodeResult::control_effort`] and [`stabilisation_time`] compute from
/// the records.
#[derive(Clone, Debug, Default)]
pub(crate) struct Running {
    /// Σ (v² + ω²) so far, in step order.
    squares: f64,
    /// The time of the first step of the current run of steps within the tolerances.
    entered: Option<f64>,
}

impl Running {
    /// Adds the step at time `t`: the true `state` before the action, and the applied `action`.
    pub(crate) fn step(&mut self, t: f64, state: &Pose, action: &[f64; 2]) {
        self.squares += action[0] * action[0] + action[1] * action[1];
        if !within_tolerance(state) {
            self.entered = None;
        } else if self.entered.is_none() {
            self.entered = Some(t);
        }
    }

    /// The control effort Σ (v² + ω²)·δ.
    pub(crate) fn effort(&self, dt: f64) -> f64 {
        self.squares * dt
    }

    /// The stabilisation time of an episode of `steps` steps of `dt` that ended at `last`, with
    /// the hold time ([`held`]).
    pub(crate) fn stabilisation_time(&self, steps: usize, dt: f64, last: &Pose) -> Option<f64> {
        let length = steps as f64 * dt;
        held(
            within_tolerance(last).then(|| self.entered.unwrap_or(length)),
            length,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-made paths with steps of 0.5 s (the hold time 2 s: an entry at most length − 2 s
    /// counts): in, out and in again at 1.5 s of 4 s; in only at the very end, censored; the
    /// same entry at 1.5 s of 3 s, censored (later than 1 s); in from the start; out at the end.
    #[test]
    fn stabilisation_by_hand() {
        let inside = [0.03, -0.03, 0.05]; // 0.042 m, 0.05 rad
        let far = [0.1, 0.0, 0.0];
        let turned = [0.0, 0.0, 0.2];
        let dt = 0.5;
        let cases: [(&[Pose], Pose, Option<f64>); 7] = [
            (
                &[far, inside, turned, inside, inside, inside, inside, inside],
                inside,
                Some(1.5),
            ),
            (&[far, far], inside, None),
            (&[far, far, far, far, far, far], inside, None),
            (&[far, inside, turned, inside, inside, inside], inside, None),
            (&[inside, inside, inside, inside], inside, Some(0.0)),
            (&[inside, inside], far, None),
            (&[], inside, None),
        ];
        for (states, last, want) in cases {
            let mut r = Running::default();
            for (k, s) in states.iter().enumerate() {
                r.step(k as f64 * dt, s, &[0.0, 0.0]);
            }
            assert_eq!(
                r.stabilisation_time(states.len(), dt, &last),
                want,
                "{states:?}"
            );
        }
        // exactly at the hold time's edge: entered at 2 s of 4 s counts, at 2.5 s does not
        assert_eq!(held(Some(2.0), 4.0), Some(2.0));
        assert_eq!(held(Some(2.5), 4.0), None);
        assert_eq!(held(None, 4.0), None);
        assert!(within_tolerance(&[0.05, 0.0, -0.1]));
        assert!(!within_tolerance(&[0.04, 0.04, 0.0]));
    }

    /// Effort Σ(v² + ω²)·δ: (0.04 + 1) + (0.01 + 0.25) = 1.3, times δ = 0.1.
    #[test]
    fn effort_by_hand() {
        let mut r = Running::default();
        r.step(0.0, &[1.0, 0.0, 0.0], &[0.2, -1.0]);
        r.step(0.1, &[1.0, 0.0, 0.0], &[-0.1, 0.5]);
        assert!((r.effort(0.1) - 0.13).abs() < 1e-15, "{}", r.effort(0.1));
    }
}
