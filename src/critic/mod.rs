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
//!
//! The offline fit on logged transitions is in `offline.rs` (re-exported here), the per-episode
//! diagnostics of the online critic in [`diagnostics`].

pub mod diagnostics;
mod offline;

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::cost::{running_cost, Features, CHI};

pub use diagnostics::{action_block_min_eig, EpisodeDiagnostics, QReturn, Score};
pub use offline::{fit_offline, OfflineFit, Transition};

/// Which action a buffered sample pairs with the state the controller saw.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum CriticPairing {
    /// χₖ = [xₖ, uₖ]: the action applied at the state, as the paper's Q̂(x, u) reads.
    #[default]
    Applied,
    /// χₖ = [xₖ, uₖ₋₁]: the action that led to the state (rcognita's buffer rows [yₖ, uₖ₋₁];
    /// u₋₁ = 0, the robot starting at rest).
    PreviousAction,
}

impl CriticPairing {
    /// Whether this is the default pairing (serde's `skip_serializing_if`).
    pub fn is_applied(&self) -> bool {
        *self == CriticPairing::Applied
    }
}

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
    last_weight_change: f64,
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
            last_weight_change: f64::NAN,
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

    /// ‖ϑ_new − ϑ_old‖₂ of the last accepted update (NaN before one).
    pub fn last_weight_change(&self) -> f64 {
        self.last_weight_change
    }

    /// Q̂(χ) = ϑ·φ(χ) at the current weights.
    pub fn value(&self, chi: &[f64; CHI]) -> f64 {
        diagnostics::value(self.settings.features, &self.theta, chi)
    }

    /// The smallest eigenvalue of the action block of Q̂ at the current weights
    /// ([`action_block_min_eig`]).
    pub fn action_eig_min(&self) -> f64 {
        action_block_min_eig(self.settings.features, &self.theta)
    }

    /// Scores a new sample χₖ before it is [`push`](Self::push)ed: the TD residual of the
    /// transition (χₖ₋₁, χₖ) from the newest sample in the buffer, which no update has fitted yet,
    /// ϑ·φ(χₖ₋₁) − γ ϑ·φ(χₖ) − ρ(χₖ₋₁) at the current weights; Q̂(χₖ) and ρ(χₖ). No allocation.
    pub fn score(&self, chi: &[f64; CHI]) -> Score {
        let q = self.value(chi);
        let heldout = self.buffer.back().map(|prev| {
            self.value(prev) - self.settings.gamma * q - running_cost(&self.weights, prev)
        });
        Score {
            heldout,
            q,
            rho: running_cost(&self.weights, chi),
        }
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
        self.last_weight_change = self
            .theta
            .iter()
            .zip(new.iter())
            .map(|(a, b)| (b - a) * (b - a))
            .sum::<f64>()
            .sqrt();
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

/// a · b over the shorter of the two.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests;
