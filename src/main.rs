//! The `mpcrl` command line.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use mpcrl::actor::Controller;
use mpcrl::cost::Features;
use mpcrl::episode::{self, CriticInit, RawEpisode};
use mpcrl::model::Profile;
use mpcrl::problem::{load_init, ProblemFile};
use mpcrl::solvers::{make_backend, BackendKind, BackendSettings, Nlp};
use mpcrl::stats::median;
use serde::Serialize;

#[derive(Parser)]
#[command(
    name = "mpcrl",
    version,
    about = "Benchmark harness for MPC, RQL and SQL actors of a differential-drive robot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve one actor problem from a problem file.
    Solve(SolveArgs),
    /// Run one closed-loop episode on the model plant.
    Episode(Box<EpisodeArgs>),
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum BackendArg {
    Sqp,
    Lbfgs,
    NelderMead,
}

impl From<BackendArg> for BackendKind {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Sqp => BackendKind::Sqp,
            BackendArg::Lbfgs => BackendKind::Lbfgs,
            BackendArg::NelderMead => BackendKind::NelderMead,
        }
    }
}

#[derive(Args)]
struct SolveArgs {
    /// Problem file (JSON, the form of ../shared/oracle/README.md).
    #[arg(long)]
    problem: PathBuf,
    /// Backend.
    #[arg(long, value_enum)]
    backend: BackendArg,
    /// Solve K times and report the median solve time.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    repeat: u32,
    /// Initial actions ([[v, ω], …]); default all zeros.
    #[arg(long)]
    init: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// A comma-separated list of numbers.
#[derive(Clone, Debug)]
struct Nums(Vec<f64>);

fn list<const N: usize>(s: &str) -> Result<Nums, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{p}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    if v.len() != N {
        return Err(format!(
            "expected {N} comma-separated numbers, got {}",
            v.len()
        ));
    }
    Ok(Nums(v))
}

#[derive(Args)]
struct EpisodeArgs {
    /// TOML file with the same settings (command-line flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Controller.
    #[arg(long, value_enum)]
    controller: Option<Controller>,
    /// Backend.
    #[arg(long, value_enum)]
    backend: Option<BackendArg>,
    /// Number of actions N.
    #[arg(long)]
    horizon_steps: Option<u32>,
    /// Horizon in seconds (instead of --horizon-steps).
    #[arg(long, allow_hyphen_values = true)]
    horizon: Option<f64>,
    /// Control period [s] (default 0.1).
    #[arg(long, allow_hyphen_values = true)]
    dt: Option<f64>,
    /// Euler prediction step [s] (default: dt).
    #[arg(long, allow_hyphen_values = true)]
    pred_step: Option<f64>,
    /// Running-cost weights on x, y, θ, v, ω (default 1,10,1,0,0).
    #[arg(long, allow_hyphen_values = true, value_parser = list::<5>)]
    weights: Option<Nums>,
    /// Discount factor γ (default 1).
    #[arg(long, allow_hyphen_values = true)]
    gamma: Option<f64>,
    /// Start pose X,Y,THETA, world frame (default -2,-2,0).
    #[arg(long, allow_hyphen_values = true, value_parser = list::<3>)]
    start: Option<Nums>,
    /// Goal pose X,Y,THETA, world frame (default 0,0,0).
    #[arg(long, allow_hyphen_values = true, value_parser = list::<3>)]
    goal: Option<Nums>,
    /// Episode length [s] (default 20).
    #[arg(long, allow_hyphen_values = true)]
    duration: Option<f64>,
    /// Robot limit profile (default paper).
    #[arg(long, value_enum)]
    profile: Option<Profile>,
    /// Seed of the measurement noise.
    #[arg(long)]
    seed: Option<u64>,
    /// Measurement noise standard deviations POSITION,HEADING [m, rad] (default 0,0).
    #[arg(long, allow_hyphen_values = true, value_parser = list::<2>)]
    noise_std: Option<Nums>,
    /// Actuator time constant [s] (default 0: none).
    #[arg(long, allow_hyphen_values = true)]
    actuator_lag: Option<f64>,
    /// Critic replay buffer size M (default 10).
    #[arg(long)]
    critic_buffer: Option<usize>,
    /// Critic features (default quadratic).
    #[arg(long, value_enum)]
    critic_features: Option<Features>,
    /// Critic update period in control steps (default 1).
    #[arg(long)]
    critic_period: Option<usize>,
    /// Ridge toward the previous critic weights (default 100).
    #[arg(long, allow_hyphen_values = true)]
    critic_ridge: Option<f64>,
    /// Initial critic weights (default running-cost).
    #[arg(long, value_enum)]
    critic_init: Option<CriticInit>,
    /// Print JSON (with the per-step records).
    #[arg(long)]
    json: bool,
}

