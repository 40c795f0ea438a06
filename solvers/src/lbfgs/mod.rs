//! argmin's L-BFGS on a sine reparameterisation of the box.
//!
//! argmin's L-BFGS is unconstrained. Each bounded variable is written as
//! `u = c + r·sin(z)` with `c = (lower + upper)/2`, `r = (upper − lower)/2`, so every `z` maps
//! into the box and an active bound is an ordinary, non-degenerate minimum in `z`
//! (`z = ±π/2`). A `tanh` map, tried before, reports convergence far from the optimum when bounds
//! are active (its derivative vanishes only asymptotically). Besides argmin's own tests, the run
//! stops as soon as an iterate is stationary in the original variables (`tol_stationary`, through
//! argmin's `Solver::terminate` hook): argmin's gradient test in `z` alone needs `z`-gradients far
//! below the stationarity they stand for near active bounds, so it kept iterating long after
//! the optimum was reached. Starts in the outer half of the box (warm starts) are scaled by the
//! Hessian diagonal (`precondition`). Variables with one infinite bound use
//! `u = lower + z²` (or `upper − z²`); free variables are used as they are. The start is pulled a
//! relative margin inside the box, since `sin` is stationary at the bounds themselves. Returned
//! points are clamped into the box, so they lie within the bounds exactly.

use argmin::core::{Executor, State, TerminationReason};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use serde::{Deserialize, Serialize};

use crate::backend::{
    at_least_one, check_problem, clamp_into, finish, finish_at, positive, relative_tol, Backend,
    FailReason, SolveStats, SolveStatus, SolverError,
};
use crate::nlp::Nlp;

mod reparam;

use reparam::{Map, Reparam, StopWhenStationary};

/// Settings of [`Lbfgs`]. Build with `LbfgsSettings::default()` and the validating `with_*` methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LbfgsSettings {
    /// Number of stored correction pairs (default 10).
    pub memory: usize,
    /// Maximum iterations (default 1000).
    pub max_iter: u64,
    /// Gradient tolerance in `z`, relative to 1 + |f(x0)| (default 1e-11).
    pub tol_grad: f64,
    /// Absolute change of the objective between iterations that counts as converged (default 0:
    /// only an unchanged objective).
    pub tol_cost: f64,
    /// Relative margin by which a start on a bound is pulled inside (default 1e-3).
    pub start_margin: f64,
    /// Stop as soon as the iterate is stationary in the original variables by the harness's own
    /// scale-invariant measure ([`crate::stationarity`]) within tol (default 1e-8, a hundred times
    /// below the harness's tolerance). argmin's gradient test in `z` (`tol_grad`) stays as well;
    /// near an active bound it needs `z`-gradients far below the stationarity it stands for.
    pub tol_stationary: f64,
    /// Scale each variable by the curvature of the objective along it at the start (the
    /// problem's Hessian diagonal in `z`, floored at 1e-2 of the largest), so that L-BFGS starts
    /// on unit curvatures: only when the problem has a Hessian and some variable starts in the
    /// outer half of its box, where `sin` bends the curvature (warm starts near saturated
    /// actions). A start at the box centre is left unscaled: measured on the actor problems, the
    /// Hessian at zero actions misleads (with v = 0, ω barely moves the cost) and cold solves
    /// took longer and more often ended in another local minimum (default true).
    pub precondition: bool,
    /// Stopping rule when argmin's line search ends with an error: the best point counts as
    /// converged when its scale-invariant stationarity measure ([`crate::stationarity`]) is at
    /// most this (default 1e-6).
    pub stationarity_tol: f64,
}

impl Default for LbfgsSettings {
    fn default() -> Self {
        LbfgsSettings {
            memory: 10,
            max_iter: 1000,
            tol_grad: 1e-11,
            tol_cost: 0.0,
            start_margin: 1e-3,
            tol_stationary: 1e-8,
            precondition: true,
            stationarity_tol: 1e-6,
        }
    }
}

