//! Every backend on the same analytic problems, status and solution checked.

use mpcrl_solvers::stationarity::stationarity;
use mpcrl_solvers::{
    make_backend, Backend, BackendKind, BackendSettings, HessianMode, LbfgsSettings,
    NelderMeadSettings, Nlp, SolveStatus, SolverError, Sqp, SqpSettings,
};

mod common;
use common::{Counted, Quadratic, Rosenbrock};

/// Non-convex: f = Σ (xᵢ² − 1)² + 0.3 xᵢ − 0.5·x₀x₁ … on [−2, 2]ⁿ, plus a concave coordinate
/// (−x²) on [−1, 2] whose optimum lies on a bound.
struct DoubleWell {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Nlp for DoubleWell {
    fn dim(&self) -> usize {
        self.lo.len()
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, x: &[f64]) -> f64 {
        let n = x.len();
        let mut f = -x[n - 1] * x[n - 1];
        for &xi in &x[..n - 1] {
            f += (xi * xi - 1.0).powi(2) + 0.3 * xi;
        }
        f
    }
    fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        let n = x.len();
        for i in 0..n - 1 {
            g[i] = 4.0 * x[i] * (x[i] * x[i] - 1.0) + 0.3;
        }
        g[n - 1] = -2.0 * x[n - 1];
        self.cost(x)
    }
    fn has_hessian(&self) -> bool {
        true
    }
    fn hessian(&self, x: &[f64], h: &mut [f64]) -> bool {
        let n = x.len();
        h.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n - 1 {
            h[i * n + i] = 12.0 * x[i] * x[i] - 4.0;
        }
        h[n * n - 1] = -2.0;
        true
    }
}

/// The backends that iterate to convergence (sqp-rti's single step has its own tests below).
fn backends() -> Vec<(String, Box<dyn Backend + Send>)> {
    let mut out: Vec<(String, Box<dyn Backend + Send>)> = BackendKind::all()
        .iter()
        .filter(|k| k.iterates_to_convergence())
        .map(|&k| {
            (
                k.name().to_string(),
                make_backend(&BackendSettings::default_for(k)).unwrap(),
            )
        })
        .collect();
    let bfgs = SqpSettings::default().with_hessian(HessianMode::DampedBfgs);
    out.push(("sqp-bfgs".into(), Box::new(Sqp::new(bfgs).unwrap())));
    out.push((
        "sqp-clarabel".into(),
        Box::new(Sqp::new(clarabel_only()).unwrap()),
    ));
    out
}

/// SQP with every QP solved by Clarabel (no active-set steps): the path taken whenever no guess
/// passes.
fn clarabel_only() -> SqpSettings {
    SqpSettings {
        active_set_tries: 0,
        ..SqpSettings::default()
    }
}

fn tolerance(name: &str) -> f64 {
    if name == "nelder-mead" {
        1e-4
    } else {
        1e-6
    }
}

fn within(nlp: &dyn Nlp, x: &[f64]) -> bool {
    x.iter()
        .zip(nlp.lower().iter().zip(nlp.upper()))
        .all(|(v, (l, h))| *l <= *v && v <= h)
}

#[test]
fn convex_quadratic_with_active_bounds() {
    let p = Quadratic {
        a: vec![1.0, 2.0, 0.5, 3.0, 1.0, 10.0],
        c: vec![2.0, -3.0, 0.3, 0.9, -0.2, 5.0],
        lo: vec![-1.0; 6],
        hi: vec![1.0; 6],
    };
    let expected = [1.0, -1.0, 0.3, 0.9, -0.2, 1.0];
    for (name, mut b) in backends() {
        let mut x = vec![0.0; 6];
        let st = b.solve(&p, &[0.0; 6], &mut x).unwrap();
        assert_eq!(st.status, SolveStatus::Converged, "{name}: {st:?}");
        assert!(within(&p, &x), "{name}: {x:?} outside the box");
        for (xi, ei) in x.iter().zip(expected) {
            assert!(
                (xi - ei).abs() < 10.0 * tolerance(&name),
                "{name}: x = {x:?}"
            );
        }
    }
}

