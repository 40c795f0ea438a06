//! `mpcrl dataset identify`: how the commands reach the motion, fitted to logged recordings.
//!
//! The model ([`MODEL`]): a pure delay `d`, then for v and ω each a gain `g` and a first-order
//! lag `τ` — exactly the calibrated model plant's [`crate::plant::Actuator`] — plus white pose
//! noise. It is fitted by least squares to the mean rates the logged poses show over each
//! sample interval ([`observe`]), on a grid of delays and lags with the gains in closed form
//! ([`fit`]): the delay and v's lag are those of least v residual, ω's lag the best at that delay
//! (the delay ω alone prefers is reported beside, as a check). The pose noise comes from the
//! anti-correlation of consecutive residuals ([`fit::residual_pairs`]).
//!
//! Groups: every recording with commands of one robot, of one robot and controller (the
//! dataset index's notes), and each recording alone (point estimates). A group's intervals are
//! a percentile bootstrap over its recordings (over blocks of time when it has one). A
//! parameter is marked not identified, with the reason, when the commands do not excite it
//! (no step of at least [`STEP_MIN`]), when the fit or its interval reaches the grid's edge, or
//! when the residuals do not show noise.

mod assemble;
pub(crate) mod fit;
mod group;
pub(crate) mod observe;
mod output;
mod steps;

use rayon::prelude::*;

pub use observe::{CHORD_MIN_M, MIN_INTERVALS, START_RULE};
pub use output::{fragment, summary, to_csv, write};

use crate::dataset::{clean, derive_heading, load, Format, LoadOptions, QualityLimits, Trajectory};
use crate::input::InputError;
use crate::predict::{Input, Inputs};
use crate::results::identify::{Estimate, Identification, RecordingInfo};

/// The model fitted, in words.
pub const MODEL: &str = "v_real(t) = g_v·y_v(t), omega_real(t) = g_omega·y_omega(t), with \
    y' = (u(t − d) − y)/tau per velocity: each logged command held from its sample to the next \
    (zero-order hold), delayed by d (one delay for both), lagged by tau and scaled by g; the \
    logged pose is the realised motion plus white noise";

/// The smallest command step that excites a lag or the delay: v [m/s], ω [rad/s].
pub const STEP_MIN: [f64; 2] = [0.02, 0.1];

/// The default model plant's lag (`experiments/paper.toml`, `actuator_lag`) [s], with no delay
/// and unit gains: the residuals under it are reported beside the fit's.
pub const DEFAULT_PLANT_LAG_S: f64 = 0.05;

/// The settings of an identification.
#[derive(Clone, Debug)]
pub struct IdentifyOptions {
    /// Force a format instead of detecting it.
    pub format: Option<Format>,
    /// Remove isolated outlier samples first.
    pub drop_outliers: bool,
    /// A time step longer than this is a gap [s].
    pub gap_s: f64,
    /// The largest delay of the grid [s].
    pub max_delay_s: f64,
    /// The largest lag of the grid [s].
    pub max_lag_s: f64,
    /// The grid's step [s].
    pub step_s: f64,
    /// Bootstrap resamples.
    pub resamples: usize,
    /// The length of a block of time, the cluster of a group of one recording [s].
    pub block_s: f64,
    /// Seed of the bootstrap.
    pub seed: u64,
    /// Fit the pose-derived rates even where a twist is logged.
    pub poses_only: bool,
    /// The shortest window the poses are read over [s].
    pub span_s: f64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            format: None,
            drop_outliers: false,
            gap_s: QualityLimits::default().gap_s,
            max_delay_s: 0.5,
            max_lag_s: 0.5,
            step_s: 0.01,
            resamples: 1000,
            block_s: 2.0,
            seed: 0,
            poses_only: false,
            span_s: 0.2,
        }
    }
}

impl IdentifyOptions {
    /// Checks the numbers; the error names the flag.
    pub fn check(&self) -> Result<(), String> {
        for (flag, v, lo, hi) in [
            ("--gap", self.gap_s, 0.0, 1e6),
            (
                "--max-delay",
                self.max_delay_s,
                0.0,
                crate::plant::Actuator::MAX_DELAY_S,
            ),
            ("--max-lag", self.max_lag_s, 0.0, 10.0),
            ("--step", self.step_s, 1e-4, 1.0),
            ("--block", self.block_s, 0.1, 1e6),
            ("--span", self.span_s, 0.0, 10.0),
        ] {
            if !(v.is_finite() && v > lo && v <= hi) {
                return Err(format!(
                    "invalid value for {flag}: must be a finite number in ({lo}, {hi}], got {v}"
                ));
            }
        }
        let cells = (self.max_delay_s / self.step_s + 1.0) * (self.max_lag_s / self.step_s + 1.0);
        if cells > 100_000.0 {
            return Err(format!(
                "invalid value for --step: the grid would have {cells:.0} cells, at most 100000"
            ));
        }
        if self.resamples > 100_000 {
            return Err(format!(
                "invalid value for --resamples: at most 100000, got {}",
                self.resamples
            ));
        }
        Ok(())
    }
}

