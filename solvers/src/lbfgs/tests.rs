//! By-hand checks of the scaling of L-BFGS's variables and of the Hessian diagonal it reads.

use super::*;
use crate::nlp::{StageModel, Stagewise};

/// f = ½ uᵀHu + bᵀu on [−1, 1]ⁿ; its dense Hessian is reported as `reported`.
struct Quad {
    h: Vec<f64>,
    reported: Vec<f64>,
    b: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Nlp for Quad {
    fn dim(&self) -> usize {
        self.b.len()
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, u: &[f64]) -> f64 {
        let mut g = vec![0.0; u.len()];
        self.cost_gradient(u, &mut g)
    }
    fn cost_gradient(&self, u: &[f64], g: &mut [f64]) -> f64 {
        let n = u.len();
        let mut f = 0.0;
        for i in 0..n {
            let hu: f64 = (0..n).map(|j| self.h[i * n + j] * u[j]).sum();
            g[i] = hu + self.b[i];
            f += 0.5 * u[i] * hu + self.b[i] * u[i];
        }
        f
    }
    fn has_hessian(&self) -> bool {
        true
    }
    fn hessian(&self, _u: &[f64], h: &mut [f64]) -> bool {
        h.copy_from_slice(&self.reported);
        true
    }
}

fn scales_at(nlp: &dyn Nlp, start: &[f64]) -> Vec<f64> {
    let mut b = Lbfgs::new(LbfgsSettings::default()).unwrap();
    b.maps = nlp
        .lower()
        .iter()
        .zip(nlp.upper())
        .map(|(&l, &h)| Map::new(l, h))
        .collect();
    b.grad = vec![0.0; nlp.dim()];
    let z0: Vec<f64> = start
        .iter()
        .zip(&b.maps)
        .map(|(&u, m)| m.inverse(u, 1e-3))
        .collect();
    b.precondition(nlp, start, &z0);
    b.scale
}

/// The scaling by hand: at u = (0.8, 0) in [−1, 1]², z = (asin 0.8, 0), u′ = (0.6, 1),
/// u″ = (−0.8, 0), ∇f = (3.5, 0.8); the curvatures in z are |4·0.36 − 3.5·0.8| = 1.36 and
/// 1e-4, the second floored at 1e-2·1.36. Off the box centre only; an infinite curvature
/// leaves the problem unscaled.
#[test]
fn the_preconditioning_by_hand() {
    let quad = Quad {
        h: vec![4.0, 1.0, 1.0, 1e-4],
        reported: vec![4.0, 1.0, 1.0, 1e-4],
        b: vec![0.3, 0.0],
        lo: vec![-1.0; 2],
        hi: vec![1.0; 2],
    };
    let s = scales_at(&quad, &[0.8, 0.0]);
    let want = [1.0 / 1.36_f64.sqrt(), 1.0 / 0.0136_f64.sqrt()];
    for (got, want) in s.iter().zip(want) {
        assert!((got - want).abs() <= 1e-12 * want, "{s:?} against {want}");
    }
    assert_eq!(scales_at(&quad, &[0.0, 0.0]), [1.0, 1.0], "at the centre");
    assert_eq!(scales_at(&quad, &[0.49, -0.3]), [1.0, 1.0], "inner half");
    let stiff = Quad {
        reported: vec![f64::INFINITY, 1.0, 1.0, 1e-4],
        ..quad
    };
    assert_eq!(scales_at(&stiff, &[0.8, 0.0]), [1.0, 1.0]);
}

/// x₀ = 0, xₖ₊₁ = xₖ + uₖ,₀ + 2uₖ,₁, f = ½Σₖ₌₀^{N−1}(xₖ² + |uₖ|²): the condensed Hessian's
/// diagonal is 1 + (N − 1 − k)·B_c², B = (1, 2). `claimed` is the shape it reports; the dense
/// Hessian only when `dense`.
struct Chain {
    stages: usize,
    claimed: (usize, usize, usize),
    dense: bool,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

const B: [f64; 2] = [1.0, 2.0];

impl Nlp for Chain {
    fn dim(&self) -> usize {
        2 * self.stages
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, u: &[f64]) -> f64 {
        let mut x = 0.0;
        let mut f = 0.0;
        for k in 0..self.stages {
            f += 0.5 * (x * x + u[2 * k].powi(2) + u[2 * k + 1].powi(2));
            x += B[0] * u[2 * k] + B[1] * u[2 * k + 1];
        }
        f
    }
    fn cost_gradient(&self, u: &[f64], g: &mut [f64]) -> f64 {
        // not read by these tests (only the Hessian's diagonal is)
        g.fill(0.0);
        self.cost(u)
    }
    fn has_hessian(&self) -> bool {
        self.dense
    }
    fn hessian(&self, _u: &[f64], h: &mut [f64]) -> bool {
        if !self.dense {
            return false;
        }
        let (n, last) = (self.dim(), self.stages - 1);
        for i in 0..n {
            for j in 0..n {
                let later = last - (i / 2).max(j / 2);
                h[i * n + j] = f64::from(u8::from(i == j)) + B[i % 2] * B[j % 2] * later as f64;
            }
        }
        true
    }
    fn stagewise(&self) -> Option<&dyn Stagewise> {
        Some(self)
    }
}

impl Stagewise for Chain {
    fn shape(&self) -> (usize, usize, usize) {
        self.claimed
    }
    fn stage_model(&self, _u: &[f64], m: &mut StageModel) -> bool {
        m.a.fill(1.0);
        for k in 0..m.n {
            m.b[2 * k..2 * k + 2].copy_from_slice(&B);
            m.huu[4 * k..4 * k + 4].copy_from_slice(&[1.0, 0.0, 0.0, 1.0]);
        }
        m.hxx.fill(1.0);
        true
    }
}

/// The Hessian's diagonal from the stage model (no dense Hessian: twice, the model built
/// once), and from the dense Hessian when the reported shape does not match the dimension.
#[test]
fn the_hessian_diagonal_from_the_stages_or_the_dense_matrix() {
    let want = [3.0, 9.0, 2.0, 5.0, 1.0, 1.0];
    let mut chain = Chain {
        stages: 3,
        claimed: (3, 1, 2),
        dense: false,
        lo: vec![-1.0; 6],
        hi: vec![1.0; 6],
    };
    let mut b = Lbfgs::new(LbfgsSettings::default()).unwrap();
    let u = [0.1; 6];
    let mut evals = 0;
    for _ in 0..2 {
        assert!(b.hessian_diagonal(&chain, &u, &mut evals));
        assert_eq!(b.hess[..6], want);
    }
    chain.claimed = (2, 1, 2);
    assert!(
        !b.hessian_diagonal(&chain, &u, &mut evals),
        "neither a usable model nor a matrix"
    );
    assert_eq!(evals, 3, "two stage models and one (refused) Hessian");
    chain.dense = true;
    let mut b = Lbfgs::new(LbfgsSettings::default()).unwrap();
    assert!(b.hessian_diagonal(&chain, &u, &mut evals));
    assert_eq!(b.hess[..6], want);
}

/// The four maps by hand: values, first and second derivatives at z = 0.5 (against central
/// differences too), and the inverse, which pulls a point on a bound `margin` inside (for the
/// sine map, a share `margin` of the half-range) and is 0 for a box of zero width.
#[test]
fn the_maps_by_hand() {
    let z = 0.5_f64;
    let sine = Map::new(-1.0, 3.0); // c = 1, r = 2
    let cases = [
        (sine, 1.0 + 2.0 * z.sin(), 2.0 * z.cos(), -2.0 * z.sin()),
        (Map::new(2.0, f64::INFINITY), 2.25, 1.0, 2.0),
        (Map::new(f64::NEG_INFINITY, -3.0), -3.25, -1.0, -2.0),
        (Map::new(f64::NEG_INFINITY, f64::INFINITY), 0.5, 1.0, 0.0),
    ];
    for (m, u, d, d2) in cases {
        assert_eq!(m.forward(z), (u, d));
        assert_eq!(m.derivative(z), d);
        assert_eq!(m.second_derivative(z), d2);
        let h = 1e-4;
        let fd = (m.forward(z + h).0 - m.forward(z - h).0) / (2.0 * h);
        let fd2 = (m.derivative(z + h) - m.derivative(z - h)) / (2.0 * h);
        assert!(
            (fd - d).abs() < 1e-7 && (fd2 - d2).abs() < 1e-7,
            "{fd} {fd2}"
        );
    }
    let m = 1e-3;
    assert!((sine.inverse(2.0, m) - 0.5_f64.asin()).abs() < 1e-15);
    assert!((sine.inverse(3.0, m) - (1.0 - m).asin()).abs() < 1e-15);
    assert!((sine.inverse(-1.0, m) + (1.0 - m).asin()).abs() < 1e-15);
    assert_eq!(Map::new(2.0, f64::INFINITY).inverse(6.0, m), 2.0);
    assert_eq!(Map::new(2.0, f64::INFINITY).inverse(2.0, 0.25), 0.5);
    assert_eq!(Map::new(f64::NEG_INFINITY, -3.0).inverse(-7.0, m), 2.0);
    assert_eq!(Map::new(f64::NEG_INFINITY, -3.0).inverse(-3.0, 0.25), 0.5);
    assert_eq!(
        Map::new(f64::NEG_INFINITY, f64::INFINITY).inverse(-4.5, m),
        -4.5
    );
    assert_eq!(Map::new(1.5, 1.5).inverse(1.5, m), 0.0);
    assert_eq!(Map::new(1.5, 1.5).forward(0.3).0, 1.5);
}

/// f = (u₀ − a)² + (u₁ − b)² on a box with a free side: the targets of [`Reparam`]'s tests.
/// With `hole`, f is NaN for 0.9 < u₀ < 1; the gradient is NaN for u₁ > 5.
struct Bowl {
    lo: Vec<f64>,
    hi: Vec<f64>,
    target: [f64; 2],
    hole: bool,
}

impl Nlp for Bowl {
    fn dim(&self) -> usize {
        2
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, u: &[f64]) -> f64 {
        if self.hole && u[0] > 0.9 && u[0] < 1.0 {
            return f64::NAN;
        }
        (u[0] - self.target[0]).powi(2) + (u[1] - self.target[1]).powi(2)
    }
    fn cost_gradient(&self, u: &[f64], g: &mut [f64]) -> f64 {
        g[0] = 2.0 * (u[0] - self.target[0]);
        g[1] = if u[1] > 5.0 {
            f64::NAN
        } else {
            2.0 * (u[1] - self.target[1])
        };
        self.cost(u)
    }
}

/// The bowl on [0, 1] × ℝ around `target`, with its maps (sine, free).
fn half_free(target: [f64; 2]) -> (Bowl, Vec<Map>) {
    let bowl = Bowl {
        lo: vec![0.0, f64::NEG_INFINITY],
        hi: vec![1.0, f64::INFINITY],
        target,
        hole: false,
    };
    let maps = bowl
        .lo
        .iter()
        .zip(&bowl.hi)
        .map(|(&l, &h)| Map::new(l, h))
        .collect();
    (bowl, maps)
}

/// The start's value: the pulled start z₀ is evaluated (its objective is returned) and the
/// start itself too when the pull moved it, and the better of the two is the best point; the
/// start's objective stands in when z₀'s is not finite.
#[test]
fn the_start_and_its_pulled_point_by_hand() {
    let (bowl, maps) = half_free([1.0, 0.0]);
    let scale = [1.0, 1.0];
    // the start on the upper bound, the optimum: pulled to 0.5 + 0.5·(1 − 0.1) = 0.95
    let start = [1.0, 0.0];
    let r = Reparam::new(&bowl, &maps, &scale, &start);
    let z0 = [maps[0].inverse(1.0, 0.1), 0.0];
    let f0 = r.start_value(&z0, &start);
    assert!((f0 - 0.05f64.powi(2)).abs() < 1e-15, "{f0}");
    assert_eq!(
        *r.best_u.borrow(),
        start,
        "the start is better than its pull"
    );
    assert_eq!(r.best_f.get(), 0.0);
    assert_eq!((r.cost_evals.get(), r.grad_evals.get()), (2, 1));
    // a start inside the box is not evaluated twice
    let inside = [0.5, 2.0];
    let r = Reparam::new(&bowl, &maps, &scale, &inside);
    let z0 = [maps[0].inverse(0.5, 0.1), 2.0];
    assert_eq!(r.start_value(&z0, &inside), 0.25 + 4.0);
    assert_eq!(r.cost_evals.get(), 1);
    assert_eq!(*r.best_u.borrow(), inside);
    // a NaN gradient at z₀ but a finite objective: f0 is z₀'s
    let far = [0.5, 7.0];
    let r = Reparam::new(&bowl, &maps, &scale, &far);
    assert_eq!(r.start_value(&[0.0, 7.0], &far), 0.25 + 49.0);
    // a start worse than its pull stays out of the best
    let low = Bowl {
        lo: bowl.lo.clone(),
        hi: bowl.hi.clone(),
        target: [0.0, 0.0],
        hole: false,
    };
    let r = Reparam::new(&low, &maps, &scale, &start);
    let z0 = [maps[0].inverse(1.0, 0.1), 0.0];
    assert!((r.start_value(&z0, &start) - 0.9025).abs() < 1e-15);
    assert!((r.best_u.borrow()[0] - 0.95).abs() < 1e-15);
    // z₀'s objective NaN (the pull lands in the hole): the start's stands in
    let holed = Bowl { hole: true, ..low };
    let r = Reparam::new(&holed, &maps, &scale, &start);
    assert_eq!(r.start_value(&z0, &start), 1.0);
    assert_eq!(*r.best_u.borrow(), start);
    // better points replace the best, equal and worse ones do not
    let r = Reparam::new(&bowl, &maps, &scale, &far);
    assert!(r.record(10.0).is_ok());
    assert_eq!(r.best_f.get(), 10.0);
    assert!(r.record(10.0).is_ok() && r.record(11.0).is_ok());
    assert_eq!(r.best_f.get(), 10.0);
    assert!(r.record(f64::NAN).is_err() && r.non_finite.get());
}

/// Stationarity in the original variables: a stationary iterate is kept (the first one), a
/// non-stationary one or one with a non-finite gradient is not.
#[test]
fn stationarity_is_judged_in_the_original_variables() {
    let (bowl, maps) = half_free([2.0, 0.0]);
    let scale = [1.0, 1.0];
    let r = Reparam::new(&bowl, &maps, &scale, &[0.5, 0.0]);
    // u₀ = 1 (z = π/2) is the bound the gradient pushes against: stationary
    let top = std::f64::consts::FRAC_PI_2;
    assert!(!r.stationary_at(&[0.0, 0.0], 1e-8), "u₀ = 0.5 is not");
    assert!(r.stationary.borrow().is_none());
    assert!(!r.stationary_at(&[top, 6.0], 1e9), "a NaN gradient is not");
    assert!(r.stationary_at(&[top, 0.0], 1e-8));
    assert!(r.stationary_at(&[top, 1e-12], 1e-8));
    assert_eq!(
        *r.stationary.borrow(),
        Some(vec![1.0, 0.0]),
        "the first is kept"
    );
}

/// The extra stopping test keeps the wrapped solver's name (argmin's observers read it).
#[test]
fn the_stopping_test_wears_the_solvers_name() {
    let bowl = Bowl {
        lo: vec![0.0, 0.0],
        hi: vec![1.0, 1.0],
        target: [0.0, 0.0],
        hole: false,
    };
    let maps = [Map::new(0.0, 1.0), Map::new(0.0, 1.0)];
    let r = Reparam::new(&bowl, &maps, &[1.0, 1.0], &[0.5, 0.5]);
    let inner = LBFGS::<_, Vec<f64>, Vec<f64>, f64>::new(MoreThuenteLineSearch::new(), 3);
    let want = <_ as argmin::core::Solver<&Reparam, reparam::LbfgsState>>::name(&inner).to_string();
    let s = StopWhenStationary {
        inner,
        problem: &r,
        tol: 1e-8,
    };
    assert_eq!(
        argmin::core::Solver::<&Reparam, reparam::LbfgsState>::name(&s),
        want
    );
    assert!(!want.is_empty());
}
