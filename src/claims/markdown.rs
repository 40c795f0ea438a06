//! The claims as Markdown tables.

use std::fmt::Write as _;

use super::{ClaimRow, Claims, Hypothesis};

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
    let o = &c.options;
    let _ = writeln!(
        s,
        "Each claim of the paper's results section is a hypothesis: a statistic of matched episodes (same start, same noise seed) that the claim says is below 0. Intervals are {:.0} % two-level percentile bootstrap intervals ({} resamples, seed {}): the starts are resampled with replacement, then the seeds within each start, so they generalise over starts drawn like these {} starts, not over noise seeds alone. A verdict *holds* when the interval lies below 0, *fails* when above 0, *undecided* otherwise. Family: {}; Holm's step-down at α = {} within each family keeps a verdict only where the bootstrap p-value survives (otherwise it becomes undecided).\n",
        100.0 * (1.0 - o.alpha),
        o.bootstrap,
        o.seed,
        c.starts,
        c.family_definition,
        o.alpha
    );
    let _ = writeln!(
        s,
        "| hypothesis | claim | statistic (< 0 when it holds) | tests | raw: holds / fails / undecided | Holm: holds / fails / undecided |\n|---|---|---|---|---|---|"
    );
    for f in &c.families {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} | {} / {} / {} | {} / {} / {} |",
            f.hypothesis.id(),
            f.claim,
            f.statistic,
            f.tests,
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
    let floor = 2.0 / (o.bootstrap as f64 + 1.0);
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
    let _ = writeln!(
        s,
        "\n| hypothesis | setting | horizon | estimate [95 % CI] | p | verdict | Holm | starts | episodes | note |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in &c.rows {
        let i = &r.interval;
        let note = r.stabilised_share.map_or_else(String::new, |sh| {
            format!(
                "stabilised: MPC {:.0} % [{:.0}, {:.0}], RQL {:.0} % [{:.0}, {:.0}], SQL {:.0} % [{:.0}, {:.0}]",
                100.0 * sh[0].estimate, 100.0 * sh[0].lo, 100.0 * sh[0].hi,
                100.0 * sh[1].estimate, 100.0 * sh[1].lo, 100.0 * sh[1].hi,
                100.0 * sh[2].estimate, 100.0 * sh[2].lo, 100.0 * sh[2].hi
            )
        });
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} [{}, {}] | {} | {} | {} | {} | {} | {} |",
            r.hypothesis.id(),
            label(&r.cell),
            horizons(&r.horizons_s),
            fmt_num(i.estimate),
            fmt_num(i.lo),
            fmt_num(i.hi),
            fmt_p(i.p),
            r.verdict.word(),
            r.corrected.word(),
            i.clusters,
            i.units,
            note
        );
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
    per_start_table(&mut s, c, per_start_of, label);
    s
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
