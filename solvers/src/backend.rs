//! The backend trait, typed selection, status and errors shared by all backends.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::nlp::{projected_gradient_norm, Nlp};

/// Why a backend stopped without a usable optimum.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind", content = "detail")]
#[non_exhaustive]
pub enum FailReason {
    /// The objective or gradient was not finite at a trial point.
    NonFinite,
    /// The line search found no decrease along a descent direction.
    LineSearch,
    /// The QP subproblem solver did not return a usable step.
    QpSolver(String),
    /// The method reported convergence at a point whose projected gradient is large.
    NotStationary,
    /// The wrapped library returned an error.
    Library(String),
}

impl fmt::Display for FailReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FailReason::NonFinite => f.write_str("non-finite objective or gradient"),
            FailReason::LineSearch => f.write_str("line search failed"),
            FailReason::QpSolver(s) => write!(f, "QP subproblem: {s}"),
            FailReason::NotStationary => f.write_str("stopped at a non-stationary point"),
            FailReason::Library(s) => write!(f, "library error: {s}"),
        }
    }
}

/// How a solve ended. A solve that ran always returns a status and its best point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum SolveStatus {
    /// The stopping test of the method was met.
    Converged,
    /// The iteration limit was reached first.
    IterationLimit,
    /// The evaluation cap was reached first.
    EvaluationLimit,
    /// The time limit (deadline) was reached first; the best iterate so far is returned.
    Deadline,
    /// The method failed; the best point seen is returned.
    Failed(FailReason),
}

impl SolveStatus {
    /// Short, stable label for reports and counts (`converged`, `iteration-limit`, …).
    pub fn label(&self) -> &'static str {
        match self {
            SolveStatus::Converged => "converged",
            SolveStatus::IterationLimit => "iteration-limit",
            SolveStatus::EvaluationLimit => "evaluation-limit",
            SolveStatus::Deadline => "deadline",
            SolveStatus::Failed(_) => "failed",
        }
    }

    /// Whether the method's own stopping test was met.
    pub fn is_converged(&self) -> bool {
        matches!(self, SolveStatus::Converged)
    }
}

impl fmt::Display for SolveStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SolveStatus::Failed(r) => write!(f, "failed ({r})"),
            s => f.write_str(s.label()),
        }
    }
}

/// Counters only some backends keep, by name: the backend declares its names once
/// ([`Extra::of`], a static list) and counts into a fixed array by position ([`Extra::add_at`])
/// or by name ([`Extra::add`]), so that counting allocates nothing inside a solve. Written as a
/// JSON object of its names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Extra {
    names: &'static [&'static str],
    counts: [u64; Extra::CAPACITY],
}

impl Extra {
    /// The most counters a backend may keep.
    pub const CAPACITY: usize = 8;

    /// The counters `names` (at most [`Extra::CAPACITY`]; more is a backend's bug: the debug
    /// build fails and the release build keeps the first ones), all 0.
    pub fn of(names: &'static [&'static str]) -> Extra {
        debug_assert!(names.len() <= Extra::CAPACITY, "{names:?}");
        Extra {
            names: &names[..names.len().min(Extra::CAPACITY)],
            counts: [0; Extra::CAPACITY],
        }
    }

    /// Adds `n` to the counter `name`; a name not declared is a backend's bug (the debug build
    /// fails, the release build drops the count).
    pub fn add(&mut self, name: &str, n: u64) {
        match self.names.iter().position(|k| *k == name) {
            Some(i) => self.counts[i] += n,
            None => debug_assert!(false, "counter {name} not declared in {:?}", self.names),
        }
    }

    /// Adds `n` to the counter at position `i` of the names declared ([`Extra::of`]), without
    /// looking the name up; a position past them is a backend's bug (the debug build fails, the
    /// release build drops the count).
    pub fn add_at(&mut self, i: usize, n: u64) {
        if i < self.names.len() {
            self.counts[i] += n;
        } else {
            debug_assert!(false, "counter {i} not declared in {:?}", self.names);
        }
    }

    /// The counter `name` (0 when the backend keeps none of that name).
    pub fn get(&self, name: &str) -> u64 {
        self.names
            .iter()
            .position(|k| *k == name)
            .map_or(0, |i| self.counts[i])
    }

    /// Every counter, in the order declared.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, u64)> + '_ {
        self.names.iter().copied().zip(self.counts.iter().copied())
    }
}

