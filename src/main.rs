//! The `mpcrl` command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use mpcrl::actor::Controller;
use mpcrl::cost::Features;
use mpcrl::dataset::Format;
use mpcrl::dataset::{prepare, LoadOptions, PrepareOptions, QualityLimits};
use mpcrl::episode::{self, CriticInit, RawEpisode};
use mpcrl::model::Profile;
use mpcrl::problem::{load_init, ProblemFile};
use mpcrl::replay::Goal;
use mpcrl::solvers::{BackendKind, Nlp};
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
    /// Logged trajectories: inspect one, or record a simulated one.
    #[command(subcommand)]
    Dataset(DatasetCommand),
    /// Solve the actor problem at every logged state with one or more backends.
    Replay(Box<ReplayArgs>),
    /// The TD critic.
    #[command(subcommand)]
    Critic(CriticCommand),
    /// Run an experiment (default: the paper's protocol) and write its report and figures.
    Run(RunArgs),
    /// Reports: Markdown summary, comparison of two.
    #[command(subcommand)]
    Report(ReportCommand),
    /// Measure the latency targets: cost+gradient, warm per-step solves, critic update, cold
    /// oracle cases, growth with N.
    Bench(BenchArgs),
    /// Run the protocol for each horizon: cost against latency, Pareto front, recommendation.
    Tune(TuneArgs),
}

/// A range `A:B:STEP` or a list `A,B,…`.
fn range_or_list(s: &str) -> Result<Vec<f64>, String> {
    let num = |p: &str| {
        p.trim()
            .parse::<f64>()
            .map_err(|_| format!("`{p}` is not a number"))
    };
    let v: Vec<f64> = if s.contains(':') {
        let parts: Vec<&str> = s.split(':').collect();
        if parts.len() != 3 {
            return Err("expected A:B:STEP".into());
        }
        let (a, b, st) = (num(parts[0])?, num(parts[1])?, num(parts[2])?);
        if !(st > 0.0 && a > 0.0 && b >= a && (b - a) / st <= 1000.0) {
            return Err("need 0 < A ≤ B and STEP > 0 (at most 1000 values)".into());
        }
        let n = ((b - a) / st + 1e-9).floor() as usize;
        (0..=n)
            .map(|k| ((a + k as f64 * st) * 1e9).round() / 1e9)
            .collect()
    } else {
        s.split(',').map(num).collect::<Result<_, _>>()?
    };
    if v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return Err("values must be finite and > 0".into());
    }
    Ok(v)
}

#[derive(Args)]
struct TuneArgs {
    /// Horizons [s]: A:B:STEP or a list.
    #[arg(long, default_value = "0.2:1.2:0.1", value_parser = range_or_list)]
    horizons: std::vec::Vec<f64>,
    /// Prediction steps [s]: a list or A:B:STEP (default: the experiment's).
    #[arg(long, value_parser = range_or_list)]
    pred_steps: Option<std::vec::Vec<f64>>,
    /// Budget on the p95 per-step latency [s] (default: the control period).
    #[arg(long)]
    latency_budget: Option<f64>,
    /// Experiment file (default: experiments/tune.toml, embedded).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "reports/tune")]
    out: PathBuf,
    /// Parallel episodes.
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only shard I of N of every horizon's episodes (1-based).
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
}

#[derive(Args)]
struct BenchArgs {
    /// Oracle cases (default ../shared/oracle/cases.json when present).
    #[arg(long)]
    cases: Option<PathBuf>,
    /// IPOPT's measured medians per case (JSON {"case index": seconds}, from benches/peers).
    #[arg(long)]
    ipopt: Option<PathBuf>,
    /// Cold solves per case and backend.
    #[arg(long, default_value_t = 20)]
    repeat: usize,
    /// Horizons of the growth sweep, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "2,4,8,12,16,24,32,48")]
    ns: Vec<usize>,
    /// Output folder (bench.json, bench.md, scaling.svg).
    #[arg(long, default_value = "reports/bench")]
    out: PathBuf,
}

#[derive(Args)]
struct RunArgs {
    /// Experiment file (TOML); default: the embedded experiments/paper.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder (default reports/<name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Parallel episodes (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// No progress bar, one summary line.
    #[arg(long)]
    quiet: bool,
    /// Run only shard I of N (1-based, e.g. 2/8); merge the shards with `mpcrl report merge`.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s.split_once('/').ok_or("expected I/N, e.g. 1/4")?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| "I is not a number")?,
        n.trim().parse().map_err(|_| "N is not a number")?,
    );
    if n == 0 || i == 0 || i > n {
        return Err(format!("shard {i}/{n}: need 1 ≤ I ≤ N"));
    }
    Ok((i - 1, n))
}

