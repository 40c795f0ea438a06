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
mod evaluate;
mod hypothesis;
mod markdown;
mod statistic;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_estimands;
mod types;

// the statistics, for evaluate.rs and the tests (`use super::*`)
use statistic::*;

pub use evaluate::{
    bootstrap_for_family, degenerate_reason, evaluate, CRITIC_CORR_MIN, CURVE_TOLERANCES_M,
    MAX_BOOTSTRAP,
};
pub use hypothesis::{Hypothesis, Scope, Verdict};
pub use markdown::{fmt_num, markdown, row_line, ROW_HEADER};
pub use types::*;
