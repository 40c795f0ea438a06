//! The SQP iteration: its workspace and the [`Backend`] implementation of [`Sqp`].

use super::hessian::{damped_bfgs, held_at_bound};
use super::reduced::Side;
use super::workspace::Workspace;
use super::{HessianMode, Sqp};
use crate::backend::{
    check_problem, clamp_into, finish_at, Backend, FailReason, SolveStats, SolveStatus, SolverError,
};
use crate::nlp::Nlp;
use crate::stationarity::{gradient_scale, stationarity, within};

impl Backend for Sqp {
    fn set_time_limit(&mut self, limit: Option<std::time::Duration>) {
        self.time_limit = limit;
    }

    fn set_initial(&mut self, initial: bool) {
        self.initial = initial;
    }

    fn solve(
        &mut self,
        nlp: &dyn Nlp,
        x0: &[f64],
        x: &mut [f64],
    ) -> Result<SolveStats, SolverError> {
        check_problem(nlp, x0, x)?;
        finite_bounds(nlp)?;
        let n = nlp.dim();
        let set = &self.settings;
        if self.ws.as_ref().map(|w| w.n) != Some(n) {
            self.ws = Some(Workspace::new(n));
        }
        let ws = self.ws.as_mut().expect("workspace just sized");
        let exact = set.hessian == HessianMode::Exact && nlp.has_hessian();
        let stagewise = exact && ws.prepare_stagewise(nlp, set.stagewise_min_stages);

        x.copy_from_slice(x0);
        clamp_into(nlp, x);
        let mut stats = SolveStats::new(SolveStatus::IterationLimit);
        // every SQP solve reports all its counters, those it never counted at 0
        stats.extra = crate::Extra::of(&crate::EXTRA_NAMES);
        // the problem's gradient scale, of the stopping test (the scratch buffers are free here)
        let scale = gradient_scale(nlp, &mut ws.trial, &mut ws.g_new);
        let mut f = nlp.cost_gradient(x, &mut ws.g);
        stats.cost_evals += 4;
        stats.gradient_evals += 4;
        if !exact {
            ws.scaled_identity();
        }

        let mut it = Iteration {
            nlp,
            bounds: (nlp.lower(), nlp.upper()),
            set,
            exact,
            stagewise,
            scale,
            started: std::time::Instant::now(),
            limit: self.time_limit,
            sticky_refine: false,
            first: true,
        };
        ws.reg.last_shift = 0.0;
        // sqp-rti's initialisation of a sequence iterates further
        let max_iter = if self.initial && self.rti {
            set.initial_max_iter
        } else {
            set.max_iter
        };
        for _ in 0..max_iter {
            match it.step(ws, x, f, &mut stats) {
                Ok(f_new) => f = f_new,
                Err(status) => {
                    stats.status = status;
                    break;
                }
            }
        }
        finish_at(nlp, x, f, &ws.g, &mut stats);
        Ok(stats)
    }
}

/// One solve's SQP iterations: the problem, the settings, and what carries from one iteration
/// to the next.
struct Iteration<'a> {
    /// The problem.
    nlp: &'a dyn Nlp,
    /// Its bounds.
    bounds: (&'a [f64], &'a [f64]),
    /// The settings.
    set: &'a super::SqpSettings,
    /// Whether the model is the exact Hessian (else BFGS).
    exact: bool,
    /// Whether the exact model is the problem's stage-wise one, its QPs by the Riccati
    /// recursion (the dense path when a QP's active-set guesses all fail).
    stagewise: bool,
    /// The problem's gradient scale ([`gradient_scale`]) of the stopping test.
    scale: f64,
    /// When the iterations started.
    started: std::time::Instant,
    /// The solve's time limit.
    limit: Option<std::time::Duration>,
    /// Accurate QPs from now on (near a solution, or once a step was cut back or lost descent).
    sticky_refine: bool,
    /// Whether this is the first iteration (its QP's active set read off the iterate).
    first: bool,
}

