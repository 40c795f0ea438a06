//! The claims' types: what an episode contributes, cells, rows, families, the claims and the
//! agreement of other backends.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::{Hypothesis, Verdict};
use crate::actor::Controller;
use crate::episode::EpisodeResult;
use crate::stats::Interval;

/// What one episode contributes to the claims.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Accumulated cost Σ ρ·δ.
    pub cost: f64,
    /// Control effort Σ (v² + ω²)·δ.
    pub effort: f64,
    /// Time to stabilise, censored at the episode's length: an episode that never stabilises
    /// counts its whole length (the restricted mean survival time of the censored times).
    pub stabilisation_time_s: f64,
    /// 1 when it stabilised, else 0.
    pub stabilised: f64,
    /// Final distance to the goal [m].
    pub final_distance: f64,
    /// Final heading error |θ| [rad] (0 in files written before it).
    #[serde(default)]
    pub final_heading: f64,
    /// The largest distance to the goal over the hold window, infinity when the heading left
    /// its tolerance there ([`crate::episode::hold_distance`]; NaN when unknown): stabilised at
    /// a position tolerance d exactly when this is at most d.
    #[serde(default = "nan", with = "crate::nonfinite")]
    pub hold_distance: f64,
    /// The critic's correlation of Q̂ with the closed loop's Monte-Carlo return (RQL, SQL; NaN
    /// for MPC and when it could not be computed).
    #[serde(default = "nan", with = "crate::nonfinite")]
    pub critic_corr: f64,
    /// The trend of the critic's held-out TD residual (second half ÷ first, relative to the TD
    /// target; below 1 improving; NaN for MPC and when it could not be computed).
    #[serde(default = "nan", with = "crate::nonfinite")]
    pub critic_trend: f64,
}

pub(super) fn nan() -> f64 {
    f64::NAN
}

/// Reads `per_start` with `null` for an estimate that is not a number (as serde_json writes it).
pub(super) fn per_start_with_nulls<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Vec<(usize, f64, usize)>, D::Error> {
    let v: Vec<(usize, Option<f64>, usize)> = Deserialize::deserialize(d)?;
    Ok(v.into_iter()
        .map(|(s, x, n)| (s, x.unwrap_or(f64::NAN), n))
        .collect())
}

impl Metrics {
    /// The metrics of an episode whose stabilisation time is `stab` (None: never stabilised).
    pub fn of(e: &EpisodeResult, stab: Option<f64>) -> Self {
        let length = e.steps as f64 * e.config.dt;
        Metrics {
            cost: e.accumulated_cost,
            effort: e.control_effort(),
            stabilisation_time_s: censored_time(stab, length),
            stabilised: if stab.is_some() { 1.0 } else { 0.0 },
            final_distance: e.final_distance,
            final_heading: e.final_heading_error.abs(),
            hold_distance: crate::episode::hold_distance(e),
            critic_corr: e
                .critic
                .as_ref()
                .and_then(|c| c.q_return.as_ref())
                .and_then(|q| q.corr)
                .unwrap_or(f64::NAN),
            critic_trend: e
                .critic
                .as_ref()
                .and_then(|c| c.heldout_td_trend)
                .unwrap_or(f64::NAN),
        }
    }
}

/// A stabilisation time censored at `length`: the time itself, or `length` when the episode
/// never stabilised (so it is counted as the longest, not dropped).
pub fn censored_time(stab: Option<f64>, length: f64) -> f64 {
    stab.map_or(length, |t| t.min(length))
}

/// The episodes of one setting at one horizon.
#[derive(Clone, Debug, Default)]
pub struct Cell {
    /// Its name in tables (a study setting's id, or "sqp, online critic").
    pub label: String,
    /// Horizon [s].
    pub horizon_s: f64,
    /// N of the actor.
    pub horizon_steps: usize,
    /// Per controller, per (start, seed).
    pub episodes: BTreeMap<Controller, BTreeMap<(usize, u64), Metrics>>,
}

impl Cell {
    /// Adds an episode from `start` (its seed from its settings), with its stabilisation time.
    pub fn add(&mut self, start: usize, e: &EpisodeResult, stab: Option<f64>) {
        self.horizon_steps = e.config.horizon_steps;
        self.episodes
            .entry(e.config.controller)
            .or_default()
            .insert((start, e.config.seed), Metrics::of(e, stab));
    }
}

