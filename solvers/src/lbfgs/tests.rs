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
