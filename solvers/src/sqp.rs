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
//! The Hessian model is either the problem's exact Hessian made positive definite (active
//! variables on their own diagonal, the free block shifted until its smallest eigenvalue is δ,
//! δ relative to the largest |λ|), or a damped (Powell) BFGS update. The QP
//! keeps one dense upper-triangular sparsity pattern with structural zeros, so after the first
//! QP of a given dimension Clarabel's solver is reused through `update_P`, `update_q` and
//! `update_b` instead of being rebuilt.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::backend::{
    at_least_one, check_problem, clamp_into, finish_at, positive, Backend, BackendKind, FailReason,
    SolveStats, SolveStatus, SolverError,
};
use crate::nlp::{projected_gradient_norm, Nlp};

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
    /// Maximum SQP iterations (default 100).
    pub max_iter: u64,
    /// Stationarity tolerance: stop when ‖P(x − g) − x‖∞ ≤ tol·(1 + |f|) (default 1e-7).
    pub tol: f64,
    /// Hessian model (default [`HessianMode::Exact`]).
    pub hessian: HessianMode,
    /// Eigenvalue floor δ relative to max(1, max|λ|) for the exact Hessian (default 1e-8).
    pub min_curvature: f64,
    /// Armijo sufficient-decrease constant (default 1e-4).
    pub armijo: f64,
    /// Maximum step halvings in the line search (default 40).
    pub max_backtracks: u32,
    /// Projected-gradient check of a reported convergence, relative to 1 + |f| (default 1e-6).
    pub stationarity_tol: f64,
    /// Clarabel's gap and feasibility tolerances (default 1e-10).
    pub qp_tol: f64,
    /// Clarabel's iteration limit per QP (default 100).
    pub qp_max_iter: u32,
}

impl Default for SqpSettings {
    fn default() -> Self {
        SqpSettings {
            max_iter: 100,
            tol: 1e-7,
            hessian: HessianMode::Exact,
            min_curvature: 1e-8,
            armijo: 1e-4,
            max_backtracks: 40,
            stationarity_tol: 1e-6,
            qp_tol: 1e-10,
            qp_max_iter: 100,
        }
    }
}

impl SqpSettings {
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
        positive("tol", self.tol)?;
        positive("min_curvature", self.min_curvature)?;
        positive("qp_tol", self.qp_tol)?;
        positive("stationarity_tol", self.stationarity_tol)?;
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

/// Memory sized for one dimension and reused across solves.
struct Workspace {
    n: usize,
    qp: Option<DefaultSolver<f64>>,
    hess: Vec<f64>,
    model: Vec<f64>,
    p_upper: Vec<f64>,
    b: Vec<f64>,
    g: Vec<f64>,
    g_new: Vec<f64>,
    trial: Vec<f64>,
    d: Vec<f64>,
    s: Vec<f64>,
    y: Vec<f64>,
    bs: Vec<f64>,
    free: Vec<usize>,
    /// Settings last given to the QP solver: (refinement, time limit set).
    applied: (bool, Option<()>),
}

impl Workspace {
    fn new(n: usize) -> Self {
        Workspace {
            n,
            qp: None,
            hess: vec![0.0; n * n],
            model: vec![0.0; n * n],
            p_upper: vec![0.0; n * (n + 1) / 2],
            b: vec![0.0; 2 * n],
            g: vec![0.0; n],
            g_new: vec![0.0; n],
            trial: vec![0.0; n],
            d: vec![0.0; n],
            s: vec![0.0; n],
            y: vec![0.0; n],
            bs: vec![0.0; n],
            free: Vec::with_capacity(n),
            applied: (false, None),
        }
    }
}

/// SQP backend; see the module documentation.
pub struct Sqp {
    settings: SqpSettings,
    ws: Option<Workspace>,
    time_limit: Option<std::time::Duration>,
    kind: BackendKind,
}

impl Sqp {
    /// Creates the backend after validating `settings`.
    pub fn new(settings: SqpSettings) -> Result<Self, SolverError> {
        settings.validate()?;
        Ok(Sqp {
            settings,
            ws: None,
            time_limit: None,
            kind: BackendKind::Sqp,
        })
    }

    /// The real-time iteration (acados' SQP-RTI): the same SQP limited to `settings.max_iter`
    /// (normally 1) QP steps per solve, meant to start from the shifted previous solution. Its
    /// status is `iteration-limit` unless that one step already reaches stationarity.
    pub fn real_time_iteration(settings: SqpSettings) -> Result<Self, SolverError> {
        let mut s = Self::new(settings)?;
        s.kind = BackendKind::SqpRti;
        Ok(s)
    }

