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
    /// The problem's stage-wise (optimal-control) structure, when it has one: backends that
    /// exploit it (the SQP's Riccati step) ask for it; the default is none.
    fn stagewise(&self) -> Option<&dyn Stagewise> {
        None
    }
}

/// A problem of optimal-control form: controls `u₀ … u_{N−1}` (the decision variables,
/// stage-major, `nu` each), states `x₀` (fixed) … `x_{N−1}` (`nx` each) with
/// `xₖ₊₁ = fₖ(xₖ, uₖ)`, and the objective `Σₖ ℓₖ(xₖ, uₖ)`. The Newton step of such a problem is
/// an LQ problem over the stages, solved by a Riccati recursion in O(N) instead of a dense
/// factorisation in O(N³).
pub trait Stagewise {
    /// (N, nx, nu): stages, state and control dimensions; the problem's dimension is N·nu.
    fn shape(&self) -> (usize, usize, usize);
    /// Writes the stage-wise second-order model at `u` into `m` (sized by [`StageModel::new`]
    /// with [`Stagewise::shape`]). Returns `false` when it cannot (non-finite values).
    fn stage_model(&self, u: &[f64], m: &mut StageModel) -> bool;
}

/// The stage-wise model of a [`Stagewise`] problem at a point: per stage `k`, the dynamics'
/// Jacobians `Aₖ = ∂fₖ/∂x`, `Bₖ = ∂fₖ/∂u`, the Hessian blocks of the Lagrangian
/// `ℓₖ + λₖ₊₁ᵀfₖ` (λₖ₊₁ = ∂J/∂xₖ₊₁, the adjoint) and the gradients of `ℓₖ`. All matrices are
/// row-major, stage after stage. With these the LQ problem
/// `min Σₖ ½[δx; δu]ᵀHₖ[δx; δu] + lₓᵀδx + lᵤᵀδu`, `δxₖ₊₁ = Aₖδxₖ + Bₖδuₖ`, `δx₀ = 0`, has the
/// condensed problem's Hessian and gradient: its solution is the Newton step.
#[derive(Clone, Debug, PartialEq)]
pub struct StageModel {
    /// Stages N.
    pub n: usize,
    /// State dimension.
    pub nx: usize,
    /// Control dimension.
    pub nu: usize,
    /// `Aₖ`, nx × nx per stage.
    pub a: Vec<f64>,
    /// `Bₖ`, nx × nu per stage.
    pub b: Vec<f64>,
    /// `∂²/∂x²`, nx × nx per stage.
    pub hxx: Vec<f64>,
    /// `∂²/∂x∂u`, nx × nu per stage.
    pub hxu: Vec<f64>,
    /// `∂²/∂u²`, nu × nu per stage.
    pub huu: Vec<f64>,
    /// `∂ℓₖ/∂x`, nx per stage.
    pub lx: Vec<f64>,
    /// `∂ℓₖ/∂u`, nu per stage.
    pub lu: Vec<f64>,
}

impl StageModel {
    /// A zero model of the given shape.
    pub fn new((n, nx, nu): (usize, usize, usize)) -> Self {
        StageModel {
            n,
            nx,
            nu,
            a: vec![0.0; n * nx * nx],
            b: vec![0.0; n * nx * nu],
            hxx: vec![0.0; n * nx * nx],
            hxu: vec![0.0; n * nx * nu],
            huu: vec![0.0; n * nu * nu],
            lx: vec![0.0; n * nx],
            lu: vec![0.0; n * nu],
        }
    }
}

impl StageModel {
    /// The diagonal of the condensed Hessian (the Hessian in the controls alone) into `out`
    /// (length N·nu), without forming the matrix: for control component c of stage k, the unit
    /// step moves the states from stage k + 1 on by δxₖ₊₁ = Bₖe_c, δxⱼ₊₁ = Aⱼδxⱼ, so the entry is
    /// `(Quu)ₖ,cc + Σⱼ₌ₖ₊₁^{N−1} δxⱼᵀ(Hxx)ⱼδxⱼ` (the cross terms vanish: the other controls do not
    /// move). O(N²·nu·nx²), where the dense Hessian costs O(N²) dual-number passes; `dx`, `next`
    /// are scratch of length nx.
    pub fn condensed_diagonal(&self, out: &mut [f64], dx: &mut [f64], next: &mut [f64]) {
        let (n, nx, nu) = (self.n, self.nx, self.nu);
        for k in 0..n {
            for c in 0..nu {
                let mut d = self.huu[k * nu * nu + c * nu + c];
                let b = &self.b[k * nx * nu..][..nx * nu];
                for r in 0..nx {
                    dx[r] = b[r * nu + c];
                }
                for j in k + 1..n {
                    let h = &self.hxx[j * nx * nx..][..nx * nx];
                    for r in 0..nx {
                        let hr: f64 = (0..nx).map(|q| h[r * nx + q] * dx[q]).sum();
                        d += dx[r] * hr;
                    }
                    let a = &self.a[j * nx * nx..][..nx * nx];
                    for r in 0..nx {
                        next[r] = (0..nx).map(|q| a[r * nx + q] * dx[q]).sum();
                    }
                    dx.copy_from_slice(next);
                }
                out[k * nu + c] = d;
            }
        }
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
