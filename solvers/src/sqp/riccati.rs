//! The box QP of a stage-wise problem by a Riccati recursion on a guessed active set.
//!
//! The QP `min ½dᵀBd + gᵀd, l ≤ d ≤ u` of the SQP has, for a [`Stagewise`] problem, the
//! condensed Hessian `B` of the LQ problem of its [`StageModel`]. With an active-set guess fixed
//! (each control component free, or held at the bound of its step), the equality-constrained QP
//! is the LQ problem with the held components as known inputs, solved by one backward Riccati
//! pass and one forward pass in O(N·(nx + nu)³), where the dense path factors a 2N × 2N matrix.
//! The step is accepted by the same KKT check as the dense active-set step
//! ([`super::reduced`]): free components inside their bounds and the multipliers `(Bd + g)ᵢ` of
//! the held ones (the gradient of the cost-to-go, read off the forward pass) with the bounds'
//! signs. Variables the gradient holds at a bound at the iterate are pinned there (held in every
//! guess, their multipliers not checked), as the dense model gives them a diagonal row of their
//! own: the QP is that of the other variables (without the pins the guesses of the actor
//! problems at N = 60 … 120 often cycled near the goal until the dense path took over). The
//! guess is updated by the same primal–dual rule; when no guess passes, the caller falls back
//! to the dense path (Clarabel).
//!
//! Curvature: the recursion needs every stage's `Q_FF` (the free block of `Quu`) positive
//! definite, which holds exactly when the free block of `B + σI` is. A non-convex model gets a
//! shift `σ` on the free control components, raised until every pivot exceeds the curvature
//! floor (a Levenberg–Marquardt shift, where the dense path shifts eigenvalues).
//!
//! [`Stagewise`]: crate::nlp::Stagewise

use super::dense::cholesky_above;
use super::reduced::{update_guess, Side};
use crate::nlp::StageModel;

/// Relative tolerance of the KKT check, as the dense path's.
const KKT_TOL: f64 = 1e-10;
/// How many times the shift σ is raised before the recursion gives up.
const MAX_SHIFTS: u32 = 24;

/// Buffers of the recursion, sized once per shape.
pub(super) struct RiccatiWorkspace {
    pub(super) model: StageModel,
    /// Per stage: Quu (nu × nu), Qux (nu × nx), qu (nu), kk (nu), KK (nu × nx).
    quu: Vec<f64>,
    qux: Vec<f64>,
    qu: Vec<f64>,
    kk: Vec<f64>,
    gain: Vec<f64>,
    /// The value function's P (nx × nx) and p (nx) of the stage after.
    p_mat: Vec<f64>,
    p_vec: Vec<f64>,
    /// Scratch: P·A, P·B, Qxx, the free block's factor, one state, the next state.
    pa: Vec<f64>,
    pb: Vec<f64>,
    qxx: Vec<f64>,
    fac: Vec<f64>,
    dx: Vec<f64>,
    dx_next: Vec<f64>,
    free: Vec<usize>,
    rhs: Vec<f64>,
    /// Multipliers `(Bd + g)ᵢ` of the held components of the last step (0 on free ones).
    mu: Vec<f64>,
    /// The shift σ of the last QP.
    pub(super) shift: f64,
    /// Whether the last QP that found no active set failed while its guesses were still
    /// progressing past `active_set_tries` (its set far from the first guess).
    pub(super) far: bool,
}

impl RiccatiWorkspace {
    pub(super) fn new(shape: (usize, usize, usize)) -> Self {
        let (n, nx, nu) = shape;
        RiccatiWorkspace {
            model: StageModel::new(shape),
            quu: vec![0.0; n * nu * nu],
            qux: vec![0.0; n * nu * nx],
            qu: vec![0.0; n * nu],
            kk: vec![0.0; n * nu],
            gain: vec![0.0; n * nu * nx],
            p_mat: vec![0.0; nx * nx],
            p_vec: vec![0.0; nx],
            pa: vec![0.0; nx * nx],
            pb: vec![0.0; nx * nu],
            qxx: vec![0.0; nx * nx],
            fac: vec![0.0; nu * nu],
            dx: vec![0.0; nx],
            dx_next: vec![0.0; nx],
            free: Vec::with_capacity(nu),
            rhs: vec![0.0; nu.max(1)],
            mu: vec![0.0; n * nu],
            shift: 0.0,
            far: false,
        }
    }

