//! The wrapped libraries' backends (argmin's L-BFGS and Nelder–Mead, OpEn's PANOC), the helpers
//! every backend shares and the trace, held to what their documentation promises: the counts
//! are the evaluations made, the statistics describe the returned point, a time limit shorter
//! than one evaluation ends the solve, the settings' ranges are exact, and the trace keeps
//! only feasible improvements.

use std::time::Duration;

use mpcrl_solvers::stationarity::stationarity;
use mpcrl_solvers::{
    projected_gradient_norm, Backend, FailReason, Lbfgs, LbfgsSettings, NelderMead,
    NelderMeadSettings, Nlp, Panoc, PanocSettings, SolveStatus,
};

mod common;
use common::{Counted, FnNlp, Quadratic, Rosenbrock};

fn rosenbrock() -> Rosenbrock {
    Rosenbrock {
        lo: [-1.5, -0.5],
        hi: [0.8, 2.0],
    }
}

fn quadratic() -> Quadratic {
    Quadratic {
        a: vec![1.0, 2.0, 0.5, 3.0],
        c: vec![0.5, -2.0, 3.0, 0.1],
        lo: vec![-1.0; 4],
        hi: vec![1.0; 4],
    }
}

fn wrapped() -> Vec<(&'static str, Box<dyn Backend>)> {
    vec![
        (
            "lbfgs",
            Box::new(Lbfgs::new(LbfgsSettings::default()).unwrap()),
        ),
        (
            "nelder-mead",
            Box::new(NelderMead::new(NelderMeadSettings::default()).unwrap()),
        ),
        (
            "panoc",
            Box::new(Panoc::new(PanocSettings::default()).unwrap()),
        ),
    ]
}

/// Each wrapper reports exactly the evaluations it made (a cost+gradient call counts as both),
/// at least one iteration, and the objective and projected gradient of the point it returns,
/// recomputed here. The starts: cold, a warm start off the box centre (where L-BFGS evaluates
/// the Hessian to scale its variables) and the optimum itself on a bound (where L-BFGS returns
/// its start, not the last point it evaluated).
#[test]
fn counts_and_statistics_are_those_of_the_solve_and_the_returned_point() {
    let (quad, rosen) = (quadratic(), rosenbrock());
    let cases: [(&str, &dyn Nlp, Vec<f64>); 4] = [
        ("quadratic, cold", &quad, vec![-0.2; 4]),
        ("rosenbrock, cold", &rosen, vec![-0.2, -0.2]),
        ("rosenbrock, warm", &rosen, vec![0.7, 1.5]),
        ("quadratic at its optimum", &quad, vec![0.5, -1.0, 1.0, 0.1]),
    ];
    for (name, mut b) in wrapped() {
        for (case, nlp, x0) in &cases {
            let counted = Counted::new(*nlp);
            let mut x = vec![0.0; nlp.dim()];
            let st = b.solve(&counted, x0, &mut x).unwrap();
            let what = format!("{name} on {case}: {st:?}");
            assert_eq!(
                st.cost_evals,
                counted.cost.get() + counted.cost_gradient.get(),
                "{what}"
            );
            assert_eq!(st.gradient_evals, counted.cost_gradient.get(), "{what}");
            assert_eq!(st.hessian_evals, counted.hessian.get(), "{what}");
            assert!(st.iterations >= 1 || st.status.is_converged(), "{what}");
            let mut g = vec![0.0; x.len()];
            let f = nlp.cost_gradient(&x, &mut g);
            assert_eq!(st.objective, f, "{what}");
            let pg = projected_gradient_norm(&x, &g, nlp.lower(), nlp.upper());
            assert_eq!(st.projected_gradient, pg, "{what}");
        }
    }
    // the warm start is where the preconditioning evaluates the Hessian
    let counted = Counted::new(&rosen);
    let mut x = [0.0; 2];
    let mut b = Lbfgs::new(LbfgsSettings::default()).unwrap();
    let st = b.solve(&counted, &[0.7, 1.5], &mut x).unwrap();
    assert_eq!(st.hessian_evals, 1, "{st:?}");
}

/// Nelder–Mead's iterations add up over its restarts (each round is at least one iteration).
#[test]
fn nelder_mead_counts_its_iterations_over_its_rounds() {
    let quad = quadratic();
    let mut x = vec![0.0; 4];
    let set = NelderMeadSettings {
        restarts: 0,
        ..Default::default()
    };
    let one = NelderMead::new(set)
        .unwrap()
        .solve(&quad, &[-0.2; 4], &mut x)
        .unwrap();
    let more = NelderMead::new(NelderMeadSettings::default())
        .unwrap()
        .solve(&quad, &[-0.2; 4], &mut x)
        .unwrap();
    assert!(one.iterations >= 1, "{one:?}");
    assert!(more.iterations > one.iterations, "{one:?} {more:?}");
}