#[test]
fn rosenbrock_in_a_box() {
    let p = Rosenbrock {
        lo: [-1.5, -0.5],
        hi: [0.8, 2.0],
    };
    for (name, mut b) in backends() {
        let mut x = [0.0; 2];
        let st = b.solve(&p, &[-1.2, 1.0], &mut x).unwrap();
        assert!(within(&p, &x), "{name}: {x:?} outside the box");
        assert!(
            matches!(st.status, SolveStatus::Converged),
            "{name}: {st:?}"
        );
        assert!(
            (st.objective - 0.04).abs() < tolerance(&name),
            "{name}: f = {}",
            st.objective
        );
        assert!(
            (x[0] - 0.8).abs() < 1e-3 && (x[1] - 0.64).abs() < 1e-2,
            "{name}: x = {x:?}"
        );
    }
}

#[test]
fn non_convex_reaches_a_local_minimum() {
    let n = 4;
    let mut lo = vec![-2.0; n];
    let mut hi = vec![2.0; n];
    lo[n - 1] = -1.0;
    hi[n - 1] = 2.0;
    let p = DoubleWell { lo, hi };
    // the two local minimisers of (x² − 1)² + 0.3x: roots of 4x³ − 4x + 0.3 = 0 near ±1
    let newton = |mut r: f64| {
        for _ in 0..50 {
            r -= (4.0 * r * r * r - 4.0 * r + 0.3) / (12.0 * r * r - 4.0);
        }
        r
    };
    let minima = [newton(1.0), newton(-1.0)];
    let start = [0.5, 0.8, 1.5, 0.1];
    for (name, mut b) in backends() {
        let mut x = vec![0.0; n];
        let st = b.solve(&p, &start, &mut x).unwrap();
        assert!(within(&p, &x), "{name}: {x:?} outside the box");
        assert_eq!(st.status, SolveStatus::Converged, "{name}: {st:?}");
        // the concave coordinate runs to its upper bound; each well coordinate settles in a
        // well (Nelder–Mead may change well, so compare the objective against both minima)
        assert!((x[n - 1] - 2.0).abs() < 1e-6, "{name}: x = {x:?}");
        let mut g = vec![0.0; n];
        p.cost_gradient(&x, &mut g);
        for i in 0..n - 1 {
            assert!(
                g[i].abs() < 100.0 * tolerance(&name),
                "{name}: not stationary, x = {x:?}"
            );
            assert!(
                12.0 * x[i] * x[i] - 4.0 > 0.0,
                "{name}: x[{i}] = {} is not a minimum",
                x[i]
            );
        }
        if name != "nelder-mead" {
            for xi in &x[..n - 1] {
                assert!(
                    minima.iter().any(|m| (xi - m).abs() < 1e-6),
                    "{name}: x = {x:?}, minima {minima:?}"
                );
            }
        }
    }
}

#[test]
fn bad_input_is_an_error_not_a_status() {
    let p = Quadratic {
        a: vec![1.0; 2],
        c: vec![0.0; 2],
        lo: vec![-1.0; 2],
        hi: vec![1.0; 2],
    };
    for (name, mut b) in backends() {
        let mut x = vec![0.0; 2];
        assert!(
            matches!(
                b.solve(&p, &[0.0; 3], &mut x),
                Err(SolverError::Dimension { what: "x0", .. })
            ),
            "{name}"
        );
        assert!(matches!(
            b.solve(&p, &[f64::NAN, 0.0], &mut x),
            Err(SolverError::NonFiniteStart { index: 0 })
        ));
        let bad = Quadratic {
            a: vec![1.0; 2],
            c: vec![0.0; 2],
            lo: vec![1.0, -1.0],
            hi: vec![-1.0, 1.0],
        };
        assert!(matches!(
            b.solve(&bad, &[0.0; 2], &mut x),
            Err(SolverError::Bounds { index: 0, .. })
        ));
    }
}

#[test]
fn settings_are_validated() {
    assert!(SqpSettings::default().with_max_iter(0).is_err());
    assert!(SqpSettings::default().with_tol(-1.0).is_err());
    assert!(SqpSettings::default().with_tol(f64::NAN).is_err());
    assert!(LbfgsSettings::default().with_memory(0).is_err());
    assert!(NelderMeadSettings::default().with_max_evals(0).is_err());
    let bad = SqpSettings {
        armijo: 0.7,
        ..SqpSettings::default()
    };
    assert!(matches!(
        Sqp::new(bad),
        Err(SolverError::Settings {
            field: "armijo",
            ..
        })
    ));
    let bad = NelderMeadSettings {
        initial_step: 2.0,
        ..NelderMeadSettings::default()
    };
    assert!(make_backend(&BackendSettings::of(BackendKind::NELDER_MEAD, &bad).unwrap()).is_err());
    // the Armijo constant lies in the open interval (0, 0.5): both ends refused, inside accepted
    for (armijo, ok) in [(0.0, false), (0.5, false), (1e-12, true), (0.499, true)] {
        let s = SqpSettings {
            armijo,
            ..SqpSettings::default()
        };
        assert_eq!(Sqp::new(s).is_ok(), ok, "armijo {armijo}");
    }
    // the settings read back are the ones given
    let s = SqpSettings::default()
        .with_hessian(HessianMode::DampedBfgs)
        .with_max_iter(7)
        .unwrap();
    assert_eq!(s.hessian, HessianMode::DampedBfgs);
    assert_eq!(Sqp::new(s.clone()).unwrap().settings(), &s);
}

