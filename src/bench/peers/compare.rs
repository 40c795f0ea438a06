//! The comparison: each peer held at its matched tolerance, the backends' closed loops over the
//! peers' loops, the fastest verified peer per case and loop, exponents and targets.

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::BackendKind;

use super::file::{
    judge, load_fine, read_all, template, verified_run, warm_median, FineProblem, PeerRun,
    PeersFile, VerifiedCold, WarmLoopFile,
};
use super::{LOOP_BACKENDS, PEER_NAMES};
use crate::actor::Controller;
use crate::bench::fine::fit_exponent;
use crate::error::HarnessError;
use crate::model::euler_step;
use crate::results::bench::FineCase;
use crate::results::peers::{
    cold_time, per_n, series, warm_time, PeerCase, PeerComparison, PeerLoop, PeerSummary,
    PeerTarget, OPEN_PANOC, RTI_PEER,
};
use crate::runner::{Stepper, StepperOptions};

/// A peer that ran, held at one of its runs: its name, that run and the run's verified cold
/// answers.
type Held<'a> = (&'a str, &'a PeerRun, VerifiedCold);

/// A closed loop of the peer script: (controller, N, start index).
type LoopKey = (Controller, usize, usize);

/// Reads the peer script's answers, verifies them, runs the backends' closed loops over the same
/// loops and sets everything side by side. `sweep` holds the backends' cold solves of the same
/// fine-step cases.
pub fn compare(
    paths: &[&Path],
    fine_path: &Path,
    sweep: &[FineCase],
    tail_n120: Option<f64>,
) -> Result<PeerComparison, HarnessError> {
    let fine = load_fine(fine_path)?;
    let file = read_all(paths, &fine)?;
    let (peers, held) = hold(&file, &fine);
    // cold: per case
    let cold = sweep.iter().map(|c| cold_row(c, &held)).collect();
    // warm: the loops of the script, the backends over the same loops
    let mut warm: Vec<PeerLoop> = Vec::new();
    for key in loop_keys(&held) {
        warm.push(warm_row(&held, &fine, &file.warm_starts, key)?);
    }
    let mut cmp = PeerComparison {
        about: file.about,
        versions: file.versions,
        warm_starts: file.warm_starts,
        peers,
        cold,
        warm,
        cold_exponents: BTreeMap::new(),
        warm_exponents: BTreeMap::new(),
        targets: vec![],
    };
    exponents(&mut cmp);
    cmp.targets = targets(&cmp, tail_n120);
    Ok(cmp)
}

/// One case of the sweep, cold: every held peer's answer, OpEn's PANOC as the sweep timed it,
/// and the fastest verified of them.
fn cold_row(c: &FineCase, held: &[Held]) -> PeerCase {
    let mut row = PeerCase {
        case: c.case,
        controller: c.controller,
        horizon_steps: c.horizon_steps,
        peer_s: BTreeMap::new(),
        peer_verified: BTreeMap::new(),
        peer_gap: BTreeMap::new(),
        peer_iterations: BTreeMap::new(),
        best_peer: None,
        best_peer_s: None,
        backend_s: c.median_s.clone(),
        backend_verified: c.verified.clone(),
    };
    for (name, _, v) in held {
        if let Some(&(ok, gap, t)) = v.cases.get(&c.case) {
            row.peer_s.insert(name.to_string(), t);
            row.peer_verified.insert(name.to_string(), ok);
            row.peer_gap.insert(name.to_string(), gap);
            row.peer_iterations.insert(
                name.to_string(),
                v.iterations.get(&c.case).copied().unwrap_or(-1),
            );
        }
    }
    if let (Some(&t), Some(&ok)) = (
        c.median_s.get(&BackendKind::PANOC),
        c.verified.get(&BackendKind::PANOC),
    ) {
        row.peer_s.insert(OPEN_PANOC.into(), t);
        row.peer_verified.insert(OPEN_PANOC.into(), ok);
        row.peer_gap
            .insert(OPEN_PANOC.into(), c.rel_error[&BackendKind::PANOC]);
        row.peer_iterations.insert(
            OPEN_PANOC.into(),
            c.iterations
                .get(&BackendKind::PANOC)
                .map_or(-1, |&i| i as i64),
        );
    }
    if let Some((n, t)) = fastest(&row.peer_s, &row.peer_verified, |_| true) {
        row.best_peer = Some(n);
        row.best_peer_s = Some(t);
    }
    row
}

