//! The problem argmin sees (the box reparameterised, [`Map`]; the objective with its best point
//! tracked, [`Reparam`]) and the extra stopping test ([`StopWhenStationary`]).

use std::cell::{Cell, RefCell};

use argmin::core::{
    CostFunction, Error, Gradient, IterState, Problem, Solver, State, TerminationReason,
    TerminationStatus, KV,
};

use crate::backend::clamp_into;
use crate::nlp::Nlp;
use crate::stationarity::{gradient_scale, stationarity, within};

#[derive(Clone, Copy)]
pub(super) enum Map {
    Sine { c: f64, r: f64 },
    Lower(f64),
    Upper(f64),
    Free,
}

impl Map {
    pub(super) fn new(lo: f64, hi: f64) -> Self {
        match (lo.is_finite(), hi.is_finite()) {
            (true, true) => Map::Sine {
                c: 0.5 * (lo + hi),
                r: 0.5 * (hi - lo),
            },
            (true, false) => Map::Lower(lo),
            (false, true) => Map::Upper(hi),
            (false, false) => Map::Free,
        }
    }
    /// `u(z)` and `u'(z)` (one `sin_cos` for the sine map).
    pub(super) fn forward(self, z: f64) -> (f64, f64) {
        match self {
            Map::Sine { c, r } => {
                let (s, co) = z.sin_cos();
                (c + r * s, r * co)
            }
            Map::Lower(l) => (l + z * z, 2.0 * z),
            Map::Upper(u) => (u - z * z, -2.0 * z),
            Map::Free => (z, 1.0),
        }
    }
    pub(super) fn derivative(self, z: f64) -> f64 {
        match self {
            Map::Sine { r, .. } => r * z.cos(),
            Map::Lower(_) => 2.0 * z,
            Map::Upper(_) => -2.0 * z,
            Map::Free => 1.0,
        }
    }
    pub(super) fn second_derivative(self, z: f64) -> f64 {
        match self {
            Map::Sine { r, .. } => -r * z.sin(),
            Map::Lower(_) => 2.0,
            Map::Upper(_) => -2.0,
            Map::Free => 0.0,
        }
    }
    pub(super) fn inverse(self, u: f64, margin: f64) -> f64 {
        match self {
            Map::Sine { c, r } if r > 0.0 => {
                ((u - c) / r).clamp(-1.0 + margin, 1.0 - margin).asin()
            }
            Map::Sine { .. } => 0.0,
            Map::Lower(l) => (u - l).max(margin).sqrt(),
            Map::Upper(h) => (h - u).max(margin).sqrt(),
            Map::Free => u,
        }
    }
}

/// The problem seen by argmin: `z ↦ f(u(z))`, tracking the best point evaluated.
pub(super) struct Reparam<'a> {
    pub(super) nlp: &'a dyn Nlp,
    pub(super) maps: &'a [Map],
    /// Diagonal scaling: argmin's variable is `w`, with `z = scale ⊙ w`.
    pub(super) scale: &'a [f64],
    pub(super) u: RefCell<Vec<f64>>,
    pub(super) g: RefCell<Vec<f64>>,
    pub(super) best_u: RefCell<Vec<f64>>,
    pub(super) best_f: Cell<f64>,
    pub(super) cost_evals: Cell<u64>,
    pub(super) grad_evals: Cell<u64>,
    pub(super) non_finite: Cell<bool>,
    /// The problem's gradient scale ([`gradient_scale`]) of the stationarity test.
    pub(super) gradient_scale: f64,
    /// The first iterate found stationary by [`Reparam::stationary_at`], if any.
    pub(super) stationary: RefCell<Option<Vec<f64>>>,
    /// The point of the last evaluation (argmin's `w`), its objective and its gradient in `w`:
    /// argmin asks for the cost and then the gradient of each line-search trial, and again for
    /// the gradient of the accepted point, and the stopping test reads it once more; each
    /// point is evaluated once (one `cost_gradient`), the later requests are answered from here.
    pub(super) last_w: RefCell<Vec<f64>>,
    pub(super) last_f: Cell<f64>,
    pub(super) last_gw: RefCell<Vec<f64>>,
    pub(super) last_valid: Cell<bool>,
}

impl<'a> Reparam<'a> {
    /// The problem over `nlp` with the maps and scaling given, its best point the start; the
    /// problem's gradient scale is evaluated here (three evaluations, counted by the backend, not
    /// here).
    pub(super) fn new(nlp: &'a dyn Nlp, maps: &'a [Map], scale: &'a [f64], start: &[f64]) -> Self {
        let n = nlp.dim();
        let (mut u, mut g) = (vec![0.0; n], vec![0.0; n]);
        let grad_scale = gradient_scale(nlp, &mut u, &mut g);
        Reparam {
            nlp,
            maps,
            scale,
            u: RefCell::new(u),
            g: RefCell::new(g),
            best_u: RefCell::new(start.to_vec()),
            best_f: Cell::new(f64::INFINITY),
            cost_evals: Cell::new(0),
            grad_evals: Cell::new(0),
            non_finite: Cell::new(false),
            gradient_scale: grad_scale,
            stationary: RefCell::new(None),
            last_w: RefCell::new(vec![0.0; n]),
            last_f: Cell::new(f64::NAN),
            last_gw: RefCell::new(vec![0.0; n]),
            last_valid: Cell::new(false),
        }
    }

