//! The stage-wise path of the SQP: the actor problem's stage model against its dense Hessian,
//! and the Riccati solves against the dense path's and the harness's verification at the fine
//! prediction steps of a 1.2 s horizon (N = 12 … 120).

use mpcrl::input::parse_json;
use mpcrl::problem::{ProblemFile, RawProblem};
use mpcrl::runner::{Outcome, Stepper, StepperOptions};
use mpcrl::solvers::{relative_gap, BackendKind, BackendSettings, Nlp, StageModel};
use serde_json::{json, Value};

/// The problem of `examples/problems/mpc_n12.json` with `controller`, re-posed at 1.2 s with
/// h = 1.2 / n (RQL and SQL with the critic of `examples/problems/sql_n2.json`), from `state`.
fn problem(controller: &str, n: usize, state: [f64; 3]) -> ProblemFile {
    let mut form: Value =
        serde_json::from_str(include_str!("../examples/problems/mpc_n12.json")).unwrap();
    let critic: Value =
        serde_json::from_str(include_str!("../examples/problems/sql_n2.json")).unwrap();
    form["controller"] = json!(controller);
    form["horizon_steps"] = json!(n);
    form["pred_step"] = json!(1.2 / n as f64);
    form["state"] = json!(state);
    if controller != "mpc" {
        form["critic"] = critic["critic"].clone();
    }
    let raw: RawProblem = parse_json("problem", &form.to_string()).unwrap();
    ProblemFile::validate("problem", raw).unwrap()
}

/// Hessian-vector products from the stage model (the tangent rollout δx, then the second-order
/// adjoint μₖ = Hxx δxₖ + Hxu δuₖ + Aₖᵀ μₖ₊₁ and (Hv)ₖ = Huxδxₖ + Huu δuₖ + Bₖᵀ μₖ₊₁) equal the
/// dense Hessian's, and its gradients the problem's, for every controller at interior points.
#[test]
fn the_stage_model_is_the_dense_hessian_and_gradient() {
    for controller in ["mpc", "rql", "sql"] {
        for n in [1, 3, 12] {
            let file = problem(controller, n, [-1.3, 0.7, 2.9]);
            let p = file.problem();
            let sw = p.stagewise().expect("the actor problem is stage-wise");
            let (stages, nx, nu) = sw.shape();
            assert_eq!((stages, nx, nu), (n, 3, 2));
            let dim = p.dim();
            let u: Vec<f64> = (0..dim)
                .map(|i| 0.15 * ((i as f64 * 1.7).sin()) + 0.03)
                .collect();
            let mut m = StageModel::new(sw.shape());
            assert!(sw.stage_model(&u, &mut m));
            let mut hess = vec![0.0; dim * dim];
            assert!(p.hessian(&u, &mut hess));
            // the condensed diagonal from the stage model (L-BFGS's preconditioner) is the dense
            // Hessian's diagonal
            let mut diag = vec![0.0; dim];
            m.condensed_diagonal(&mut diag, &mut [0.0; 3], &mut [0.0; 3]);
            for i in 0..dim {
                let want = hess[i * dim + i];
                assert!(
                    (diag[i] - want).abs() <= 1e-9 * (1.0 + want.abs()),
                    "{controller} N={n}: diagonal {i}: {} vs {want}",
                    diag[i]
                );
            }
            let mut g = vec![0.0; dim];
            p.cost_gradient(&u, &mut g);
            // the reduced gradient from the model: lu + Bᵀλ with λ from lx through Aᵀ
            let mut lam = vec![0.0; nx];
            for k in (0..n).rev() {
                for i in 0..nu {
                    let bl: f64 = (0..nx)
                        .map(|j| m.b[k * nx * nu + j * nu + i] * lam[j])
                        .sum();
                    let want = g[k * nu + i];
                    let got = m.lu[k * nu + i] + bl;
                    assert!(
                        (got - want).abs() <= 1e-10 * (1.0 + want.abs()),
                        "{controller} N={n}"
                    );
                }
                let next: Vec<f64> = (0..nx)
                    .map(|r| {
                        m.lx[k * nx + r]
                            + (0..nx)
                                .map(|j| m.a[k * nx * nx + j * nx + r] * lam[j])
                                .sum::<f64>()
                    })
                    .collect();
                lam = next;
            }
            for seed in 0..3 {
                let v: Vec<f64> = (0..dim)
                    .map(|i| ((i * 7 + seed * 13) as f64).cos())
                    .collect();
                let dense: Vec<f64> = (0..dim)
                    .map(|i| (0..dim).map(|j| hess[i * dim + j] * v[j]).sum())
                    .collect();
                let mut dx = vec![vec![0.0; nx]; n + 1];
                for k in 0..n {
                    for r in 0..nx {
                        dx[k + 1][r] = (0..nx)
                            .map(|j| m.a[k * nx * nx + r * nx + j] * dx[k][j])
                            .sum::<f64>()
                            + (0..nu)
                                .map(|j| m.b[k * nx * nu + r * nu + j] * v[k * nu + j])
                                .sum::<f64>();
                    }
                }
                let mut mu = vec![0.0; nx];
                let mut hv = vec![0.0; dim];
                for k in (0..n).rev() {
                    for i in 0..nu {
                        hv[k * nu + i] = (0..nx)
                            .map(|j| m.hxu[k * nx * nu + j * nu + i] * dx[k][j])
                            .sum::<f64>()
                            + (0..nu)
                                .map(|j| m.huu[k * nu * nu + i * nu + j] * v[k * nu + j])
                                .sum::<f64>()
                            + (0..nx)
                                .map(|j| m.b[k * nx * nu + j * nu + i] * mu[j])
                                .sum::<f64>();
                    }
                    let next: Vec<f64> = (0..nx)
                        .map(|r| {
                            (0..nx)
                                .map(|j| m.hxx[k * nx * nx + r * nx + j] * dx[k][j])
                                .sum::<f64>()
                                + (0..nu)
                                    .map(|j| m.hxu[k * nx * nu + r * nu + j] * v[k * nu + j])
                                    .sum::<f64>()
                                + (0..nx)
                                    .map(|j| m.a[k * nx * nx + j * nx + r] * mu[j])
                                    .sum::<f64>()
                        })
                        .collect();
                    mu = next;
                }
                let scale = 1.0 + dense.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
                for i in 0..dim {
                    assert!(
                        (hv[i] - dense[i]).abs() <= 1e-9 * scale,
                        "{controller} N={n} entry {i}: {} vs {}",
                        hv[i],
                        dense[i]
                    );
                }
            }
        }
    }
}