impl LbfgsSettings {
    /// How the backend honours the box, in words written from these settings.
    pub fn bounds_handling(&self) -> String {
        format!(
            "reparameterised: u = c + r·sin(z) per bounded variable, start pulled {:e} inside; result clamped",
            self.start_margin
        )
    }

    /// Sets the memory (1 ..= [`crate::MAX_LBFGS_MEMORY`]).
    pub fn with_memory(mut self, m: usize) -> Result<Self, SolverError> {
        crate::backend::memory("memory", m)?;
        self.memory = m;
        Ok(self)
    }
    /// Sets the iteration limit (≥ 1).
    pub fn with_max_iter(mut self, v: u64) -> Result<Self, SolverError> {
        at_least_one("max_iter", v)?;
        self.max_iter = v;
        Ok(self)
    }
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SolverError> {
        crate::backend::memory("memory", self.memory)?;
        at_least_one("max_iter", self.max_iter)?;
        positive("tol_grad", self.tol_grad)?;
        positive("tol_stationary", self.tol_stationary)?;
        positive("stationarity_tol", self.stationarity_tol)?;
        if !(self.tol_cost >= 0.0 && self.tol_cost.is_finite()) {
            return Err(SolverError::Settings {
                field: "tol_cost",
                reason: "must be finite and ≥ 0".into(),
            });
        }
        if !(self.start_margin > 0.0 && self.start_margin < 0.5) {
            return Err(SolverError::Settings {
                field: "start_margin",
                reason: "must lie in (0, 0.5)".into(),
            });
        }
        Ok(())
    }
}

/// argmin L-BFGS backend; see the module documentation.
pub struct Lbfgs {
    settings: LbfgsSettings,
    maps: Vec<Map>,
    scale: Vec<f64>,
    hess: Vec<f64>,
    grad: Vec<f64>,
    /// The stage model of a stage-wise problem (its Hessian diagonal without the dense
    /// Hessian), with its scratch.
    stage: Option<(crate::nlp::StageModel, Vec<f64>, Vec<f64>)>,
    time_limit: Option<std::time::Duration>,
}

impl Lbfgs {
    /// Creates the backend after validating `settings`.
    pub fn new(settings: LbfgsSettings) -> Result<Self, SolverError> {
        settings.validate()?;
        Ok(Lbfgs {
            settings,
            maps: Vec::new(),
            scale: Vec::new(),
            hess: Vec::new(),
            grad: Vec::new(),
            stage: None,
            time_limit: None,
        })
    }
    /// The settings in use.
    pub fn settings(&self) -> &LbfgsSettings {
        &self.settings
    }
}

impl Backend for Lbfgs {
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
        let set = self.settings.clone();
        let set = &set;
        self.maps.clear();
        self.maps.extend(
            nlp.lower()
                .iter()
                .zip(nlp.upper())
                .map(|(&l, &h)| Map::new(l, h)),
        );
        self.grad.resize(n, 0.0);
        let mut start = x0.to_vec();
        clamp_into(nlp, &mut start);
        let z0: Vec<f64> = start
            .iter()
            .zip(&self.maps)
            .map(|(&u, m)| m.inverse(u, set.start_margin))
            .collect();

        let (pre_grads, pre_hessians) = self.precondition(nlp, &start, &z0);
        let z0: Vec<f64> = z0.iter().zip(&self.scale).map(|(z, s)| z / s).collect();
        let problem = Reparam::new(nlp, &self.maps, &self.scale, &start);
        // argmin's start (the start pulled inside the box) is evaluated here once: argmin's
        // first cost and gradient read it from the cache; the start itself is a candidate too
        // when the pull moved it
        let f0 = problem.start_value(&z0, &start);
        let outcome = self.run_argmin(&problem, z0, f0)?;

