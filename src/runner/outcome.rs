//! Typed outcomes of a solve: the backend's claim ([`Outcome`], [`Status`]), the harness's
//! verdict ([`Judged`]), and counts over many solves ([`SolveCounts`]).

use std::collections::BTreeMap;

use mpcrl_solvers::{BackendKind, SolveStats, SolveStatus, SolverError, Verification};
use serde::{Deserialize, Serialize};

/// The key of status counts: a backend's claimed status, or `error` when it could not run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    /// The backend's stopping test was met (its claim).
    Converged,
    /// The iteration limit was reached (sqp-rti's planned end).
    IterationLimit,
    /// The evaluation cap was reached.
    EvaluationLimit,
    /// The time limit was reached.
    Deadline,
    /// The backend reported a failure.
    Failed,
    /// The backend could not run.
    Error,
}

impl Status {
    /// Every status, in report order.
    pub const ALL: [Status; 6] = [
        Status::Converged,
        Status::IterationLimit,
        Status::EvaluationLimit,
        Status::Deadline,
        Status::Failed,
        Status::Error,
    ];

    /// The status of a finished solve.
    pub fn of(s: &SolveStatus) -> Self {
        match s {
            SolveStatus::Converged => Status::Converged,
            SolveStatus::IterationLimit => Status::IterationLimit,
            SolveStatus::EvaluationLimit => Status::EvaluationLimit,
            SolveStatus::Deadline => Status::Deadline,
            _ => Status::Failed,
        }
    }

    /// The kebab-case label of reports.
    pub fn label(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::IterationLimit => "iteration-limit",
            Status::EvaluationLimit => "evaluation-limit",
            Status::Deadline => "deadline",
            Status::Failed => "failed",
            Status::Error => "error",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

/// What one solve gave: the backend's claim (or why it could not run), and the harness's verdict.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// The backend ran; its claimed statistics.
    Solved(SolveStats),
    /// The backend could not run.
    NotRun(SolverError),
}

/// A solve judged by the harness.
#[derive(Clone, Debug, PartialEq)]
pub struct Judged {
    /// Which backend solved.
    pub backend: BackendKind,
    /// The backend's claim.
    pub outcome: Outcome,
    /// The harness's check of the returned point (None when the backend could not run).
    pub check: Option<Verification>,
    /// Wall time of the solve alone [s].
    pub time_s: f64,
}

impl Judged {
    /// The claimed status (or `error`).
    pub fn status(&self) -> Status {
        match &self.outcome {
            Outcome::Solved(s) => Status::of(&s.status),
            Outcome::NotRun(_) => Status::Error,
        }
    }

    /// Whether the harness verified the point: finite, in bounds, claimed objective equal to the
    /// re-evaluated one, and stationary within the one tolerance — and the backend did not report
    /// a failure (a point the runner will not use is not a success).
    pub fn verified(&self) -> bool {
        self.usable() && self.check.is_some_and(|c| c.verified)
    }

    /// The backend claimed convergence, but the harness could not verify it.
    pub fn claimed_not_verified(&self) -> bool {
        self.status() == Status::Converged && !self.verified()
    }

    /// The objective the harness evaluated at the returned point (NaN when not usable).
    pub fn objective(&self) -> f64 {
        match self.check {
            Some(c) if c.usable() => c.objective,
            _ => f64::NAN,
        }
    }

    /// The point may be sent to a plant: the backend did not report a failure, and the point is
    /// finite and inside the bounds.
    pub fn usable(&self) -> bool {
        !matches!(self.status(), Status::Failed | Status::Error)
            && self.check.is_some_and(|c| c.usable())
    }

    /// The one definition of failure: the point cannot be used, or — for a backend that iterates
    /// to convergence — the harness did not verify it, whatever the backend claimed. sqp-rti's
    /// single iteration is its planned end: it fails only when its point cannot be used.
    pub fn is_failure(&self) -> bool {
        !self.usable() || (!self.verified() && self.backend.iterates_to_convergence())
    }

