//! The paper's claims as named hypotheses, each tested on paired episodes with a two-level
//! (starts, then seeds) bootstrap interval, a raw verdict and a Holm-corrected one.
//!
//! A *cell* is one setting at one horizon (a study setting, or a backend and critic mode of a
//! run): per controller, one [`Metrics`] per episode, keyed by (start, seed). The episodes of
//! MPC, RQL and SQL with the same key saw the same start and the same noise seed, so they are
//! matched: a hypothesis is a statistic of the mean vector of the matched episodes (a
//! difference of means, the largest of two differences, a difference of relative differences)
//! that the claim says is below 0.
//!
//! Verdicts: *holds* when the whole 95 % interval lies below 0, *fails* when it lies above 0,
//! *undecided* otherwise. Each hypothesis is one *family* across the cells (or horizon pairs) it
//! is tested on; Holm's step-down at the family's α keeps a raw verdict only where its null (the
//! statistic is 0) is rejected, and makes it undecided otherwise.

pub mod compare;
mod hypothesis;
mod markdown;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_estimands;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::actor::Controller;
use crate::episode::EpisodeResult;
use crate::stats::{cluster_bootstrap, holm, Interval, Statistic};

pub use hypothesis::{Hypothesis, Scope, Verdict};
pub use markdown::{fmt_num, markdown, row_line, ROW_HEADER};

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
}

fn nan() -> f64 {
    f64::NAN
}

/// Reads `per_start` with `null` for an estimate that is not a number (as serde_json writes it).
fn per_start_with_nulls<'de, D: serde::Deserializer<'de>>(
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
    /// The bootstrap resamples behind this test (0 in files written before it).
    #[serde(default)]
    pub bootstrap: usize,
    /// Its p-value is within three Monte-Carlo errors of the threshold deciding its verdict even
    /// at [`MAX_BOOTSTRAP`] resamples: its verdict may differ for another bootstrap seed.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub near_threshold: bool,
}

