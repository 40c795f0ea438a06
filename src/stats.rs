//! Small statistics used in summaries and reports.

mod bootstrap;

use serde::{Deserialize, Serialize};

pub use bootstrap::{cluster_bootstrap, holm, resampled_sums, Interval, Statistic};

/// The `q`-quantile (0 ≤ q ≤ 1) of `sorted` by linear interpolation between order statistics;
/// NaN for an empty slice.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// The percentile interval at level `alpha` of the finite values of `samples` (which it
/// keeps, sorted): NaNs when fewer than two are finite.
pub fn percentile_interval(samples: &mut Vec<f64>, alpha: f64) -> (f64, f64) {
    samples.retain(|v| v.is_finite());
    samples.sort_by(f64::total_cmp);
    if samples.len() < 2 {
        (f64::NAN, f64::NAN)
    } else {
        (
            quantile(samples, alpha / 2.0),
            quantile(samples, 1.0 - alpha / 2.0),
        )
    }
}

/// Median of unsorted values.
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    quantile(&v, 0.5)
}

/// Shift of the shifted geometric mean of latencies [s].
pub const SGM_SHIFT_S: f64 = 1e-5;

/// The one latency summary of a set of solve times [s].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Latency {
    /// Median.
    #[serde(with = "crate::nonfinite")]
    pub p50: f64,
    /// 95th percentile.
    #[serde(with = "crate::nonfinite")]
    pub p95: f64,
    /// 99th percentile.
    #[serde(with = "crate::nonfinite")]
    pub p99: f64,
    /// Maximum.
    #[serde(with = "crate::nonfinite")]
    pub max: f64,
    /// Shifted geometric mean, shift [`SGM_SHIFT_S`].
    #[serde(with = "crate::nonfinite")]
    pub sgm: f64,
    /// Number of solves.
    pub n: u64,
}

impl Latency {
    /// Summarises `times` (seconds).
    pub fn of(times: &[f64]) -> Self {
        let mut v = times.to_vec();
        v.sort_by(f64::total_cmp);
        Latency {
            p50: quantile(&v, 0.5),
            p95: quantile(&v, 0.95),
            p99: quantile(&v, 0.99),
            max: v.last().copied().unwrap_or(f64::NAN),
            sgm: shifted_geometric_mean(&v, SGM_SHIFT_S).unwrap_or(f64::NAN),
            n: v.len() as u64,
        }
    }
}

/// Mean, standard deviation, min and max of a sample.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Sample size.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Standard deviation (n − 1).
    pub std: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
}