impl Serialize for Extra {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.names.len()))?;
        for (k, v) in self.iter() {
            m.serialize_entry(k, &v)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for Extra {
    /// Reads the counters the built-in backends keep ([`EXTRA_NAMES`], those absent at 0);
    /// another name is an error naming it.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let m = std::collections::BTreeMap::<String, u64>::deserialize(d)?;
        if m.is_empty() {
            return Ok(Extra::default());
        }
        let mut e = Extra::of(&EXTRA_NAMES);
        for (k, v) in m {
            if !EXTRA_NAMES.contains(&k.as_str()) {
                return Err(serde::de::Error::custom(format!(
                    "unknown counter `{k}` (known: {})",
                    EXTRA_NAMES.join(", ")
                )));
            }
            e.add(&k, v);
        }
        Ok(e)
    }
}

/// The names of the counters the built-in backends keep in [`Extra`].
pub const EXTRA_NAMES: [&str; 6] = [
    crate::sqp::QP_SOLVES,
    crate::sqp::QP_REDUCED,
    crate::sqp::QP_REFINED,
    crate::sqp::QP_STAGEWISE,
    crate::sqp::QP_SPARSE,
    crate::sqp::DESCENT_FALLBACKS,
];

/// What a solve did: status, objective at the returned point and effort.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    /// How the solve ended.
    pub status: SolveStatus,
    /// Objective at the returned point.
    pub objective: f64,
    /// Infinity norm of the projected gradient at the returned point.
    pub projected_gradient: f64,
    /// Outer iterations of the method.
    pub iterations: u64,
    /// Objective evaluations (including those made together with a gradient).
    pub cost_evals: u64,
    /// Gradient evaluations.
    pub gradient_evals: u64,
    /// Hessian evaluations.
    pub hessian_evals: u64,
    /// The backend's own counters, by name (SQP: its QP subproblems and their kinds, its
    /// descent fallbacks; see [`crate::sqp`]); a counter no backend reported reads 0.
    #[serde(default)]
    pub extra: Extra,
}

impl SolveStats {
    pub(crate) fn new(status: SolveStatus) -> Self {
        SolveStats {
            status,
            objective: f64::NAN,
            projected_gradient: f64::NAN,
            iterations: 0,
            cost_evals: 0,
            gradient_evals: 0,
            hessian_evals: 0,
            extra: Extra::default(),
        }
    }
}

