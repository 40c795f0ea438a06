//! The hypotheses, one per claim of the paper's results section, and their verdicts.

use serde::{Deserialize, Serialize};

use crate::stats::Interval;

/// The hypotheses, one per claim of the paper's results section.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Hypothesis {
    /// RQL's accumulated cost is below MPC's.
    RqlBelowMpc,
    /// SQL's accumulated cost is below MPC's.
    SqlBelowMpc,
    /// SQL's accumulated cost is below RQL's.
    SqlBelowRql,
    /// SQL has the lowest control effort.
    SqlLeastEffort,
    /// SQL stabilises soonest (censored times).
    SqlFastestStabilisation,
    /// SQL ends nearest the goal, at the long horizon.
    SqlSmallestFinalError,
    /// RQL's relative advantage over MPC is larger at the short horizon.
    RqlAdvantageLargerShort,
    /// SQL's relative advantage over MPC is larger at the short horizon.
    SqlAdvantageLargerShort,
    /// MPC's cost is lower at the long horizon.
    MpcBetterLong,
    /// RQL's cost is lower at the long horizon.
    RqlBetterLong,
    /// SQL's cost is lower at the long horizon.
    SqlBetterLong,
}

/// Whether a hypothesis is tested within a cell, within the long-horizon cells only, or on a
/// pair of cells that differ only in the horizon.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// Every cell.
    Cell,
    /// The cells at the longest horizon.
    LongCell,
    /// A (short, long) pair.
    Pair,
}

impl Hypothesis {
    /// Every hypothesis, in table order.
    pub const ALL: [Hypothesis; 11] = [
        Hypothesis::RqlBelowMpc,
        Hypothesis::SqlBelowMpc,
        Hypothesis::SqlBelowRql,
        Hypothesis::SqlLeastEffort,
        Hypothesis::SqlFastestStabilisation,
        Hypothesis::SqlSmallestFinalError,
        Hypothesis::RqlAdvantageLargerShort,
        Hypothesis::SqlAdvantageLargerShort,
        Hypothesis::MpcBetterLong,
        Hypothesis::RqlBetterLong,
        Hypothesis::SqlBetterLong,
    ];

    /// Its id (the serde name).
    pub fn id(self) -> &'static str {
        match self {
            Hypothesis::RqlBelowMpc => "rql-below-mpc",
            Hypothesis::SqlBelowMpc => "sql-below-mpc",
            Hypothesis::SqlBelowRql => "sql-below-rql",
            Hypothesis::SqlLeastEffort => "sql-least-effort",
            Hypothesis::SqlFastestStabilisation => "sql-fastest-stabilisation",
            Hypothesis::SqlSmallestFinalError => "sql-smallest-final-error",
            Hypothesis::RqlAdvantageLargerShort => "rql-advantage-larger-short",
            Hypothesis::SqlAdvantageLargerShort => "sql-advantage-larger-short",
            Hypothesis::MpcBetterLong => "mpc-better-long",
            Hypothesis::RqlBetterLong => "rql-better-long",
            Hypothesis::SqlBetterLong => "sql-better-long",
        }
    }

    /// The claim, and the statistic that must be below 0.
    pub fn statement(self) -> (&'static str, &'static str) {
        match self {
            Hypothesis::RqlBelowMpc => {
                ("RQL beats MPC in accumulated cost", "cost(RQL) − cost(MPC)")
            }
            Hypothesis::SqlBelowMpc => {
                ("SQL beats MPC in accumulated cost", "cost(SQL) − cost(MPC)")
            }
            Hypothesis::SqlBelowRql => (
                "SQL performs best: below RQL in accumulated cost",
                "cost(SQL) − cost(RQL)",
            ),
            Hypothesis::SqlLeastEffort => (
                "SQL has the lowest control (energy) effort, at equal outcome",
                "max over X ∈ {MPC, RQL} of the mean of effort(SQL) − effort(X) over the matched pairs in which both stabilise (effort = Σ(v² + ω²)·δ; the unconditional difference is shown, not tested)",
            ),
            Hypothesis::SqlFastestStabilisation => (
                "SQL stabilises soonest (stabilised: within 0.05 m and 0.1 rad for the last 2 s or more; others censored at the episode length; not testable when nothing stabilises)",
                "max over X of time(SQL) − time(X), restricted mean times",
            ),
            Hypothesis::SqlSmallestFinalError => (
                "SQL is the most accurate at the long horizon, in position and heading",
                "both parts: max over X of final distance(SQL) − final distance(X), and of |final heading|(SQL) − |final heading|(X)",
            ),
            Hypothesis::RqlAdvantageLargerShort => (
                "RQL beats MPC at the short horizon, by more (relatively) than at the long one",
                "both parts: rel(RQL, short) − rel(RQL, long), rel = (cost(RQL) − cost(MPC)) / cost(MPC), and cost(RQL, short) − cost(MPC, short)",
            ),
            Hypothesis::SqlAdvantageLargerShort => (
                "SQL beats MPC at the short horizon, by more (relatively) than at the long one",
                "both parts: rel(SQL, short) − rel(SQL, long), and cost(SQL, short) − cost(MPC, short)",
            ),
            Hypothesis::MpcBetterLong => (
                "MPC does better at the longer horizon",
                "cost(MPC, long) − cost(MPC, short)",
            ),
            Hypothesis::RqlBetterLong => (
                "RQL does better at the longer horizon",
                "cost(RQL, long) − cost(RQL, short)",
            ),
            Hypothesis::SqlBetterLong => (
                "SQL does better at the longer horizon",
                "cost(SQL, long) − cost(SQL, short)",
            ),
        }
    }

    /// The critics whose quality stands beside its verdict: 0 RQL's, 1 SQL's (none for MPC's
    /// own claim).
    pub fn critics(self) -> &'static [usize] {
        match self {
            Hypothesis::MpcBetterLong => &[],
            Hypothesis::RqlBelowMpc
            | Hypothesis::RqlAdvantageLargerShort
            | Hypothesis::RqlBetterLong => &[0],
            Hypothesis::SqlBelowRql => &[0, 1],
            _ => &[1],
        }
    }

    /// Where it is tested.
    pub fn scope(self) -> Scope {
        match self {
            Hypothesis::SqlSmallestFinalError => Scope::LongCell,
            Hypothesis::RqlAdvantageLargerShort
            | Hypothesis::SqlAdvantageLargerShort
            | Hypothesis::MpcBetterLong
            | Hypothesis::RqlBetterLong
            | Hypothesis::SqlBetterLong => Scope::Pair,
            _ => Scope::Cell,
        }
    }
}

/// A verdict at level α.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// The interval lies below 0.
    Holds,
    /// The interval lies above 0.
    Fails,
    /// The interval contains 0 (or, corrected, the null was not rejected).
    Undecided,
    /// The test could not be made: no data for its statistic (no pair in which both
    /// controllers stabilise, for the effort), or no episode stabilised at all (stabilisation
    /// time). In no family's correction.
    NotTestable,
}

impl Verdict {
    /// The verdict of an interval.
    pub fn of(i: &Interval) -> Self {
        if i.hi < 0.0 {
            Verdict::Holds
        } else if i.lo > 0.0 {
            Verdict::Fails
        } else {
            Verdict::Undecided
        }
    }

    /// The word of tables.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::Fails => "fails",
            Verdict::Undecided => "undecided",
            Verdict::NotTestable => "not testable",
        }
    }
}