    /// The settings in use.
    pub fn settings(&self) -> &SqpSettings {
        &self.settings
    }
}

/// Clarabel's settings for the box QPs: presolve off and structural zeros kept (so the solver can
/// be updated in place) and the SQP's tolerances. Iterative refinement of the KKT solves is on
/// only near a solution (`refine`): far from it the extra accuracy buys nothing and costs about a
/// quarter of each QP; near it, the step must be accurate for the stationarity test to be met.
fn clarabel_settings(
    s: &SqpSettings,
    refine: bool,
    time_limit: Option<f64>,
) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .iterative_refinement_enable(refine)
        .time_limit(time_limit.unwrap_or(f64::INFINITY))
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(s.qp_max_iter)
        .tol_gap_abs(s.qp_tol)
        .tol_gap_rel(s.qp_tol)
        .tol_feas(s.qp_tol)
        .build()
        .expect("static Clarabel settings are valid")
}

/// Packs the upper triangle of the row-major symmetric `m` column by column (CSC order).
fn pack_upper(n: usize, m: &[f64], out: &mut [f64]) {
    let mut k = 0;
    for j in 0..n {
        for i in 0..=j {
            out[k] = m[i * n + j];
            k += 1;
        }
    }
}

fn dense_upper_csc(n: usize, values: Vec<f64>) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::with_capacity(values.len());
    colptr.push(0);
    for j in 0..n {
        rowval.extend(0..=j);
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, values)
}

fn box_rows(n: usize) -> CscMatrix<f64> {
    // column j holds +1 at row j and −1 at row n + j
    let colptr = (0..=n).map(|j| 2 * j).collect();
    let rowval = (0..n).flat_map(|j| [j, n + j]).collect();
    let nzval = (0..n).flat_map(|_| [1.0, -1.0]).collect();
    CscMatrix::new(2 * n, n, colptr, rowval, nzval)
}

/// Builds a positive-definite model of the symmetric row-major Hessian `h` at `x` into `out`.
///
/// Variables held at a bound by the gradient (the active set) get a diagonal row of their own,
/// `max(|hᵢᵢ|, δ)`; the block of the other (free) variables is shifted by a multiple of the
/// identity until its smallest eigenvalue is δ (IPOPT's inertia correction; replacing λ by
/// max(|λ|, δ) instead ended in worse local optima more often, see mpcrl's
/// `examples/local_optima.rs`). Regularising the whole matrix instead would let curvature along active
/// directions distort the Newton step of the free ones. δ is `rel_floor` times the largest |λ|
/// (at least 1). `free` is scratch of length n. Returns `false` on a non-finite Hessian.
#[allow(clippy::too_many_arguments)]
fn regularise(
    n: usize,
    h: &[f64],
    x: &[f64],
    g: &[f64],
    (lo, hi): (&[f64], &[f64]),
    rel_floor: f64,
    free: &mut Vec<usize>,
    out: &mut [f64],
) -> bool {
    if h.iter().any(|v| !v.is_finite()) {
        return false;
    }
    free.clear();
    out.iter_mut().for_each(|v| *v = 0.0);
    let mut active_diag = Vec::new();
    for i in 0..n {
        let eps = 1e-9 * (hi[i] - lo[i]).max(1.0);
        let active = (x[i] <= lo[i] + eps && g[i] > 0.0) || (x[i] >= hi[i] - eps && g[i] < 0.0);
        if active {
            active_diag.push(i);
        } else {
            free.push(i);
        }
    }
    let nf = free.len();
    let mut scale = 1.0_f64;
    if nf > 0 {
        let m = DMatrix::from_fn(nf, nf, |a, b| {
            let (i, j) = (free[a], free[b]);
            0.5 * (h[i * n + j] + h[j * n + i])
        });
        // δ relative to the Frobenius norm (an upper bound on max |λ|, at least 1)
        scale = m.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
        let floor = rel_floor * scale;
        // inertia correction as in IPOPT: add σI, σ the least shift that makes λ_min ≥ δ. A
        // Cholesky factorisation of H − δI tells cheaply that no shift is needed; only otherwise
        // are the eigenvalues computed.
        let mut test = m.clone();
        for a in 0..nf {
            test[(a, a)] -= floor;
        }
        let shift = if test.cholesky().is_some() {
            0.0
        } else {
            let lmin = m
                .symmetric_eigenvalues()
                .iter()
                .fold(f64::INFINITY, |a, l| a.min(*l));
            if lmin < floor {
                floor - lmin
            } else {
                0.0
            }
        };
        for a in 0..nf {
            for b in 0..=a {
                let (i, j) = (free[a], free[b]);
                let v = m[(a, b)] + if a == b { shift } else { 0.0 };
                out[i * n + j] = v;
                out[j * n + i] = v;
            }
        }
    }
    let floor = rel_floor * scale;
    for &i in &active_diag {
        out[i * n + i] = h[i * n + i].abs().max(floor);
    }
    true
}