impl Summary {
    /// Summarises `v` (None when empty).
    pub fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Some(Summary {
            n,
            mean,
            std: var.sqrt(),
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// Shifted geometric mean exp(mean(ln(tᵢ + s))) − s; None for an empty sample or a negative value.
pub fn shifted_geometric_mean(v: &[f64], shift: f64) -> Option<f64> {
    if v.is_empty() || shift <= 0.0 || v.iter().any(|x| *x < 0.0 || !x.is_finite()) {
        return None;
    }
    Some((v.iter().map(|x| (x + shift).ln()).sum::<f64>() / v.len() as f64).exp() - shift)
}

/// Fixed-memory latency summary for streamed episodes: a log-spaced histogram (200 bins per
/// decade from 1e-8 s to 100 s, so quantiles within 1.2 %) and the exact maximum.
#[derive(Clone, Debug)]
pub struct LatencySketch {
    bins: Vec<u64>,
    n: u64,
    max: f64,
    log_sum: f64,
}

impl Default for LatencySketch {
    fn default() -> Self {
        LatencySketch {
            bins: vec![0; Self::BINS],
            n: 0,
            max: f64::NAN,
            log_sum: 0.0,
        }
    }
}

impl LatencySketch {
    const PER_DECADE: f64 = 200.0;
    const LO: f64 = -8.0;
    const BINS: usize = 2000;

    /// Adds one time [s]; a time outside 1e-8 … 100 s counts in the first or the last bin.
    pub fn add(&mut self, t: f64) {
        let k = ((t.max(1e-12).log10() - Self::LO) * Self::PER_DECADE)
            .floor()
            .clamp(0.0, (Self::BINS - 1) as f64) as usize;
        self.bins[k] += 1;
        self.n += 1;
        self.log_sum += (t.max(0.0) + SGM_SHIFT_S).ln();
        self.max = if self.max.is_nan() {
            t
        } else {
            self.max.max(t)
        };
    }

    fn quantile(&self, q: f64) -> f64 {
        if self.n == 0 {
            return f64::NAN;
        }
        let target = (q * (self.n - 1) as f64).round() as u64;
        let mut seen = 0;
        for (k, &c) in self.bins.iter().enumerate() {
            seen += c;
            if seen > target {
                // geometric centre of the bin
                return 10f64
                    .powf(Self::LO + (k as f64 + 0.5) / Self::PER_DECADE)
                    .min(self.max);
            }
        }
        self.max
    }

    /// The summary.
    pub fn latency(&self) -> Latency {
        Latency {
            p50: self.quantile(0.5),
            p95: self.quantile(0.95),
            p99: self.quantile(0.99),
            max: self.max,
            sgm: if self.n == 0 {
                f64::NAN
            } else {
                (self.log_sum / self.n as f64).exp() - SGM_SHIFT_S
            },
            n: self.n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.25), 2.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert!((quantile(&[1.0, 2.0], 0.95) - 1.95).abs() < 1e-12);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn the_sketch_is_within_1_2_percent_of_the_exact_quantiles() {
        // 20 000 times spread log-uniformly over 1 µs … 100 ms, in a scrambled order
        let n = 20_000;
        let times: Vec<f64> = (0..n)
            .map(|i| {
                let u = ((i * 7919) % n) as f64 / n as f64;
                1e-6 * 10f64.powf(5.0 * u)
            })
            .collect();
        let mut sketch = LatencySketch::default();
        times.iter().for_each(|t| sketch.add(*t));
        let (exact, approx) = (Latency::of(&times), sketch.latency());
        for (e, a) in [
            (exact.p50, approx.p50),
            (exact.p95, approx.p95),
            (exact.p99, approx.p99),
        ] {
            assert!((a - e).abs() <= 0.012 * e, "sketch {a} vs exact {e}");
        }
        assert_eq!(approx.max, exact.max);
        assert_eq!(approx.n, n as u64);
        assert!((approx.sgm - exact.sgm).abs() <= 1e-9 * exact.sgm);
    }

    /// Summaries, the shifted geometric mean and the percentile interval, by hand.
    #[test]
    fn summaries_by_hand() {
        let s = Summary::of(&[2.0, 4.0, 9.0]).unwrap();
        assert_eq!((s.n, s.mean, s.min, s.max), (3, 5.0, 2.0, 9.0));
        // deviations −3, −1, 4: 26 / 2
        assert!((s.std - 13f64.sqrt()).abs() < 1e-15);
        let one = Summary::of(&[-7.0]).unwrap();
        assert_eq!(
            (one.n, one.mean, one.std, one.min, one.max),
            (1, -7.0, 0.0, -7.0, -7.0)
        );
        assert!(Summary::of(&[]).is_none());

        // t + s = 1e-5 and 1e-3: the geometric mean of those is 1e-4
        let sgm = shifted_geometric_mean(&[0.0, 1e-3 - 1e-5], 1e-5).unwrap();
        assert!((sgm - (1e-4 - 1e-5)).abs() < 1e-18, "{sgm}");
        assert!(shifted_geometric_mean(&[], 1e-5).is_none());
        assert!(shifted_geometric_mean(&[1.0], 0.0).is_none());
        assert!(shifted_geometric_mean(&[1.0, -1e-9], 1e-5).is_none());
        assert!(shifted_geometric_mean(&[1.0, f64::NAN], 1e-5).is_none());
        assert!(shifted_geometric_mean(&[1.0, f64::INFINITY], 1e-5).is_none());

        let mut v = vec![5.0, f64::NAN, 1.0, 4.0, f64::INFINITY, 2.0, 3.0];
        assert_eq!(percentile_interval(&mut v, 0.5), (2.0, 4.0));
        assert_eq!(v, [1.0, 2.0, 3.0, 4.0, 5.0], "kept, finite and sorted");
        let (lo, hi) = percentile_interval(&mut vec![1.0, f64::NAN], 0.1);
        assert!(lo.is_nan() && hi.is_nan());
        assert_eq!(percentile_interval(&mut vec![3.0, 1.0], 0.0), (1.0, 3.0));

        assert_eq!(quantile(&[1.0, 2.0, 3.0], -1.0), 1.0);
        assert_eq!(quantile(&[1.0, 2.0, 3.0], 2.0), 3.0);
        assert_eq!(quantile(&[1.0, 3.0], 0.25), 1.5);
    }

    /// The latency summary by hand (of unsorted times), and the sketch's on few times: its
    /// quantiles are bin centres within 1.2 % of the order statistic nearest q·(n − 1), never
    /// above the exact maximum; an empty sketch has no figures.
    #[test]
    fn latency_by_hand() {
        let l = Latency::of(&[3.0, 1.0, 5.0, 2.0, 4.0]);
        assert_eq!((l.p50, l.max, l.n), (3.0, 5.0, 5));
        assert!((l.p95 - 4.8).abs() < 1e-12 && (l.p99 - 4.96).abs() < 1e-12);
        let sgm = shifted_geometric_mean(&[1.0, 2.0, 3.0, 4.0, 5.0], SGM_SHIFT_S).unwrap();
        assert_eq!(l.sgm, sgm);
        let empty = Latency::of(&[]);
        assert!(empty.p50.is_nan() && empty.max.is_nan() && empty.sgm.is_nan() && empty.n == 0);

        let mut sk = LatencySketch::default();
        let e = sk.latency();
        assert!(e.p50.is_nan() && e.p99.is_nan() && e.max.is_nan() && e.sgm.is_nan());
        assert_eq!(e.n, 0);
        for t in [4e-3, 1e-3, 2e-3] {
            sk.add(t);
        }
        let l = sk.latency();
        assert_eq!((l.n, l.max), (3, 4e-3));
        assert!((l.p50 - 2e-3).abs() <= 0.012 * 2e-3, "{l:?}");
        assert!(
            l.p99 <= 4e-3 && (l.p99 - 4e-3).abs() <= 0.012 * 4e-3,
            "{l:?}"
        );
        let exact = shifted_geometric_mean(&[1e-3, 2e-3, 4e-3], SGM_SHIFT_S).unwrap();
        assert!((l.sgm - exact).abs() <= 1e-12 * exact, "{l:?}");
        // a zero time lands in the lowest bin and adds ln(shift)
        let mut z = LatencySketch::default();
        z.add(0.0);
        let l = z.latency();
        assert_eq!((l.max, l.p50, l.n), (0.0, 0.0, 1));
        assert!(l.sgm.abs() < 1e-18, "{l:?}");
        // a time beyond the range (100 s) lands in the last bin; its maximum stays exact
        let mut big = LatencySketch::default();
        big.add(500.0);
        let l = big.latency();
        let last_centre = 10f64.powf(-8.0 + 1999.5 / 200.0);
        assert_eq!((l.max, l.p50, l.n), (500.0, last_centre, 1));
    }
}
