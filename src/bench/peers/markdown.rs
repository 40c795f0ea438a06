//! The comparison's Markdown.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use mpcrl_solvers::{BackendKind, DEFAULT_STATIONARITY_TOL};

use crate::bench::markdown::{fmt_met, fmt_t};
use crate::bench::targets::grouped;
use crate::results::peers::{
    cold_time, per_n, series, warm_time, PeerCase, PeerComparison, PeerLoop, PeerSummary, RTI_PEER,
};
use crate::stats::median;

/// The comparison's Markdown in detail: the peers, the tolerances they are held at, cold and warm
/// times per N, the growth exponents (the targets and ratios are in [`lead`]).
pub fn markdown(c: &PeerComparison) -> String {
    let mut s = String::new();
    let ns = c.ns();
    peers_table(&mut s, c);
    let names = series(c);
    cold_table(&mut s, c, &ns, &names);
    warm_table(&mut s, c, &ns, &names);
    exponents_table(&mut s, c, &ns, &names);
    s
}

/// The peers: what each is, the tolerances tried and the one it is held at.
fn peers_table(s: &mut String, c: &PeerComparison) {
    let _ = writeln!(
        s,
        "\nPeers at their best ({}; CasADi {}, Python {}): each peer at the loosest of its tolerances at which the harness verifies every cold answer (relative stationarity {DEFAULT_STATIONARITY_TOL:e}, the claimed objective equal to the harness's); an unverified answer is a failure. The reference of every ratio is, per case, the fastest verified peer.\n",
        c.about,
        c.versions.get("casadi").map_or("?", String::as_str),
        c.versions.get("python").map_or("?", String::as_str)
    );
    let _ = writeln!(
        s,
        "| peer | solver | formulation | QP | tolerance option | tolerances tried (verified/cases) | held at |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for p in &c.peers {
        let tried = p
            .tried
            .iter()
            .map(|(t, ok, n)| {
                format!(
                    "{}: {ok}/{n}",
                    t.map_or_else(|| "–".into(), |t| format!("{t:.0e}"))
                )
            })
            .collect::<Vec<_>>()
            .join(", ");
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {tried} | {} |",
            p.name,
            p.solver,
            p.formulation,
            p.qpsol.as_deref().unwrap_or("–"),
            p.tolerance_option.as_deref().unwrap_or("–"),
            held_at(p)
        );
    }
}

/// What peer `p` is held at: its matched tolerance, one iteration, or why not.
fn held_at(p: &PeerSummary) -> String {
    match (&p.missing, p.matched, p.all_verified) {
        (Some(m), _, _) => format!("missing: {m}"),
        (None, Some(t), true) => format!("{t:.0e}"),
        (None, _, _) if p.name == RTI_PEER => "max_iter 1".into(),
        (None, _, _) => "none verifies every case: the tightest, failures counted".into(),
    }
}

/// The cold solves per peer or backend and N: the median time and the cases verified.
fn cold_table(s: &mut String, c: &PeerComparison, ns: &[usize], names: &[String]) {
    let _ = writeln!(
        s,
        "\nCold solves from zero of the {} fine-step cases: the median over each N's cases of the per-case median, and (verified cases / cases):\n",
        c.cold.len()
    );
    head(s, ns, "peer or backend");
    for name in names.iter().filter(|n| n.as_str() != RTI_PEER) {
        let _ = write!(s, "| {name} |");
        for &n in ns {
            let at: Vec<&PeerCase> = c.cold.iter().filter(|r| r.horizon_steps == n).collect();
            let t: Vec<f64> = at.iter().filter_map(|r| cold_time(r, name)).collect();
            let ok = at
                .iter()
                .filter(|r| {
                    r.peer_verified.get(name).copied().unwrap_or_else(|| {
                        BackendKind::named(name)
                            .and_then(|k| r.backend_verified.get(&k).copied())
                            .unwrap_or(false)
                    })
                })
                .count();
            if t.is_empty() {
                let _ = write!(s, " – |");
            } else {
                let _ = write!(s, " {} ({ok}/{}) |", fmt_t(median(&t)), at.len());
            }
        }
        s.push('\n');
    }
}

/// The warm steps in closed loop per peer or backend and N: the median time and the share of
/// sampled steps verified.
fn warm_table(s: &mut String, c: &PeerComparison, ns: &[usize], names: &[String]) {
    let _ = writeln!(
        s,
        "\nWarm steps in closed loop: N steps of δ = h from each of the {} starts, MPC, RQL and SQL, on the Euler model, warm-started from the shifted previous solution (with multipliers where the peer takes them; the first, cold step left out); the median over each N's loops of the per-loop median, and the share of sampled steps verified:\n",
        c.warm_starts.len()
    );
    head(s, ns, "peer or backend");
    for name in names {
        let _ = write!(s, "| {name} |");
        for &n in ns {
            let at: Vec<&PeerLoop> = c.warm.iter().filter(|r| r.horizon_steps == n).collect();
            let t: Vec<f64> = at.iter().filter_map(|r| warm_time(r, name)).collect();
            let v: Vec<f64> = at
                .iter()
                .filter_map(|r| {
                    r.peer_verified.get(name).copied().or_else(|| {
                        BackendKind::named(name).and_then(|k| r.backend_verified.get(&k).copied())
                    })
                })
                .filter(|v| v.is_finite())
                .collect();
            if t.is_empty() {
                let _ = write!(s, " – |");
            } else {
                let share = v.iter().sum::<f64>() / v.len().max(1) as f64;
                let _ = write!(s, " {} ({:.0} %) |", fmt_t(median(&t)), 100.0 * share);
            }
        }
        s.push('\n');
    }
}

