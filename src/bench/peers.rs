//! The peers at their best: CasADi's solvers (`benches/peers/peers.py`: IPOPT single and
//! multiple shooting, fatrop, `sqpmethod` with HPIPM or DAQP, alpaqa) and OpEn's PANOC, each
//! judged by the harness's own verification, set against the backends.
//!
//! The peer script writes every peer's answers at each tolerance of its grid: cold solves from
//! zero of the fine-step cases, and closed loops warm-started from the shifted previous solution.
//! Here every answer is verified ([`mpcrl_solvers::verify`], relative stationarity 1e-6, the
//! claimed objective equal to the harness's), each peer is held at the loosest of its
//! tolerances whose cold answers all verify (its *matched* tolerance), and per case the fastest
//! verified peer is the reference of the ratios. An answer that does not verify is a failure.

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::{relative_gap, verify, BackendKind, Nlp, DEFAULT_STATIONARITY_TOL};
use serde::{Deserialize, Serialize};

use crate::actor::{ActorProblem, Controller};
use crate::error::HarnessError;
use crate::input::InputError;
use crate::model::euler_step;
use crate::problem::{ProblemFile, RawProblem};
use crate::runner::{Stepper, StepperOptions};
use crate::stats::median;

use super::fine::{fit_exponent, FineCase};

/// The peers the script must supply: a peer missing from the file, or marked unavailable, is
/// reported as missing (and fails the bench under CI).
pub const PEER_NAMES: [&str; 7] = [
    "ipopt-ss",
    "ipopt-ms",
    "fatrop",
    "sqp-hpipm",
    "sqp-hpipm-rti",
    "sqp-daqp",
    "alpaqa",
];

/// The peer that is one real-time iteration (`sqpmethod` + HPIPM, `max_iter = 1`): set against
/// sqp-rti, never a reference of the converged solves.
pub const RTI_PEER: &str = "sqp-hpipm-rti";

/// The harness's own peer, OpEn's PANOC, timed by the harness (cold at its defaults, as in the
/// fine-step table; warm in the same loops as the CasADi peers).
pub const OPEN_PANOC: &str = "panoc (OpEn)";

/// The backends set against the peers in the closed loops.
pub const LOOP_BACKENDS: [BackendKind; 4] = [
    BackendKind::SQP,
    BackendKind::SQP_RTI,
    BackendKind::LBFGS,
    BackendKind::PANOC,
];

// ---- the peer script's file ----------------------------------------------------------------

#[derive(Deserialize)]
struct PeersFile {
    #[serde(default)]
    about: String,
    #[serde(default)]
    versions: BTreeMap<String, String>,
    #[serde(default)]
    warm_starts: Vec<[f64; 3]>,
    peers: Vec<PeerEntry>,
}

#[derive(Deserialize)]
struct PeerEntry {
    name: String,
    solver: String,
    formulation: String,
    #[serde(default)]
    qpsol: Option<String>,
    #[serde(default)]
    options: serde_json::Value,
    #[serde(default)]
    tolerance_option: Option<String>,
    available: bool,
    #[serde(default)]
    missing: Option<String>,
    #[serde(default)]
    runs: Vec<PeerRun>,
}

#[derive(Deserialize)]
struct PeerRun {
    tolerance: Option<f64>,
    #[serde(default)]
    cold: Vec<ColdAnswer>,
    #[serde(default)]
    warm: Vec<WarmLoopFile>,
}

#[derive(Deserialize)]
struct ColdAnswer {
    case: usize,
    median_s: Option<f64>,
    #[serde(default)]
    iterations: Option<i64>,
    objective: Option<f64>,
    actions: Option<Vec<[Option<f64>; 2]>>,
}

#[derive(Deserialize)]
struct WarmLoopFile {
    controller: Controller,
    horizon_steps: usize,
    start: usize,
    steps: Vec<WarmStepFile>,
}

#[derive(Deserialize)]
struct WarmStepFile {
    time_s: Option<f64>,
    state: [f64; 3],
    objective: Option<f64>,
    actions: Option<Vec<[Option<f64>; 2]>>,
}

// ---- the comparison ---------------------------------------------------------------------