    /// Iterations claimed.
    pub fn iterations(&self) -> u64 {
        match &self.outcome {
            Outcome::Solved(s) => s.iterations,
            Outcome::NotRun(_) => 0,
        }
    }
}

/// One judged solve as the outputs keep it (an episode's step records, a replay's steps): the
/// harness's objective, the wall time, the claimed status, the verdict and the iterations.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveRecord {
    /// Objective at the returned actions, as the harness evaluated it (NaN when unusable).
    #[serde(with = "crate::nonfinite")]
    pub objective: f64,
    /// Wall time of the solve [s].
    pub solve_time_s: f64,
    /// The backend's claimed status.
    pub status: Status,
    /// Whether the harness verified the solve (finite, in bounds, objective, stationarity).
    pub verified: bool,
    /// Solver iterations.
    pub iterations: u64,
}

impl SolveRecord {
    /// The record of `j`.
    pub fn of(j: &Judged) -> SolveRecord {
        SolveRecord {
            objective: j.objective(),
            solve_time_s: j.time_s,
            status: j.status(),
            verified: j.verified(),
            iterations: j.iterations(),
        }
    }
}

/// Counts over a set of solves: claimed statuses, verified, claimed-but-not-verified, failures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveCounts {
    /// Solves.
    pub solves: u64,
    /// Claimed status → count.
    pub claimed: BTreeMap<Status, u64>,
    /// Solves the harness verified.
    pub verified: u64,
    /// Solves claimed `converged` that the harness did not verify.
    pub claimed_not_verified: u64,
    /// Failures (see [`Judged::is_failure`]).
    pub failures: u64,
    /// Verified solves ÷ solves (qpbenchmark's success rate; 0 with no solves).
    pub success_rate: f64,
}

impl Default for SolveCounts {
    fn default() -> Self {
        SolveCounts {
            solves: 0,
            claimed: BTreeMap::new(),
            verified: 0,
            claimed_not_verified: 0,
            failures: 0,
            success_rate: 0.0,
        }
    }
}

impl SolveCounts {
    /// Adds one solve.
    pub fn add(&mut self, j: &Judged) {
        self.solves += 1;
        *self.claimed.entry(j.status()).or_insert(0) += 1;
        self.verified += u64::from(j.verified());
        self.claimed_not_verified += u64::from(j.claimed_not_verified());
        self.failures += u64::from(j.is_failure());
        self.success_rate = self.rate();
    }

    /// Adds another set of counts.
    pub fn merge(&mut self, o: &SolveCounts) {
        self.solves += o.solves;
        for (k, v) in &o.claimed {
            *self.claimed.entry(*k).or_insert(0) += v;
        }
        self.verified += o.verified;
        self.claimed_not_verified += o.claimed_not_verified;
        self.failures += o.failures;
        self.success_rate = self.rate();
    }