/// The warm start is where L-BFGS starts: the first points evaluated are the start itself (for
/// the preconditioning) and the start mapped through the scaled reparameterisation, which must
/// come back to the start.
#[test]
fn lbfgs_starts_at_its_start_whatever_the_scaling() {
    let quad = Quadratic {
        a: vec![4.0, 0.01],
        c: vec![-0.3, 0.2],
        lo: vec![-1.0; 2],
        hi: vec![1.0; 2],
    };
    let counted = Counted::new(&quad);
    let mut x = [0.0; 2];
    let st = Lbfgs::new(LbfgsSettings::default())
        .unwrap()
        .solve(&counted, &[0.8, 0.9], &mut x)
        .unwrap();
    assert!(st.status.is_converged(), "{st:?}");
    assert_eq!(
        st.hessian_evals, 1,
        "the start is off the box centre: {st:?}"
    );
    let points = counted.points.borrow();
    // between them, the gradient scale's reference points: the corners and the midpoint
    assert_eq!(
        points[1..4],
        [[-1.0, -1.0], [0.0, 0.0], [1.0, 1.0]],
        "{points:?}"
    );
    for p in [&points[0], &points[4]] {
        assert!(
            (p[0] - 0.8).abs() < 1e-12 && (p[1] - 0.9).abs() < 1e-12,
            "{:?}",
            &points[..5]
        );
    }
}

/// A time limit shorter than one evaluation (each sleeps 2 ms) ends every wrapper's solve with
/// `Deadline` and a point within the box; without the limit the same solve runs to its end.
#[test]
fn a_time_limit_shorter_than_one_evaluation_ends_the_solve() {
    let rosen = rosenbrock();
    let slow = Counted::new(&rosen);
    for (name, mut b) in wrapped() {
        slow.pause.set(Duration::from_millis(2));
        b.set_time_limit(Some(Duration::from_millis(1)));
        let mut x = [0.0; 2];
        let st = b.solve(&slow, &[-1.2, 1.0], &mut x).unwrap();
        assert_eq!(st.status, SolveStatus::Deadline, "{name}: {st:?}");
        assert!(
            x.iter()
                .zip(rosen.lo.iter().zip(&rosen.hi))
                .all(|(v, (l, h))| l <= v && v <= h),
            "{name}: {x:?}"
        );
        slow.pause.set(Duration::ZERO);
        b.set_time_limit(None);
        let st = b.solve(&slow, &[-1.2, 1.0], &mut x).unwrap();
        assert_ne!(st.status, SolveStatus::Deadline, "{name}: {st:?}");
    }
}

/// A returned point whose objective is finite but whose gradient is not is reported as
/// `Failed(NonFinite)` (Nelder–Mead never asks for the gradient on the way).
#[test]
fn a_non_finite_gradient_at_the_returned_point_is_a_failure() {
    let nlp = FnNlp {
        lo: vec![-1.0],
        hi: vec![1.0],
        f: |x| (x[0] - 0.3).powi(2),
        g: |_, g| g[0] = f64::NAN,
        stages: None,
    };
    let mut x = [0.0];
    let st = NelderMead::new(NelderMeadSettings::default())
        .unwrap()
        .solve(&nlp, &[0.9], &mut x)
        .unwrap();
    assert_eq!(
        st.status,
        SolveStatus::Failed(FailReason::NonFinite),
        "{st:?}"
    );
    assert!((x[0] - 0.3).abs() < 1e-4, "{x:?}");
}

/// An evaluation cap of exactly one simplex still runs the first round (its vertices are
/// evaluated and the best is returned), and stops there.
#[test]
fn nelder_mead_uses_a_cap_of_exactly_one_simplex() {
    let quad = Quadratic {
        a: vec![1.0, 1.0],
        c: vec![0.5, 0.5],
        lo: vec![0.0; 2],
        hi: vec![1.0; 2],
    };
    let set = NelderMeadSettings::default().with_max_evals(3).unwrap();
    let counted = Counted::new(&quad);
    let mut x = [0.0; 2];
    let st = NelderMead::new(set)
        .unwrap()
        .solve(&counted, &[0.0, 0.0], &mut x)
        .unwrap();
    assert_eq!(st.status, SolveStatus::EvaluationLimit, "{st:?}");
    // the start (twice: its objective for the tolerance, then as a vertex), two more vertices,
    // and the returned point once more with its gradient
    assert_eq!(counted.cost.get(), 4, "{st:?}");
    assert_eq!(st.cost_evals, 5, "{st:?}");
    assert!(st.objective < quad.cost(&[0.0, 0.0]), "{st:?} at {x:?}");
}