#[test]
fn evaluation_cap_is_reported() {
    let p = Rosenbrock {
        lo: [-1.5, -0.5],
        hi: [0.8, 2.0],
    };
    let s = NelderMeadSettings::default().with_max_evals(20).unwrap();
    let mut b = make_backend(&BackendSettings::of(BackendKind::NELDER_MEAD, &s).unwrap()).unwrap();
    let mut x = [0.0; 2];
    let st = b.solve(&p, &[-1.2, 1.0], &mut x).unwrap();
    assert_eq!(st.status, SolveStatus::EvaluationLimit);
    assert!(st.cost_evals <= 22, "{st:?}");
    assert!(within(&p, &x));
}

#[test]
fn any_evaluation_cap_ends_cleanly() {
    let p = Rosenbrock {
        lo: [-1.5, -0.5],
        hi: [0.8, 2.0],
    };
    for cap in 1..200 {
        let s = NelderMeadSettings::default().with_max_evals(cap).unwrap();
        let mut b =
            make_backend(&BackendSettings::of(BackendKind::NELDER_MEAD, &s).unwrap()).unwrap();
        let mut x = [0.0; 2];
        let st = b.solve(&p, &[-1.2, 1.0], &mut x).unwrap();
        assert!(
            matches!(
                st.status,
                SolveStatus::EvaluationLimit | SolveStatus::Converged
            ),
            "cap {cap}: {st:?}"
        );
        assert!(within(&p, &x) && st.objective.is_finite());
    }
}

#[test]
fn backends_are_send() {
    fn is_send<T: Send>() {}
    is_send::<mpcrl_solvers::Sqp>();
    is_send::<mpcrl_solvers::Lbfgs>();
    is_send::<mpcrl_solvers::NelderMead>();
}

#[test]
fn bounds_handling_is_written_from_the_settings_in_use() {
    use mpcrl_solvers::{BackendKind, BackendSettings, LbfgsSettings, NelderMeadSettings};
    let l = BackendSettings::of(
        BackendKind::LBFGS,
        &LbfgsSettings {
            start_margin: 0.02,
            ..LbfgsSettings::default()
        },
    )
    .unwrap();
    assert!(l.build().is_ok());
    assert!(
        l.bounds_handling().contains("2e-2"),
        "{}",
        l.bounds_handling()
    );
    let n = BackendSettings::of(
        BackendKind::NELDER_MEAD,
        &NelderMeadSettings {
            penalty: 50.0,
            ..NelderMeadSettings::default()
        },
    )
    .unwrap();
    assert!(
        n.bounds_handling().contains("5e1"),
        "{}",
        n.bounds_handling()
    );
    let d = BackendSettings::default_for(BackendKind::NELDER_MEAD);
    assert!(
        d.bounds_handling().contains("1e3"),
        "{}",
        d.bounds_handling()
    );
}

fn rti() -> Box<dyn Backend + Send> {
    make_backend(&BackendSettings::default_for(BackendKind::SQP_RTI)).unwrap()
}

