//! What `mpcrl dataset predict` finds (predict.json, predict.csv, the figure): each predictor's
//! position and heading errors per robot and recording at each horizon, with the recordings
//! read. [`crate::predict`] computes them; its writers and [`crate::figures`] read them.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::GroupKind;
use crate::dataset::Format;

/// A predictor (or the twist check).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Predictor {
    /// The actor's Euler prediction at the prediction step, under the logged commands.
    Euler,
    /// The plant's exact zero-order-hold step, under the logged commands.
    Exact,
    /// The exact step under the logged twist, one sample ahead.
    ExactTwist,
    /// The twist derived from the pose over each sample interval, against the logged twist at
    /// the interval's start (held over it, as a command).
    DerivedTwist,
    /// The same derived twist against the logged twist at the interval's end (a driver that
    /// differentiates its pose logs the backward difference).
    DerivedTwistEnd,
}

impl Predictor {
    /// Whether it is a twist check (errors in v and omega, no pose).
    pub fn is_twist_check(self) -> bool {
        matches!(self, Predictor::DerivedTwist | Predictor::DerivedTwistEnd)
    }

    /// Every predictor, in report order.
    pub const ALL: [Predictor; 5] = [
        Predictor::Euler,
        Predictor::Exact,
        Predictor::ExactTwist,
        Predictor::DerivedTwist,
        Predictor::DerivedTwistEnd,
    ];

    /// The name in the outputs.
    pub fn name(self) -> &'static str {
        match self {
            Predictor::Euler => "euler",
            Predictor::Exact => "exact",
            Predictor::ExactTwist => "exact-twist",
            Predictor::DerivedTwist => "derived-twist",
            Predictor::DerivedTwistEnd => "derived-twist-end",
        }
    }

    /// What it is, in words.
    pub fn describe(self) -> &'static str {
        match self {
            Predictor::Euler => {
                "the actor's prediction: Euler steps of the prediction step h, each under the \
                 logged command in effect at the step's start"
            }
            Predictor::Exact => {
                "the plant's exact step: each logged command held (zero-order hold) over its own \
                 sample interval"
            }
            Predictor::ExactTwist => {
                "the exact step under the logged twist (v, omega) as the command, from each \
                 sample to the next (horizon: one sample)"
            }
            Predictor::DerivedTwist => {
                "the twist derived from the pose over each sample interval (displacement \
                 projected on the start heading, heading change) against the logged twist held \
                 over it; errors in v [m/s] and omega [rad/s], no pose"
            }
            Predictor::DerivedTwistEnd => {
                "the same derived twist against the logged twist at the interval's end (near \
                 zero when the driver logs the backward difference of its own pose)"
            }
        }
    }
}

/// Median, 95th percentile and largest value (NaN when there are none).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// Median.
    #[serde(with = "crate::nonfinite")]
    pub median: f64,
    /// 95th percentile (linear between order statistics).
    #[serde(with = "crate::nonfinite")]
    pub p95: f64,
    /// Largest.
    #[serde(with = "crate::nonfinite")]
    pub max: f64,
}

impl Stats {
    /// All NaN: nothing measured.
    pub const NONE: Stats = Stats {
        median: f64::NAN,
        p95: f64::NAN,
        max: f64::NAN,
    };

    /// The statistics of `v` (sorted in place).
    pub fn of(v: &mut [f64]) -> Stats {
        if v.is_empty() {
            return Stats::NONE;
        }
        v.sort_by(f64::total_cmp);
        Stats {
            median: crate::stats::quantile(v, 0.5),
            p95: crate::stats::quantile(v, 0.95),
            max: v[v.len() - 1],
        }
    }
}

/// One group × predictor × horizon (a row of predict.csv).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// What the row groups.
    pub group_kind: GroupKind,
    /// The robot, or the recording's source.
    pub group: String,
    /// The robot.
    pub robot: String,
    /// Recordings the predictor applies to in the group.
    pub recordings: usize,
    /// Predictor.
    pub predictor: Predictor,
    /// The horizon: `0.2 s`, or `1 sample`.
    pub horizon: String,
    /// The horizon [s]; for `1 sample`, the median interval of the windows used.
    #[serde(with = "crate::nonfinite")]
    pub horizon_s: f64,
    /// Windows used.
    pub windows: usize,
    /// Of those, windows whose end fell between two samples (logged pose interpolated).
    pub interpolated: usize,
    /// Windows skipped, by reason.
    pub skipped: Skipped,
    /// Where the heading came from: `logged`, `derived`, or both (`derived+logged`).
    pub heading: String,
    /// Position error [m].
    pub position_m: Stats,
    /// Absolute heading error [rad].
    pub heading_rad: Stats,
    /// Absolute error of the derived linear velocity [m/s] (the twist checks only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub v_mps: Option<Stats>,
    /// Absolute error of the derived turn rate [rad/s] (the twist checks only).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub omega_radps: Option<Stats>,
}

/// One recording as read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordingInfo {
    /// The path as given.
    pub path: String,
    /// Its source (path, and bag member).
    pub source: String,
    /// Format read.
    pub format: Format,
    /// Robot.
    pub robot: String,
    /// Samples (after dropping outliers, when asked).
    pub samples: usize,
    /// Duration [s].
    pub duration_s: f64,
    /// `logged` or `derived`.
    pub heading: String,
    /// Whether commands are logged.
    pub commands: bool,
    /// Whether a usable twist is logged.
    pub twist: bool,
    /// Whether a twist was logged as all zeros (and dropped).
    pub twist_all_zero: bool,
    /// The predictors that apply (commands: euler, exact; twist: exact-twist and the checks).
    pub predictors: Vec<Predictor>,
    /// Quality findings of the recording as read, by kind (counts).
    pub findings_by_kind: BTreeMap<String, usize>,
    /// Outlier samples dropped (`--drop-outliers`).
    pub outliers_dropped: usize,
    /// Time steps of zero length (a repeated stamp: its command holds for no time).
    pub repeated_stamps: usize,
}

/// The result of a prediction (predict.json).
#[derive(Clone, Debug, Serialize)]
pub struct Prediction {
    /// Horizons [s].
    pub horizons_s: Vec<f64>,
    /// The Euler prediction step h [s].
    pub pred_step_s: f64,
    /// A time step longer than this is a gap [s].
    pub gap_s: f64,
    /// Whether outliers were dropped.
    pub drop_outliers: bool,
    /// What the predictions are compared with.
    pub comparison: &'static str,
    /// The heading where it is not logged.
    pub heading_derivation: &'static str,
    /// Each predictor's description.
    pub predictors: BTreeMap<&'static str, &'static str>,
    /// Each skip reason's description.
    pub skip_reasons: BTreeMap<&'static str, &'static str>,
    /// The recordings, in input order.
    pub recordings: Vec<RecordingInfo>,
    /// Files found in folders that are not recordings (left out).
    pub not_recordings: Vec<String>,
    /// Robot groups (sorted by robot), then recording groups (in input order).
    pub rows: Vec<Row>,
    /// Every window (windows.csv), when asked.
    #[serde(skip)]
    pub windows_csv: Option<String>,
}

/// Skipped windows counted by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Skipped {
    /// A gap inside the window.
    pub gap: usize,
    /// A missing command (or twist) inside the window.
    pub missing_command: usize,
    /// The recording ends before the horizon.
    pub end_of_recording: usize,
    /// Time goes backwards inside the window.
    pub time_reversal: usize,
}
