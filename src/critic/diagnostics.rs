//! What an episode tells about its critic: how far each update moved the weights, the TD residual
//! of transitions the critic has not been fitted on, Q̂ against the closed loop's Monte-Carlo
//! return from the same states, and whether Q̂ stays convex in the action.
//!
//! Everything here is updated once per step in constant memory and without allocating, so that a
//! streamed episode of any length carries the same diagnostics as a kept one.

use serde::{Deserialize, Serialize};

use crate::cost::{Features, CHI};

/// The smallest eigenvalue of the action block of Q̂: with Q̂(χ) = ϑ·φ(χ) = χᵀSχ and S symmetric
/// ([`Features::matrix`]), the 2×2 block of S for (v, ω). Positive means the critic's part of the
/// actor objective is strictly convex in the action at every state; in closed form,
/// (a + c)/2 − √(((a − c)/2)² + b²) for the block [[a, b], [b, c]].
pub fn action_block_min_eig(features: Features, theta: &[f64]) -> f64 {
    let s = features.matrix(theta);
    let (a, b, c) = (s[3][3], s[3][4], s[4][4]);
    0.5 * (a + c) - (0.5 * (a - c)).hypot(b)
}

/// Q̂ against the Monte-Carlo return over the first half of an episode's steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QReturn {
    /// Steps compared: the first ⌈n/2⌉ of the episode's n steps (later returns are truncated
    /// after fewer steps, so they are short of the infinite-horizon return Q̂ estimates).
    pub steps: usize,
    /// RMS over those steps of Q̂ₖ(χₖ) − Gₖ.
    #[serde(with = "crate::nonfinite")]
    pub rms: f64,
    /// Mean of Q̂ₖ(χₖ).
    #[serde(with = "crate::nonfinite")]
    pub q_mean: f64,
    /// Mean of Gₖ.
    #[serde(with = "crate::nonfinite")]
    pub return_mean: f64,
    /// Pearson correlation of Q̂ₖ and Gₖ (None when either is constant).
    pub corr: Option<f64>,
}

/// The sums behind [`QReturn`], accumulated while the episode runs.
///
/// Gₖ = Σ_{j≥k} γ^{j−k} ρⱼ over the rest of the episode is not known at step k, but every sum
/// over k < m of Gₖ, Gₖ² and Q̂ₖGₖ is a sum over j of ρⱼ times a quantity that follows a decaying
/// forward recursion:
///
/// ```text
/// Σ Gₖ     = Σⱼ ρⱼ Cⱼ,             Cⱼ = γ Cⱼ₋₁ + [j < m]
/// Σ Q̂ₖGₖ   = Σⱼ ρⱼ Rⱼ,             Rⱼ = γ Rⱼ₋₁ + [j < m] Q̂ⱼ
/// Σ Gₖ²    = Σⱼ ρⱼ (ρⱼ Dⱼ + 2 Eⱼ), Dⱼ = γ² Dⱼ₋₁ + [j < m],  Eⱼ = γ (Eⱼ₋₁ + ρⱼ₋₁ Dⱼ₋₁)
/// ```
///
/// (Cⱼ = Σ_{k ≤ min(j, m−1)} γ^{j−k}; Eⱼ = Σ_{i<j} γ^{j−i} ρᵢ Dᵢ collects the cross terms).
#[derive(Clone, Debug, Default)]
pub struct ReturnSums {
    gamma: f64,
    half: usize,
    seen: usize,
    c: f64,
    r: f64,
    d: f64,
    e: f64,
    rho_d_prev: f64,
    q: f64,
    qq: f64,
    g: f64,
    gg: f64,
    qg: f64,
}

impl ReturnSums {
    /// Sums for an episode of `steps` steps with discount `gamma`.
    pub fn new(gamma: f64, steps: usize) -> Self {
        ReturnSums {
            gamma,
            half: steps.div_ceil(2),
            ..ReturnSums::default()
        }
    }

