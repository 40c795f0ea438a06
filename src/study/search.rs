//! The critic search of the primary analysis (`[critic_search]` of experiments/claims.toml):
//! critic configurations (features, TD solve, buffer) tried at the primary setting's two
//! horizons on episodes of their own (other starts, other seeds), each judged by how well its
//! critic tracks the closed loop's return there, never by the claims. The best is fixed before
//! the primary tests run; the primary tests are then made again under it ("the claims under a
//! critic that learns"). Closed-loop stability is reported beside each candidate, since a
//! critic can track the return of a loop that drives away. Here are a candidate's settings, its
//! score and the selection; the search's form is [`crate::config::study::search`], its outcome
//! [`crate::results::study::Selection`].

use crate::actor::Controller;
use crate::claims::{Cell, CRITIC_CORR_MIN};
use crate::config::study::search::Candidate;
use crate::results::study::{Scored, Selection, Setting};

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
    use crate::config::study::CriticSolve;
    use crate::cost::Features;
    use crate::critic::CriticPairing;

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
}