/// One exact-Hessian SQP step on a convex quadratic is its optimum: clamp(c) by hand, reached by
/// the real-time iteration's single step, whose status is its planned end (`iteration-limit`).
#[test]
fn the_real_time_iteration_is_one_exact_step() {
    let p = Quadratic {
        a: vec![1.0, 2.0, 0.5, 3.0, 1.0, 10.0],
        c: vec![2.0, -3.0, 0.3, 0.9, -0.2, 5.0],
        lo: vec![-1.0; 6],
        hi: vec![1.0; 6],
    };
    let expected = [1.0, -1.0, 0.3, 0.9, -0.2, 1.0];
    let mut b = rti();
    let mut x = vec![0.0; 6];
    let st = b.solve(&p, &[0.0; 6], &mut x).unwrap();
    assert_eq!(st.status, SolveStatus::IterationLimit, "{st:?}");
    assert_eq!(st.iterations, 1);
    assert!(within(&p, &x));
    for (xi, ei) in x.iter().zip(expected) {
        assert!((xi - ei).abs() < 1e-12, "x = {x:?}");
    }
    // on Rosenbrock one step decreases the objective and stays in the box, not more
    let r = Rosenbrock {
        lo: [-1.5, -0.5],
        hi: [0.8, 2.0],
    };
    let mut y = [0.0; 2];
    let st = b.solve(&r, &[-1.2, 1.0], &mut y).unwrap();
    assert_eq!(st.iterations, 1);
    assert!(within(&r, &y));
    assert!(st.objective < r.cost(&[-1.2, 1.0]), "{st:?}");
    assert!(
        (st.objective - 0.04).abs() > 1e-3,
        "one step is not the optimum"
    );
    // the initialisation of a sequence converges like the full SQP (optimum 0.04 at (0.8, 0.64))
    b.set_initial(true);
    let st = b.solve(&r, &[-1.2, 1.0], &mut y).unwrap();
    assert_eq!(st.status, SolveStatus::Converged, "{st:?}");
    assert!((st.objective - 0.04).abs() < 1e-6, "{st:?}");
}

/// A backend whose own stopping test passes at a non-stationary point reports its claim,
/// `converged`, and the harness's verification judges it: L-BFGS stopping on any objective change
/// below 10⁶ (after its first iteration), SQP stopping at a stationarity measure of 0.5
/// on Rosenbrock, each verified at a tolerance far below.
#[test]
fn a_loose_stopping_test_is_reported_as_claimed_and_judged_by_verification() {
    use mpcrl_solvers::{verify, Lbfgs};
    let r = Rosenbrock {
        lo: [-1.5, -0.5],
        hi: [0.8, 2.0],
    };
    let loose = LbfgsSettings {
        tol_cost: 1e6,
        ..LbfgsSettings::default()
    };
    let mut b = Lbfgs::new(loose).unwrap();
    let mut x = [0.0; 2];
    let (mut g, mut q) = ([0.0; 2], [0.0; 2]);
    let st = b.solve(&r, &[-1.2, 1.0], &mut x).unwrap();
    assert_eq!(st.status, SolveStatus::Converged, "{st:?}");
    assert!(within(&r, &x));
    let v = verify(&r, &x, st.objective, 1e-9, &mut g, &mut q);
    assert!(v.objective_matches && !v.stationary && !v.verified, "{v:?}");
    let loose = SqpSettings {
        tol: 0.5,
        ..SqpSettings::default()
    };
    let mut b = Sqp::new(loose).unwrap();
    let st = b.solve(&r, &[-1.2, 1.0], &mut x).unwrap();
    assert_eq!(st.status, SolveStatus::Converged, "{st:?}");
    assert!(within(&r, &x));
    let v = verify(&r, &x, st.objective, 1e-9, &mut g, &mut q);
    assert!(!v.stationary && !v.verified, "{v:?}");
}

/// The SQP variants report exactly the evaluations they made (a cost+gradient call counts as
/// both), one QP per iteration, and active-set QPs only when they may use them.
#[test]
fn sqp_counts_are_the_evaluations_made() {
    let quad = Quadratic {
        a: vec![1.0, 2.0, 0.5, 3.0],
        c: vec![0.5, -2.0, 3.0, 0.1],
        lo: vec![-1.0; 4],
        hi: vec![1.0; 4],
    };
    let rosen = Rosenbrock {
        lo: [-1.5, -0.5],
        hi: [0.8, 2.0],
    };
    let exact = SqpSettings::default();
    let bfgs = SqpSettings::default().with_hessian(HessianMode::DampedBfgs);
    let clarabel = clarabel_only();
    for (name, set) in [("exact", exact), ("bfgs", bfgs), ("clarabel", clarabel)] {
        for (problem, nlp) in [("quadratic", &quad as &dyn Nlp), ("rosenbrock", &rosen)] {
            let counted = Counted::new(nlp);
            let exact_hessian = set.hessian == HessianMode::Exact;
            let mut b = Sqp::new(set.clone()).unwrap();
            let n = nlp.dim();
            let mut x = vec![0.0; n];
            let st = b.solve(&counted, &vec![-0.2; n], &mut x).unwrap();
            let what = format!("{name} on {problem}: {st:?}");
            assert!(st.status.is_converged(), "{what}");
            assert_eq!(
                st.cost_evals,
                counted.cost.get() + counted.cost_gradient.get(),
                "{what}"
            );
            assert_eq!(st.gradient_evals, counted.cost_gradient.get(), "{what}");
            assert_eq!(st.hessian_evals, counted.hessian.get(), "{what}");
            assert!(st.iterations >= 1, "{what}");
            // three at the gradient scale's reference points, one at the start and one per
            // accepted step
            assert_eq!(st.gradient_evals, st.iterations + 4, "{what}");
            assert_eq!(
                st.extra.get(mpcrl_solvers::QP_SOLVES),
                st.iterations,
                "{what}"
            );
            if exact_hessian {
                assert_eq!(st.hessian_evals, st.iterations, "{what}");
            } else {
                assert_eq!(st.hessian_evals, 0, "{what}");
            }
            if name == "clarabel" {
                assert_eq!(st.extra.get(mpcrl_solvers::QP_REDUCED), 0, "{what}");
            } else if problem == "quadratic" {
                // a diagonal convex QP: the active-set guess from the iterate passes
                assert!(
                    st.extra.get(mpcrl_solvers::QP_REDUCED) >= 1
                        && st.extra.get(mpcrl_solvers::QP_REDUCED)
                            <= st.extra.get(mpcrl_solvers::QP_SOLVES),
                    "{what}"
                );
            }
        }
    }
}

