//! Solving the actor problem of one problem file with one backend (`mpcrl solve`), repeated to
//! time it, through the one runner and judged by the harness.

use std::path::Path;

use serde::Serialize;

use crate::actor::Controller;
use crate::environment::{digest_path, FileDigest};
use crate::error::{HarnessError, InputError};
use crate::problem::{load_init, ProblemFile};
use crate::runner::{Outcome, SolveCounts, Status, Stepper, StepperOptions};
use crate::solvers::{BackendKind, Nlp, Verification};
use crate::stats::median;

/// The result of [`solve_file`] (the JSON form of `mpcrl solve --json`).
#[derive(Clone, Debug, Serialize)]
pub struct SolveOutput {
    /// The problem file as given.
    pub problem: String,
    /// The problem file's digest.
    pub problem_digest: FileDigest,
    /// Controller of the problem.
    pub controller: Controller,
    /// Backend.
    pub backend: BackendKind,
    /// How the backend handles the action bounds (from its settings).
    pub bounds_handling: String,
    /// Number of actions N.
    pub horizon_steps: usize,
    /// Objective at the returned actions, re-evaluated by the harness.
    pub objective: f64,
    /// The actions [v, ω] returned.
    pub actions: Vec<[f64; 2]>,
    /// The backend's claimed status (`converged`, `iteration-limit`, …).
    pub status: Status,
    /// The claim with its detail.
    pub status_detail: String,
    /// Whether the harness verified the last solve.
    pub verified: bool,
    /// The backend claimed convergence that the harness did not verify.
    pub claimed_not_verified: bool,
    /// The harness's check of the last solve.
    pub verification: Option<Verification>,
    /// The relative stationarity tolerance of the check.
    pub stationarity_tol: f64,
    /// Claimed statuses and verdicts over all `repeat` solves.
    pub solves: SolveCounts,
    /// Iterations of the last solve.
    pub iterations: u64,
    /// Cost evaluations of the last solve.
    pub cost_evals: u64,
    /// Gradient evaluations of the last solve.
    pub gradient_evals: u64,
    /// QP subproblems of the last solve (SQP backends; 0 otherwise).
    pub qp_solves: u64,
    /// Of those, solved by the stage-wise Riccati recursion (N ≥ `stagewise_min_stages`).
    pub qp_stagewise: u64,
    /// Of those, solved by Clarabel in the stage model's sparse form (when no active-set guess
    /// of the recursion passed).
    pub qp_sparse: u64,
    /// Of those, solved by the dense active-set step (the condensed Hessian).
    pub qp_reduced: u64,
    /// Projected-gradient norm at the returned actions (the harness's, unscaled: for reference).
    pub projected_gradient: f64,
    /// The harness's scale-invariant stationarity measure at the returned actions (the test).
    pub stationarity: f64,
    /// Median wall time of the solves [s].
    pub solve_time_s: f64,
    /// Number of solves.
    pub repeat: u32,
}

/// Solves the problem in `problem` with `backend` (default settings) `repeat` times (1 ..=
/// [`MAX_REPEAT`], else an error naming `repeat`), each from the initial actions in `init` (default all zeros), judges every solve with
/// the relative stationarity tolerance `tol`, and reports the last solve with the median time.
pub fn solve_file(
    problem: &Path,
    backend: BackendKind,
    repeat: u32,
    init: Option<&Path>,
    tol: f64,
) -> Result<SolveOutput, HarnessError> {
    let file = ProblemFile::load(problem)?;
    let problem_digest = digest_path(problem)?;
    let n = file.spec.horizon_steps;
    let x0 = match init {
        Some(path) => Some(load_init(path, n)?),
        None => None,
    };
    let origin = problem.display().to_string();
    solve_problem(&file, origin, problem_digest, backend, repeat, x0, tol)
}