impl ClaimRow {
    fn with_shares(mut self, shares: Option<[Interval; 3]>, bootstrap: usize) -> Self {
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
    fn near_threshold_row(&self, r: &ClaimRow) -> bool {
        let (p, e) = (r.interval.p, r.interval.p_mc_error);
        p.is_finite() && self.thresholds(r).iter().any(|t| (p - t).abs() <= 3.0 * e)
    }

    /// Whether any of `rows` (one test unit's, as corrected here) is near its threshold.
    fn near(&self, rows: &[ClaimRow]) -> bool {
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

const CTL: [Controller; 3] = [Controller::Mpc, Controller::Rql, Controller::Sql];

/// Matched units of `cells`: the keys every controller of every cell has, grouped by start, each
/// unit the values `pick` reads from the controllers' metrics, cell after cell.
fn units(cells: &[&Cell], pick: &[fn(&Metrics) -> f64]) -> BTreeMap<usize, Vec<Vec<f64>>> {
    let mut out: BTreeMap<usize, Vec<Vec<f64>>> = BTreeMap::new();
    let Some(keys) = cells
        .first()
        .and_then(|c| c.episodes.get(&Controller::Mpc))
        .map(|m| m.keys().copied().collect::<Vec<_>>())
    else {
        return out;
    };
    'key: for key in keys {
        let mut u = Vec::new();
        for cell in cells {
            for f in pick {
                for ctl in CTL {
                    match cell.episodes.get(&ctl).and_then(|m| m.get(&key)) {
                        Some(m) => u.push(f(m)),
                        None => continue 'key,
                    }
                }
            }
        }
        out.entry(key.0).or_default().push(u);
    }
    out
}

fn cost(m: &Metrics) -> f64 {
    m.cost
}
fn effort(m: &Metrics) -> f64 {
    m.effort
}
fn time(m: &Metrics) -> f64 {
    m.stabilisation_time_s
}
fn distance(m: &Metrics) -> f64 {
    m.final_distance
}
fn stabilised(m: &Metrics) -> f64 {
    m.stabilised
}
fn heading(m: &Metrics) -> f64 {
    m.final_heading
}

/// Within a cell the unit is [cost, effort, time, distance, stabilised, heading] × [MPC, RQL,
/// SQL], then (appended by [`with_paired_effort`]) the pairs in which SQL and the other both
/// stabilise: [both(SQL, MPC), both·(effort(SQL) − effort(MPC)), both(SQL, RQL), both·(…)].
const CELL_PICK: [fn(&Metrics) -> f64; 6] = [cost, effort, time, distance, stabilised, heading];

/// Appends to each cell unit the effort differences over the pairs that both stabilise.
fn with_paired_effort(by_start: &mut BTreeMap<usize, Vec<Vec<f64>>>) {
    for u in by_start.values_mut().flatten() {
        let (e, st) = ([u[3], u[4], u[5]], [u[12], u[13], u[14]]);
        for x in 0..2 {
            let both = st[2] * st[x];
            u.push(both);
            u.push(both * (e[2] - e[x]));
        }
    }
}

fn sql_least(v: &[f64], block: usize) -> f64 {
    let b = 3 * block;
    (v[b + 2] - v[b]).max(v[b + 2] - v[b + 1])
}

/// The parts of a hypothesis: each a statistic that must be below 0, with its name, and whether
/// it enters the verdict (an intersection–union test: the claim holds only when every verdict
/// part holds) or is only shown beside it.
fn parts(h: Hypothesis) -> &'static [(&'static str, bool)] {
    match h {
        Hypothesis::SqlLeastEffort => &[
            ("effort over the pairs that both stabilise", true),
            ("unconditional effort (shown, not tested)", false),
        ],
        Hypothesis::SqlSmallestFinalError => {
            &[("final distance", true), ("final heading error", true)]
        }
        Hypothesis::RqlAdvantageLargerShort | Hypothesis::SqlAdvantageLargerShort => &[
            ("relative advantage larger at the short horizon", true),
            ("beats MPC at the short horizon", true),
        ],
        _ => &[("statistic", true)],
    }
}

/// The statistic of part `k` of a hypothesis on a unit's mean vector (cell: `CELL_PICK` layout
/// with the paired effort; pair: costs [MPC, RQL, SQL] short, then long).
fn statistic(h: Hypothesis, k: usize, v: &[f64]) -> f64 {
    let rel = |c: usize, base: usize| (v[base + c] - v[base]) / v[base];
    // a mean over the pairs that both stabilise: NaN when there is none
    let paired = |x: usize| {
        if v[18 + 2 * x] > 0.0 {
            v[19 + 2 * x] / v[18 + 2 * x]
        } else {
            f64::NAN
        }
    };
    match (h, k) {
        (Hypothesis::RqlBelowMpc, _) => v[1] - v[0],
        (Hypothesis::SqlBelowMpc, _) => v[2] - v[0],
        (Hypothesis::SqlBelowRql, _) => v[2] - v[1],
        (Hypothesis::SqlLeastEffort, 0) => paired(0).max(paired(1)),
        (Hypothesis::SqlLeastEffort, _) => sql_least(v, 1),
        (Hypothesis::SqlFastestStabilisation, _) => sql_least(v, 2),
        (Hypothesis::SqlSmallestFinalError, 0) => sql_least(v, 3),
        (Hypothesis::SqlSmallestFinalError, _) => sql_least(v, 5),
        (Hypothesis::RqlAdvantageLargerShort, 0) => rel(1, 0) - rel(1, 3),
        (Hypothesis::RqlAdvantageLargerShort, _) => v[1] - v[0],
        (Hypothesis::SqlAdvantageLargerShort, 0) => rel(2, 0) - rel(2, 3),
        (Hypothesis::SqlAdvantageLargerShort, _) => v[2] - v[0],
        (Hypothesis::MpcBetterLong, _) => v[3] - v[0],
        (Hypothesis::RqlBetterLong, _) => v[4] - v[1],
        (Hypothesis::SqlBetterLong, _) => v[5] - v[2],
    }
}

