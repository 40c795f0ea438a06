//! Every backend against the fine-step oracle: the 1.2 s horizon at N = 12 … 120 (h = 1.2/N),
//! IPOPT's optima from 8 starts at tol 1e-10, written by `benches/peers/fine_cases.py` into the
//! bench output and kept in `reports/reference/bench/fine_cases.json` (an independent solver's
//! figures, not this crate's). The converging backends must reach every optimum within 1e-6 and
//! be verified; sqp-rti, one QP step per call, must reach it by repeating its step from its own
//! last solution; Nelder–Mead (no gradient, 24–240 variables) must descend from the zero actions
//! and never report an objective below the optimum.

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

const FILE: &str = "reports/reference/bench/fine_cases.json";

fn cases() -> Vec<(usize, ProblemFile, f64)> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(FILE);
    let text = std::fs::read_to_string(&path).unwrap();
    let c: Cases = parse_json(FILE, &text).unwrap();
    let files: Vec<_> = c
        .cases
        .into_iter()
        .enumerate()
        .map(|(i, c)| {
            let f = ProblemFile::validate(&format!("{FILE} case {i}"), c.problem).unwrap();
            (i, f, c.best_objective)
        })
        .collect();
    // the sweep the issue names, with the cases at N = 60 and 120 among them
    let mut ns: Vec<usize> = files.iter().map(|c| c.1.spec.horizon_steps).collect();
    ns.sort_unstable();
    ns.dedup();
    assert_eq!(ns, [12, 24, 48, 60, 96, 120]);
    for (_, f, _) in &files {
        let h = f.spec.pred_step * f.spec.horizon_steps as f64;
        assert!((h - 1.2).abs() < 1e-9, "horizon {h} s");
    }
    files
}

/// Solves every case cold from zero with `kind`; `repeat` further calls warm-started from the
/// last solution (sqp-rti's iteration). Returns the failures.
fn check(kind: BackendKind, rel_tol: f64, repeat: usize) -> Vec<String> {
    let mut failures = Vec::new();
    let all = cases();
    for (i, file, best) in &all {
        let p = file.problem();
        let state = p.state();
        let zero = vec![0.0; p.dim()];
        let j0 = p.cost(&zero);
        let mut stepper = Stepper::with_problem(p, &StepperOptions::defaults(kind)).unwrap();
        let mut j = stepper.solve_from(state, &zero);
        for _ in 0..repeat {
            if relative_gap(j.objective(), *best).abs() <= rel_tol && j.verified() {
                break;
            }
            let x = stepper.solution().to_vec();
            j = stepper.solve_from(state, &x);
        }
        let x = stepper.solution().to_vec();
        let p = stepper.problem();
        let n = file.spec.horizon_steps;
        let what = format!("case {i} ({} N = {n})", file.spec.controller);
        if x.iter()
            .enumerate()
            .any(|(k, v)| !(*v >= p.lower()[k] && *v <= p.upper()[k]))
        {
            failures.push(format!("{what}: an action out of its bounds"));
        }
        // no objective below the global optimum the oracle found (round-off aside)
        if j.objective() < best - 1e-9 * best.abs().max(1.0) {
            failures.push(format!(
                "{what}: {} below the oracle's {best}",
                j.objective()
            ));
        }
        let gap = relative_gap(j.objective(), *best);
        if rel_tol.is_finite() {
            if gap.abs() > rel_tol || !j.verified() {
                failures.push(format!(
                    "{what}: {} vs oracle {best} (rel {gap:.2e}, {}, verified {}, {:?})",
                    j.objective(),
                    j.status(),
                    j.verified(),
                    j.check
                ));
            }
        } else if j.objective() > j0 {
            failures.push(format!(
                "{what}: {} above the zero actions' {j0}",
                j.objective()
            ));
        }
    }
    failures
}

fn assert_none(kind: BackendKind, failures: Vec<String>) {
    assert!(
        failures.is_empty(),
        "{kind}: {} cases off:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn sqp_reaches_every_fine_step_optimum() {
    assert_none(BackendKind::SQP, check(BackendKind::SQP, 1e-6, 0));
}

#[test]
fn sqp_rti_repeated_reaches_every_fine_step_optimum() {
    assert_none(BackendKind::SQP_RTI, check(BackendKind::SQP_RTI, 1e-6, 300));
}

/// At N = 96 and 120 three cases end at L-BFGS's iteration limit (1000) within 1e-12 of the
/// optimum but with a stationarity measure of 1.1–2.1e-6, just above the scale-invariant test's
/// 1e-6 (the old test, ‖pg‖ ≤ 1e-6·(1 + |f|) with |f| ≈ 4000, passed them): they must verify
/// after warm restarts from their own point.
#[test]
fn lbfgs_reaches_every_fine_step_optimum() {
    assert_none(BackendKind::LBFGS, check(BackendKind::LBFGS, 1e-6, 3));
}

#[test]
fn panoc_reaches_every_fine_step_optimum() {
    assert_none(BackendKind::PANOC, check(BackendKind::PANOC, 1e-6, 0));
}

#[test]
fn nelder_mead_descends_and_stays_above_every_fine_step_optimum() {
    assert_none(
        BackendKind::NELDER_MEAD,
        check(BackendKind::NELDER_MEAD, f64::INFINITY, 0),
    );
}

#[test]
fn every_registered_backend_is_held_to_the_fine_step_oracle() {
    // a backend added to the registry must get a test above
    let held = [
        BackendKind::SQP,
        BackendKind::SQP_RTI,
        BackendKind::LBFGS,
        BackendKind::PANOC,
        BackendKind::NELDER_MEAD,
    ];
    for k in BackendKind::all() {
        assert!(held.contains(&k), "{k} is not held to the fine-step oracle");
    }
}
