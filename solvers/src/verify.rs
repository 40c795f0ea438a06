//! The harness's own check of a returned point, with one tolerance for every backend.
//!
//! A backend's status is only its claim. [`verify`] re-evaluates the objective at the returned
//! point, checks that the point is finite and inside the box, and measures first-order
//! stationarity by the projected gradient, `‖P(x − ∇f) − x‖∞ ≤ tol · (1 + |f|)`. A solve is
//! *verified* only when all of these pass (qpbenchmark's "found and checked").

use serde::{Deserialize, Serialize};

use crate::nlp::{projected_gradient_norm, Nlp};

/// Default relative stationarity tolerance of [`verify`].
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
    /// Infinity norm of the projected gradient at the point.
    pub projected_gradient: f64,
    /// `projected_gradient ≤ tol · (1 + |objective|)`.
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

/// Checks the point `x` returned for `nlp` with claimed objective `claimed`. `grad` is a
/// caller-owned buffer of length `nlp.dim()` (no allocation). `tol` is the relative stationarity
/// tolerance.
pub fn verify(nlp: &dyn Nlp, x: &[f64], claimed: f64, tol: f64, grad: &mut [f64]) -> Verification {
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
            stationary: false,
            verified: false,
        };
    }
    let f = nlp.cost_gradient(x, grad);
    let grad_finite = grad.iter().all(|g| g.is_finite());
    let projected_gradient = if grad_finite {
        projected_gradient_norm(x, grad, nlp.lower(), nlp.upper())
    } else {
        f64::NAN
    };
    let objective_matches =
        f.is_finite() && (claimed - f).abs() <= OBJECTIVE_MATCH_TOL * (1.0 + f.abs());
    let stationary = f.is_finite() && projected_gradient <= tol * (1.0 + f.abs());
    Verification {
        finite,
        in_bounds,
        objective: f,
        objective_matches,
        projected_gradient,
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
        let p = bowl();
        let mut g = [0.0; 2];
        let x = [0.5, 1.0]; // second coordinate at its bound, gradient pushing outward
        let v = verify(&p, &x, p.cost(&x), 1e-6, &mut g);
        assert!(v.verified, "{v:?}");
    }

    #[test]
    fn a_non_stationary_point_is_not_verified() {
        let p = bowl();
        let mut g = [0.0; 2];
        let x = [0.0, 1.0];
        let v = verify(&p, &x, p.cost(&x), 1e-6, &mut g);
        assert!(v.usable() && !v.stationary && !v.verified);
        assert!((v.projected_gradient - 1.0).abs() < 1e-12);
    }

    /// f(x) = a + b·x on [0, 1]: at x = 0.5 the projected gradient is exactly |b|.
    struct Line(f64, f64, [f64; 1], [f64; 1]);
    impl Nlp for Line {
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
            self.0 + self.1 * x[0]
        }
        fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
            g[0] = self.1;
            self.cost(x)
        }
    }

    /// Both tolerances are relative to 1 + |f|, by hand: at f = 99 the stationarity threshold
    /// with tol 1e-6 is 1e-4 and the objective-match threshold 1e-8·100 = 1e-6. Values just
    /// inside pass and just outside fail; the same values fail against |f| alone (9.9e-5,
    /// 9.9e-7) or against 1 (at f = 0, a threshold of exactly tol).
    #[test]
    fn both_tolerances_are_relative_to_one_plus_the_objective() {
        let mut g = [0.0];
        let at = |b: f64| Line(99.0 - 0.5 * b, b, [0.0], [1.0]);
        let p = at(9.95e-5);
        let f = p.cost(&[0.5]);
        assert!((f - 99.0).abs() < 1e-12);
        let v = verify(&p, &[0.5], f, 1e-6, &mut g);
        assert!(v.stationary && v.verified, "{v:?}");
        assert!((v.projected_gradient - 9.95e-5).abs() < 1e-15);
        let p = at(1.005e-4);
        let v = verify(&p, &[0.5], p.cost(&[0.5]), 1e-6, &mut g);
        assert!(!v.stationary && !v.verified, "{v:?}");
        // the claimed objective within 0.995e-6 of f = 99 matches, 1.005e-6 does not
        let p = at(0.0);
        let v = verify(&p, &[0.5], 99.0 + 0.995e-6, 1e-6, &mut g);
        assert!(v.objective_matches && v.verified, "{v:?}");
        let v = verify(&p, &[0.5], 99.0 + 1.005e-6, 1e-6, &mut g);
        assert!(!v.objective_matches && !v.verified, "{v:?}");
        // at f = 0 the thresholds are tol and 1e-8 themselves
        let p = Line(-0.5 * 0.9e-6, 0.9e-6, [0.0], [1.0]);
        let v = verify(&p, &[0.5], p.cost(&[0.5]) + 0.9e-8, 1e-6, &mut g);
        assert!(v.stationary && v.objective_matches, "{v:?}");
    }

    #[test]
    fn out_of_bounds_nan_and_wrong_objective_are_not_verified() {
        let p = bowl();
        let mut g = [0.0; 2];
        let v = verify(&p, &[0.5, 1.5], p.cost(&[0.5, 1.5]), 1.0, &mut g);
        assert!(!v.in_bounds && !v.verified && !v.usable());
        let v = verify(&p, &[f64::NAN, 1.0], 0.0, 1.0, &mut g);
        assert!(!v.finite && !v.verified && !v.usable());
        let v = verify(&p, &[0.5, 1.0], 0.0, 1e-6, &mut g);
        assert!(v.usable() && !v.objective_matches && !v.verified);
    }
}
