//! A per-evaluation trace of (time, best objective so far) for any [`Nlp`] and any backend.
//!
//! Every backend evaluates the objective through the problem it is given, so wrapping the
//! problem records the progress of libraries that expose no iteration callback (argmin's
//! L-BFGS on a reparameterised box, OpEn's PANOC) in the same way as the SQP. Only evaluations
//! at finite points inside the box count: a point the backend could have returned.

use std::cell::RefCell;
use std::time::Instant;

use crate::nlp::Nlp;

/// Wraps a problem and records, at every objective evaluation at a feasible point, the elapsed
/// time since [`Traced::start`] and the best objective seen so far.
pub struct Traced<'a> {
    inner: &'a dyn Nlp,
    t0: Instant,
    points: RefCell<Vec<(f64, f64)>>,
}

impl<'a> Traced<'a> {
    /// Wraps `inner`; `capacity` evaluations are reserved up front.
    pub fn new(inner: &'a dyn Nlp, capacity: usize) -> Self {
        Traced {
            inner,
            t0: Instant::now(),
            points: RefCell::new(Vec::with_capacity(capacity)),
        }
    }

    /// Starts the clock (call right before the solve).
    pub fn start(&mut self) {
        self.points.get_mut().clear();
        self.t0 = Instant::now();
    }

    /// The trace: (seconds since start, best feasible objective so far), one entry per
    /// improvement.
    pub fn into_points(self) -> Vec<(f64, f64)> {
        self.points.into_inner()
    }

    fn record(&self, x: &[f64], f: f64) {
        if !f.is_finite() {
            return;
        }
        let feasible = x
            .iter()
            .zip(self.inner.lower().iter().zip(self.inner.upper()))
            .all(|(v, (lo, hi))| v.is_finite() && lo <= v && v <= hi);
        if !feasible {
            return;
        }
        let mut p = self.points.borrow_mut();
        if p.last().is_none_or(|&(_, best)| f < best) {
            let t = self.t0.elapsed().as_secs_f64();
            p.push((t, f));
        }
    }
}

impl Nlp for Traced<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn lower(&self) -> &[f64] {
        self.inner.lower()
    }
    fn upper(&self) -> &[f64] {
        self.inner.upper()
    }
    fn cost(&self, x: &[f64]) -> f64 {
        let f = self.inner.cost(x);
        self.record(x, f);
        f
    }
    fn cost_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        let f = self.inner.cost_gradient(x, grad);
        self.record(x, f);
        f
    }
    fn has_hessian(&self) -> bool {
        self.inner.has_hessian()
    }
    fn hessian(&self, x: &[f64], hess: &mut [f64]) -> bool {
        self.inner.hessian(x, hess)
    }
    fn stagewise(&self) -> Option<&dyn crate::nlp::Stagewise> {
        self.inner.stagewise()
    }
}

/// The first time in `trace` at which the best objective is within `eps` (relative, as
/// [`relative_gap`]) of `best`; `None` when it never is.
pub fn time_to_reach(trace: &[(f64, f64)], best: f64, eps: f64) -> Option<f64> {
    trace
        .iter()
        .find(|&&(_, f)| relative_gap(f, best) <= eps)
        .map(|&(t, _)| t)
}

/// The relative objective gap `(f − best) / max(1, |best|)`; infinite when `f` or `best` is not
/// finite. The one definition used by every comparison of the harness.
pub fn relative_gap(f: f64, best: f64) -> f64 {
    if f.is_finite() && best.is_finite() {
        (f - best) / best.abs().max(1.0)
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_to_reach_finds_the_first_point_within_eps() {
        let tr = [(0.1, 10.0), (0.2, 1.1), (0.3, 1.0005), (0.4, 1.0)];
        assert_eq!(time_to_reach(&tr, 1.0, 1e-3), Some(0.3));
        assert_eq!(time_to_reach(&tr, 1.0, 1e-6), Some(0.4));
        assert_eq!(time_to_reach(&tr, 0.5, 1e-3), None);
        assert_eq!(relative_gap(f64::NAN, 1.0), f64::INFINITY);
        assert!((relative_gap(3.0, 2.0) - 0.5).abs() < 1e-15);
        assert!((relative_gap(0.6, 0.5) - 0.1).abs() < 1e-15);
    }
}