/// The closed loops of the held runs, each once, ordered by N, controller and start.
fn loop_keys(held: &[Held]) -> Vec<LoopKey> {
    let mut keys: Vec<LoopKey> = held
        .iter()
        .flat_map(|(_, r, _)| {
            r.warm
                .iter()
                .map(|l| (l.controller, l.horizon_steps, l.start))
        })
        .collect();
    keys.sort_by_key(|k| (k.1, k.0, k.2));
    keys.dedup();
    keys
}

/// One closed loop: every held peer's steps judged, the backends over the same loop from
/// `starts[start]`, and the fastest fully verified peer (the real-time iteration left out).
fn warm_row(
    held: &[Held],
    fine: &[FineProblem],
    starts: &[[f64; 3]],
    (controller, n, start): LoopKey,
) -> Result<PeerLoop, HarnessError> {
    let tpl = template(fine, controller, n).expect("checked in read_peers");
    let mut row = PeerLoop {
        controller,
        horizon_steps: n,
        start,
        peer_s: BTreeMap::new(),
        peer_verified: BTreeMap::new(),
        best_peer: None,
        best_peer_s: None,
        backend_s: BTreeMap::new(),
        backend_verified: BTreeMap::new(),
    };
    for (name, r, _) in held {
        let Some(l) = r
            .warm
            .iter()
            .find(|l| l.controller == controller && l.horizon_steps == n && l.start == start)
        else {
            continue;
        };
        let (t, share) = peer_loop(tpl, l);
        row.peer_s.insert(name.to_string(), t);
        row.peer_verified.insert(name.to_string(), share);
    }
    let s0 = starts[start];
    for k in LOOP_BACKENDS {
        let (t, share) = backend_loop(k, tpl, s0, n)?;
        row.backend_s.insert(k, t);
        row.backend_verified.insert(k, share);
    }
    row.peer_s
        .insert(OPEN_PANOC.into(), row.backend_s[&BackendKind::PANOC]);
    row.peer_verified
        .insert(OPEN_PANOC.into(), row.backend_verified[&BackendKind::PANOC]);
    let all_ok: BTreeMap<String, bool> = row
        .peer_verified
        .iter()
        .map(|(k, v)| (k.clone(), *v >= 1.0))
        .collect();
    if let Some((name, t)) = fastest(&row.peer_s, &all_ok, |n| n != RTI_PEER) {
        row.best_peer = Some(name);
        row.best_peer_s = Some(t);
    }
    Ok(row)
}

/// A peer's loop `l` judged on the problem of `tpl` moved to each step's state: (median warm
/// step, share of the steps with actions verified; NaN when there are none).
fn peer_loop(tpl: &FineProblem, l: &WarmLoopFile) -> (f64, f64) {
    let times: Vec<f64> = l
        .steps
        .iter()
        .map(|s| s.time_s.unwrap_or(f64::NAN))
        .collect();
    let mut problem = tpl.file.problem();
    let (mut ok, mut seen) = (0usize, 0usize);
    for s in l.steps.iter().filter(|s| s.actions.is_some()) {
        problem.set_state(s.state);
        seen += 1;
        ok += usize::from(judge(&problem, s.actions.as_deref(), s.objective).0);
    }
    let share = if seen == 0 {
        f64::NAN
    } else {
        ok as f64 / seen as f64
    };
    (warm_median(&times), share)
}