#[derive(Subcommand)]
enum ReportCommand {
    /// Markdown tables of a report (DIR/report.json).
    Summarize {
        /// Report folder or file.
        dir: PathBuf,
    },
    /// Merge the episode files of sharded runs (`mpcrl run --shard I/N`) and write the full report.
    Merge {
        /// Experiment file the shards ran (default: the embedded paper.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output folder of the merged report.
        #[arg(long)]
        out: PathBuf,
        /// Parallel work for probes and replays.
        #[arg(long)]
        jobs: Option<usize>,
        /// The shards' output folders.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
    /// Latency ratios, cost differences and new failures of report B against report A.
    Compare {
        /// Baseline report.
        a: PathBuf,
        /// New report.
        b: PathBuf,
        /// Exit with status 1 when B has new failures or misses groups of A.
        #[arg(long)]
        fail_on_regression: bool,
    },
}

#[derive(Subcommand)]
enum DatasetCommand {
    /// Format, samples, duration, rate, fields and quality findings of a recording.
    Inspect(InspectArgs),
    /// Record a simulated dataset (model plant with noise and lag) with a manifest.
    Simulate(Box<SimulateArgs>),
}

#[derive(Args)]
struct SimulateArgs {
    /// Output folder (gets states.csv and manifest.json).
    #[arg(short, long)]
    output: PathBuf,
    /// Episode settings; defaults: mpc, sqp, N 12, h 0.2 s, 30 s, noise 0.005 m / 0.01 rad, lag 0.1 s, seed 1.
    #[command(flatten)]
    episode: EpisodeArgs,
}

#[derive(Subcommand)]
enum CriticCommand {
    /// Fit the TD critic offline on logged transitions (state, logged command, next state).
    Fit(FitArgs),
}

#[derive(Args, Clone)]
struct ReadArgs {
    /// Force a format instead of detecting it.
    #[arg(long, value_enum)]
    format: Option<Format>,
    /// For a zip holding several bags: the bag's folder name.
    #[arg(long)]
    member: Option<String>,
    /// Remove isolated outlier samples.
    #[arg(long)]
    drop_outliers: bool,
    /// Split the recording into segments at gaps.
    #[arg(long)]
    split_at_gaps: bool,
    /// A time step longer than this is a gap [s].
    #[arg(long, default_value_t = 0.5)]
    gap: f64,
}

impl ReadArgs {
    fn options(&self) -> Result<PrepareOptions> {
        if !(self.gap.is_finite() && self.gap > 0.0) {
            anyhow::bail!(
                "invalid value for --gap: must be a finite number > 0, got {}",
                self.gap
            );
        }
        Ok(PrepareOptions {
            load: LoadOptions {
                format: self.format,
                member: self.member.clone(),
            },
            drop_outliers: self.drop_outliers,
            split_at_gaps: self.split_at_gaps,
            limits: QualityLimits {
                gap_s: self.gap,
                ..QualityLimits::default()
            },
        })
    }
}

#[derive(Args)]
struct InspectArgs {
    /// Recording: a CSV, a ROS 2 bag folder, .db3 or zip, a ROS 1 CSV export, a Waffle log.
    path: PathBuf,
    #[command(flatten)]
    read: ReadArgs,
    /// Controller period for the resampled sample count [s].
    #[arg(long, default_value_t = 0.1)]
    dt: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ReplayArgs {
    /// Recording to replay.
    #[arg(long)]
    dataset: PathBuf,
    #[command(flatten)]
    read: ReadArgs,
    /// Goal pose X,Y,THETA (odometry frame), or `final`: the recording's last pose.
    #[arg(long, allow_hyphen_values = true, default_value = "final", value_parser = mpcrl::replay::parse_goal)]
    goal: Goal,
    /// Controller.
    #[arg(long, value_enum)]
    controller: Controller,
    /// Backends, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', required = true)]
    backend: Vec<BackendArg>,
    /// Number of actions N.
    #[arg(long)]
    horizon_steps: u32,
    /// Controller period: the recording is resampled to it [s].
    #[arg(long, default_value_t = 0.1)]
    dt: f64,
    /// Euler prediction step [s] (default: dt).
    #[arg(long)]
    pred_step: Option<f64>,
    /// Running-cost weights (default 1,10,1,0,0).
    #[arg(long, allow_hyphen_values = true, value_parser = list::<5>)]
    weights: Option<Nums>,
    /// Discount factor.
    #[arg(long, default_value_t = 1.0)]
    gamma: f64,
    /// Robot limit profile.
    #[arg(long, value_enum, default_value = "paper")]
    profile: Profile,
    /// Critic file for RQL/SQL (default Q̂ = ρ).
    #[arg(long)]
    critic: Option<PathBuf>,
    /// Replay at most this many states.
    #[arg(long)]
    max_steps: Option<usize>,
    /// Print JSON (with every state).
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct FitArgs {
    /// Recordings, comma-separated; a folder that is not a bag stands for every file in it.
    #[arg(long, value_delimiter = ',', required = true)]
    dataset: Vec<PathBuf>,
    #[command(flatten)]
    read: ReadArgs,
    /// Goal pose X,Y,THETA for every recording, or `final` (each recording's last pose).
    #[arg(long, allow_hyphen_values = true, default_value = "final", value_parser = mpcrl::replay::parse_goal)]
    goal: Goal,
    /// Features.
    #[arg(long, value_enum, default_value = "quadratic")]
    features: Features,
    /// Running-cost weights (default 1,10,1,0,0).
    #[arg(long, allow_hyphen_values = true, value_parser = list::<5>)]
    weights: Option<Nums>,
    /// Discount factor of the TD target (with 1 the fit on the Waffle runs does not settle).
    #[arg(long, default_value_t = 0.95)]
    gamma: f64,
    /// Controller period: recordings are resampled to it [s].
    #[arg(long, default_value_t = 0.1)]
    dt: f64,
    /// Ridge toward the previous sweep, relative to the mean feature energy.
    #[arg(long, default_value_t = 1e-6)]
    ridge: f64,
    /// Most value-iteration sweeps.
    #[arg(long, default_value_t = 5000)]
    max_sweeps: usize,
    /// Output file.
    #[arg(short, long)]
    output: PathBuf,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum BackendArg {
    Sqp,
    Lbfgs,
    NelderMead,
    Panoc,
    SqpRti,
}

impl From<BackendArg> for BackendKind {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Sqp => BackendKind::Sqp,
            BackendArg::Lbfgs => BackendKind::Lbfgs,
            BackendArg::NelderMead => BackendKind::NelderMead,
            BackendArg::Panoc => BackendKind::Panoc,
            BackendArg::SqpRti => BackendKind::SqpRti,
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
    /// The harness's relative stationarity tolerance of verification.
    #[arg(long, default_value_t = mpcrl::runner::DEFAULT_STATIONARITY_TOL)]
    tol: f64,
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

#[derive(Args, Clone)]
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
    /// Critic file from `mpcrl critic fit` (initial weights; overrides --critic-init).
    #[arg(long)]
    critic: Option<PathBuf>,
    /// Wall-time limit of each actor solve [s]: the best iterate so far is used, status `deadline`.
    #[arg(long, allow_hyphen_values = true)]
    deadline: Option<f64>,
    /// Stream the per-step records to FILE (JSON Lines) instead of keeping them in memory.
    #[arg(long)]
    records: Option<PathBuf>,
    /// Print JSON (with the per-step records).
    #[arg(long)]
    json: bool,
}

impl EpisodeArgs {
    fn raw(&self) -> RawEpisode {
        RawEpisode {
            stationarity_tol: None,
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
            critic: self.critic.as_ref().map(|p| p.display().to_string()),
            deadline: self.deadline,
            critic_max_weight: None,
            faults: None,
        }
    }
}

#[derive(Serialize)]
struct SolveOutput {
    problem: String,
    problem_sha256: String,
    controller: Controller,
    backend: BackendKind,
    bounds_handling: String,
    horizon_steps: usize,
    objective: f64,
    actions: Vec<[f64; 2]>,
    status: String,
    status_detail: String,
    verified: bool,
    claimed_not_verified: bool,
    verification: Option<mpcrl::solvers::Verification>,
    stationarity_tol: f64,
    solves: mpcrl::runner::SolveCounts,
    iterations: u64,
    cost_evals: u64,
    gradient_evals: u64,
    projected_gradient: f64,
    solve_time_s: f64,
    repeat: u32,
}

fn solve(args: &SolveArgs) -> Result<()> {
    use mpcrl::runner::{Outcome, SolveCounts, Stepper, StepperOptions};
    if !(args.tol.is_finite() && args.tol > 0.0) {
        anyhow::bail!("invalid value for --tol: must be a finite number > 0");
    }
    let file = ProblemFile::load(&args.problem)?;
    let digest = mpcrl::environment::digest_path(&args.problem)?;
    let p = file.problem();
    let n = p.horizon_steps();
    let x0 = match &args.init {
        Some(path) => load_init(path, n)?,
        None => vec![0.0; p.dim()],
    };
    let kind: BackendKind = args.backend.into();
    let state = p.state();
    let opts = StepperOptions {
        tol: args.tol,
        ..StepperOptions::defaults(kind)
    };
    let mut stepper = Stepper::with_problem(p, &opts)?;
    let mut times = Vec::with_capacity(args.repeat as usize);
    let mut counts = SolveCounts::default();
    let mut last = None;
    for _ in 0..args.repeat {
        let j = stepper.solve_from(state, &x0);
        times.push(j.time_s);
        counts.add(&j);
        last = Some(j);
    }
    let j = last.expect("repeat ≥ 1");
    let st = match &j.outcome {
        Outcome::Solved(st) => st.clone(),
        Outcome::NotRun(e) => anyhow::bail!("solver could not run: {e}"),
    };
    let x = stepper.solution().to_vec();
    let out = SolveOutput {
        problem: args.problem.display().to_string(),
        problem_sha256: digest.sha256,
        controller: file.spec.controller,
        backend: kind,
        bounds_handling: stepper.bounds_handling(),
        horizon_steps: n,
        objective: j.objective(),
        actions: x.chunks(2).map(|c| [c[0], c[1]]).collect(),
        status: j.status().label().to_string(),
        status_detail: st.status.to_string(),
        verified: j.verified(),
        claimed_not_verified: j.claimed_not_verified(),
        verification: j.check,
        stationarity_tol: args.tol,
        solves: counts,
        iterations: st.iterations,
        cost_evals: st.cost_evals,
        gradient_evals: st.gradient_evals,
        projected_gradient: j.check.map_or(f64::NAN, |c| c.projected_gradient),
        solve_time_s: median(&times),
        repeat: args.repeat,
    };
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
        println!(
            "verified     {} (projected gradient {:.3e}, tolerance {:e}·(1 + |J|))",
            if out.verified { "yes" } else { "no" },
            out.projected_gradient,
            out.stationarity_tol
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
    Ok(())
}

/// Runs a streamed episode, writing JSON Lines to a temporary file renamed to `path` at the end.
fn stream_episode(cfg: &episode::EpisodeConfig, path: &Path) -> Result<episode::EpisodeResult> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let tmp = tempfile::NamedTempFile::new_in(dir).with_context(|| path.display().to_string())?;
    let mut w = std::io::BufWriter::new(tmp);
    let mut sink = |r: &episode::StepRecord| -> std::io::Result<()> {
        serde_json::to_writer(&mut w, r)?;
        w.write_all(b"\n")
    };
    let res = episode::run_streaming(cfg, &mut sink)?;
    let tmp = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.error()))?;
    tmp.persist(path)
        .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.error))?;
    Ok(res)
}