/// Per start: (start, the statistic over its own units, their number).
type PerStart = Vec<(usize, f64, usize)>;

type BoxedStatistic = Box<dyn Fn(&[f64]) -> f64>;

fn mean_vector(units: &[Vec<f64>]) -> Vec<f64> {
    let n = units.len() as f64;
    let mut m = vec![0.0; units.first().map_or(0, Vec::len)];
    for u in units {
        for (a, x) in m.iter_mut().zip(u) {
            *a += x / n;
        }
    }
    m
}

/// Every part of every hypothesis in `hs` over the same resamples: per hypothesis, its parts'
/// intervals and the main part's per-start estimates.
fn test(
    hs: &[Hypothesis],
    by_start: &BTreeMap<usize, Vec<Vec<f64>>>,
    b: usize,
    o: &ClaimOptions,
    seed: u64,
) -> Vec<(Vec<Interval>, PerStart)> {
    let clusters: Vec<Vec<Vec<f64>>> = by_start.values().cloned().collect();
    let index: Vec<(Hypothesis, usize)> = hs
        .iter()
        .flat_map(|&h| (0..parts(h).len()).map(move |k| (h, k)))
        .collect();
    let fs: Vec<BoxedStatistic> = index
        .iter()
        .map(|&(h, k)| Box::new(move |v: &[f64]| statistic(h, k, v)) as BoxedStatistic)
        .collect();
    let refs: Vec<Statistic<'_>> = fs.iter().map(|f| f.as_ref()).collect();
    let mut ints = cluster_bootstrap(&clusters, &refs, b, seed, o.alpha).into_iter();
    hs.iter()
        .map(|&h| {
            let part_ints: Vec<Interval> = ints.by_ref().take(parts(h).len()).collect();
            let per = by_start
                .iter()
                .map(|(s, u)| (*s, statistic(h, 0, &mean_vector(u)), u.len()))
                .collect();
            (part_ints, per)
        })
        .collect()
}

/// The verdict of a test from its parts' intervals (the verdict parts of [`parts`]): not
/// testable when the main estimate is not a number; else holds when every verdict part holds,
/// fails when any fails, undecided otherwise. Its p-value (Holm's): the largest of the parts'
/// when it does not fail, the smallest of the failing parts' when it fails (NaN: not testable).
fn combine(h: Hypothesis, ints: &[Interval]) -> (Verdict, Interval) {
    let mut main = ints[0];
    let used: Vec<&Interval> = parts(h)
        .iter()
        .zip(ints)
        .filter(|((_, v), _)| *v)
        .map(|(_, i)| i)
        .collect();
    if !main.estimate.is_finite() || used.iter().any(|i| !i.p.is_finite()) {
        main.p = f64::NAN;
        main.p_mc_error = f64::NAN;
        return (Verdict::NotTestable, main);
    }
    let verdicts: Vec<Verdict> = used.iter().map(|i| Verdict::of(i)).collect();
    let failing = || {
        used.iter()
            .zip(&verdicts)
            .filter(|(_, v)| **v == Verdict::Fails)
    };
    let (verdict, at) = if verdicts.contains(&Verdict::Fails) {
        let at = failing()
            .map(|(i, _)| **i)
            .min_by(|a, b| a.p.total_cmp(&b.p))
            .expect("a failing part");
        (Verdict::Fails, at)
    } else {
        let at = used
            .iter()
            .map(|i| **i)
            .max_by(|a, b| a.p.total_cmp(&b.p))
            .expect("a verdict part");
        let all_hold = verdicts.iter().all(|v| *v == Verdict::Holds);
        (
            if all_hold {
                Verdict::Holds
            } else {
                Verdict::Undecided
            },
            at,
        )
    };
    main.p = at.p;
    main.p_mc_error = at.p_mc_error;
    (verdict, main)
}

