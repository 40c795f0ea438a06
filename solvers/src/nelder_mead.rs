//! argmin's Nelder–Mead simplex with projection, a penalty and an evaluation cap.
//!
//! The simplex moves in ℝⁿ; a vertex `x` is scored `f(P(x)) + μ‖x − P(x)‖²` with `P` the
//! projection onto the box, so a point outside is always worse than its projection and the best
//! vertex can be taken to lie within the box. The returned point is the best projected point
//! evaluated. The initial simplex steps a fraction of each variable's range from the start,
//! towards the inside of the box. After the simplex collapses it is rebuilt around the best
//! point (a restart) while that still improves the objective. The evaluation cap is enforced by
//! the adapter: once reached, evaluation stops and the best point so far is returned with
//! [`SolveStatus::EvaluationLimit`](crate::SolveStatus::EvaluationLimit).

use std::cell::{Cell, RefCell};

use argmin::core::{CostFunction, Error, Executor, State, TerminationReason};
use argmin::solver::neldermead::NelderMead as ArgminNelderMead;
use serde::{Deserialize, Serialize};

use crate::backend::{
    at_least_one, check_problem, clamp_into, finish, positive, relative_tol, Backend, FailReason,
    SolveStats, SolveStatus, SolverError,
};
use crate::nlp::Nlp;

/// Settings of [`NelderMead`]. Build with `NelderMeadSettings::default()` and the validating
/// `with_*` methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NelderMeadSettings {
    /// Maximum objective evaluations over all restarts (default 20000).
    pub max_evals: u64,
    /// Standard deviation of the vertex costs at which a simplex has converged, relative to
    /// 1 + |f(x0)| (default 1e-13).
    pub sd_tol: f64,
    /// Initial simplex step as a fraction of each variable's range (default 0.1).
    pub initial_step: f64,
    /// Maximum restarts after the first simplex has converged (default 3).
    pub restarts: u32,
    /// Penalty weight μ outside the box (default 1e3).
    pub penalty: f64,
}

impl Default for NelderMeadSettings {
    fn default() -> Self {
        NelderMeadSettings {
            max_evals: 20_000,
            sd_tol: 1e-13,
            initial_step: 0.1,
            restarts: 3,
            penalty: 1e3,
        }
    }
}

impl NelderMeadSettings {
    /// How the backend honours the box, in words written from these settings.
    pub fn bounds_handling(&self) -> String {
        format!(
            "projected: f(P(x)) + {:e}·‖x − P(x)‖² outside the box; best projected point returned",
            self.penalty
        )
    }

    /// Sets the evaluation cap (≥ 1).
    pub fn with_max_evals(mut self, v: u64) -> Result<Self, SolverError> {
        at_least_one("max_evals", v)?;
        self.max_evals = v;
        Ok(self)
    }
    /// Sets the simplex tolerance (> 0).
    pub fn with_sd_tol(mut self, v: f64) -> Result<Self, SolverError> {
        positive("sd_tol", v)?;
        self.sd_tol = v;
        Ok(self)
    }
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SolverError> {
        at_least_one("max_evals", self.max_evals)?;
        positive("sd_tol", self.sd_tol)?;
        positive("initial_step", self.initial_step)?;
        positive("penalty", self.penalty)?;
        if self.initial_step > 1.0 {
            return Err(SolverError::Settings {
                field: "initial_step",
                reason: "must be ≤ 1".into(),
            });
        }
        Ok(())
    }
}

struct Penalised<'a> {
    nlp: &'a dyn Nlp,
    penalty: f64,
    cap: u64,
    u: RefCell<Vec<f64>>,
    best_u: RefCell<Vec<f64>>,
    best_f: Cell<f64>,
    evals: Cell<u64>,
    capped: Cell<bool>,
}

impl<'a> Penalised<'a> {
    /// The penalised problem of `nlp` with the settings' penalty and evaluation cap, its best
    /// point so far the (clamped) `start`, not yet evaluated.
    fn new(nlp: &'a dyn Nlp, set: &NelderMeadSettings, start: &[f64]) -> Self {
        Penalised {
            nlp,
            penalty: set.penalty,
            cap: set.max_evals,
            u: RefCell::new(vec![0.0; nlp.dim()]),
            best_u: RefCell::new(start.to_vec()),
            best_f: Cell::new(f64::INFINITY),
            evals: Cell::new(0),
            capped: Cell::new(false),
        }
    }

    /// The status of a round argmin ended with the error `e`: the evaluation limit when the
    /// cap stopped it, else a library failure.
    fn error_status(&self, e: &Error) -> SolveStatus {
        if self.capped.get() {
            SolveStatus::EvaluationLimit
        } else {
            SolveStatus::Failed(FailReason::Library(e.to_string()))
        }
    }
}

