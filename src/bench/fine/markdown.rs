//! The sweep's Markdown: cold solves per (backend, N), closed loops, exponents, targets.

use std::fmt::Write as _;

use super::super::markdown::{fmt_t, target_row};
use super::measure::horizons;
use super::verdict::verdicts;
use super::{FINE_BACKENDS, FINE_LOOP_DURATION_S};
use crate::bench::targets::MAX_TAIL;
use crate::bench::CLOSED_LOOP_STARTS;
use crate::results::bench::{FineCase, FineSweep};
use crate::stats::median;

/// The sweep's Markdown: cold solves per (backend, N), closed loops, exponents, targets.
pub fn markdown(f: &FineSweep) -> String {
    let mut s = String::new();
    let ns = horizons(&f.cases);
    cold_table(&mut s, f, &ns);
    if !f.closed_loop.is_empty() {
        loops_table(&mut s, f);
    }
    exponents_table(&mut s, f, &ns);
    if let Some(p) = &f.peers {
        s.push_str(&super::super::peers::markdown(p));
    }
    s.push_str(&targets(f));
    s
}

/// The cold solves from zero: one row per backend and N.
fn cold_table(s: &mut String, f: &FineSweep, ns: &[usize]) {
    let _ = writeln!(
        s,
        "\nFine prediction steps: the 1.2 s horizon at h = 1.2 s / N, cold solves from zero of the {} cases of the fine-step oracle (benches/peers/fine_cases.py: IPOPT's optima from 8 starts at tol 1e-10, its cold solves from zero timed in the same run):\n",
        f.cases.len()
    );
    let _ = writeln!(
        s,
        "| backend | N | cases | median cold solve | IPOPT cold (median) | IPOPT / this (median of per-case ratios) | verified | within 1e-6 of IPOPT's best | largest gap | median iterations |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for k in FINE_BACKENDS {
        for &n in ns {
            let at: Vec<&FineCase> = f.cases.iter().filter(|c| c.horizon_steps == n).collect();
            let t: Vec<f64> = at.iter().map(|c| c.median_s[&k]).collect();
            let ip: Vec<f64> = at.iter().map(|c| c.ipopt_s).collect();
            let ratio: Vec<f64> = at.iter().map(|c| c.ipopt_s / c.median_s[&k]).collect();
            let verified = at.iter().filter(|c| c.verified[&k]).count();
            let within = at.iter().filter(|c| c.rel_error[&k] <= 1e-6).count();
            let worst = at
                .iter()
                .map(|c| c.rel_error[&k])
                .fold(f64::NEG_INFINITY, f64::max);
            let it: Vec<f64> = at.iter().map(|c| c.iterations[&k] as f64).collect();
            let _ = writeln!(
                s,
                "| {k} | {n} | {} | {} | {} | {:.1}× | {verified}/{} | {within}/{} | {worst:.1e} | {:.0} |",
                at.len(),
                fmt_t(median(&t)),
                fmt_t(median(&ip)),
                median(&ratio),
                at.len(),
                at.len(),
                median(&it)
            );
        }
    }
}

/// The closed loops at δ = h: one row per loop.
fn loops_table(s: &mut String, f: &FineSweep) {
    let _ = writeln!(
        s,
        "\nClosed loop at δ = h = 1.2 s / N: MPC, {} starts, {FINE_LOOP_DURATION_S} s each, the model plant; a miss is a step whose solve took longer than δ:\n",
        CLOSED_LOOP_STARTS.len()
    );
    let _ = writeln!(
        s,
        "| backend | N | δ | p50 | p95 | p99 | max | p99 / p50 | misses | mean iterations | verified | cost (sum over starts) | slow steps (> {MAX_TAIL}× p50): first / fallback / > 2× mean iterations / other |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for l in &f.closed_loop {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} s | {} | {} | {} | {} | {:.1} | {}/{} | {:.2} | {} | {:.3} | {}: {} / {} / {} / {} |",
            l.backend,
            l.horizon_steps,
            l.dt_s,
            fmt_t(l.latency.p50),
            fmt_t(l.latency.p95),
            fmt_t(l.latency.p99),
            fmt_t(l.latency.max),
            l.latency.p99 / l.latency.p50,
            l.deadline_misses,
            l.latency.n,
            l.iterations_mean,
            crate::report::markdown::fmt_verified(&l.solves),
            l.costs.iter().sum::<f64>(),
            l.slow.total,
            l.slow.first,
            l.slow.fallback,
            l.slow.iterations,
            l.slow.other
        );
    }
}

/// The growth exponents, cold and warm, per backend.
fn exponents_table(s: &mut String, f: &FineSweep, ns: &[usize]) {
    let _ = writeln!(
        s,
        "\nGrowth exponents p of a least-squares fit time ∝ N^p over N = {ns:?} (cold: the median over each N's cases; warm: the closed loop's p50):\n"
    );
    let _ = writeln!(s, "| backend | cold | warm |");
    let _ = writeln!(s, "|---|---|---|");
    for (name, p) in &f.cold_exponents {
        let w = f
            .warm_exponents
            .get(name)
            .map_or_else(|| "–".to_string(), |w| format!("{w:.2}"));
        let _ = writeln!(s, "| {name} | {p:.2} | {w} |");
    }
}

/// The closed loops' growth from N = 12 to 120 and sqp's tails at N = 12 and 120, measured in this
/// run (their ratios against the best peer are in the peers comparison).
fn targets(f: &FineSweep) -> String {
    let mut s = String::new();
    if !f.cases.iter().any(|c| c.horizon_steps == 120) {
        return s;
    }
    let _ = writeln!(
        s,
        "\nThe closed loops' growth and tails at δ = h (their speed against the peers leads this file):\n"
    );
    let _ = writeln!(s, "| target | measured | value | required | met |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for (t, measured) in verdicts(f) {
        target_row(&mut s, &t, &measured);
    }
    s
}
