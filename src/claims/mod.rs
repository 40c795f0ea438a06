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

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::actor::Controller;
use crate::episode::EpisodeResult;
use crate::stats::{cluster_bootstrap, holm, Interval, Statistic};

pub use hypothesis::{Hypothesis, Scope, Verdict};
pub use markdown::{fmt_num, markdown};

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
    /// The statistic per start (the start's own matched episodes): (start, estimate, episodes).
    pub per_start: Vec<(usize, f64, usize)>,
    /// Stabilised shares of MPC, RQL, SQL with intervals (stabilisation only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stabilised_share: Option<[Interval; 3]>,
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
    /// Tests in the family (cells or pairs).
    pub tests: usize,
    /// Raw holds, fails, undecided.
    pub raw: [usize; 3],
    /// Holm-corrected holds, fails, undecided.
    pub corrected: [usize; 3],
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

/// Within a cell the unit is [cost, effort, time, distance, stabilised] × [MPC, RQL, SQL].
const CELL_PICK: [fn(&Metrics) -> f64; 5] = [cost, effort, time, distance, stabilised];

fn sql_least(v: &[f64], block: usize) -> f64 {
    let b = 3 * block;
    (v[b + 2] - v[b]).max(v[b + 2] - v[b + 1])
}

/// The statistic of a hypothesis on a unit's mean vector (cell: `CELL_PICK` layout; pair:
/// costs [MPC, RQL, SQL] short, then long).
fn statistic(h: Hypothesis, v: &[f64]) -> f64 {
    let rel = |k: usize, base: usize| (v[base + k] - v[base]) / v[base];
    match h {
        Hypothesis::RqlBelowMpc => v[1] - v[0],
        Hypothesis::SqlBelowMpc => v[2] - v[0],
        Hypothesis::SqlBelowRql => v[2] - v[1],
        Hypothesis::SqlLeastEffort => sql_least(v, 1),
        Hypothesis::SqlFastestStabilisation => sql_least(v, 2),
        Hypothesis::SqlSmallestFinalError => sql_least(v, 3),
        Hypothesis::RqlAdvantageLargerShort => rel(1, 0) - rel(1, 3),
        Hypothesis::SqlAdvantageLargerShort => rel(2, 0) - rel(2, 3),
        Hypothesis::MpcBetterLong => v[3] - v[0],
        Hypothesis::RqlBetterLong => v[4] - v[1],
        Hypothesis::SqlBetterLong => v[5] - v[2],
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

fn test(
    hs: &[Hypothesis],
    by_start: &BTreeMap<usize, Vec<Vec<f64>>>,
    o: &ClaimOptions,
    seed: u64,
) -> Vec<(Interval, PerStart)> {
    let clusters: Vec<Vec<Vec<f64>>> = by_start.values().cloned().collect();
    let fs: Vec<BoxedStatistic> = hs
        .iter()
        .map(|&h| Box::new(move |v: &[f64]| statistic(h, v)) as BoxedStatistic)
        .collect();
    let refs: Vec<Statistic<'_>> = fs.iter().map(|f| f.as_ref()).collect();
    let ints = cluster_bootstrap(&clusters, &refs, o.bootstrap, seed, o.alpha);
    hs.iter()
        .zip(ints)
        .map(|(&h, i)| {
            let per = by_start
                .iter()
                .map(|(s, u)| (*s, statistic(h, &mean_vector(u)), u.len()))
                .collect();
            (i, per)
        })
        .collect()
}

/// Tests every hypothesis on `cells` (each already eligible: not degenerate, reliable) and on
/// the horizon `pairs` (indices into `cells`: short, long); `long_s` is the longest horizon,
/// where the final-error claim is tested.
pub fn evaluate(
    cells: &[Cell],
    pairs: &[(usize, usize)],
    long_s: f64,
    o: &ClaimOptions,
    family_definition: &str,
) -> Claims {
    let mut rows = Vec::new();
    for (k, cell) in cells.iter().enumerate() {
        let by_start = units(&[cell], &CELL_PICK);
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
            let (a, b, c) = (f(0), f(1), f(2));
            let r = cluster_bootstrap(&clusters, &[&a, &b, &c], o.bootstrap, seed + 1, o.alpha);
            [r[0], r[1], r[2]]
        };
        for (h, (interval, per_start)) in hs.iter().zip(test(&hs, &by_start, o, seed)) {
            rows.push(ClaimRow {
                hypothesis: *h,
                cell: cell.label.clone(),
                horizons_s: vec![cell.horizon_s],
                verdict: Verdict::of(&interval),
                corrected: Verdict::Undecided,
                interval,
                per_start,
                stabilised_share: (*h == Hypothesis::SqlFastestStabilisation).then_some(shares),
            });
        }
    }
    for (k, &(s, l)) in pairs.iter().enumerate() {
        let by_start = units(&[&cells[s], &cells[l]], &[cost]);
        let hs: Vec<Hypothesis> = Hypothesis::ALL
            .into_iter()
            .filter(|h| h.scope() == Scope::Pair)
            .collect();
        let seed = o.seed.wrapping_add(1_000_000 + 1_000 * k as u64);
        for (h, (interval, per_start)) in hs.iter().zip(test(&hs, &by_start, o, seed)) {
            rows.push(ClaimRow {
                hypothesis: *h,
                // a run's pair is one cell at two horizons; a study's, two settings
                cell: if cells[s].label == cells[l].label {
                    cells[s].label.clone()
                } else {
                    format!("{} vs {}", cells[s].label, cells[l].label)
                },
                horizons_s: vec![cells[s].horizon_s, cells[l].horizon_s],
                verdict: Verdict::of(&interval),
                corrected: Verdict::Undecided,
                interval,
                per_start,
                stabilised_share: None,
            });
        }
    }
    let mut families = Vec::new();
    for h in Hypothesis::ALL {
        let idx: Vec<usize> = (0..rows.len())
            .filter(|&i| rows[i].hypothesis == h)
            .collect();
        let p: Vec<f64> = idx.iter().map(|&i| rows[i].interval.p).collect();
        for (&i, rejected) in idx.iter().zip(holm(&p, o.alpha)) {
            rows[i].corrected = if rejected {
                rows[i].verdict
            } else {
                Verdict::Undecided
            };
        }
        let count = |f: &dyn Fn(&ClaimRow) -> Verdict| {
            let mut c = [0; 3];
            for &i in &idx {
                c[match f(&rows[i]) {
                    Verdict::Holds => 0,
                    Verdict::Fails => 1,
                    Verdict::Undecided => 2,
                }] += 1;
            }
            c
        };
        let (claim, stat) = h.statement();
        families.push(Family {
            hypothesis: h,
            claim: claim.into(),
            statistic: stat.into(),
            tests: idx.len(),
            raw: count(&|r| r.verdict),
            corrected: count(&|r| r.corrected),
        });
    }
    Claims {
        options: *o,
        family_definition: family_definition.into(),
        starts: rows.iter().map(|r| r.interval.clusters).max().unwrap_or(0),
        families,
        rows,
        excluded: Vec::new(),
    }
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
