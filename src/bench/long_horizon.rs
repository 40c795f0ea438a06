//! The long horizon's Markdown (N = 12): ratios to IPOPT's cold solves and to the peer at its
//! defaults and at the matched tolerance, and sqp-rti's closed-loop cost against sqp's.

use std::collections::BTreeMap;

use mpcrl_solvers::BackendKind;

use super::markdown::{fmt_t, target_row};
use crate::report::markdown::fmt_verified;
use crate::results::bench::{Bench, CaseTiming};
use crate::stats::median;

/// Cold-solve speed-ups over IPOPT required of a backend at the long horizon (N = 12).
pub(super) const COLD_VS_IPOPT: [(BackendKind, f64); 2] =
    [(BackendKind::SQP, 8.0), (BackendKind::LBFGS, 5.0)];

/// Warm-step speed-ups over IPOPT's cold solve required of a backend at N = 12.
const WARM_VS_IPOPT: [(BackendKind, f64); 3] = [
    (BackendKind::SQP, 20.0),
    (BackendKind::SQP_RTI, 60.0),
    (BackendKind::LBFGS, 10.0),
];

/// One row of the long-horizon table: the requirement (at least or at most) and whether it is
/// met, written by [`target_row`].
fn lh_row(
    s: &mut String,
    what: &str,
    measured: String,
    value: f64,
    at_least: Option<f64>,
    at_most: Option<f64>,
) {
    let (req, met) = match (at_least, at_most) {
        (Some(x), _) => (format!("≥ {x}"), value >= x),
        (_, Some(x)) => (format!("≤ {x}"), value <= x),
        _ => ("–".into(), true),
    };
    target_row(s, what, &measured, value, &req, met);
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
            .map(|t| t.measured_s)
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
            &format!("{} warm step / its own cold solve", BackendKind::LBFGS),
            format!("{} vs {}", fmt_t(w), fmt_t(c)),
            w / c,
            None,
            Some(1.0),
        );
    }
    if let (Some(a), Some(r)) = (
        lh.closed_loop.get(&BackendKind::SQP),
        lh.closed_loop.get(&BackendKind::SQP_RTI),
    ) {
        lh_row(
            &mut s,
            &format!(
                "sqp-rti closed-loop cost / sqp's ({} MPC episodes of 20 s)",
                a.costs.len()
            ),
            format!("{:.3} vs {:.3}", r.total_cost, a.total_cost),
            r.total_cost / a.total_cost,
            None,
            Some(1.02),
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
    for (k, req) in COLD_VS_IPOPT {
        if let Some(c) = cold(k) {
            lh_row(
                s,
                &format!("{k} cold vs IPOPT cold (median of per-case ratios)"),
                format!("{} vs {}", fmt_t(c), fmt_t(ipm)),
                cold_ratio(k),
                Some(req),
                None,
            );
        }
    }
    for (k, req) in WARM_VS_IPOPT {
        if let Some(w) = warm(k) {
            lh_row(
                s,
                &format!("{k} warm step vs IPOPT cold"),
                format!("{} vs {}", fmt_t(w), fmt_t(ipm)),
                ipm / w,
                Some(req),
                None,
            );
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
                    &format!("{k} {how} vs {peer} {how}, {at}"),
                    format!("{} vs {}", fmt_t(c), fmt_t(p)),
                    p / c,
                    Some(1.0),
                    None,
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
                    &format!("{k} {how} at its matched tolerance {tl:e} vs {peer} {how} at its matched tolerance {tp:e}"),
                    format!("{} vs {}", fmt_t(c), fmt_t(p)),
                    p / c,
                    Some(1.0),
                    None,
                );
            }
        }
    }
}
