//! Markdown tables and the scaling figure of a benchmark.

use std::collections::BTreeMap;

use mpcrl_solvers::BackendKind;

use super::targets::{find, required, Metric, Section, TargetSpec};
use crate::report::markdown::{accuracy_tables, fmt_status, fmt_verified};
use crate::results::bench::{Bench, CaseTiming, Target, Unit};
use crate::stats::median;

pub(crate) fn fmt_t(t: f64) -> String {
    if t < 1e-6 {
        format!("{:.0} ns", t * 1e9)
    } else if t < 1e-3 {
        format!("{:.1} µs", t * 1e6)
    } else {
        format!("{:.2} ms", t * 1e3)
    }
}

/// One row of a target table: what, what was measured, the value, the requirement, and whether
/// it is met ("–" when the value is not measurable).
pub(super) fn target_row(s: &mut String, t: &Target, measured: &str) {
    use std::fmt::Write as _;
    let _ = writeln!(
        s,
        "| {} | {measured} | {} | {} | {} |",
        t.what,
        t.value.map_or("–".into(), |v| format!("{v:.2}")),
        t.required,
        fmt_met(t.met)
    );
}

/// Whether a target is met: "yes", "no", or "–" (not judged).
pub(super) fn fmt_met(met: Option<bool>) -> &'static str {
    match met {
        Some(true) => "yes",
        Some(false) => "no",
        None => "–",
    }
}

/// Markdown tables of a benchmark; `ipopt` holds IPOPT's measured median per case when the peer
/// script supplies it.
pub fn markdown(b: &Bench, ipopt: Option<&BTreeMap<usize, f64>>) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let e = &b.environment;
    let _ = writeln!(
        s,
        "mpcrl {} ({}), {} × {} cores, {}\n",
        e.mpcrl_version,
        e.git_commit.chars().take(10).collect::<String>(),
        e.cpu_model,
        e.cores,
        e.created
    );
    if !e.peers.is_empty() {
        let v: Vec<String> = e.peers.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(s, "Peers: {}.\n", v.join(", "));
    }
    if let Some(p) = b.fine.as_ref().and_then(|f| f.peers.as_ref()) {
        s.push_str(&super::peers::lead(p));
        s.push('\n');
    }
    targets_table(&mut s, b);
    ipopt_summary(&mut s, b, ipopt);
    s.push_str(&super::long_horizon::markdown(b, ipopt));
    cases_table(&mut s, b, ipopt);
    verdict_table(&mut s, b);
    if !b.accuracy.is_empty() {
        let _ = writeln!(
            s,
            "\nAt equal accuracy: time to reach ε of the best known objective (cold solves, objective traced at every evaluation):"
        );
        s.push_str(&accuracy_tables(&b.accuracy));
    }
    scaling_table(&mut s, b);
    if let Some(f) = &b.fine {
        s.push_str(&super::fine::markdown(f));
    }
    s
}