/// One peer: what it is, the tolerances tried and the one it is held at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerSummary {
    /// Name (`ipopt-ss`, `fatrop`, …).
    pub name: String,
    /// The CasADi plugin (`ipopt`, `fatrop`, `sqpmethod`, `alpaqa`).
    pub solver: String,
    /// `single-shooting` or `multiple-shooting`.
    pub formulation: String,
    /// The QP solver of an SQP peer.
    pub qpsol: Option<String>,
    /// The solver's options as the script set them (without the tolerance).
    pub options: serde_json::Value,
    /// The option the tolerance grid sets.
    pub tolerance_option: Option<String>,
    /// Why the peer is missing (None: it ran).
    pub missing: Option<String>,
    /// Per tolerance tried: (tolerance, cold answers verified, cold answers).
    pub tried: Vec<(Option<f64>, usize, usize)>,
    /// The loosest tolerance whose cold answers all verify (None: none does, or the peer is
    /// one iteration).
    pub matched: Option<f64>,
    /// Whether [`PeerSummary::matched`] was found (the rows below are at it), else the rows are
    /// at the tightest tolerance tried and its unverified answers count as failures.
    pub all_verified: bool,
}

/// One fine-step case, cold from zero: every peer and backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerCase {
    /// Case index in the fine-step file.
    pub case: usize,
    /// Controller.
    pub controller: Controller,
    /// N.
    pub horizon_steps: usize,
    /// Median cold solve per peer at its matched tolerance [s] (None: missing).
    pub peer_s: BTreeMap<String, f64>,
    /// The harness's verdict per peer.
    pub peer_verified: BTreeMap<String, bool>,
    /// Relative gap of each peer's objective to the oracle's best.
    pub peer_gap: BTreeMap<String, f64>,
    /// Iterations each peer reported (−1: not reported).
    pub peer_iterations: BTreeMap<String, i64>,
    /// The fastest verified peer (None: no peer verified).
    pub best_peer: Option<String>,
    /// Its time [s].
    pub best_peer_s: Option<f64>,
    /// The backends' median cold solve [s] (from the fine-step sweep).
    pub backend_s: BTreeMap<BackendKind, f64>,
    /// The backends' verdicts.
    pub backend_verified: BTreeMap<BackendKind, bool>,
}

/// One closed loop (N steps of δ = h from a start), every peer and backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerLoop {
    /// Controller.
    pub controller: Controller,
    /// N.
    pub horizon_steps: usize,
    /// Start index (of the script's warm starts).
    pub start: usize,
    /// Median warm step per peer (the first, cold step left out) [s].
    pub peer_s: BTreeMap<String, f64>,
    /// Share of the peer's sampled steps the harness verified.
    pub peer_verified: BTreeMap<String, f64>,
    /// The fastest peer whose sampled steps all verified, but the real-time iteration.
    pub best_peer: Option<String>,
    /// Its median warm step [s].
    pub best_peer_s: Option<f64>,
    /// Median warm step per backend [s].
    pub backend_s: BTreeMap<BackendKind, f64>,
    /// Share of the backend's steps the harness verified.
    pub backend_verified: BTreeMap<BackendKind, f64>,
}

/// A target of the comparison at one N.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerTarget {
    /// What.
    pub what: String,
    /// The bound.
    pub required: String,
    /// The measured value per N (NaN: not measurable).
    pub values: BTreeMap<usize, f64>,
    /// Whether every N meets it (None: nothing measured).
    pub met: Option<bool>,
}

/// The peers against the backends, at matched accuracy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerComparison {
    /// The script's `about`.
    pub about: String,
    /// The script's versions (CasADi, Python, platform).
    pub versions: BTreeMap<String, String>,
    /// The starts of the closed loops.
    pub warm_starts: Vec<[f64; 3]>,
    /// The peers.
    pub peers: Vec<PeerSummary>,
    /// Cold solves per fine-step case.
    pub cold: Vec<PeerCase>,
    /// Closed loops.
    pub warm: Vec<PeerLoop>,
    /// Fitted p of time ∝ N^p: cold (median over each N's cases) and warm (median over each
    /// N's loops), per peer and backend.
    pub cold_exponents: BTreeMap<String, f64>,
    /// See [`PeerComparison::cold_exponents`].
    pub warm_exponents: BTreeMap<String, f64>,
    /// The targets at every N.
    pub targets: Vec<PeerTarget>,
}

impl PeerComparison {
    /// The peers that did not run.
    pub fn missing(&self) -> Vec<(&str, &str)> {
        self.peers
            .iter()
            .filter_map(|p| p.missing.as_deref().map(|m| (p.name.as_str(), m)))
            .collect()
    }

