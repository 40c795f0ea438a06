//! The temporal-difference critic with a replay buffer.
//!
//! The buffer holds the last M samples χⱼ = [xⱼ, uⱼ] (state as the controller saw it, applied
//! action). An update minimises, over the weights ϑ,
//!
//! ```text
//! J_c(ϑ) = ½ Σⱼ eⱼ² + ½ λ ‖ϑ − ϑ⁻‖²,   eⱼ = ϑ·φ(χⱼ₋₁) − γ ϑ⁻·φ(χⱼ) − ρ(χⱼ₋₁)
//! ```
//!
//! with ϑ⁻ the previous update's result (value-iteration form). J_c is a linear least-squares
//! problem in ϑ, solved in closed form through the normal equations
//! `(ΦᵀΦ + λI) ϑ = Φᵀy + λϑ⁻` by a Cholesky factorisation. With M samples there are only M − 1
//! residuals but 15 weights, so the system is underdetermined; the small ridge λ toward ϑ⁻
//! makes it definite and picks, among the minimisers, the one closest to the previous weights.
//! rcognita instead bounds the weights to [0, 10³] and calls a numerical optimiser; the bound
//! makes every critic positive semi-definite on the diagonal but biases the fit. Here the
//! weights are unbounded, so a critic may be indefinite; an update that yields non-finite
//! weights, or weights beyond `max_weight`, is rejected (the previous weights stay) and counted.

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::cost::{running_cost, Features, CHI};

/// Settings of the TD critic.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TdSettings {
    /// Feature map.
    pub features: Features,
    /// Replay buffer size M (samples; M − 1 TD residuals), ≥ 2.
    pub buffer: usize,
    /// Discount γ of the TD target.
    pub gamma: f64,
    /// Ridge λ toward the previous weights (> 0); unused when `bounds` is set.
    pub ridge: f64,
    /// rcognita's solve instead of the ridge: the weights fitted inside the box [lo, hi] (no
    /// ridge), by a box QP ([`mpcrl_solvers::box_qp`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<[f64; 2]>,
    /// Largest accepted |ϑᵢ|.
    pub max_weight: f64,
}

/// A TD critic and its replay buffer.
#[derive(Clone, Debug)]
pub struct TdCritic {
    settings: TdSettings,
    weights: [f64; CHI],
    theta: Vec<f64>,
    buffer: VecDeque<[f64; CHI]>,
    updates: u64,
    rejected: u64,
    last_td_rms: f64,
}

impl TdCritic {
    /// A critic with initial weights `theta` (length `settings.features.len()`); `weights` are the
    /// running-cost weights ρ uses in the TD target.
    pub fn new(settings: TdSettings, weights: [f64; CHI], theta: Vec<f64>) -> Self {
        let cap = settings.buffer;
        TdCritic {
            settings,
            weights,
            theta,
            buffer: VecDeque::with_capacity(cap),
            updates: 0,
            rejected: 0,
            last_td_rms: f64::NAN,
        }
    }

    /// Current weights ϑ.
    pub fn theta(&self) -> &[f64] {
        &self.theta
    }

    /// Settings.
    pub fn settings(&self) -> &TdSettings {
        &self.settings
    }

    /// Number of accepted updates.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Number of rejected updates.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// RMS TD residual of the last update, at the new weights.
    pub fn last_td_rms(&self) -> f64 {
        self.last_td_rms
    }

    /// Appends a sample, dropping the oldest beyond M.
    pub fn push(&mut self, chi: [f64; CHI]) {
        if self.buffer.len() == self.settings.buffer {
            self.buffer.pop_front();
        }
        self.buffer.push_back(chi);
    }

