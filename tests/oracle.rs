//! Backends against the independent IPOPT optima of ../shared/oracle/cases.json.

mod common;

use mpcrl::problem::{parse_json, ProblemFile, RawProblem};
use mpcrl::solvers::{make_backend, BackendKind, BackendSettings, Nlp};
use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    problem: RawProblem,
    best_objective: f64,
}

#[derive(Deserialize)]
struct Cases {
    cases: Vec<Case>,
}

fn cases() -> Option<Vec<Case>> {
    let path = common::shared("oracle/cases.json")?;
    let text = std::fs::read_to_string(&path).unwrap();
    let c: Cases = parse_json("cases.json", &text).unwrap();
    assert_eq!(c.cases.len(), 50);
    Some(c.cases)
}

fn check(kind: BackendKind, rel_tol: f64, only_n: Option<usize>) {
    let Some(cases) = cases() else { return };
    let mut backend = make_backend(&BackendSettings::default_for(kind)).unwrap();
    let mut checked = 0;
    let mut failures = Vec::new();
    for (i, case) in cases.into_iter().enumerate() {
        let file = ProblemFile::validate(&format!("case {i}"), case.problem).unwrap();
        if only_n.is_some_and(|n| n != file.spec.horizon_steps) {
            continue;
        }
        let p = file.problem();
        let x0 = vec![0.0; p.dim()];
        let mut x = vec![0.0; p.dim()];
        let st = backend.solve(&p, &x0, &mut x).unwrap();
        for (j, v) in x.iter().enumerate() {
            assert!(
                *v >= p.lower()[j] && *v <= p.upper()[j],
                "{kind} case {i}: action {j} = {v} out of bounds"
            );
        }
        // the reported objective is the objective of the returned actions
        assert!((p.cost(&x) - st.objective).abs() <= 1e-12 * (1.0 + st.objective.abs()));
        if kind != BackendKind::NelderMead && !st.status.is_converged() {
            failures.push(format!("case {i}: status {}", st.status));
        }
        let rel = (st.objective - case.best_objective) / case.best_objective.abs().max(1.0);
        if rel.abs() > rel_tol {
            failures.push(format!(
                "case {i} ({} N={}): {} vs oracle {} (rel {rel:.2e}, {})",
                file.spec.controller,
                file.spec.horizon_steps,
                st.objective,
                case.best_objective,
                st.status
            ));
        }
        checked += 1;
    }
    assert!(checked > 0);
    assert!(
        failures.is_empty(),
        "{kind}: {} of {checked} cases off:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn sqp_reaches_every_oracle_optimum() {
    check(BackendKind::Sqp, 1e-6, None);
}

#[test]
fn lbfgs_reaches_every_oracle_optimum() {
    check(BackendKind::Lbfgs, 1e-6, None);
}

#[test]
fn nelder_mead_reaches_the_short_horizon_optima() {
    check(BackendKind::NelderMead, 1e-3, Some(2));
}

#[test]
fn panoc_reaches_every_oracle_optimum() {
    check(BackendKind::Panoc, 1e-6, None);
}
