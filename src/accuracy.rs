//! Comparisons at equal accuracy: for a set of problems solved cold by every backend, the time
//! each backend needs to reach an objective within ε of the best known, Dolan–Moré performance
//! profiles over those times, shifted geometric means that charge unsolved problems at the time
//! limit, and convergence curves (gap against time) on a few representative problems.
//!
//! A backend *solves* a problem at ε when the point it returns is usable (finite, in bounds)
//! and within ε of the best known objective; its time is then the first time its trace (see
//! [`mpcrl_solvers::Traced`]) came within ε. Otherwise the problem counts as never solved.

use std::collections::BTreeMap;

use mpcrl_solvers::{relative_gap, time_to_reach, BackendKind};
use serde::{Deserialize, Serialize};

use crate::runner::Judged;
use crate::stats::shifted_geometric_mean;

/// The accuracies compared: relative objective gaps to the best known.
pub const EPSILONS: [f64; 2] = [1e-3, 1e-6];

pub use crate::stats::SGM_SHIFT_S;

/// One backend's cold solve of one problem.
#[derive(Clone, Debug, PartialEq)]
pub struct ColdSolve {
    /// The judged solve.
    pub judged: Judged,
    /// (seconds, best feasible objective so far) at each improvement.
    pub trace: Vec<(f64, f64)>,
}

/// One backend at one ε.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AtEpsilon {
    /// Problems solved to ε.
    pub solved: usize,
    /// Shifted geometric mean of the time to ε, unsolved problems charged at the time limit [s].
    #[serde(with = "crate::nonfinite")]
    pub sgm_s: f64,
    /// Median time to ε over the solved problems [s] (None if none).
    pub median_s: Option<f64>,
    /// The performance profile: (τ, fraction of problems solved within τ × the best time), one
    /// point per solved problem, τ ascending.
    pub profile: Vec<[f64; 2]>,
}

/// All backends at one ε.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpsilonRow {
    /// The relative gap ε.
    pub epsilon: f64,
    /// Per backend.
    pub backends: BTreeMap<BackendKind, AtEpsilon>,
}

/// A convergence curve: gap to the best known against time, one backend on one problem.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// Index of the problem in the set.
    pub problem: usize,
    /// Backend.
    pub backend: BackendKind,
    /// (seconds, relative gap of the best objective so far), gaps floored at 1e-16.
    pub points: Vec<[f64; 2]>,
}

/// The comparison over one set of problems.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EqualAccuracy {
    /// A short id, used in figure file names (e.g. `probes_n12`).
    pub id: String,
    /// What the problems are (e.g. `probes, N = 12`).
    pub source: String,
    /// Problems.
    pub problems: usize,
    /// The time charged to an unsolved problem [s].
    pub time_limit_s: f64,
    /// Shift of the shifted geometric means [s].
    pub sgm_shift_s: f64,
    /// Per ε.
    pub epsilons: Vec<EpsilonRow>,
    /// Convergence curves on representative problems.
    pub curves: Vec<Curve>,
}

/// The time `s` needs to reach `eps` of `best` (None: never solved).
pub fn time_to_epsilon(s: &ColdSolve, best: f64, eps: f64) -> Option<f64> {
    if !s.judged.usable() || relative_gap(s.judged.objective(), best) > eps {
        return None;
    }
    time_to_reach(&s.trace, best, eps)
}

/// Compares the backends over `problems` (each: every backend's cold solve). `best_known`
/// optionally gives an independent optimum per problem (the oracle's); the best known is the
/// lowest of it and every usable returned objective. Curves are drawn for the problems at the
/// indices `curve_problems`.
pub fn compare(
    id: String,
    source: String,
    problems: &[BTreeMap<BackendKind, ColdSolve>],
    best_known: Option<&[f64]>,
    time_limit_s: f64,
    curve_problems: &[usize],
) -> EqualAccuracy {
    let best = best_objectives(problems, best_known);
    let kinds: Vec<BackendKind> = problems
        .iter()
        .flat_map(|p| p.keys().copied())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let mut epsilons = Vec::new();
    for eps in EPSILONS {
        let times: Vec<BTreeMap<BackendKind, Option<f64>>> = problems
            .iter()
            .zip(&best)
            .map(|(p, &b)| {
                p.iter()
                    .map(|(k, s)| (*k, time_to_epsilon(s, b, eps)))
                    .collect()
            })
            .collect();
        let mut backends = BTreeMap::new();
        for &k in &kinds {
            backends.insert(k, at_epsilon(k, &times, problems.len(), time_limit_s));
        }
        epsilons.push(EpsilonRow {
            epsilon: eps,
            backends,
        });
    }
    let curves = convergence_curves(problems, &best, curve_problems);
    EqualAccuracy {
        id,
        source,
        problems: problems.len(),
        time_limit_s,
        sgm_shift_s: SGM_SHIFT_S,
        epsilons,
        curves,
    }
}