/// With every stopping test but the iteration limit out of reach, L-BFGS stopped by that limit
/// says so even when its point would pass the loose rule for argmin's line-search errors; that
/// rule turns only a library error into convergence.
#[test]
fn lbfgs_iteration_limit_is_not_turned_into_convergence() {
    let rosen = rosenbrock();
    let set = LbfgsSettings {
        max_iter: 1,
        stationarity_tol: 1e3,
        tol_stationary: 1e-300,
        tol_grad: 1e-300,
        ..Default::default()
    };
    let mut x = [0.0; 2];
    let st = Lbfgs::new(set)
        .unwrap()
        .solve(&rosen, &[-1.2, 1.0], &mut x)
        .unwrap();
    assert_eq!(st.status, SolveStatus::IterationLimit, "{st:?}");
}

/// argmin's line search stops with an error when its direction is no descent (here the
/// gradient of 1 + |x| at its kink, 0, reads +1 and the step to −x raises f). The gradient
/// scale is 1 (the gradient ±1 at the corners), and at the start the scale-invariant measure is
/// 1: within `stationarity_tol` 1.0, so the error is convergence, and not within 0.99, so it
/// stays a library failure.
#[test]
fn lbfgs_line_search_errors_are_judged_by_stationarity() {
    let nlp = FnNlp {
        lo: vec![-10.0],
        hi: vec![10.0],
        f: |x| 1.0 + x[0].abs(),
        g: |x, g| g[0] = x[0].signum(),
        stages: None,
    };
    for (tol, converged) in [(0.99, false), (1.0, true)] {
        let set = LbfgsSettings {
            stationarity_tol: tol,
            ..Default::default()
        };
        let mut x = [0.0];
        let st = Lbfgs::new(set)
            .unwrap()
            .solve(&nlp, &[0.0], &mut x)
            .unwrap();
        assert_eq!((st.objective, st.projected_gradient), (1.0, 1.0), "{st:?}");
        if converged {
            assert_eq!(st.status, SolveStatus::Converged, "{st:?}");
        } else {
            assert!(
                matches!(&st.status, SolveStatus::Failed(FailReason::Library(m)) if m.contains("descent")),
                "{st:?}"
            );
        }
    }
}

/// L-BFGS stops at the first iterate that is stationary in the original variables (its own
/// test, not argmin's, here out of reach): the first point evaluated that is stationary within
/// `tol_stationary` is the last one evaluated and the one returned (without the test, argmin
/// went on for 28 more evaluations here).
#[test]
fn lbfgs_stops_at_the_first_stationary_iterate() {
    let rosen = rosenbrock();
    let set = LbfgsSettings {
        tol_grad: 1e-300,
        tol_stationary: 1e-6,
        ..Default::default()
    };
    let counted = Counted::new(&rosen);
    let mut x = [0.0; 2];
    let st = Lbfgs::new(set)
        .unwrap()
        .solve(&counted, &[-1.2, 1.0], &mut x)
        .unwrap();
    assert!(st.status.is_converged(), "{st:?}");
    let scale = mpcrl_solvers::gradient_scale(&rosen, &mut [0.0; 2], &mut [0.0; 2]);
    let points = counted.points.borrow();
    let first = points.iter().position(|p| {
        let mut g = [0.0; 2];
        rosen.cost_gradient(p, &mut g);
        stationarity(p, &g, &rosen.lo, &rosen.hi, scale) <= 1e-6
    });
    assert_eq!(first, Some(points.len() - 1), "{st:?}");
    assert_eq!(points.last().unwrap().as_slice(), x, "{st:?}");
}

/// Stopped by its iteration limit, L-BFGS returns the best point it evaluated.
#[test]
fn lbfgs_returns_the_best_point_it_evaluated() {
    let rosen = rosenbrock();
    for max_iter in [1, 2, 3] {
        let set = LbfgsSettings {
            max_iter,
            ..Default::default()
        };
        let counted = Counted::new(&rosen);
        let mut x = [0.0; 2];
        let st = Lbfgs::new(set)
            .unwrap()
            .solve(&counted, &[-1.2, 1.0], &mut x)
            .unwrap();
        assert_eq!(st.status, SolveStatus::IterationLimit, "{st:?}");
        let best = counted
            .points
            .borrow()
            .iter()
            .map(|p| rosen.cost(p))
            .fold(f64::INFINITY, f64::min);
        assert_eq!(st.objective, best, "{max_iter}: {st:?}");
    }
}