fn run_episode(args: &EpisodeArgs) -> Result<()> {
    let (base, origin) = match &args.config {
        Some(path) => (RawEpisode::load(path)?, path.display().to_string()),
        None => (RawEpisode::default(), "command line".to_string()),
    };
    let cfg = base.overlay(args.raw()).validate(&origin)?;
    let pb = spinner("episode");
    let res = match &args.records {
        None => episode::run(&cfg).map_err(anyhow::Error::from),
        Some(path) => stream_episode(&cfg, path),
    };
    pb.finish_and_clear();
    let res = res?;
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
            l.p50, l.p95, l.p99, l.max
        );
        println!(
            "status            claimed {}; verified {}; fallbacks {}",
            mpcrl::report::markdown::fmt_status(&res.solves.claimed),
            mpcrl::report::markdown::fmt_verified(&res.solves),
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

fn simulate(a: &SimulateArgs) -> Result<()> {
    let defaults = RawEpisode {
        controller: Some(Controller::Mpc),
        backend: Some(BackendKind::Sqp),
        horizon_steps: Some(12.0),
        pred_step: Some(0.2),
        duration: Some(30.0),
        noise_std: Some(vec![0.005, 0.01]),
        actuator_lag: Some(0.1),
        seed: Some(1),
        ..RawEpisode::default()
    };
    let (base, origin) = match &a.episode.config {
        Some(path) => (
            defaults.overlay(RawEpisode::load(path)?),
            path.display().to_string(),
        ),
        None => (defaults, "command line".to_string()),
    };
    let cfg = base.overlay(a.episode.raw()).validate(&origin)?;
    let tr = mpcrl::dataset::simulate(&cfg)?;
    let command = format!(
        "mpcrl {}",
        std::env::args().skip(1).collect::<Vec<_>>().join(" ")
    );
    let m = mpcrl::dataset::write_dataset(&a.output, &tr, &cfg, &command)
        .with_context(|| format!("writing {}", a.output.display()))?;
    eprintln!(
        "wrote {} samples ({} s at dt {} s) to {}",
        m.samples,
        cfg.duration,
        cfg.dt,
        a.output.display()
    );
    Ok(())
}

fn merge(config: Option<&Path>, out: &Path, jobs: Option<usize>, shards: &[PathBuf]) -> Result<()> {
    let dest = out.join("episodes");
    std::fs::create_dir_all(&dest).with_context(|| dest.display().to_string())?;
    let mut copied = 0;
    for s in shards {
        let dir = s.join("episodes");
        for e in std::fs::read_dir(&dir).with_context(|| dir.display().to_string())? {
            let e = e?;
            let name = e.file_name();
            if name.to_string_lossy().ends_with(".json") && !name.to_string_lossy().starts_with('.')
            {
                let bytes = std::fs::read(e.path())?;
                mpcrl::io::write_atomic(&dest.join(&name), &bytes)?;
                copied += 1;
            }
        }
    }
    eprintln!(
        "merged {copied} episode files from {} shard(s)",
        shards.len()
    );
    run_experiment(&RunArgs {
        config: config.map(Path::to_path_buf),
        out: Some(out.to_path_buf()),
        jobs,
        quiet: true,
        shard: None,
    })
}

fn run_experiment(a: &RunArgs) -> Result<()> {
    use mpcrl::experiment::{ExperimentConfig, RunOptions};
    let (cfg, origin, digest) = ExperimentConfig::source(a.config.as_deref())?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        anyhow::bail!("invalid value for --jobs: must be at least 1");
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("reports").join(&cfg.name));
    let t0 = Instant::now();
    let data = mpcrl::experiment::run(
        &cfg,
        &RunOptions {
            out: out.clone(),
            jobs,
            quiet: a.quiet,
            origin,
            shard: a.shard,
            experiment_digest: Some(digest),
        },
    )?;
    if let Some((i, n)) = a.shard {
        let c = &data.counts;
        eprintln!(
            "shard {}/{n}: {} episodes ({} computed, {} reused) in {} -> merge with `mpcrl report merge`",
            i + 1,
            data.episodes.len(),
            c.computed,
            c.reused,
            out.join("episodes").display()
        );
        return Ok(());
    }
    let report = mpcrl::report::build(&data, jobs);
    let json = serde_json::to_string_pretty(&report)?;
    mpcrl::io::write_atomic(&out.join("report.json"), json.as_bytes())
        .with_context(|| out.display().to_string())?;
    let md = mpcrl::report::summarize(&report);
    mpcrl::io::write_atomic(&out.join("summary.md"), md.as_bytes())
        .with_context(|| out.display().to_string())?;
    let figs = mpcrl::figures::write_all(&out.join("figures"), &data, &report)
        .map_err(|e| anyhow::anyhow!(e))?;
    let c = &report.episodes;
    eprintln!(
        "{} episodes ({} computed, {} reused), {} groups, {} figures -> {} in {:.1} s",
        c.total,
        c.computed,
        c.reused,
        report.groups.len(),
        figs.len(),
        out.join("report.json").display(),
        t0.elapsed().as_secs_f64()
    );
    if !a.quiet {
        print!("{md}");
    }
    Ok(())
}