        let mut stats = SolveStats::new(SolveStatus::IterationLimit);
        (stats.iterations, stats.status) = status_of(outcome, &problem);
        // + 3: the gradient scale's reference points
        stats.cost_evals = problem.cost_evals.get() + pre_grads + 3;
        stats.gradient_evals = problem.grad_evals.get() + pre_grads + 3;
        stats.hessian_evals = pre_hessians;
        returned_point(
            nlp,
            &problem,
            x,
            &mut self.grad,
            set.stationarity_tol,
            &mut stats,
        );
        Ok(stats)
    }
}

impl Lbfgs {
    /// Runs argmin's L-BFGS (stopped early when stationary) on `problem` from `z0`, its
    /// gradient tolerance relative to the start's objective `f0`: its iterations and
    /// termination reason, or the error it stopped with.
    fn run_argmin(
        &self,
        problem: &Reparam,
        z0: Vec<f64>,
        f0: f64,
    ) -> Result<Result<(u64, Option<TerminationReason>), argmin::core::Error>, SolverError> {
        let set = &self.settings;
        let tol_grad = relative_tol(set.tol_grad, f0);

        let solver = LBFGS::new(MoreThuenteLineSearch::new(), set.memory)
            .with_tolerance_grad(tol_grad)
            .and_then(|s| s.with_tolerance_cost(set.tol_cost))
            .map_err(|e| SolverError::Settings {
                field: "tol_grad",
                reason: e.to_string(),
            })?;
        let solver = StopWhenStationary {
            inner: solver,
            problem,
            tol: set.tol_stationary,
        };
        let mut exec = Executor::new(problem, solver)
            .configure(|state| state.param(z0).max_iters(set.max_iter))
            .timer(false);
        if let Some(l) = self.time_limit {
            exec = exec.timeout(l);
        }
        Ok(exec.run().map(|res| {
            let state = res.state();
            (state.get_iter(), state.get_termination_reason().cloned())
        }))
    }
}

impl Lbfgs {
    /// The diagonal scaling from the Hessian in z at the start: w = z / s with
    /// s = 1/√max(|∂²f/∂zᵢ²|, floor), floor 1e-2 of the largest, so that argmin's L-BFGS starts
    /// on unit curvatures (only with `precondition`, a Hessian, and a start off the box centre).
    /// Returns the gradient and Hessian evaluations it made.
    fn precondition(&mut self, nlp: &dyn Nlp, start: &[f64], z0: &[f64]) -> (u64, u64) {
        let n = nlp.dim();
        let set = &self.settings;
        self.scale.clear();
        self.scale.resize(n, 1.0);
        let off_centre = self
            .maps
            .iter()
            .zip(z0)
            .any(|(m, z)| matches!(m, Map::Sine { .. }) && z.sin().abs() >= 0.5);
        if !(set.precondition && off_centre && nlp.has_hessian()) {
            return (0, 0);
        }
        nlp.cost_gradient(start, &mut self.grad);
        let mut hessians = 0;
        if !self.hessian_diagonal(nlp, start, &mut hessians) {
            return (1, hessians);
        }
        let mut curv_max = 0.0_f64;
        for i in 0..n {
            let (m, z) = (self.maps[i], z0[i]);
            let d = m.derivative(z);
            let c = (self.hess[i] * d * d + self.grad[i] * m.second_derivative(z)).abs();
            self.scale[i] = c;
            curv_max = curv_max.max(c);
        }
        let floor = (1e-2 * curv_max).max(1e-12);
        for v in self.scale.iter_mut() {
            let s = 1.0 / v.max(floor).sqrt();
            *v = if s.is_finite() && curv_max.is_finite() {
                s
            } else {
                1.0
            };
        }
        (1, hessians)
    }
}