/// Damped BFGS update of the row-major `b` with step `s` and gradient change `y` (Powell 1978).
fn damped_bfgs(n: usize, b: &mut [f64], s: &[f64], y: &mut [f64], bs: &mut [f64]) {
    for i in 0..n {
        bs[i] = (0..n).map(|j| b[i * n + j] * s[j]).sum();
    }
    let sbs: f64 = s.iter().zip(bs.iter()).map(|(a, c)| a * c).sum();
    let sy: f64 = s.iter().zip(y.iter()).map(|(a, c)| a * c).sum();
    if sbs.is_nan() || sbs <= 0.0 || !sbs.is_finite() {
        return;
    }
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    for i in 0..n {
        y[i] = theta * y[i] + (1.0 - theta) * bs[i];
    }
    let r_s: f64 = s.iter().zip(y.iter()).map(|(a, c)| a * c).sum();
    if r_s.is_nan() || r_s <= 0.0 {
        return;
    }
    for i in 0..n {
        for j in 0..n {
            b[i * n + j] += -bs[i] * bs[j] / sbs + y[i] * y[j] / r_s;
        }
    }
}

impl Backend for Sqp {
    fn kind(&self) -> BackendKind {
        self.kind
    }

    fn set_time_limit(&mut self, limit: Option<std::time::Duration>) {
        self.time_limit = limit;
    }

