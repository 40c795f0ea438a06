//! Two sets of claims side by side: the same hypothesis on the same cell under two settings
//! (a baseline and this run, e.g. the default and the calibrated plant), and whether the
//! corrected verdict changes.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use super::{fmt_num, ClaimRow, Claims, Hypothesis, Verdict};
use crate::stats::Interval;

/// One side of a pair: the interval and the Holm-corrected verdict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Side {
    /// Estimate, interval, p-value.
    pub interval: Interval,
    /// Holm-corrected verdict.
    pub corrected: Verdict,
}

/// One hypothesis on one cell, in both.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VerdictPair {
    /// The hypothesis.
    pub hypothesis: Hypothesis,
    /// The cell (a pair: the short cell's label, then the long one's).
    pub cell: String,
    /// Horizons [s].
    pub horizons_s: Vec<f64>,
    /// In the baseline (None: not tested there).
    pub baseline: Option<Side>,
    /// In this run (None: not tested here).
    pub this: Option<Side>,
    /// Whether both test it and the corrected verdicts differ.
    pub changed: bool,
}

/// The comparison a run's report holds (`baseline` in its experiment).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The baseline's experiment name.
    pub baseline: String,
    /// Where its report is.
    pub report: String,
    /// What differs, in words (the experiment settings that are not equal).
    pub differs: Vec<String>,
    /// Every hypothesis × cell of either.
    pub rows: Vec<VerdictPair>,
    /// Pairs tested in both.
    pub compared: usize,
    /// Of those, pairs whose corrected verdict changes.
    pub changed: usize,
}

fn key(r: &ClaimRow) -> (Hypothesis, String, Vec<u64>) {
    (
        r.hypothesis,
        r.cell.clone(),
        r.horizons_s.iter().map(|h| h.to_bits()).collect(),
    )
}

fn side(r: &ClaimRow) -> Side {
    Side {
        interval: r.interval,
        corrected: r.corrected,
    }
}

/// The pairs of `baseline` and `this`, in `this`'s order, then the baseline's own (a run
/// without claims has no rows).
pub fn pairs(baseline: Option<&Claims>, this: Option<&Claims>) -> Vec<VerdictPair> {
    let none: &[ClaimRow] = &[];
    let (brows, trows) = (
        baseline.map_or(none, |c| &c.rows[..]),
        this.map_or(none, |c| &c.rows[..]),
    );
    let mut out: Vec<VerdictPair> = trows
        .iter()
        .map(|r| {
            let b = brows.iter().find(|b| key(b) == key(r)).map(side);
            let changed = b.as_ref().is_some_and(|b| b.corrected != r.corrected);
            VerdictPair {
                hypothesis: r.hypothesis,
                cell: r.cell.clone(),
                horizons_s: r.horizons_s.clone(),
                baseline: b,
                this: Some(side(r)),
                changed,
            }
        })
        .collect();
    for b in brows {
        if !trows.iter().any(|r| key(r) == key(b)) {
            out.push(VerdictPair {
                hypothesis: b.hypothesis,
                cell: b.cell.clone(),
                horizons_s: b.horizons_s.clone(),
                baseline: Some(side(b)),
                this: None,
                changed: false,
            });
        }
    }
    out
}

/// The comparison of `this` with the baseline `name`'s claims at `report`; `differs` names the
/// settings in which the two experiments differ.
pub fn compare(
    name: &str,
    report: &str,
    differs: Vec<String>,
    baseline: Option<&Claims>,
    this: Option<&Claims>,
) -> Comparison {
    let rows = pairs(baseline, this);
    Comparison {
        baseline: name.to_string(),
        report: report.to_string(),
        differs,
        compared: rows
            .iter()
            .filter(|r| r.baseline.is_some() && r.this.is_some())
            .count(),
        changed: rows.iter().filter(|r| r.changed).count(),
        rows,
    }
}

fn cell(s: &Option<Side>) -> String {
    match s {
        None => "not tested".into(),
        Some(s) => format!(
            "{} [{}, {}] {}",
            fmt_num(s.interval.estimate),
            fmt_num(s.interval.lo),
            fmt_num(s.interval.hi),
            s.corrected.word()
        ),
    }
}

/// The comparison as Markdown: what differs, the count of changed verdicts, the verdicts per
/// hypothesis, and every pair.
/// `label` renders a cell's label for Markdown.
pub fn markdown(c: &Comparison, label: &dyn Fn(&str) -> String) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Against the baseline {} ({}), which differs in: {}. Of {} hypotheses × cells tested in both, **{} change their Holm-corrected verdict**.\n",
        crate::escape::markdown(&c.baseline),
        label(&crate::escape::markdown(&c.report)),
        if c.differs.is_empty() {
            "nothing".to_string()
        } else {
            c.differs.join(", ")
        },
        c.compared,
        c.changed
    );
    // per hypothesis: the corrected verdicts of the pairs tested in both
    s.push_str(
        "| hypothesis | tested in both | baseline: holds / fails / undecided | this run: holds / fails / undecided | changed |\n|---|---|---|---|---|\n",
    );
    let mut hyps: Vec<Hypothesis> = c.rows.iter().map(|r| r.hypothesis).collect();
    hyps.sort();
    hyps.dedup();
    let count = |v: &[Verdict]| {
        [Verdict::Holds, Verdict::Fails, Verdict::Undecided]
            .map(|w| v.iter().filter(|x| **x == w).count())
    };
    for h in hyps {
        let both: Vec<&VerdictPair> = c
            .rows
            .iter()
            .filter(|r| r.hypothesis == h && r.baseline.is_some() && r.this.is_some())
            .collect();
        let verdicts = |f: &dyn Fn(&VerdictPair) -> Verdict| {
            count(&both.iter().map(|r| f(r)).collect::<Vec<_>>())
        };
        let b = verdicts(&|r| {
            r.baseline
                .as_ref()
                .map_or(Verdict::Undecided, |s| s.corrected)
        });
        let t = verdicts(&|r| r.this.as_ref().map_or(Verdict::Undecided, |s| s.corrected));
        let _ = writeln!(
            s,
            "| `{}` | {} | {} / {} / {} | {} / {} / {} | {} |",
            h.id(),
            both.len(),
            b[0],
            b[1],
            b[2],
            t[0],
            t[1],
            t[2],
            both.iter().filter(|r| r.changed).count()
        );
    }
    s.push_str(
        "\n| hypothesis | cell | horizons | baseline: estimate [95 % CI] verdict | this run | changed |\n|---|---|---|---|---|---|\n",
    );
    for r in &c.rows {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} |",
            r.hypothesis.id(),
            label(&r.cell),
            r.horizons_s
                .iter()
                .map(|h| format!("{h} s"))
                .collect::<Vec<_>>()
                .join(" vs "),
            cell(&r.baseline),
            cell(&r.this),
            if r.changed { "**yes**" } else { "" }
        );
    }
    s
}
