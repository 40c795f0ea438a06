//! Resampling statistics of the claims: a two-level (cluster) percentile bootstrap, its
//! two-sided p-value of "the statistic is 0", and Holm's step-down correction.
//!
//! The data are *clusters* (the starts of an experiment) of *units* (the seeded episodes from a
//! start, matched across controllers), each unit a vector of values. A resample draws as many
//! clusters as there are, with replacement, and then, within each drawn cluster, as many units
//! as it has, with replacement; the statistic is a function of the mean vector of the drawn
//! units. The interval therefore describes what another draw of starts like these (and of seeds
//! within them) would give, not only another draw of noise seeds on the same starts.

use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use super::quantile;

/// A statistic's estimate, its percentile interval and its bootstrap p-value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The statistic at the mean vector of all units.
    #[serde(with = "crate::nonfinite")]
    pub estimate: f64,
    /// The α/2 quantile of the bootstrap distribution.
    #[serde(with = "crate::nonfinite")]
    pub lo: f64,
    /// The 1 − α/2 quantile.
    #[serde(with = "crate::nonfinite")]
    pub hi: f64,
    /// Two-sided bootstrap p-value of "the statistic is 0": 2·(min(#{T* ≤ 0}, #{T* ≥ 0}) + 1)
    /// / (B + 1), at most 1, over the B resamples whose statistic is a number.
    #[serde(with = "crate::nonfinite")]
    pub p: f64,
    /// The p-value's Monte-Carlo error, √(p(1 − p)/B): how far another draw of B resamples may
    /// move it (0 in files written before it).
    #[serde(default, with = "crate::nonfinite")]
    pub p_mc_error: f64,
    /// Clusters (starts) behind it.
    pub clusters: usize,
    /// Units (episodes, or matched episode sets) behind it.
    pub units: usize,
}

impl Interval {
    /// The interval of no data.
    pub fn empty() -> Self {
        Interval {
            estimate: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
            p: f64::NAN,
            p_mc_error: f64::NAN,
            clusters: 0,
            units: 0,
        }
    }
}

/// A statistic of the mean vector of a resample.
pub type Statistic<'a> = &'a dyn Fn(&[f64]) -> f64;