/// sqp with the stage-wise path forced on (`stagewise_min_stages = 1`) and off (0): the same
/// optimum to 1e-7 relative (the SQP stops at a stationarity measure of 1e-7), both
/// verified by the harness, for the three controllers over N = 2 … 120 at 1.2 s and four
/// starts; the dense path never uses the recursion, and the stage-wise one solves at least three
/// quarters of its QPs by it, with at most one case where it solves none (counted in
/// the `qp_stagewise` counter; the rest fall back to the dense path. Measured: 201 of 246, none in RQL's at
/// N = 120 from [0.3, 0.2, 3.0], near the goal facing away from it, whose QPs all fall back).
#[test]
fn riccati_and_dense_sqp_reach_the_same_verified_optima() {
    let base = BackendSettings::default_for(BackendKind::SQP);
    let on = base.with("stagewise_min_stages", json!(1)).unwrap();
    let off = base.with("stagewise_min_stages", json!(0)).unwrap();
    let starts = [
        [-2.0, -2.0, 0.0],
        [2.0, -2.0, std::f64::consts::FRAC_PI_2],
        [-1.0, 1.5, -2.5],
        [0.3, 0.2, 3.0],
    ];
    let mut failures = Vec::new();
    let (mut qps, mut by_riccati, mut none) = (0, 0, Vec::new());
    for controller in ["mpc", "rql", "sql"] {
        for n in [2, 12, 24, 60, 120] {
            for state in starts {
                let mut out = Vec::new();
                for settings in [&on, &off] {
                    let file = problem(controller, n, state);
                    let p = file.problem();
                    let x0 = vec![0.0; p.dim()];
                    let opts = StepperOptions {
                        settings: settings.clone(),
                        ..StepperOptions::defaults(BackendKind::SQP)
                    };
                    let mut stepper = Stepper::with_problem(p, &opts).unwrap();
                    let j = stepper.solve_from(state, &x0);
                    let (riccati, all) = match &j.outcome {
                        Outcome::Solved(s) => (
                            s.extra.get(mpcrl_solvers::QP_STAGEWISE),
                            s.extra.get(mpcrl_solvers::QP_SOLVES),
                        ),
                        Outcome::NotRun(e) => panic!("{controller} N={n}: {e}"),
                    };
                    out.push((j.objective(), j.verified(), riccati, all));
                }
                let what = format!("{controller} N={n} from {state:?}");
                let ((f_on, v_on, s_on, q_on), (f_off, v_off, s_off, _)) = (out[0], out[1]);
                if !(v_on && v_off) {
                    failures.push(format!("{what}: verified {v_on} / {v_off}"));
                }
                if s_off != 0 {
                    failures.push(format!("{what}: the dense path made {s_off} Riccati QPs"));
                }
                qps += q_on;
                by_riccati += s_on;
                if s_on == 0 {
                    none.push(what.clone());
                }
                let gap = relative_gap(f_on, f_off);
                if gap.abs() > 1e-7 {
                    failures.push(format!("{what}: {f_on} vs dense {f_off} ({gap:.1e})"));
                }
            }
        }
    }
    let share = by_riccati as f64 / qps as f64;
    println!("the recursion solved {by_riccati} of {qps} QPs; none in: {none:?}");
    if share < 0.75 || none.len() > 1 {
        failures.push(format!(
            "the recursion solved {by_riccati} of {qps} QPs; none in: {}",
            none.join(", ")
        ));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
