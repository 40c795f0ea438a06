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
    OPEN_PANOC, RTI_PEER,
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
    cmp.targets = super::targets::targets(&cmp, tail_n120);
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