    /// The shape (N, nx, nu).
    pub(super) fn shape(&self) -> (usize, usize, usize) {
        (self.model.n, self.model.nx, self.model.nu)
    }
}

/// Solves the box QP of the stage model in `ws.model` (gradient `g`, step bounds `(dl, du)`)
/// by primal–dual active-set updates from `guess`, at most `tries` guesses, each solved by the
/// recursion with the smallest shift σ of the sequence 0, σ₀, 10σ₀, … that makes it positive
/// definite (σ₀ = max(floor, 1e-8·scale), the floor `min_curvature` relative to the model's
/// scale). Returns `true` with the optimum of the shifted QP in `d` and its active set in
/// `guess`; `false` when no guess passed (the caller falls back to the dense path).
pub(super) fn active_set_riccati(
    ws: &mut RiccatiWorkspace,
    g: &[f64],
    (dl, du): (&[f64], &[f64]),
    (guess, pinned): (&mut [Side], &[Side]),
    tries: u32,
    min_curvature: f64,
    d: &mut [f64],
) -> bool {
    let scale = ws.model.huu.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
    let floor = min_curvature * scale;
    pin(guess, pinned);
    let free = |guess: &[Side]| guess.iter().filter(|s| **s == Side::Free).count();
    let mut last_free = free(guess);
    // past `tries`, guesses go on only while each frees fewer variables than the one before
    // (at most one try per variable: the guesses cannot cycle)
    let most = tries as usize + d.len();
    ws.far = false;
    for t in 0..most {
        // a failure after `tries` guesses that were still progressing: the set is far from the
        // first guess (the caller then prefers the interior-point step)
        ws.far = t >= tries as usize;
        let Some(shift) = least_shift(ws, (dl, du), guess, (floor, scale), d) else {
            return false;
        };
        ws.shift = shift;
        if kkt_holds(ws, g, (dl, du), (guess, pinned), d) {
            for i in 0..d.len() {
                d[i] = d[i].clamp(dl[i], du[i]);
            }
            return true;
        }
        if t + 1 == most {
            return false;
        }
        let changed = update_guess(guess, d, (dl, du), &ws.mu);
        pin(guess, pinned);
        if !changed {
            return false;
        }
        let now = free(guess);
        if t + 1 >= tries as usize && now >= last_free {
            return false;
        }
        last_free = now;
    }
    false
}

/// Holds the pinned variables (those the gradient holds at a bound at the iterate) on their
/// bounds in `guess`.
fn pin(guess: &mut [Side], pinned: &[Side]) {
    for (g, p) in guess.iter_mut().zip(pinned) {
        if *p != Side::Free {
            *g = *p;
        }
    }
}

/// The recursion for `guess` at the first shift of 0, σ₀, 10σ₀, … (at most [`MAX_SHIFTS`]) at
/// which it is positive definite: that shift, with the step in `d`; `None` when none is or the
/// step is not finite.
fn least_shift(
    ws: &mut RiccatiWorkspace,
    (dl, du): (&[f64], &[f64]),
    guess: &[Side],
    (floor, scale): (f64, f64),
    d: &mut [f64],
) -> Option<f64> {
    let mut shift = 0.0;
    for _ in 0..MAX_SHIFTS {
        if solve_guess(ws, (dl, du), guess, shift, floor, d) {
            return d.iter().all(|v| v.is_finite()).then_some(shift);
        }
        shift = if shift == 0.0 {
            floor.max(1e-8 * scale)
        } else {
            shift * 10.0
        };
    }
    None
}

