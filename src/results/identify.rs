//! What `mpcrl dataset identify` finds (identify.json, identify.csv, the start-step figure):
//! the actuator's delay, lags, gains and pose noise per robot, robot × controller and
//! recording, with the recordings read. [`crate::identify`] fits them; its writers and
//! [`crate::figures`] read them.

use serde::{Deserialize, Serialize};

use super::GroupKind;

/// An estimate with its bootstrap interval (NaN: none) and whether the data identify it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// The estimate.
    #[serde(with = "crate::nonfinite")]
    pub value: f64,
    /// Lower end of the 95 % interval.
    #[serde(with = "crate::nonfinite")]
    pub lo: f64,
    /// Upper end.
    #[serde(with = "crate::nonfinite")]
    pub hi: f64,
    /// Whether the data identify it.
    pub identified: bool,
    /// Why not, or a remark.
    pub note: String,
}

/// One group's fit (a row of identify.csv).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// What it groups.
    pub group_kind: GroupKind,
    /// The robot, `robot / controller`, or the recording's source.
    pub group: String,
    /// Robot.
    pub robot: String,
    /// Controller, where known.
    pub controller: Option<String>,
    /// Recordings.
    pub recordings: usize,
    /// Clusters of the bootstrap (recordings, or blocks of time), 0 for a point estimate.
    pub clusters: usize,
    /// Observations of v and of ω.
    pub observations: [usize; 2],
    /// Where ω came from: `logged` yaw, `derived` (chords), or both.
    pub heading: String,
    /// What the fit observes: `twist`, `poses`, or both (`poses+twist`).
    pub observed: String,
    /// Pure delay [s].
    pub delay_s: Estimate,
    /// Lag of v [s].
    pub lag_v_s: Estimate,
    /// Lag of ω [s].
    pub lag_omega_s: Estimate,
    /// Gain of v.
    pub gain_v: Estimate,
    /// Gain of ω.
    pub gain_omega: Estimate,
    /// Pose noise, position (per axis) [m].
    pub noise_position_m: Estimate,
    /// Pose noise, heading [rad].
    pub noise_heading_rad: Estimate,
    /// The delay the ω observations alone prefer [s] (a check on the shared delay).
    #[serde(with = "crate::nonfinite")]
    pub delay_omega_alone_s: f64,
    /// Residual RMS of v [m/s] and ω [rad/s] at the fit.
    pub rms: [f64; 2],
    /// The same under the default model plant (no delay, lag [`crate::identify::DEFAULT_PLANT_LAG_S`], unit
    /// gains).
    pub rms_default: [f64; 2],
}

/// One recording as read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordingInfo {
    /// The path as given.
    pub path: String,
    /// Its source (path, and bag member).
    pub source: String,
    /// Robot.
    pub robot: String,
    /// Controller, where known.
    pub controller: Option<String>,
    /// Samples.
    pub samples: usize,
    /// `logged` or `derived`.
    pub heading: String,
    /// What the fit observes: `twist` (the logged one) or `poses` (rates derived from them).
    pub observed: String,
    /// Segments fitted.
    pub segments: usize,
    /// Of those, segments taken to start at rest, and moving ([`crate::identify::START_RULE`]).
    pub starts: [usize; 2],
    /// Sample intervals left out, by reason.
    pub left: Left,
}

/// The result (identify.json).
#[derive(Clone, Debug, Serialize)]
pub struct Identification {
    /// The model fitted.
    pub model: &'static str,
    /// How v and ω are derived from the poses.
    pub observations: &'static str,
    /// How a segment's start is decided.
    pub start_rule: &'static str,
    /// The grid: largest delay, largest lag, step [s].
    pub grid_s: [f64; 3],
    /// The smallest exciting step of v and ω.
    pub step_min: [f64; 2],
    /// A time step longer than this is a gap [s].
    pub gap_s: f64,
    /// Bootstrap resamples, seed, and the block of a group of one [s].
    pub resamples: usize,
    /// Seed.
    pub seed: u64,
    /// Block [s].
    pub block_s: f64,
    /// The shortest window the poses are read over [s].
    pub span_s: f64,
    /// The recordings fitted.
    pub recordings: Vec<RecordingInfo>,
    /// Recordings not used, with the reason (no commands).
    pub not_used: Vec<(String, String)>,
    /// Robot groups, robot × controller groups, then each recording.
    pub rows: Vec<Row>,
    /// The start-step figure's data per robot group: time bins [s], observed mean v, the fit's,
    /// the default plant's.
    #[serde(skip)]
    pub(crate) steps: Vec<StepCurve>,
}

/// Sample intervals left out, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Left {
    /// Intervals longer than the gap threshold.
    pub gap: usize,
    /// Intervals whose time goes backwards.
    pub time_reversal: usize,
    /// Intervals without a command.
    pub missing_command: usize,
    /// Intervals of segments shorter than [`crate::identify::MIN_INTERVALS`].
    pub short_segment: usize,
}

/// How long after a start the figure shows [s].
pub const SPAN_S: f64 = 2.0;

/// One robot's curves.
#[derive(Clone, Debug)]
pub struct StepCurve {
    /// The robot group.
    pub robot: String,
    /// Segments behind it.
    pub starts: usize,
    /// Bin middles [s].
    pub t: Vec<f64>,
    /// Per bin: the observed, the fitted and the default plant's mean v [m/s].
    pub curves: [Vec<f64>; 3],
}
