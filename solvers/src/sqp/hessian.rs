//! The Hessian model: regularisation of the exact Hessian and the damped BFGS update.

use nalgebra::DMatrix;

/// Builds a positive-definite model of the symmetric row-major Hessian `h` at `x` into `out`.
///
/// Variables held at a bound by the gradient (the active set) get a diagonal row of their own,
/// `max(|hᵢᵢ|, δ)`; the block of the other (free) variables is shifted by a multiple of the
/// identity until its smallest eigenvalue is δ (IPOPT's inertia correction; replacing λ by
/// max(|λ|, δ) instead ended in worse local optima more often, see mpcrl's
/// `examples/local_optima.rs`). Regularising the whole matrix instead would let curvature along active
/// directions distort the Newton step of the free ones. δ is `rel_floor` times the largest |λ|
/// (at least 1). `free` is scratch of length n. Returns `false` on a non-finite Hessian.
#[allow(clippy::too_many_arguments)]
pub(super) fn regularise(
    n: usize,
    h: &[f64],
    x: &[f64],
    g: &[f64],
    (lo, hi): (&[f64], &[f64]),
    rel_floor: f64,
    free: &mut Vec<usize>,
    out: &mut [f64],
) -> bool {
    if h.iter().any(|v| !v.is_finite()) {
        return false;
    }
    free.clear();
    out.iter_mut().for_each(|v| *v = 0.0);
    let mut active_diag = Vec::new();
    for i in 0..n {
        let eps = 1e-9 * (hi[i] - lo[i]).max(1.0);
        let active = (x[i] <= lo[i] + eps && g[i] > 0.0) || (x[i] >= hi[i] - eps && g[i] < 0.0);
        if active {
            active_diag.push(i);
        } else {
            free.push(i);
        }
    }
    let nf = free.len();
    let mut scale = 1.0_f64;
    if nf > 0 {
        let m = DMatrix::from_fn(nf, nf, |a, b| {
            let (i, j) = (free[a], free[b]);
            0.5 * (h[i * n + j] + h[j * n + i])
        });
        // δ relative to the Frobenius norm (an upper bound on max |λ|, at least 1)
        scale = m.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
        let floor = rel_floor * scale;
        // inertia correction as in IPOPT: add σI, σ the least shift that makes λ_min ≥ δ. A
        // Cholesky factorisation of H − δI tells cheaply that no shift is needed; only otherwise
        // are the eigenvalues computed.
        let mut test = m.clone();
        for a in 0..nf {
            test[(a, a)] -= floor;
        }
        let shift = if test.cholesky().is_some() {
            0.0
        } else {
            let lmin = m
                .symmetric_eigenvalues()
                .iter()
                .fold(f64::INFINITY, |a, l| a.min(*l));
            if lmin < floor {
                floor - lmin
            } else {
                0.0
            }
        };
        for a in 0..nf {
            for b in 0..=a {
                let (i, j) = (free[a], free[b]);
                let v = m[(a, b)] + if a == b { shift } else { 0.0 };
                out[i * n + j] = v;
                out[j * n + i] = v;
            }
        }
    }
    let floor = rel_floor * scale;
    for &i in &active_diag {
        out[i * n + i] = h[i * n + i].abs().max(floor);
    }
    true
}

/// Damped BFGS update of the row-major `b` with step `s` and gradient change `y` (Powell 1978).
pub(super) fn damped_bfgs(n: usize, b: &mut [f64], s: &[f64], y: &mut [f64], bs: &mut [f64]) {
    for i in 0..n {
        bs[i] = (0..n).map(|j| b[i * n + j] * s[j]).sum();
    }
    let sbs: f64 = s.iter().zip(bs.iter()).map(|(a, c)| a * c).sum();
    let sy: f64 = s.iter().zip(y.iter()).map(|(a, c)| a * c).sum();
    if sbs.is_nan() || sbs <= 0.0 || !sbs.is_finite() {
        return;
    }
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    for i in 0..n {
        y[i] = theta * y[i] + (1.0 - theta) * bs[i];
    }
    let r_s: f64 = s.iter().zip(y.iter()).map(|(a, c)| a * c).sum();
    if r_s.is_nan() || r_s <= 0.0 {
        return;
    }
    for i in 0..n {
        for j in 0..n {
            b[i * n + j] += -bs[i] * bs[j] / sbs + y[i] * y[j] / r_s;
        }
    }
}
