//! Dense Cholesky kernels on caller-owned, row-major buffers.
//!
//! nalgebra's `Cholesky::new` takes its matrix by value and drops it when the matrix is not
//! positive definite; the SQP tries factorisations that are expected to fail (inertia
//! correction, reduced Newton steps) on every iteration, so it factors in place instead, in
//! buffers sized once per dimension: no allocation per solve.

/// Factors the leading `m × m` block of the row-major `a` (row stride `m`) in place into its lower
/// Cholesky factor `L` (`a = L Lᵀ`; the strict upper triangle is left untouched). Returns `false`
/// when the block is not (numerically) positive definite or not finite.
pub(super) fn cholesky(m: usize, a: &mut [f64]) -> bool {
    cholesky_above(m, a, 0.0)
}

/// [`cholesky`] with every pivot required above `floor` (`false` otherwise).
pub(super) fn cholesky_above(m: usize, a: &mut [f64], floor: f64) -> bool {
    for j in 0..m {
        let mut d = a[j * m + j];
        for k in 0..j {
            d -= a[j * m + k] * a[j * m + k];
        }
        if !(d > floor && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        a[j * m + j] = d;
        for i in j + 1..m {
            let mut s = a[i * m + j];
            for k in 0..j {
                s -= a[i * m + k] * a[j * m + k];
            }
            a[i * m + j] = s / d;
        }
    }
    true
}

/// Solves `L Lᵀ y = b` in place for the factor written by [`cholesky`].
pub(super) fn cholesky_solve(m: usize, l: &[f64], b: &mut [f64]) {
    for i in 0..m {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * m + k] * b[k];
        }
        b[i] = s / l[i * m + i];
    }
    for i in (0..m).rev() {
        let mut s = b[i];
        for k in i + 1..m {
            s -= l[k * m + i] * b[k];
        }
        b[i] = s / l[i * m + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factor_and_solve_match_a_hand_computation() {
        // A = [[4, 2], [2, 3]] = L Lᵀ with L = [[2, 0], [1, √2]]; A [1, 2]ᵀ = [8, 8]ᵀ
        let mut a = [4.0, 2.0, 2.0, 3.0];
        assert!(cholesky(2, &mut a));
        assert!((a[0] - 2.0).abs() < 1e-15);
        assert!((a[2] - 1.0).abs() < 1e-15);
        assert!((a[3] - 2f64.sqrt()).abs() < 1e-15);
        let mut b = [8.0, 8.0];
        cholesky_solve(2, &a, &mut b);
        assert!((b[0] - 1.0).abs() < 1e-14 && (b[1] - 2.0).abs() < 1e-14);
    }

    /// A 4 × 4 case by hand: A = L Lᵀ for an integer lower-triangular L; the factor must be L
    /// and the solve of A x = A x* must give x* (every row and column index takes part).
    #[test]
    fn a_four_by_four_factor_and_solve_match_their_construction() {
        let l = [
            [2.0, 0.0, 0.0, 0.0],
            [1.0, 3.0, 0.0, 0.0],
            [-1.0, 2.0, 1.0, 0.0],
            [0.0, 1.0, -2.0, 2.0],
        ];
        let mut a = [0.0; 16];
        for i in 0..4 {
            for j in 0..4 {
                a[i * 4 + j] = (0..4).map(|k| l[i][k] * l[j][k]).sum();
            }
        }
        let x_star = [1.0, -2.0, 3.0, 0.5];
        let mut b: Vec<f64> = (0..4)
            .map(|i| (0..4).map(|j| a[i * 4 + j] * x_star[j]).sum())
            .collect();
        let mut f = a;
        assert!(cholesky(4, &mut f));
        for i in 0..4 {
            for j in 0..=i {
                assert!(
                    (f[i * 4 + j] - l[i][j]).abs() < 1e-12,
                    "L[{i}][{j}] = {}",
                    f[i * 4 + j]
                );
            }
        }
        cholesky_solve(4, &f, &mut b);
        for i in 0..4 {
            assert!((b[i] - x_star[i]).abs() < 1e-12, "x = {b:?}");
        }
    }

    #[test]
    fn indefinite_and_non_finite_blocks_are_refused() {
        let mut a = [1.0, 2.0, 2.0, 1.0]; // eigenvalues 3 and −1
        assert!(!cholesky(2, &mut a));
        let mut a = [f64::NAN];
        assert!(!cholesky(1, &mut a));
        let mut a = [0.0];
        assert!(!cholesky(1, &mut a));
    }
}