/// Each peer of `file` summarised and held at the loosest tolerance whose cold answers all
/// verify (else the tightest tried): the summaries and, per peer that ran, its held run.
fn hold<'a>(file: &'a PeersFile, fine: &[FineProblem]) -> (Vec<PeerSummary>, Vec<Held<'a>>) {
    let mut peers = Vec::new();
    // per peer: the run it is held at
    let mut held: Vec<Held> = Vec::new();
    for name in PEER_NAMES {
        if !file.peers.iter().any(|p| p.name == name) {
            peers.push(PeerSummary {
                name: name.into(),
                solver: "–".into(),
                formulation: "–".into(),
                qpsol: None,
                options: serde_json::Value::Null,
                tolerance_option: None,
                missing: Some("not in the peer script's output".into()),
                tried: vec![],
                matched: None,
                all_verified: false,
            });
        }
    }
    for p in &file.peers {
        let mut s = PeerSummary {
            name: p.name.clone(),
            solver: p.solver.clone(),
            formulation: p.formulation.clone(),
            qpsol: p.qpsol.clone(),
            options: p.options.clone(),
            tolerance_option: p.tolerance_option.clone(),
            missing: (!p.available)
                .then(|| p.missing.clone().unwrap_or_else(|| "unavailable".into())),
            tried: vec![],
            matched: None,
            all_verified: false,
        };
        if p.available && s.missing.is_none() && p.runs.is_empty() {
            s.missing = Some("no runs in the peer script's output".into());
        }
        if s.missing.is_none() {
            let mut verified: Vec<(usize, VerifiedCold)> = p
                .runs
                .iter()
                .enumerate()
                .map(|(j, r)| (j, verified_run(&p.name, r, fine)))
                .collect();
            for (_, v) in &verified {
                let ok = v.cases.values().filter(|c| c.0).count();
                s.tried.push((v.tolerance, ok, v.cases.len()));
            }
            // loosest first; a run without cold answers (the real-time iteration) is held as is
            verified.sort_by(|a, b| {
                b.1.tolerance
                    .unwrap_or(0.0)
                    .total_cmp(&a.1.tolerance.unwrap_or(0.0))
            });
            let pick = verified
                .iter()
                .position(|(_, v)| !v.cases.is_empty() && v.cases.values().all(|c| c.0));
            let idx = match pick {
                Some(i) => {
                    s.matched = verified[i].1.tolerance;
                    s.all_verified = true;
                    i
                }
                None => verified.len() - 1,
            };
            let (j, v) = verified.swap_remove(idx);
            held.push((p.name.as_str(), &p.runs[j], v));
        }
        peers.push(s);
    }
    (peers, held)
}

/// The tolerance each peer that ran is held at (`name=tol`, `name=none` for the real-time
/// iteration), from the peer script's cold answers: what its closed loops are then run at.
pub fn held_tolerances(paths: &[&Path], fine_path: &Path) -> Result<Vec<String>, HarnessError> {
    let fine = load_fine(fine_path)?;
    let file = read_all(paths, &fine)?;
    let (_, held) = hold(&file, &fine);
    Ok(held
        .iter()
        .map(|(name, r, _)| {
            format!(
                "{name}={}",
                r.tolerance
                    .map_or_else(|| "none".into(), |t| format!("{t:e}"))
            )
        })
        .collect())
}

/// The fastest of `times` whose entry in `ok` is true and whose name passes `keep`.
fn fastest(
    times: &BTreeMap<String, f64>,
    ok: &BTreeMap<String, bool>,
    keep: impl Fn(&str) -> bool,
) -> Option<(String, f64)> {
    times
        .iter()
        .filter(|(n, t)| keep(n) && ok.get(*n) == Some(&true) && t.is_finite())
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(n, t)| (n.clone(), *t))
}

/// One backend's closed loop: N steps of δ = h on the Euler model from `start`, warm-started
/// from the shifted previous solution (the first step cold); (median warm step, share verified).
fn backend_loop(
    kind: BackendKind,
    tpl: &FineProblem,
    start: [f64; 3],
    n: usize,
) -> Result<(f64, f64), HarnessError> {
    let mut st = Stepper::with_problem(tpl.file.problem(), &StepperOptions::defaults(kind))?;
    let h = tpl.file.spec.pred_step;
    let mut s = start;
    let (mut times, mut ok) = (Vec::with_capacity(n), 0usize);
    for _ in 0..n {
        let step = st.step(s);
        times.push(step.judged.time_s);
        ok += usize::from(step.judged.verified());
        s = euler_step(s, step.action, h);
    }
    Ok((warm_median(&times), ok as f64 / n.max(1) as f64))
}

fn exponents(c: &mut PeerComparison) {
    for name in series(c) {
        if name != RTI_PEER && name != BackendKind::SQP_RTI.name() {
            let pts = per_n(&c.cold, |r| r.horizon_steps, |r| cold_time(r, &name));
            c.cold_exponents.insert(name.clone(), fit_exponent(&pts));
        }
        let pts = per_n(&c.warm, |r| r.horizon_steps, |r| warm_time(r, &name));
        if pts.iter().any(|p| p.1.is_finite()) {
            c.warm_exponents.insert(name, fit_exponent(&pts));
        }
    }
}