/// A time limit reached before the first iteration ends the SQP solve at once with `Deadline`
/// and the clamped start; no limit lets it converge.
#[test]
fn sqp_honours_its_time_limit() {
    let nlp = Rosenbrock {
        lo: [-1.5, -0.5],
        hi: [0.8, 2.0],
    };
    for set in [SqpSettings::default(), clarabel_only()] {
        let mut b = Sqp::new(set).unwrap();
        let mut x = [0.0; 2];
        b.set_time_limit(Some(std::time::Duration::ZERO));
        let st = b.solve(&nlp, &[-1.0, 3.0], &mut x).unwrap();
        assert_eq!(st.status, SolveStatus::Deadline, "{st:?}");
        assert_eq!(st.iterations, 0, "{st:?}");
        assert_eq!(x, [-1.0, 2.0], "the start, clamped into the box");
        b.set_time_limit(None);
        let st = b.solve(&nlp, &[-1.0, 3.0], &mut x).unwrap();
        assert!(st.status.is_converged(), "{st:?}");
    }
    let b = SqpSettings::default();
    assert!(
        b.bounds_handling().starts_with("native"),
        "{}",
        b.bounds_handling()
    );
}

/// f = offset + Σ √(1 + xᵢ²), whose Newton step from |x| > 1 overshoots (from 2 to −8): only
/// the line search keeps the SQP descending. With `nan_trials`, every cost away from the start
/// is NaN; with `nan_gradient`, the gradient is.
struct Overshoot {
    lo: Vec<f64>,
    hi: Vec<f64>,
    offset: f64,
    nan_trials: bool,
    nan_gradient: bool,
    start: Vec<f64>,
    seen: std::cell::RefCell<Vec<f64>>,
}

impl Overshoot {
    fn new(n: usize) -> Self {
        Overshoot {
            lo: vec![-10.0; n],
            hi: vec![10.0; n],
            offset: 0.0,
            nan_trials: false,
            nan_gradient: false,
            start: vec![2.0; n],
            seen: Default::default(),
        }
    }
}

impl Nlp for Overshoot {
    fn dim(&self) -> usize {
        self.lo.len()
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, x: &[f64]) -> f64 {
        if self.nan_trials && x != self.start.as_slice() {
            return f64::NAN;
        }
        self.offset + x.iter().map(|v| (1.0 + v * v).sqrt()).sum::<f64>()
    }
    fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        for (gi, v) in g.iter_mut().zip(x) {
            *gi = if self.nan_gradient {
                f64::NAN
            } else {
                v / (1.0 + v * v).sqrt()
            };
        }
        let f = self.cost(x);
        self.seen.borrow_mut().push(f);
        f
    }
    fn has_hessian(&self) -> bool {
        true
    }
    fn hessian(&self, x: &[f64], h: &mut [f64]) -> bool {
        let n = x.len();
        h.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n {
            h[i * n + i] = (1.0 + x[i] * x[i]).powf(-1.5);
        }
        true
    }
}