impl EpisodeArgs {
    fn raw(&self) -> RawEpisode {
        RawEpisode {
            controller: self.controller,
            backend: self.backend.map(Into::into),
            horizon_steps: self.horizon_steps.map(f64::from),
            horizon: self.horizon,
            dt: self.dt,
            pred_step: self.pred_step,
            weights: self.weights.clone().map(|n| n.0),
            gamma: self.gamma,
            start: self.start.clone().map(|n| n.0),
            goal: self.goal.clone().map(|n| n.0),
            duration: self.duration,
            profile: self.profile,
            seed: self.seed,
            noise_std: self.noise_std.clone().map(|n| n.0),
            actuator_lag: self.actuator_lag,
            critic_buffer: self.critic_buffer,
            critic_features: self.critic_features,
            critic_period: self.critic_period,
            critic_ridge: self.critic_ridge,
            critic_init: self.critic_init,
        }
    }
}

#[derive(Serialize)]
struct SolveOutput {
    problem: String,
    controller: Controller,
    backend: BackendKind,
    bounds_handling: String,
    horizon_steps: usize,
    objective: f64,
    actions: Vec<[f64; 2]>,
    status: String,
    status_detail: String,
    iterations: u64,
    cost_evals: u64,
    gradient_evals: u64,
    projected_gradient: f64,
    solve_time_s: f64,
    repeat: u32,
}

fn solve(args: &SolveArgs) -> Result<()> {
    let file = ProblemFile::load(&args.problem)?;
    let p = file.problem();
    let n = p.horizon_steps();
    let x0 = match &args.init {
        Some(path) => load_init(path, n)?,
        None => vec![0.0; p.dim()],
    };
    let kind: BackendKind = args.backend.into();
    let mut backend = make_backend(&BackendSettings::default_for(kind))?;
    let mut x = vec![0.0; p.dim()];
    let mut times = Vec::with_capacity(args.repeat as usize);
    let mut stats = None;
    for _ in 0..args.repeat {
        let t0 = Instant::now();
        let st = backend
            .solve(&p, &x0, &mut x)
            .context("solver could not run")?;
        times.push(t0.elapsed().as_secs_f64());
        stats = Some(st);
    }
    let st = stats.expect("repeat ≥ 1");
    let out = SolveOutput {
        problem: args.problem.display().to_string(),
        controller: file.spec.controller,
        backend: kind,
        bounds_handling: backend.bounds_handling().to_string(),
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
        repeat: args.repeat,
    };
    debug_assert!((p.cost(&x) - out.objective).abs() <= 1e-9 * (1.0 + out.objective.abs()));
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "problem      {} ({} N={}, backend {})",
            out.problem, out.controller, n, kind
        );
        println!("objective    {:.12}", out.objective);
        println!(
            "status       {} ({} iterations, {} cost / {} gradient evaluations)",
            out.status_detail, out.iterations, out.cost_evals, out.gradient_evals
        );
        println!("proj. grad.  {:.3e}", out.projected_gradient);
        println!(
            "solve_time_s {:.6e} (median of {})",
            out.solve_time_s, out.repeat
        );
        println!("actions      [v, omega]");
        for (k, a) in out.actions.iter().enumerate() {
            println!("  u{k:<3} {:+.6} {:+.6}", a[0], a[1]);
        }
    }
    Ok(())
}

fn run_episode(args: &EpisodeArgs) -> Result<()> {
    let (base, origin) = match &args.config {
        Some(path) => (RawEpisode::load(path)?, path.display().to_string()),
        None => (RawEpisode::default(), "command line".to_string()),
    };
    let cfg = base.overlay(args.raw()).validate(&origin)?;
    let res = episode::run(&cfg)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&res)?);
    } else {
        let c = &res.config;
        println!(
            "episode           {} / {} N={} (h {} s, dt {} s), profile {}, start {:?} -> goal {:?}",
            c.controller, c.backend, c.horizon_steps, c.pred_step, c.dt, c.profile, c.start, c.goal
        );
        println!("steps             {}", res.steps);
        println!("accumulated_cost  {:.6}", res.accumulated_cost);
        println!(
            "final_state       [{:+.4}, {:+.4}, {:+.4}] (goal frame)",
            res.final_state[0], res.final_state[1], res.final_state[2]
        );
        println!("final_distance    {:.4} m", res.final_distance);
        let l = &res.latency_s;
        println!(
            "latency_s         median {:.3e}  p95 {:.3e}  p99 {:.3e}  max {:.3e}",
            l.median, l.p95, l.p99, l.max
        );
        let counts: Vec<String> = res
            .status_counts
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        println!(
            "status            {}; fallbacks {}",
            counts.join(", "),
            res.fallbacks
        );
        if let Some(cr) = &res.critic {
            println!(
                "critic            {} updates, {} rejected, last TD rms {:?}",
                cr.updates, cr.rejected, cr.td_rms_last
            );
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Solve(a) => solve(a),
        Command::Episode(a) => run_episode(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
