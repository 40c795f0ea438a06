//! `mpcrl dataset predict`: how far the model's open-loop predictions are from the logged poses.
//!
//! From each logged sample that has the logged commands up to the horizon, the unicycle is
//! rolled forward under those commands and compared with the logged pose at the same time (the
//! logged sample there, or the pose interpolated linearly between the two samples around it,
//! counted as `interpolated`). Two predictors, the same windows:
//!
//! - `euler`: the actor's prediction, explicit Euler steps of the prediction step h, each under
//!   the logged command in effect at the step's start ([`crate::model::euler_step`]);
//! - `exact`: the plant's exact step, each logged command held over its own sample interval
//!   ([`crate::model::zoh_step`]).
//!
//! Recordings without commands but with a logged twist (the Burger bags that have one, the
//! ROS 1 run) get the part that needs no command: `exact-twist`, the exact step under the logged
//! twist from each sample to the next (a one-sample horizon), and `derived-twist`, the twist
//! derived from the pose over each sample interval against the logged one.
//!
//! Windows follow the dataset rules ([`windows`]): a window crossing a gap, a backward time step
//! or a missing command is skipped and counted by its reason, never bridged. Results are grouped
//! per robot ([`inputs`]) and per recording ([`Row`]) and written as predict.json, predict.csv
//! with predict.md and predict.svg ([`write`]).

mod eval;
mod inputs;
mod output;
mod windows;

use std::collections::BTreeMap;

pub(crate) use eval::csv_cell;
pub use inputs::{expand, Input, Inputs, EMBEDDED_ROBOT, UNKNOWN_ROBOT};
pub use output::{summary, to_csv, write};
pub use windows::Skip;

use crate::dataset::{Format, QualityLimits};
use crate::input::InputError;
use crate::results::predict::{Prediction, Predictor};

/// The most horizons one prediction takes.
pub const MAX_HORIZONS: usize = 50;

/// The most prediction steps a horizon may span.
pub const MAX_STEPS: usize = 100_000;

/// The default horizons [s]: the paper's 0.2 to 1.2 s.
pub const DEFAULT_HORIZONS: [f64; 6] = [0.2, 0.4, 0.6, 0.8, 1.0, 1.2];

/// How the prediction is compared with the log.
pub const COMPARISON: &str = "the logged pose at the predicted time: the logged sample when the \
    horizon falls on one (within 1e-9 s), else the pose interpolated linearly between the two \
    samples around it (heading on the unwrapped angle); such windows are counted as interpolated";

/// The heading derivation where a recording logs no yaw (the Waffle runs).
pub const HEADING_DERIVED: &str = "derived from the path (the log has no yaw): at each sample, \
    the direction of motion to the first later sample at least 1 cm away, held where the robot \
    stands still and after the last motion, unwrapped (the reader's dataset::derive_heading); it \
    is each window's initial heading and the heading the prediction is compared with";

/// The settings of a prediction.
#[derive(Clone, Debug)]
pub struct PredictOptions {
    /// Horizons [s], each a whole number of prediction steps (see [`check_horizons`]).
    pub horizons_s: Vec<f64>,
    /// The Euler prediction step h [s].
    pub pred_step_s: f64,
    /// Force a format instead of detecting it.
    pub format: Option<Format>,
    /// Remove isolated outlier samples first (the heading is then derived again).
    pub drop_outliers: bool,
    /// Thresholds of the findings; `gap_s` is the gap rule.
    pub limits: QualityLimits,
    /// Also write every window (windows.csv).
    pub windows: bool,
}