    /// Adds step j: ρ(χⱼ) (unscaled, as the TD target uses it) and Q̂ⱼ(χⱼ) at the weights in use
    /// at step j.
    pub fn push(&mut self, rho: f64, q: f64) {
        let g = self.gamma;
        let first = self.seen < self.half;
        let on = if first { 1.0 } else { 0.0 };
        self.e = g * (self.e + self.rho_d_prev);
        self.c = g * self.c + on;
        self.r = g * self.r + on * q;
        self.d = g * g * self.d + on;
        self.g += rho * self.c;
        self.qg += rho * self.r;
        self.gg += rho * (rho * self.d + 2.0 * self.e);
        self.rho_d_prev = rho * self.d;
        if first {
            self.q += q;
            self.qq += q * q;
        }
        self.seen += 1;
    }

    /// The comparison over the first half of the steps pushed (None before any step, or when a
    /// sum is not finite).
    pub fn finish(&self) -> Option<QReturn> {
        let m = self.seen.min(self.half);
        if m == 0 {
            return None;
        }
        let n = m as f64;
        let (q_mean, g_mean) = (self.q / n, self.g / n);
        let msd = (self.qq - 2.0 * self.qg + self.gg) / n;
        let (var_q, var_g) = (self.qq / n - q_mean * q_mean, self.gg / n - g_mean * g_mean);
        let cov = self.qg / n - q_mean * g_mean;
        // a variance at the rounding level of its second moment is none
        let spread = |var: f64, second: f64| var > 1e-12 * second;
        let corr = (spread(var_q, self.qq / n) && spread(var_g, self.gg / n))
            .then(|| (cov / (var_q * var_g).sqrt()).clamp(-1.0, 1.0));
        let out = QReturn {
            steps: m,
            rms: msd.max(0.0).sqrt(),
            q_mean,
            return_mean: g_mean,
            corr: corr.filter(|c| c.is_finite()),
        };
        [out.rms, out.q_mean, out.return_mean]
            .iter()
            .all(|v| v.is_finite())
            .then_some(out)
    }
}

/// The critic's diagnostics of one episode, accumulated step by step.
#[derive(Clone, Debug)]
pub struct EpisodeDiagnostics {
    /// Σ ‖ϑ_new − ϑ_old‖₂ over the accepted updates.
    pub weight_change_total: f64,
    heldout_sq: f64,
    heldout_n: u64,
    eig_min: Option<f64>,
    returns: ReturnSums,
    /// Per half of the episode's steps: Σ e², Σ (TD target)², count of held-out residuals.
    halves: [(f64, f64, u64); 2],
    gamma: f64,
    half: usize,
    seen: usize,
    prev_rho: Option<f64>,
}

impl EpisodeDiagnostics {
    /// Diagnostics of an episode of `steps` steps with discount `gamma`.
    pub fn new(gamma: f64, steps: usize) -> Self {
        EpisodeDiagnostics {
            weight_change_total: 0.0,
            heldout_sq: 0.0,
            heldout_n: 0,
            eig_min: None,
            returns: ReturnSums::new(gamma, steps),
            halves: [(0.0, 0.0, 0); 2],
            gamma,
            half: steps.div_ceil(2),
            seen: 0,
            prev_rho: None,
        }
    }

    /// An accepted update: the weights moved by `change` and the action block's smallest
    /// eigenvalue is now `eig`.
    pub fn updated(&mut self, change: f64, eig: f64) {
        self.weight_change_total += change;
        self.eig_min = Some(self.eig_min.map_or(eig, |m| m.min(eig)));
    }

    /// A step: its held-out TD residual (None at the first step), ρ(χ) and Q̂(χ).
    pub fn step(&mut self, score: &Score) {
        if let Some(e) = score.heldout {
            self.heldout_sq += e * e;
            self.heldout_n += 1;
            if let Some(r) = self.prev_rho {
                // e = Q̂(χₖ₋₁) − target, target = ρ(χₖ₋₁) + γ Q̂(χₖ)
                let target = r + self.gamma * score.q;
                let h = &mut self.halves[usize::from(self.seen >= self.half)];
                h.0 += e * e;
                h.1 += target * target;
                h.2 += 1;
            }
        }
        self.prev_rho = Some(score.rho);
        self.seen += 1;
        self.returns.push(score.rho, score.q);
    }

