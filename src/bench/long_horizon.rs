//! The long horizon's Markdown (N = 12): ratios to IPOPT's cold solves and to the peer at its
//! defaults and at the matched tolerance, and sqp-rti's closed-loop cost against sqp's.

use std::collections::BTreeMap;

use mpcrl_solvers::BackendKind;

use super::markdown::{fmt_t, target_row};
use super::targets::{find, judge, of, Metric, Section};
use crate::report::markdown::fmt_verified;
use crate::results::bench::{Bench, CaseTiming};
use crate::stats::median;

/// The long horizon's row of target `metric` for backend `k`, when the table has one: its text
/// filled with `vars`, the measurements behind it and the value judged.
fn lh_row(
    s: &mut String,
    metric: Metric,
    k: BackendKind,
    vars: &[(&str, &str)],
    measured: String,
    value: f64,
) {
    if let Some(t) = find(Section::LongHorizon, metric, Some(k)) {
        target_row(s, &judge(t, Some(k), None, Some(value), vars), &measured);
    }
}

/// The targets at N = 12: ratios to IPOPT's cold solves and to PANOC (defaults and
/// matched tolerance), and sqp-rti's closed-loop cost against sqp's.
pub(super) fn markdown(b: &Bench, ipopt: Option<&BTreeMap<usize, f64>>) -> String {
    use std::fmt::Write as _;
    let lh = &b.long_horizon;
    let mut s = String::new();
    let warm = |k: BackendKind| {
        b.targets
            .iter()
            .find(|t| t.backend == Some(k))
            .and_then(|t| t.value)
    };
    let n12: Vec<&CaseTiming> = b.cases.iter().filter(|c| c.horizon_steps == 12).collect();
    let cold = |k: BackendKind| -> Option<f64> {
        let t: Vec<f64> = n12
            .iter()
            .filter_map(|c| c.median_s.get(&k).copied())
            .collect();
        (!t.is_empty()).then(|| median(&t))
    };
    let _ = writeln!(
        s,
        "\nThe long horizon, N = 12 (medians; IPOPT's cold solves and PANOC measured in the same run; \"IPOPT cold\" is the median of IPOPT's N = 12 cases):\n"
    );
    let _ = writeln!(s, "| target | measured | ratio | required | met |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    ipopt_rows(&mut s, &n12, ipopt, &cold, &warm);
    if let (Some(w), Some(c)) = (warm(BackendKind::LBFGS), cold(BackendKind::LBFGS)) {
        lh_row(
            &mut s,
            Metric::WarmVsOwnCold,
            BackendKind::LBFGS,
            &[],
            format!("{} vs {}", fmt_t(w), fmt_t(c)),
            w / c,
        );
    }
    if let (Some(a), Some(r)) = (
        lh.closed_loop.get(&BackendKind::SQP),
        lh.closed_loop.get(&BackendKind::SQP_RTI),
    ) {
        lh_row(
            &mut s,
            Metric::ClosedLoopCostVsSqp,
            BackendKind::SQP_RTI,
            &[("episodes", &a.costs.len().to_string())],
            format!("{:.3} vs {:.3}", r.total_cost, a.total_cost),
            r.total_cost / a.total_cost,
        );
    }
    let compared: Vec<BackendKind> = b
        .case_solves
        .keys()
        .copied()
        .filter(|&k| k != super::PEER)
        .collect();
    peer_rows(&mut s, lh, &compared, &cold, &warm);
    s.push_str(&matched_note(b));
    s
}

/// The rows against IPOPT's cold solves of the N = 12 cases `n12`, when measured.
fn ipopt_rows(
    s: &mut String,
    n12: &[&CaseTiming],
    ipopt: Option<&BTreeMap<usize, f64>>,
    cold: &dyn Fn(BackendKind) -> Option<f64>,
    warm: &dyn Fn(BackendKind) -> Option<f64>,
) {
    let Some(m) = ipopt else { return };
    let per: Vec<(usize, f64)> = n12
        .iter()
        .filter_map(|c| m.get(&c.case).map(|t| (c.case, *t)))
        .collect();
    if per.is_empty() {
        return;
    }
    let ipm = median(&per.iter().map(|p| p.1).collect::<Vec<_>>());
    let cold_ratio = |k: BackendKind| -> f64 {
        let r: Vec<f64> = per
            .iter()
            .filter_map(|(case, t)| {
                n12.iter()
                    .find(|c| c.case == *case)
                    .and_then(|c| c.median_s.get(&k))
                    .map(|m| t / m)
            })
            .collect();
        if r.is_empty() {
            f64::NAN
        } else {
            median(&r)
        }
    };
    for t in of(Section::LongHorizon) {
        let Some(k) = t.backend else {
            continue;
        };
        let row = match t.metric {
            Metric::ColdVsIpopt => cold(k).map(|c| (c, cold_ratio(k))),
            Metric::WarmVsIpopt => warm(k).map(|w| (w, ipm / w)),
            _ => None,
        };
        if let Some((this, value)) = row {
            let measured = format!("{} vs {}", fmt_t(this), fmt_t(ipm));
            target_row(s, &judge(t, None, None, Some(value), &[]), &measured);
        }
    }
}

/// The note under the table: the matching rule, each matched row with its oracle gap and
/// verdicts, and the closed-loop episodes.
fn matched_note(b: &Bench) -> String {
    let lh = &b.long_horizon;
    let matched: Vec<String> = lh
        .matched
        .iter()
        .map(|(k, m)| {
            format!(
                "{k} ({}{}): oracle gap {}, cold {}, warm {}",
                k.tolerance_setting().unwrap_or("–"),
                m.tolerance.map_or(" –".into(), |t| format!(" {t:e}")),
                m.oracle_gap.map_or("–".into(), |g| format!("{g:.1e}")),
                m.cold_solves.as_ref().map_or("–".into(), fmt_verified),
                m.warm_solves.as_ref().map_or("–".into(), fmt_verified),
            )
        })
        .collect();
    let episodes: Vec<String> = lh
        .closed_loop
        .iter()
        .map(|(k, c)| {
            let costs: Vec<f64> = c.costs.iter().map(|x| (x * 1e3).round() / 1e3).collect();
            format!(
                "{k} costs {costs:?}, median step {}, {}",
                fmt_t(c.latency_p50_s),
                fmt_verified(&c.solves)
            )
        })
        .collect();
    format!(
        "\nA matched tolerance is the loosest of {:?} (the stopping tolerance each backend's registry entry names) at which the harness verifies every cold N = 12 oracle solve (relative stationarity {:e}); one rule for every backend, the harness's one verification. The largest relative gap to the oracle's optimum there is a column of its own, not a rule. Matched: {}. Closed-loop episodes: {}.\n",
        lh.tolerances,
        b.stationarity_tol,
        if matched.is_empty() { "none".into() } else { matched.join("; ") },
        episodes.join("; ")
    )
}

/// The rows against the peer: each `compared` backend against the peer at its defaults and
/// at its matched tolerance, cold and warm; and each backend at its matched tolerance against
/// the peer at its own (equal verified accuracy).
fn peer_rows(
    s: &mut String,
    lh: &crate::results::bench::LongHorizon,
    compared: &[BackendKind],
    cold: &dyn Fn(BackendKind) -> Option<f64>,
    warm: &dyn Fn(BackendKind) -> Option<f64>,
) {
    let peer = super::PEER;
    let pm = lh.matched.get(&peer).cloned().unwrap_or_default();
    let tol = pm.tolerance;
    for &k in compared {
        let rows = [
            ("cold", cold(k), cold(peer), "defaults".to_string()),
            ("cold", cold(k), pm.cold_s, String::new()),
            ("warm", warm(k), warm(peer), "defaults".to_string()),
            ("warm", warm(k), pm.warm_s, String::new()),
        ];
        for (how, this, other, at) in rows {
            let at = if at.is_empty() {
                match tol {
                    Some(t) => format!("{peer} at the matched tolerance {t:e}"),
                    None => continue,
                }
            } else {
                format!("{peer}'s defaults")
            };
            if let (Some(c), Some(p)) = (this, other) {
                lh_row(
                    s,
                    Metric::VsPeer,
                    k,
                    &[("how", how), ("peer", peer.name()), ("at", &at)],
                    format!("{} vs {}", fmt_t(c), fmt_t(p)),
                    p / c,
                );
            }
        }
    }
    // each at its matched tolerance: the comparison at equal verified accuracy
    let Some(tp) = tol else { return };
    for (k, m) in lh.matched.iter().filter(|(k, _)| **k != peer) {
        let Some(tl) = m.tolerance else { continue };
        for (how, this, other) in [("cold", m.cold_s, pm.cold_s), ("warm", m.warm_s, pm.warm_s)] {
            if let (Some(c), Some(p)) = (this, other) {
                lh_row(
                    s,
                    Metric::MatchedVsPeer,
                    *k,
                    &[
                        ("how", how),
                        ("peer", peer.name()),
                        ("tol", &format!("{tl:e}")),
                        ("peer_tol", &format!("{tp:e}")),
                    ],
                    format!("{} vs {}", fmt_t(c), fmt_t(p)),
                    p / c,
                );
            }
        }
    }
}
