//! The harness's own check of a returned point, with one tolerance for every backend.
//!
//! A backend's status is only its claim. [`verify`] re-evaluates the objective at the returned
//! point, checks that the point is finite and inside the box, and measures first-order
//! stationarity by the crate's one scale-invariant test ([`crate::stationarity`]):
//! `‖P(x − ∇f/σ̂) − x‖∞ ≤ tol`, with σ̂ the problem's own gradient scale, so that no scaling of
//! the cost can make a point pass. A solve is *verified* only when all of these pass
//! (qpbenchmark's "found and checked").

use serde::{Deserialize, Serialize};

use crate::nlp::{projected_gradient_norm, Nlp};
use crate::stationarity::{gradient_scale, stationarity, within};

/// Default stationarity tolerance of [`verify`] (on the scale-invariant measure of
/// [`crate::stationarity`]).
pub const DEFAULT_STATIONARITY_TOL: f64 = 1e-6;

/// Relative tolerance within which a backend's claimed objective must equal the re-evaluated one.
pub const OBJECTIVE_MATCH_TOL: f64 = 1e-8;

/// What the harness found at a returned point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    /// Every coordinate is finite.
    pub finite: bool,
    /// Every coordinate lies within its bounds.
    pub in_bounds: bool,
    /// The objective re-evaluated by the harness at the returned point.
    pub objective: f64,
    /// The claimed objective equals the re-evaluated one within [`OBJECTIVE_MATCH_TOL`].
    pub objective_matches: bool,
    /// Infinity norm of the projected gradient `P(x − ∇f) − x` at the point (unscaled, for
    /// reference: not the test).
    pub projected_gradient: f64,
    /// The problem's gradient scale σ ([`crate::gradient_scale`]).
    pub gradient_scale: f64,
    /// The scale-invariant stationarity measure ([`crate::stationarity::stationarity`]).
    pub stationarity: f64,
    /// `stationarity ≤ tol`.
    pub stationary: bool,
    /// All of the above.
    pub verified: bool,
}

impl Verification {
    /// Whether the point may be used at all (finite, in bounds, its objective finite).
    pub fn usable(&self) -> bool {
        self.finite && self.in_bounds && self.objective.is_finite()
    }
}

