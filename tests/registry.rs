//! A backend added from outside the solver crate: a toy projected-gradient method with its own
//! typed settings, registered by one line ([`register`]), then run through a solve, an episode,
//! an experiment file's `[backend.toy]` table and the bench, with no change to the harness.

use std::path::Path;
use std::sync::OnceLock;

use mpcrl::actor::Controller;
use mpcrl::episode::RawEpisode;
use mpcrl::solvers::{
    check_problem, register, Backend, BackendKind, BackendSettings, Entry, Nlp, SolveStats,
    SolveStatus, SolverError,
};
use serde::{Deserialize, Serialize};

/// The toy's settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ToySettings {
    /// Iteration limit.
    max_iter: u64,
    /// Stopping test (its own, judged by the harness): projected gradient ≤ tol · (1 + |f|).
    tol: f64,
}

impl Default for ToySettings {
    fn default() -> Self {
        ToySettings {
            max_iter: 200,
            tol: 1e-9,
        }
    }
}

/// Projected gradient descent with Armijo backtracking.
struct Toy {
    s: ToySettings,
    g: Vec<f64>,
    trial: Vec<f64>,
}

impl Toy {
    fn new(s: ToySettings) -> Result<Self, SolverError> {
        if !(s.tol.is_finite() && s.tol > 0.0) {
            return Err(SolverError::Settings {
                field: "tol",
                reason: format!("must be > 0, got {}", s.tol),
            });
        }
        Ok(Toy {
            s,
            g: Vec::new(),
            trial: Vec::new(),
        })
    }
}

fn project(nlp: &dyn Nlp, x: &mut [f64]) {
    for ((v, lo), hi) in x.iter_mut().zip(nlp.lower()).zip(nlp.upper()) {
        *v = v.clamp(*lo, *hi);
    }
}

impl Backend for Toy {
    fn set_time_limit(&mut self, _limit: Option<std::time::Duration>) {}

    fn solve(
        &mut self,
        nlp: &dyn Nlp,
        x0: &[f64],
        x: &mut [f64],
    ) -> Result<SolveStats, SolverError> {
        check_problem(nlp, x0, x)?;
        let n = nlp.dim();
        self.g.resize(n, 0.0);
        self.trial.resize(n, 0.0);
        x.copy_from_slice(x0);
        project(nlp, x);
        let mut evals = 1;
        let mut f = nlp.cost_gradient(x, &mut self.g);
        let mut step = 1.0;
        let mut iterations = 0;
        let mut status = SolveStatus::IterationLimit;
        let mut pg = f64::INFINITY;
        while iterations < self.s.max_iter {
            pg = mpcrl::solvers::projected_gradient_norm(x, &self.g, nlp.lower(), nlp.upper());
            if pg <= self.s.tol * (1.0 + f.abs()) {
                status = SolveStatus::Converged;
                break;
            }
            iterations += 1;
            step *= 2.0;
            loop {
                for ((t, xi), gi) in self.trial.iter_mut().zip(&*x).zip(&self.g) {
                    *t = xi - step * gi;
                }
                project(nlp, &mut self.trial);
                let ft = nlp.cost(&self.trial);
                evals += 1;
                let decrease: f64 = (0..n).map(|i| self.g[i] * (x[i] - self.trial[i])).sum();
                if ft <= f - 1e-4 * decrease || step < 1e-16 {
                    break;
                }
                step *= 0.5;
            }
            if step < 1e-16 {
                break;
            }
            x.copy_from_slice(&self.trial);
            f = nlp.cost_gradient(x, &mut self.g);
            evals += 1;
        }
        Ok(SolveStats {
            status,
            objective: f,
            projected_gradient: pg,
            iterations,
            cost_evals: evals,
            gradient_evals: iterations + 1,
            hessian_evals: 0,
            extra: Default::default(),
        })
    }
}