impl CostFunction for &Penalised<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Vec<f64>) -> Result<f64, Error> {
        if self.evals.get() >= self.cap {
            self.capped.set(true);
            return Err(Error::msg("evaluation cap reached"));
        }
        self.evals.set(self.evals.get() + 1);
        let mut u = self.u.borrow_mut();
        u.copy_from_slice(x);
        clamp_into(self.nlp, &mut u);
        let f = self.nlp.cost(&u);
        if !f.is_finite() {
            return Ok(f64::MAX);
        }
        if f < self.best_f.get() {
            self.best_f.set(f);
            self.best_u.borrow_mut().copy_from_slice(&u);
        }
        let dist2: f64 = x.iter().zip(u.iter()).map(|(a, b)| (a - b) * (a - b)).sum();
        Ok(f + self.penalty * dist2)
    }
}

/// argmin Nelder–Mead backend; see the module documentation.
pub struct NelderMead {
    settings: NelderMeadSettings,
    grad: Vec<f64>,
    time_limit: Option<std::time::Duration>,
}

impl NelderMead {
    /// Creates the backend after validating `settings`.
    pub fn new(settings: NelderMeadSettings) -> Result<Self, SolverError> {
        settings.validate()?;
        Ok(NelderMead {
            settings,
            grad: Vec::new(),
            time_limit: None,
        })
    }
    /// The settings in use.
    pub fn settings(&self) -> &NelderMeadSettings {
        &self.settings
    }
}

fn simplex(nlp: &dyn Nlp, centre: &[f64], frac: f64) -> Vec<Vec<f64>> {
    let mut vertices = vec![centre.to_vec()];
    for i in 0..centre.len() {
        let (lo, hi) = (nlp.lower()[i], nlp.upper()[i]);
        let range = if lo.is_finite() && hi.is_finite() {
            hi - lo
        } else {
            centre[i].abs().max(1.0)
        };
        let mut step = frac * range;
        if step == 0.0 {
            step = frac;
        }
        // towards the inside of the box
        if centre[i] + step > hi {
            step = -step;
        }
        let mut v = centre.to_vec();
        v[i] += step;
        vertices.push(v);
    }
    vertices
}

/// Whether to restart after round `round` (0 the first simplex) ended with `status` and best
/// objective `best`, `last_best` the best after the round before: not at the deadline, and after
/// the first round only while a round improves the objective by more than `sd_tol`.
fn another_round(status: &SolveStatus, round: u32, best: f64, last_best: f64, sd_tol: f64) -> bool {
    *status != SolveStatus::Deadline && (round == 0 || best < last_best - sd_tol)
}

/// The status of a round argmin ended normally, from its termination reason.
fn round_status<S: State>(state: &S) -> SolveStatus {
    match state.get_termination_reason() {
        Some(TerminationReason::SolverConverged) => SolveStatus::Converged,
        Some(TerminationReason::Timeout) => SolveStatus::Deadline,
        Some(other) => SolveStatus::Failed(FailReason::Library(other.text().to_string())),
        None => SolveStatus::Failed(FailReason::Library("no termination reason".into())),
    }
}

impl Backend for NelderMead {
    fn set_time_limit(&mut self, limit: Option<std::time::Duration>) {
        self.time_limit = limit;
    }

    fn solve(
        &mut self,
        nlp: &dyn Nlp,
        x0: &[f64],
        x: &mut [f64],
    ) -> Result<SolveStats, SolverError> {
        check_problem(nlp, x0, x)?;
        let n = nlp.dim();
        let set = &self.settings;
        self.grad.resize(n, 0.0);
        let mut start = x0.to_vec();
        clamp_into(nlp, &mut start);
        let problem = Penalised::new(nlp, set, &start);
        let f0 = nlp.cost(&start);
        let sd_tol = relative_tol(set.sd_tol, f0);
        let mut stats = SolveStats::new(SolveStatus::IterationLimit);
        let mut centre = start;
        let mut last_best = f64::INFINITY;
        let started = std::time::Instant::now();
        for round in 0..=set.restarts {
            // argmin evaluates the whole simplex in `init` and cannot stop there: start a round
            // only when the cap leaves room for it
            if problem.evals.get() + n as u64 + 1 > set.max_evals {
                stats.status = SolveStatus::EvaluationLimit;
                break;
            }
            let solver = ArgminNelderMead::new(simplex(nlp, &centre, set.initial_step))
                .with_sd_tolerance(sd_tol)
                .map_err(|e| SolverError::Settings {
                    field: "sd_tol",
                    reason: e.to_string(),
                })?;
            let mut exec = Executor::new(&problem, solver)
                .configure(|state| state.max_iters(u64::MAX))
                .timer(false);
            if let Some(l) = self.time_limit {
                let left = l.saturating_sub(started.elapsed());
                if left.is_zero() {
                    stats.status = SolveStatus::Deadline;
                    break;
                }
                exec = exec.timeout(left);
            }
            let outcome = exec.run();
            match outcome {
                Ok(res) => {
                    stats.iterations += res.state().get_iter();
                    stats.status = round_status(res.state());
                }
                Err(e) => {
                    stats.status = problem.error_status(&e);
                    break;
                }
            }
            let best = problem.best_f.get();
            if !another_round(&stats.status, round, best, last_best, sd_tol) {
                break;
            }
            last_best = best;
            centre.copy_from_slice(&problem.best_u.borrow());
        }
        stats.cost_evals = problem.evals.get() + 1;
        x.copy_from_slice(&problem.best_u.borrow());
        clamp_into(nlp, x);
        finish(nlp, x, &mut self.grad, &mut stats);
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f = (x₀ − 0.5)² on the box `lo ..= hi` (one variable per bound pair; the others are 0).
    struct Bowl {
        lo: Vec<f64>,
        hi: Vec<f64>,
    }

    impl Nlp for Bowl {
        fn dim(&self) -> usize {
            self.lo.len()
        }
        fn lower(&self) -> &[f64] {
            &self.lo
        }
        fn upper(&self) -> &[f64] {
            &self.hi
        }
        fn cost(&self, x: &[f64]) -> f64 {
            (x[0] - 0.5).powi(2)
        }
        fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
            g.fill(0.0);
            g[0] = 2.0 * (x[0] - 0.5);
            self.cost(x)
        }
    }