/// The KKT check of the step `d` for the guess: free components within their bounds (up to
/// round-off), held ones' multipliers (in `ws.mu`) with the signs of their bounds, except the
/// pinned ones (the QP is that of the other variables, as the dense model's).
fn kkt_holds(
    ws: &RiccatiWorkspace,
    g: &[f64],
    (dl, du): (&[f64], &[f64]),
    (guess, pinned): (&[Side], &[Side]),
    d: &[f64],
) -> bool {
    let gscale = 1.0 + g.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    (0..d.len()).all(|i| {
        let width = (du[i] - dl[i]).max(1.0);
        match guess[i] {
            _ if pinned[i] != Side::Free => true,
            Side::Free => d[i] >= dl[i] - KKT_TOL * width && d[i] <= du[i] + KKT_TOL * width,
            Side::Lower => ws.mu[i] >= -KKT_TOL * gscale,
            Side::Upper => ws.mu[i] <= KKT_TOL * gscale,
        }
    })
}

/// One backward and one forward pass for the guess with the shift σ on the free components:
/// the step into `d` and the held components' multipliers into `ws.mu`; the held components
/// take the values of `dl` (held at a lower bound) or `du` (at an upper one). `false` when a
/// stage's free block has a pivot at or below `floor` (not positive definite enough).
fn solve_guess(
    ws: &mut RiccatiWorkspace,
    (dl, du): (&[f64], &[f64]),
    guess: &[Side],
    shift: f64,
    floor: f64,
    d: &mut [f64],
) -> bool {
    let (n, nx, nu) = ws.shape();
    ws.p_mat.iter_mut().for_each(|v| *v = 0.0);
    ws.p_vec.iter_mut().for_each(|v| *v = 0.0);
    for k in (0..n).rev() {
        if !backward_stage(ws, k, (dl, du), guess, shift, floor) {
            return false;
        }
    }
    // forward: δx₀ = 0, δuₖ = kkₖ + KKₖ δxₖ, δxₖ₊₁ = Aₖ δxₖ + Bₖ δuₖ
    ws.dx.iter_mut().for_each(|v| *v = 0.0);
    let m = &ws.model;
    for k in 0..n {
        let (kk, gain) = (&ws.kk[k * nu..][..nu], &ws.gain[k * nu * nx..][..nu * nx]);
        for i in 0..nu {
            let mut v = kk[i];
            for j in 0..nx {
                v += gain[i * nx + j] * ws.dx[j];
            }
            d[k * nu + i] = v;
        }
        let du_k = &d[k * nu..][..nu];
        // multipliers of the held components: (Quu δu + Qux δx + qu)ᵢ
        let (quu, qux, qu) = (
            &ws.quu[k * nu * nu..][..nu * nu],
            &ws.qux[k * nu * nx..][..nu * nx],
            &ws.qu[k * nu..][..nu],
        );
        for i in 0..nu {
            let idx = k * nu + i;
            ws.mu[idx] = if guess[idx] == Side::Free {
                0.0
            } else {
                let mut v = qu[i];
                for j in 0..nu {
                    v += quu[i * nu + j] * du_k[j];
                }
                for j in 0..nx {
                    v += qux[i * nx + j] * ws.dx[j];
                }
                v
            };
        }
        let (a, b) = (
            &m.a[k * nx * nx..][..nx * nx],
            &m.b[k * nx * nu..][..nx * nu],
        );
        for r in 0..nx {
            let mut v = 0.0;
            for j in 0..nx {
                v += a[r * nx + j] * ws.dx[j];
            }
            for j in 0..nu {
                v += b[r * nu + j] * du_k[j];
            }
            ws.dx_next[r] = v;
        }
        std::mem::swap(&mut ws.dx, &mut ws.dx_next);
    }
    true
}