/// Why a backend could not run at all (as opposed to a [`SolveStatus`]).
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum SolverError {
    /// A buffer has the wrong length.
    #[error("dimension mismatch: {what} has length {got}, expected {expected}")]
    Dimension {
        /// Which buffer.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A bound pair is empty or not a number.
    #[error("invalid bounds at index {index}: lower {lower} > upper {upper} or NaN")]
    Bounds {
        /// Variable index.
        index: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// The starting point is not finite.
    #[error("starting point is not finite at index {index}")]
    NonFiniteStart {
        /// Variable index.
        index: usize,
    },
    /// A setting is out of range.
    #[error("invalid setting `{field}`: {reason}")]
    Settings {
        /// The setting's name.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The backend cannot handle this problem (e.g. needs finite bounds).
    #[error("unsupported problem: {0}")]
    Unsupported(String),
}

/// A solver for any [`Nlp`]. Implementations keep their workspace between calls, so solving a
/// sequence of problems of one dimension allocates only on the first call.
pub trait Backend {
    /// Solves `nlp` from `x0`, writing the returned point into `x` (always within the bounds).
    ///
    /// `Err` only when the backend could not run (bad dimensions, bounds or start); a run that
    /// fails numerically returns `Ok` with a [`SolveStatus::Failed`] status and its best point.
    fn solve(
        &mut self,
        nlp: &dyn Nlp,
        x0: &[f64],
        x: &mut [f64],
    ) -> Result<SolveStats, SolverError>;
    /// Builds the workspace for problems like `nlp` before any solve is timed. The default runs
    /// one solve from `x0` and discards its result (`x` is scratch), so the workspace is built
    /// from the same data as inside a first solve and later results do not change.
    fn prepare(&mut self, nlp: &dyn Nlp, x0: &[f64], x: &mut [f64]) -> Result<(), SolverError> {
        self.solve(nlp, x0, x).map(|_| ())
    }
    /// Bounds the wall time of each later solve (None: no limit). A solve that reaches it stops
    /// with [`SolveStatus::Deadline`] and returns its best iterate, within the bounds.
    fn set_time_limit(&mut self, limit: Option<std::time::Duration>);
    /// Tells the backend whether its next solve starts a sequence: no previous solution was
    /// shifted into its start (the first control step of an episode or replay). Only sqp-rti
    /// acts on it (its initialisation, [`SqpSettings::initial_max_iter`]); the default ignores it.
    fn set_initial(&mut self, _initial: bool) {}
}

/// Checks the buffers and bounds of a solve; shared by every backend.
pub fn check_problem(nlp: &dyn Nlp, x0: &[f64], x: &[f64]) -> Result<(), SolverError> {
    let n = nlp.dim();
    for (what, got) in [
        ("lower bounds", nlp.lower().len()),
        ("upper bounds", nlp.upper().len()),
        ("x0", x0.len()),
        ("x", x.len()),
    ] {
        if got != n {
            return Err(SolverError::Dimension {
                what,
                expected: n,
                got,
            });
        }
    }
    for (index, (&lower, &upper)) in nlp.lower().iter().zip(nlp.upper()).enumerate() {
        if lower.is_nan() || upper.is_nan() || lower > upper {
            return Err(SolverError::Bounds {
                index,
                lower,
                upper,
            });
        }
    }
    if let Some(index) = x0.iter().position(|v| !v.is_finite()) {
        return Err(SolverError::NonFiniteStart { index });
    }
    Ok(())
}

/// Clamps `x` into the box of `nlp`, in place.
pub(crate) fn clamp_into(nlp: &dyn Nlp, x: &mut [f64]) {
    for ((xi, &lo), &hi) in x.iter_mut().zip(nlp.lower()).zip(nlp.upper()) {
        *xi = xi.clamp(lo, hi);
    }
}

/// Evaluates the objective and gradient at `x` (counted) and then applies [`finish_at`].
pub(crate) fn finish(nlp: &dyn Nlp, x: &[f64], grad: &mut [f64], stats: &mut SolveStats) {
    let f = nlp.cost_gradient(x, grad);
    stats.cost_evals += 1;
    stats.gradient_evals += 1;
    finish_at(nlp, x, f, grad, stats);
}

/// Records the objective `f` and projected gradient (from `grad`, both at `x`) in `stats`. The
/// backend's status stays its own claim, judged by the harness's verification; only a returned
/// point whose objective or gradient is not finite is reported as `Failed(NonFinite)`.
pub(crate) fn finish_at(nlp: &dyn Nlp, x: &[f64], f: f64, grad: &[f64], stats: &mut SolveStats) {
    stats.objective = f;
    stats.projected_gradient = projected_gradient_norm(x, grad, nlp.lower(), nlp.upper());
    if !f.is_finite() || grad.iter().any(|g| !g.is_finite()) {
        stats.status = SolveStatus::Failed(FailReason::NonFinite);
    }
}

/// `tol` relative to the size of the objective `f` at the start: `tol·(1 + |f|)`, or `tol` itself
/// when `f` is not finite (the stopping tolerances of L-BFGS and Nelder–Mead).
pub(crate) fn relative_tol(tol: f64, f: f64) -> f64 {
    tol * (1.0 + if f.is_finite() { f.abs() } else { 0.0 })
}

pub(crate) fn positive(field: &'static str, v: f64) -> Result<(), SolverError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SolverError::Settings {
            field,
            reason: format!("must be a finite number > 0, got {v}"),
        })
    }
}