/// The SQP's line search: every accepted iterate lowers f (the full Newton step would raise
/// it); a problem whose every trial is NaN ends in a line-search failure, not a convergence
/// claim; a NaN gradient or cost at the start ends the solve before any iteration.
#[test]
fn sqp_line_search_only_accepts_decrease() {
    for set in [SqpSettings::default(), clarabel_only()] {
        let nlp = Overshoot::new(2);
        let mut b = Sqp::new(set.clone()).unwrap();
        let mut x = [0.0; 2];
        let st = b.solve(&nlp, &[2.0, 2.0], &mut x).unwrap();
        assert!(st.status.is_converged(), "{st:?}");
        assert!(x.iter().all(|v| v.abs() < 1e-6), "{x:?}");
        // the first three are the gradient scale's reference points (corners and midpoint)
        let seen = &nlp.seen.borrow()[3..];
        assert!(seen.len() >= 3, "{seen:?}");
        assert!(
            seen.windows(2).all(|w| w[1] < w[0]),
            "an accepted step raised f: {seen:?}"
        );
        // backtracking was needed: more costs than accepted points
        assert!(st.cost_evals > st.gradient_evals, "{st:?}");

        let nlp = Overshoot {
            nan_trials: true,
            offset: 1e6,
            ..Overshoot::new(2)
        };
        let mut b = Sqp::new(set.clone()).unwrap();
        let st = b.solve(&nlp, &[2.0, 2.0], &mut x).unwrap();
        assert_eq!(
            st.status,
            SolveStatus::Failed(mpcrl_solvers::FailReason::LineSearch),
            "{st:?}"
        );
        assert_eq!(st.iterations, 1, "{st:?}");
        assert_eq!(x, [2.0, 2.0]);

        // a NaN gradient, or a NaN cost with a finite gradient: no iteration
        for nlp in [
            Overshoot {
                nan_gradient: true,
                ..Overshoot::new(2)
            },
            Overshoot {
                offset: f64::NAN,
                ..Overshoot::new(2)
            },
        ] {
            let mut b = Sqp::new(set.clone()).unwrap();
            let st = b.solve(&nlp, &[2.0, 2.0], &mut x).unwrap();
            assert_eq!(
                st.status,
                SolveStatus::Failed(mpcrl_solvers::FailReason::NonFinite),
                "{st:?}"
            );
            assert_eq!(st.iterations, 0, "{st:?}");
        }
    }
}

/// f = 10⁶ + ½·10⁵·(x − c)² with every trial away from the start NaN, started where the
/// predicted decrease (4·10⁻⁷) is below the round-off of f (10⁻¹²·(1 + f)) though the gradient
/// (0.2) is not below the SQP's own test: no step is accepted, and the rule of the line search
/// declares the point stationary to machine precision (the harness's tolerance agrees).
struct Stiff {
    lo: [f64; 1],
    hi: [f64; 1],
}

impl Nlp for Stiff {
    fn dim(&self) -> usize {
        1
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, x: &[f64]) -> f64 {
        if x[0] != 0.0 {
            return f64::NAN;
        }
        1e6 + 0.5 * 1e5 * (x[0] + 2e-6).powi(2)
    }
    fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        g[0] = 1e5 * (x[0] + 2e-6);
        self.cost(x)
    }
    fn has_hessian(&self) -> bool {
        true
    }
    fn hessian(&self, _x: &[f64], h: &mut [f64]) -> bool {
        h[0] = 1e5;
        true
    }
}

#[test]
fn sqp_unrepresentable_decrease_is_convergence() {
    let nlp = Stiff {
        lo: [-10.0],
        hi: [10.0],
    };
    let mut b = Sqp::new(SqpSettings::default()).unwrap();
    let mut x = [0.0];
    let st = b.solve(&nlp, &[0.0], &mut x).unwrap();
    assert_eq!(st.status, SolveStatus::Converged, "{st:?}");
    assert_eq!(st.iterations, 1, "{st:?}");
    assert_eq!(x, [0.0]);
}

/// A point the SQP evaluated: (x, f, ∇f).
type Point = (Vec<f64>, f64, Vec<f64>);

/// Adds `offset` to a problem's cost and records (x, f, ∇f) at every cost+gradient call (the
/// SQP makes one at the start and one per accepted point) after the first three (the gradient
/// scale's reference points, kept apart), and for every cost-only call (a line-search trial)
/// how many points had been recorded before it.
struct Recorded<'a> {
    inner: &'a dyn Nlp,
    offset: f64,
    references: std::cell::RefCell<Vec<Vec<f64>>>,
    points: std::cell::RefCell<Vec<Point>>,
    trials: std::cell::RefCell<Vec<usize>>,
}