    fn bounds_handling(&self) -> &'static str {
        "native: box rows of each Clarabel QP subproblem; iterates stay within the bounds"
    }

    fn solve(
        &mut self,
        nlp: &dyn Nlp,
        x0: &[f64],
        x: &mut [f64],
    ) -> Result<SolveStats, SolverError> {
        check_problem(nlp, x0, x)?;
        let n = nlp.dim();
        if nlp
            .lower()
            .iter()
            .chain(nlp.upper())
            .any(|v| !v.is_finite())
        {
            return Err(SolverError::Unsupported("sqp needs finite bounds".into()));
        }
        let set = &self.settings;
        if self.ws.as_ref().map(|w| w.n) != Some(n) {
            self.ws = Some(Workspace::new(n));
        }
        let ws = self.ws.as_mut().expect("workspace just sized");
        let (lo, hi) = (nlp.lower(), nlp.upper());
        let exact = set.hessian == HessianMode::Exact && nlp.has_hessian();

        x.copy_from_slice(x0);
        clamp_into(nlp, x);
        let mut stats = SolveStats::new(SolveStatus::IterationLimit);
        let mut f = nlp.cost_gradient(x, &mut ws.g);
        stats.cost_evals += 1;
        stats.gradient_evals += 1;
        if !exact {
            // scaled identity start for BFGS
            let scale = ws.g.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
            ws.model.iter_mut().for_each(|v| *v = 0.0);
            for i in 0..n {
                ws.model[i * n + i] = scale;
            }
        }

        let started = std::time::Instant::now();
        let limit = self.time_limit;
        let mut sticky_refine = false;
        for _ in 0..set.max_iter {
            // the iterate is feasible and the best so far (each step decreases f)
            if limit.is_some_and(|l| started.elapsed() >= l) {
                stats.status = SolveStatus::Deadline;
                break;
            }
            if !f.is_finite() || ws.g.iter().any(|v| !v.is_finite()) {
                stats.status = SolveStatus::Failed(FailReason::NonFinite);
                break;
            }
            let pg = projected_gradient_norm(x, &ws.g, lo, hi);
            if pg <= set.tol * (1.0 + f.abs()) {
                stats.status = SolveStatus::Converged;
                break;
            }
            // accurate QPs near a solution, and for good once a step was cut back or lost descent
            sticky_refine |= pg <= set.tol.sqrt() * (1.0 + f.abs());
            let refine = sticky_refine;
            stats.iterations += 1;
            if exact {
                if !nlp.hessian(x, &mut ws.hess) {
                    stats.status = SolveStatus::Failed(FailReason::Library(
                        "problem declared a Hessian but returned none".into(),
                    ));
                    break;
                }
                stats.hessian_evals += 1;
                if !regularise(
                    n,
                    &ws.hess,
                    x,
                    &ws.g,
                    (lo, hi),
                    set.min_curvature,
                    &mut ws.free,
                    &mut ws.model,
                ) {
                    stats.status = SolveStatus::Failed(FailReason::NonFinite);
                    break;
                }
            }
            pack_upper(n, &ws.model, &mut ws.p_upper);
            for i in 0..n {
                ws.b[i] = hi[i] - x[i];
                ws.b[n + i] = x[i] - lo[i];
            }
            // the QP: build once per dimension, then update in place
            let reused = match ws.qp.as_mut() {
                Some(qp) => {
                    qp.update_P(&ws.p_upper).is_ok()
                        && qp.update_q(&ws.g).is_ok()
                        && qp.update_b(&ws.b).is_ok()
                }
                None => false,
            };
            if !reused {
                let p = dense_upper_csc(n, ws.p_upper.clone());
                let cones = [SupportedConeT::NonnegativeConeT(2 * n)];
                match DefaultSolver::new(
                    &p,
                    &ws.g,
                    &box_rows(n),
                    &ws.b,
                    &cones,
                    clarabel_settings(set, refine, None),
                ) {
                    Ok(qp) => {
                        ws.qp = Some(qp);
                        ws.applied = (refine, None);
                    }
                    Err(e) => {
                        stats.status = SolveStatus::Failed(FailReason::QpSolver(e.to_string()));
                        break;
                    }
                }
            }
            let qp = ws.qp.as_mut().expect("QP solver just built");
            let left = limit.map(|l| l.saturating_sub(started.elapsed()).as_secs_f64().max(1e-6));
            if left.is_some() || ws.applied != (refine, None) {
                if qp
                    .update_settings(clarabel_settings(set, refine, left))
                    .is_err()
                {
                    stats.status =
                        SolveStatus::Failed(FailReason::QpSolver("settings not accepted".into()));
                    break;
                }
                ws.applied = (refine, left.map(|_| ()));
            }
            qp.solve();
            stats.qp_solves += 1;
            let qs = qp.solution.status;
            if qs == SolverStatus::MaxTime {
                stats.status = SolveStatus::Deadline;
                break;
            }
            if !matches!(
                qs,
                SolverStatus::Solved
                    | SolverStatus::AlmostSolved
                    | SolverStatus::InsufficientProgress
            ) {
                stats.status = SolveStatus::Failed(FailReason::QpSolver(format!("{qs:?}")));
                break;
            }
            let mut slope = 0.0;
            for i in 0..n {
                let di = (x[i] + qp.solution.x[i]).clamp(lo[i], hi[i]) - x[i];
                ws.d[i] = di;
                slope += ws.g[i] * di;
            }
            if !slope.is_finite() || slope >= 0.0 {
                sticky_refine = true;
                // Near a solution the interior-point step can lose descent to round-off: take the
                // projected, diagonally scaled gradient step instead (a descent step when x is
                // not stationary).
                slope = 0.0;
                for i in 0..n {
                    let scale = ws.model[i * n + i].max(f64::MIN_POSITIVE);
                    let di = (x[i] - ws.g[i] / scale).clamp(lo[i], hi[i]) - x[i];
                    ws.d[i] = di;
                    slope += ws.g[i] * di;
                }
                if !slope.is_finite() || slope >= 0.0 {
                    stats.status = SolveStatus::Failed(FailReason::QpSolver(format!(
                        "no descent direction (status {qs:?})"
                    )));
                    break;
                }
            }
            // Armijo backtracking
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..set.max_backtracks {
                for i in 0..n {
                    ws.trial[i] = (x[i] + alpha * ws.d[i]).clamp(lo[i], hi[i]);
                }
                let ft = nlp.cost(&ws.trial);
                stats.cost_evals += 1;
                if ft.is_finite() && ft < f && ft <= f + set.armijo * alpha * slope {
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if alpha < 1.0 {
                sticky_refine = true;
            }
            if !accepted {
                // No decrease is representable when the predicted one is below round-off of f:
                // the point is stationary to machine precision (verified below by `finish_at`).
                stats.status = if slope.abs() <= 1e-12 * (1.0 + f.abs()) {
                    SolveStatus::Converged
                } else {
                    SolveStatus::Failed(FailReason::LineSearch)
                };
                break;
            }
            let f_new = nlp.cost_gradient(&ws.trial, &mut ws.g_new);
            stats.cost_evals += 1;
            stats.gradient_evals += 1;
            if !exact {
                for i in 0..n {
                    ws.s[i] = ws.trial[i] - x[i];
                    ws.y[i] = ws.g_new[i] - ws.g[i];
                }
                damped_bfgs(n, &mut ws.model, &ws.s, &mut ws.y, &mut ws.bs);
            }
            x.copy_from_slice(&ws.trial);
            ws.g.copy_from_slice(&ws.g_new);
            f = f_new;
        }
        finish_at(nlp, x, f, &ws.g, &mut stats, set.stationarity_tol);
        Ok(stats)
    }
}