    /// The trend of the held-out TD residual over the episode: its size relative to the TD
    /// target, rms(e)/rms(ρ + γQ̂), over the second half of the steps ÷ the same over the first
    /// half. Below 1: the critic predicts the next step better as the episode goes on (relative
    /// to the values involved, which shrink toward the goal). None without residuals in both
    /// halves or with a zero target.
    pub fn heldout_trend(&self) -> Option<f64> {
        let rel = |(e2, t2, n): (f64, f64, u64)| (n > 0 && t2 > 0.0).then(|| (e2 / t2).sqrt());
        let (a, b) = (rel(self.halves[0])?, rel(self.halves[1])?);
        (a > 0.0).then(|| b / a).filter(|x| x.is_finite())
    }

    /// RMS of the held-out TD residuals (None without any).
    pub fn heldout_rms(&self) -> Option<f64> {
        (self.heldout_n > 0).then(|| (self.heldout_sq / self.heldout_n as f64).sqrt())
    }

    /// The smallest eigenvalue of the action block over the accepted updates (None without any).
    pub fn eig_min(&self) -> Option<f64> {
        self.eig_min
    }

    /// Q̂ against the Monte-Carlo return ([`ReturnSums::finish`]).
    pub fn q_return(&self) -> Option<QReturn> {
        self.returns.finish()
    }
}

/// A new sample χₖ scored by the critic before it enters the buffer ([`super::TdCritic::score`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Score {
    /// The TD residual of the transition (χₖ₋₁, χₖ) at the current weights,
    /// ϑ·φ(χₖ₋₁) − γ ϑ·φ(χₖ) − ρ(χₖ₋₁) (None when the buffer is empty).
    pub heldout: Option<f64>,
    /// Q̂(χₖ) = ϑ·φ(χₖ) at the current weights.
    pub q: f64,
    /// ρ(χₖ).
    pub rho: f64,
}

