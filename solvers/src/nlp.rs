//! The problem interface every backend solves.

/// A box-constrained nonlinear program `min f(x)` subject to `lower ≤ x ≤ upper`.
///
/// Evaluation writes into caller-owned buffers so that a backend can solve the same problem
/// many times without allocating.
pub trait Nlp {
    /// Number of decision variables.
    fn dim(&self) -> usize;
    /// Lower bounds, one per variable (`f64::NEG_INFINITY` allowed).
    fn lower(&self) -> &[f64];
    /// Upper bounds, one per variable (`f64::INFINITY` allowed).
    fn upper(&self) -> &[f64];
    /// Objective value at `x`.
    fn cost(&self, x: &[f64]) -> f64;
    /// Writes the gradient at `x` into `grad` and returns the objective value.
    fn cost_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64;
    /// Whether [`Nlp::hessian`] is implemented.
    fn has_hessian(&self) -> bool {
        false
    }
    /// Writes the dense, symmetric, row-major `dim × dim` Hessian at `x` into `hess`.
    /// Returns `false` when the problem provides none (the default).
    fn hessian(&self, _x: &[f64], _hess: &mut [f64]) -> bool {
        false
    }
}

/// Infinity norm of the projected-gradient step `P(x − g) − x`: zero exactly at a first-order
/// stationary point of a box-constrained problem.
pub fn projected_gradient_norm(x: &[f64], g: &[f64], lower: &[f64], upper: &[f64]) -> f64 {
    x.iter()
        .zip(g)
        .zip(lower.iter().zip(upper))
        .map(|((&xi, &gi), (&lo, &hi))| ((xi - gi).clamp(lo, hi) - xi).abs())
        .fold(0.0, f64::max)
}