/// Checks the horizons against the prediction step and returns them sorted, without repeats:
/// each finite, > 0 and a whole number (≥ 1, ≤ [`MAX_STEPS`]) of prediction steps, at most
/// [`MAX_HORIZONS`] of them. The error names the flag.
pub fn check_horizons(horizons: &[f64], pred_step: f64) -> Result<Vec<f64>, String> {
    if !(pred_step.is_finite() && pred_step > 0.0) {
        return Err(format!(
            "invalid value for --pred-step: must be a finite number > 0, got {pred_step}"
        ));
    }
    if horizons.is_empty() {
        return Err("invalid value for --horizons: no horizon given".into());
    }
    if horizons.len() > MAX_HORIZONS {
        return Err(format!(
            "invalid value for --horizons: {} horizons, at most {MAX_HORIZONS}",
            horizons.len()
        ));
    }
    for &h in horizons {
        if !(h.is_finite() && h > 0.0) {
            return Err(format!(
                "invalid value for --horizons: {h} is not a finite number > 0"
            ));
        }
        let r = h / pred_step;
        if (r - r.round()).abs() > 1e-6 * r.max(1.0) || r.round() < 1.0 {
            return Err(format!(
                "invalid value for --horizons: {h} s is not a whole number of prediction steps \
                 (--pred-step {pred_step} s)"
            ));
        }
        if r.round() > MAX_STEPS as f64 {
            return Err(format!(
                "invalid value for --horizons: {h} s is {} prediction steps, at most {MAX_STEPS}",
                r.round()
            ));
        }
    }
    let mut v = horizons.to_vec();
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * pred_step);
    Ok(v)
}

/// The skip reasons in words.
fn skip_reasons() -> BTreeMap<&'static str, &'static str> {
    BTreeMap::from([
        (
            "gap",
            "a sample interval inside the window is longer than gap_s",
        ),
        (
            "missing_command",
            "a command inside the window is missing (the twist, for exact-twist and derived-twist)",
        ),
        ("end_of_recording", "the recording ends before the horizon"),
        (
            "time_reversal",
            "a time stamp inside the window lies before the one it follows",
        ),
    ])
}

/// Runs the prediction over `inputs`; `before_each` is called before each recording is read.
pub fn run(
    inputs: &Inputs,
    opts: &PredictOptions,
    mut before_each: impl FnMut(&Input),
) -> Result<Prediction, InputError> {
    let horizons =
        check_horizons(&opts.horizons_s, opts.pred_step_s).map_err(|msg| InputError::File {
            path: "command line".into(),
            msg,
        })?;
    let opts = PredictOptions {
        horizons_s: horizons,
        ..opts.clone()
    };
    let mut groups = eval::Groups::new(&opts.horizons_s);
    let mut recordings = Vec::with_capacity(inputs.recordings.len());
    let mut windows_csv = opts.windows.then(eval::windows_header);
    for input in &inputs.recordings {
        before_each(input);
        let (info, cells) = eval::recording(input, &opts, &mut windows_csv)?;
        groups.add(&info, cells);
        recordings.push(info);
    }
    Ok(Prediction {
        rows: groups.rows(),
        horizons_s: opts.horizons_s,
        pred_step_s: opts.pred_step_s,
        gap_s: opts.limits.gap_s,
        drop_outliers: opts.drop_outliers,
        comparison: COMPARISON,
        heading_derivation: HEADING_DERIVED,
        predictors: Predictor::ALL
            .into_iter()
            .map(|p| (p.name(), p.describe()))
            .collect(),
        skip_reasons: skip_reasons(),
        recordings,
        not_recordings: inputs.not_recordings.clone(),
        windows_csv,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::predict::Stats;

    #[test]
    fn horizons_are_checked_against_the_prediction_step() {
        assert_eq!(
            check_horizons(&[0.4, 0.2, 0.2], 0.1).unwrap(),
            vec![0.2, 0.4]
        );
        assert!(check_horizons(&DEFAULT_HORIZONS, 0.1).is_ok());
        for (h, step, needle) in [
            (vec![0.0], 0.1, "--horizons"),
            (vec![-0.2], 0.1, "--horizons"),
            (vec![0.25], 0.1, "whole number"),
            (vec![0.05], 0.1, "whole number"),
            (vec![f64::NAN], 0.1, "--horizons"),
            (vec![0.2; 51], 0.1, "at most 50"),
            (vec![], 0.1, "no horizon"),
            (vec![0.2], 0.0, "--pred-step"),
            (vec![1e6], 0.1, "at most"),
        ] {
            let e = check_horizons(&h, step).unwrap_err();
            assert!(e.contains(needle), "{h:?}/{step}: {e}");
        }
    }

    #[test]
    fn stats_of_a_few_values() {
        let s = Stats::of(&mut [3.0, 1.0, 2.0]);
        assert_eq!((s.median, s.max), (2.0, 3.0));
        assert!((s.p95 - 2.9).abs() < 1e-12);
        assert!(Stats::of(&mut []).median.is_nan());
    }
}