fn tune(a: &TuneArgs) -> Result<()> {
    use mpcrl::experiment::ExperimentConfig;
    const TUNE_TOML: &str = include_str!("../experiments/tune.toml");
    let (cfg, origin) = match &a.config {
        Some(p) => (ExperimentConfig::load(p)?, p.display().to_string()),
        None => (
            ExperimentConfig::parse("experiments/tune.toml (embedded)", TUNE_TOML)?,
            "experiments/tune.toml (embedded)".to_string(),
        ),
    };
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let budget = positive_arg("latency-budget", a.latency_budget.unwrap_or(cfg.dt))?;
    let opts = mpcrl::tune::TuneOptions {
        horizons: a.horizons.clone(),
        pred_steps: a.pred_steps.clone().unwrap_or_else(|| vec![cfg.pred_step]),
        latency_budget: budget,
        out: a.out.clone(),
        jobs,
        shard: a.shard,
    };
    let t0 = Instant::now();
    let pb = spinner("tuning");
    let res = mpcrl::tune::run(&cfg, &origin, &opts);
    pb.finish_and_clear();
    let Some(t) = res? else {
        eprintln!("shard done: run `mpcrl tune` without --shard on the folder the shards wrote to (it reuses every episode)");
        return Ok(());
    };
    let md = mpcrl::tune::markdown(&t);
    mpcrl::io::write_atomic(
        &a.out.join("tune.json"),
        serde_json::to_string_pretty(&t)?.as_bytes(),
    )?;
    mpcrl::io::write_atomic(&a.out.join("tune.md"), md.as_bytes())?;
    mpcrl::tune::figure(&t, &a.out.join("tune.svg")).map_err(|e| anyhow::anyhow!(e))?;
    print!("{md}");
    eprintln!(
        "tuned {} points in {:.1} s -> {}",
        t.points.len(),
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}

fn bench(a: &BenchArgs) -> Result<()> {
    if a.repeat == 0 || a.ns.iter().any(|n| *n == 0 || *n > 10_000) {
        anyhow::bail!("invalid value for --repeat or --ns: must be at least 1 (N at most 10000)");
    }
    let default = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/oracle/cases.json");
    let cases = a
        .cases
        .clone()
        .or_else(|| default.exists().then_some(default));
    let ipopt: Option<std::collections::BTreeMap<usize, f64>> = match &a.ipopt {
        Some(p) => {
            let m: std::collections::BTreeMap<String, f64> = mpcrl::problem::read_json(p)?;
            Some(
                m.into_iter()
                    .filter_map(|(k, v)| k.parse().ok().map(|k| (k, v)))
                    .collect(),
            )
        }
        None => None,
    };
    let pb = spinner("benchmarking");
    let b = mpcrl::bench::run(cases.as_deref(), a.repeat, &a.ns);
    pb.finish_and_clear();
    let b = b?;
    let md = mpcrl::bench::markdown(&b, ipopt.as_ref());
    mpcrl::io::write_atomic(
        &a.out.join("bench.json"),
        serde_json::to_string_pretty(&b)?.as_bytes(),
    )?;
    mpcrl::io::write_atomic(&a.out.join("bench.md"), md.as_bytes())?;
    if !b.scaling.is_empty() {
        mpcrl::bench::scaling_figure(&b, &a.out.join("scaling.svg"))
            .map_err(|e| anyhow::anyhow!(e))?;
    }
    print!("{md}");
    Ok(())
}

fn compare(a: &Path, b: &Path, fail: bool) -> Result<()> {
    let (ra, rb) = (mpcrl::report::load(a)?, mpcrl::report::load(b)?);
    let (text, regressions) = mpcrl::report::compare(&ra, &rb);
    print!("{text}");
    if fail && regressions > 0 {
        anyhow::bail!("{regressions} group(s) regressed (new failures or missing)");
    }
    Ok(())
}

/// A spinner with elapsed time on stderr (drawn only on a terminal) for work that may take long.
fn spinner(msg: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg} {elapsed}")
            .expect("static template"),
    );
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    pb
}