impl Lbfgs {
    /// The Hessian's diagonal at `u` into `hess[..n]`: from the stage model of a stage-wise
    /// problem ([`crate::StageModel::condensed_diagonal`], O(N²) flops), otherwise read off the
    /// dense Hessian (N = 120: 2.5 ms a warm start, about half of a step). `false` when neither
    /// is available. Each evaluation of the stage model or the Hessian adds one to `evals`.
    fn hessian_diagonal(&mut self, nlp: &dyn Nlp, u: &[f64], evals: &mut u64) -> bool {
        let n = nlp.dim();
        if let Some(sw) = nlp.stagewise() {
            let shape = sw.shape();
            let (stages, nx, nu) = shape;
            if stages * nu == n && nx > 0 {
                if self.stage.as_ref().map(|s| (s.0.n, s.0.nx, s.0.nu)) != Some(shape) {
                    self.stage = Some((
                        crate::nlp::StageModel::new(shape),
                        vec![0.0; nx],
                        vec![0.0; nx],
                    ));
                }
                let (m, dx, next) = self.stage.as_mut().expect("sized above");
                *evals += 1;
                if sw.stage_model(u, m) {
                    self.hess.resize(n, 0.0);
                    m.condensed_diagonal(&mut self.hess[..n], dx, next);
                    return self.hess[..n].iter().all(|v| v.is_finite());
                }
            }
        }
        self.hess.resize(n * n, 0.0);
        *evals += 1;
        if !nlp.hessian(u, &mut self.hess) {
            return false;
        }
        for i in 0..n {
            self.hess[i] = self.hess[i * n + i];
        }
        true
    }
}

/// The returned point into `x`: the stationary iterate when the stopping test found one, else
/// the best point evaluated, clamped into the box, with its objective and gradient (into
/// `grad`) in `stats`; a library error at a point stationary within `stationarity_tol` counts
/// as converged.
fn returned_point(
    nlp: &dyn Nlp,
    problem: &Reparam,
    x: &mut [f64],
    grad: &mut [f64],
    stationarity_tol: f64,
    stats: &mut SolveStats,
) {
    // the stationary iterate when the stopping test found one, else the best point evaluated
    match problem.stationary.borrow().as_deref() {
        Some(u) => x.copy_from_slice(u),
        None => x.copy_from_slice(&problem.best_u.borrow()),
    }
    clamp_into(nlp, x);
    let library_error = matches!(stats.status, SolveStatus::Failed(FailReason::Library(_)));
    // the returned point is usually the last one evaluated: its objective and gradient are
    // at hand (the harness still re-evaluates it independently)
    if problem.last_valid.get() && problem.u.borrow().as_slice() == &*x {
        grad.copy_from_slice(&problem.g.borrow());
        finish_at(nlp, x, problem.last_f.get(), grad, stats);
    } else {
        finish(nlp, x, grad, stats);
    }
    // argmin stops with an error when its line search can make no more progress; if the best
    // point passes the stationarity check that is convergence, verified independently.
    let measure = crate::stationarity::stationarity(
        x,
        grad,
        nlp.lower(),
        nlp.upper(),
        problem.gradient_scale,
    );
    if library_error && crate::stationarity::within(measure, stationarity_tol) {
        stats.status = SolveStatus::Converged;
    }
}

/// The iterations and status of argmin's run: its iterations and termination reason, or the
/// error it stopped with.
fn status_of(
    run: Result<(u64, Option<TerminationReason>), argmin::core::Error>,
    problem: &Reparam,
) -> (u64, SolveStatus) {
    match run {
        Ok((iterations, reason)) => {
            let status = match reason.as_ref() {
                Some(TerminationReason::SolverConverged) => SolveStatus::Converged,
                Some(TerminationReason::MaxItersReached) => SolveStatus::IterationLimit,
                Some(TerminationReason::Timeout) => SolveStatus::Deadline,
                Some(other) => SolveStatus::Failed(FailReason::Library(other.text().to_string())),
                None => SolveStatus::Failed(FailReason::Library("no termination reason".into())),
            };
            (iterations, status)
        }
        Err(e) => {
            let status = if problem.non_finite.get() {
                SolveStatus::Failed(FailReason::NonFinite)
            } else {
                SolveStatus::Failed(FailReason::Library(e.to_string()))
            };
            (problem.grad_evals.get(), status)
        }
    }
}

#[cfg(test)]
mod tests;
