//! The claims as Markdown tables.

use std::fmt::Write as _;

use super::{ClaimRow, Claims, Hypothesis, CRITIC_CORR_MIN, CURVE_TOLERANCES_M};

/// A number of a claims table: three decimals, or three significant digits in exponent form
/// when it is large or small; "–" when not finite.
pub fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        "–".into()
    } else if x != 0.0 && (x.abs() >= 1e5 || x.abs() < 1e-3) {
        format!("{x:.2e}")
    } else {
        format!("{x:.3}")
    }
}

/// A p-value with its Monte-Carlo error: "2.0e-4 ± 1.4e-4".
fn fmt_p_mc(p: f64, e: f64) -> String {
    if p.is_finite() && e.is_finite() && e > 0.0 {
        format!("{} ± {}", fmt_p(p), fmt_p(e))
    } else {
        fmt_p(p)
    }
}

fn fmt_p(p: f64) -> String {
    if !p.is_finite() {
        "–".into()
    } else if p < 1e-3 {
        format!("{p:.1e}")
    } else {
        format!("{p:.3}")
    }
}

fn horizons(h: &[f64]) -> String {
    h.iter()
        .map(|x| format!("{x} s"))
        .collect::<Vec<_>>()
        .join(" vs ")
}

/// The claims as Markdown: the families (raw and corrected counts), every test, and the
/// per-start estimates of the cost claims of the cells `per_start_of` names (all when None).
/// `label` renders a cell's label for Markdown (escaping is the caller's).
pub fn markdown(
    c: &Claims,
    per_start_of: Option<&[String]>,
    label: &dyn Fn(&str) -> String,
) -> String {
    let mut s = String::new();
    families_table(&mut s, c);
    rows_section(&mut s, c, label);
    agreement_table(&mut s, c, label);
    curve_table(&mut s, c, label);
    per_start_table(&mut s, c, per_start_of, label);
    s
}

/// The introduction, the families table (raw and corrected counts) and the note on a family
/// too large for the resamples.
fn families_table(s: &mut String, c: &Claims) {
    let o = &c.options;
    let _ = writeln!(
        s,
        "Each claim of the paper's results section is a hypothesis: a statistic of matched episodes (same start, same noise seed) that the claim says is below 0. Intervals are {:.0} % two-level percentile bootstrap intervals ({} resamples, seed {}): the starts are resampled with replacement, then the seeds within each start, so they generalise over starts drawn like these {} starts, not over noise seeds alone. A verdict *holds* when the interval lies below 0, *fails* when above 0, *undecided* otherwise; a claim of two parts (an intersection–union test) holds only when both hold, and the table's note says which part did not. A test with no data for its statistic (no matched pair in which both stabilise, for the effort; no stabilised episode at all, for the stabilisation time) is *not testable* and in no family. Family: {}; Holm's step-down at α = {} within each family keeps a verdict only where the bootstrap p-value survives (otherwise it becomes undecided). The p-values carry their Monte-Carlo error (±); the resamples are at least 20·m/α for the largest family of m tests, and more while a p-value lies within three such errors of the threshold that decides it.\n",
        100.0 * (1.0 - o.alpha),
        c.bootstrap_used.max(o.bootstrap),
        o.seed,
        c.starts,
        c.family_definition,
        o.alpha
    );
    let _ = writeln!(
        s,
        "| hypothesis | claim | statistic (< 0 when it holds) | tests | not testable | raw: holds / fails / undecided | Holm: holds / fails / undecided |\n|---|---|---|---|---|---|---|"
    );
    for f in &c.families {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} / {} / {} | {} / {} / {} |",
            f.hypothesis.id(),
            f.claim,
            f.statistic,
            f.tests,
            f.not_testable,
            f.raw[0],
            f.raw[1],
            f.raw[2],
            f.corrected[0],
            f.corrected[1],
            f.corrected[2]
        );
    }
    // the bootstrap's p-values are at least 2/(B + 1): a family of more tests than
    // α(B + 1)/2 cannot reject even its smallest
    let floor = 2.0 / (c.bootstrap_used.max(o.bootstrap) as f64 + 1.0);
    if let Some(f) = c
        .families
        .iter()
        .find(|f| f.tests > 0 && o.alpha / (f.tests as f64) < floor)
    {
        let _ = writeln!(
            s,
            "\n**Note:** with {} resamples no bootstrap p-value is below {floor:.1e}, so a family of more than {:.0} tests (`{}` has {}) cannot pass Holm's first step; raise `bootstrap`.",
            o.bootstrap,
            (o.alpha / floor).floor(),
            f.hypothesis.id(),
            f.tests
        );
    }
}