/// Solves the problem file given as JSON `text` (`origin` names it in errors and the output),
/// as [`solve_file`] does; `x0` holds the 2N initial actions (default all zeros), checked here.
pub fn solve_text(
    origin: &str,
    text: &str,
    backend: BackendKind,
    repeat: u32,
    x0: Option<Vec<f64>>,
    tol: f64,
) -> Result<SolveOutput, HarnessError> {
    let raw = crate::input::parse_json(origin, text)?;
    let file = ProblemFile::validate(origin, raw)?;
    let digest = crate::environment::digest_bytes(origin, text.as_bytes());
    let dim = 2 * file.spec.horizon_steps;
    if let Some(x) = &x0 {
        if x.len() != dim {
            return Err(InputError::field(
                origin,
                "warm_start",
                format!("has {} values, expected 2·N = {dim}", x.len()),
            )
            .into());
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(InputError::field(
                origin,
                format!("warm_start[{i}]"),
                "is not a finite number",
            )
            .into());
        }
    }
    solve_problem(&file, origin.to_string(), digest, backend, repeat, x0, tol)
}

/// The most solves one call may repeat (`--repeat`, Python's `repeat`): each keeps its time.
pub const MAX_REPEAT: u32 = 100_000;

/// Solves a validated problem `repeat` times (1 ..= [`MAX_REPEAT`]) from `x0` (default zeros);
/// `origin` and `problem_digest` name it in the output.
fn solve_problem(
    file: &ProblemFile,
    origin: String,
    problem_digest: FileDigest,
    backend: BackendKind,
    repeat: u32,
    x0: Option<Vec<f64>>,
    tol: f64,
) -> Result<SolveOutput, HarnessError> {
    let tol = crate::solvers::stationarity::check_tol(tol)
        .map_err(|e| InputError::field(&origin, "tol", e))?;
    if !(1..=MAX_REPEAT).contains(&repeat) {
        return Err(InputError::field(
            &origin,
            "repeat",
            format!("must lie in 1 ..= {MAX_REPEAT}, got {repeat}"),
        )
        .into());
    }
    let p = file.problem();
    let n = p.horizon_steps();
    let x0 = x0.unwrap_or_else(|| vec![0.0; p.dim()]);
    let state = p.state();
    let opts = StepperOptions {
        tol,
        ..StepperOptions::defaults(backend)
    };
    let mut stepper = Stepper::with_problem(p, &opts)?;
    let mut times = Vec::with_capacity(repeat as usize);
    let mut solves = SolveCounts::default();
    let mut last = None;
    for _ in 0..repeat {
        let j = stepper.solve_from(state, &x0);
        times.push(j.time_s);
        solves.add(&j);
        last = Some(j);
    }
    let j = last.expect("repeat ≥ 1");
    let st = match &j.outcome {
        Outcome::Solved(st) => st.clone(),
        Outcome::NotRun(e) => {
            return Err(HarnessError::Solver {
                backend,
                cause: e.clone(),
            })
        }
    };
    Ok(SolveOutput {
        problem: origin,
        problem_digest,
        controller: file.spec.controller,
        backend,
        bounds_handling: stepper.bounds_handling().to_string(),
        horizon_steps: n,
        objective: j.objective(),
        actions: stepper.solution().chunks(2).map(|c| [c[0], c[1]]).collect(),
        status: j.status(),
        status_detail: st.status.to_string(),
        verified: j.verified(),
        claimed_not_verified: j.claimed_not_verified(),
        verification: j.check,
        stationarity_tol: tol,
        solves,
        iterations: st.iterations,
        cost_evals: st.cost_evals,
        gradient_evals: st.gradient_evals,
        qp_solves: st.extra.get(mpcrl_solvers::QP_SOLVES),
        qp_stagewise: st.extra.get(mpcrl_solvers::QP_STAGEWISE),
        qp_sparse: st.extra.get(mpcrl_solvers::QP_SPARSE),
        qp_reduced: st.extra.get(mpcrl_solvers::QP_REDUCED),
        projected_gradient: j.check.map_or(f64::NAN, |c| c.projected_gradient),
        stationarity: j.check.map_or(f64::NAN, |c| c.stationarity),
        solve_time_s: median(&times),
        repeat,
    })
}