    /// The horizons of the cases.
    pub fn ns(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self.cold.iter().map(|c| c.horizon_steps).collect();
        v.extend(self.warm.iter().map(|l| l.horizon_steps));
        v.sort_unstable();
        v.dedup();
        v
    }
}

/// A fine-step case as the comparison needs it.
pub struct FineProblem {
    /// The validated problem.
    pub file: ProblemFile,
    /// The oracle's best objective.
    pub best: f64,
}

#[derive(Deserialize)]
struct FineFileCase {
    problem: RawProblem,
    best_objective: f64,
}

#[derive(Deserialize)]
struct FineFile {
    cases: Vec<FineFileCase>,
}

/// Reads the fine-step cases (`fine_cases.json`).
pub fn load_fine(path: &Path) -> Result<Vec<FineProblem>, HarnessError> {
    let text = crate::input::read_text(path)?;
    let all: FineFile = crate::input::parse_json(&path.display().to_string(), &text)?;
    all.cases
        .into_iter()
        .enumerate()
        .map(|(i, c)| {
            let file = ProblemFile::validate(&format!("{} case {i}", path.display()), c.problem)?;
            Ok(FineProblem {
                file,
                best: c.best_objective,
            })
        })
        .collect()
}

/// The harness's verdict on actions `actions` claimed to give `objective` for `problem`: verified,
/// and the objective the harness evaluates there.
pub fn judge(
    problem: &ActorProblem,
    actions: Option<&[[Option<f64>; 2]]>,
    objective: Option<f64>,
) -> (bool, f64) {
    let n = problem.dim();
    let Some(a) = actions else {
        return (false, f64::NAN);
    };
    let x: Vec<f64> = a
        .iter()
        .flat_map(|p| [p[0].unwrap_or(f64::NAN), p[1].unwrap_or(f64::NAN)])
        .collect();
    if x.len() != n {
        return (false, f64::NAN);
    }
    let (mut g, mut pt) = (vec![0.0; n], vec![0.0; n]);
    let v = verify(
        problem,
        &x,
        objective.unwrap_or(f64::NAN),
        DEFAULT_STATIONARITY_TOL,
        &mut g,
        &mut pt,
    );
    (v.verified, v.objective)
}

/// One peer's cold answers verified: per case (verified, gap to the oracle, time).
pub struct VerifiedCold {
    /// Peer name.
    pub peer: String,
    /// Tolerance.
    pub tolerance: Option<f64>,
    /// Per case index: (verified, relative gap to the oracle's best, median time [s]).
    pub cases: BTreeMap<usize, (bool, f64, f64)>,
    /// Per case index: the iterations reported (−1: none).
    pub iterations: BTreeMap<usize, i64>,
}

/// Reads a peers file and verifies every cold answer against `fine` (the test's entry point and
/// the first half of [`compare`]). Errors name the file and field.
pub fn verify_cold(path: &Path, fine: &[FineProblem]) -> Result<Vec<VerifiedCold>, HarnessError> {
    let file = read_peers(path, fine)?;
    let mut out = Vec::new();
    for p in file.peers.iter().filter(|p| p.available) {
        for r in &p.runs {
            out.push(verified_run(&p.name, r, fine));
        }
    }
    Ok(out)
}

fn verified_run(name: &str, r: &PeerRun, fine: &[FineProblem]) -> VerifiedCold {
    let mut cases = BTreeMap::new();
    let mut iterations = BTreeMap::new();
    for a in &r.cold {
        iterations.insert(a.case, a.iterations.unwrap_or(-1));
        let f = &fine[a.case];
        let (ok, obj) = judge(&f.file.problem(), a.actions.as_deref(), a.objective);
        let t = a.median_s.unwrap_or(f64::NAN);
        cases.insert(a.case, (ok, relative_gap(obj, f.best), t));
    }
    VerifiedCold {
        peer: name.to_string(),
        tolerance: r.tolerance,
        cases,
        iterations,
    }
}