/// The growth exponents, cold and warm, per peer or backend.
fn exponents_table(s: &mut String, c: &PeerComparison, ns: &[usize], names: &[String]) {
    let _ = writeln!(s, "\nGrowth exponents p of time ∝ N^p (least squares over N = {ns:?}; cold: median over each N's cases, warm: median over each N's loops):\n");
    let _ = writeln!(s, "| peer or backend | cold | warm |");
    let _ = writeln!(s, "|---|---|---|");
    for name in names {
        let f = |m: &BTreeMap<String, f64>| {
            m.get(name)
                .filter(|v| v.is_finite())
                .map_or_else(|| "–".into(), |v| format!("{v:.2}"))
        };
        let _ = writeln!(
            s,
            "| {name} | {} | {} |",
            f(&c.cold_exponents),
            f(&c.warm_exponents)
        );
    }
}

/// A table's header: `first`, then a column per N.
fn head(s: &mut String, ns: &[usize], first: &str) {
    let _ = write!(s, "| {first} |");
    for n in ns {
        let _ = write!(s, " N = {n} |");
    }
    let _ = write!(s, "\n|---|");
    for _ in ns {
        let _ = write!(s, "---|");
    }
    s.push('\n');
}

/// What bench.md leads with: the targets against the best verified peer and the ratios per N.
pub fn lead(c: &PeerComparison) -> String {
    let mut s = String::new();
    let ns = c.ns();
    targets_table(&mut s, c, &ns);
    let _ = writeln!(
        s,
        "\nThe best verified peer's time ÷ the backend's (median of per-case or per-loop ratios; > 1: the backend is faster), and how often each peer is the best:\n"
    );
    head(&mut s, &ns, "ratio");
    for k in [BackendKind::SQP, BackendKind::LBFGS] {
        ratio_row(
            &mut s,
            &ns,
            &format!("{k} cold"),
            per_n(
                &c.cold,
                |r| r.horizon_steps,
                |r| Some(r.best_peer_s? / r.backend_s.get(&k)?),
            ),
        );
    }
    for k in [BackendKind::SQP, BackendKind::LBFGS] {
        ratio_row(
            &mut s,
            &ns,
            &format!("{k} warm"),
            per_n(
                &c.warm,
                |r| r.horizon_steps,
                |r| Some(r.best_peer_s? / r.backend_s.get(&k)?),
            ),
        );
    }
    ratio_row(
        &mut s,
        &ns,
        "sqp-rti warm vs sqp-hpipm-rti",
        per_n(
            &c.warm,
            |r| r.horizon_steps,
            |r| Some(r.peer_s.get(RTI_PEER)? / r.backend_s.get(&BackendKind::SQP_RTI)?),
        ),
    );
    best_peer_row(&mut s, c, &ns);
    s
}

/// The targets against the best verified peer: one row each, a value per N and the verdict.
fn targets_table(s: &mut String, c: &PeerComparison, ns: &[usize]) {
    let _ = writeln!(
        s,
        "Against the best verified peer (CasADi's solvers at their best on the fine-step problems; per case and loop the fastest peer whose answer the harness verifies is the reference; IPOPT at tol 1e-10 is the oracle, not a peer at its best; details under \"Peers at their best\"). The targets, ratios measured in this run at matched accuracy (medians over cases or loops):\n"
    );
    let _ = write!(s, "| target | required |");
    for n in ns {
        let _ = write!(s, " N = {n} |");
    }
    let _ = write!(s, " met |\n|---|---|");
    for _ in ns {
        let _ = write!(s, "---|");
    }
    let _ = writeln!(s, "---|");
    for (what, rows, met) in grouped(&c.targets) {
        let _ = write!(s, "| {what} | {} |", rows[0].required);
        for n in ns {
            let v = rows
                .iter()
                .find(|r| r.n == Some(*n) || (r.n.is_none() && ns.last() == Some(n)))
                .and_then(|r| r.value);
            let _ = write!(s, " {} |", v.map_or("–".into(), |v| format!("{v:.2}")));
        }
        let _ = writeln!(s, " {} |", fmt_met(met));
    }
}

/// One row of the ratios table: `label`, then the ratio of `v` at each N ("–" when missing).
fn ratio_row(s: &mut String, ns: &[usize], label: &str, v: Vec<(usize, f64)>) {
    let _ = write!(s, "| {label} |");
    for &n in ns {
        let r = v
            .iter()
            .find(|(m, _)| *m == n)
            .map_or(f64::NAN, |(_, r)| *r);
        let _ = write!(
            s,
            " {} |",
            if r.is_finite() {
                format!("{r:.2}×")
            } else {
                "–".into()
            }
        );
    }
    s.push('\n');
}

/// The last row of the ratios table: per N, how often each peer is the best (cold cases / warm
/// loops).
fn best_peer_row(s: &mut String, c: &PeerComparison, ns: &[usize]) {
    let _ = write!(s, "| best peer (cold: cases; warm: loops) |");
    for &n in ns {
        let mut count: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
        for r in c.cold.iter().filter(|r| r.horizon_steps == n) {
            count
                .entry(r.best_peer.as_deref().unwrap_or("none"))
                .or_default()
                .0 += 1;
        }
        for r in c.warm.iter().filter(|r| r.horizon_steps == n) {
            count
                .entry(r.best_peer.as_deref().unwrap_or("none"))
                .or_default()
                .1 += 1;
        }
        let txt = count
            .iter()
            .map(|(k, (a, b))| format!("{k} {a}/{b}"))
            .collect::<Vec<_>>()
            .join(", ");
        let _ = write!(s, " {txt} |");
    }
    s.push('\n');
}