/// The toy's key: the one registry line.
fn toy() -> BackendKind {
    static KIND: OnceLock<BackendKind> = OnceLock::new();
    *KIND.get_or_init(|| {
        register(
            Entry::new(
                "toy",
                "projected gradient descent (a test backend)",
                ToySettings::default(),
                |s| Ok(Box::new(Toy::new(s)?)),
                |_| "projection onto the box (toy)".into(),
            )
            .tolerance_setting("tol"),
        )
        .unwrap()
    })
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_toy_is_a_backend_by_name_with_typed_settings() {
    let k = toy();
    assert_eq!("toy".parse::<BackendKind>(), Ok(k));
    assert!(BackendKind::all().contains(&k));
    assert!(register(Entry::new(
        "toy",
        "again",
        ToySettings::default(),
        |s| Ok(Box::new(Toy::new(s)?)),
        |_| String::new()
    ))
    .is_err());
    let s = BackendSettings::default_for(k);
    assert_eq!(s.bounds_handling(), "projection onto the box (toy)");
    let text = serde_json::to_string(&s).unwrap();
    assert!(text.contains("\"backend\":\"toy\""), "{text}");
    let back: BackendSettings = serde_json::from_str(&text).unwrap();
    assert_eq!(back, s);
    // a bad value is refused by the toy's own constructor, an unknown field by its type
    assert!(s.with("tol", (-1.0).into()).unwrap().build().is_err());
    assert!(s
        .with("tolerance", 1.0.into())
        .unwrap_err()
        .contains("tolerance"));
}

#[test]
fn the_toy_solves_a_problem_file_and_the_harness_judges_it() {
    let k = toy();
    let out = mpcrl::solve::solve_file(
        &root().join("examples/problems/mpc_n12.json"),
        k,
        1,
        None,
        1e-6,
    )
    .unwrap();
    assert_eq!(out.backend, k);
    assert_eq!(out.bounds_handling, "projection onto the box (toy)");
    assert!(out.objective.is_finite());
    // the harness re-evaluates the toy's point: the claimed objective is the true one there
    let v = out.verification.expect("a verification");
    assert!(v.objective_matches, "{v:?}");
    assert_eq!(
        out.verified,
        v.verified && out.status.to_string() != "failed"
    );
}

#[test]
fn the_toy_runs_an_episode_and_an_experiment_table() {
    let k = toy();
    let raw = RawEpisode {
        controller: Some(Controller::Mpc),
        backend: Some(k),
        horizon_steps: Some(4.0),
        start: Some(vec![-1.0, -1.0, 0.0]),
        duration: Some(2.0),
        ..Default::default()
    };
    let cfg = raw.validate("toy episode").unwrap();
    let r = mpcrl::episode::run(&cfg).unwrap();
    assert_eq!(r.steps, 20);
    assert_eq!(r.bounds_handling, "projection onto the box (toy)");
    assert_eq!(r.solves.solves, 20);
    assert!(r.accumulated_cost.is_finite() && r.accumulated_cost > 0.0);
    // the distance to the goal shrinks under the toy's actions
    assert!(r.final_distance < 2f64.sqrt(), "{}", r.final_distance);

    // an experiment file sets the toy's settings by its table; a bad field is named
    let text = mpcrl::config::PAPER_TOML
        .replace(
            "backends = [\"sqp\", \"sqp-rti\", \"lbfgs\", \"nelder-mead\", \"panoc\"]",
            "backends = [\"toy\"]",
        )
        .replace(
            "pretrained_backends = [\"sqp\"]",
            "pretrained_backends = [\"toy\"]",
        );
    assert!(text.contains("[\"toy\"]"));
    let good = format!("{text}\n[backend.toy]\nmax_iter = 7\n");
    let c = mpcrl::config::ExperimentConfig::parse("toy.toml", &good).unwrap();
    let s = c.backend_settings(k).unwrap();
    assert_eq!(s.get("max_iter"), Some(&7.into()));
    let bad = format!("{text}\n[backend.toy]\nmax_itr = 7\n");
    let e = mpcrl::config::ExperimentConfig::parse("toy.toml", &bad).unwrap_err();
    assert!(
        e.to_string().contains("backend.toy") && e.to_string().contains("max_itr"),
        "{e}"
    );
}

#[test]
fn the_toy_runs_through_the_bench() {
    let k = toy();
    let cases = mpcrl::bench::default_cases();
    if cases.is_none() {
        assert!(std::env::var_os("CI").is_none(), "CI must have ../shared");
        eprintln!("skipped the oracle part: ../shared/oracle/cases.json not found");
    }
    let b = mpcrl::bench::run(&mpcrl::bench::BenchOptions {
        cases: cases.as_deref(),
        repeat: 1,
        scaling_ns: &[2, 4],
        backends: vec![k, BackendKind::SQP],
        closed_loop: false,
        fine: None,
        peers: &[],
        require_peers: false,
    })
    .unwrap();
    let row = b.targets.iter().find(|t| t.backend == Some(k)).unwrap();
    let measured = row.value.unwrap();
    assert!(measured > 0.0 && row.solves.as_ref().unwrap().solves > 0);
    // at most 200 iterations of about a microsecond: fast enough for the passes and the sweep
    assert!(measured <= mpcrl::bench::SLOW_STEP_S, "{measured}");
    assert!(b.scaling.iter().all(|p| p.latency_s.contains_key(&k)));
    assert!(b.exponents.contains_key("toy"));
    if cases.is_some() {
        assert!(b.case_solves.contains_key(&k));
        assert!(b.cases.iter().all(|c| c.verified.contains_key(&k)));
        // the toy names its stopping tolerance: it has a matched row like L-BFGS and PANOC
        assert!(
            b.long_horizon.matched.contains_key(&k),
            "{:?}",
            b.long_horizon.matched
        );
    }
    let md = mpcrl::bench::markdown(&b, None);
    assert!(md.contains("toy per step"), "{md}");
}

/// Nelder–Mead's own stopping test (the simplex's spread below `sd_tol`) is not a stationarity
/// test: stopping there is reported as its claim, `converged`, and the harness's verification,
/// not the backend, finds the point not stationary and counts the solve as a failure.
#[test]
fn nelder_mead_stopping_at_its_own_test_is_its_claim_and_the_harness_judges_it() {
    use mpcrl::runner::{Status, Stepper, StepperOptions};
    use mpcrl::solvers::NelderMeadSettings;
    let spec = mpcrl::bench::spec(Controller::Mpc, 12);
    let problem = mpcrl::actor::ActorProblem::new(spec, [-2.0, -2.0, 0.0]);
    let loose = NelderMeadSettings {
        sd_tol: 1e-2,
        restarts: 0,
        ..NelderMeadSettings::default()
    };
    let opts = StepperOptions {
        settings: BackendSettings::of(BackendKind::NELDER_MEAD, &loose).unwrap(),
        ..StepperOptions::defaults(BackendKind::NELDER_MEAD)
    };
    let state = problem.state();
    let dim = mpcrl::solvers::Nlp::dim(&problem);
    let mut st = Stepper::with_problem(problem, &opts).unwrap();
    let j = st.solve_from(state, &vec![0.0; dim]);
    // the claim is the backend's own
    assert_eq!(j.status(), Status::Converged, "{j:?}");
    // the harness re-evaluates the point: the objective matches, the gradient does not vanish
    let v = j.check.expect("a verification");
    assert!(v.objective_matches && !v.stationary, "{v:?}");
    assert!(j.claimed_not_verified() && j.is_failure() && j.usable());
}
