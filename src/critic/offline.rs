//! The offline fit of the critic on logged transitions (`mpcrl critic fit`, [`crate::fit`]):
//! fitted value iteration with the same least-squares problem as an online update.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::dot;
use crate::cost::{running_cost, Features, CHI};

/// One logged transition: χ = [state, action] and the next state's χ (None at a recording's end,
/// which is treated as terminal: Q̂ = ρ there).
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    /// χⱼ.
    pub chi: [f64; CHI],
    /// χⱼ₊₁, or None when j is the last sample of its recording.
    pub next: Option<[f64; CHI]>,
}

/// The result of an offline fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OfflineFit {
    /// Features.
    pub features: Features,
    /// Fitted weights.
    pub theta: Vec<f64>,
    /// Discount used.
    pub gamma: f64,
    /// Transitions used.
    pub transitions: usize,
    /// Value-iteration sweeps run.
    pub sweeps: usize,
    /// Whether the weights settled (relative change ≤ 1e-9) before the sweep limit.
    pub converged: bool,
    /// RMS TD residual at the fitted weights.
    pub td_rms: f64,
}

/// The transitions' features and the normal matrix they give.
struct FeatureRows {
    /// φ(χⱼ) per transition.
    phis: Vec<Vec<f64>>,
    /// φ(χⱼ₊₁) per transition (None at a recording's end).
    next_phis: Vec<Option<Vec<f64>>>,
    /// Σ φφᵀ (no ridge yet).
    ata: DMatrix<f64>,
}

/// Each transition's features φ(χ) and its next state's (None at a recording's end), and the
/// normal matrix Σ φφᵀ (no ridge yet).
fn feature_rows(transitions: &[Transition], features: Features) -> FeatureRows {
    let nf = features.len();
    let mut phi = vec![0.0; nf];
    let mut phis = Vec::with_capacity(transitions.len());
    let mut next_phis = Vec::with_capacity(transitions.len());
    let mut ata = DMatrix::<f64>::zeros(nf, nf);
    for tr in transitions {
        features.eval(&tr.chi, &mut phi);
        for a in 0..nf {
            for b in 0..nf {
                ata[(a, b)] += phi[a] * phi[b];
            }
        }
        phis.push(phi.clone());
        next_phis.push(tr.next.map(|n| {
            let mut p = vec![0.0; nf];
            features.eval(&n, &mut p);
            p
        }));
    }
    FeatureRows {
        phis,
        next_phis,
        ata,
    }
}

/// The sum of squared TD residuals φᵀϑ − ρ − γ·φ'ᵀϑ over the transitions at weights `theta`.
fn td_sq_sum(
    phis: &[Vec<f64>],
    next_phis: &[Option<Vec<f64>>],
    rho: &[f64],
    theta: &[f64],
    gamma: f64,
) -> f64 {
    phis.iter()
        .enumerate()
        .map(|(j, p)| {
            let next = next_phis[j].as_ref().map_or(0.0, |q| dot(theta, q));
            (dot(theta, p) - rho[j] - gamma * next).powi(2)
        })
        .sum()
}