/// The best known objective per problem: the lowest of `best_known`'s and every usable
/// returned objective.
fn best_objectives(
    problems: &[BTreeMap<BackendKind, ColdSolve>],
    best_known: Option<&[f64]>,
) -> Vec<f64> {
    problems
        .iter()
        .enumerate()
        .map(|(i, p)| {
            p.values()
                .filter(|s| s.judged.usable())
                .map(|s| s.judged.objective())
                .chain(best_known.and_then(|b| b.get(i).copied()))
                .filter(|v| v.is_finite())
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

/// Backend `k` at one ε, from every problem's times to ε (`problems` of them).
fn at_epsilon(
    k: BackendKind,
    times: &[BTreeMap<BackendKind, Option<f64>>],
    problems: usize,
    time_limit_s: f64,
) -> AtEpsilon {
    let mut ratios = Vec::new();
    let mut charged = Vec::new();
    let mut solved_times = Vec::new();
    for t in times {
        let fastest = t.values().flatten().copied().fold(f64::INFINITY, f64::min);
        match t.get(&k).copied().flatten() {
            Some(x) => {
                ratios.push(x.max(1e-9) / fastest.max(1e-9));
                charged.push(x.min(time_limit_s));
                solved_times.push(x);
            }
            None => charged.push(time_limit_s),
        }
    }
    ratios.sort_by(f64::total_cmp);
    let n = problems.max(1) as f64;
    AtEpsilon {
        solved: solved_times.len(),
        sgm_s: shifted_geometric_mean(&charged, SGM_SHIFT_S).unwrap_or(f64::NAN),
        median_s: (!solved_times.is_empty()).then(|| crate::stats::median(&solved_times)),
        profile: ratios
            .iter()
            .enumerate()
            .map(|(i, r)| [*r, (i + 1) as f64 / n])
            .collect(),
    }
}

/// The convergence curves of every backend on the problems at the indices `curve_problems`.
fn convergence_curves(
    problems: &[BTreeMap<BackendKind, ColdSolve>],
    best: &[f64],
    curve_problems: &[usize],
) -> Vec<Curve> {
    let mut curves = Vec::new();
    for &i in curve_problems {
        let Some(p) = problems.get(i) else { continue };
        for (k, s) in p {
            curves.push(Curve {
                problem: i,
                backend: *k,
                points: s
                    .trace
                    .iter()
                    .map(|&(t, f)| [t, relative_gap(f, best[i]).max(1e-16)])
                    .collect(),
            });
        }
    }
    curves
}

/// Three representative problems of `n`: the first, the middle and the last.
pub fn representative(n: usize) -> Vec<usize> {
    let mut v = vec![0, n / 2, n.saturating_sub(1)];
    v.retain(|&i| i < n);
    v.dedup();
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::Outcome;
    use mpcrl_solvers::{SolveStats, SolveStatus, Verification};

    fn solve(kind: BackendKind, obj: f64, trace: Vec<(f64, f64)>) -> ColdSolve {
        let st = SolveStats {
            status: SolveStatus::Converged,
            objective: obj,
            projected_gradient: 0.0,
            iterations: 1,
            cost_evals: 1,
            gradient_evals: 1,
            hessian_evals: 0,
            extra: Default::default(),
        };
        ColdSolve {
            judged: Judged {
                backend: kind,
                outcome: Outcome::Solved(st),
                check: Some(Verification {
                    finite: true,
                    in_bounds: true,
                    objective: obj,
                    objective_matches: true,
                    projected_gradient: 0.0,
                    gradient_scale: 1.0,
                    stationarity: 0.0,
                    stationary: true,
                    verified: true,
                }),
                time_s: trace.last().map_or(0.0, |p| p.0),
            },
            trace,
        }
    }

    /// The returned point decides whether a problem is solved, the trace when: by hand.
    #[test]
    fn time_to_epsilon_by_hand() {
        const SQP: BackendKind = BackendKind::SQP;
        // within ε = 1e-3 of best 1 at 0.3 s, the returned point too
        let s = solve(SQP, 1.0005, vec![(0.1, 2.0), (0.3, 1.0005)]);
        assert_eq!(time_to_epsilon(&s, 1.0, 1e-3), Some(0.3));
        // a gap of exactly ε solves (best 0: the gap is f itself)
        let s = solve(SQP, 1e-3, vec![(0.2, 1e-3)]);
        assert_eq!(time_to_epsilon(&s, 0.0, 1e-3), Some(0.2));
        // the trace reached the best but the returned point is 1 above it: not solved
        let s = solve(SQP, 2.0, vec![(0.1, 1.0)]);
        assert_eq!(time_to_epsilon(&s, 1.0, 1e-3), None);
        // the returned point is optimal but outside the bounds (not usable): not solved
        let mut s = solve(SQP, 1.0, vec![(0.1, 1.0)]);
        if let Some(c) = s.judged.check.as_mut() {
            c.in_bounds = false;
        }
        assert_eq!(time_to_epsilon(&s, 1.0, 1e-3), None);
    }

    /// The first, middle and last problem, each once, none past the end.
    #[test]
    fn representative_by_hand() {
        assert_eq!(representative(0), Vec::<usize>::new());
        assert_eq!(representative(1), vec![0]);
        assert_eq!(representative(2), vec![0, 1]);
        assert_eq!(representative(5), vec![0, 2, 4]);
    }

    #[test]
    fn profiles_count_failures_as_never_solved() {
        const SQP: BackendKind = BackendKind::SQP;
        const LBFGS: BackendKind = BackendKind::LBFGS;
        let p1: BTreeMap<_, _> = [
            (SQP, solve(SQP, 1.0, vec![(0.001, 2.0), (0.002, 1.0)])),
            (LBFGS, solve(LBFGS, 1.0, vec![(0.004, 1.0)])),
        ]
        .into();
        // lbfgs stops 1e-2 above the best: unsolved at both ε
        let p2: BTreeMap<_, _> = [
            (SQP, solve(SQP, 5.0, vec![(0.003, 5.0)])),
            (LBFGS, solve(LBFGS, 5.05, vec![(0.001, 5.05)])),
        ]
        .into();
        let c = compare("t".into(), "t".into(), &[p1, p2], None, 0.1, &[0]);
        let e = &c.epsilons[0];
        assert_eq!(e.backends[&SQP].solved, 2);
        assert_eq!(e.backends[&LBFGS].solved, 1);
        assert_eq!(e.backends[&SQP].profile, vec![[1.0, 0.5], [1.0, 1.0]]);
        assert_eq!(e.backends[&LBFGS].profile, vec![[2.0, 0.5]]);
        let sgm = e.backends[&LBFGS].sgm_s;
        let want = ((0.004f64 + 1e-5).ln() * 0.5 + (0.1f64 + 1e-5).ln() * 0.5).exp() - 1e-5;
        assert!((sgm - want).abs() < 1e-12, "{sgm} vs {want}");
        assert_eq!(c.curves.len(), 2);
        assert_eq!(c.curves[0].points[0], [0.001, 1.0]);
        // medians of the solved problems' times: sqp's 0.002 and 0.003, lbfgs's one 0.004
        let m = e.backends[&SQP].median_s.expect("a median");
        assert!((m - 0.0025).abs() < 1e-15, "{m}");
        assert_eq!(e.backends[&LBFGS].median_s, Some(0.004));
        // a backend that solves nothing has no median
        let p3: BTreeMap<_, _> = [
            (SQP, solve(SQP, 1.0, vec![(0.001, 1.0)])),
            (LBFGS, solve(LBFGS, 3.0, vec![(0.001, 3.0)])),
        ]
        .into();
        let c = compare("t".into(), "t".into(), &[p3], None, 0.1, &[]);
        assert_eq!(c.epsilons[0].backends[&LBFGS].median_s, None);
        assert_eq!(c.epsilons[0].backends[&LBFGS].solved, 0);
        assert!(c.curves.is_empty());
    }
}