    /// argmin's start `z0` (the start pulled inside the box) evaluated once (argmin's first
    /// cost and gradient read it from the cache), and the start itself as a candidate too when
    /// the pull moved it: the objective there (the start's when z0's is not finite).
    pub(super) fn start_value(&self, z0: &[f64], start: &[f64]) -> f64 {
        let mut f0 = self.evaluate(z0);
        if f0.is_finite() {
            self.record(f0).ok();
        }
        if self.u.borrow().as_slice() != start {
            let fs = self.nlp.cost(start);
            self.cost_evals.set(self.cost_evals.get() + 1);
            if fs.is_finite() && fs < self.best_f.get() {
                self.best_f.set(fs);
                self.best_u.borrow_mut().copy_from_slice(start);
            }
            if !f0.is_finite() {
                f0 = fs;
            }
        }
        f0
    }
}

impl Reparam<'_> {
    /// Whether the iterate `z` is stationary in the original variables within `tol`; the first
    /// such point is kept (its buffer is allocated once, on the first hit).
    pub(super) fn stationary_at(&self, z: &[f64], tol: f64) -> bool {
        let f = self.evaluate(z);
        let u = self.u.borrow();
        let g = self.g.borrow();
        if !f.is_finite() || g.iter().any(|v| !v.is_finite()) {
            return false;
        }
        let pg = stationarity(
            &u,
            &g,
            self.nlp.lower(),
            self.nlp.upper(),
            self.gradient_scale,
        );
        if !within(pg, tol) {
            return false;
        }
        let mut kept = self.stationary.borrow_mut();
        if kept.is_none() {
            *kept = Some(u.clone());
        }
        true
    }

    /// The objective at argmin's point `w` (with `u` and `g` the point and gradient in the
    /// original variables, `last_gw` the gradient in `w`), evaluated unless `w` was the last
    /// point evaluated.
    pub(super) fn evaluate(&self, w: &[f64]) -> f64 {
        if self.last_valid.get() && self.last_w.borrow().as_slice() == w {
            return self.last_f.get();
        }
        self.cost_evals.set(self.cost_evals.get() + 1);
        self.grad_evals.set(self.grad_evals.get() + 1);
        let f = {
            // u = u(s ⊙ w); the chain-rule factor s·u'(s ⊙ w) waits in `last_gw`
            let mut u = self.u.borrow_mut();
            let mut gw = self.last_gw.borrow_mut();
            for (((ui, gwi), &wi), (m, &si)) in u
                .iter_mut()
                .zip(gw.iter_mut())
                .zip(w)
                .zip(self.maps.iter().zip(self.scale))
            {
                let (v, d) = m.forward(si * wi);
                *ui = v;
                *gwi = d * si;
            }
            clamp_into(self.nlp, &mut u);
            drop(gw);
            drop(u);
            let u = self.u.borrow();
            self.nlp.cost_gradient(&u, &mut self.g.borrow_mut())
        };
        let g = self.g.borrow();
        for (gw, &gi) in self.last_gw.borrow_mut().iter_mut().zip(g.iter()) {
            *gw *= gi;
        }
        self.last_w.borrow_mut().copy_from_slice(w);
        self.last_f.set(f);
        self.last_valid.set(true);
        f
    }

    pub(super) fn record(&self, f: f64) -> Result<f64, Error> {
        if !f.is_finite() {
            self.non_finite.set(true);
            return Err(Error::msg("non-finite objective"));
        }
        if f < self.best_f.get() {
            self.best_f.set(f);
            self.best_u.borrow_mut().copy_from_slice(&self.u.borrow());
        }
        Ok(f)
    }
}

impl CostFunction for &Reparam<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, z: &Vec<f64>) -> Result<f64, Error> {
        let f = self.evaluate(z);
        self.record(f)
    }
}

impl Gradient for &Reparam<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    fn gradient(&self, z: &Vec<f64>) -> Result<Vec<f64>, Error> {
        let f = self.evaluate(z);
        self.record(f)?;
        if self.g.borrow().iter().any(|v| !v.is_finite()) {
            self.non_finite.set(true);
            return Err(Error::msg("non-finite gradient"));
        }
        Ok(self.last_gw.borrow().clone())
    }
}

pub(super) type LbfgsState = IterState<Vec<f64>, Vec<f64>, (), (), (), f64>;

/// argmin's L-BFGS with one more stopping test, through argmin's own `Solver::terminate` hook:
/// the harness's stationarity measure in the original variables ([`Reparam::stationary_at`]).
/// Everything else is the wrapped solver's.
pub(super) struct StopWhenStationary<'p, 'n, S> {
    pub(super) inner: S,
    pub(super) problem: &'p Reparam<'n>,
    pub(super) tol: f64,
}

impl<O, S: Solver<O, LbfgsState>> Solver<O, LbfgsState> for StopWhenStationary<'_, '_, S> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn init(
        &mut self,
        problem: &mut Problem<O>,
        state: LbfgsState,
    ) -> Result<(LbfgsState, Option<KV>), Error> {
        self.inner.init(problem, state)
    }
    fn next_iter(
        &mut self,
        problem: &mut Problem<O>,
        state: LbfgsState,
    ) -> Result<(LbfgsState, Option<KV>), Error> {
        self.inner.next_iter(problem, state)
    }
    fn terminate(&mut self, state: &LbfgsState) -> TerminationStatus {
        let own = self.inner.terminate(state);
        if own.terminated() {
            return own;
        }
        match state.get_param() {
            Some(z) if self.problem.stationary_at(z, self.tol) => {
                TerminationStatus::Terminated(TerminationReason::SolverConverged)
            }
            _ => TerminationStatus::NotTerminated,
        }
    }
}