impl Iteration<'_> {
    /// One iteration from `x` (objective `f`, gradient in `ws.g`): the checks, the model, the QP
    /// step, the line search and the move to the accepted point (`x`, `ws.g` and, for BFGS, the
    /// model updated). Ok: the new objective; Err: the status to stop with.
    fn step(
        &mut self,
        ws: &mut Workspace,
        x: &mut [f64],
        f: f64,
        stats: &mut SolveStats,
    ) -> Result<f64, SolveStatus> {
        let (nlp, set) = (self.nlp, self.set);
        let (lo, hi) = self.bounds;
        // the iterate is feasible and the best so far (each step decreases f)
        let bounds = (lo, hi, self.scale);
        let pg = stop_before_step(x, f, &ws.g, bounds, set.tol, self.limit, self.started)?;
        // accurate QPs near a solution, and for good once a step was cut back or lost descent
        self.sticky_refine |= near_solution(pg, set.tol);
        let refine = self.sticky_refine;
        stats.iterations += 1;
        let by_riccati =
            self.stagewise && ws.stagewise_step(nlp, x, (lo, hi), set, self.first, stats)?;
        let left = self.limit.map(|l| {
            l.saturating_sub(self.started.elapsed())
                .as_secs_f64()
                .max(1e-6)
        });
        let by_sparse = !by_riccati && self.stagewise && ws.sparse_step(set, refine, left, stats);
        let qs = if by_riccati || by_sparse {
            clarabel::solver::SolverStatus::Solved
        } else {
            if self.exact {
                ws.exact_model(nlp, x, set.min_curvature, stats)?;
            }
            let qs = ws.qp_step(x, (lo, hi), set, (self.first, refine), left, stats)?;
            ws.diagonal_of_model();
            qs
        };
        self.first = false;
        let Some((slope, fell_back)) = descent_step(x, &ws.g, &ws.diag, lo, hi, &mut ws.d) else {
            return Err(SolveStatus::Failed(FailReason::QpSolver(format!(
                "no descent direction (status {qs:?})"
            ))));
        };
        self.sticky_refine |= fell_back;
        stats
            .extra
            .add_at(super::counter::DESCENT_FALLBACKS, u64::from(fell_back));
        let (accepted, alpha) = ws.backtrack(nlp, x, f, slope, set, stats);
        if alpha < 1.0 {
            self.sticky_refine = true;
        }
        if !accepted {
            // No decrease is representable when the predicted one is below round-off of f:
            // the point is stationary to machine precision (verified below by `finish_at`).
            return Err(if below_round_off(slope, f) {
                SolveStatus::Converged
            } else {
                SolveStatus::Failed(FailReason::LineSearch)
            });
        }
        let f_new = nlp.cost_gradient(&ws.trial, &mut ws.g_new);
        stats.cost_evals += 1;
        stats.gradient_evals += 1;
        if !self.exact {
            bfgs_update(ws, x);
        }
        x.copy_from_slice(&ws.trial);
        ws.g.copy_from_slice(&ws.g_new);
        Ok(f_new)
    }
}

/// The damped BFGS update of the model from the step `trial − x` and its gradient change.
fn bfgs_update(ws: &mut Workspace, x: &[f64]) {
    let n = ws.n;
    for i in 0..n {
        ws.s[i] = ws.trial[i] - x[i];
        ws.y[i] = ws.g_new[i] - ws.g[i];
    }
    damped_bfgs(n, &mut ws.model, &ws.s, &mut ws.y, &mut ws.bs);
}

/// sqp handles the box as QP rows: every bound must be finite.
fn finite_bounds(nlp: &dyn Nlp) -> Result<(), SolverError> {
    if nlp
        .lower()
        .iter()
        .chain(nlp.upper())
        .any(|v| !v.is_finite())
    {
        return Err(SolverError::Unsupported("sqp needs finite bounds".into()));
    }
    Ok(())
}

/// The checks at the start of an iteration, at the iterate `x` with objective `f` and gradient
/// `g`: the deadline, a non-finite objective or gradient, the stopping test (the crate's one
/// scale-invariant measure, [`crate::stationarity`], with the problem's gradient scale). Ok: the
/// measure, to go on; Err: the status to stop with.
fn stop_before_step(
    x: &[f64],
    f: f64,
    g: &[f64],
    (lo, hi, scale): (&[f64], &[f64], f64),
    tol: f64,
    limit: Option<std::time::Duration>,
    started: std::time::Instant,
) -> Result<f64, SolveStatus> {
    if limit.is_some_and(|l| started.elapsed() >= l) {
        return Err(SolveStatus::Deadline);
    }
    if !f.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return Err(SolveStatus::Failed(FailReason::NonFinite));
    }
    let pg = stationarity(x, g, lo, hi, scale);
    if within(pg, tol) {
        return Err(SolveStatus::Converged);
    }
    Ok(pg)
}

