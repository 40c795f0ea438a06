//! The one stationarity test of the crate: the harness's verification and the backends' stopping
//! tests (SQP, L-BFGS) all judge a point by it.
//!
//! A point `x` of `min f(x)`, `lower ≤ x ≤ upper`, is first-order stationary within `tol` when
//!
//! ```text
//! ‖P(x − ∇f(x) / σ̂) − x‖∞ ≤ tol,      σ̂ = max(σ, ‖∇f(x)‖∞),
//! ```
//!
//! where `P` projects onto the box and `σ` is the problem's own [`gradient_scale`]: the largest
//! gradient entry at three reference points of the box (its lower corner, its midpoint and its upper
//! corner), which depend on the problem alone, never on the iterate or the start. Multiplying `f`
//! by any `c > 0` multiplies `∇f` and `σ` by `c` and leaves the measure unchanged, and so does
//! adding a constant: the test cannot be passed by scaling the cost. At an interior point the
//! measure is `‖∇f(x)‖∞ / σ̂`, the gradient relative to the gradients the problem has across its
//! box; at a bound, a component pushing outwards counts only as far as the bound lets `x` move.
//!
//! (The measure it replaces, `‖P(x − ∇f) − x‖∞ ≤ tol·(1 + |f|)`, is not scale-invariant: the
//! step is capped by the distance to the bounds while the threshold grows with `|f|`, so with the
//! cost weights ×1e5, or a start 1000 m from the goal, any point passed; with weights ×1e-6 the
//! gradient shrinks below the absolute floor and any point passed too.)

use crate::nlp::Nlp;

/// The problem's gradient scale σ: the largest finite `‖∇f(r)‖∞` over the reference points `r`
/// of the box — its lower corner, its midpoint and its upper corner. A coordinate with an infinite
/// bound takes, at that corner, the midpoint's coordinate; the midpoint of a coordinate with an
/// infinite bound is 0 clamped into its bounds. Non-finite gradients are skipped; 0 when none is
/// finite. `point` and `grad` are caller-owned buffers of length `nlp.dim()` (no allocation);
/// three gradient evaluations.
pub fn gradient_scale(nlp: &dyn Nlp, point: &mut [f64], grad: &mut [f64]) -> f64 {
    let (lo, hi) = (nlp.lower(), nlp.upper());
    let mut scale = 0.0f64;
    for corner in [Corner::Lower, Corner::Mid, Corner::Upper] {
        for (i, p) in point.iter_mut().enumerate() {
            *p = corner.coordinate(lo[i], hi[i]);
        }
        nlp.cost_gradient(point, grad);
        if grad.iter().all(|g| g.is_finite()) {
            scale = scale.max(grad.iter().fold(0.0, |a: f64, g| a.max(g.abs())));
        }
    }
    scale
}

/// A reference point of the box.
#[derive(Clone, Copy)]
enum Corner {
    Lower,
    Mid,
    Upper,
}

impl Corner {
    fn coordinate(self, lo: f64, hi: f64) -> f64 {
        let mid = if lo.is_finite() && hi.is_finite() {
            0.5 * (lo + hi)
        } else {
            0.0f64.clamp(lo.min(hi), hi.max(lo))
        };
        match self {
            Corner::Lower if lo.is_finite() => lo,
            Corner::Upper if hi.is_finite() => hi,
            _ => mid,
        }
    }
}

/// The scale-invariant stationarity measure `‖P(x − g/σ̂) − x‖∞`, `σ̂ = max(scale, ‖g‖∞)`, of the
/// gradient `g` at `x` (see the module's text); 0 when `g` is zero, NaN when `g` or `scale` is
/// not a finite number.
pub fn stationarity(x: &[f64], g: &[f64], lower: &[f64], upper: &[f64], scale: f64) -> f64 {
    let gmax = g.iter().fold(0.0, |a: f64, v| a.max(v.abs()));
    if !gmax.is_finite() || !scale.is_finite() || g.iter().any(|v| v.is_nan()) {
        return f64::NAN;
    }
    let s = scale.max(gmax);
    if s == 0.0 {
        return 0.0;
    }
    x.iter()
        .zip(g)
        .zip(lower.iter().zip(upper))
        .map(|((&xi, &gi), (&lo, &hi))| ((xi - gi / s).clamp(lo, hi) - xi).abs())
        .fold(0.0, f64::max)
}

/// The largest tolerance the test accepts. The measure of any point is at most its distance to
/// the bounds along the gradient (and the step g/σ̂ is at most 1 in each entry), so a tolerance
/// near the box's width passes points that are nowhere near stationary: `--tol 1e300` would
/// verify everything.
pub const MAX_TOL: f64 = 1e-2;

/// Checks a stationarity tolerance: a finite number in (0, [`MAX_TOL`]]; the error says so.
pub fn check_tol(tol: f64) -> Result<f64, String> {
    if tol.is_finite() && tol > 0.0 && tol <= MAX_TOL {
        Ok(tol)
    } else {
        Err(format!(
            "must be a number in (0, {MAX_TOL:e}] (the scale-invariant stationarity measure of any point is at most its distance to the bounds, so a larger tolerance verifies points nowhere near stationary), got {tol:e}"
        ))
    }
}

