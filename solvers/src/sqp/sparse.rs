//! The box QP of a stage-wise problem in its sparse (multiple-shooting) form, solved by
//! Clarabel: the fallback of the Riccati recursion (riccati.rs) when no active-set guess passes.
//!
//! Variables `w = [δu₀ … δu_{N−1}, δx₁ … δx_{N−1}]` (δx₀ = 0; δx_N enters no stage). Cost
//! `Σₖ ½[δxₖ; δuₖ]ᵀH⁺ₖ[δxₖ; δuₖ] + lₓₖᵀδxₖ + lᵤₖᵀδuₖ`, with `H⁺ₖ` the stage's Hessian block with
//! its negative eigenvalues set to zero (a convex model, each (nx + nu)-block on its own, as
//! Clarabel needs), the dynamics `δxₖ₊₁ = Aₖδxₖ + Bₖδuₖ` as equality rows, the step's box on δu.
//! The KKT matrix is banded: its factorisation costs O(N), where the dense fallback factors a
//! 2N × 2N matrix for the Hessian and again inside Clarabel.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, SymmetricEigen};

use super::reduced::Side;
use super::solve::active_set_from_duals;
use crate::nlp::StageModel;

/// Triplets of a sparse matrix under construction.
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, r: usize, c: usize, v: f64) {
        self.rows.push(r);
        self.cols.push(c);
        self.vals.push(v);
    }
    fn csc(self, m: usize, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(m, n, self.rows, self.cols, self.vals)
    }
}

/// Solves the sparse QP of the model `m` with step bounds `(dl, du)` by Clarabel (`settings`):
/// the control step into `d`, its active set into `guess` and, into `diag`, the convexified
/// model's diagonal on the controls. Ok: Clarabel's status (solved or nearly); Err: why the
/// step cannot be used.
pub(super) fn sparse_step(
    m: &StageModel,
    (dl, du): (&[f64], &[f64]),
    settings: DefaultSettings<f64>,
    (d, guess, diag): (&mut [f64], &mut [Side], &mut [f64]),
) -> Result<SolverStatus, String> {
    let (n, nx, nu) = (m.n, m.nx, m.nu);
    let nv_u = n * nu;
    let nvar = nv_u + n.saturating_sub(1) * nx;
    let (p, q) = convex_cost(m, nvar, diag)?;
    let n_eq = n.saturating_sub(1) * nx;
    let (a, b) = box_and_dynamics(m, (dl, du), n_eq);
    let cones = [
        SupportedConeT::NonnegativeConeT(2 * nv_u),
        SupportedConeT::ZeroConeT(n_eq),
    ];
    let p = p.csc(nvar, nvar);
    let a = a.csc(2 * nv_u + n_eq, nvar);
    let mut qp = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| e.to_string())?;
    qp.solve();
    let st = qp.solution.status;
    if !matches!(st, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(format!("{st:?}"));
    }
    let sol = &qp.solution;
    if sol.x[..nv_u].iter().any(|v| !v.is_finite()) {
        return Err("non-finite step".into());
    }
    d.copy_from_slice(&sol.x[..nv_u]);
    active_set_from_duals(&sol.z[..2 * nv_u], &sol.s[..2 * nv_u], guess);
    Ok(st)
}

/// The convexified cost of the `nvar` variables: the upper triangle of its Hessian (each
/// stage's block with its negative eigenvalues set to zero) and its linear term, with the
/// controls' diagonal into `diag`. Err on a non-finite stage model.
fn convex_cost(
    m: &StageModel,
    nvar: usize,
    diag: &mut [f64],
) -> Result<(Triplets, Vec<f64>), String> {
    let (n, nx, nu) = (m.n, m.nx, m.nu);
    let nv_u = n * nu;
    let iu = |k: usize, i: usize| k * nu + i;
    let ix = |k: usize, j: usize| nv_u + (k - 1) * nx + j;
    let mut p = Triplets::default();
    let mut q = vec![0.0; nvar];
    for k in 0..n {
        // the stage's local variables: δxₖ (k ≥ 1) then δuₖ
        let lx = if k >= 1 { nx } else { 0 };
        let nl = lx + nu;
        let h = stage_hessian(m, k, lx);
        if h.iter().any(|v| !v.is_finite()) {
            return Err("non-finite stage model".into());
        }
        let eig = SymmetricEigen::new(h);
        let lam = eig.eigenvalues.map(|v| v.max(0.0));
        let hp = &eig.eigenvectors * DMatrix::from_diagonal(&lam) * eig.eigenvectors.transpose();
        let global = |a: usize| if a < lx { ix(k, a) } else { iu(k, a - lx) };
        for a in 0..nl {
            for b in 0..nl {
                let (ga, gb) = (global(a), global(b));
                if ga <= gb {
                    p.push(ga, gb, hp[(a, b)]);
                }
            }
        }
        for i in 0..nu {
            diag[iu(k, i)] = hp[(lx + i, lx + i)];
            q[iu(k, i)] = m.lu[k * nu + i];
        }
        for j in 0..lx {
            q[ix(k, j)] = m.lx[k * nx + j];
        }
    }
    Ok((p, q))
}