/// One test: a hypothesis on one cell or pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClaimRow {
    /// The hypothesis (its family).
    pub hypothesis: Hypothesis,
    /// The cell's label (a pair: the short cell's, then the long one's).
    pub cell: String,
    /// Horizons [s]: one, or (short, long) for a pair.
    pub horizons_s: Vec<f64>,
    /// The statistic's estimate, 95 % interval and p-value.
    pub interval: Interval,
    /// Raw verdict (the interval).
    pub verdict: Verdict,
    /// Verdict after Holm's correction within the family.
    pub corrected: Verdict,
    /// The statistic per start (the start's own matched episodes): (start, estimate, episodes);
    /// an estimate that is not a number (a start with no pair for the statistic) is `null`.
    #[serde(deserialize_with = "per_start_with_nulls")]
    pub per_start: Vec<(usize, f64, usize)>,
    /// Stabilised shares of MPC, RQL, SQL with intervals (stabilisation only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stabilised_share: Option<[Interval; 3]>,
    /// The parts of an intersection–union test, or of a test with a figure shown beside it
    /// (empty for a single statistic): the row's verdict holds only when every verdict part
    /// holds, and its p-value is the parts' largest (the smallest failing one when it fails).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parts: Vec<Part>,
    /// The critic's quality beside an RL verdict: the mean correlation of Q̂ with the closed
    /// loop's Monte-Carlo return over the RL controllers' episodes (the smaller of RQL's and
    /// SQL's when both are in the claim); None for MPC's claim or when not computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_q_return_corr: Option<f64>,
    /// Whether that correlation reaches [`CRITIC_CORR_MIN`] (false: "critic not learning").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_learning: Option<bool>,
    /// Beside it, the median trend of the critic's held-out TD residual over the same episodes
    /// (second half ÷ first, relative to the TD target; below 1 improving; the larger of RQL's
    /// and SQL's when both are in the claim).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_td_trend: Option<f64>,
    /// And the closed loop's stability over the same episodes: the share of the RL controller's
    /// episodes that stabilised (hold time included; the smaller of RQL's and SQL's when both
    /// are in the claim), since a critic can track the return of a loop that drives away.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_stabilised: Option<f64>,
    /// The bootstrap resamples behind this test (0 in files written before it).
    #[serde(default)]
    pub bootstrap: usize,
    /// Its p-value is within three Monte-Carlo errors of the threshold deciding its verdict even
    /// at [`MAX_BOOTSTRAP`] resamples: its verdict may differ for another bootstrap seed.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub near_threshold: bool,
}

impl ClaimRow {
    pub(super) fn with_shares(mut self, shares: Option<[Interval; 3]>, bootstrap: usize) -> Self {
        self.stabilised_share = shares;
        self.bootstrap = bootstrap;
        self
    }
}

/// One part of a test ([`ClaimRow::parts`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Part {
    /// What it measures.
    pub name: String,
    /// Whether it enters the verdict (else it is shown beside it only).
    pub in_verdict: bool,
    /// Its estimate, interval and p-value.
    pub interval: Interval,
    /// Its own verdict.
    pub verdict: Verdict,
}

/// The stabilised share of one controller of one cell against the position tolerance (the
/// heading tolerance and the hold time fixed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveRow {
    /// The cell's label.
    pub cell: String,
    /// Its horizon [s].
    pub horizon_s: f64,
    /// The controller.
    pub controller: Controller,
    /// Episodes behind it.
    pub episodes: usize,
    /// The share stabilised at each of [`CURVE_TOLERANCES_M`].
    pub shares: Vec<f64>,
}

/// The verdict counts of one family.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Family {
    /// The hypothesis.
    pub hypothesis: Hypothesis,
    /// Its claim.
    pub claim: String,
    /// The statistic below 0 when it holds.
    pub statistic: String,
    /// Tests in the family (cells or pairs), the not testable ones left out.
    pub tests: usize,
    /// Raw holds, fails, undecided.
    pub raw: [usize; 3],
    /// Holm-corrected holds, fails, undecided.
    pub corrected: [usize; 3],
    /// Tests that could not be made (no data for the statistic, or nothing stabilised in any
    /// episode): in no family's correction, counted apart.
    #[serde(default)]
    pub not_testable: usize,
}

/// Bootstrap and level of the claims.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClaimOptions {
    /// Bootstrap resamples.
    pub bootstrap: usize,
    /// Its seed.
    pub seed: u64,
    /// Level of every interval and of Holm's correction (0.05: 95 %).
    pub alpha: f64,
}

impl Default for ClaimOptions {
    fn default() -> Self {
        ClaimOptions {
            bootstrap: 10_000,
            seed: 7,
            alpha: 0.05,
        }
    }
}

