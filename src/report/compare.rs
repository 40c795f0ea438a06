//! Comparing two reports group by group: latency ratios, cost differences, new failures.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use mpcrl_solvers::BackendKind;

use crate::actor::Controller;
use crate::results::report::{Group, Report};
use crate::results::CriticMode;

/// What identifies a group in a report: horizon, controller, critic mode, backend.
pub type Key = (u32, Controller, CriticMode, BackendKind);

/// The group's [`Key`].
pub fn key(g: &Group) -> Key {
    (g.horizon_ms, g.controller, g.critic, g.backend)
}

/// A group's failures, by the one definition ([`crate::runner::Judged::is_failure`]; sqp-rti's
/// planned single iteration is not one). Every fallback comes from such a failure, so fallbacks
/// are not counted again.
pub fn failures(g: &Group) -> u64 {
    g.solves.failures
}

/// Compares report `b` against report `a`. Returns the Markdown table and the number of
/// regressions: groups missing in `b`, and groups with more failures in `b`.
pub fn compare(a: &Report, b: &Report) -> (String, usize) {
    compare_within(a, b, None)
}

/// Why a group of `b` is not within `tol` (relative) of the same group of `a`: its mean cost
/// differs by more than `tol` of A's, its share of stabilised episodes or of verified solves by
/// more than `tol`. None when it is within.
fn outside(x: &Group, y: &Group, tol: f64) -> Option<String> {
    use crate::escape::number;
    let (ca, cb) = (x.accumulated_cost.mean, y.accumulated_cost.mean);
    let rel = (cb - ca).abs() / ca.abs().max(f64::MIN_POSITIVE);
    // a NaN difference is outside too
    if rel.is_nan() || rel > tol {
        return Some(format!(
            "cost {} vs {} ({} relative)",
            number(cb),
            number(ca),
            number(rel)
        ));
    }
    let share = |g: &Group| g.stabilised as f64 / g.episodes.max(1) as f64;
    if (share(y) - share(x)).abs() > tol {
        return Some(format!(
            "stabilised {}/{} vs {}/{}",
            y.stabilised, y.episodes, x.stabilised, x.episodes
        ));
    }
    let dv = (y.success_rate - x.success_rate).abs();
    if dv.is_nan() || dv > tol {
        return Some(format!(
            "verified {} vs {}",
            number(y.success_rate),
            number(x.success_rate)
        ));
    }
    None
}

/// [`compare`], and with `cost_tolerance` also a regression for every group of `b` outside it
/// of the same group of `a` (relative mean cost, share stabilised, share verified: see the
/// `outside` rule), so that a figure quoted from `a` can change only with `a` itself.
pub fn compare_within(a: &Report, b: &Report, cost_tolerance: Option<f64>) -> (String, usize) {
    let mut s = String::new();
    let ga: BTreeMap<Key, &Group> = a.groups.iter().map(|g| (key(g), g)).collect();
    let gb: BTreeMap<Key, &Group> = b.groups.iter().map(|g| (key(g), g)).collect();
    let _ = writeln!(
        s,
        "## {} → {}\n",
        crate::escape::markdown(&a.name),
        crate::escape::markdown(&b.name)
    );
    let _ = writeln!(
        s,
        "Ratios are B / A (latency > 1: B slower); Δ are B − A.\n"
    );
    let _ = writeln!(s, "| horizon | controller | critic | backend | p50 ratio | p95 ratio | sgm ratio | Δ cost mean | Δ verified | regressions |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    let mut regressions = 0;
    let label = |k: &Key| format!("| {} ms | {} | {} | {} ", k.0, k.1, k.2.name(), k.3);
    for (k, x) in &ga {
        let Some(y) = gb.get(k) else {
            let _ = writeln!(s, "{}| missing in B | | | | | REGRESSION |", label(k));
            regressions += 1;
            continue;
        };
        let new_fail = i128::from(failures(y)) - i128::from(failures(x));
        let off = cost_tolerance.and_then(|t| outside(x, y, t));
        if new_fail > 0 || off.is_some() {
            regressions += 1;
        }
        let mut verdict = if new_fail > 0 {
            format!("+{new_fail} REGRESSION")
        } else {
            "none".into()
        };
        if let Some(why) = off {
            verdict.push_str(&format!("; outside the tolerance: {why} REGRESSION"));
        }
        let _ = writeln!(
            s,
            "{}| {:.2} | {:.2} | {:.2} | {:+.4} | {:+.3} | {} |",
            label(k),
            y.latency_s.p50 / x.latency_s.p50,
            y.latency_s.p95 / x.latency_s.p95,
            y.latency_s.sgm / x.latency_s.sgm,
            y.accumulated_cost.mean - x.accumulated_cost.mean,
            y.success_rate - x.success_rate,
            verdict
        );
    }
    for k in gb.keys().filter(|k| !ga.contains_key(*k)) {
        let _ = writeln!(s, "{}| new in B | | | | | |", label(k));
    }
    (s, regressions)
}