impl<'a> Recorded<'a> {
    fn new(inner: &'a dyn Nlp, offset: f64) -> Self {
        Recorded {
            inner,
            offset,
            references: Default::default(),
            points: Default::default(),
            trials: Default::default(),
        }
    }

    /// The problem's gradient scale, and that the solve evaluated its reference points first:
    /// the lower corner, the midpoint, the upper corner.
    fn scale(&self) -> f64 {
        let (lo, hi) = (self.lower(), self.upper());
        let mid: Vec<f64> = lo.iter().zip(hi).map(|(a, b)| 0.5 * (a + b)).collect();
        assert_eq!(*self.references.borrow(), [lo.to_vec(), mid, hi.to_vec()]);
        let n = self.dim();
        mpcrl_solvers::gradient_scale(self.inner, &mut vec![0.0; n], &mut vec![0.0; n])
    }
}

impl Nlp for Recorded<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn lower(&self) -> &[f64] {
        self.inner.lower()
    }
    fn upper(&self) -> &[f64] {
        self.inner.upper()
    }
    fn cost(&self, x: &[f64]) -> f64 {
        self.trials.borrow_mut().push(self.points.borrow().len());
        self.offset + self.inner.cost(x)
    }
    fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        let f = self.offset + self.inner.cost_gradient(x, g);
        if self.references.borrow().len() < 3 {
            self.references.borrow_mut().push(x.to_vec());
        } else {
            self.points.borrow_mut().push((x.to_vec(), f, g.to_vec()));
        }
        f
    }
    fn has_hessian(&self) -> bool {
        self.inner.has_hessian()
    }
    fn hessian(&self, x: &[f64], h: &mut [f64]) -> bool {
        self.inner.hessian(x, h)
    }
}

/// The SQP stops at the first accepted point whose scale-invariant stationarity measure is at
/// most tol, not before and not after: checked at every point it evaluated, on Rosenbrock
/// with its optimum inside the box (f* = 0) and with 100 added to f.
#[test]
fn sqp_stops_at_the_first_point_meeting_its_test() {
    let rosen = Rosenbrock {
        lo: [-2.0, -2.0],
        hi: [2.0, 2.0],
    };
    let set = SqpSettings::default();
    for offset in [0.0, 100.0] {
        let nlp = Recorded::new(&rosen, offset);
        let mut b = Sqp::new(set.clone()).unwrap();
        let mut x = [0.0; 2];
        let st = b.solve(&nlp, &[-1.2, 1.0], &mut x).unwrap();
        assert_eq!(st.status, SolveStatus::Converged, "{st:?}");
        let points = nlp.points.borrow();
        let scale = nlp.scale();
        let meets =
            |(x, _, g): &Point| stationarity(x, g, nlp.lower(), nlp.upper(), scale) <= set.tol;
        let (last, before) = points.split_last().unwrap();
        assert!(
            meets(last),
            "offset {offset}: the last point fails the test"
        );
        assert!(
            before.iter().all(|p| !meets(p)),
            "offset {offset}: an earlier point met the test"
        );
        assert!(
            (x[0] - 1.0).abs() < 1e-4 && (x[1] - 1.0).abs() < 1e-4,
            "{x:?}"
        );
    }
}