/// Validates `--weights` (default 1,10,1,0,0) and `--gamma`.
fn weights_arg(weights: Option<&Nums>, gamma: f64) -> Result<[f64; 5]> {
    let w = mpcrl::problem::weights(
        "command line",
        "weights",
        Some(
            weights
                .map(|w| w.0.as_slice())
                .unwrap_or(&[1.0, 10.0, 1.0, 0.0, 0.0]),
        ),
    )?;
    if !(gamma.is_finite() && gamma > 0.0 && gamma <= 1.0) {
        anyhow::bail!("invalid value for --gamma: must lie in (0, 1], got {gamma}");
    }
    Ok(w)
}

fn positive_arg(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        anyhow::bail!("invalid value for --{name}: must be a finite number > 0, got {v}")
    }
}

#[derive(Serialize)]
struct InspectOutput {
    path: String,
    source: String,
    format: Format,
    samples: usize,
    duration_s: f64,
    rate_hz_median: f64,
    rate_hz_mean: f64,
    fields: Fields,
    findings: Vec<mpcrl::dataset::Finding>,
    findings_by_kind: std::collections::BTreeMap<String, usize>,
    cleaning: mpcrl::dataset::Cleaning,
    resampled_dt_s: f64,
    resampled_samples: usize,
}

#[derive(Serialize)]
struct Fields {
    pose: bool,
    yaw: &'static str,
    twist: bool,
    twist_all_zero: bool,
    cmd: bool,
}