/// Stage `k` of the backward pass: from the value function (P, p) of stage k + 1 (in `ws`) to
/// that of stage k, keeping the stage's Quu, Qux, qu and its affine policy (kk, KK).
fn backward_stage(
    ws: &mut RiccatiWorkspace,
    k: usize,
    (dl, du): (&[f64], &[f64]),
    guess: &[Side],
    shift: f64,
    floor: f64,
) -> bool {
    stage_q(ws, k);
    if !stage_policy(ws, k, (dl, du), guess, shift, floor) {
        return false;
    }
    stage_value(ws, k);
    true
}

/// The stage's Q function from the value function (P, p) of stage k + 1: Qxx into `ws.qxx`
/// and the stage's Quu, Qux and qu (with P·A and P·B as scratch).
fn stage_q(ws: &mut RiccatiWorkspace, k: usize) {
    let (_, nx, nu) = ws.shape();
    let m = &ws.model;
    let a = &m.a[k * nx * nx..][..nx * nx];
    let b = &m.b[k * nx * nu..][..nx * nu];
    let (p, pv) = (&ws.p_mat, &ws.p_vec);
    // P·A and P·B
    for r in 0..nx {
        for c in 0..nx {
            ws.pa[r * nx + c] = (0..nx).map(|j| p[r * nx + j] * a[j * nx + c]).sum();
        }
        for c in 0..nu {
            ws.pb[r * nu + c] = (0..nx).map(|j| p[r * nx + j] * b[j * nu + c]).sum();
        }
    }
    let hxx = &m.hxx[k * nx * nx..][..nx * nx];
    let hxu = &m.hxu[k * nx * nu..][..nx * nu];
    let huu = &m.huu[k * nu * nu..][..nu * nu];
    let quu = &mut ws.quu[k * nu * nu..][..nu * nu];
    let qux = &mut ws.qux[k * nu * nx..][..nu * nx];
    let qu = &mut ws.qu[k * nu..][..nu];
    for r in 0..nx {
        for c in 0..nx {
            ws.qxx[r * nx + c] = hxx[r * nx + c]
                + (0..nx)
                    .map(|j| a[j * nx + r] * ws.pa[j * nx + c])
                    .sum::<f64>();
        }
    }
    for r in 0..nu {
        for c in 0..nx {
            qux[r * nx + c] = hxu[c * nu + r]
                + (0..nx)
                    .map(|j| b[j * nu + r] * ws.pa[j * nx + c])
                    .sum::<f64>();
        }
        for c in 0..nu {
            quu[r * nu + c] = huu[r * nu + c]
                + (0..nx)
                    .map(|j| b[j * nu + r] * ws.pb[j * nu + c])
                    .sum::<f64>();
        }
        qu[r] = m.lu[k * nu + r] + (0..nx).map(|j| b[j * nu + r] * pv[j]).sum::<f64>();
    }
}

