//! The wrapped libraries' backends (argmin's L-BFGS and Nelder–Mead, OpEn's PANOC), the helpers
//! every backend shares and the trace, held to what their documentation promises: the counts
//! are the evaluations made, the statistics describe the returned point, a time limit shorter
//! than one evaluation ends the solve, the settings' ranges are exact, and the trace keeps
//! only feasible improvements.

use std::cell::Cell;
use std::time::Duration;

use mpcrl_solvers::{
    check_problem, projected_gradient_norm, Backend, FailReason, Lbfgs, LbfgsSettings, NelderMead,
    NelderMeadSettings, Nlp, Panoc, PanocSettings, SolveStatus, SolverError, Traced,
};

mod common;
use common::{Counted, FnNlp, Quadratic, Rosenbrock, Slow};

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

fn settings_field(e: SolverError) -> &'static str {
    match e {
        SolverError::Settings { field, .. } => field,
        other => panic!("not a settings error: {other:?}"),
    }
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
    for p in &points[..2] {
        assert!(
            (p[0] - 0.8).abs() < 1e-12 && (p[1] - 0.9).abs() < 1e-12,
            "{:?}",
            &points[..3]
        );
    }
}

/// A time limit shorter than one evaluation (each sleeps 2 ms) ends every wrapper's solve with
/// `Deadline` and a point within the box; without the limit the same solve runs to its end.
#[test]
fn a_time_limit_shorter_than_one_evaluation_ends_the_solve() {
    let rosen = rosenbrock();
    let slow = Slow {
        inner: &rosen,
        pause: Duration::from_millis(2),
        slow: Cell::new(true),
    };
    for (name, mut b) in wrapped() {
        slow.slow.set(true);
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
        slow.slow.set(false);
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

/// The settings' ranges, at their edges: each out-of-range value is refused naming its field,
/// each value on an inclusive edge is accepted, and the builders set what they are given.
#[test]
fn settings_ranges_at_their_edges() {
    let l = LbfgsSettings::default;
    assert_eq!(l().with_max_iter(7).unwrap().max_iter, 7);
    assert_eq!(
        settings_field(l().with_max_iter(0).unwrap_err()),
        "max_iter"
    );
    assert_eq!(l().with_memory(3).unwrap().memory, 3);
    for (s, field) in [
        (LbfgsSettings { memory: 0, ..l() }, "memory"),
        (
            LbfgsSettings {
                tol_grad: 0.0,
                ..l()
            },
            "tol_grad",
        ),
        (
            LbfgsSettings {
                tol_stationary: 0.0,
                ..l()
            },
            "tol_stationary",
        ),
        (
            LbfgsSettings {
                stationarity_tol: f64::NAN,
                ..l()
            },
            "stationarity_tol",
        ),
        (
            LbfgsSettings {
                tol_cost: -1e-9,
                ..l()
            },
            "tol_cost",
        ),
        (
            LbfgsSettings {
                tol_cost: f64::INFINITY,
                ..l()
            },
            "tol_cost",
        ),
        (
            LbfgsSettings {
                tol_cost: f64::NAN,
                ..l()
            },
            "tol_cost",
        ),
        (
            LbfgsSettings {
                start_margin: 0.0,
                ..l()
            },
            "start_margin",
        ),
        (
            LbfgsSettings {
                start_margin: 0.5,
                ..l()
            },
            "start_margin",
        ),
        (
            LbfgsSettings {
                start_margin: 0.7,
                ..l()
            },
            "start_margin",
        ),
        (
            LbfgsSettings {
                start_margin: f64::NAN,
                ..l()
            },
            "start_margin",
        ),
    ] {
        assert_eq!(settings_field(s.validate().unwrap_err()), field, "{s:?}");
        assert!(Lbfgs::new(s).is_err());
    }
    let edge = LbfgsSettings {
        tol_cost: 0.0,
        start_margin: 0.4999,
        memory: mpcrl_solvers::MAX_LBFGS_MEMORY,
        ..l()
    };
    edge.validate().unwrap();
    assert_eq!(Lbfgs::new(edge.clone()).unwrap().settings(), &edge);

    let nm = NelderMeadSettings::default;
    assert_eq!(nm().with_sd_tol(1e-9).unwrap().sd_tol, 1e-9);
    assert_eq!(settings_field(nm().with_sd_tol(0.0).unwrap_err()), "sd_tol");
    assert_eq!(nm().with_max_evals(9).unwrap().max_evals, 9);
    for (s, field) in [
        (
            NelderMeadSettings {
                sd_tol: -1.0,
                ..nm()
            },
            "sd_tol",
        ),
        (
            NelderMeadSettings {
                initial_step: 0.0,
                ..nm()
            },
            "initial_step",
        ),
        (
            NelderMeadSettings {
                initial_step: 1.0 + 1e-12,
                ..nm()
            },
            "initial_step",
        ),
        (
            NelderMeadSettings {
                penalty: 0.0,
                ..nm()
            },
            "penalty",
        ),
        (
            NelderMeadSettings {
                max_evals: 0,
                ..nm()
            },
            "max_evals",
        ),
    ] {
        assert_eq!(settings_field(s.validate().unwrap_err()), field, "{s:?}");
    }
    let edge = NelderMeadSettings {
        initial_step: 1.0,
        restarts: 0,
        ..nm()
    };
    assert_eq!(NelderMead::new(edge.clone()).unwrap().settings(), &edge);

    let p = PanocSettings::default;
    for (s, field) in [
        (
            PanocSettings {
                tolerance: 0.0,
                ..p()
            },
            "tolerance",
        ),
        (
            PanocSettings {
                lbfgs_memory: 0,
                ..p()
            },
            "lbfgs_memory",
        ),
        (PanocSettings { max_iter: 0, ..p() }, "max_iter"),
    ] {
        assert_eq!(settings_field(s.validate().unwrap_err()), field, "{s:?}");
    }
    let panoc = Panoc::new(p()).unwrap();
    assert!(panoc.bounds_handling().contains("projection"));
    assert_eq!(panoc.bounds_handling(), p().bounds_handling());
}

/// The labels and messages reports and logs print, exactly.
#[test]
fn status_labels_and_messages() {
    let failed = |r| SolveStatus::Failed(r);
    for (s, label, text) in [
        (SolveStatus::Converged, "converged", "converged"),
        (
            SolveStatus::IterationLimit,
            "iteration-limit",
            "iteration-limit",
        ),
        (
            SolveStatus::EvaluationLimit,
            "evaluation-limit",
            "evaluation-limit",
        ),
        (SolveStatus::Deadline, "deadline", "deadline"),
        (
            failed(FailReason::NonFinite),
            "failed",
            "failed (non-finite objective or gradient)",
        ),
        (
            failed(FailReason::LineSearch),
            "failed",
            "failed (line search failed)",
        ),
        (
            failed(FailReason::QpSolver("x".into())),
            "failed",
            "failed (QP subproblem: x)",
        ),
        (
            failed(FailReason::NotStationary),
            "failed",
            "failed (stopped at a non-stationary point)",
        ),
        (
            failed(FailReason::Library("y".into())),
            "failed",
            "failed (library error: y)",
        ),
    ] {
        assert_eq!(s.label(), label);
        assert_eq!(s.to_string(), text);
        assert_eq!(s.is_converged(), label == "converged", "{s:?}");
    }
}

/// `check_problem` refuses a NaN in either bound alone and an empty pair, and accepts a
/// variable fixed by equal bounds.
#[test]
fn bounds_are_checked_one_side_at_a_time() {
    let nlp = |lo: f64, hi: f64| FnNlp {
        lo: vec![0.0, lo],
        hi: vec![1.0, hi],
        f: |_| 0.0,
        g: |_, g| g.fill(0.0),
        stages: None,
    };
    for (lo, hi) in [(f64::NAN, 1.0), (0.0, f64::NAN), (1.0, 0.5)] {
        let e = check_problem(&nlp(lo, hi), &[0.0; 2], &[0.0; 2]).unwrap_err();
        assert!(
            matches!(e, SolverError::Bounds { index: 1, .. }),
            "{lo} {hi}: {e:?}"
        );
    }
    check_problem(&nlp(0.5, 0.5), &[0.0; 2], &[0.0; 2]).unwrap();
}

/// The default `prepare` runs one solve (the workspace is built from the problem's own data).
#[test]
fn the_default_prepare_solves_once() {
    let quad = quadratic();
    let counted = Counted::new(&quad);
    let mut b = NelderMead::new(NelderMeadSettings::default()).unwrap();
    let mut x = vec![0.0; 4];
    b.prepare(&counted, &[-0.2; 4], &mut x).unwrap();
    let prepared = counted.cost.get() + counted.cost_gradient.get();
    let st = b.solve(&Counted::new(&quad), &[-0.2; 4], &mut x).unwrap();
    assert_eq!(prepared, st.cost_evals, "the same solve, counted");
}

/// The trace records, from `start`, only finite objectives at points within the box
/// (bounds included) that improve on the best so far, and passes everything else through.
#[test]
fn the_trace_keeps_feasible_improvements_only() {
    let nlp = FnNlp {
        lo: vec![0.0, 0.0],
        hi: vec![1.0, 1.0],
        f: |x| if x[0] < 0.1 { f64::NAN } else { x[0] + x[1] },
        g: |_, g| g.fill(1.0),
        stages: Some((2, 1, 1)),
    };
    let mut tr = Traced::new(&nlp, 8);
    tr.cost(&[0.5, 0.5]);
    tr.start();
    // kept: 1.8, then 1.5 on a bound; left out: worse, outside (above and below, although
    // better), equal, NaN
    for x in [
        [0.9, 0.9],
        [1.0, 1.0],
        [0.1, 1.2],
        [0.5, 1.0],
        [0.5, 1.0],
        [0.05, 0.0],
        [0.2, -0.1],
    ] {
        let f = tr.cost(&x);
        assert!(f == nlp.cost(&x) || f.is_nan(), "{x:?}");
    }
    // kept, through the gradient call: 0.2 on a bound
    let mut g = [0.0; 2];
    assert_eq!(tr.cost_gradient(&[0.2, 0.0], &mut g), 0.2);
    assert_eq!(g, [1.0, 1.0]);
    let points = tr.into_points();
    let f: Vec<f64> = points.iter().map(|p| p.1).collect();
    assert_eq!(f, [1.8, 1.5, 0.2]);
    assert!(points.windows(2).all(|w| w[0].0 <= w[1].0) && points[0].0 >= 0.0);
}

/// The trace passes the problem's Hessian and stage-wise structure through.
#[test]
fn the_trace_is_the_problem_it_wraps() {
    let quad = quadratic();
    let tr = Traced::new(&quad, 1);
    assert!(tr.has_hessian());
    let (mut h, mut want) = (vec![0.0; 16], vec![1.0; 16]);
    assert!(tr.hessian(&[0.0; 4], &mut h));
    assert!(quad.hessian(&[0.0; 4], &mut want));
    assert_eq!(h, want);
    assert!(tr.stagewise().is_none());
    let staged = FnNlp {
        lo: vec![0.0; 2],
        hi: vec![1.0; 2],
        f: |_| 0.0,
        g: |_, g| g.fill(0.0),
        stages: Some((2, 1, 1)),
    };
    let tr = Traced::new(&staged, 1);
    assert!(!tr.has_hessian());
    assert!(!tr.hessian(&[0.0; 2], &mut [0.0; 4]));
    assert_eq!(tr.stagewise().map(|s| s.shape()), Some((2, 1, 1)));
}

/// argmin's line search stops with an error when its direction is no descent (here the
/// gradient of 1 + |x| at its kink, 0, reads +1 and the step to −x raises f). At the start,
/// f = 1 and the projected gradient is 1: within `stationarity_tol`·(1 + |f|) for 0.6, so the
/// error is convergence, and not for 0.4, so it stays a library failure.
#[test]
fn lbfgs_line_search_errors_are_judged_by_stationarity() {
    let nlp = FnNlp {
        lo: vec![-10.0],
        hi: vec![10.0],
        f: |x| 1.0 + x[0].abs(),
        g: |x, g| g[0] = x[0].signum(),
        stages: None,
    };
    for (tol, converged) in [(0.4, false), (0.6, true)] {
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
