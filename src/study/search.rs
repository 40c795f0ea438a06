//! The critic search of the primary analysis (`[critic_search]` of experiments/claims.toml):
//! critic configurations (features, TD solve, buffer) tried at the primary setting's two
//! horizons on episodes of their own (other starts, other seeds), each judged by how well its
//! critic tracks the closed loop's return there, never by the claims. The best is fixed before
//! the primary tests run; the primary tests are then made again under it ("the claims under a
//! critic that learns"). Closed-loop stability is reported beside each candidate, since a
//! critic can track the return of a loop that drives away.

use serde::{Deserialize, Serialize};

use super::{CriticSolve, Setting};
use crate::actor::Controller;
use crate::claims::{Cell, CRITIC_CORR_MIN};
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
    /// The setting `s` with this critic.
    pub fn apply(&self, s: &Setting) -> Setting {
        Setting {
            critic_features: self.critic_features,
            critic_solve: self.critic_solve,
            critic_buffer: self.critic_buffer,
            critic_pairing: self.critic_pairing,
            ..*s
        }
    }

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

/// One candidate as scored on the selection episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scored {
    /// The candidate.
    pub candidate: Candidate,
    /// The ids of its two selection settings (short, long).
    pub settings: [String; 2],
    /// Its score: the mean over its RQL and SQL episodes at both horizons of the correlation
    /// of Q̂ with the Monte-Carlo return (an episode without one counts 0).
    #[serde(with = "crate::nonfinite")]
    pub score: f64,
    /// The same mean per controller (RQL, SQL).
    pub corr: [f64; 2],
    /// Episodes of RQL and SQL that stabilised (hold time included), out of their episodes,
    /// at the long horizon.
    pub stabilised_long: [[usize; 2]; 2],
    /// Median final distance to the goal of RQL and SQL at the long horizon [m].
    pub final_distance_long: [f64; 2],
    /// Share of the selection episodes' solves the harness verified.
    #[serde(with = "crate::nonfinite")]
    pub verified_share: f64,
}

/// The search's outcome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// The rule, in words.
    pub rule: String,
    /// Every candidate, in the order written.
    pub scored: Vec<Scored>,
    /// The chosen one (index into `scored`).
    pub best: usize,
    /// Whether its score reaches [`CRITIC_CORR_MIN`] (a critic that learns).
    pub learns: bool,
}

/// The rule of the search.
pub const RULE: &str = "the candidate of highest mean correlation of Q̂ with the closed loop's Monte-Carlo return over its RQL and SQL episodes at both primary horizons (an episode without a correlation counts 0; ties: the earlier), among those whose selection solves the harness verified at the study's threshold; judged on the search's own starts and seeds, before and apart from the primary tests";

/// Scores a candidate from its two selection cells (short, long) and verified share.
pub fn score(c: Candidate, settings: [String; 2], cells: [&Cell; 2], verified: f64) -> Scored {
    let mut corr = [0.0; 2];
    let (mut all, mut n) = (0.0, 0usize);
    for (k, ctl) in [Controller::Rql, Controller::Sql].into_iter().enumerate() {
        let v: Vec<f64> = cells
            .iter()
            .filter_map(|c| c.episodes.get(&ctl))
            .flat_map(|m| m.values())
            .map(|e| {
                if e.critic_corr.is_finite() {
                    e.critic_corr
                } else {
                    0.0
                }
            })
            .collect();
        corr[k] = if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        };
        all += v.iter().sum::<f64>();
        n += v.len();
    }
    let mut stabilised_long = [[0; 2]; 2];
    let mut final_distance_long = [f64::NAN; 2];
    for (k, ctl) in [Controller::Rql, Controller::Sql].into_iter().enumerate() {
        if let Some(m) = cells[1].episodes.get(&ctl) {
            stabilised_long[k] = [m.values().filter(|e| e.stabilised == 1.0).count(), m.len()];
            let d: Vec<f64> = m.values().map(|e| e.final_distance).collect();
            final_distance_long[k] = crate::stats::median(&d);
        }
    }
    Scored {
        candidate: c,
        settings,
        score: if n == 0 { f64::NAN } else { all / n as f64 },
        corr,
        stabilised_long,
        final_distance_long,
        verified_share: verified,
    }
}

/// The selection from the scored candidates: [`RULE`] with `min_verified` the study's threshold
/// (None when no candidate is reliable).
pub fn select(scored: Vec<Scored>, min_verified: f64) -> Option<Selection> {
    let mut best: Option<usize> = None;
    for (i, s) in scored.iter().enumerate() {
        if !(s.verified_share >= min_verified && s.score.is_finite()) {
            continue;
        }
        if best.is_none_or(|b| s.score > scored[b].score) {
            best = Some(i);
        }
    }
    let best = best?;
    Some(Selection {
        rule: RULE.into(),
        learns: scored[best].score >= CRITIC_CORR_MIN,
        scored,
        best,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::claims::Metrics;

    fn cell(corr: &[(Controller, f64, f64)]) -> Cell {
        let mut c = Cell::default();
        for (i, &(ctl, r, d)) in corr.iter().enumerate() {
            let m = Metrics {
                cost: 1.0,
                effort: 1.0,
                stabilisation_time_s: 20.0,
                stabilised: if d < 0.05 { 1.0 } else { 0.0 },
                final_distance: d,
                final_heading: 0.0,
                hold_distance: d,
                critic_corr: r,
                critic_trend: f64::NAN,
            };
            c.episodes.entry(ctl).or_default().insert((0, i as u64), m);
        }
        c
    }

    #[test]
    fn the_best_tracker_is_chosen_among_the_reliable_and_a_missing_correlation_counts_zero() {
        let a = Candidate {
            critic_features: Features::Quadratic,
            critic_solve: CriticSolve::Ridge(100.0),
            critic_buffer: 10,
            critic_pairing: CriticPairing::Applied,
        };
        let b = Candidate {
            critic_buffer: 50,
            ..a
        };
        let c = Candidate {
            critic_buffer: 200,
            ..a
        };
        let ids = || ["s".to_string(), "l".to_string()];
        let low = cell(&[
            (Controller::Rql, 0.1, 1.0),
            (Controller::Sql, f64::NAN, 1.0),
        ]);
        let high = cell(&[(Controller::Rql, 0.9, 0.01), (Controller::Sql, 0.7, 0.3)]);
        let sa = score(a, ids(), [&low, &low], 1.0);
        assert!((sa.score - 0.05).abs() < 1e-12, "{}", sa.score);
        let sb = score(b, ids(), [&high, &high], 1.0);
        assert!((sb.score - 0.8).abs() < 1e-12);
        assert_eq!(sb.stabilised_long, [[1, 1], [0, 1]]);
        // the best tracker of all, but its solves are not verified: not chosen
        let sc = score(c, ids(), [&high, &high], 0.5);
        let s = select(vec![sa, sb, sc], 0.99).unwrap();
        assert_eq!(s.best, 1);
        assert!(s.learns);
        assert!(select(Vec::new(), 0.99).is_none());
    }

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