/// The two-level percentile bootstrap of several statistics over the same resamples: `b`
/// resamples, seeded, at level `alpha` (0.05: a 95 % interval). Every unit must have the same
/// length; empty clusters are ignored. With no unit at all every interval is
/// [`Interval::empty`]. A resample whose statistic is not a number (a ratio whose denominator
/// the resample made 0) is left out of that statistic's interval and p-value; with none left the
/// interval is empty but for the estimate.
pub fn cluster_bootstrap(
    clusters: &[Vec<Vec<f64>>],
    stats: &[Statistic<'_>],
    b: usize,
    seed: u64,
    alpha: f64,
) -> Vec<Interval> {
    let clusters: Vec<&Vec<Vec<f64>>> = clusters.iter().filter(|c| !c.is_empty()).collect();
    let units: usize = clusters.iter().map(|c| c.len()).sum();
    if units == 0 || b == 0 {
        return vec![Interval::empty(); stats.len()];
    }
    let d = clusters[0][0].len();
    let mut all = vec![0.0; d];
    for u in clusters.iter().flat_map(|c| c.iter()) {
        for (a, v) in all.iter_mut().zip(u) {
            *a += v / units as f64;
        }
    }
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
    let k = clusters.len();
    let mut draws: Vec<Vec<f64>> = vec![Vec::with_capacity(b); stats.len()];
    let mut sum = vec![0.0; d];
    for _ in 0..b {
        sum.iter_mut().for_each(|s| *s = 0.0);
        let mut n = 0usize;
        for _ in 0..k {
            let c = clusters[rng.random_range(0..k)];
            for _ in 0..c.len() {
                let u = &c[rng.random_range(0..c.len())];
                for (s, v) in sum.iter_mut().zip(u) {
                    *s += v;
                }
            }
            n += c.len();
        }
        sum.iter_mut().for_each(|s| *s /= n as f64);
        for (t, f) in draws.iter_mut().zip(stats) {
            t.push(f(&sum));
        }
    }
    draws
        .into_iter()
        .zip(stats)
        .map(|(mut t, f)| {
            t.retain(|x| !x.is_nan());
            let b = t.len();
            if b == 0 {
                return Interval {
                    estimate: f(&all),
                    clusters: k,
                    units,
                    ..Interval::empty()
                };
            }
            t.sort_by(f64::total_cmp);
            let le = t.iter().filter(|x| **x <= 0.0).count();
            let ge = t.iter().filter(|x| **x >= 0.0).count();
            let p = (2.0 * (le.min(ge) + 1) as f64 / (b + 1) as f64).min(1.0);
            Interval {
                estimate: f(&all),
                lo: quantile(&t, alpha / 2.0),
                hi: quantile(&t, 1.0 - alpha / 2.0),
                p,
                p_mc_error: (p * (1.0 - p) / b as f64).sqrt(),
                clusters: k,
                units,
            }
        })
        .collect()
}

/// The one-level cluster bootstrap of sums: each of `draws` resamples draws as many rows
/// (clusters) as there are, with replacement, and hands `each` the sum of the drawn rows (every
/// row of one length). Resamples are formed 100 at a time as a product of a matrix of draw
/// counts with the matrix of rows (nalgebra), seeded with `seed`.
pub fn resampled_sums(rows: &[Vec<f64>], draws: usize, seed: u64, mut each: impl FnMut(&[f64])) {
    if rows.is_empty() || draws == 0 {
        return;
    }
    let k = rows[0].len();
    let g = nalgebra::DMatrix::from_fn(rows.len(), k, |i, j| rows[i][j]);
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
    let chunk = 100;
    let mut done = 0;
    let mut r = vec![0.0; k];
    while done < draws {
        let b = chunk.min(draws - done);
        let mut w = nalgebra::DMatrix::<f64>::zeros(b, rows.len());
        for i in 0..b {
            for _ in 0..rows.len() {
                w[(i, rng.random_range(0..rows.len()))] += 1.0;
            }
        }
        let m = &w * &g;
        for i in 0..b {
            for (x, v) in r.iter_mut().zip(m.row(i).iter()) {
                *x = *v;
            }
            each(&r);
        }
        done += b;
    }
}

/// Holm's step-down correction of the p-values of one family at level `alpha`: whether each
/// null is rejected. The p-values are taken in increasing order; the i-th smallest (from 0) is
/// rejected when it and every smaller one satisfy p ≤ α / (m − i), m the number of finite
/// p-values (a NaN p is a test not made: never rejected, not counted).
pub fn holm(p: &[f64], alpha: f64) -> Vec<bool> {
    let mut order: Vec<usize> = (0..p.len()).filter(|&i| p[i].is_finite()).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let m = order.len();
    let mut rejected = vec![false; p.len()];
    for (i, &k) in order.iter().enumerate() {
        if p[k] > alpha / (m - i) as f64 {
            break;
        }
        rejected[k] = true;
    }
    rejected
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean0(v: &[f64]) -> f64 {
        v[0]
    }

    /// Two starts, each with two seeds of equal value (0 and 1): the resampled mean is 0, ½ or
    /// 1 with probabilities ¼, ½, ¼ (which starts are drawn; seeds within a start agree).
    #[test]
    fn two_constant_clusters_give_the_known_three_point_distribution() {
        let clusters = vec![vec![vec![0.0], vec![0.0]], vec![vec![1.0], vec![1.0]]];
        let b = 100_000;
        let r = cluster_bootstrap(&clusters, &[&mean0], b, 1, 0.05)[0];
        assert_eq!(r.estimate, 0.5);
        // P(T* ≤ 0) = ¼ (both draws the first start): the 2.5 % quantile is 0, the 97.5 % is 1
        assert_eq!(r.lo, 0.0);
        assert_eq!(r.hi, 1.0);
        // p = 2·(#{T* ≤ 0} + 1)/(B + 1) ≈ 2·¼
        assert!((r.p - 0.5).abs() < 0.01, "{r:?}");
        assert_eq!((r.clusters, r.units), (2, 4));
    }

    /// One start with seeds 0 and 2: the within-start resample alone gives 0, 1, 2 with ¼, ½, ¼;
    /// with a second start of constant 10 the mean of the four drawn units is known exactly.
    #[test]
    fn seeds_are_resampled_within_the_drawn_starts() {
        let one = vec![vec![vec![0.0], vec![2.0]]];
        let r = cluster_bootstrap(&one, &[&mean0], 100_000, 2, 0.05)[0];
        assert_eq!((r.estimate, r.lo, r.hi), (1.0, 0.0, 2.0));
        // starts A = {0, 2}, B = {10, 10}: the draw (B, B) has mean 10 (p = ¼); (A, A) has the
        // mean of four draws from {0, 2}: 0 with p = ¼·(½)⁴ = 1/64 < 2.5 %, and 0.5 with
        // p = ¼·4/16 = 1/16; so the 2.5 % quantile is 0.5 and the 97.5 % quantile is 10.
        let two = vec![vec![vec![0.0], vec![2.0]], vec![vec![10.0], vec![10.0]]];
        let r = cluster_bootstrap(&two, &[&mean0], 200_000, 3, 0.05)[0];
        assert_eq!(r.estimate, 5.5);
        assert_eq!(r.lo, 0.5);
        assert_eq!(r.hi, 10.0);
        // starts of four equal seeds each, 0 and 10: the two-level bootstrap keeps the spread
        // between starts (0, 5, 10 with ¼, ½, ¼); a one-level bootstrap over the eight episodes
        // as if independent puts 10 at (½)⁸ < 2.5 % and its interval well inside [0, 10]
        let starts = vec![vec![vec![0.0]; 4], vec![vec![10.0]; 4]];
        let r = cluster_bootstrap(&starts, &[&mean0], 100_000, 5, 0.05)[0];
        assert_eq!((r.lo, r.hi), (0.0, 10.0));
        let mut all = starts[0].clone();
        all.extend(starts[1].clone());
        let f = cluster_bootstrap(&[all], &[&mean0], 100_000, 5, 0.05)[0];
        assert!(f.lo > 1.0 && f.hi < 9.0, "{f:?}");
    }

    #[test]
    fn several_statistics_share_the_resamples_and_no_data_gives_nan() {
        let c = vec![vec![vec![1.0, 3.0], vec![2.0, 5.0]], vec![vec![0.0, 1.0]]];
        let diff = |v: &[f64]| v[1] - v[0];
        let r = cluster_bootstrap(&c, &[&mean0, &diff], 2000, 4, 0.05);
        assert_eq!(r[0].estimate, 1.0);
        assert!((r[1].estimate - 2.0).abs() < 1e-12);
        // every unit has v[1] > v[0], so every resample does: p = 2·1/(B + 1)
        assert!(r[1].lo > 0.0);
        assert_eq!(r[1].p, 2.0 / 2001.0);
        let e = cluster_bootstrap(&[], &[&mean0], 100, 1, 0.05)[0];
        assert!(e.estimate.is_nan() && e.p.is_nan() && e.units == 0);
    }

    #[test]
    fn holm_steps_down_on_known_p_values() {
        // sorted: 0.005 ≤ 0.05/4, 0.01 ≤ 0.05/3, 0.03 > 0.05/2: the step-down stops there,
        // and 0.04 (≤ 0.05 alone) is not rejected either
        assert_eq!(
            holm(&[0.01, 0.04, 0.03, 0.005], 0.05),
            vec![true, false, false, true]
        );
        // all below α/m: all rejected; a NaN is neither rejected nor counted
        assert_eq!(
            holm(&[0.001, f64::NAN, 0.02], 0.05),
            vec![true, false, true]
        );
        // the raw test would reject both; Holm with m = 2 needs 0.03 ≤ 0.025 first: neither
        assert_eq!(holm(&[0.04, 0.03], 0.05), vec![false, false]);
        // once the smallest passes, the next is held to α / (m − 1) = α: both rejected
        assert_eq!(holm(&[0.03, 0.02], 0.05), vec![true, true]);
        assert_eq!(holm(&[], 0.05), Vec::<bool>::new());
    }

    /// A p-value exactly on its Holm threshold is rejected (p ≤ α / (m − i)).
    #[test]
    fn holm_rejects_on_the_threshold() {
        assert_eq!(holm(&[0.025, 0.05], 0.05), vec![true, true]);
        assert_eq!(holm(&[0.025 + 1e-12, 0.05], 0.05), vec![false, false]);
    }

    /// The resampled sums by hand: with unit rows each resample is the vector of how often each
    /// row was drawn, drawn as the generator draws (rows.len() uniform indices per resample);
    /// every resample is delivered, in chunks of 100; nothing for no rows or no draws.
    #[test]
    fn resampled_sums_by_hand() {
        let n = 3;
        let rows: Vec<Vec<f64>> = (0..n)
            .map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect())
            .collect();
        let mut got = Vec::new();
        resampled_sums(&rows, 250, 9, |r| got.push(r.to_vec()));
        assert_eq!(got.len(), 250);
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(9);
        for (d, r) in got.iter().enumerate() {
            let mut counts = vec![0.0; n];
            for _ in 0..n {
                counts[rng.random_range(0..n)] += 1.0;
            }
            assert_eq!(*r, counts, "resample {d}");
        }
        // rows of other values: the sums of the drawn rows
        let rows = vec![vec![1.0, 10.0], vec![2.0, 20.0]];
        resampled_sums(&rows, 7, 3, |r| {
            let ones = r[0] - 2.0; // r₀ = c₁·1 + c₂·2 with c₁ + c₂ = 2
            assert!((0.0..=2.0).contains(&ones) && r[1] == 10.0 * r[0], "{r:?}");
        });
        let mut calls = 0;
        resampled_sums(&[], 5, 1, |_| calls += 1);
        resampled_sums(&rows, 0, 1, |_| calls += 1);
        assert_eq!(calls, 0);
    }
}