/// The targets: one row per kernel and backend, with PANOC's ratio.
fn targets_table(s: &mut String, b: &Bench) {
    use std::fmt::Write as _;
    let _ = writeln!(
        s,
        "| what | target | measured (median) | met | objective within 1e-6 of the best | verified | PANOC / this |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    let panoc = b
        .targets
        .iter()
        .find(|t| t.backend == Some(super::PEER))
        .and_then(|t| t.value);
    for t in &b.targets {
        let ratio = match (t.backend.as_ref(), panoc, t.value) {
            (Some(_), Some(p), Some(v)) => format!("{:.2}×", p / v),
            _ => "–".into(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            t.what,
            t.required,
            t.value.map_or("–".into(), fmt_t),
            fmt_met(t.met),
            t.within_1e6
                .map_or("–".into(), |w| format!("{:.1} %", 100.0 * w)),
            t.solves.as_ref().map_or("–".into(), fmt_verified),
            ratio
        );
    }
    let _ = writeln!(
        s,
        "\nWarm steps: the median over {} passes over the replayed states, the backends taking turns pass by pass; a backend slower than {} a step ({}) over one pass. Accuracy and verdicts: the first pass, all backends at each state.",
        super::WARM_PASSES,
        fmt_t(super::SLOW_STEP_S),
        slow_names(b)
    );
}

/// The backends of solver rows slower than [`super::SLOW_STEP_S`] a step.
fn slow_names(b: &Bench) -> String {
    let slow: Vec<String> = b
        .targets
        .iter()
        .filter(|t| t.backend.is_some() && t.value.is_some_and(|v| v > super::SLOW_STEP_S))
        .filter_map(|t| t.backend.map(|k| k.to_string()))
        .collect();
    if slow.is_empty() {
        "none".into()
    } else {
        slow.join(", ")
    }
}

/// Per backend and N: the cold oracle solves against IPOPT's (measured in the same run).
fn ipopt_summary(s: &mut String, b: &Bench, ipopt: Option<&BTreeMap<usize, f64>>) {
    use std::fmt::Write as _;
    if let (false, Some(ip)) = (b.cases.is_empty(), ipopt) {
        let _ = writeln!(s, "\nCold solves from zero of the oracle cases, medians over the cases of each horizon (ratios per case, then the median; IPOPT measured in the same run):\n");
        let _ = writeln!(s, "| backend | N | cases | median solve | IPOPT / this | PANOC / this | target vs IPOPT | met |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        let mut ns: Vec<usize> = b.cases.iter().map(|c| c.horizon_steps).collect();
        ns.sort_unstable();
        ns.dedup();
        for name in b.cases[0].median_s.keys() {
            for &n in &ns {
                let cs: Vec<&CaseTiming> = b
                    .cases
                    .iter()
                    .filter(|c| c.horizon_steps == n && ip.contains_key(&c.case))
                    .collect();
                if cs.is_empty() {
                    continue;
                }
                let t: Vec<f64> = cs.iter().map(|c| c.median_s[name]).collect();
                let r_ip: Vec<f64> = cs.iter().map(|c| ip[&c.case] / c.median_s[name]).collect();
                let r_pa: Vec<f64> = cs
                    .iter()
                    .filter_map(|c| c.median_s.get(&super::PEER).map(|p| p / c.median_s[name]))
                    .collect();
                // the long horizon's bound against IPOPT, written as a speed-up
                let target = find(Section::LongHorizon, Metric::ColdVsIpopt, Some(*name));
                let m = median(&r_ip);
                let _ = writeln!(
                    s,
                    "| {name} | {n} | {} | {} | {:.1}× | {:.2}× | {} | {} |",
                    cs.len(),
                    fmt_t(median(&t)),
                    m,
                    median(&r_pa),
                    target.map_or("–".into(), |t| required(&TargetSpec {
                        unit: Unit::Factor,
                        ..*t
                    })),
                    fmt_met(target.and_then(|t| t.bound).map(|b| b.meets(m)))
                );
            }
        }
    }
}

/// Every cold oracle case: the median solve per backend, and IPOPT's when measured.
fn cases_table(s: &mut String, b: &Bench, ipopt: Option<&BTreeMap<usize, f64>>) {
    use std::fmt::Write as _;
    if !b.cases.is_empty() {
        let _ = writeln!(
            s,
            "\nCold solves from zero of the {} oracle cases (median per case):\n",
            b.cases.len()
        );
        let names: Vec<&BackendKind> = b.cases[0].median_s.keys().collect();
        let mut ratio: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
        for c in &b.cases {
            let ip = ipopt.and_then(|m| m.get(&c.case)).copied();
            for n in &names {
                if let Some(ip) = ip {
                    ratio.entry("ipopt").or_default();
                    ratio.entry(n.name()).or_default().push(ip / c.median_s[*n]);
                }
            }
        }
        let _ = write!(s, "| case | controller | N |");
        for n in &names {
            let _ = write!(s, " {n} |");
        }
        if ipopt.is_some() {
            let _ = write!(s, " IPOPT (measured) |");
            for n in &names {
                let _ = write!(s, " IPOPT / {n} |");
            }
        }
        let _ = writeln!(s);
        let cols = 3 + names.len() + if ipopt.is_some() { 1 + names.len() } else { 0 };
        let _ = writeln!(s, "|{}", "---|".repeat(cols));
        for c in &b.cases {
            let _ = write!(s, "| {} | {} | {} |", c.case, c.controller, c.horizon_steps);
            for n in &names {
                let _ = write!(s, " {} |", fmt_t(c.median_s[*n]));
            }
            if let Some(m) = ipopt {
                let ip = m.get(&c.case).copied().unwrap_or(f64::NAN);
                let _ = write!(s, " {} |", fmt_t(ip));
                for n in &names {
                    let _ = write!(s, " {:.1}× |", ip / c.median_s[*n]);
                }
            }
            let _ = writeln!(s);
        }
        if ipopt.is_some() {
            let _ = writeln!(s);
            for n in &names {
                if let Some(r) = ratio.get(n.name()) {
                    let min = r.iter().copied().fold(f64::INFINITY, f64::min);
                    let _ = writeln!(
                        s,
                        "- IPOPT / {n}: median {:.1}×, smallest {:.1}× over the cases",
                        median(r),
                        min
                    );
                }
            }
        }
    }
}

/// The harness's verdict on the cold oracle solves.
fn verdict_table(s: &mut String, b: &Bench) {
    use std::fmt::Write as _;
    if !b.case_solves.is_empty() {
        let _ = writeln!(
            s,
            "\nThe harness's verdict on the cold oracle solves (relative stationarity tolerance {:e}):\n",
            b.stationarity_tol
        );
        let _ = writeln!(
            s,
            "| backend | solves | verified | failures | claimed statuses |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|");
        for (k, c) in &b.case_solves {
            let _ = writeln!(
                s,
                "| {k} | {} | {} | {} | {} |",
                c.solves,
                fmt_verified(c),
                c.failures,
                fmt_status(&c.claimed)
            );
        }
    }
}

/// Latency against N and the fitted growth.
fn scaling_table(s: &mut String, b: &Bench) {
    use std::fmt::Write as _;
    if !b.scaling.is_empty() {
        let _ = writeln!(
            s,
            "\nGrowth with the horizon (MPC, 100 replayed states, median per step over {} passes, the backends taking turns):\n",
            super::SCALING_PASSES
        );
        let names: Vec<&BackendKind> = b.scaling[0].latency_s.keys().collect();
        let _ = write!(s, "| N | cost+gradient |");
        for n in &names {
            let _ = write!(s, " {n} |");
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "|{}", "---|".repeat(2 + names.len()));
        for p in &b.scaling {
            let _ = write!(s, "| {} | {} |", p.n, fmt_t(p.cost_gradient_s));
            for n in &names {
                let _ = write!(s, " {} |", fmt_t(p.latency_s[*n]));
            }
            let _ = writeln!(s);
        }
        let ex: Vec<String> = b
            .exponents
            .iter()
            .map(|(k, v)| format!("{k} N^{v:.2}"))
            .collect();
        let _ = writeln!(
            s,
            "\nFitted growth (least squares on log–log): {}",
            ex.join(", ")
        );
    }
}
