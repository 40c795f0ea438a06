//! Solving the actor problem of one problem file with one backend (`mpcrl solve`), repeated to
//! time it.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::actor::Controller;
use crate::problem::{load_init, InputError, ProblemFile};
use crate::solvers::{make_backend, BackendKind, BackendSettings, Nlp, SolverError};
use crate::stats::median;

/// The result of [`solve_file`] (the JSON form of `mpcrl solve --json`).
#[derive(Clone, Debug, Serialize)]
pub struct SolveOutput {
    /// The problem file as given.
    pub problem: String,
    /// Controller of the problem.
    pub controller: Controller,
    /// Backend.
    pub backend: BackendKind,
    /// How the backend handles the action bounds.
    pub bounds_handling: String,
    /// Number of actions N.
    pub horizon_steps: usize,
    /// Objective at the solution.
    pub objective: f64,
    /// The actions [v, ω] of the solution.
    pub actions: Vec<[f64; 2]>,
    /// Status label.
    pub status: String,
    /// Status with its detail.
    pub status_detail: String,
    /// Iterations of the last solve.
    pub iterations: u64,
    /// Cost evaluations of the last solve.
    pub cost_evals: u64,
    /// Gradient evaluations of the last solve.
    pub gradient_evals: u64,
    /// Projected-gradient norm at the solution.
    pub projected_gradient: f64,
    /// Median wall time of the solves [s].
    pub solve_time_s: f64,
    /// Number of solves.
    pub repeat: u32,
}

/// Why [`solve_file`] gave no result.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    /// The problem or initial-actions file is bad.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The backend could not be built.
    #[error(transparent)]
    Backend(#[from] SolverError),
    /// The backend could not run on the problem.
    #[error("solver could not run")]
    Run(#[source] SolverError),
}

/// Solves the problem in `problem` with `backend` (default settings) `repeat` times (at least
/// once), each from the initial actions in `init` (default all zeros), and reports the last solve
/// with the median solve time.
pub fn solve_file(
    problem: &Path,
    backend: BackendKind,
    repeat: u32,
    init: Option<&Path>,
) -> Result<SolveOutput, SolveError> {
    let file = ProblemFile::load(problem)?;
    let p = file.problem();
    let n = p.horizon_steps();
    let x0 = match init {
        Some(path) => load_init(path, n)?,
        None => vec![0.0; p.dim()],
    };
    let mut solver = make_backend(&BackendSettings::default_for(backend))?;
    let mut x = vec![0.0; p.dim()];
    let repeat = repeat.max(1);
    let mut times = Vec::with_capacity(repeat as usize);
    let mut stats = None;
    for _ in 0..repeat {
        let t0 = Instant::now();
        let st = solver.solve(&p, &x0, &mut x).map_err(SolveError::Run)?;
        times.push(t0.elapsed().as_secs_f64());
        stats = Some(st);
    }
    let st = stats.expect("repeat ≥ 1");
    let out = SolveOutput {
        problem: problem.display().to_string(),
        controller: file.spec.controller,
        backend,
        bounds_handling: solver.bounds_handling().to_string(),
        horizon_steps: n,
        objective: st.objective,
        actions: x.chunks(2).map(|c| [c[0], c[1]]).collect(),
        status: st.status.label().to_string(),
        status_detail: st.status.to_string(),
        iterations: st.iterations,
        cost_evals: st.cost_evals,
        gradient_evals: st.gradient_evals,
        projected_gradient: st.projected_gradient,
        solve_time_s: median(&times),
        repeat,
    };
    debug_assert!((p.cost(&x) - out.objective).abs() <= 1e-9 * (1.0 + out.objective.abs()));
    Ok(out)
}
