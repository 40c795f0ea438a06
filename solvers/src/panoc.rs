//! OpEn's PANOC (crate `optimization_engine`) as a peer backend: an external, state-of-the-art
//! embedded NMPC solver behind the same [`Nlp`], so every report compares mpcrl's backends with it.
//!
//! The box is PANOC's own constraint set (a `Rectangle`, handled by projection); the cache (OpEn's
//! "allocate once, solve every step" memory) is kept and reused for problems of one dimension.

use std::cell::Cell;
use std::time::Duration;

use optimization_engine::constraints::Rectangle;
use optimization_engine::core::panoc::{PANOCCache, PANOCOptimizer};
use optimization_engine::core::{ExitStatus, Problem, SolverStatus};
use serde::{Deserialize, Serialize};

use crate::backend::{
    at_least_one, check_problem, clamp_into, finish, positive, Backend, FailReason, SolveStats,
    SolveStatus, SolverError,
};
use crate::nlp::Nlp;

/// Settings of [`Panoc`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PanocSettings {
    /// Tolerance on the fixed-point residual γ‖u − T(u)‖ (default 1e-8).
    pub tolerance: f64,
    /// L-BFGS memory (default 10).
    pub lbfgs_memory: usize,
    /// Maximum iterations (default 2000).
    pub max_iter: u64,
}

impl Default for PanocSettings {
    fn default() -> Self {
        PanocSettings {
            tolerance: 1e-8,
            lbfgs_memory: 10,
            max_iter: 2000,
        }
    }
}

impl PanocSettings {
    /// How the backend honours the box (the same for any settings).
    pub fn bounds_handling(&self) -> String {
        "native: projection onto the box (OpEn's Rectangle) inside PANOC's forward-backward steps"
            .into()
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SolverError> {
        positive("tolerance", self.tolerance)?;
        crate::backend::memory("lbfgs_memory", self.lbfgs_memory)?;
        at_least_one("max_iter", self.max_iter)
    }
}

/// PANOC backend; see the module documentation.
pub struct Panoc {
    settings: PanocSettings,
    cache: Option<(usize, PANOCCache)>,
    grad: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    start: Vec<f64>,
    time_limit: Option<Duration>,
}

impl Panoc {
    /// Creates the backend after validating `settings`.
    pub fn new(settings: PanocSettings) -> Result<Self, SolverError> {
        settings.validate()?;
        Ok(Panoc {
            settings,
            cache: None,
            grad: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            start: Vec::new(),
            time_limit: None,
        })
    }
}

impl Backend for Panoc {
    fn set_time_limit(&mut self, limit: Option<Duration>) {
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
        if self.cache.as_ref().map(|(d, _)| *d) != Some(n) {
            self.cache = Some((n, PANOCCache::new(n, set.tolerance, set.lbfgs_memory)));
        }
        self.grad.resize(n, 0.0);
        // buffers kept between solves: no allocation per solve
        self.lo.clear();
        self.lo.extend_from_slice(nlp.lower());
        self.hi.clear();
        self.hi.extend_from_slice(nlp.upper());
        let rect = Rectangle::new(Some(&self.lo), Some(&self.hi));
        let (costs, grads) = (Cell::new(0u64), Cell::new(0u64));
        let non_finite = Cell::new(false);
        let gradient = |u: &[f64], g: &mut [f64]| {
            grads.set(grads.get() + 1);
            nlp.cost_gradient(u, g);
            if g.iter().any(|v| !v.is_finite()) {
                non_finite.set(true);
                return Err(optimization_engine::SolverError::NotFiniteComputation(
                    "non-finite objective or gradient",
                ));
            }
            Ok(())
        };
        let cost = |u: &[f64], c: &mut f64| {
            costs.set(costs.get() + 1);
            *c = nlp.cost(u);
            if !c.is_finite() {
                non_finite.set(true);
                return Err(optimization_engine::SolverError::NotFiniteComputation(
                    "non-finite objective or gradient",
                ));
            }
            Ok(())
        };
        let problem = Problem::new(&rect, gradient, cost);
        let cache = &mut self.cache.as_mut().expect("cache just sized").1;
        let mut opt = PANOCOptimizer::new(problem, cache)
            .with_tolerance(set.tolerance)
            .with_max_iter(set.max_iter.min(usize::MAX as u64) as usize);
        if let Some(l) = self.time_limit {
            opt = opt.with_max_duration(l);
        }
        x.copy_from_slice(x0);
        clamp_into(nlp, x);
        self.start.clear();
        self.start.extend_from_slice(x);
        let mut stats = SolveStats::new(SolveStatus::IterationLimit);
        record_run(opt.solve(x), non_finite.get(), &mut stats);
        if x.iter().any(|v| !v.is_finite()) {
            x.copy_from_slice(&self.start);
        }
        clamp_into(nlp, x);
        // OpEn's gradient callback evaluates the objective too (`Nlp::cost_gradient`)
        stats.cost_evals = costs.get() + grads.get();
        stats.gradient_evals = grads.get();
        finish(nlp, x, &mut self.grad, &mut stats);
        Ok(stats)
    }
}

/// The iterations and status of PANOC's run into `stats`; `non_finite`: whether a callback met
/// a non-finite objective or gradient.
fn record_run(
    run: Result<SolverStatus<f64>, optimization_engine::SolverError>,
    non_finite: bool,
    stats: &mut SolveStats,
) {
    match run {
        Ok(s) => {
            stats.iterations = s.iterations() as u64;
            stats.status = match s.exit_status() {
                ExitStatus::Converged => SolveStatus::Converged,
                ExitStatus::NotConvergedIterations => SolveStatus::IterationLimit,
                ExitStatus::NotConvergedOutOfTime => SolveStatus::Deadline,
            };
        }
        Err(e) => {
            stats.status = if non_finite {
                SolveStatus::Failed(FailReason::NonFinite)
            } else {
                SolveStatus::Failed(FailReason::Library(format!("{e:?}")))
            };
        }
    }
}