    /// One TD update over the buffer. Returns `false` when there is nothing to fit (fewer than
    /// two samples) or the result was rejected.
    pub fn update(&mut self) -> bool {
        let m = self.buffer.len();
        if m < 2 {
            return false;
        }
        let nf = self.settings.features.len();
        let prev = DVector::from_column_slice(&self.theta);
        // the ridge toward ϑ⁻, or none when the weights are bounded instead
        let ridge = if self.settings.bounds.is_some() {
            0.0
        } else {
            self.settings.ridge
        };
        let mut ata = DMatrix::<f64>::identity(nf, nf) * ridge;
        let mut atb = &prev * ridge;
        let (mut phi0, mut phi1) = (vec![0.0; nf], vec![0.0; nf]);
        let mut rows = Vec::with_capacity(m - 1);
        for j in 1..m {
            self.settings.features.eval(&self.buffer[j - 1], &mut phi0);
            self.settings.features.eval(&self.buffer[j], &mut phi1);
            let target = self.settings.gamma * dot(&self.theta, &phi1)
                + running_cost(&self.weights, &self.buffer[j - 1]);
            for a in 0..nf {
                atb[a] += phi0[a] * target;
                for b in 0..nf {
                    ata[(a, b)] += phi0[a] * phi0[b];
                }
            }
            rows.push((phi0.clone(), target));
        }
        let solved = match self.settings.bounds {
            Some([lo, hi]) => {
                let p: Vec<f64> = (0..nf * nf).map(|k| ata[(k / nf, k % nf)]).collect();
                let q: Vec<f64> = atb.iter().map(|v| -v).collect();
                mpcrl_solvers::box_qp(&p, &q, &vec![lo; nf], &vec![hi; nf])
                    .ok()
                    .map(DVector::from_vec)
            }
            None => ata.cholesky().map(|ch| ch.solve(&atb)),
        };
        let Some(new) = solved else {
            self.rejected += 1;
            return false;
        };
        if new
            .iter()
            .any(|v| !v.is_finite() || v.abs() > self.settings.max_weight)
        {
            self.rejected += 1;
            return false;
        }
        self.theta.copy_from_slice(new.as_slice());
        let sq: f64 = rows
            .iter()
            .map(|(phi, t)| (dot(&self.theta, phi) - t).powi(2))
            .sum();
        self.last_td_rms = (sq / rows.len() as f64).sqrt();
        self.updates += 1;
        true
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(buffer: usize) -> TdSettings {
        TdSettings {
            features: Features::Quadratic,
            buffer,
            gamma: 0.9,
            ridge: 1e-6,
            bounds: None,
            max_weight: 1e6,
        }
    }

    #[test]
    fn a_bounded_update_keeps_every_weight_in_its_box_and_is_the_box_optimum() {
        // samples whose unbounded fit has negative weights
        let w = [1.0, 10.0, 1.0, 0.0, 0.0];
        let samples = [
            [1.0, 0.5, 0.2, 0.1, -0.3],
            [0.2, -0.8, 0.9, 0.2, 0.1],
            [-0.6, 0.3, -0.4, -0.1, 0.2],
            [0.5, 0.5, -0.9, 0.0, -0.2],
            [-0.3, -0.2, 0.6, 0.15, 0.0],
            [0.9, -0.1, 0.1, -0.2, 0.3],
            [0.1, 0.7, -0.2, 0.05, -0.1],
        ];
        let mut s = settings(7);
        s.features = Features::QuadNomix;
        s.gamma = 1.0;
        s.bounds = Some([0.0, 1e3]);
        let mut c = TdCritic::new(s.clone(), w, vec![1.0; 5]);
        for x in samples {
            c.push(x);
        }
        assert!(c.update());
        let th = c.theta().to_vec();
        assert!(th.iter().all(|v| (0.0..=1e3).contains(v)), "{th:?}");
        // the box optimum: no feasible move along a coordinate lowers J_c (projected gradient)
        let f = Features::QuadNomix;
        let prev = [1.0; 5];
        let jc = |t: &[f64]| -> f64 {
            let (mut p0, mut p1) = (vec![0.0; 5], vec![0.0; 5]);
            (1..samples.len())
                .map(|j| {
                    f.eval(&samples[j - 1], &mut p0);
                    f.eval(&samples[j], &mut p1);
                    let e = dot(t, &p0) - dot(&prev, &p1) - running_cost(&w, &samples[j - 1]);
                    0.5 * e * e
                })
                .sum()
        };
        let base = jc(&th);
        for i in 0..5 {
            for d in [1e-4, -1e-4] {
                let mut t = th.clone();
                t[i] = (t[i] + d).clamp(0.0, 1e3);
                assert!(
                    jc(&t) >= base - 1e-9,
                    "weight {i} moved by {d} lowers J_c: {th:?}"
                );
            }
        }
        // at least one bound is active (the unbounded fit leaves the box)
        let mut u = s.clone();
        u.bounds = None;
        u.ridge = 1e-9;
        let mut free = TdCritic::new(u, w, vec![1.0; 5]);
        for x in samples {
            free.push(x);
        }
        assert!(free.update());
        assert!(free.theta().iter().any(|v| *v < 0.0), "{:?}", free.theta());
        assert!(th.iter().any(|v| *v < 1e-6), "no bound active: {th:?}");
    }

    #[test]
    fn update_zeroes_the_td_residuals_when_it_can() {
        // with 3 samples (2 residuals) and 15 weights the residuals can be made ~0
        let w = [1.0, 10.0, 1.0, 0.0, 0.0];
        let mut c = TdCritic::new(settings(3), w, vec![0.5; 15]);
        let samples = [
            [1.0, 0.5, 0.2, 0.1, -0.3],
            [0.9, 0.45, 0.15, 0.1, -0.2],
            [0.8, 0.4, 0.1, 0.05, 0.0],
        ];
        for s in samples {
            c.push(s);
        }
        let prev = c.theta().to_vec();
        assert!(c.update());
        let f = Features::Quadratic;
        let (mut p0, mut p1) = (vec![0.0; 15], vec![0.0; 15]);
        let mut sq = 0.0;
        for j in 1..3 {
            f.eval(&samples[j - 1], &mut p0);
            f.eval(&samples[j], &mut p1);
            let e = dot(c.theta(), &p0) - 0.9 * dot(&prev, &p1) - running_cost(&w, &samples[j - 1]);
            assert!(e.abs() < 1e-4, "residual {e}");
            sq += e * e;
        }
        // the RMS over the two residuals
        let rms = (sq / 2.0).sqrt();
        assert!(rms > 0.0);
        assert!(
            (c.last_td_rms() - rms).abs() <= 1e-6 * rms,
            "{} vs {rms}",
            c.last_td_rms()
        );
    }

    /// M = 2 gives one TD residual: min (ϑ·φ₀ − y)² + λ‖ϑ − ϑ⁻‖² has the closed form
    /// ϑ = ϑ⁻ + φ₀ (y − ϑ⁻·φ₀)/(λ + ‖φ₀‖²), with y = ρ(χ₀) + γ ϑ⁻·φ₁; by hand for rcognita's
    /// diagonal features, with the counters and the RMS residual |ϑ·φ₀ − y| after each update.
    #[test]
    fn update_with_two_samples_by_hand() {
        let s = TdSettings {
            features: Features::QuadNomix,
            buffer: 2,
            gamma: 0.9,
            ridge: 0.5,
            bounds: None,
            max_weight: 1e6,
        };
        let w = [1.0, 10.0, 1.0, 0.0, 0.0];
        let mut c = TdCritic::new(s, w, vec![0.0; 5]);
        assert_eq!((c.updates(), c.rejected()), (0, 0));
        assert!(c.last_td_rms().is_nan());
        c.push([1.0, 0.0, 0.0, 0.0, 0.0]);
        c.push([0.5, 0.0, 0.0, 0.0, 0.0]);
        // φ₀ = (1, 0, 0, 0, 0), ϑ⁻ = 0: y = ρ(χ₀) = 1, ϑ₀ = 1/(0.5 + 1) = 2/3
        assert!(c.update());
        assert!((c.theta()[0] - 2.0 / 3.0).abs() < 1e-15, "{:?}", c.theta());
        assert!(c.theta()[1..].iter().all(|&t| t == 0.0), "{:?}", c.theta());
        assert!(
            (c.last_td_rms() - 1.0 / 3.0).abs() < 1e-15,
            "{}",
            c.last_td_rms()
        );
        assert_eq!((c.updates(), c.rejected()), (1, 0));
        // again, now ϑ⁻₀ = 2/3: y = 1 + 0.9·(2/3)·0.25 = 1.15, ϑ₀ = 2/3 + (1.15 − 2/3)/1.5
        assert!(c.update());
        let want = 2.0 / 3.0 + (1.15 - 2.0 / 3.0) / 1.5;
        assert!((c.theta()[0] - want).abs() < 1e-15, "{:?}", c.theta());
        assert!((c.last_td_rms() - (1.15 - want)).abs() < 1e-15);
        assert_eq!((c.updates(), c.rejected()), (2, 0));
        // a residual above 1: ρ(χ₀) = 30, λ = 3: ϑ₀ = 30/4 = 7.5, residual 7.5 − 30
        let s = TdSettings {
            ridge: 3.0,
            ..c.settings().clone()
        };
        let mut c = TdCritic::new(s, [30.0, 0.0, 0.0, 0.0, 0.0], vec![0.0; 5]);
        c.push([1.0, 0.0, 0.0, 0.0, 0.0]);
        c.push([0.5, 0.0, 0.0, 0.0, 0.0]);
        assert!(c.update());
        assert_eq!(c.theta()[0], 7.5);
        assert_eq!(c.last_td_rms(), 22.5);
    }

    /// `max_weight` is the largest accepted |ϑᵢ|: a weight exactly on it is kept (ϑ₀ = 1/(λ + 1)
    /// = 1/4 by the two-sample closed form above with λ = 3, exact in floating point: the
    /// Cholesky factor of 4 is 2); a sample that is not a number leaves nothing to factorise and
    /// the update is rejected, the weights kept.
    #[test]
    fn update_limits_and_rejections() {
        let s = TdSettings {
            features: Features::QuadNomix,
            buffer: 2,
            gamma: 0.9,
            ridge: 3.0,
            bounds: None,
            max_weight: 0.25,
        };
        let w = [1.0, 10.0, 1.0, 0.0, 0.0];
        let mut c = TdCritic::new(s.clone(), w, vec![0.0; 5]);
        c.push([1.0, 0.0, 0.0, 0.0, 0.0]);
        c.push([0.5, 0.0, 0.0, 0.0, 0.0]);
        assert!(c.update(), "{:?}", c.theta());
        assert_eq!(c.theta()[0], 0.25);
        let mut c = TdCritic::new(s, w, vec![0.125; 5]);
        c.push([f64::NAN, 0.0, 0.0, 0.0, 0.0]);
        c.push([0.5, 0.0, 0.0, 0.0, 0.0]);
        assert!(!c.update());
        assert_eq!((c.updates(), c.rejected()), (0, 1));
        assert_eq!(c.theta(), &[0.125; 5][..]);
    }

    #[test]
    fn buffer_keeps_the_last_m_samples() {
        let mut c = TdCritic::new(settings(2), [1.0; 5], vec![0.0; 15]);
        assert!(!c.update());
        for i in 0..5 {
            c.push([i as f64; 5]);
        }
        assert_eq!(c.buffer.len(), 2);
        assert_eq!(c.buffer[0][0], 3.0);
    }

    #[test]
    fn diverging_update_is_rejected() {
        let mut s = settings(3);
        s.max_weight = 1e-3;
        let mut c = TdCritic::new(s, [1.0, 10.0, 1.0, 0.0, 0.0], vec![0.0; 15]);
        for s in [
            [1.0, 0.5, 0.2, 0.1, -0.3],
            [0.9, 0.45, 0.15, 0.1, -0.2],
            [0.8, 0.4, 0.1, 0.05, 0.0],
        ] {
            c.push(s);
        }
        assert!(!c.update());
        assert_eq!(c.rejected(), 1);
        assert_eq!(c.updates(), 0);
        assert_eq!(c.theta(), &[0.0; 15][..]);
    }

    /// `count` samples χ with every component non-zero and no two alike (a deterministic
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

    /// A recording's transitions in the goal frame, by hand: χ = [state, logged command]; a
    /// sample without a whole command is left out and ends the transition before it, and the
    /// last sample is terminal.
    #[test]
    fn transitions_of_a_recording_by_hand() {
        let tr = crate::dataset::Trajectory {
            source: "by hand".into(),
            t: vec![0.0, 0.1, 0.2, 0.3],
            x: vec![2.0, 2.1, 2.2, 2.3],
            y: vec![1.0, 1.0, 1.0, 1.0],
            yaw: vec![0.0, 0.0, 0.0, 0.5],
            twist: None,
            cmd: Some(vec![
                [0.1, 0.2],
                [0.15, 0.25],
                // half a command is none
                [f64::NAN, 0.25],
                [0.3, 0.4],
            ]),
            heading_derived: false,
            twist_all_zero: false,
        };
        // the goal at (1, 1) facing +x: states shift by (−1, −1)
        let (trs, how) = transitions(&tr, [1.0, 1.0, 0.0]);
        assert_eq!(how, "logged command");
        let chis: Vec<[f64; CHI]> = vec![
            [1.0, 0.0, 0.0, 0.1, 0.2],
            [1.1, 0.0, 0.0, 0.15, 0.25],
            [1.3, 0.0, 0.5, 0.3, 0.4],
        ];
        assert_eq!(trs.len(), 3);
        let close =
            |a: &[f64; CHI], b: &[f64; CHI]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(&trs[0].chi, &chis[0]) && close(&trs[0].next.unwrap(), &chis[1]));
        assert!(close(&trs[1].chi, &chis[1]) && trs[1].next.is_none());
        assert!(close(&trs[2].chi, &chis[2]) && trs[2].next.is_none());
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
    let sq: f64 = phis
        .iter()
        .enumerate()
        .map(|(j, p)| {
            let next = next_phis[j]
                .as_ref()
                .map_or(0.0, |q| dot(theta.as_slice(), q));
            (dot(theta.as_slice(), p) - rho[j] - gamma * next).powi(2)
        })
        .sum();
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

/// The transitions of one logged trajectory, in the frame of `goal`: χⱼ = [state, action] with
/// the action from [`crate::dataset::actions_of`]; samples whose action is unknown are left out
/// (and end the transition before them). Returns the transitions and where the actions came from.
pub fn transitions(
    tr: &crate::dataset::Trajectory,
    goal: crate::model::Pose,
) -> (Vec<Transition>, &'static str) {
    let (acts, how) = crate::dataset::actions_of(tr);
    let chis: Vec<Option<[f64; CHI]>> = (0..tr.len())
        .map(|k| {
            let s = crate::model::to_goal_frame(tr.pose(k), goal);
            let u = acts[k];
            (u[0].is_finite() && u[1].is_finite()).then_some([s[0], s[1], s[2], u[0], u[1]])
        })
        .collect();
    let mut out = Vec::with_capacity(chis.len());
    for k in 0..chis.len() {
        if let Some(chi) = chis[k] {
            out.push(Transition {
                chi,
                next: chis.get(k + 1).copied().flatten(),
            });
        }
    }
    (out, how)
}