/// The smallest bootstrap size for a family of `m` tests at level `alpha`: the smallest
/// attainable p-value, 2/(B + 1), at most α/(10·m), so that Holm's first threshold α/m is ten
/// times the resolution.
pub fn bootstrap_for_family(m: usize, alpha: f64) -> usize {
    (20.0 * m.max(1) as f64 / alpha).ceil() as usize
}

/// The most resamples [`evaluate`] goes to while some p-value is within three Monte-Carlo errors
/// of a threshold that decides its verdict.
pub const MAX_BOOTSTRAP: usize = 320_000;

/// Tests every hypothesis on `cells` (each already eligible: not degenerate, reliable) and on
/// the horizon `pairs` (indices into `cells`: short, long); `long_s` is the longest horizon,
/// where the final-error claim is tested.
///
/// The bootstrap size is at least `o.bootstrap` and at least [`bootstrap_for_family`] of the
/// largest family. While a p-value lies within three Monte-Carlo errors of the threshold that
/// decides it (α for the raw verdict, its Holm step's α/(m − i)), the cell or pair it belongs to
/// is resampled again with four times as many resamples, up to [`MAX_BOOTSTRAP`], so that a
/// verdict does not depend on the bootstrap's seed; a p-value still that near at the most
/// resamples is marked ([`ClaimRow::near_threshold`]).
pub fn evaluate(
    cells: &[Cell],
    pairs: &[(usize, usize)],
    long_s: f64,
    o: &ClaimOptions,
    family_definition: &str,
) -> Claims {
    let m = cells.len().max(pairs.len());
    let b0 = o.bootstrap.max(bootstrap_for_family(m, o.alpha));
    let mut b = vec![b0; cells.len() + pairs.len()];
    let mut tested: Vec<Vec<ClaimRow>> = (0..b.len())
        .map(|k| test_unit(cells, pairs, long_s, o, k, b[k]))
        .collect();
    loop {
        let c = correct(&tested, o, family_definition, cells);
        let grow: Vec<usize> = (0..b.len())
            .filter(|&k| b[k] < MAX_BOOTSTRAP && c.near(&tested[k]))
            .collect();
        if grow.is_empty() {
            let mut c = c;
            let near: Vec<bool> = c.rows.iter().map(|r| c.near_threshold_row(r)).collect();
            for (r, n) in c.rows.iter_mut().zip(near) {
                r.near_threshold = n;
            }
            return c;
        }
        for k in grow {
            b[k] = (4 * b[k]).min(MAX_BOOTSTRAP);
            tested[k] = test_unit(cells, pairs, long_s, o, k, b[k]);
        }
    }
}