/// The table of every test, the cells not tested, and the notes on the critics' quality.
fn rows_section(s: &mut String, c: &Claims, label: &dyn Fn(&str) -> String) {
    let _ = writeln!(s, "\n{ROW_HEADER}");
    for r in &c.rows {
        let _ = writeln!(s, "{}", row_line(r, label));
    }
    for e in &c.excluded {
        let _ = writeln!(
            s,
            "\nNot tested: {} at {} s: {}",
            label(&e.cell),
            e.horizon_s,
            e.reason
        );
    }
    // how many cells (settings and horizons) have a critic that tracks the return, per RL
    // controller: a cell's RQL claims carry RQL's correlation, `sql-below-mpc` SQL's
    for (name, h) in [
        ("RQL", Hypothesis::RqlBelowMpc),
        ("SQL", Hypothesis::SqlBelowMpc),
    ] {
        let of: Vec<bool> = c
            .rows
            .iter()
            .filter(|r| r.hypothesis == h)
            .filter_map(|r| r.critic_learning)
            .collect();
        if !of.is_empty() {
            let _ = writeln!(
                s,
                "\n{name}'s critic tracks the return (correlation ≥ {CRITIC_CORR_MIN}) in {} of {} tested cells.",
                of.iter().filter(|x| **x).count(),
                of.len()
            );
        }
    }
    if c.rows.iter().any(|r| r.critic_learning == Some(false)) {
        let _ = writeln!(
            s,
            "\n\"critic not learning\": the critic's Q̂ correlates with the closed loop's Monte-Carlo return below {CRITIC_CORR_MIN} (mean over the RL controller's episodes): the verdict is about a critic that does not track the return."
        );
    }
}

/// A run's other backends against its primary backend, test for test.
fn agreement_table(s: &mut String, c: &Claims, label: &dyn Fn(&str) -> String) {
    if c.agreement.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n**The other backends** (the same tests made apart on each, corrected within its own tests and in no family), against the primary backend's corrected verdicts:\n\n| backend | tests | agree | disagree | where they disagree (primary → this backend) |\n|---|---|---|---|---|"
    );
    let mut backends: Vec<&str> = c.agreement.iter().map(|a| a.backend.as_str()).collect();
    backends.dedup();
    for b in backends {
        let rows: Vec<_> = c.agreement.iter().filter(|a| a.backend == b).collect();
        let agree = rows.iter().filter(|a| a.agrees).count();
        let differ: Vec<String> = rows
            .iter()
            .filter(|a| !a.agrees)
            .map(|a| {
                format!(
                    "`{}` {} {}: {} → {}",
                    a.hypothesis.id(),
                    label(&a.cell),
                    horizons(&a.horizons_s),
                    a.primary.word(),
                    a.other.word()
                )
            })
            .collect();
        let _ = writeln!(
            s,
            "| {b} | {} | {agree} | {} | {} |",
            rows.len(),
            rows.len() - agree,
            if differ.is_empty() {
                "–".into()
            } else {
                differ.join("; ")
            }
        );
    }
}

/// One row of a claims table: hypothesis, setting, horizon, estimate [CI], p ± its Monte-Carlo
/// error, verdict, Holm, starts, episodes, the critic's quality, and a note (stabilised shares,
/// the parts of a two-part test, a p-value at its threshold).
pub fn row_line(r: &ClaimRow, label: &dyn Fn(&str) -> String) -> String {
    let i = &r.interval;
    let mut note = r.stabilised_share.map_or_else(String::new, |sh| {
        format!(
            "stabilised: MPC {:.0} % [{:.0}, {:.0}], RQL {:.0} % [{:.0}, {:.0}], SQL {:.0} % [{:.0}, {:.0}]",
            100.0 * sh[0].estimate, 100.0 * sh[0].lo, 100.0 * sh[0].hi,
            100.0 * sh[1].estimate, 100.0 * sh[1].lo, 100.0 * sh[1].hi,
            100.0 * sh[2].estimate, 100.0 * sh[2].lo, 100.0 * sh[2].hi
        )
    });
    let mut add = |t: &str| {
        if !note.is_empty() {
            note.push_str("; ");
        }
        note.push_str(t);
    };
    for p in &r.parts {
        add(&format!(
            "{}: {} [{}, {}] {}",
            p.name,
            fmt_num(p.interval.estimate),
            fmt_num(p.interval.lo),
            fmt_num(p.interval.hi),
            if !p.interval.estimate.is_finite() {
                "not testable"
            } else if p.in_verdict {
                p.verdict.word()
            } else {
                "not tested"
            }
        ));
    }
    if r.near_threshold {
        add("p within 3 Monte-Carlo errors of its threshold at the most resamples");
    }
    let mut critic = match (r.critic_q_return_corr, r.critic_learning) {
        (Some(c), Some(false)) => format!("{c:.2}, critic not learning"),
        (Some(c), _) => format!("{c:.2}"),
        _ => "–".into(),
    };
    if let Some(t) = r.critic_td_trend {
        critic.push_str(&format!("; TD trend {t:.2}"));
    }
    if let Some(sh) = r.critic_stabilised {
        critic.push_str(&format!("; stabilised {:.0} %", 100.0 * sh));
    }
    format!(
        "| `{}` | {} | {} | {} [{}, {}] | {} | {} | {} | {} | {} | {} | {} |",
        r.hypothesis.id(),
        label(&r.cell),
        horizons(&r.horizons_s),
        fmt_num(i.estimate),
        fmt_num(i.lo),
        fmt_num(i.hi),
        fmt_p_mc(i.p, i.p_mc_error),
        r.verdict.word(),
        r.corrected.word(),
        i.clusters,
        i.units,
        critic,
        note
    )
}

