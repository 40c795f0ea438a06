//! Sequential quadratic programming with Clarabel QP subproblems.
//!
//! At an iterate `x` with gradient `g` and a positive-definite Hessian model `B`, the step `d`
//! solves the box QP
//!
//! ```text
//! min ½ dᵀBd + gᵀd   s.t.   lower − x ≤ d ≤ upper − x
//! ```
//!
//! written for Clarabel as `A d + s = b`, `s ∈ ℝ₊^{2n}` with `A = [I; −I]`,
//! `b = [upper − x; x − lower]`. An Armijo backtracking line search on the objective follows;
//! every trial point `x + αd` is a convex combination of two feasible points, so iterates stay
//! within the bounds (they are clamped as well, against round-off in the QP solution).
//!
//! Each QP is first tried on the free variables of a guessed active set (the previous QP's set;
//! at the first iteration the set read off the start: bounds the gradient presses against): one
//! Cholesky factorisation of the free block, accepted only when the step is feasible and the
//! multipliers of the held bounds have the right signs, which makes it the QP's exact optimum.
//! A failed check updates the guess (primal–dual active-set rule) up to `active_set_tries`
//! guesses; Clarabel solves the QP when none passes (`active_set_tries = 0` leaves every QP to
//! Clarabel).
//!
//! Stage-wise problems ([`crate::Stagewise`]: an optimal-control problem over N stages whose
//! condensed Hessian comes from per-stage Jacobians and Hessian blocks) with at least
//! `stagewise_min_stages` stages take a different QP step (riccati.rs): the same primal–dual
//! active-set guesses, each solved by one backward Riccati recursion and one forward pass with
//! the held controls as known inputs, O(N·(nx + nu)³) where the dense path factors a 2N × 2N
//! matrix; non-convex stages get the smallest shift σ of the free controls that makes every
//! pivot positive, and variables the gradient holds at a bound stay pinned there. When no guess
//! passes, Clarabel solves the QP in the stage model's sparse (multiple-shooting) form, each
//! stage's Hessian block with its negative eigenvalues clipped (sparse.rs, O(N) per KKT
//! factorisation); only when that fails too does the dense path (exact model, Clarabel) solve it.
//! The counters [`QP_STAGEWISE`] and [`QP_SPARSE`] of `SolveStats::extra` count the QPs of the
//! two stage-wise steps.
//!
//! The Hessian model is either the problem's exact Hessian made positive definite (active
//! variables on their own diagonal, the free block shifted until its smallest eigenvalue is δ,
//! δ relative to the largest |λ|), or a damped (Powell) BFGS update. The QP
//! keeps one dense upper-triangular sparsity pattern with structural zeros, so after the first
//! QP of a given dimension Clarabel's solver is reused through `update_P`, `update_q` and
//! `update_b` instead of being rebuilt.

mod dense;
mod hessian;
pub(crate) mod qp;
mod reduced;
mod riccati;
mod solve;
mod sparse;
mod workspace;

/// Counter of `SolveStats::extra`: QP subproblems solved.
pub const QP_SOLVES: &str = "qp_solves";
/// Counter: of the QPs, those solved on the free variables of a guessed active set, verified
/// by the QP's KKT conditions, without calling the QP solver.
pub const QP_REDUCED: &str = "qp_reduced";
/// Counter: of the QPs Clarabel solved, those with its iterative refinement on (from the first
/// iterate within √tol of stationarity, and for good once a step was cut back or lost descent).
pub const QP_REFINED: &str = "qp_refined";
/// Counter: of the QPs, those of a stage-wise problem solved by the Riccati recursion on a
/// guessed active set, verified by the QP's KKT conditions (`stagewise_min_stages`).
pub const QP_STAGEWISE: &str = "qp_stagewise";
/// Counter: of the QPs, those of a stage-wise problem that no active-set guess solved, solved
/// by Clarabel in the sparse (multiple-shooting) form of the stage model.
pub const QP_SPARSE: &str = "qp_sparse";
/// Counter: iterations whose QP step lost descent (to round-off near a flat stretch) and took
/// the projected gradient step scaled by the model's diagonal instead.
pub const DESCENT_FALLBACKS: &str = "descent_fallbacks";

/// The positions of the SQP's counters in the names it declares ([`crate::EXTRA_NAMES`]), for
/// [`crate::Extra::add_at`]: counting inside a solve looks no name up.
pub(crate) mod counter {
    /// [`super::QP_SOLVES`].
    pub(crate) const QP_SOLVES: usize = 0;
    /// [`super::QP_REDUCED`].
    pub(crate) const QP_REDUCED: usize = 1;
    /// [`super::QP_REFINED`].
    pub(crate) const QP_REFINED: usize = 2;
    /// [`super::QP_STAGEWISE`].
    pub(crate) const QP_STAGEWISE: usize = 3;
    /// [`super::QP_SPARSE`].
    pub(crate) const QP_SPARSE: usize = 4;
    /// [`super::DESCENT_FALLBACKS`].
    pub(crate) const DESCENT_FALLBACKS: usize = 5;
}

use serde::{Deserialize, Serialize};

use crate::backend::{at_least_one, positive, SolverError};
use workspace::Workspace;