/// Whether the stationarity measure `pg` is within `√tol`: near a solution, where the QPs are
/// solved with Clarabel's iterative refinement.
pub(super) fn near_solution(pg: f64, tol: f64) -> bool {
    pg <= tol.sqrt()
}

/// Clamps the QP's step `d` into the box around `x` and returns its slope `gᵀd`, with `false`.
/// Near a solution the interior-point step can lose descent to round-off; then `d` becomes the
/// projected gradient step scaled by the model's diagonal `diag`, `clamp(x − g / B_ii) − x` (a
/// descent step when `x` is not stationary), returned with `true`. `None`: neither step descends.
pub(super) fn descent_step(
    x: &[f64],
    g: &[f64],
    diag: &[f64],
    lo: &[f64],
    hi: &[f64],
    d: &mut [f64],
) -> Option<(f64, bool)> {
    let n = x.len();
    let descends = |slope: f64| slope.is_finite() && slope < 0.0;
    let mut slope = 0.0;
    for i in 0..n {
        d[i] = (x[i] + d[i]).clamp(lo[i], hi[i]) - x[i];
        slope += g[i] * d[i];
    }
    if descends(slope) {
        return Some((slope, false));
    }
    slope = 0.0;
    for i in 0..n {
        let scale = diag[i].max(f64::MIN_POSITIVE);
        d[i] = (x[i] - g[i] / scale).clamp(lo[i], hi[i]) - x[i];
        slope += g[i] * d[i];
    }
    descends(slope).then_some((slope, true))
}

/// Armijo's test of a trial cost `ft` at step length `alpha` from `f` along a descent `slope`:
/// finite, strictly below `f` (a step whose decrease rounds away is no progress) and at most
/// `f + armijo · alpha · slope`.
pub(super) fn armijo_accepts(ft: f64, f: f64, armijo: f64, alpha: f64, slope: f64) -> bool {
    ft.is_finite() && ft < f && ft <= f + armijo * alpha * slope
}

/// Whether the predicted decrease `|slope|` is below round-off of `f`, `1e-12 · (1 + |f|)`: no
/// decrease is representable and the point is stationary to machine precision.
pub(super) fn below_round_off(slope: f64, f: f64) -> bool {
    slope.abs() <= 1e-12 * (1.0 + f.abs())
}

/// The active set of a Clarabel solution of the box QP (rows `d ≤ du` then `−d ≤ −dl`): a bound
/// is active where its dual `z` exceeds its slack `s`, the upper one first.
pub(super) fn active_set_from_duals(z: &[f64], s: &[f64], guess: &mut [Side]) {
    let n = guess.len();
    for i in 0..n {
        guess[i] = if z[i] > s[i] {
            Side::Upper
        } else if z[n + i] > s[n + i] {
            Side::Lower
        } else {
            Side::Free
        };
    }
}