/// Fits the critic offline by fitted value iteration over logged transitions: each sweep solves
/// the same least-squares problem as an online update, over all transitions at once, with the
/// previous sweep's weights as ϑ⁻, until the weights settle. The normal matrix is factorised once.
pub fn fit_offline(
    transitions: &[Transition],
    features: Features,
    weights: &[f64; CHI],
    gamma: f64,
    ridge: f64,
    max_sweeps: usize,
) -> Option<OfflineFit> {
    let nf = features.len();
    if transitions.is_empty() {
        return None;
    }
    let FeatureRows {
        phis,
        next_phis,
        mut ata,
    } = feature_rows(transitions, features);
    let scale = (0..nf).map(|i| ata[(i, i)]).sum::<f64>() / nf as f64;
    let lambda = ridge * scale.max(1e-12);
    for i in 0..nf {
        ata[(i, i)] += lambda;
    }
    let chol = ata.cholesky()?;
    let rho: Vec<f64> = transitions
        .iter()
        .map(|t| running_cost(weights, &t.chi))
        .collect();
    let mut theta = DVector::from_column_slice(&features.weights_of_running_cost(weights));
    let (mut sweeps, mut converged) = (0, false);
    for _ in 0..max_sweeps {
        sweeps += 1;
        let mut atb = &theta * lambda;
        for (j, p) in phis.iter().enumerate() {
            let next = next_phis[j]
                .as_ref()
                .map_or(0.0, |q| dot(theta.as_slice(), q));
            let y = rho[j] + gamma * next;
            for a in 0..nf {
                atb[a] += p[a] * y;
            }
        }
        let new = chol.solve(&atb);
        if new.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let change = (&new - &theta).amax();
        theta = new;
        if change <= 1e-9 * (1.0 + theta.amax()) {
            converged = true;
            break;
        }
    }
    let sq = td_sq_sum(&phis, &next_phis, &rho, theta.as_slice(), gamma);
    Some(OfflineFit {
        features,
        theta: theta.as_slice().to_vec(),
        gamma,
        transitions: transitions.len(),
        sweeps,
        converged,
        td_rms: (sq / transitions.len() as f64).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// sequence), spanning both feature spaces.
    fn samples(count: usize) -> Vec<[f64; CHI]> {
        (0..count)
            .map(|k| {
                let t = k as f64 + 1.0;
                [
                    (0.7 * t).sin() + 1.5,
                    (1.3 * t).cos() - 1.7,
                    0.3 * (2.1 * t).sin() + 0.5,
                    0.1 * (0.9 * t).cos() + 0.12,
                    (0.5 * t).sin() - 2.0,
                ]
            })
            .collect()
    }

    /// `count` of the samples, each a transition to itself (χⱼ₊₁ = χⱼ).
    fn staying(count: usize) -> Vec<Transition> {
        samples(count)
            .into_iter()
            .map(|chi| Transition {
                chi,
                next: Some(chi),
            })
            .collect()
    }

    /// Transitions that stay where they are (χⱼ₊₁ = χⱼ): value iteration's fixed point satisfies
    /// ϑ·φ(χ) = ρ(χ) + γ ϑ·φ(χ) at every sample, so ϑ·φ = ρ/(1 − γ): the running cost's weights
    /// divided by 1 − γ, by hand, for both feature maps; the start (the running cost's weights
    /// themselves) is not it.
    #[test]
    fn offline_fit_reaches_the_fixed_point_of_staying_transitions() {
        let w = [1.0, 10.0, 1.0, 0.5, 0.25];
        let gamma = 0.5;
        for (features, count) in [(Features::QuadNomix, 8), (Features::Quadratic, 24)] {
            let trs = staying(count);
            let fit = fit_offline(&trs, features, &w, gamma, 1e-9, 10_000).expect("a fit");
            let want: Vec<f64> = features
                .weights_of_running_cost(&w)
                .iter()
                .map(|v| v / (1.0 - gamma))
                .collect();
            assert!(fit.converged, "{features:?}: {fit:?}");
            assert!(fit.sweeps > 1, "{features:?}: {fit:?}");
            assert_eq!(fit.transitions, count);
            assert_eq!(fit.gamma, gamma);
            assert_eq!(fit.features, features);
            for (a, b) in fit.theta.iter().zip(&want) {
                assert!(
                    (a - b).abs() < 1e-6,
                    "{features:?}: {:?} vs {want:?}",
                    fit.theta
                );
            }
            assert!(fit.td_rms < 1e-6, "{features:?}: {fit:?}");
        }
    }

    /// The sweeps fitted value iteration takes to settle, by hand: for staying transitions and
    /// no ridge each sweep is exactly ϑₛ = w + γϑₛ₋₁ from ϑ₀ = w, so the change of sweep s is
    /// γˢ·max wᵢ and ϑₛ = w(1 − γˢ⁺¹)/(1 − γ); the fit stops at the first s with
    /// γˢ·max w ≤ 1e-9·(1 + max ϑₛ). With γ = ½: max w = 10 stops at s = 29 (2⁻²⁹·10 = 1.9e-8 ≤
    /// 2.1e-8 < 2⁻²⁸·10), max w = 0.01 at s = 24 (2⁻²⁴·0.01 = 6e-10 ≤ 1.02e-9 < 2⁻²³·0.01).
    #[test]
    fn offline_fit_sweeps_by_hand() {
        let gamma: f64 = 0.5;
        for (w, want) in [
            ([1.0, 10.0, 1.0, 0.5, 0.25], 29),
            ([0.01, 0.01, 0.01, 0.0, 0.0], 24),
        ] {
            let wmax = w.iter().copied().fold(0.0, f64::max);
            let closed_form = (1..)
                .find(|&s| {
                    let theta = wmax * (1.0 - gamma.powi(s + 1)) / (1.0 - gamma);
                    gamma.powi(s) * wmax <= 1e-9 * (1.0 + theta)
                })
                .expect("a sweep");
            assert_eq!(closed_form, want);
            let trs = staying(8);
            let fit = fit_offline(&trs, Features::QuadNomix, &w, gamma, 0.0, 1000).expect("a fit");
            assert!(fit.converged, "{fit:?}");
            assert_eq!(fit.sweeps, want as usize, "max w = {wmax}");
        }
    }

    /// One sweep by hand: the ridge toward the previous weights is λ = ridge · tr(AᵀA)/n_f, so
    /// with φ = (4, 0, …) and (0, 1, 0, …) (χ = 2e₀ and e₁, both staying), λ = 17/5 and each
    /// weight is (λϑ⁻ᵢ + Σ φᵢ yⱼ)/(λ + Σ φᵢ²) from ϑ⁻ = w; the unseen weights keep their start.
    #[test]
    fn offline_fit_one_sweep_by_hand() {
        let w = [1.0, 10.0, 1.0, 0.5, 0.25];
        let gamma = 0.5;
        let mut e0 = [0.0; CHI];
        e0[0] = 2.0;
        let mut e1 = [0.0; CHI];
        e1[1] = 1.0;
        let trs = [
            Transition {
                chi: e0,
                next: Some(e0),
            },
            Transition {
                chi: e1,
                next: Some(e1),
            },
        ];
        let fit = fit_offline(&trs, Features::QuadNomix, &w, gamma, 1.0, 1).expect("a fit");
        assert_eq!((fit.sweeps, fit.converged), (1, false));
        let lambda = 17.0 / 5.0;
        // y₀ = ρ(2e₀) + γ·4w₀ = 4w₀(1 + γ), y₁ = w₁(1 + γ)
        let t0 = (lambda * w[0] + 4.0 * 4.0 * w[0] * (1.0 + gamma)) / (lambda + 16.0);
        let t1 = (lambda * w[1] + w[1] * (1.0 + gamma)) / (lambda + 1.0);
        let want = [t0, t1, w[2], w[3], w[4]];
        for (a, b) in fit.theta.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{:?} vs {want:?}", fit.theta);
        }
        // residuals at the fitted weights: (1 − γ)ϑ·φ − ρ
        let r0 = (1.0 - gamma) * 4.0 * t0 - 4.0 * w[0];
        let r1 = (1.0 - gamma) * t1 - w[1];
        let rms = ((r0 * r0 + r1 * r1) / 2.0).sqrt();
        assert!((fit.td_rms - rms).abs() < 1e-12, "{} vs {rms}", fit.td_rms);
    }
    /// At a recording's end (no next sample) the target is ρ alone; one step before it, ρ plus γ
    /// times the critic's value of the end: by hand for rcognita's diagonal features, one weight
    /// per χᵢ², from samples where only that component is non-zero.
    #[test]
    fn offline_fit_targets_by_hand() {
        let w = [1.0, 10.0, 1.0, 0.5, 0.25];
        let gamma = 0.9;
        let unit = |i: usize, v: f64| {
            let mut c = [0.0; CHI];
            c[i] = v;
            c
        };
        let mut trs = Vec::new();
        for i in 0..CHI {
            // χ = 2 eᵢ, terminal: Q̂ = ρ = 4 wᵢ
            trs.push(Transition {
                chi: unit(i, 2.0),
                next: None,
            });
        }
        let fit = fit_offline(&trs, Features::QuadNomix, &w, gamma, 1e-9, 100).expect("a fit");
        for (i, t) in fit.theta.iter().enumerate() {
            assert!((t - w[i]).abs() < 1e-6, "{:?}", fit.theta);
        }
        // χ = eᵢ going to 2 eᵢ, and 2 eᵢ terminal: rows φ = 1 with target wᵢ + γ·4ϑᵢ⁻ and
        // φ = 4 with target 4wᵢ; least squares ϑᵢ = (wᵢ + 4γϑᵢ⁻ + 16wᵢ)/17, whose fixed point is
        // ϑᵢ = 17wᵢ/(17 − 4γ)
        let mut trs2 = Vec::new();
        for i in 0..CHI {
            trs2.push(Transition {
                chi: unit(i, 1.0),
                next: Some(unit(i, 2.0)),
            });
            trs2.push(Transition {
                chi: unit(i, 2.0),
                next: None,
            });
        }
        let fit = fit_offline(&trs2, Features::QuadNomix, &w, gamma, 1e-9, 10_000).expect("a fit");
        assert!(fit.converged, "{fit:?}");
        for (i, t) in fit.theta.iter().enumerate() {
            let want = 17.0 * w[i] / (17.0 - 4.0 * gamma);
            assert!((t - want).abs() < 1e-6, "{i}: {t} vs {want}");
        }
        assert!(fit_offline(&[], Features::QuadNomix, &w, gamma, 1e-9, 10).is_none());
    }
}