/// Whether a [`stationarity`] measure passes `tol`: `measure ≤ tol`, false for NaN.
pub fn within(measure: f64, tol: f64) -> bool {
    measure <= tol
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f(x) = c·Σ (xᵢ − mᵢ)² on [−1, 1]ⁿ.
    struct Bowl(f64, Vec<f64>, Vec<f64>, Vec<f64>);
    impl Nlp for Bowl {
        fn dim(&self) -> usize {
            self.1.len()
        }
        fn lower(&self) -> &[f64] {
            &self.2
        }
        fn upper(&self) -> &[f64] {
            &self.3
        }
        fn cost(&self, x: &[f64]) -> f64 {
            self.0
                * x.iter()
                    .zip(&self.1)
                    .map(|(a, m)| (a - m).powi(2))
                    .sum::<f64>()
        }
        fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
            for ((gi, a), m) in g.iter_mut().zip(x).zip(&self.1) {
                *gi = 2.0 * self.0 * (a - m);
            }
            self.cost(x)
        }
    }

    fn bowl(c: f64) -> Bowl {
        Bowl(c, vec![0.25, 0.0], vec![-1.0, -1.0], vec![1.0, 1.0])
    }

    /// The scale by hand: at (−1, −1) the gradient is (−2.5, −2)·c, at (0, 0) (−0.5, 0)·c, at
    /// (1, 1) (1.5, 2)·c; the largest entry is 2.5·c.
    #[test]
    fn the_scale_is_the_largest_gradient_entry_at_the_corners_and_midpoint() {
        let (mut p, mut g) = ([0.0; 2], [0.0; 2]);
        assert_eq!(gradient_scale(&bowl(1.0), &mut p, &mut g), 2.5);
        assert_eq!(gradient_scale(&bowl(4.0), &mut p, &mut g), 10.0);
        let mut b = bowl(1.0);
        b.2[0] = f64::NEG_INFINITY; // lower corner (0, −1): gradient (−0.5, −2)
        b.3[0] = f64::INFINITY; // upper corner (0, 1): (−0.5, 2)
        assert_eq!(gradient_scale(&b, &mut p, &mut g), 2.0);
    }

    /// The measure by hand at the interior point (0.75, 0): g = (1, 0), σ̂ = 2.5, step 0.4; at
    /// the minimum (0.25, 0) it is 0. Scaling the objective by 10^k leaves both unchanged.
    #[test]
    fn the_measure_by_hand_and_unchanged_by_scaling() {
        let (mut p, mut g) = ([0.0; 2], [0.0; 2]);
        for k in -12..=12 {
            let b = bowl(10f64.powi(k));
            let s = gradient_scale(&b, &mut p, &mut g);
            b.cost_gradient(&[0.75, 0.0], &mut g);
            let m = stationarity(&[0.75, 0.0], &g, &b.2, &b.3, s);
            assert!((m - 0.4).abs() < 1e-14, "k = {k}: {m}");
            b.cost_gradient(&[0.25, 0.0], &mut g);
            assert_eq!(stationarity(&[0.25, 0.0], &g, &b.2, &b.3, s), 0.0);
        }
    }

    /// A constrained minimum: the centre at 2 outside [−1, 1]; at x = 1 the gradient pushes
    /// outwards and the measure is 0; at x = 1 − 1e-3 it is the distance 1e-3 to the bound.
    #[test]
    fn a_gradient_pushing_out_of_the_box_counts_only_to_the_bound() {
        let b = Bowl(1.0, vec![2.0], vec![-1.0], vec![1.0]);
        let (mut p, mut g) = ([0.0], [0.0]);
        let s = gradient_scale(&b, &mut p, &mut g);
        assert_eq!(s, 6.0);
        b.cost_gradient(&[1.0], &mut g);
        assert_eq!(stationarity(&[1.0], &g, &b.2, &b.3, s), 0.0);
        let x = [1.0 - 1e-3];
        b.cost_gradient(&x, &mut g);
        assert!((stationarity(&x, &g, &b.2, &b.3, s) - 1e-3).abs() < 1e-15);
    }

    /// A zero scale (a constant objective) gives a measure of 0 for a zero gradient and, for a
    /// gradient larger than the scale, the gradient's own size takes its place; NaN never passes.
    #[test]
    fn degenerate_scales_and_non_finite_gradients() {
        let (lo, hi) = ([-1.0], [1.0]);
        assert_eq!(stationarity(&[0.0], &[0.0], &lo, &hi, 0.0), 0.0);
        assert_eq!(stationarity(&[0.0], &[3.0], &lo, &hi, 0.0), 1.0);
        assert_eq!(stationarity(&[0.0], &[3.0], &lo, &hi, 6.0), 0.5);
        assert!(stationarity(&[0.0], &[f64::NAN], &lo, &hi, 1.0).is_nan());
        assert!(stationarity(&[0.0], &[f64::INFINITY], &lo, &hi, 1.0).is_nan());
        assert!(stationarity(&[0.0], &[1.0], &lo, &hi, f64::NAN).is_nan());
        assert!(!within(f64::NAN, 1.0));
        assert!(within(1e-7, 1e-7) && !within(1.0000001e-7, 1e-7));
    }

    #[test]
    fn tolerances_above_the_limit_or_not_positive_are_refused() {
        assert_eq!(check_tol(1e-6), Ok(1e-6));
        assert_eq!(check_tol(MAX_TOL), Ok(MAX_TOL));
        for bad in [0.0, -1e-6, 1.0000001e-2, 1e300, f64::NAN, f64::INFINITY] {
            let e = check_tol(bad).unwrap_err();
            assert!(e.contains("(0, 1e-2]"), "{e}");
        }
    }
}
