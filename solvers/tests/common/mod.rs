//! Problems and wrappers shared by the solvers crate's integration tests.
#![allow(dead_code)]

use mpcrl_solvers::Nlp;

/// f = Σ aᵢ (xᵢ − cᵢ)², with some cᵢ outside the box: the optimum is clamp(c).
pub struct Quadratic {
    pub a: Vec<f64>,
    pub c: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

impl Nlp for Quadratic {
    fn dim(&self) -> usize {
        self.a.len()
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, x: &[f64]) -> f64 {
        (0..x.len())
            .map(|i| self.a[i] * (x[i] - self.c[i]).powi(2))
            .sum()
    }
    fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        for i in 0..x.len() {
            g[i] = 2.0 * self.a[i] * (x[i] - self.c[i]);
        }
        self.cost(x)
    }
    fn has_hessian(&self) -> bool {
        true
    }
    fn hessian(&self, x: &[f64], h: &mut [f64]) -> bool {
        let n = x.len();
        h.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n {
            h[i * n + i] = 2.0 * self.a[i];
        }
        true
    }
}

/// Rosenbrock in the box [−1.5, 0.8] × [−0.5, 2]: the optimum (0.8, 0.64) has x on its bound.
pub struct Rosenbrock {
    pub lo: [f64; 2],
    pub hi: [f64; 2],
}

impl Nlp for Rosenbrock {
    fn dim(&self) -> usize {
        2
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, x: &[f64]) -> f64 {
        (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2)
    }
    fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        g[0] = -2.0 * (1.0 - x[0]) - 400.0 * x[0] * (x[1] - x[0] * x[0]);
        g[1] = 200.0 * (x[1] - x[0] * x[0]);
        self.cost(x)
    }
    fn has_hessian(&self) -> bool {
        true
    }
    fn hessian(&self, x: &[f64], h: &mut [f64]) -> bool {
        h[0] = 2.0 - 400.0 * (x[1] - x[0] * x[0]) + 800.0 * x[0] * x[0];
        h[1] = -400.0 * x[0];
        h[2] = -400.0 * x[0];
        h[3] = 200.0;
        true
    }
}

/// Counts the calls a backend makes to a problem, to hold its reported counts to them.
pub struct Counted<'a> {
    pub inner: &'a dyn Nlp,
    pub cost: std::cell::Cell<u64>,
    pub cost_gradient: std::cell::Cell<u64>,
    pub hessian: std::cell::Cell<u64>,
    /// Every point at which the objective was evaluated (cost or cost+gradient).
    pub points: std::cell::RefCell<Vec<Vec<f64>>>,
    /// Slept in every evaluation (zero: none): a solve that cannot finish within a time limit
    /// shorter than one evaluation, whatever the machine's speed.
    pub pause: std::cell::Cell<std::time::Duration>,
}

impl<'a> Counted<'a> {
    pub fn new(inner: &'a dyn Nlp) -> Self {
        Counted {
            inner,
            cost: Default::default(),
            cost_gradient: Default::default(),
            hessian: Default::default(),
            points: Default::default(),
            pause: Default::default(),
        }
    }

    fn wait(&self) {
        if !self.pause.get().is_zero() {
            std::thread::sleep(self.pause.get());
        }
    }
}

impl Nlp for Counted<'_> {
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
        self.wait();
        self.cost.set(self.cost.get() + 1);
        self.points.borrow_mut().push(x.to_vec());
        self.inner.cost(x)
    }
    fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        self.wait();
        self.cost_gradient.set(self.cost_gradient.get() + 1);
        self.points.borrow_mut().push(x.to_vec());
        self.inner.cost_gradient(x, g)
    }
    fn has_hessian(&self) -> bool {
        self.inner.has_hessian()
    }
    fn hessian(&self, x: &[f64], h: &mut [f64]) -> bool {
        self.hessian.set(self.hessian.get() + 1);
        self.inner.hessian(x, h)
    }
}

/// A problem written as closures: the objective, its gradient (which may disagree with it) and
/// optionally a stage-wise shape reported through [`Nlp::stagewise`] (with an empty model).
pub struct FnNlp {
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub f: fn(&[f64]) -> f64,
    pub g: fn(&[f64], &mut [f64]),
    pub stages: Option<(usize, usize, usize)>,
}

impl Nlp for FnNlp {
    fn dim(&self) -> usize {
        self.lo.len()
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, x: &[f64]) -> f64 {
        (self.f)(x)
    }
    fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        (self.g)(x, g);
        (self.f)(x)
    }
    fn stagewise(&self) -> Option<&dyn mpcrl_solvers::Stagewise> {
        self.stages.map(|_| self as &dyn mpcrl_solvers::Stagewise)
    }
}

impl mpcrl_solvers::Stagewise for FnNlp {
    fn shape(&self) -> (usize, usize, usize) {
        self.stages.unwrap_or_default()
    }
    fn stage_model(&self, _u: &[f64], _m: &mut mpcrl_solvers::StageModel) -> bool {
        false
    }
}
