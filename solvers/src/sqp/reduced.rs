//! The box QP's step on the free variables of a guessed active set, accepted only when it
//! satisfies the QP's optimality conditions.
//!
//! With the active set `A` (each variable free, or held at its lower or upper bound) fixed, the
//! QP `min ½dᵀBd + gᵀd, l ≤ d ≤ u` (here `l = lower − x`, `u = upper − x`) reduces to the linear
//! system `B_FF d_F = −g_F − B_FA d_A` with `d_A` on its bounds. Its solution is the QP's unique
//! optimum (B positive definite) exactly when it is primal feasible, `l_F ≤ d_F ≤ u_F`, and the
//! multipliers `μ = (Bd + g)_A` have the signs of the bounds they hold (≥ 0 at a lower, ≤ 0 at an
//! upper bound): the KKT conditions of a convex QP are sufficient. Between SQP iterations and
//! between control steps the active set seldom changes, so a guess (the previous QP's set) is
//! usually right and the step costs one Cholesky factorisation of at most n × n. When the check
//! fails, Clarabel solves the QP and decides the set.

use super::dense::{cholesky, cholesky_solve};

/// Where a variable of the QP sits in an active-set guess.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Side {
    /// Between its bounds.
    Free,
    /// On its lower bound.
    Lower,
    /// On its upper bound.
    Upper,
}

/// Buffers of [`try_step`], sized once per dimension.
pub(super) struct ReducedWorkspace {
    free: Vec<usize>,
    mat: Vec<f64>,
    rhs: Vec<f64>,
    /// Multipliers `(Bd + g)ᵢ` of the held variables of the last step (0 on free ones).
    mu: Vec<f64>,
    /// Whether the last reduced system could be factored and solved.
    solved: bool,
}

impl ReducedWorkspace {
    pub(super) fn new(n: usize) -> Self {
        ReducedWorkspace {
            free: Vec::with_capacity(n),
            mat: vec![0.0; n * n],
            rhs: vec![0.0; n],
            mu: vec![0.0; n],
            solved: false,
        }
    }
}

/// Relative tolerance of the KKT check (primal bounds and multiplier signs), against round-off
/// of the factorisation.
const KKT_TOL: f64 = 1e-10;

/// Solves the box QP by primal–dual active-set updates (Hintermüller, Ito & Kunisch 2002) from
/// the guess `guess`: at most `tries` guesses, each checked by [`try_step`]; after a failed check
/// the free variables that left their box move onto the bound they crossed and the held ones
/// whose multiplier has the wrong sign are freed. Returns `true` with the optimum in `d` and its
/// active set in `guess`, or `false` (the caller asks Clarabel) when no guess passed.
pub(super) fn active_set_qp(
    b: &[f64],
    g: &[f64],
    bounds: (&[f64], &[f64]),
    guess: &mut [Side],
    tries: u32,
    ws: &mut ReducedWorkspace,
    d: &mut [f64],
) -> bool {
    let (dl, du) = bounds;
    for t in 0..tries {
        if try_step(b, g, bounds, guess, ws, d) {
            return true;
        }
        if t + 1 == tries || !ws.solved {
            return false;
        }
        if !update_guess(guess, d, (dl, du), &ws.mu) {
            return false;
        }
    }
    false
}

/// The primal–dual update of the guess after a failed check of the step `d` (multipliers `mu`
/// of the held variables): free variables that left their box move onto the bound they
/// crossed, held ones whose multiplier has the wrong sign are freed. Whether anything changed.
pub(super) fn update_guess(
    guess: &mut [Side],
    d: &[f64],
    (dl, du): (&[f64], &[f64]),
    mu: &[f64],
) -> bool {
    let mut changed = false;
    for i in 0..guess.len() {
        let next = match guess[i] {
            Side::Free if d[i] < dl[i] => Side::Lower,
            Side::Free if d[i] > du[i] => Side::Upper,
            Side::Lower if mu[i] < 0.0 => Side::Free,
            Side::Upper if mu[i] > 0.0 => Side::Free,
            side => side,
        };
        changed |= next != guess[i];
        guess[i] = next;
    }
    changed
}

