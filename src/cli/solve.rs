//! `mpcrl solve`: one actor problem from a problem file.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use mpcrl::solvers::BackendKind;

use super::backend;

#[derive(Args)]
pub struct SolveArgs {
    /// Problem file (JSON, the form of ../shared/oracle/README.md).
    #[arg(long)]
    problem: PathBuf,
    /// Backend.
    #[arg(long, value_parser = backend())]
    backend: BackendKind,
    /// Solve K times and report the median solve time (K at most 100000).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=mpcrl::solve::MAX_REPEAT as i64))]
    repeat: u32,
    /// Initial actions ([[v, ω], …]); default all zeros.
    #[arg(long)]
    init: Option<PathBuf>,
    /// The harness's stationarity tolerance, in (0, 1e-2]: a solve is verified when the
    /// scale-invariant stationarity measure ‖P(u − ∇J/σ̂) − u‖∞ (σ̂ the problem's gradient
    /// scale) is at most TOL (and the point is finite, in bounds, its objective re-evaluated).
    #[arg(long, default_value_t = mpcrl::runner::DEFAULT_STATIONARITY_TOL, value_parser = super::stationarity_tol)]
    tol: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Solves the problem and prints the solution, its status and the median solve time (or JSON).
pub fn exec(args: &SolveArgs) -> Result<()> {
    let out = mpcrl::solve::solve_file(
        &args.problem,
        args.backend,
        args.repeat,
        args.init.as_deref(),
        args.tol,
    )?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "problem      {} ({} N={}, backend {})",
            out.problem, out.controller, out.horizon_steps, out.backend
        );
        println!("objective    {:.12}", out.objective);
        println!(
            "status       {} ({} iterations, {} cost / {} gradient evaluations)",
            out.status_detail, out.iterations, out.cost_evals, out.gradient_evals
        );
        println!(
            "verified     {} (stationarity {:.3e}, tolerance {:e}; projected gradient {:.3e})",
            if out.verified { "yes" } else { "no" },
            out.stationarity,
            out.stationarity_tol,
            out.projected_gradient
        );
        println!(
            "solve_time_s {:.6e} (median of {})",
            out.solve_time_s, out.repeat
        );
        println!("actions      [v, omega]");
        for (k, a) in out.actions.iter().enumerate() {
            println!("  u{k:<3} {:+.6} {:+.6}", a[0], a[1]);
        }
    }
    // a solve with no usable objective is a failure, not a result (exit 1)
    if !out.objective.is_finite() || out.actions.iter().flatten().any(|v| !v.is_finite()) {
        anyhow::bail!(
            "{}: backend {} returned no finite solution (status {})",
            out.problem,
            out.backend,
            out.status_detail
        );
    }
    Ok(())
}