/// Stage `k`'s symmetrised Hessian block over its local variables: δxₖ (`lx` of them, 0 at
/// stage 0) then δuₖ.
fn stage_hessian(m: &StageModel, k: usize, lx: usize) -> DMatrix<f64> {
    let (nx, nu) = (m.nx, m.nu);
    let nl = lx + nu;
    let mut h = DMatrix::<f64>::zeros(nl, nl);
    let (hxx, hxu, huu) = (
        &m.hxx[k * nx * nx..][..nx * nx],
        &m.hxu[k * nx * nu..][..nx * nu],
        &m.huu[k * nu * nu..][..nu * nu],
    );
    if lx > 0 {
        for a in 0..nx {
            for b in 0..nx {
                h[(a, b)] = 0.5 * (hxx[a * nx + b] + hxx[b * nx + a]);
            }
            for b in 0..nu {
                h[(a, lx + b)] = hxu[a * nu + b];
                h[(lx + b, a)] = hxu[a * nu + b];
            }
        }
    }
    for a in 0..nu {
        for b in 0..nu {
            h[(lx + a, lx + b)] = 0.5 * (huu[a * nu + b] + huu[b * nu + a]);
        }
    }
    h
}

/// The constraint rows and right-hand side: the box (δu ≤ du, −δu ≤ −dl), then the `n_eq`
/// dynamics rows δxₖ₊₁ − Aₖδxₖ − Bₖδuₖ = 0.
fn box_and_dynamics(
    m: &StageModel,
    (dl, du): (&[f64], &[f64]),
    n_eq: usize,
) -> (Triplets, Vec<f64>) {
    let (n, nx, nu) = (m.n, m.nx, m.nu);
    let nv_u = n * nu;
    let iu = |k: usize, i: usize| k * nu + i;
    let ix = |k: usize, j: usize| nv_u + (k - 1) * nx + j;
    let mut a = Triplets::default();
    let mut b = vec![0.0; 2 * nv_u + n_eq];
    for i in 0..nv_u {
        a.push(i, i, 1.0);
        a.push(nv_u + i, i, -1.0);
        b[i] = du[i];
        b[nv_u + i] = -dl[i];
    }
    for k in 0..n.saturating_sub(1) {
        let (ak, bk) = (
            &m.a[k * nx * nx..][..nx * nx],
            &m.b[k * nx * nu..][..nx * nu],
        );
        for r in 0..nx {
            let row = 2 * nv_u + k * nx + r;
            a.push(row, ix(k + 1, r), 1.0);
            if k >= 1 {
                for j in 0..nx {
                    a.push(row, ix(k, j), -ak[r * nx + j]);
                }
            }
            for j in 0..nu {
                a.push(row, iu(k, j), -bk[r * nu + j]);
            }
        }
    }
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One stage, one control, no state: min ½·2·u² + 1·u on [−0.2, 1]: u = −0.2 (held at its
    /// lower bound; the free optimum −0.5 is outside).
    #[test]
    fn one_stage_by_hand() {
        let mut m = StageModel::new((1, 1, 1));
        m.huu[0] = 2.0;
        m.lu[0] = 1.0;
        let settings = clarabel::solver::DefaultSettingsBuilder::default()
            .verbose(false)
            .build()
            .unwrap();
        let (mut d, mut g, mut diag) = (vec![0.0], vec![Side::Free], vec![0.0]);
        sparse_step(&m, (&[-0.2], &[1.0]), settings, (&mut d, &mut g, &mut diag)).unwrap();
        assert!((d[0] + 0.2).abs() < 1e-6, "{}", d[0]);
        assert_eq!(g[0], Side::Lower);
        assert_eq!(diag[0], 2.0);
    }

    /// Two stages, x₁ = u₀, cost ½x₁² − x₁ + ½·(−1)·u₀² (a negative curvature on u₀ alone):
    /// the stage-0 block is clipped to 0, so the step is x₁ = u₀ = 1 (the convex part's optimum)
    /// within the box [−5, 5].
    #[test]
    fn negative_curvature_is_clipped() {
        let mut m = StageModel::new((2, 1, 1));
        m.a[0] = 1.0;
        m.b[0] = 1.0;
        m.huu[0] = -1.0;
        m.hxx[1] = 1.0;
        m.lx[1] = -1.0;
        m.huu[1] = 1.0;
        let settings = clarabel::solver::DefaultSettingsBuilder::default()
            .verbose(false)
            .build()
            .unwrap();
        let (mut d, mut g, mut diag) = (vec![0.0; 2], vec![Side::Free; 2], vec![0.0; 2]);
        sparse_step(
            &m,
            (&[-5.0, -5.0], &[5.0, 5.0]),
            settings,
            (&mut d, &mut g, &mut diag),
        )
        .unwrap();
        assert!((d[0] - 1.0).abs() < 1e-6, "{d:?}");
        assert!(d[1].abs() < 1e-6, "{d:?}");
        assert_eq!(diag[0], 0.0);
    }
}