fn read_peers(path: &Path, fine: &[FineProblem]) -> Result<PeersFile, HarnessError> {
    let text = crate::input::read_text(path)?;
    let origin = path.display().to_string();
    let f: PeersFile = crate::input::parse_json(&origin, &text)?;
    let bad = |field: String, msg: String| -> HarnessError {
        InputError::field(&origin, field, msg).into()
    };
    let mut names = std::collections::BTreeSet::new();
    for (i, p) in f.peers.iter().enumerate() {
        if !names.insert(p.name.as_str()) {
            return Err(bad(
                format!("peers[{i}].name"),
                format!("peer {:?} appears twice", p.name),
            ));
        }
        for (j, r) in p.runs.iter().enumerate() {
            if let Some(t) = r.tolerance.filter(|t| !(t.is_finite() && *t > 0.0)) {
                return Err(bad(
                    format!("peers[{i}].runs[{j}].tolerance"),
                    format!("must be a positive number, got {t:e}"),
                ));
            }
            for (k, a) in r.cold.iter().enumerate() {
                if a.case >= fine.len() {
                    return Err(bad(
                        format!("peers[{i}].runs[{j}].cold[{k}].case"),
                        format!(
                            "case {} is not in the fine-step file ({} cases)",
                            a.case,
                            fine.len()
                        ),
                    ));
                }
            }
            for (k, l) in r.warm.iter().enumerate() {
                if l.start >= f.warm_starts.len() {
                    return Err(bad(
                        format!("peers[{i}].runs[{j}].warm[{k}].start"),
                        format!(
                            "start {} is not among the file's {} warm_starts",
                            l.start,
                            f.warm_starts.len()
                        ),
                    ));
                }
                if template(fine, l.controller, l.horizon_steps).is_none() {
                    return Err(bad(
                        format!("peers[{i}].runs[{j}].warm[{k}]"),
                        format!(
                            "no fine-step case of {} at N = {}",
                            l.controller, l.horizon_steps
                        ),
                    ));
                }
            }
        }
    }
    Ok(f)
}

/// The first fine-step case of `controller` at N (its problem, moved to each loop's states).
fn template(fine: &[FineProblem], controller: Controller, n: usize) -> Option<&FineProblem> {
    fine.iter()
        .find(|f| f.file.spec.controller == controller && f.file.spec.horizon_steps == n)
}

/// The loops' step-time median, the first (cold) step left out.
fn warm_median(times: &[f64]) -> f64 {
    median(times.get(1..).unwrap_or(&[]))
}