/// The active set read off an iterate: variables held at a bound by the gradient.
pub(super) fn read_active_set(x: &[f64], g: &[f64], lo: &[f64], hi: &[f64], out: &mut [Side]) {
    for i in 0..x.len() {
        out[i] = match held_at_bound(x[i], g[i], lo[i], hi[i]) {
            Some(false) => Side::Lower,
            Some(true) => Side::Upper,
            None => Side::Free,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// tol = 1e-8: the refinement threshold is √tol = 1e-4 on the scale-invariant measure.
    #[test]
    fn near_solution_by_hand() {
        assert!(near_solution(0.99e-4, 1e-8));
        assert!(!near_solution(1.01e-4, 1e-8));
        assert!(near_solution(0.0, 1e-8));
    }

    /// x = (¼, −½) in the box [−1, 1]², g = (2, −1), model diagonal (4, 2) with off-diagonal 7.
    #[test]
    fn descent_step_by_hand() {
        let x = [0.25, -0.5];
        let (lo, hi) = ([-1.0, -1.0], [1.0, 1.0]);
        let model = [4.0, 2.0];
        let g = [2.0, -1.0];
        // a descent step is kept, clamped into the box: x + d = (−2.75, 0) → d = (−1.25, ½)
        let mut d = [-3.0, 0.5];
        assert_eq!(
            descent_step(&x, &g, &model, &lo, &hi, &mut d),
            Some((-3.0, false))
        );
        assert_eq!(d, [-1.25, 0.5]);
        // an ascent step (slope ½), a level one (slope 0) and a non-numeric one are replaced by
        // clamp(x − g / B_ii) − x = (−¼, 0) − x = (−½, ½), slope −1 − ½
        for bad in [[0.5, 0.5], [0.5, 1.0], [f64::NAN, 0.0]] {
            let mut d = bad;
            assert_eq!(
                descent_step(&x, &g, &model, &lo, &hi, &mut d),
                Some((-1.5, true)),
                "from {bad:?}"
            );
            assert_eq!(d, [-0.5, 0.5]);
        }
        // the fallback is clamped too: g = (8, −4) gives x − g / B_ii = (−1.75, 1.5) → (−1, 1)
        let g = [8.0, -4.0];
        let mut d = [0.5, 0.5];
        assert_eq!(
            descent_step(&x, &g, &model, &lo, &hi, &mut d),
            Some((-16.0, true))
        );
        assert_eq!(d, [-1.25, 1.5]);
        // at a stationary point neither step descends: a zero gradient, and a gradient pushing
        // out of the box at its bound
        let mut d = [0.5, 0.5];
        assert_eq!(
            descent_step(&x, &[0.0, 0.0], &model, &lo, &hi, &mut d),
            None
        );
        let mut d = [0.5, 0.0];
        assert_eq!(
            descent_step(&[1.0, 0.0], &[-2.0, 0.0], &model, &lo, &hi, &mut d),
            None
        );
    }

    /// f = 1, armijo = ¼, α = ½, slope −2: the Armijo line is 1 − ¼ = ¾.
    #[test]
    fn armijo_accepts_by_hand() {
        let accepts = |ft: f64| armijo_accepts(ft, 1.0, 0.25, 0.5, -2.0);
        assert!(accepts(0.75));
        assert!(accepts(0.5));
        assert!(!accepts(0.8), "below f but above the line");
        assert!(!accepts(1.0));
        assert!(!accepts(f64::NAN));
        assert!(!accepts(f64::NEG_INFINITY));
        // a predicted decrease below round-off of f: f + ¼ · 1e-30 rounds to f, yet equal is no
        // decrease
        assert!(!armijo_accepts(1.0, 1.0, 0.25, 1.0, -1e-30));
    }

    /// The threshold 1e-12 · (1 + |f|): 1e-12 at f = 0, 4e-12 at f = −3.
    #[test]
    fn below_round_off_by_hand() {
        assert!(below_round_off(-5e-13, 0.0));
        assert!(!below_round_off(-2e-12, 0.0));
        assert!(below_round_off(-3e-12, -3.0));
        assert!(!below_round_off(-5e-12, -3.0));
    }

    /// Rows 0…n−1 are the upper bounds, n…2n−1 the lower ones; a dual equal to its slack is not
    /// active.
    #[test]
    fn active_set_from_duals_by_hand() {
        // n = 4: variable 2 has both duals equal to their slacks; row n − 1 = 3 (variable 3's
        // upper bound) is not row n + 1 = 5 (variable 1's lower bound)
        let z = [5.0, 0.0, 1.0, 0.5, 0.0, 6.0, 1.0, 0.0];
        let s = [1.0, 2.0, 1.0, 7.0, 0.0, 5.0, 1.0, 1.0];
        let mut guess = [Side::Free; 4];
        active_set_from_duals(&z, &s, &mut guess);
        assert_eq!(guess, [Side::Upper, Side::Lower, Side::Free, Side::Free]);
    }

    /// x at its lower bound with g > 0, inside, at its upper bound with g < 0.
    #[test]
    fn read_active_set_by_hand() {
        let (lo, hi) = ([0.0; 3], [1.0; 3]);
        let mut out = [Side::Free; 3];
        read_active_set(&[0.0, 0.5, 1.0], &[1.0, 1.0, -1.0], &lo, &hi, &mut out);
        assert_eq!(out, [Side::Lower, Side::Free, Side::Upper]);
    }
}