/// The rows of test unit `k`: cell k, or pair k − cells.len(), with `b` resamples.
fn test_unit(
    cells: &[Cell],
    pairs: &[(usize, usize)],
    long_s: f64,
    o: &ClaimOptions,
    k: usize,
    b: usize,
) -> Vec<ClaimRow> {
    let mut rows = Vec::new();
    if let Some(cell) = cells.get(k) {
        let mut by_start = units(&[cell], &CELL_PICK);
        with_paired_effort(&mut by_start);
        let mut hs: Vec<Hypothesis> = Hypothesis::ALL
            .into_iter()
            .filter(|h| h.scope() == Scope::Cell)
            .collect();
        if (cell.horizon_s - long_s).abs() < 1e-9 {
            hs.push(Hypothesis::SqlSmallestFinalError);
        }
        let seed = o.seed.wrapping_add(1_000 * k as u64);
        let shares = {
            let clusters: Vec<Vec<Vec<f64>>> = by_start.values().cloned().collect();
            let f = |i: usize| move |v: &[f64]| v[12 + i];
            let (a, c, d) = (f(0), f(1), f(2));
            let r = cluster_bootstrap(&clusters, &[&a, &c, &d], b, seed + 1, o.alpha);
            [r[0], r[1], r[2]]
        };
        let corr = critic_corr(&[cell]);
        for (h, (ints, per_start)) in hs.iter().zip(test(&hs, &by_start, b, o, seed)) {
            let (mut verdict, mut interval) = combine(*h, &ints);
            // a stabilisation test with no stabilised episode at all compares censored lengths
            if *h == Hypothesis::SqlFastestStabilisation && shares.iter().all(|s| s.estimate == 0.0)
            {
                verdict = Verdict::NotTestable;
                interval.p = f64::NAN;
                interval.p_mc_error = f64::NAN;
            }
            let r = row(
                *h,
                cell.label.clone(),
                vec![cell.horizon_s],
                verdict,
                interval,
                ints,
                per_start,
                corr,
            );
            rows.push(r.with_shares(
                (*h == Hypothesis::SqlFastestStabilisation).then_some(shares),
                b,
            ));
        }
        return rows;
    }
    let pk = k - cells.len();
    let (s, l) = pairs[pk];
    let by_start = units(&[&cells[s], &cells[l]], &[cost]);
    let hs: Vec<Hypothesis> = Hypothesis::ALL
        .into_iter()
        .filter(|h| h.scope() == Scope::Pair)
        .collect();
    let seed = o.seed.wrapping_add(1_000_000 + 1_000 * pk as u64);
    let corr = critic_corr(&[&cells[s], &cells[l]]);
    for (h, (ints, per_start)) in hs.iter().zip(test(&hs, &by_start, b, o, seed)) {
        let (verdict, interval) = combine(*h, &ints);
        // a run's pair is one cell at two horizons; a study's, two settings
        let cell = if cells[s].label == cells[l].label {
            cells[s].label.clone()
        } else {
            format!("{} vs {}", cells[s].label, cells[l].label)
        };
        let horizons = vec![cells[s].horizon_s, cells[l].horizon_s];
        let r = row(*h, cell, horizons, verdict, interval, ints, per_start, corr);
        rows.push(r.with_shares(None, b));
    }
    rows
}

/// Holm's correction within each family over the tested rows, and the families' counts.
fn correct(
    tested: &[Vec<ClaimRow>],
    o: &ClaimOptions,
    family_definition: &str,
    cells: &[Cell],
) -> Claims {
    let mut rows: Vec<ClaimRow> = tested.iter().flatten().cloned().collect();
    let mut families = Vec::new();
    for h in Hypothesis::ALL {
        let idx: Vec<usize> = (0..rows.len())
            .filter(|&i| rows[i].hypothesis == h)
            .collect();
        let p: Vec<f64> = idx.iter().map(|&i| rows[i].interval.p).collect();
        for (&i, rejected) in idx.iter().zip(holm(&p, o.alpha)) {
            rows[i].corrected = match rows[i].verdict {
                Verdict::NotTestable => Verdict::NotTestable,
                v if rejected => v,
                _ => Verdict::Undecided,
            };
        }
        let count = |f: &dyn Fn(&ClaimRow) -> Verdict| {
            let mut c = [0; 3];
            for &i in &idx {
                match f(&rows[i]) {
                    Verdict::Holds => c[0] += 1,
                    Verdict::Fails => c[1] += 1,
                    Verdict::Undecided => c[2] += 1,
                    Verdict::NotTestable => {}
                }
            }
            c
        };
        let not_testable = idx
            .iter()
            .filter(|&&i| rows[i].verdict == Verdict::NotTestable)
            .count();
        let (claim, stat) = h.statement();
        families.push(Family {
            hypothesis: h,
            claim: claim.into(),
            statistic: stat.into(),
            tests: idx.len() - not_testable,
            raw: count(&|r| r.verdict),
            corrected: count(&|r| r.corrected),
            not_testable,
        });
    }
    Claims {
        options: *o,
        bootstrap_used: rows.iter().map(|r| r.bootstrap).max().unwrap_or(0),
        family_definition: family_definition.into(),
        starts: rows.iter().map(|r| r.interval.clusters).max().unwrap_or(0),
        families,
        rows,
        excluded: Vec::new(),
        tolerance_curve: cells.iter().flat_map(tolerance_curve).collect(),
        agreement: Vec::new(),
    }
}

