//! The Hessian model: regularisation of the exact Hessian and the damped BFGS update.

use super::dense::cholesky;

/// Buffers of [`regularise`], sized once per dimension.
pub(super) struct Regularisation {
    block: Vec<f64>,
    test: Vec<f64>,
    active: Vec<usize>,
    /// The last nonzero shift of this solve (IPOPT's δ_w^last); 0 before the first.
    pub(super) last_shift: f64,
}

impl Regularisation {
    pub(super) fn new(n: usize) -> Self {
        Regularisation {
            block: vec![0.0; n * n],
            test: vec![0.0; n * n],
            active: Vec::with_capacity(n),
            last_shift: 0.0,
        }
    }
}

/// Whether variable `i` is held at a bound by the gradient (at the bound, gradient pointing out).
pub(super) fn held_at_bound(x: f64, g: f64, lo: f64, hi: f64) -> Option<bool> {
    let eps = 1e-9 * (hi - lo).max(1.0);
    if x <= lo + eps && g > 0.0 {
        Some(false)
    } else if x >= hi - eps && g < 0.0 {
        Some(true)
    } else {
        None
    }
}

/// Builds a positive-definite model of the symmetric row-major Hessian `h` at `x` into `out`.
///
/// Variables held at a bound by the gradient (the active set) get a diagonal row of their own,
/// `max(|hᵢᵢ|, δ)`; the block of the other (free) variables is shifted by a multiple σ of the
/// identity until its smallest eigenvalue is at least δ, δ being `rel_floor` times the block's
/// Frobenius norm (at least 1). σ follows IPOPT's inertia correction (Wächter & Biegler 2006,
/// Algorithm IC): no shift when `H − δI` has a Cholesky factor; otherwise trial shifts from a
/// third of the last one (or 1e-4 of the norm at first), grown ×8 (×100 at first) until the
/// factorisation succeeds, capped at twice the norm, which always suffices, then narrowed by
/// four geometric bisections toward the least shift that factors. Replacing λ by
/// max(|λ|, δ) instead ended in worse local optima more often, see mpcrl's
/// `examples/local_optima.rs`. Regularising the whole matrix instead would let curvature along
/// active directions distort the Newton step of the free ones. `free` is scratch of capacity n.
/// Returns `false` on a non-finite Hessian. Allocates nothing.
#[allow(clippy::too_many_arguments)]
pub(super) fn regularise(
    n: usize,
    h: &[f64],
    x: &[f64],
    g: &[f64],
    (lo, hi): (&[f64], &[f64]),
    rel_floor: f64,
    free: &mut Vec<usize>,
    reg: &mut Regularisation,
    out: &mut [f64],
) -> bool {
    if h.iter().any(|v| !v.is_finite()) {
        return false;
    }
    free.clear();
    reg.active.clear();
    out.iter_mut().for_each(|v| *v = 0.0);
    for i in 0..n {
        match held_at_bound(x[i], g[i], lo[i], hi[i]) {
            Some(_) => reg.active.push(i),
            None => free.push(i),
        }
    }
    let nf = free.len();
    let mut scale = 1.0_f64;
    if nf > 0 {
        let block = &mut reg.block[..nf * nf];
        for a in 0..nf {
            for b in 0..nf {
                let (i, j) = (free[a], free[b]);
                block[a * nf + b] = 0.5 * (h[i * n + j] + h[j * n + i]);
            }
        }
        // δ relative to the Frobenius norm (an upper bound on max |λ|, at least 1)
        scale = block.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
        let floor = rel_floor * scale;
        let Some(shift) = free_shift(reg, nf, scale, floor) else {
            return false;
        };
        let block = &reg.block[..nf * nf];
        for a in 0..nf {
            for b in 0..=a {
                let (i, j) = (free[a], free[b]);
                let v = block[a * nf + b] + if a == b { shift } else { 0.0 };
                out[i * n + j] = v;
                out[j * n + i] = v;
            }
        }
    }
    let floor = rel_floor * scale;
    for &i in &reg.active {
        out[i * n + i] = h[i * n + i].abs().max(floor);
    }
    true
}