    fn rate(&self) -> f64 {
        if self.solves == 0 {
            0.0
        } else {
            self.verified as f64 / self.solves as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn judged(backend: BackendKind, status: SolveStatus, verified: bool) -> Judged {
        Judged {
            backend,
            outcome: Outcome::Solved(SolveStats {
                status,
                objective: 1.0,
                projected_gradient: 0.0,
                iterations: 1,
                cost_evals: 1,
                gradient_evals: 1,
                hessian_evals: 0,
                extra: Default::default(),
            }),
            check: Some(Verification {
                finite: true,
                in_bounds: true,
                objective: 1.0,
                objective_matches: true,
                projected_gradient: if verified { 0.0 } else { 1.0 },
                gradient_scale: 1.0,
                stationarity: if verified { 0.0 } else { 1.0 },
                stationary: verified,
                verified,
            }),
            time_s: 1e-4,
        }
    }

    #[test]
    fn the_real_time_iterations_single_step_is_its_planned_end_not_a_failure() {
        let rti = judged(BackendKind::SQP_RTI, SolveStatus::IterationLimit, false);
        assert!(!rti.is_failure() && !rti.verified() && !rti.claimed_not_verified());
        let sqp = judged(BackendKind::SQP, SolveStatus::IterationLimit, false);
        assert!(sqp.is_failure());
        // a capped solve the harness verifies is a success, whatever the backend said
        let nm = judged(BackendKind::NELDER_MEAD, SolveStatus::EvaluationLimit, true);
        assert!(!nm.is_failure() && nm.verified());
        let mut c = SolveCounts::default();
        for j in [&rti, &sqp, &nm] {
            c.add(j);
        }
        assert_eq!((c.solves, c.failures, c.verified), (3, 1, 1));
        assert!((c.success_rate - 1.0 / 3.0).abs() < 1e-15);
        assert_eq!(c.claimed[&Status::IterationLimit], 2);
    }

    /// Two sets of counts merged, by hand: sqp-rti's planned end and sqp's unverified iteration
    /// limit, then a verified capped Nelder–Mead solve and two false convergence claims.
    #[test]
    fn merged_counts_by_hand() {
        let rti = judged(BackendKind::SQP_RTI, SolveStatus::IterationLimit, false);
        let sqp = judged(BackendKind::SQP, SolveStatus::IterationLimit, false);
        let nm = judged(BackendKind::NELDER_MEAD, SolveStatus::EvaluationLimit, true);
        let lie = judged(BackendKind::LBFGS, SolveStatus::Converged, false);
        let (mut a, mut b) = (SolveCounts::default(), SolveCounts::default());
        a.add(&rti);
        a.add(&sqp);
        for j in [&nm, &lie, &lie] {
            b.add(j);
        }
        a.merge(&b);
        assert_eq!(a.solves, 5);
        assert_eq!(
            a.claimed,
            [
                (Status::Converged, 2),
                (Status::IterationLimit, 2),
                (Status::EvaluationLimit, 1)
            ]
            .into()
        );
        assert_eq!((a.verified, a.claimed_not_verified, a.failures), (1, 2, 3));
        assert_eq!(a.success_rate, 0.2);
        // merging nothing changes nothing
        let before = a.clone();
        a.merge(&SolveCounts::default());
        assert_eq!(a, before);
    }

    #[test]
    fn a_false_convergence_claim_is_claimed_not_verified_and_unusable_points_fail() {
        let lie = judged(BackendKind::LBFGS, SolveStatus::Converged, false);
        assert!(lie.claimed_not_verified() && lie.is_failure() && lie.usable());
        let mut nan = judged(BackendKind::LBFGS, SolveStatus::Converged, false);
        if let Some(c) = nan.check.as_mut() {
            c.finite = false;
            c.objective = f64::NAN;
        }
        assert!(nan.claimed_not_verified() && nan.is_failure() && !nan.usable());
        // the objective of a point outside the bounds is not reported, a usable one's is
        let mut out = judged(BackendKind::LBFGS, SolveStatus::Converged, true);
        assert_eq!(out.objective(), 1.0);
        if let Some(c) = out.check.as_mut() {
            c.in_bounds = false;
        }
        assert!(out.objective().is_nan() && !out.usable() && out.is_failure());
        let not_run = Judged {
            backend: BackendKind::SQP,
            outcome: Outcome::NotRun(SolverError::Unsupported("x".into())),
            check: None,
            time_s: 0.0,
        };
        assert_eq!(not_run.status(), Status::Error);
        assert!(not_run.is_failure() && !not_run.usable());
    }

    #[test]
    fn statuses_are_map_keys_with_kebab_labels() {
        let mut c = SolveCounts::default();
        c.add(&judged(BackendKind::SQP, SolveStatus::IterationLimit, true));
        let v = serde_json::to_value(&c).unwrap();
        assert_eq!(v["claimed"]["iteration-limit"], 1);
        let back: SolveCounts = serde_json::from_value(v).unwrap();
        assert_eq!(back, c);
        // the labels of tables and CSV, by hand, are serde's kebab-case names
        let labels: Vec<String> = Status::ALL.iter().map(|s| s.to_string()).collect();
        assert_eq!(
            labels,
            [
                "converged",
                "iteration-limit",
                "evaluation-limit",
                "deadline",
                "failed",
                "error"
            ]
        );
        for s in Status::ALL {
            assert_eq!(serde_json::to_value(s).unwrap(), s.label(), "{s:?}");
        }
    }
}