/// The mean correlation of Q̂ with the return of RQL's and SQL's episodes in `cells`.
fn critic_corr(cells: &[&Cell]) -> [f64; 2] {
    let mut out = [f64::NAN; 2];
    for (o, ctl) in out.iter_mut().zip([Controller::Rql, Controller::Sql]) {
        let v: Vec<f64> = cells
            .iter()
            .filter_map(|c| c.episodes.get(&ctl))
            .flat_map(|m| m.values().map(|e| e.critic_corr))
            .filter(|x| x.is_finite())
            .collect();
        if !v.is_empty() {
            *o = v.iter().sum::<f64>() / v.len() as f64;
        }
    }
    out
}

/// The correlation of Q̂ with the Monte-Carlo return below which an RL verdict is marked
/// "critic not learning".
pub const CRITIC_CORR_MIN: f64 = 0.5;

#[allow(clippy::too_many_arguments)]
fn row(
    h: Hypothesis,
    cell: String,
    horizons_s: Vec<f64>,
    verdict: Verdict,
    interval: Interval,
    ints: Vec<Interval>,
    per_start: PerStart,
    corr: [f64; 2],
) -> ClaimRow {
    let names = parts(h);
    let parts = if names.len() > 1 {
        names
            .iter()
            .zip(&ints)
            .map(|((name, in_verdict), i)| Part {
                name: (*name).into(),
                in_verdict: *in_verdict,
                interval: *i,
                verdict: Verdict::of(i),
            })
            .collect()
    } else {
        Vec::new()
    };
    let critic_q_return_corr = match h.critics() {
        [] => None,
        cs => Some(cs.iter().map(|&c| corr[c]).fold(f64::INFINITY, f64::min)),
    }
    .filter(|c| c.is_finite());
    ClaimRow {
        hypothesis: h,
        cell,
        horizons_s,
        verdict,
        corrected: Verdict::Undecided,
        interval,
        per_start,
        stabilised_share: None,
        parts,
        critic_q_return_corr,
        critic_learning: critic_q_return_corr.map(|c| c >= CRITIC_CORR_MIN),
        bootstrap: 0,
        near_threshold: false,
    }
}

/// The tolerances [m] of the stabilised-share curve: 0.02, 0.04, …, 0.20.
pub const CURVE_TOLERANCES_M: [f64; 10] =
    [0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20];

/// The stabilised share of each controller of a cell at each of [`CURVE_TOLERANCES_M`].
fn tolerance_curve(cell: &Cell) -> Vec<CurveRow> {
    CTL.iter()
        .filter_map(|ctl| {
            let d: Vec<f64> = cell
                .episodes
                .get(ctl)?
                .values()
                .map(|m| m.hold_distance)
                .filter(|d| !d.is_nan())
                .collect();
            (!d.is_empty()).then(|| CurveRow {
                cell: cell.label.clone(),
                horizon_s: cell.horizon_s,
                controller: *ctl,
                episodes: d.len(),
                shares: CURVE_TOLERANCES_M
                    .iter()
                    .map(|t| d.iter().filter(|x| **x <= *t).count() as f64 / d.len() as f64)
                    .collect(),
            })
        })
        .collect()
}

/// Why a setting cannot test the claims, or None: with N = 1 the actor's only stage is the
/// current state, so MPC's action reaches no costed state (ρ's action weights only penalise
/// it) and RQL's and SQL's critics start at Q̂ = ρ, as inert; with no state weight in ρ no
/// action reaches a costed state at any N.
pub fn degenerate_reason(horizon_steps: usize, weights: &[f64]) -> Option<String> {
    if horizon_steps < 2 {
        return Some(format!(
            "N = {horizon_steps}: the only stage is the current state, which no action changes, so MPC's objective does not depend on where the action leads (and Q̂ starts at ρ)"
        ));
    }
    if weights.iter().take(3).all(|w| *w == 0.0) {
        return Some("R has no state weight: no action reaches a costed state".into());
    }
    None
}