/// The largest L-BFGS memory (stored pairs) a backend accepts: each pair holds two vectors of
/// the problem's dimension.
pub const MAX_LBFGS_MEMORY: usize = 1000;

/// A memory in 1 ..= [`MAX_LBFGS_MEMORY`].
pub(crate) fn memory(field: &'static str, m: usize) -> Result<(), SolverError> {
    if (1..=MAX_LBFGS_MEMORY).contains(&m) {
        Ok(())
    } else {
        Err(SolverError::Settings {
            field,
            reason: format!("must lie in 1 ..= {MAX_LBFGS_MEMORY}, got {m}"),
        })
    }
}

pub(crate) fn at_least_one(field: &'static str, v: u64) -> Result<(), SolverError> {
    if v >= 1 {
        Ok(())
    } else {
        Err(SolverError::Settings {
            field,
            reason: "must be at least 1".into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tolerances_relative_to_the_objective_by_hand() {
        assert_eq!(relative_tol(0.25, 3.0), 1.0);
        assert_eq!(relative_tol(0.25, -3.0), 1.0);
        assert_eq!(relative_tol(0.25, f64::NAN), 0.25);
        assert_eq!(relative_tol(0.25, f64::INFINITY), 0.25);
    }

    #[test]
    fn extra_counters_are_named_and_read_back() {
        let mut e = Extra::of(&EXTRA_NAMES);
        e.add(crate::QP_SOLVES, 3);
        e.add(crate::QP_SOLVES, 2);
        e.add(crate::QP_SPARSE, 1);
        assert_eq!(e.get(crate::QP_SOLVES), 5);
        assert_eq!(e.get(crate::QP_REDUCED), 0);
        assert_eq!(Extra::default().get(crate::QP_SOLVES), 0);
        let json = serde_json::to_value(e).unwrap();
        assert_eq!(json["qp_solves"], 5);
        assert_eq!(json["descent_fallbacks"], 0);
        assert_eq!(json.as_object().unwrap().len(), EXTRA_NAMES.len());
        let back: Extra = serde_json::from_value(json).unwrap();
        assert_eq!(back, e);
        assert_eq!(serde_json::to_string(&Extra::default()).unwrap(), "{}");
        let bad = serde_json::from_str::<Extra>(r#"{"qp_solvez": 1}"#).unwrap_err();
        assert!(
            bad.to_string().contains("unknown counter `qp_solvez`"),
            "{bad}"
        );
        // the SQP's positions name its counters
        use crate::sqp::counter;
        for (i, name) in [
            (counter::QP_SOLVES, crate::QP_SOLVES),
            (counter::QP_REDUCED, crate::QP_REDUCED),
            (counter::QP_REFINED, crate::QP_REFINED),
            (counter::QP_STAGEWISE, crate::QP_STAGEWISE),
            (counter::QP_SPARSE, crate::QP_SPARSE),
            (counter::DESCENT_FALLBACKS, crate::DESCENT_FALLBACKS),
        ] {
            assert_eq!(EXTRA_NAMES[i], name);
            let mut at = Extra::of(&EXTRA_NAMES);
            at.add_at(i, 4);
            assert_eq!(at.get(name), 4, "{name}");
        }
        // no allocation, and small enough to return by value every solve
        assert!(std::mem::size_of::<Extra>() <= 96);
    }
}