fn inspect(a: &InspectArgs) -> Result<()> {
    let dt = positive_arg("dt", a.dt)?;
    let prep = prepare(&a.path, &a.read.options()?, dt)?;
    let tr = &prep.raw;
    let steps: Vec<f64> =
        tr.t.windows(2)
            .map(|w| w[1] - w[0])
            .filter(|d| *d > 0.0)
            .collect();
    let out = InspectOutput {
        path: a.path.display().to_string(),
        source: tr.source.clone(),
        format: prep.format,
        samples: tr.len(),
        duration_s: tr.duration(),
        rate_hz_median: 1.0 / median(&steps),
        rate_hz_mean: (tr.len().saturating_sub(1)) as f64 / tr.duration(),
        fields: Fields {
            pose: true,
            yaw: if tr.heading_derived {
                "derived from the path (not logged)"
            } else {
                "logged"
            },
            twist: tr.twist.is_some(),
            twist_all_zero: tr.twist_all_zero,
            cmd: tr.cmd.is_some(),
        },
        findings_by_kind: prep
            .findings
            .iter()
            .map(|f| {
                (
                    serde_json::to_value(f.kind)
                        .unwrap()
                        .as_str()
                        .unwrap_or("")
                        .to_string(),
                    f.count,
                )
            })
            .collect(),
        findings: prep.findings.clone(),
        cleaning: prep.cleaning.clone(),
        resampled_dt_s: dt,
        resampled_samples: prep.segments.iter().map(|s| s.len()).sum(),
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("{} ({})", out.path, out.format);
        println!(
            "samples      {} over {:.3} s, {:.2} Hz median / {:.2} Hz mean",
            out.samples, out.duration_s, out.rate_hz_median, out.rate_hz_mean
        );
        println!(
            "fields       pose; yaw {}; twist {}; command {}",
            out.fields.yaw,
            if out.fields.twist {
                "yes"
            } else if out.fields.twist_all_zero {
                "all zero (dropped)"
            } else {
                "no"
            },
            if out.fields.cmd { "yes" } else { "no" }
        );
        if out.findings.is_empty() {
            println!("findings     none");
        }
        for f in &out.findings {
            let worst = f.worst.map_or(String::new(), |w| format!(", worst {w:.4}"));
            println!(
                "finding      {:>6} × {} (first at t = {:?} s{worst})",
                f.count,
                f.description,
                f.first_times
                    .iter()
                    .map(|t| (t * 1000.0).round() / 1000.0)
                    .collect::<Vec<_>>()
            );
        }
        let c = &out.cleaning;
        println!(
            "cleaning     {} outliers dropped, {} non-increasing samples skipped, {} segment(s)",
            c.outliers_dropped, c.non_increasing_dropped, c.segments
        );
        println!(
            "resampled    {} samples at dt {} s",
            out.resampled_samples, dt
        );
    }
    Ok(())
}

