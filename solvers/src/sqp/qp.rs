//! The Clarabel side of the box QP subproblems: solver settings and the CSC matrices `P` (dense
//! upper triangle) and `A = [I; −I]`.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder};

use super::SqpSettings;

/// Clarabel's settings for the box QPs: presolve off and structural zeros kept (so the solver can
/// be updated in place) and the SQP's tolerances. Iterative refinement of the KKT solves is on
/// only near a solution (`refine`): far from it the extra accuracy buys nothing and costs about a
/// quarter of each QP; near it, the step must be accurate for the stationarity test to be met.
pub(super) fn clarabel_settings(
    s: &SqpSettings,
    refine: bool,
    time_limit: Option<f64>,
) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .iterative_refinement_enable(refine)
        .time_limit(time_limit.unwrap_or(f64::INFINITY))
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(s.qp_max_iter)
        .tol_gap_abs(s.qp_tol)
        .tol_gap_rel(s.qp_tol)
        .tol_feas(s.qp_tol)
        .build()
        .expect("static Clarabel settings are valid")
}

/// Packs the upper triangle of the row-major symmetric `m` column by column (CSC order).
pub(crate) fn pack_upper(n: usize, m: &[f64], out: &mut [f64]) {
    let mut k = 0;
    for j in 0..n {
        for i in 0..=j {
            out[k] = m[i * n + j];
            k += 1;
        }
    }
}

pub(crate) fn dense_upper_csc(n: usize, values: Vec<f64>) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::with_capacity(values.len());
    colptr.push(0);
    for j in 0..n {
        rowval.extend(0..=j);
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, values)
}

pub(crate) fn box_rows(n: usize) -> CscMatrix<f64> {
    // column j holds +1 at row j and −1 at row n + j
    let colptr = (0..=n).map(|j| 2 * j).collect();
    let rowval = (0..n).flat_map(|j| [j, n + j]).collect();
    let nzval = (0..n).flat_map(|_| [1.0, -1.0]).collect();
    CscMatrix::new(2 * n, n, colptr, rowval, nzval)
}

#[cfg(test)]
mod tests {
    /// A = [I; −I] by hand for n = 2: column j holds +1 at row j and −1 at row n + j.
    #[test]
    fn box_rows_by_hand() {
        let a = super::box_rows(2);
        assert_eq!((a.m, a.n), (4, 2));
        assert_eq!(a.colptr, vec![0, 2, 4]);
        assert_eq!(a.rowval, vec![0, 2, 1, 3]);
        assert_eq!(a.nzval, vec![1.0, -1.0, 1.0, -1.0]);
    }
}