    /// The initial simplex by hand, with steps of a quarter of each range (exact in binary): a
    /// finite box, a start whose step would leave the box (the step turns inwards), a step that
    /// ends exactly on the bound (kept), a half-infinite and a free variable (the range is
    /// max(|centre|, 1)) and a variable fixed by equal bounds (the fraction itself, inwards).
    #[test]
    fn the_initial_simplex_by_hand() {
        let inf = f64::INFINITY;
        let nlp = Bowl {
            lo: vec![1.0, 1.0, 0.0, 0.0, -inf, 1.0],
            hi: vec![3.0, 3.0, 4.0, inf, inf, 1.0],
        };
        let centre = [2.0, 2.75, 3.0, 2.0, -4.0, 1.0];
        let s = simplex(&nlp, &centre, 0.25);
        assert_eq!(s.len(), 7);
        assert_eq!(s[0], centre);
        let moved = [2.5, 2.25, 4.0, 2.5, -3.0, 0.75];
        for (i, v) in s[1..].iter().enumerate() {
            let mut want = centre;
            want[i] = moved[i];
            assert_eq!(v.as_slice(), want.as_slice(), "vertex {}", i + 1);
        }
    }

    /// The penalised score by hand: f at the projection plus μ times the squared distance to
    /// it; the best projected point is the first of equal objectives.
    #[test]
    fn the_penalised_score_by_hand() {
        let nlp = Bowl {
            lo: vec![0.0],
            hi: vec![1.0],
        };
        let p = Penalised {
            nlp: &nlp,
            penalty: 10.0,
            cap: 10,
            u: RefCell::new(vec![0.0]),
            best_u: RefCell::new(vec![0.0]),
            best_f: Cell::new(f64::INFINITY),
            evals: Cell::new(0),
            capped: Cell::new(false),
        };
        let score = |x: f64| (&p).cost(&vec![x]).unwrap();
        // outside: u = 1, f = 0.25, distance² = 0.25
        assert_eq!(score(1.5), 0.25 + 10.0 * 0.25);
        assert_eq!(*p.best_u.borrow(), [1.0]);
        assert_eq!(score(0.25), 0.0625);
        assert_eq!(score(0.75), 0.0625);
        assert_eq!(
            *p.best_u.borrow(),
            [0.25],
            "the first of two equal objectives stays"
        );
        assert_eq!(p.best_f.get(), 0.0625);
        assert_eq!(p.evals.get(), 3);
    }

    /// The restart rule by hand: always a second round after the first (unless at the
    /// deadline), then only while a round gains more than the tolerance.
    #[test]
    fn the_restart_rule_by_hand() {
        let inf = f64::INFINITY;
        let go = SolveStatus::Converged;
        assert!(another_round(&go, 0, 5.0, inf, 0.5));
        assert!(another_round(&go, 0, inf, inf, 0.5), "nothing finite yet");
        assert!(!another_round(&SolveStatus::Deadline, 0, 5.0, inf, 0.5));
        assert!(!another_round(&SolveStatus::Deadline, 2, 1.0, 5.0, 0.5));
        assert!(another_round(&go, 1, 4.0, 5.0, 0.5), "gained 1 > 0.5");
        assert!(!another_round(&go, 1, 4.5, 5.0, 0.5), "gained exactly 0.5");
        assert!(!another_round(&go, 2, 5.0, 5.0, 0.5), "no gain");
        assert!(!another_round(&go, 1, inf, inf, 0.5));
        assert!(another_round(
            &SolveStatus::IterationLimit,
            3,
            1.0,
            5.0,
            0.5
        ));
    }
}