/// The header of [`row_line`]'s table.
pub const ROW_HEADER: &str = "| hypothesis | setting | horizon | estimate [95 % CI] | p | verdict | Holm | starts | episodes | critic: corr(Q̂, return); held-out TD trend; the learner's stabilised share | note |\n|---|---|---|---|---|---|---|---|---|---|---|";

/// The stabilised share against the position tolerance (heading 0.1 rad, hold time fixed).
fn curve_table(s: &mut String, c: &Claims, label: &dyn Fn(&str) -> String) {
    if c.tolerance_curve.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n**Stabilised share against the tolerance** (within d of the goal and 0.1 rad for the last {} s of the episode, by d):\n",
        crate::episode::HOLD_S
    );
    let _ = write!(s, "| setting | horizon | controller | episodes |");
    for t in CURVE_TOLERANCES_M {
        let _ = write!(s, " {t:.2} m |");
    }
    let _ = writeln!(
        s,
        "\n|---|---|---|---|{}",
        "---|".repeat(CURVE_TOLERANCES_M.len())
    );
    for r in &c.tolerance_curve {
        let _ = write!(
            s,
            "| {} | {} s | {} | {} |",
            label(&r.cell),
            r.horizon_s,
            r.controller.name(),
            r.episodes
        );
        for x in &r.shares {
            let _ = write!(s, " {:.0} % |", 100.0 * x);
        }
        let _ = writeln!(s);
    }
}

/// The cost claims per start (the statistic over each start's own matched episodes), for the
/// cells in `per_start_of` (all when None).
fn per_start_table(
    s: &mut String,
    c: &Claims,
    per_start_of: Option<&[String]>,
    label: &dyn Fn(&str) -> String,
) {
    let cost_claims = [
        Hypothesis::RqlBelowMpc,
        Hypothesis::SqlBelowMpc,
        Hypothesis::SqlBelowRql,
    ];
    let shown: Vec<&ClaimRow> = c
        .rows
        .iter()
        .filter(|r| cost_claims.contains(&r.hypothesis))
        .filter(|r| per_start_of.is_none_or(|l| l.contains(&r.cell)))
        .collect();
    let starts: Vec<usize> = {
        let mut v: Vec<usize> = shown
            .iter()
            .flat_map(|r| r.per_start.iter().map(|p| p.0))
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    if !shown.is_empty() {
        let _ = writeln!(
            s,
            "\n**Per start** (the statistic over each start's own matched episodes; mean cost differences):\n"
        );
        let _ = write!(s, "| hypothesis | setting | horizon |");
        for st in &starts {
            let _ = write!(s, " start {st} |");
        }
        let _ = writeln!(s, "\n|---|---|---|{}", "---|".repeat(starts.len()));
        for r in shown {
            let _ = write!(
                s,
                "| `{}` | {} | {} |",
                r.hypothesis.id(),
                label(&r.cell),
                horizons(&r.horizons_s)
            );
            for st in &starts {
                let v = r.per_start.iter().find(|p| p.0 == *st).map(|p| p.1);
                let _ = write!(s, " {} |", v.map_or("–".into(), fmt_num));
            }
            let _ = writeln!(s);
        }
    }
}