impl Estimate {
    /// Marks it not identified, for `why` (the first reason is kept).
    pub(crate) fn not(&mut self, why: String) {
        if self.identified {
            self.identified = false;
            self.note = format!("not identified: {why}");
        }
    }
}

/// How the observations are made, in words.
pub const OBSERVATIONS: &str = "where a twist is logged (and --poses is not given), the \
    logged v and omega at each sample, as the rates just before that sample's command acts; \
    else, from the poses over consecutive windows (each from a sample to the first sample at \
    least span_s later): v, the displacement projected on the mean heading of the window's \
    ends, over its length; omega, the logged yaw's change over each window where yaw is \
    logged, else the change in direction between the chords of consecutive windows (each at \
    least 5 mm) over the time between their middles. The pose noise always comes from \
    the pose-derived rates";

/// A recording ready for the fit, with its grid sums.
pub(crate) struct Loaded {
    pub info: RecordingInfo,
    pub prepared: observe::Prepared,
    pub sums: Vec<[fit::Sums; 2]>,
    pub heading_logged: bool,
}

/// Reads the recording `input`, its isolated outliers removed (and the heading derived again)
/// when `opts` says so.
fn read_recording(input: &Input, opts: &IdentifyOptions) -> Result<Trajectory, InputError> {
    let load_opts = LoadOptions {
        format: opts.format,
        member: input.member.clone(),
    };
    let (_, raw) = load(&input.path, &load_opts)?;
    Ok(if opts.drop_outliers {
        let limits = QualityLimits {
            gap_s: opts.gap_s,
            ..QualityLimits::default()
        };
        let (mut segs, _) = clean(&raw, &limits, true, false);
        let mut tr = segs.swap_remove(0);
        if tr.heading_derived {
            tr.yaw = derive_heading(&tr.x, &tr.y);
        }
        tr
    } else {
        raw
    })
}

/// What the report lists of recording `input` (read as `tr`, prepared as `p`; `twist`: its
/// logged twist observed).
fn recording_info(
    input: &Input,
    tr: &Trajectory,
    p: &observe::Prepared,
    twist: bool,
) -> RecordingInfo {
    RecordingInfo {
        path: input.path.display().to_string(),
        source: tr.source.clone(),
        robot: input.robot.clone(),
        controller: input.controller.clone(),
        samples: tr.len(),
        heading: if tr.heading_derived {
            "derived"
        } else {
            "logged"
        }
        .into(),
        observed: if twist { "twist" } else { "poses" }.into(),
        segments: p.segments.len(),
        starts: p.starts,
        left: p.left,
    }
}

/// Runs the identification over `inputs`; `before_each` is called before each recording is
/// read.
pub fn run(
    inputs: &Inputs,
    opts: &IdentifyOptions,
    mut before_each: impl FnMut(&Input),
) -> Result<Identification, InputError> {
    opts.check().map_err(|msg| InputError::File {
        path: "command line".into(),
        msg,
    })?;
    let grid = fit::Grid::new(opts.max_delay_s, opts.max_lag_s, opts.step_s);
    // a recording alone in its robot (or controller) group is clustered by blocks of time
    let count = |f: &dyn Fn(&Input) -> bool| inputs.recordings.iter().filter(|i| f(i)).count();
    let mut prepared = Vec::new();
    let mut not_used = Vec::new();
    for input in &inputs.recordings {
        before_each(input);
        let tr = read_recording(input, opts)?;
        let Some(cmd) = tr.cmd.clone() else {
            not_used.push((tr.source.clone(), "no commands".to_string()));
            continue;
        };
        let alone = count(&|i: &Input| i.robot == input.robot) < 2
            || (input.controller.is_some()
                && count(&|i: &Input| i.robot == input.robot && i.controller == input.controller)
                    < 2);
        let twist = tr.twist.is_some() && !opts.poses_only;
        let p = observe::prepare(
            &tr,
            &cmd,
            opts.gap_s,
            alone.then_some(opts.block_s),
            opts.span_s,
            twist,
        );
        let info = recording_info(input, &tr, &p, twist);
        prepared.push((info, p, !tr.heading_derived));
    }
    let loaded: Vec<Loaded> = prepared
        .into_par_iter()
        .map(|(info, p, heading_logged)| Loaded {
            sums: fit::grid_sums(&p.segments, p.units, &grid),
            info,
            prepared: p,
            heading_logged,
        })
        .collect();
    Ok(assemble::assemble(loaded, not_used, &grid, opts))
}