/// Clarabel solves a QP with its iterative refinement on from the first iterate within √tol of
/// stationarity (the scale-invariant measure), and for good from the iteration after a step was cut back:
/// `qp_refined` (read off Clarabel's settings) against that rule applied to the recorded
/// iterates and line-search trials (two or more trials: the step was cut back); exactly so
/// where no QP step lost descent (`descent_fallbacks`, which also turns it on). Those cases
/// include iterations with a full step and with a cut-back step before the first iterate near a
/// solution, and a cut-back step followed by two iterations not near it.
#[test]
fn sqp_refines_its_qps_near_a_solution_and_after_a_cut_back_step() {
    let rosen = Rosenbrock {
        lo: [-2.0, -2.0],
        hi: [2.0, 2.0],
    };
    let clarabel = clarabel_only();
    let (mut full_before_near, mut cut_before_near, mut cut_then_two_far) = (0, 0, 0);
    for set in [
        clarabel.clone(),
        clarabel.clone().with_hessian(HessianMode::DampedBfgs),
    ] {
        for start in [[-1.2, 1.0], [1.5, -1.8], [-1.9, -1.9]] {
            let nlp = Recorded::new(&rosen, 0.0);
            let mut b = Sqp::new(set.clone()).unwrap();
            let mut x = [0.0; 2];
            let st = b.solve(&nlp, &start, &mut x).unwrap();
            let what = format!("{:?} from {start:?}: {st:?}", set.hessian);
            assert_eq!(st.status, SolveStatus::Converged, "{what}");
            let points = nlp.points.borrow();
            let trials = nlp.trials.borrow();
            // the start, one point per iteration, and (at the solution) no QP
            assert_eq!(points.len() as u64, st.iterations + 1, "{what}");
            assert_eq!(
                st.extra.get(mpcrl_solvers::QP_SOLVES),
                st.iterations,
                "{what}"
            );
            let scale = nlp.scale();
            let near = |(x, _, g): &Point| {
                stationarity(x, g, nlp.lower(), nlp.upper(), scale) <= set.tol.sqrt()
            };
            let (mut sticky, mut want) = (false, 0);
            let (mut seen_near, mut far_since_cut) = (false, None::<u32>);
            let (mut full, mut cut, mut cut_far) = (0, 0, 0);
            for (k, p) in points[..points.len() - 1].iter().enumerate() {
                let is_near = near(p);
                seen_near |= is_near;
                sticky |= is_near;
                want += u64::from(sticky);
                let tried = trials.iter().filter(|&&t| t == k + 1).count();
                assert!(tried >= 1, "{what}: iteration {k} tried no step");
                if let Some(far) = far_since_cut.as_mut() {
                    if !is_near {
                        *far += 1;
                        if *far == 2 {
                            cut_far += 1;
                        }
                    }
                }
                if tried >= 2 {
                    sticky = true;
                    far_since_cut = Some(0);
                    cut += u32::from(!seen_near);
                } else {
                    full += u32::from(!seen_near);
                }
            }
            if st.extra.get(mpcrl_solvers::DESCENT_FALLBACKS) == 0 {
                assert_eq!(st.extra.get(mpcrl_solvers::QP_REFINED), want, "{what}");
                full_before_near += full;
                cut_before_near += cut;
                cut_then_two_far += cut_far;
            } else {
                // a QP step that lost descent also turns refinement on, at an iteration the
                // record does not show
                assert!(
                    st.extra.get(mpcrl_solvers::QP_REFINED) >= want
                        && st.extra.get(mpcrl_solvers::QP_REFINED)
                            <= st.extra.get(mpcrl_solvers::QP_SOLVES),
                    "{what}: {want} by the rule"
                );
            }
        }
    }
    assert!(
        full_before_near > 0 && cut_before_near > 0 && cut_then_two_far > 0,
        "the cases do not tell the rules apart: {full_before_near} full steps and \
         {cut_before_near} cut-back steps before a near iterate, {cut_then_two_far} cut-backs \
         followed by two far iterations"
    );
}

/// argmin asks for the cost and then the gradient of each line-search trial, the gradient of
/// the accepted point again, and the stopping test reads it once more: L-BFGS evaluates each
/// point once, the check of the returned point included, and reports exactly the evaluations it
/// made.
#[test]
fn lbfgs_evaluates_each_point_once() {
    let quad = Quadratic {
        a: vec![1.0, 2.0, 0.5, 3.0],
        c: vec![0.5, -2.0, 3.0, 0.1],
        lo: vec![-1.0; 4],
        hi: vec![1.0; 4],
    };
    let rosen = Rosenbrock {
        lo: [-1.5, -0.5],
        hi: [0.8, 2.0],
    };
    for (name, nlp) in [("quadratic", &quad as &dyn Nlp), ("rosenbrock", &rosen)] {
        let logged = Counted::new(nlp);
        let mut b = make_backend(
            &BackendSettings::of(
                BackendKind::LBFGS,
                &LbfgsSettings {
                    // no Hessian-diagonal scaling: its evaluations are not the iteration's
                    precondition: false,
                    ..LbfgsSettings::default()
                },
            )
            .unwrap(),
        )
        .unwrap();
        let n = nlp.dim();
        let mut x = vec![0.0; n];
        let st = b.solve(&logged, &vec![-0.2; n], &mut x).unwrap();
        assert!(st.status.is_converged(), "{name}: {st:?}");
        let points = logged.points.borrow();
        let repeats = points.windows(2).filter(|w| w[0] == w[1]).count();
        assert_eq!(
            repeats,
            0,
            "{name}: consecutive repeated evaluations in {}",
            points.len()
        );
        assert_eq!(st.cost_evals, points.len() as u64, "{name}: {st:?}");
        assert!(st.iterations >= 2, "{name}: {st:?}");
    }
}