/// Tries the QP step for the active-set guess `guess`, writing it into `d`. `b` is the row-major
/// positive-definite model, `g` the gradient, `(dl, du)` the step's bounds. Returns `true` when
/// the step satisfies the QP's KKT conditions (within round-off), i.e. is the QP's optimum.
/// On a failed check, `d` holds the unclamped step and `ws` its multipliers when the reduced
/// system could be solved.
pub(super) fn try_step(
    b: &[f64],
    g: &[f64],
    (dl, du): (&[f64], &[f64]),
    guess: &[Side],
    ws: &mut ReducedWorkspace,
    d: &mut [f64],
) -> bool {
    let n = g.len();
    ws.free.clear();
    for i in 0..n {
        d[i] = match guess[i] {
            Side::Free => {
                ws.free.push(i);
                0.0
            }
            Side::Lower => dl[i],
            Side::Upper => du[i],
        };
    }
    let m = ws.free.len();
    let mat = &mut ws.mat[..m * m];
    for (a, &i) in ws.free.iter().enumerate() {
        for (c, &j) in ws.free.iter().enumerate() {
            mat[a * m + c] = b[i * n + j];
        }
        // −g_F − B_FA d_A (d is zero on the free variables here)
        let coupling: f64 = (0..n).map(|j| b[i * n + j] * d[j]).sum();
        ws.rhs[a] = -g[i] - coupling;
    }
    ws.solved = false;
    if !cholesky(m, mat) {
        return false;
    }
    cholesky_solve(m, mat, &mut ws.rhs[..m]);
    for (a, &i) in ws.free.iter().enumerate() {
        d[i] = ws.rhs[a];
    }
    if d.iter().any(|v| !v.is_finite()) {
        return false;
    }
    ws.solved = true;
    let gscale = 1.0 + g.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let mut ok = true;
    for i in 0..n {
        ws.mu[i] = 0.0;
        let width = (du[i] - dl[i]).max(1.0);
        match guess[i] {
            Side::Free => {
                let slack = KKT_TOL * width;
                ok &= d[i] >= dl[i] - slack && d[i] <= du[i] + slack;
            }
            side => {
                let mu: f64 = g[i] + (0..n).map(|j| b[i * n + j] * d[j]).sum::<f64>();
                ws.mu[i] = mu;
                ok &= match side {
                    Side::Lower => mu >= -KKT_TOL * gscale,
                    _ => mu <= KKT_TOL * gscale,
                };
            }
        }
    }
    if ok {
        for i in 0..n {
            d[i] = d[i].clamp(dl[i], du[i]);
        }
    }
    ok
}

#[cfg(test)]
mod tests {
    use super::*;

    // B = [[2, 0], [0, 2]], g = [−4, 2], box −1 ≤ d ≤ 1: the unconstrained step (2, −1) leaves
    // the box; the optimum by hand is d = (1, −1) with d₀ on its upper bound (μ₀ = 2 − 4 < 0)
    // and d₁ on its lower bound (μ₁ = −2 + 2 = 0).
    const B: [f64; 4] = [2.0, 0.0, 0.0, 2.0];
    const G: [f64; 2] = [-4.0, 2.0];
    const DL: [f64; 2] = [-1.0, -1.0];
    const DU: [f64; 2] = [1.0, 1.0];

    // one variable, B = 2, g = −4, −1 ≤ d ≤ 1: the free step d = 2 leaves its box, so the guess
    // must change (free → upper) and report the change; the second guess is the optimum d = 1
    #[test]
    fn a_free_step_that_leaves_its_box_changes_the_guess_and_the_next_guess_solves() {
        let (b, g, dl, du) = ([2.0], [-4.0], [-1.0], [1.0]);
        let mut ws = ReducedWorkspace::new(1);
        let mut d = [0.0];
        let mut guess = [Side::Free];
        assert!(!try_step(&b, &g, (&dl, &du), &guess, &mut ws, &mut d));
        assert!((d[0] - 2.0).abs() < 1e-12, "{d:?}");
        assert!(
            update_guess(&mut guess, &d, (&dl, &du), &ws.mu),
            "the change is reported"
        );
        assert_eq!(guess, [Side::Upper]);
        // nothing left to change: no change is reported
        assert!(!update_guess(&mut guess, &[1.0], (&dl, &du), &[-2.0]));
        let mut guess = [Side::Free];
        assert!(active_set_qp(
            &b,
            &g,
            (&dl, &du),
            &mut guess,
            3,
            &mut ws,
            &mut d
        ));
        assert_eq!((d, guess), ([1.0], [Side::Upper]));
    }