fn replay(a: &ReplayArgs) -> Result<()> {
    let dt = positive_arg("dt", a.dt)?;
    let pred_step = positive_arg("pred-step", a.pred_step.unwrap_or(dt))?;
    if a.horizon_steps == 0 {
        anyhow::bail!("invalid value for --horizon-steps: must be at least 1");
    }
    let weights = weights_arg(a.weights.as_ref(), a.gamma)?;
    let critic = a
        .critic
        .as_deref()
        .map(mpcrl::replay::load_critic)
        .transpose()?;
    let mut backends: Vec<BackendKind> = a.backend.iter().map(|b| (*b).into()).collect();
    backends.dedup();
    let cfg = mpcrl::replay::ReplayConfig {
        controller: a.controller,
        backends,
        horizon_steps: a.horizon_steps as usize,
        dt,
        pred_step,
        weights,
        gamma: a.gamma,
        profile: a.profile,
        goal: a.goal,
        critic,
        prepare: a.read.options()?,
        max_steps: a.max_steps,
        settings: Vec::new(),
        tol: mpcrl::runner::DEFAULT_STATIONARITY_TOL,
        cold_every: 0,
        faults: None,
    };
    let pb = spinner("replaying");
    let res = mpcrl::replay::run(&a.dataset, &cfg);
    pb.finish_and_clear();
    let res = res?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&res)?);
    } else {
        let d = &res.dataset;
        println!(
            "replay     {} ({}), {} samples -> {} states at dt {} s",
            d.source, d.format, d.samples, d.states, d.dt
        );
        println!(
            "controller {} N={} (h {} s), profile {}, goal [{:.3}, {:.3}, {:.3}]",
            res.controller,
            res.horizon_steps,
            res.pred_step,
            res.profile,
            d.goal[0],
            d.goal[1],
            d.goal[2]
        );
        println!(
            "{:<12} {:>12} {:>12} {:>12} {:>12} {:>10} {:>10}  verified; claimed status",
            "backend", "p50_s", "p95_s", "max_s", "gap_mean", "gap_max", "best"
        );
        for (name, s) in &res.summary {
            println!(
                "{:<12} {:>12.3e} {:>12.3e} {:>12.3e} {:>12.3e} {:>10.2e} {:>10}  {}; {}",
                name.name(),
                s.latency_s.p50,
                s.latency_s.p95,
                s.latency_s.max,
                s.gap_mean,
                s.gap_max,
                s.best_count,
                mpcrl::report::markdown::fmt_verified(&s.solves),
                mpcrl::report::markdown::fmt_status(&s.solves.claimed)
            );
        }
    }
    Ok(())
}

