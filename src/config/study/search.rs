//! The critic search's form (`[critic_search]` of experiments/claims.toml): the starts, seed and
//! runs of the selection episodes and the critic configurations tried, with its checks (its
//! episodes apart from the study's). Running and judging it is [`crate::study::search`]'s.

use serde::{Deserialize, Serialize};

use super::CriticSolve;
use crate::cost::Features;
use crate::critic::CriticPairing;
use crate::input::InputError;

/// The search as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriticSearch {
    /// The starts of the selection episodes (none of them a start of the study's).
    pub starts: Vec<Vec<f64>>,
    /// The base seed of the selection episodes (at least 10⁸ from the study's base seed, so
    /// that no selection episode shares a noise draw with a study episode).
    pub seed: u64,
    /// Seeded runs per start.
    pub runs: usize,
    /// The candidates, the primary setting's critic first.
    pub candidates: Vec<Candidate>,
}

/// One critic configuration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Candidate {
    /// Features.
    pub critic_features: Features,
    /// TD solve.
    pub critic_solve: CriticSolve,
    /// Buffer size M.
    pub critic_buffer: usize,
    /// Which action a sample pairs with its state (default `applied`; rcognita's
    /// `previous-action`).
    #[serde(default, skip_serializing_if = "CriticPairing::is_applied")]
    pub critic_pairing: CriticPairing,
}

impl Candidate {
    /// In words.
    pub fn label(&self) -> String {
        format!(
            "{} features, {}, M = {}{}",
            self.critic_features.len(),
            self.critic_solve.label(),
            self.critic_buffer,
            if self.critic_pairing.is_applied() {
                ""
            } else {
                ", rcognita's pairing (previous action)"
            }
        )
    }
}

/// The least distance of the selection's base seed from the study's.
pub const SEED_GAP: u64 = 100_000_000;

impl CriticSearch {
    /// Checks the search's own fields (the starts and seed against the study's: [`Self::check_apart`]).
    pub fn check(&self, origin: &str) -> Result<(), InputError> {
        let err = |f: &str, m: String| Err(InputError::field(origin, f, m));
        if self.starts.is_empty() || self.starts.len() > 100 {
            return err(
                "critic_search.starts",
                format!("must list 1 to 100 starts, got {}", self.starts.len()),
            );
        }
        for (k, s) in self.starts.iter().enumerate() {
            crate::problem::pose(origin, &format!("critic_search.starts[{k}]"), Some(s))?;
        }
        if !(1..=100).contains(&self.runs) {
            return err(
                "critic_search.runs",
                format!("must lie in 1 ..= 100, got {}", self.runs),
            );
        }
        if self.candidates.is_empty() || self.candidates.len() > 50 {
            return err(
                "critic_search.candidates",
                format!(
                    "must list 1 to 50 candidates, got {}",
                    self.candidates.len()
                ),
            );
        }
        for (i, c) in self.candidates.iter().enumerate() {
            let f = format!("critic_search.candidates[{i}]");
            if let CriticSolve::Ridge(l) = c.critic_solve {
                if !(l.is_finite() && l > 0.0) {
                    return err(&f, format!("a ridge must be > 0, got {l}"));
                }
            }
            if !(1..=10_000).contains(&c.critic_buffer) {
                return err(
                    &f,
                    format!(
                        "critic_buffer must lie in 1 ..= 10000, got {}",
                        c.critic_buffer
                    ),
                );
            }
            if self.candidates[..i].contains(c) {
                return err(&f, "repeats an earlier candidate".into());
            }
        }
        Ok(())
    }

    /// Refuses a selection episode that could be a study episode: a start of the study's
    /// (`starts`, compared as poses) or a base seed within [`SEED_GAP`] of the study's `seed`.
    pub fn check_apart(
        &self,
        origin: &str,
        starts: &[Vec<f64>],
        seed: u64,
    ) -> Result<(), InputError> {
        let key = |s: &[f64]| crate::config::pose_key([s[0], s[1], s[2]]);
        for (k, s) in self.starts.iter().enumerate() {
            if let Some(j) = starts.iter().position(|t| t.len() == 3 && key(t) == key(s)) {
                return Err(InputError::field(
                    origin,
                    format!("critic_search.starts[{k}]"),
                    format!(
                        "{s:?} is the study's start {j}: the critic is chosen on other starts than those it is tested on"
                    ),
                ));
            }
        }
        if self.seed.abs_diff(seed) < SEED_GAP {
            return Err(InputError::field(
                origin,
                "critic_search.seed",
                format!(
                    "{} lies within {SEED_GAP} of the study's base seed {seed}: the critic is chosen on other seeds than those it is tested on",
                    self.seed
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_episodes_must_be_apart_from_the_study_s() {
        let x = CriticSearch {
            starts: vec![vec![1.0, 1.0, 0.0]],
            seed: 200_000_000,
            runs: 2,
            candidates: vec![Candidate {
                critic_features: Features::Quadratic,
                critic_solve: CriticSolve::Ridge(100.0),
                critic_buffer: 10,
                critic_pairing: CriticPairing::PreviousAction,
            }],
        };
        x.check("c.toml").unwrap();
        let tau = std::f64::consts::TAU;
        let e = x
            .check_apart("c.toml", &[vec![1.0, 1.0, tau]], 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("critic_search.starts[0]"), "{e}");
        let e = x
            .check_apart("c.toml", &[vec![2.0, 1.0, 0.0]], 150_000_000)
            .unwrap_err()
            .to_string();
        assert!(e.contains("critic_search.seed"), "{e}");
        x.check_apart("c.toml", &[vec![2.0, 1.0, 0.0]], 42).unwrap();
        let mut twice = x.clone();
        twice.candidates.push(twice.candidates[0]);
        let e = twice.check("c.toml").unwrap_err().to_string();
        assert!(e.contains("candidates[1]"), "{e}");
    }
}