    #[test]
    fn the_right_guess_gives_the_hand_computed_optimum() {
        let mut ws = ReducedWorkspace::new(2);
        let mut d = [0.0; 2];
        assert!(try_step(
            &B,
            &G,
            (&DL, &DU),
            &[Side::Upper, Side::Free],
            &mut ws,
            &mut d
        ));
        assert!(
            (d[0] - 1.0).abs() < 1e-14 && (d[1] + 1.0).abs() < 1e-14,
            "{d:?}"
        );
    }

    #[test]
    fn wrong_guesses_are_refused() {
        let mut ws = ReducedWorkspace::new(2);
        let mut d = [0.0; 2];
        // all free: the Newton step violates the upper bound of d₀
        assert!(!try_step(
            &B,
            &G,
            (&DL, &DU),
            &[Side::Free, Side::Free],
            &mut ws,
            &mut d
        ));
        // d₀ on its lower bound: its multiplier −2 − 4 = −6 has the wrong sign
        assert!(!try_step(
            &B,
            &G,
            (&DL, &DU),
            &[Side::Lower, Side::Free],
            &mut ws,
            &mut d
        ));
    }

    /// Held variables couple into the free ones through B: B = [[4, 1, 0], [1, 3, 1], [0, 1, 2]],
    /// g = (−1, −20, 1), box [−1, 1]³, d₁ on its upper bound. By hand: 4d₀ = 1 − 1·1 = 0,
    /// 2d₂ = −1 − 1·1 = −2, so d = (0, 1, −1), and μ₁ = −20 + 0 + 3 − 1 = −18 ≤ 0.
    #[test]
    fn coupling_through_held_bounds_matches_a_hand_computation() {
        let b = [4.0, 1.0, 0.0, 1.0, 3.0, 1.0, 0.0, 1.0, 2.0];
        let g = [-1.0, -20.0, 1.0];
        let (dl, du) = ([-1.0; 3], [1.0; 3]);
        let mut ws = ReducedWorkspace::new(3);
        let mut d = [0.0; 3];
        let guess = [Side::Free, Side::Upper, Side::Free];
        assert!(try_step(&b, &g, (&dl, &du), &guess, &mut ws, &mut d));
        for (x, e) in d.iter().zip([0.0, 1.0, -1.0]) {
            assert!((x - e).abs() < 1e-14, "{d:?}");
        }
        assert!((ws.mu[1] + 18.0).abs() < 1e-12, "{:?}", ws.mu);
    }

    /// The KKT check's tolerances by hand, on one variable with B = 1 and the box [−2, 2] (width
    /// 4): a free step may pass its bound by 1e-10·4 = 4e-10 (2e-10 passes, 6e-10 does not), a
    /// held bound's multiplier may have the wrong sign by 1e-10·(1 + |g|) (3e-10 at |g| ≈ 2:
    /// 2.5e-10 passes, 3.5e-10 does not), on either side.
    #[test]
    fn the_kkt_tolerances_are_relative_as_documented() {
        let b = [1.0];
        let (dl, du) = ([-2.0], [2.0]);
        let mut ws = ReducedWorkspace::new(1);
        let mut d = [0.0];
        for (side, sign) in [(Side::Free, 1.0), (Side::Free, -1.0)] {
            // free: d = −g
            let ok = |e: f64, ws: &mut ReducedWorkspace, d: &mut [f64; 1]| {
                try_step(&b, &[-sign * (2.0 + e)], (&dl, &du), &[side], ws, d)
            };
            assert!(ok(2e-10, &mut ws, &mut d), "{sign}");
            assert_eq!(d[0], 2.0 * sign, "clamped onto the bound");
            assert!(!ok(6e-10, &mut ws, &mut d), "{sign}");
        }
        // held at the lower bound: μ = g + d = g − 2; at the upper: μ = g + 2
        for (side, g0, wrong) in [(Side::Lower, 2.0, -1.0), (Side::Upper, -2.0, 1.0)] {
            assert!(try_step(
                &b,
                &[g0 + wrong * 2.5e-10],
                (&dl, &du),
                &[side],
                &mut ws,
                &mut d
            ));
            assert!(!try_step(
                &b,
                &[g0 + wrong * 3.5e-10],
                (&dl, &du),
                &[side],
                &mut ws,
                &mut d
            ));
        }
    }