#[derive(Serialize)]
struct FitOutput {
    #[serde(flatten)]
    fit: mpcrl::critic::OfflineFit,
    weights: [f64; 5],
    dt: f64,
    sources: Vec<String>,
    actions_from: Vec<String>,
}

/// Expands folders that are not bags into the files they hold (sorted).
fn expand(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() && !p.join("metadata.yaml").exists() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("{}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file())
                .collect();
            files.sort();
            if files.is_empty() {
                anyhow::bail!("{}: folder holds no recordings", p.display());
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

fn fit(a: &FitArgs) -> Result<()> {
    let dt = positive_arg("dt", a.dt)?;
    let weights = weights_arg(a.weights.as_ref(), a.gamma)?;
    let ridge = positive_arg("ridge", a.ridge)?;
    let opts = a.read.options()?;
    let mut transitions = Vec::new();
    let (mut sources, mut from) = (Vec::new(), Vec::new());
    let paths = expand(&a.dataset)?;
    let pb = indicatif::ProgressBar::new(paths.len() as u64);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{elapsed} [{bar:30}] {pos}/{len} recordings")
            .expect("static template"),
    );
    for path in paths {
        pb.inc(1);
        let prep = prepare(&path, &opts, dt)?;
        for seg in &prep.segments {
            let goal = match a.goal {
                Goal::Final => seg.pose(seg.len() - 1),
                Goal::Pose(g) => g,
            };
            let (t, how) = mpcrl::critic::transitions(seg, goal);
            transitions.extend(t);
            from.push(how.to_string());
        }
        sources.push(prep.raw.source.clone());
    }
    pb.finish_and_clear();
    let fit = mpcrl::critic::fit_offline(&transitions, a.features, &weights, a.gamma, ridge, a.max_sweeps)
        .ok_or_else(|| anyhow::anyhow!("the critic fit failed (no transitions, or a singular or diverging least-squares problem)"))?;
    from.sort();
    from.dedup();
    let out = FitOutput {
        fit,
        weights,
        dt,
        sources,
        actions_from: from,
    };
    let text = serde_json::to_string_pretty(&out)?;
    mpcrl::io::write_atomic(&a.output, text.as_bytes())?;
    eprintln!(
        "fitted {} weights on {} transitions from {} recording(s): {} sweeps{}, TD rms {:.4e} -> {}",
        out.fit.theta.len(),
        out.fit.transitions,
        out.sources.len(),
        out.fit.sweeps,
        if out.fit.converged { "" } else { " (not settled)" },
        out.fit.td_rms,
        a.output.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Solve(a) => solve(a),
        Command::Episode(a) => run_episode(a),
        Command::Dataset(DatasetCommand::Inspect(a)) => inspect(a),
        Command::Dataset(DatasetCommand::Simulate(a)) => simulate(a),
        Command::Replay(a) => replay(a),
        Command::Critic(CriticCommand::Fit(a)) => fit(a),
        Command::Run(a) => run_experiment(a),
        Command::Bench(a) => bench(a),
        Command::Tune(a) => tune(a),
        Command::Report(ReportCommand::Summarize { dir }) => mpcrl::report::load(dir)
            .map(|r| print!("{}", mpcrl::report::summarize(&r)))
            .map_err(Into::into),
        Command::Report(ReportCommand::Merge {
            config,
            out,
            jobs,
            shards,
        }) => merge(config.as_deref(), out, *jobs, shards),
        Command::Report(ReportCommand::Compare {
            a,
            b,
            fail_on_regression,
        }) => compare(a, b, *fail_on_regression),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