/// Where the SQP's Hessian model comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HessianMode {
    /// The problem's exact Hessian, eigenvalue-regularised to be positive definite; damped BFGS
    /// when the problem provides no Hessian.
    Exact,
    /// Damped (Powell) BFGS, started from a scaled identity at every solve.
    DampedBfgs,
}

/// Settings of [`Sqp`]. Build with `SqpSettings::default()` and the validating `with_*` methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SqpSettings {
    /// Maximum SQP iterations (default 100; sqp-rti: 1).
    pub max_iter: u64,
    /// Maximum iterations of a solve that starts a sequence (no previous solution shifted into
    /// its start, `Backend::set_initial`): the real-time iteration's initialisation, as acados
    /// converges its first solve (default 100). The plain SQP uses `max_iter` throughout.
    pub initial_max_iter: u64,
    /// Stationarity tolerance: stop when the scale-invariant measure of
    /// [`crate::stationarity`] is at most tol (default 1e-7).
    pub tol: f64,
    /// Hessian model (default [`HessianMode::Exact`]).
    pub hessian: HessianMode,
    /// Eigenvalue floor δ relative to max(1, max|λ|) for the exact Hessian (default 1e-8).
    pub min_curvature: f64,
    /// Armijo sufficient-decrease constant (default 1e-4).
    pub armijo: f64,
    /// Maximum step halvings in the line search (default 40).
    pub max_backtracks: u32,
    /// Clarabel's gap and feasibility tolerances (default 1e-10).
    pub qp_tol: f64,
    /// Clarabel's iteration limit per QP (default 100).
    pub qp_max_iter: u32,
    /// Active-set guesses tried per QP (primal–dual active-set updates, each one Cholesky
    /// factorisation of the free block, accepted only when it passes the QP's KKT check) before
    /// Clarabel is called (default 16; 0: Clarabel solves every QP).
    pub active_set_tries: u32,
    /// Stage-wise problems ([`crate::Stagewise`]) with at least this many stages get the
    /// Riccati recursion for their QPs, O(N) per iteration instead of the dense path's O(N³);
    /// the dense path (the condensed Hessian, Clarabel) stays below it and whenever no
    /// active-set guess passes (default 16; 0: never).
    pub stagewise_min_stages: usize,
}

impl Default for SqpSettings {
    fn default() -> Self {
        SqpSettings {
            max_iter: 100,
            initial_max_iter: 100,
            tol: 1e-7,
            hessian: HessianMode::Exact,
            min_curvature: 1e-8,
            armijo: 1e-4,
            max_backtracks: 40,
            qp_tol: 1e-10,
            qp_max_iter: 100,
            active_set_tries: 16,
            stagewise_min_stages: 16,
        }
    }
}

impl SqpSettings {
    /// How the backend honours the box (the same for any settings).
    pub fn bounds_handling(&self) -> String {
        "native: box rows of each Clarabel QP subproblem; iterates stay within the bounds".into()
    }

    /// Sets the iteration limit (≥ 1).
    pub fn with_max_iter(mut self, v: u64) -> Result<Self, SolverError> {
        at_least_one("max_iter", v)?;
        self.max_iter = v;
        Ok(self)
    }
    /// Sets the stationarity tolerance (> 0).
    pub fn with_tol(mut self, v: f64) -> Result<Self, SolverError> {
        positive("tol", v)?;
        self.tol = v;
        Ok(self)
    }
    /// Sets the Hessian model.
    pub fn with_hessian(mut self, v: HessianMode) -> Self {
        self.hessian = v;
        self
    }
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SolverError> {
        at_least_one("max_iter", self.max_iter)?;
        at_least_one("initial_max_iter", self.initial_max_iter)?;
        positive("tol", self.tol)?;
        positive("min_curvature", self.min_curvature)?;
        positive("qp_tol", self.qp_tol)?;
        at_least_one("max_backtracks", self.max_backtracks as u64)?;
        at_least_one("qp_max_iter", self.qp_max_iter as u64)?;
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return Err(SolverError::Settings {
                field: "armijo",
                reason: format!("must lie in (0, 0.5), got {}", self.armijo),
            });
        }
        Ok(())
    }
}

/// SQP backend; see the module documentation.
pub struct Sqp {
    settings: SqpSettings,
    ws: Option<Workspace>,
    time_limit: Option<std::time::Duration>,
    /// The real-time iteration (its first solve of a sequence iterates further).
    rti: bool,
    initial: bool,
}

impl Sqp {
    /// Creates the backend after validating `settings`.
    pub fn new(settings: SqpSettings) -> Result<Self, SolverError> {
        settings.validate()?;
        Ok(Sqp {
            settings,
            ws: None,
            time_limit: None,
            rti: false,
            initial: false,
        })
    }

    /// The real-time iteration (acados' SQP-RTI): the same SQP limited to `settings.max_iter`
    /// (normally 1) QP steps per solve, meant to start from the shifted previous solution. Its
    /// status is `iteration-limit` unless that one step already reaches stationarity. A solve
    /// that starts a sequence (`Backend::set_initial`: nothing to shift yet) runs up to
    /// `settings.initial_max_iter` iterations, the initialisation of RTI.
    pub fn real_time_iteration(settings: SqpSettings) -> Result<Self, SolverError> {
        let mut s = Self::new(settings)?;
        s.rti = true;
        Ok(s)
    }

    /// The settings in use.
    pub fn settings(&self) -> &SqpSettings {
        &self.settings
    }
}