/// sqp cold ≥ 3× the best peer's cold solve.
pub const COLD_VS_BEST: f64 = 3.0;
/// sqp warm step ≥ 10× the best peer's warm step.
pub const WARM_VS_BEST: f64 = 10.0;
/// sqp-rti step ≥ 10× one warm `sqpmethod` + HPIPM iteration.
pub const RTI_VS_HPIPM: f64 = 10.0;
/// lbfgs warm step ≥ 1× the best peer's at N = 120.
pub const LBFGS_WARM_VS_BEST: f64 = 1.0;
/// lbfgs's warm growth exponent at most this.
pub const LBFGS_MAX_EXPONENT: f64 = 1.2;
/// sqp's closed-loop p99 / p50 at N = 120 at most this.
pub const SQP_MAX_TAIL: f64 = 4.0;

/// What a target of the peers' comparison measures, per N.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// The best verified peer's cold solve ÷ the backend's (median of per-case ratios).
    ColdVsBestPeer,
    /// The best verified peer's warm step ÷ the backend's (median of per-loop ratios).
    WarmVsBestPeer,
    /// One warm `sqpmethod` + HPIPM iteration ÷ the backend's warm step.
    WarmVsRtiPeer,
    /// The exponent p of the backend's warm step ∝ N^p over every N (at the largest N).
    WarmGrowthExponent,
    /// The backend's closed-loop p99 ÷ p50 step (MPC, the fine-step closed loop).
    ClosedLoopTail,
}

/// A bound on a metric.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bound {
    /// The metric at least this.
    AtLeast(f64),
    /// The metric at most this.
    AtMost(f64),
}

/// One target: the backend, what is measured, at which N (None: at every N), the bound, and
/// the target's text as the bench writes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetSpec {
    /// The backend measured.
    pub backend: BackendKind,
    /// What is measured.
    pub metric: Metric,
    /// The one N it is judged at (None: every N measured).
    pub n: Option<usize>,
    /// The bound.
    pub bound: Bound,
    /// Its text.
    pub what: &'static str,
}

/// The targets against the peers, in the order of bench.json and bench.md.
pub const PEER_TARGETS: [TargetSpec; 6] = [
    TargetSpec {
        backend: BackendKind::SQP,
        metric: Metric::ColdVsBestPeer,
        n: None,
        bound: Bound::AtLeast(COLD_VS_BEST),
        what: "sqp cold / best verified peer's cold (median of per-case ratios)",
    },
    TargetSpec {
        backend: BackendKind::SQP,
        metric: Metric::WarmVsBestPeer,
        n: None,
        bound: Bound::AtLeast(WARM_VS_BEST),
        what: "sqp warm step / best verified peer's warm step (median of per-loop ratios)",
    },
    TargetSpec {
        backend: BackendKind::SQP_RTI,
        metric: Metric::WarmVsRtiPeer,
        n: None,
        bound: Bound::AtLeast(RTI_VS_HPIPM),
        what: "sqp-rti step / one warm sqpmethod + HPIPM iteration (median of per-loop ratios)",
    },
    TargetSpec {
        backend: BackendKind::LBFGS,
        metric: Metric::WarmVsBestPeer,
        n: Some(120),
        bound: Bound::AtLeast(LBFGS_WARM_VS_BEST),
        what: "lbfgs warm step / best verified peer's warm step, N = 120",
    },
    TargetSpec {
        backend: BackendKind::LBFGS,
        metric: Metric::WarmGrowthExponent,
        n: None,
        bound: Bound::AtMost(LBFGS_MAX_EXPONENT),
        what: "lbfgs warm step growth exponent over N = ",
    },
    TargetSpec {
        backend: BackendKind::SQP,
        metric: Metric::ClosedLoopTail,
        n: Some(120),
        bound: Bound::AtMost(SQP_MAX_TAIL),
        what: "sqp closed-loop p99 / p50 (MPC, 20 s episodes, the fine-step closed loop)",
    },
];

/// The targets of [`PEER_TARGETS`] judged on the comparison; `tail_n120` is sqp's closed-loop
/// p99 / p50 at N = 120 (None without the closed loops).
fn targets(c: &PeerComparison, tail_n120: Option<f64>) -> Vec<PeerTarget> {
    PEER_TARGETS
        .iter()
        .map(|t| judge_target(t, measure_target(c, t, tail_n120), &c.ns()))
        .collect()
}

