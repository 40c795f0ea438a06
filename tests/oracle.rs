//! Backends against the independent IPOPT optima of ../shared/oracle/cases.json, solved through
//! the harness's one runner and judged by its own check.

mod common;

use mpcrl::input::parse_json;
use mpcrl::problem::{ProblemFile, RawProblem};
use mpcrl::runner::{Stepper, StepperOptions};
use mpcrl::solvers::{relative_gap, BackendKind, Nlp};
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
    let mut checked = 0;
    let mut failures = Vec::new();
    for (i, case) in cases.into_iter().enumerate() {
        let file = ProblemFile::validate(&format!("case {i}"), case.problem).unwrap();
        if only_n.is_some_and(|n| n != file.spec.horizon_steps) {
            continue;
        }
        let p = file.problem();
        let state = p.state();
        let x0 = vec![0.0; p.dim()];
        let mut stepper = Stepper::with_problem(p, &StepperOptions::defaults(kind)).unwrap();
        let j = stepper.solve_from(state, &x0);
        let x = stepper.solution().to_vec();
        let p = stepper.problem();
        for (k, v) in x.iter().enumerate() {
            assert!(
                *v >= p.lower()[k] && *v <= p.upper()[k],
                "{kind} case {i}: action {k} = {v} out of bounds"
            );
        }
        // the harness's objective is the objective of the returned actions
        assert!((p.cost(&x) - j.objective()).abs() <= 1e-12 * (1.0 + j.objective().abs()));
        // every solve of the three gradient backends passes the harness's own check (NM's
        // tolerance of 1e-3 is on the objective only)
        if kind != BackendKind::NELDER_MEAD && !j.verified() {
            failures.push(format!(
                "case {i}: claimed {}, not verified: {:?}",
                j.status(),
                j.check
            ));
        }
        let rel = relative_gap(j.objective(), case.best_objective);
        if rel.abs() > rel_tol {
            failures.push(format!(
                "case {i} ({} N={}): {} vs oracle {} (rel {rel:.2e}, {})",
                file.spec.controller,
                file.spec.horizon_steps,
                j.objective(),
                case.best_objective,
                j.status()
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
    check(BackendKind::SQP, 1e-6, None);
}

#[test]
fn lbfgs_reaches_every_oracle_optimum() {
    check(BackendKind::LBFGS, 1e-6, None);
}

#[test]
fn nelder_mead_reaches_the_short_horizon_optima() {
    check(BackendKind::NELDER_MEAD, 1e-3, Some(2));
}

#[test]
fn panoc_reaches_every_oracle_optimum() {
    check(BackendKind::PANOC, 1e-6, None);
}
