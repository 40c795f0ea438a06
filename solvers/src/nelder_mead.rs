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
    at_least_one, check_problem, clamp_into, finish, positive, Backend, FailReason, SolveStats,
    SolveStatus, SolverError,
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

impl Backend for NelderMead {
    fn set_time_limit(&mut self, limit: Option<std::time::Duration>) {
        self.time_limit = limit;
    }

    fn bounds_handling(&self) -> String {
        self.settings.bounds_handling()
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
        let problem = Penalised {
            nlp,
            penalty: set.penalty,
            cap: set.max_evals,
            u: RefCell::new(vec![0.0; n]),
            best_u: RefCell::new(start.clone()),
            best_f: Cell::new(f64::INFINITY),
            evals: Cell::new(0),
            capped: Cell::new(false),
        };
        let f0 = nlp.cost(&start);
        let sd_tol = set.sd_tol * (1.0 + if f0.is_finite() { f0.abs() } else { 0.0 });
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
                    stats.status = match res.state().get_termination_reason() {
                        Some(TerminationReason::SolverConverged) => SolveStatus::Converged,
                        Some(TerminationReason::Timeout) => SolveStatus::Deadline,
                        Some(other) => {
                            SolveStatus::Failed(FailReason::Library(other.text().to_string()))
                        }
                        None => {
                            SolveStatus::Failed(FailReason::Library("no termination reason".into()))
                        }
                    };
                }
                Err(e) => {
                    stats.status = if problem.capped.get() {
                        SolveStatus::EvaluationLimit
                    } else {
                        SolveStatus::Failed(FailReason::Library(e.to_string()))
                    };
                    break;
                }
            }
            let best = problem.best_f.get();
            // stop restarting at the deadline, or once a round no longer improves the objective
            if stats.status == SolveStatus::Deadline || (round > 0 && best >= last_best - sd_tol) {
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