/// The values of a target's metric per N.
fn measure_target(
    c: &PeerComparison,
    t: &TargetSpec,
    tail_n120: Option<f64>,
) -> BTreeMap<usize, f64> {
    let mut values = match t.metric {
        Metric::ColdVsBestPeer => ratio_cold(c, t.backend),
        Metric::WarmVsBestPeer => ratio_warm(c, t.backend, &|r| r.best_peer_s),
        Metric::WarmVsRtiPeer => ratio_warm(c, t.backend, &|r| r.peer_s.get(RTI_PEER).copied()),
        Metric::WarmGrowthExponent => {
            let p = c
                .warm_exponents
                .get(t.backend.name())
                .copied()
                .unwrap_or(f64::NAN);
            c.ns().last().map(|&n| (n, p)).into_iter().collect()
        }
        Metric::ClosedLoopTail => tail_n120.map(|v| (120, v)).into_iter().collect(),
    };
    if let Some(n) = t.n {
        values.retain(|k, _| *k == n);
    }
    values
}

/// A target's row: its text, the bound in words and whether the values meet it (None: not
/// judged). At every N, the ratios must all meet it (unjudged when none is finite); at one N,
/// that N's value; an exponent, when it is finite.
fn judge_target(t: &TargetSpec, values: BTreeMap<usize, f64>, ns: &[usize]) -> PeerTarget {
    let meets = |v: f64| match t.bound {
        Bound::AtLeast(r) => v >= r,
        Bound::AtMost(r) => v <= r,
    };
    let required = match (t.bound, t.n) {
        (Bound::AtLeast(r), None) => format!("≥ {r}× at every N"),
        (Bound::AtLeast(r), Some(_)) => format!("≥ {r}×"),
        (Bound::AtMost(r), _) => format!("≤ {r}"),
    };
    let met = match (t.n, t.metric) {
        (Some(n), _) => values.get(&n).map(|v| meets(*v)),
        (None, Metric::WarmGrowthExponent) => values
            .values()
            .next()
            .and_then(|v| v.is_finite().then(|| meets(*v))),
        (None, _) => (!values.is_empty() && values.values().any(|v| v.is_finite()))
            .then(|| values.values().all(|v| meets(*v))),
    };
    let what = match t.metric {
        Metric::WarmGrowthExponent => format!("{}{ns:?}", t.what),
        _ => t.what.to_string(),
    };
    PeerTarget {
        what,
        required,
        met,
        values,
    }
}

/// Per N: the median over the cases of the best verified peer's cold solve ÷ backend `k`'s.
fn ratio_cold(c: &PeerComparison, k: BackendKind) -> BTreeMap<usize, f64> {
    per_n(
        &c.cold,
        |r| r.horizon_steps,
        |r| {
            let t = *r.backend_s.get(&k)?;
            Some(r.best_peer_s? / t)
        },
    )
    .into_iter()
    .collect()
}

/// Per N: the median over the loops of the `reference` warm step ÷ backend `k`'s.
fn ratio_warm(
    c: &PeerComparison,
    k: BackendKind,
    reference: &dyn Fn(&PeerLoop) -> Option<f64>,
) -> BTreeMap<usize, f64> {
    per_n(
        &c.warm,
        |r| r.horizon_steps,
        |r| {
            let t = *r.backend_s.get(&k)?;
            Some(reference(r)? / t)
        },
    )
    .into_iter()
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table's targets judged on the reference bench's stored comparison are the targets it
    /// stored (texts, bounds, values and verdicts), and a value moved past a bound flips it.
    #[test]
    fn the_target_table_reproduces_the_reference_bench() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/reports/reference/bench/bench.json"
        );
        let b: crate::results::bench::Bench = crate::input::read_json(Path::new(path)).unwrap();
        let stored = b
            .fine
            .and_then(|f| f.peers)
            .expect("the reference bench has peers");
        let tail = stored.targets[5].values.get(&120).copied();
        let mut c = stored.clone();
        c.targets.clear();
        let again = targets(&c, tail);
        assert_eq!(again.len(), PEER_TARGETS.len());
        for (a, s) in again.iter().zip(&stored.targets) {
            assert_eq!((&a.what, &a.required, a.met), (&s.what, &s.required, s.met));
            assert_eq!(a.values.len(), s.values.len(), "{}", a.what);
            for ((n, v), (m, w)) in a.values.iter().zip(&s.values) {
                assert_eq!(n, m);
                assert!(
                    v == w || (v.is_nan() && w.is_nan()),
                    "{}: {v} vs {w}",
                    a.what
                );
            }
        }
        let far = targets(&c, Some(SQP_MAX_TAIL * 2.0));
        assert_eq!(far[5].met, Some(false));
        assert_eq!(targets(&c, None)[5].met, None);
    }
}