    /// Each rule of the active-set update, alone: with B = I and the box [−1, 1]², one update
    /// from the guess must reach the optimum (two tries), while the variable that is already
    /// right keeps its place (an update that moved it would need more tries).
    #[test]
    fn each_active_set_update_rule_takes_one_try() {
        let b = [1.0, 0.0, 0.0, 1.0];
        let (dl, du) = ([-1.0; 2], [1.0; 2]);
        let mut ws = ReducedWorkspace::new(2);
        let mut d = [0.0; 2];
        // (g, start guess, optimum, its set)
        let cases = [
            // a free variable below its lower bound moves onto it; d₁ = −0.5 stays free
            (
                [3.0, 0.5],
                [Side::Free, Side::Free],
                [-1.0, -0.5],
                [Side::Lower, Side::Free],
            ),
            // above its upper bound
            (
                [-3.0, 0.5],
                [Side::Free, Side::Free],
                [1.0, -0.5],
                [Side::Upper, Side::Free],
            ),
            // held low with μ = −0.5 − 1 < 0: freed; d₁ held low with μ = 2 − 1 > 0 stays
            (
                [-0.5, 2.0],
                [Side::Lower, Side::Lower],
                [0.5, -1.0],
                [Side::Free, Side::Lower],
            ),
            // held high with μ = 0.5 + 1 > 0: freed; d₁ held high with μ = −2 + 1 < 0 stays
            (
                [0.5, -2.0],
                [Side::Upper, Side::Upper],
                [-0.5, 1.0],
                [Side::Free, Side::Upper],
            ),
        ];
        for (g, start, opt, set) in cases {
            let mut guess = start;
            assert!(
                !try_step(&b, &g, (&dl, &du), &guess, &mut ws, &mut d),
                "{g:?}"
            );
            // one try only: failed, and the caller's guess is left as it was
            assert!(!active_set_qp(
                &b,
                &g,
                (&dl, &du),
                &mut guess,
                1,
                &mut ws,
                &mut d
            ));
            assert_eq!(guess, start, "{g:?}");
            assert!(
                active_set_qp(&b, &g, (&dl, &du), &mut guess, 2, &mut ws, &mut d),
                "{g:?}"
            );
            assert_eq!(guess, set, "{g:?}");
            for (x, e) in d.iter().zip(opt) {
                assert!((x - e).abs() < 1e-14, "{g:?}: {d:?}");
            }
        }
    }

    #[test]
    fn active_set_updates_reach_the_optimum_from_a_wrong_guess() {
        let mut ws = ReducedWorkspace::new(2);
        let mut d = [0.0; 2];
        let mut guess = [Side::Lower, Side::Free];
        // one try is not enough from this guess
        assert!(!active_set_qp(
            &B,
            &G,
            (&DL, &DU),
            &mut guess.clone(),
            1,
            &mut ws,
            &mut d
        ));
        assert!(active_set_qp(
            &B,
            &G,
            (&DL, &DU),
            &mut guess,
            4,
            &mut ws,
            &mut d
        ));
        assert!(
            (d[0] - 1.0).abs() < 1e-14 && (d[1] + 1.0).abs() < 1e-14,
            "{d:?}"
        );
        assert_eq!(guess[0], Side::Upper);
    }
}