/// Every hypothesis tested on a set of cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Claims {
    /// Bootstrap and level.
    pub options: ClaimOptions,
    /// The bootstrap resamples used: at least `options.bootstrap`, at least what the largest
    /// family needs ([`bootstrap_for_family`]), more while a p-value was near its threshold
    /// (0 in files written before it).
    #[serde(default)]
    pub bootstrap_used: usize,
    /// How a family is defined, in words.
    pub family_definition: String,
    /// How many starts the intervals resample (the largest over the tests).
    pub starts: usize,
    /// Per family.
    pub families: Vec<Family>,
    /// Every test.
    pub rows: Vec<ClaimRow>,
    /// Cells kept out of every family, with the reason (a run's report; a study lists its
    /// settings apart).
    #[serde(default)]
    pub excluded: Vec<Excluded>,
    /// The stabilised share against the position tolerance, per cell and controller.
    #[serde(default)]
    pub tolerance_curve: Vec<CurveRow>,
    /// A run's other backends: each of their tests beside the primary backend's same test
    /// (same hypothesis, critic mode and horizons), made apart and in no family.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub agreement: Vec<Agreement>,
}

/// One test of a run's other backend beside the primary backend's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    /// The other backend.
    pub backend: String,
    /// The hypothesis.
    pub hypothesis: Hypothesis,
    /// The primary backend's cell label (its critic mode).
    pub cell: String,
    /// Horizons [s].
    pub horizons_s: Vec<f64>,
    /// The primary backend's corrected verdict.
    pub primary: Verdict,
    /// The other backend's verdict, corrected within its own tests.
    pub other: Verdict,
    /// The two are the same.
    pub agrees: bool,
}

/// The other backend's tests (`other`, named `backend`) beside the primary's: matched by
/// hypothesis, horizons and critic mode (the label after the backend's name).
pub fn agreement_of(primary: &Claims, other: &Claims, backend: &str) -> Vec<Agreement> {
    let mode = |label: &str| {
        label
            .split_once(", ")
            .map_or(label.to_string(), |x| x.1.to_string())
    };
    other
        .rows
        .iter()
        .filter_map(|r| {
            let p = primary.rows.iter().find(|p| {
                p.hypothesis == r.hypothesis
                    && p.horizons_s == r.horizons_s
                    && mode(&p.cell) == mode(&r.cell)
            })?;
            Some(Agreement {
                backend: backend.to_string(),
                hypothesis: r.hypothesis,
                cell: p.cell.clone(),
                horizons_s: r.horizons_s.clone(),
                primary: p.corrected,
                other: r.corrected,
                agrees: p.corrected == r.corrected,
            })
        })
        .collect()
}

impl Claims {
    /// The thresholds deciding row `r`'s verdicts: α (raw) and its Holm step's α/(m − i) (m
    /// the family's testable rows, i the row's rank by p from 0).
    fn thresholds(&self, r: &ClaimRow) -> [f64; 2] {
        let a = self.options.alpha;
        let mut ps: Vec<f64> = self
            .rows
            .iter()
            .filter(|x| x.hypothesis == r.hypothesis && x.interval.p.is_finite())
            .map(|x| x.interval.p)
            .collect();
        ps.sort_by(f64::total_cmp);
        let i = ps.partition_point(|p| *p < r.interval.p);
        [a, a / (ps.len() - i.min(ps.len().saturating_sub(1))) as f64]
    }

    /// Whether row `r`'s p-value lies within three Monte-Carlo errors of a threshold deciding it.
    pub(super) fn near_threshold_row(&self, r: &ClaimRow) -> bool {
        let (p, e) = (r.interval.p, r.interval.p_mc_error);
        p.is_finite() && self.thresholds(r).iter().any(|t| (p - t).abs() <= 3.0 * e)
    }

    /// Whether any of `rows` (one test unit's, as corrected here) is near its threshold.
    pub(super) fn near(&self, rows: &[ClaimRow]) -> bool {
        rows.iter().any(|r| {
            self.rows
                .iter()
                .find(|x| {
                    x.hypothesis == r.hypothesis && x.cell == r.cell && x.horizons_s == r.horizons_s
                })
                .is_some_and(|x| self.near_threshold_row(x))
        })
    }
}

/// A cell kept out of the verdicts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Excluded {
    /// The cell's label.
    pub cell: String,
    /// Its horizon [s].
    pub horizon_s: f64,
    /// Why: degenerate, or unreliable with its verified share.
    pub reason: String,
}