/// The shift σ of the free block (in `reg.block`, `nf` × `nf`, Frobenius norm `scale`) that
/// lifts its smallest eigenvalue to at least `floor` by IPOPT's inertia correction (see
/// [`regularise`]), kept in `reg.last_shift` when nonzero; `None` when even the cap fails.
fn free_shift(reg: &mut Regularisation, nf: usize, scale: f64, floor: f64) -> Option<f64> {
    let block = &reg.block[..nf * nf];
    let test = &mut reg.test[..nf * nf];
    // H + (σ − δ)I positive definite ⇔ λ_min(H + σI) > δ
    let mut factors = |sigma: f64| {
        test.copy_from_slice(block);
        for a in 0..nf {
            test[a * nf + a] += sigma - floor;
        }
        cholesky(nf, test)
    };
    if factors(0.0) {
        return Some(0.0);
    }
    let cap = 2.0 * scale + floor;
    let (mut sigma, grow) = if reg.last_shift > 0.0 {
        ((reg.last_shift / 3.0).max(floor), 8.0)
    } else {
        ((1e-4 * scale).max(floor), 100.0)
    };
    let mut below = None;
    loop {
        if sigma >= cap {
            sigma = cap;
            if !factors(sigma) {
                return None;
            }
            break;
        }
        if factors(sigma) {
            break;
        }
        below = Some(sigma);
        sigma *= grow;
    }
    // a growth step overshoots by up to its factor: four geometric bisections between
    // the last failed and the first successful shift bring that to its 16-th root
    if let Some(mut lo_s) = below {
        for _ in 0..4 {
            let mid = (lo_s * sigma).sqrt();
            if factors(mid) {
                sigma = mid;
            } else {
                lo_s = mid;
            }
        }
    }
    reg.last_shift = sigma;
    Some(sigma)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// An indefinite free block gets a shift that makes it positive definite with λ_min ≥ δ,
    /// and within the bisected growth factor (100^(1/16) < 1.34) of the least such shift; the active variable
    /// keeps its own diagonal.
    #[test]
    fn indefinite_block_is_shifted_within_the_growth_factor() {
        // h = [[1, 2, 0], [2, 1, 0], [0, 0, −5]]: free block eigenvalues 3 and −1; variable 2 is
        // at its lower bound with a positive gradient (active)
        let h = [1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, -5.0];
        let x = [0.0, 0.0, -1.0];
        let g = [0.1, -0.1, 1.0];
        let (lo, hi) = ([-1.0; 3], [1.0; 3]);
        let mut free = Vec::with_capacity(3);
        let mut reg = Regularisation::new(3);
        let mut out = [0.0; 9];
        let floor_rel = 1e-8;
        assert!(regularise(
            3,
            &h,
            &x,
            &g,
            (&lo, &hi),
            floor_rel,
            &mut free,
            &mut reg,
            &mut out
        ));
        assert_eq!(free, vec![0, 1]);
        let shift = out[0] - 1.0;
        // least shift: 1 + δ, with δ = 1e-8·‖[[1,2],[2,1]]‖_F = 1e-8·√10
        let least = 1.0 + floor_rel * 10f64.sqrt();
        assert!(shift >= least && shift <= 1.34 * least, "shift {shift}");
        assert_eq!(out[1], 2.0);
        assert_eq!(out[4], 1.0 + shift);
        assert_eq!(out[8], 5.0);
        assert_eq!(out[2], 0.0);
    }

    /// `held_at_bound` by hand: the tolerance is 1e-9 of the box width (at least 1e-9), the
    /// gradient must point out of the box, a zero gradient holds nothing.
    #[test]
    fn held_at_bound_by_hand() {
        // width 1000: ε = 1e-6, a point 5e-7 inside a bound is at it, 2e-6 inside is not
        let (lo, hi) = (2.0, 1002.0);
        assert_eq!(held_at_bound(lo + 5e-7, 1.0, lo, hi), Some(false));
        assert_eq!(held_at_bound(lo + 2e-6, 1.0, lo, hi), None);
        assert_eq!(held_at_bound(lo, 0.0, lo, hi), None);
        assert_eq!(held_at_bound(lo, -1.0, lo, hi), None);
        assert_eq!(held_at_bound(hi - 5e-7, -1.0, lo, hi), Some(true));
        assert_eq!(held_at_bound(hi - 2e-6, -1.0, lo, hi), None);
        assert_eq!(held_at_bound(hi, 0.0, lo, hi), None);
        assert_eq!(held_at_bound(hi, 1.0, lo, hi), None);
        // a symmetric box of width 1000 (hi + lo = 0, hi / lo = −1): still ε = 1e-6
        assert_eq!(
            held_at_bound(-500.0 + 5e-7, 1.0, -500.0, 500.0),
            Some(false)
        );
        assert_eq!(held_at_bound(500.0 - 5e-7, -1.0, -500.0, 500.0), Some(true));
        // a narrow box: ε = 1e-9
        assert_eq!(held_at_bound(5e-10, 1.0, 0.0, 0.5), Some(false));
        assert_eq!(held_at_bound(2e-9, 1.0, 0.0, 0.5), None);
    }

    /// The inertia correction's shifts by hand for h = diag(−1, 2) (‖h‖_F = √5, δ ≈ 0): the
    /// first solve tries √5·1e-4, ·100, ·100 (the last factors), then bisects four times between
    /// √5·1e-2 and √5, ending at √5·10^(−1/4); the next solve starts from a third of that, grows
    /// ×8 once and bisects to (σ₁/3)·8^(7/16).
    #[test]
    fn inertia_correction_shifts_by_hand() {
        let h = [-1.0, 0.0, 0.0, 2.0];
        let (x, g) = ([0.0; 2], [0.5; 2]);
        let (lo, hi) = ([-1.0; 2], [1.0; 2]);
        let mut free = Vec::with_capacity(2);
        let mut reg = Regularisation::new(2);
        let mut out = [0.0; 4];
        let mut shift = |reg: &mut Regularisation| {
            assert!(regularise(
                2,
                &h,
                &x,
                &g,
                (&lo, &hi),
                1e-12,
                &mut free,
                reg,
                &mut out
            ));
            assert_eq!(out[1], 0.0);
            assert!((out[3] - out[0] - 3.0).abs() < 1e-12);
            out[0] + 1.0
        };
        let s1 = shift(&mut reg);
        let want1 = 5f64.sqrt() * 10f64.powf(-0.25);
        assert!((s1 - want1).abs() < 1e-9 * want1, "{s1} vs {want1}");
        assert!((reg.last_shift - s1).abs() < 1e-15);
        let s2 = shift(&mut reg);
        let want2 = want1 / 3.0 * 8f64.powf(7.0 / 16.0);
        assert!((s2 - want2).abs() < 1e-9 * want2, "{s2} vs {want2}");
        // a definite h needs no shift; the active variable keeps max(|hᵢᵢ|, δ)
        let mut reg = Regularisation::new(2);
        let h = [3.0, 0.0, 0.0, -2.0];
        let g = [0.5, -0.5];
        let x = [0.0, 1.0]; // variable 1 at its upper bound, gradient pointing out
        assert!(regularise(
            2,
            &h,
            &x,
            &g,
            (&lo, &hi),
            0.1,
            &mut free,
            &mut reg,
            &mut out
        ));
        assert_eq!(out, [3.0, 0.0, 0.0, 2.0]);
        assert_eq!(reg.last_shift, 0.0);
        // δ matters when it exceeds |hᵢᵢ|: floor 0.1·‖[3]‖_F = 0.3 on an active |h| of 0.2
        let h = [3.0, 0.0, 0.0, 0.2];
        assert!(regularise(
            2,
            &h,
            &x,
            &g,
            (&lo, &hi),
            0.1,
            &mut free,
            &mut reg,
            &mut out
        ));
        assert!((out[3] - 0.3).abs() < 1e-15, "{out:?}");
    }

    /// Powell's damped BFGS by hand from B = I, s = e₁: sᵀy = 0.1 < 0.2·sᵀBs damps y to
    /// θy + (1 − θ)Bs with θ = 0.8/0.9, so that sᵀr = 0.2 and B₁₁ becomes 0.2; sᵀy = 2 is taken
    /// as is (B₁₁ = 2); a zero B (sᵀBs = 0) and a NaN y leave B unchanged.
    #[test]
    fn damped_bfgs_by_hand() {
        let s = [1.0, 0.0];
        let mut bs = [0.0; 2];
        let mut b = [1.0, 0.0, 0.0, 1.0];
        let mut y = [0.1, 0.0];
        damped_bfgs(2, &mut b, &s, &mut y, &mut bs);
        assert!((y[0] - 0.2).abs() < 1e-15, "{y:?}");
        assert!(
            (b[0] - 0.2).abs() < 1e-15 && b[1] == 0.0 && b[2] == 0.0 && b[3] == 1.0,
            "{b:?}"
        );
        let mut b = [1.0, 0.0, 0.0, 1.0];
        let mut y = [2.0, 0.5];
        damped_bfgs(2, &mut b, &s, &mut y, &mut bs);
        // B − e₁e₁ᵀ + y yᵀ/2
        let want = [2.0, 0.5, 0.5, 1.125];
        assert!(
            b.iter().zip(want).all(|(a, w)| (a - w).abs() < 1e-15),
            "{b:?}"
        );
        let mut b = [0.0; 4];
        let mut y = [1.0, 0.0];
        damped_bfgs(2, &mut b, &s, &mut y, &mut bs);
        assert_eq!(b, [0.0; 4]);
        let mut b = [1.0, 0.0, 0.0, 1.0];
        let mut y = [f64::NAN, 0.0];
        damped_bfgs(2, &mut b, &s, &mut y, &mut bs);
        assert_eq!(b, [1.0, 0.0, 0.0, 1.0]);
    }

    /// The shift's cap (2‖h‖_F + δ) by hand for h = [−1] with δ = 1e-3: trials 1e-3, 0.1 fail,
    /// 10 passes the cap, so the cap 2.001 is taken (it factors), then four bisections from 0.1
    /// end at 0.1^(3/16)·2.001^(13/16). A floor δ above the small eigenvalue forces a shift
    /// where h itself is definite (here the first trial, δ itself).
    #[test]
    fn shift_cap_and_floor_by_hand() {
        let (x, g) = ([0.0], [0.5]);
        let (lo, hi) = ([-1.0], [1.0]);
        let mut free = Vec::with_capacity(1);
        let mut reg = Regularisation::new(1);
        let mut out = [0.0];
        assert!(regularise(
            1,
            &[-1.0],
            &x,
            &g,
            (&lo, &hi),
            1e-3,
            &mut free,
            &mut reg,
            &mut out
        ));
        let want = 0.1f64.powf(3.0 / 16.0) * 2.001f64.powf(13.0 / 16.0);
        assert!(
            ((out[0] + 1.0) - want).abs() < 1e-9,
            "{} vs {want}",
            out[0] + 1.0
        );
        // h = diag(0.2, 5), δ = 0.1·‖h‖_F ≈ 0.5: λ_min(h + σI) ≥ δ needs a shift
        let h = [0.2, 0.0, 0.0, 5.0];
        let (x, g) = ([0.0; 2], [0.5; 2]);
        let (lo, hi) = ([-1.0; 2], [1.0; 2]);
        let mut reg = Regularisation::new(2);
        let mut out = [0.0; 4];
        assert!(regularise(
            2,
            &h,
            &x,
            &g,
            (&lo, &hi),
            0.1,
            &mut free,
            &mut reg,
            &mut out
        ));
        // the first trial shift is δ itself (above 1e-4‖h‖_F), and it factors: σ = δ
        let delta = 0.1 * (0.04f64 + 25.0).sqrt();
        assert!((out[0] - (0.2 + delta)).abs() < 1e-12, "{out:?}");
        assert!((out[3] - (5.0 + delta)).abs() < 1e-12, "{out:?}");
    }
}
