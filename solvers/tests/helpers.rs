//! The helpers every backend shares and the trace, held to their documentation: the settings'
//! ranges at their edges, the labels and messages, the bounds check, the default `prepare`, and
//! the trace, which keeps only feasible improvements and is otherwise the problem it wraps.

use mpcrl_solvers::{
    check_problem, Backend, FailReason, Lbfgs, LbfgsSettings, NelderMead, NelderMeadSettings, Nlp,
    Panoc, PanocSettings, SolveStatus, SolverError, Traced,
};

mod common;
use common::{Counted, FnNlp, Quadratic};

fn settings_field(e: SolverError) -> &'static str {
    match e {
        SolverError::Settings { field, .. } => field,
        other => panic!("not a settings error: {other:?}"),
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
    assert!(Panoc::new(p()).is_ok());
    assert!(p().bounds_handling().contains("projection"));
    let registry = mpcrl_solvers::BackendSettings::default_for(mpcrl_solvers::BackendKind::PANOC);
    assert_eq!(registry.bounds_handling(), p().bounds_handling());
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
    assert_eq!(
        (tr.dim(), tr.lower(), tr.upper()),
        (4, &quad.lo[..], &quad.hi[..])
    );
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