/// Checks the point `x` returned for `nlp` with claimed objective `claimed`. `grad` and `point`
/// are caller-owned buffers of length `nlp.dim()` (no allocation). `tol` is the tolerance of the
/// scale-invariant stationarity measure.
pub fn verify(
    nlp: &dyn Nlp,
    x: &[f64],
    claimed: f64,
    tol: f64,
    grad: &mut [f64],
    point: &mut [f64],
) -> Verification {
    let finite = x.len() == nlp.dim() && x.iter().all(|v| v.is_finite());
    let in_bounds = finite
        && x.iter()
            .zip(nlp.lower().iter().zip(nlp.upper()))
            .all(|(v, (lo, hi))| lo <= v && v <= hi);
    if !finite {
        return Verification {
            finite,
            in_bounds,
            objective: f64::NAN,
            objective_matches: false,
            projected_gradient: f64::NAN,
            gradient_scale: f64::NAN,
            stationarity: f64::NAN,
            stationary: false,
            verified: false,
        };
    }
    let scale = gradient_scale(nlp, point, grad);
    let f = nlp.cost_gradient(x, grad);
    let grad_finite = grad.iter().all(|g| g.is_finite());
    let projected_gradient = if grad_finite {
        projected_gradient_norm(x, grad, nlp.lower(), nlp.upper())
    } else {
        f64::NAN
    };
    let objective_matches =
        f.is_finite() && (claimed - f).abs() <= OBJECTIVE_MATCH_TOL * (1.0 + f.abs());
    let measure = stationarity(x, grad, nlp.lower(), nlp.upper(), scale);
    let stationary = f.is_finite() && within(measure, tol);
    Verification {
        finite,
        in_bounds,
        objective: f,
        objective_matches,
        projected_gradient,
        gradient_scale: scale,
        stationarity: measure,
        stationary,
        verified: in_bounds && objective_matches && stationary,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f(x) = Σ (xᵢ − cᵢ)², box [−1, 1]ⁿ.
    struct Bowl(Vec<f64>, Vec<f64>, Vec<f64>);
    impl Nlp for Bowl {
        fn dim(&self) -> usize {
            self.0.len()
        }
        fn lower(&self) -> &[f64] {
            &self.1
        }
        fn upper(&self) -> &[f64] {
            &self.2
        }
        fn cost(&self, x: &[f64]) -> f64 {
            x.iter().zip(&self.0).map(|(a, c)| (a - c).powi(2)).sum()
        }
        fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
            for ((gi, a), c) in g.iter_mut().zip(x).zip(&self.0) {
                *gi = 2.0 * (a - c);
            }
            self.cost(x)
        }
    }

    fn bowl() -> Bowl {
        Bowl(vec![0.5, 2.0], vec![-1.0; 2], vec![1.0; 2])
    }

    #[test]
    fn the_constrained_optimum_is_verified() {
        let b = bowl();
        let (mut g, mut p) = ([0.0; 2], [0.0; 2]);
        let x = [0.5, 1.0]; // second coordinate at its bound, gradient pushing outward
        let v = verify(&b, &x, b.cost(&x), 1e-6, &mut g, &mut p);
        assert!(v.verified, "{v:?}");
    }

    #[test]
    fn a_non_stationary_point_is_not_verified() {
        let b = bowl();
        let (mut g, mut p) = ([0.0; 2], [0.0; 2]);
        let x = [0.0, 1.0];
        let v = verify(&b, &x, b.cost(&x), 1e-6, &mut g, &mut p);
        assert!(v.usable() && !v.stationary && !v.verified);
        assert!((v.projected_gradient - 1.0).abs() < 1e-12);
        // σ = 6 (the gradient (−3, −6) at the lower corner); the step −g/σ moves x₀ by 1/6
        assert_eq!(v.gradient_scale, 6.0);
        assert!((v.stationarity - 1.0 / 6.0).abs() < 1e-15, "{v:?}");
    }

    /// f(x) = a + s·x² on [−1, 1]: σ = 2·|s| (the gradient at either corner), and at x = ε the
    /// measure is 2|s|ε / 2|s| = ε, whatever the offset a and the scale s.
    struct Quad(f64, f64, [f64; 1], [f64; 1]);
    impl Nlp for Quad {
        fn dim(&self) -> usize {
            1
        }
        fn lower(&self) -> &[f64] {
            &self.2
        }
        fn upper(&self) -> &[f64] {
            &self.3
        }
        fn cost(&self, x: &[f64]) -> f64 {
            self.0 + self.1 * x[0] * x[0]
        }
        fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
            g[0] = 2.0 * self.1 * x[0];
            self.cost(x)
        }
    }

    /// The stationarity threshold is `tol` on the scale-invariant measure, by hand: with tol
    /// 1e-6, x = 0.99e-6 passes and 1.01e-6 fails, for offsets 0 and 1e6 and scales 1e-6…1e6
    /// (the old test, `‖pg‖ ≤ tol·(1 + |f|)`, passed x = 0.5 at the scale 1e-6 and at the offset
    /// 1e6). The objective match stays relative to 1 + |f|: at f = 99, 0.995e-6 off matches and
    /// 1.005e-6 does not.
    #[test]
    fn the_threshold_is_tol_on_the_scaled_measure_and_the_match_relative_to_the_objective() {
        let (mut g, mut p) = ([0.0], [0.0]);
        for a in [0.0, 1e6] {
            for k in -6..=6 {
                let q = Quad(a, 10f64.powi(k), [-1.0], [1.0]);
                for (x, pass) in [(0.99e-6, true), (1.01e-6, false), (0.5, false)] {
                    let v = verify(&q, &[x], q.cost(&[x]), 1e-6, &mut g, &mut p);
                    assert_eq!(v.stationary, pass, "a = {a}, k = {k}, x = {x}: {v:?}");
                    assert!(
                        (v.gradient_scale - 2.0 * 10f64.powi(k)).abs() <= 1e-12 * v.gradient_scale
                    );
                }
            }
        }
        let q = Quad(99.0, 1.0, [-1.0], [1.0]);
        let v = verify(&q, &[0.0], 99.0 + 0.995e-6, 1e-6, &mut g, &mut p);
        assert!(v.objective_matches && v.verified, "{v:?}");
        let v = verify(&q, &[0.0], 99.0 + 1.005e-6, 1e-6, &mut g, &mut p);
        assert!(!v.objective_matches && !v.verified, "{v:?}");
        // at f = 0 the match threshold is 1e-8 itself
        let q = Quad(0.0, 1.0, [-1.0], [1.0]);
        let v = verify(&q, &[0.0], 0.9e-8, 1e-6, &mut g, &mut p);
        assert!(v.stationary && v.objective_matches, "{v:?}");
        let v = verify(&q, &[0.0], 1.1e-8, 1e-6, &mut g, &mut p);
        assert!(!v.objective_matches, "{v:?}");
    }

    #[test]
    fn out_of_bounds_nan_and_wrong_objective_are_not_verified() {
        let b = bowl();
        let (mut g, mut p) = ([0.0; 2], [0.0; 2]);
        let v = verify(&b, &[0.5, 1.5], b.cost(&[0.5, 1.5]), 1.0, &mut g, &mut p);
        assert!(!v.in_bounds && !v.verified && !v.usable());
        let v = verify(&b, &[f64::NAN, 1.0], 0.0, 1.0, &mut g, &mut p);
        assert!(!v.finite && !v.verified && !v.usable());
        let v = verify(&b, &[0.5, 1.0], 0.0, 1e-6, &mut g, &mut p);
        assert!(v.usable() && !v.objective_matches && !v.verified);
    }
}