/// The stage's affine policy (kk, KK) for the guess: held components at their bounds, free
/// ones from the free block of Quu shifted by σ. `false` when that block has a pivot at or
/// below `floor`.
fn stage_policy(
    ws: &mut RiccatiWorkspace,
    k: usize,
    (dl, du): (&[f64], &[f64]),
    guess: &[Side],
    shift: f64,
    floor: f64,
) -> bool {
    let (_, nx, nu) = ws.shape();
    let quu = &mut ws.quu[k * nu * nu..][..nu * nu];
    let kk = &mut ws.kk[k * nu..][..nu];
    let gain = &mut ws.gain[k * nu * nx..][..nu * nx];
    ws.free.clear();
    for i in 0..nu {
        let idx = k * nu + i;
        gain[i * nx..][..nx].iter_mut().for_each(|v| *v = 0.0);
        kk[i] = match guess[idx] {
            Side::Free => {
                ws.free.push(i);
                // the shift is part of the shifted QP: in the policy, P and the multipliers
                quu[i * nu + i] += shift;
                0.0
            }
            Side::Lower => dl[idx],
            Side::Upper => du[idx],
        };
    }
    let f = ws.free.len();
    if f == 0 {
        return true;
    }
    let (quu, qux, qu) = (
        &ws.quu[k * nu * nu..][..nu * nu],
        &ws.qux[k * nu * nx..][..nu * nx],
        &ws.qu[k * nu..][..nu],
    );
    let fac = &mut ws.fac[..f * f];
    for (x, &i) in ws.free.iter().enumerate() {
        for (y, &j) in ws.free.iter().enumerate() {
            fac[x * f + y] = quu[i * nu + j];
        }
    }
    if !cholesky_above(f, fac, floor) {
        return false;
    }
    // kk_F = −Q_FF⁻¹ (qu_F + Q_FA kk_A), KK_F = −Q_FF⁻¹ Qux_F, column by column
    let rhs = &mut ws.rhs[..f];
    for (x, &i) in ws.free.iter().enumerate() {
        rhs[x] = -qu[i] - (0..nu).map(|j| quu[i * nu + j] * kk[j]).sum::<f64>();
    }
    super::dense::cholesky_solve(f, fac, rhs);
    for (x, &i) in ws.free.iter().enumerate() {
        kk[i] = rhs[x];
    }
    for c in 0..nx {
        for (x, &i) in ws.free.iter().enumerate() {
            rhs[x] = -qux[i * nx + c];
        }
        super::dense::cholesky_solve(f, fac, rhs);
        for (x, &i) in ws.free.iter().enumerate() {
            gain[i * nx + c] = rhs[x];
        }
    }
    true
}

/// The value function (P, p) of stage k from its Q function and policy, into `ws.p_mat` and
/// `ws.p_vec` (the old p swapped out into `ws.dx_next`).
fn stage_value(ws: &mut RiccatiWorkspace, k: usize) {
    let (_, nx, nu) = ws.shape();
    let m = &ws.model;
    let a = &m.a[k * nx * nx..][..nx * nx];
    let pv = &ws.p_vec;
    let (quu, qux, qu) = (
        &ws.quu[k * nu * nu..][..nu * nu],
        &ws.qux[k * nu * nx..][..nu * nx],
        &ws.qu[k * nu..][..nu],
    );
    let (kk, gain) = (&ws.kk[k * nu..][..nu], &ws.gain[k * nu * nx..][..nu * nx]);
    // P = Qxx + KKᵀQuu KK + KKᵀQux + QuxᵀKK, p = qx + KKᵀ(Quu kk + qu) + Quxᵀkk
    let lx = &m.lx[k * nx..][..nx];
    let wk = &mut ws.rhs[..nu];
    for i in 0..nu {
        wk[i] = qu[i] + (0..nu).map(|j| quu[i * nu + j] * kk[j]).sum::<f64>();
    }
    let new_pv = &mut ws.dx_next;
    for r in 0..nx {
        new_pv[r] = lx[r]
            + (0..nx).map(|j| a[j * nx + r] * pv[j]).sum::<f64>()
            + (0..nu)
                .map(|i| gain[i * nx + r] * wk[i] + qux[i * nx + r] * kk[i])
                .sum::<f64>();
    }
    for r in 0..nx {
        for c in r..nx {
            let mut v = ws.qxx[r * nx + c];
            for i in 0..nu {
                let kir = gain[i * nx + r];
                let kic = gain[i * nx + c];
                v += kir * qux[i * nx + c] + qux[i * nx + r] * kic;
                if kir != 0.0 {
                    v += kir
                        * (0..nu)
                            .map(|j| quu[i * nu + j] * gain[j * nx + c])
                            .sum::<f64>();
                }
            }
            ws.p_mat[r * nx + c] = v;
            ws.p_mat[c * nx + r] = v;
        }
    }
    std::mem::swap(&mut ws.p_vec, &mut ws.dx_next);
}