/// Reads the peer script's answers, verifies them, runs the backends' closed loops over the same
/// loops and sets everything side by side. `sweep` holds the backends' cold solves of the same
/// fine-step cases.
pub fn compare(
    path: &Path,
    fine_path: &Path,
    sweep: &[FineCase],
    tail_n120: Option<f64>,
) -> Result<PeerComparison, HarnessError> {
    let fine = load_fine(fine_path)?;
    let file = read_peers(path, &fine)?;
    let mut peers = Vec::new();
    // per peer: the run it is held at
    let mut held: Vec<(&str, &PeerRun, VerifiedCold)> = Vec::new();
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
                .map(|(j, r)| (j, verified_run(&p.name, r, &fine)))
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
    // cold: per case
    let mut cold = Vec::new();
    for c in sweep {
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
        for (name, _, v) in &held {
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
        cold.push(row);
    }
    // warm: the loops of the script, the backends over the same loops
    let mut warm: Vec<PeerLoop> = Vec::new();
    let mut keys: Vec<(Controller, usize, usize)> = held
        .iter()
        .flat_map(|(_, r, _)| {
            r.warm
                .iter()
                .map(|l| (l.controller, l.horizon_steps, l.start))
        })
        .collect();
    keys.sort_by_key(|k| (k.1, k.0, k.2));
    keys.dedup();
    for (controller, n, start) in keys {
        let tpl = template(&fine, controller, n).expect("checked in read_peers");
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
        for (name, r, _) in &held {
            let Some(l) = r
                .warm
                .iter()
                .find(|l| l.controller == controller && l.horizon_steps == n && l.start == start)
            else {
                continue;
            };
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
            row.peer_s.insert(name.to_string(), warm_median(&times));
            row.peer_verified.insert(
                name.to_string(),
                if seen == 0 {
                    f64::NAN
                } else {
                    ok as f64 / seen as f64
                },
            );
        }
        let s0 = file.warm_starts[start];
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
        warm.push(row);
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

/// Medians per N of the named series, and their fitted exponents.
pub fn per_n<T>(
    rows: &[T],
    n_of: impl Fn(&T) -> usize,
    t_of: impl Fn(&T) -> Option<f64>,
) -> Vec<(usize, f64)> {
    let mut ns: Vec<usize> = rows.iter().map(&n_of).collect();
    ns.sort_unstable();
    ns.dedup();
    ns.into_iter()
        .map(|n| {
            let t: Vec<f64> = rows
                .iter()
                .filter(|r| n_of(r) == n)
                .filter_map(&t_of)
                .filter(|t| t.is_finite())
                .collect();
            (n, if t.is_empty() { f64::NAN } else { median(&t) })
        })
        .collect()
}

/// The names of every series: peers (by name) and backends.
pub fn series(c: &PeerComparison) -> Vec<String> {
    let mut v: Vec<String> = c
        .peers
        .iter()
        .filter(|p| p.missing.is_none())
        .map(|p| p.name.clone())
        .collect();
    v.push(OPEN_PANOC.into());
    v.extend(
        [BackendKind::SQP, BackendKind::SQP_RTI, BackendKind::LBFGS]
            .iter()
            .map(|k| k.name().to_string()),
    );
    v
}

/// The cold time of series `name` in a case (peers verified or not: the figure of time).
pub fn cold_time(c: &PeerCase, name: &str) -> Option<f64> {
    c.peer_s
        .get(name)
        .copied()
        .or_else(|| BackendKind::named(name).and_then(|k| c.backend_s.get(&k).copied()))
}

/// The warm time of series `name` in a loop.
pub fn warm_time(l: &PeerLoop, name: &str) -> Option<f64> {
    l.peer_s
        .get(name)
        .copied()
        .or_else(|| BackendKind::named(name).and_then(|k| l.backend_s.get(&k).copied()))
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

fn targets(c: &PeerComparison, tail_n120: Option<f64>) -> Vec<PeerTarget> {
    let ns = c.ns();
    let ratio_cold = |k: BackendKind| -> BTreeMap<usize, f64> {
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
    };
    let ratio_warm =
        |k: BackendKind, reference: &dyn Fn(&PeerLoop) -> Option<f64>| -> BTreeMap<usize, f64> {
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
        };
    let at_least = |what: &str, req: f64, values: BTreeMap<usize, f64>| PeerTarget {
        what: what.into(),
        required: format!("≥ {req}× at every N"),
        met: (!values.is_empty() && values.values().any(|v| v.is_finite()))
            .then(|| values.values().all(|v| *v >= req)),
        values,
    };
    let mut out = vec![
        at_least(
            "sqp cold / best verified peer's cold (median of per-case ratios)",
            COLD_VS_BEST,
            ratio_cold(BackendKind::SQP),
        ),
        at_least(
            "sqp warm step / best verified peer's warm step (median of per-loop ratios)",
            WARM_VS_BEST,
            ratio_warm(BackendKind::SQP, &|r| r.best_peer_s),
        ),
        at_least(
            "sqp-rti step / one warm sqpmethod + HPIPM iteration (median of per-loop ratios)",
            RTI_VS_HPIPM,
            ratio_warm(BackendKind::SQP_RTI, &|r| r.peer_s.get(RTI_PEER).copied()),
        ),
    ];
    let lb = ratio_warm(BackendKind::LBFGS, &|r| r.best_peer_s);
    let n120: BTreeMap<usize, f64> = lb
        .iter()
        .filter(|(n, _)| **n == 120)
        .map(|(n, v)| (*n, *v))
        .collect();
    out.push(PeerTarget {
        what: "lbfgs warm step / best verified peer's warm step, N = 120".into(),
        required: format!("≥ {LBFGS_WARM_VS_BEST}×"),
        met: n120.get(&120).map(|v| *v >= LBFGS_WARM_VS_BEST),
        values: n120,
    });
    let p = c
        .warm_exponents
        .get(BackendKind::LBFGS.name())
        .copied()
        .unwrap_or(f64::NAN);
    let span: BTreeMap<usize, f64> = ns.last().map(|&n| (n, p)).into_iter().collect();
    out.push(PeerTarget {
        what: format!("lbfgs warm step growth exponent over N = {ns:?}"),
        required: format!("≤ {LBFGS_MAX_EXPONENT}"),
        met: p.is_finite().then_some(p <= LBFGS_MAX_EXPONENT),
        values: span,
    });
    let tail: BTreeMap<usize, f64> = tail_n120.map(|t| (120, t)).into_iter().collect();
    out.push(PeerTarget {
        what: "sqp closed-loop p99 / p50 (MPC, 20 s episodes, the fine-step closed loop)".into(),
        required: format!("≤ {SQP_MAX_TAIL}"),
        met: tail_n120.map(|t| t <= SQP_MAX_TAIL),
        values: tail,
    });
    out
}

/// The comparison's Markdown: the peers, cold and warm times per N, the ratios against the best
/// peer, the targets.
pub fn markdown(c: &PeerComparison) -> String {
    use super::markdown::fmt_t;
    use std::fmt::Write as _;
    let mut s = String::new();
    let ns = c.ns();
    let head = |s: &mut String, first: &str| {
        let _ = write!(s, "| {first} |");
        for n in &ns {
            let _ = write!(s, " N = {n} |");
        }
        let _ = write!(s, "\n|---|");
        for _ in &ns {
            let _ = write!(s, "---|");
        }
        s.push('\n');
    };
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
        let held = match (&p.missing, p.matched, p.all_verified) {
            (Some(m), _, _) => format!("missing: {m}"),
            (None, Some(t), true) => format!("{t:.0e}"),
            (None, _, _) if p.name == RTI_PEER => "max_iter 1".into(),
            (None, _, _) => "none verifies every case: the tightest, failures counted".into(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {tried} | {held} |",
            p.name,
            p.solver,
            p.formulation,
            p.qpsol.as_deref().unwrap_or("–"),
            p.tolerance_option.as_deref().unwrap_or("–")
        );
    }
    let names = series(c);
    let _ = writeln!(
        s,
        "\nCold solves from zero of the {} fine-step cases: the median over each N's cases of the per-case median, and (verified cases / cases):\n",
        c.cold.len()
    );
    head(&mut s, "peer or backend");
    for name in names.iter().filter(|n| n.as_str() != RTI_PEER) {
        let _ = write!(s, "| {name} |");
        for &n in &ns {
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
    let _ = writeln!(
        s,
        "\nWarm steps in closed loop: N steps of δ = h from each of the {} starts, MPC, RQL and SQL, on the Euler model, warm-started from the shifted previous solution (with multipliers where the peer takes them; the first, cold step left out); the median over each N's loops of the per-loop median, and the share of sampled steps verified:\n",
        c.warm_starts.len()
    );
    head(&mut s, "peer or backend");
    for name in &names {
        let _ = write!(s, "| {name} |");
        for &n in &ns {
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
    let _ = writeln!(
        s,
        "\nThe best verified peer's time ÷ the backend's (median of per-case or per-loop ratios; > 1: the backend is faster), and how often each peer is the best:\n"
    );
    head(&mut s, "ratio");
    let ratio_row = |s: &mut String, label: &str, v: Vec<(usize, f64)>| {
        let _ = write!(s, "| {label} |");
        for (_, r) in v {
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
    };
    for k in [BackendKind::SQP, BackendKind::LBFGS] {
        ratio_row(
            &mut s,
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
        "sqp-rti warm vs sqp-hpipm-rti",
        per_n(
            &c.warm,
            |r| r.horizon_steps,
            |r| Some(r.peer_s.get(RTI_PEER)? / r.backend_s.get(&BackendKind::SQP_RTI)?),
        ),
    );
    let _ = write!(s, "| best peer (cold: cases; warm: loops) |");
    for &n in &ns {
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
    let _ = writeln!(s, "\nGrowth exponents p of time ∝ N^p (least squares over N = {ns:?}; cold: median over each N's cases, warm: median over each N's loops):\n");
    let _ = writeln!(s, "| peer or backend | cold | warm |");
    let _ = writeln!(s, "|---|---|---|");
    for name in &names {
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
    let _ = writeln!(
        s,
        "\nTargets against the peers (ratios measured in this run at matched accuracy):\n"
    );
    let _ = write!(s, "| target | required |");
    for n in &ns {
        let _ = write!(s, " N = {n} |");
    }
    let _ = write!(s, " met |\n|---|---|");
    for _ in &ns {
        let _ = write!(s, "---|");
    }
    let _ = writeln!(s, "---|");
    for t in &c.targets {
        let _ = write!(s, "| {} | {} |", t.what, t.required);
        for n in &ns {
            let v = t.values.get(n).copied().unwrap_or(f64::NAN);
            let _ = write!(
                s,
                " {} |",
                if v.is_finite() {
                    format!("{v:.2}")
                } else {
                    "–".into()
                }
            );
        }
        let met = match t.met {
            Some(true) => "yes",
            Some(false) => "no",
            None => "–",
        };
        let _ = writeln!(s, " {met} |");
    }
    s
}
