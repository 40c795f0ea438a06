//! The peer script's file (`benches/peers/peers.py`) read and checked, and its answers judged by
//! the harness's verification.

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::{relative_gap, verify, Nlp, DEFAULT_STATIONARITY_TOL};
use serde::Deserialize;

use crate::actor::{ActorProblem, Controller};
use crate::error::HarnessError;
use crate::input::InputError;
use crate::problem::{ProblemFile, RawProblem};
use crate::stats::median;

#[derive(Deserialize)]
pub(super) struct PeersFile {
    #[serde(default)]
    pub(super) about: String,
    #[serde(default)]
    pub(super) versions: BTreeMap<String, String>,
    #[serde(default)]
    pub(super) warm_starts: Vec<[f64; 3]>,
    pub(super) peers: Vec<PeerEntry>,
}

#[derive(Deserialize)]
pub(super) struct PeerEntry {
    pub(super) name: String,
    pub(super) solver: String,
    pub(super) formulation: String,
    #[serde(default)]
    pub(super) qpsol: Option<String>,
    #[serde(default)]
    pub(super) options: serde_json::Value,
    #[serde(default)]
    pub(super) tolerance_option: Option<String>,
    pub(super) available: bool,
    #[serde(default)]
    pub(super) missing: Option<String>,
    #[serde(default)]
    pub(super) runs: Vec<PeerRun>,
}

#[derive(Deserialize)]
pub(super) struct PeerRun {
    pub(super) tolerance: Option<f64>,
    #[serde(default)]
    pub(super) cold: Vec<ColdAnswer>,
    #[serde(default)]
    pub(super) warm: Vec<WarmLoopFile>,
}

#[derive(Deserialize)]
pub(super) struct ColdAnswer {
    pub(super) case: usize,
    pub(super) median_s: Option<f64>,
    #[serde(default)]
    pub(super) iterations: Option<i64>,
    pub(super) objective: Option<f64>,
    pub(super) actions: Option<Vec<[Option<f64>; 2]>>,
}

#[derive(Deserialize)]
pub(super) struct WarmLoopFile {
    pub(super) controller: Controller,
    pub(super) horizon_steps: usize,
    pub(super) start: usize,
    pub(super) steps: Vec<WarmStepFile>,
}

#[derive(Deserialize)]
pub(super) struct WarmStepFile {
    pub(super) time_s: Option<f64>,
    pub(super) state: [f64; 3],
    pub(super) objective: Option<f64>,
    pub(super) actions: Option<Vec<[Option<f64>; 2]>>,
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
    pub(super) problem: RawProblem,
    pub(super) best_objective: f64,
}

#[derive(Deserialize)]
struct FineFile {
    pub(super) cases: Vec<FineFileCase>,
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

pub(super) fn verified_run(name: &str, r: &PeerRun, fine: &[FineProblem]) -> VerifiedCold {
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

pub(super) fn read_peers(path: &Path, fine: &[FineProblem]) -> Result<PeersFile, HarnessError> {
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

/// Reads the peer script's files and merges them: a peer's runs from every file, the cold answers
/// and the closed loops of one tolerance joined (the script's cold pass and its closed loops at
/// the matched tolerances may come in two files). The warm starts must agree.
pub(super) fn read_all(paths: &[&Path], fine: &[FineProblem]) -> Result<PeersFile, HarnessError> {
    let mut all: Option<PeersFile> = None;
    for path in paths {
        let f = read_peers(path, fine)?;
        let Some(acc) = all.as_mut() else {
            all = Some(f);
            continue;
        };
        let has_warm = |f: &PeersFile| {
            f.peers
                .iter()
                .flat_map(|p| &p.runs)
                .any(|r| !r.warm.is_empty())
        };
        if has_warm(&f) {
            if has_warm(acc) && acc.warm_starts != f.warm_starts {
                return Err(InputError::field(
                    &path.display().to_string(),
                    "warm_starts",
                    "differ from those of the files before it",
                )
                .into());
            }
            acc.warm_starts = f.warm_starts.clone();
        }
        for (k, v) in f.versions {
            acc.versions.entry(k).or_insert(v);
        }
        for p in f.peers {
            match acc.peers.iter_mut().find(|q| q.name == p.name) {
                None => acc.peers.push(p),
                Some(q) => {
                    q.available &= p.available;
                    if q.missing.is_none() {
                        q.missing = p.missing;
                    }
                    for r in p.runs {
                        match q.runs.iter_mut().find(|x| x.tolerance == r.tolerance) {
                            None => q.runs.push(r),
                            Some(x) => {
                                x.cold.extend(r.cold);
                                x.warm.extend(r.warm);
                            }
                        }
                    }
                }
            }
        }
    }
    all.ok_or_else(|| InputError::field("--peers", "files", "no peer file given").into())
}

/// The first fine-step case of `controller` at N (its problem, moved to each loop's states).
pub(super) fn template(
    fine: &[FineProblem],
    controller: Controller,
    n: usize,
) -> Option<&FineProblem> {
    fine.iter()
        .find(|f| f.file.spec.controller == controller && f.file.spec.horizon_steps == n)
}

/// The loops' step-time median, the first (cold) step left out.
pub(super) fn warm_median(times: &[f64]) -> f64 {
    median(times.get(1..).unwrap_or(&[]))
}