/// ϑ·φ(χ) without allocating.
pub(super) fn value(features: Features, theta: &[f64], chi: &[f64; CHI]) -> f64 {
    let mut phi = [0.0; CHI * (CHI + 1) / 2];
    features.eval(chi, &mut phi);
    super::dot(theta, &phi[..features.len()])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eigenvalues of known blocks: [[2, 1], [1, 2]] has 1 and 3; with the quadratic features the
    /// block is [[ϑ₁₂, ϑ₁₃/2], [ϑ₁₃/2, ϑ₁₄]] (χ₃² at 12, χ₃χ₄ at 13, χ₄² at 14); diagonal
    /// features give the smaller of ϑ₃, ϑ₄; an indefinite block [[1, 2], [2, 1]] gives −1.
    #[test]
    fn action_block_eigenvalue_by_hand() {
        let mut theta = vec![7.0; 15];
        (theta[12], theta[13], theta[14]) = (2.0, 2.0, 2.0);
        assert_eq!(action_block_min_eig(Features::Quadratic, &theta), 1.0);
        (theta[12], theta[13], theta[14]) = (1.0, 4.0, 1.0);
        assert_eq!(action_block_min_eig(Features::Quadratic, &theta), -1.0);
        // [[3, 0], [0, 0.5]]
        (theta[12], theta[13], theta[14]) = (3.0, 0.0, 0.5);
        assert_eq!(action_block_min_eig(Features::Quadratic, &theta), 0.5);
        // [[4, 1.5], [1.5, 0]]: 2 − √(4 + 2.25) = −0.5
        (theta[12], theta[13], theta[14]) = (4.0, 3.0, 0.0);
        assert_eq!(action_block_min_eig(Features::Quadratic, &theta), -0.5);
        assert_eq!(
            action_block_min_eig(Features::QuadNomix, &[9.0, 9.0, 9.0, 0.3, 0.2]),
            0.2
        );
    }

    /// A 3-step record with γ = ½: ρ = (4, 2, 8), so G₂ = 8, G₁ = 2 + 4 = 6, G₀ = 4 + 3 = 7; the
    /// first half is k ∈ {0, 1} (⌈3/2⌉ = 2) with Q̂ = (5, 10): differences −2 and 4, RMS √10,
    /// means 7.5 and 6.5; Q̂ rises while G falls, correlation −1.
    #[test]
    fn monte_carlo_return_of_three_steps_by_hand() {
        let mut s = ReturnSums::new(0.5, 3);
        assert_eq!(s.finish(), None);
        for (rho, q) in [(4.0, 5.0), (2.0, 10.0), (8.0, 100.0)] {
            s.push(rho, q);
        }
        let r = s.finish().expect("a comparison");
        assert_eq!(r.steps, 2);
        assert!((r.rms - 10f64.sqrt()).abs() < 1e-12, "{r:?}");
        assert!((r.q_mean - 7.5).abs() < 1e-12, "{r:?}");
        assert!((r.return_mean - 6.5).abs() < 1e-12, "{r:?}");
        assert!((r.corr.unwrap() + 1.0).abs() < 1e-12, "{r:?}");
        // a constant Q̂ has no correlation
        let mut s = ReturnSums::new(0.5, 3);
        for rho in [4.0, 2.0, 8.0] {
            s.push(rho, 3.0);
        }
        let r = s.finish().unwrap();
        assert_eq!(r.corr, None);
        // G = (7, 6, 8): differences −4 and −3 over the first half
        assert!((r.rms - 12.5f64.sqrt()).abs() < 1e-12, "{r:?}");
    }

    /// The running sums against the direct backward computation Gₖ = ρₖ + γGₖ₊₁ on a longer
    /// sequence, for γ < 1 and γ = 1 and an odd and an even length.
    #[test]
    fn running_sums_equal_the_backward_pass() {
        for (gamma, n) in [(0.9, 41), (1.0, 40), (0.3, 7)] {
            let rho: Vec<f64> = (0..n).map(|k| 1.0 + (0.37 * k as f64).sin()).collect();
            let q: Vec<f64> = (0..n).map(|k| 5.0 + (0.11 * k as f64).cos()).collect();
            let mut g = vec![0.0; n];
            let mut next = 0.0;
            for k in (0..n).rev() {
                next = rho[k] + gamma * next;
                g[k] = next;
            }
            let m = n.div_ceil(2);
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let (qm, gm) = (mean(&q[..m]), mean(&g[..m]));
            let rms = (q[..m]
                .iter()
                .zip(&g)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                / m as f64)
                .sqrt();
            let cov: f64 = (0..m).map(|k| (q[k] - qm) * (g[k] - gm)).sum();
            let vq: f64 = (0..m).map(|k| (q[k] - qm).powi(2)).sum();
            let vg: f64 = (0..m).map(|k| (g[k] - gm).powi(2)).sum();
            let corr = cov / (vq * vg).sqrt();
            let mut s = ReturnSums::new(gamma, n);
            for k in 0..n {
                s.push(rho[k], q[k]);
            }
            let r = s.finish().unwrap();
            assert_eq!(r.steps, m);
            for (got, want) in [
                (r.rms, rms),
                (r.q_mean, qm),
                (r.return_mean, gm),
                (r.corr.unwrap(), corr),
            ] {
                assert!(
                    (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                    "γ {gamma}, n {n}: {got} vs {want}"
                );
            }
        }
    }

    /// The episode's totals: two updates moving the weights by 3 and 4 with eigenvalues 0.5 and
    /// −0.25; held-out residuals 1 and −3 (RMS √5), the first step having none.
    #[test]
    fn episode_totals_by_hand() {
        let mut d = EpisodeDiagnostics::new(1.0, 3);
        assert_eq!((d.heldout_rms(), d.eig_min()), (None, None));
        d.updated(3.0, 0.5);
        d.updated(4.0, -0.25);
        for heldout in [None, Some(1.0), Some(-3.0)] {
            d.step(&Score {
                heldout,
                q: 1.0,
                rho: 1.0,
            });
        }
        assert_eq!(d.weight_change_total, 7.0);
        assert_eq!(d.eig_min(), Some(-0.25));
        assert!((d.heldout_rms().unwrap() - 5f64.sqrt()).abs() < 1e-15);
        // γ = 1, ρ = 1: G = (3, 2, 1), first half (3, 2) against Q̂ = 1: RMS √((4 + 1)/2)
        let r = d.q_return().unwrap();
        assert!((r.rms - 2.5f64.sqrt()).abs() < 1e-12, "{r:?}");
    }
}
