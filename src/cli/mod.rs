//! The command line: the commands, the argument groups they share, and one module per command
//! with its arguments and an `exec` that calls the library and prints.

pub mod bench;
pub mod critic;
pub mod dataset;
pub mod drive;
pub mod episode;
pub mod identify;
pub mod predict;
pub mod progress;
pub mod replay;
pub mod report;
pub mod run;
pub mod slurm;
pub mod solve;
pub mod study;
pub mod tune;

use std::path::Path;

use anyhow::Result;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Args, Parser, Subcommand};
use mpcrl::config::ExperimentConfig;
use mpcrl::dataset::{Format, LoadOptions, PrepareOptions, QualityLimits};
use mpcrl::solvers::BackendKind;

#[derive(Parser)]
#[command(
    name = "mpcrl",
    version,
    about = "Benchmark harness for MPC, RQL and SQL actors of a differential-drive robot"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Solve one actor problem from a problem file.
    Solve(solve::SolveArgs),
    /// Run one closed-loop episode on the model plant.
    Episode(Box<episode::EpisodeArgs>),
    /// Run one closed-loop episode on a live ROS 2 robot over DDS (or the stand-in
    /// scripts/turtlebot3_standin.py), stopping it on every exit.
    Drive(Box<drive::DriveArgs>),
    /// Logged trajectories: inspect, simulate, convert, predict, identify.
    #[command(subcommand)]
    Dataset(dataset::DatasetCommand),
    /// Solve the actor problem at every logged state with one or more backends.
    Replay(Box<replay::ReplayArgs>),
    /// The TD critic.
    #[command(subcommand)]
    Critic(critic::CriticCommand),
    /// Run an experiment (default: the paper's protocol) and write its report and figures.
    Run(run::RunArgs),
    /// Reports: Markdown summary, comparison of two.
    #[command(subcommand)]
    Report(report::ReportCommand),
    /// Measure the latency targets: cost+gradient, warm per-step solves, critic update, cold
    /// oracle cases, growth with N.
    Bench(bench::BenchArgs),
    /// Run the protocol for each horizon: cost against latency, Pareto front, recommendation.
    Tune(tune::TuneArgs),
    /// A sharded run on Slurm: print (or `--submit`) the job array and its dependent merge.
    Slurm(slurm::SlurmArgs),
    /// The paper's claim across the settings it leaves open: costs and paired differences with
    /// bootstrap intervals, a verdict per setting, a forest plot.
    Study(study::StudyArgs),
}

/// How the recordings of `dataset identify` and `dataset predict` are read.
#[derive(Args, Clone, Debug)]
pub struct RecordingsArgs {
    /// Force a format instead of detecting it.
    #[arg(long, value_enum)]
    pub format: Option<Format>,
    /// For zips holding several bags: the bag's folder name (default: every bag).
    #[arg(long)]
    pub member: Option<String>,
    /// Remove isolated outlier samples first.
    #[arg(long)]
    pub drop_outliers: bool,
}

/// Reading options of a recording (`dataset inspect`, `replay`, `critic fit`).
#[derive(Args, Clone)]
pub struct ReadArgs {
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
    /// The library's reading options, with `--gap` checked.
    pub fn options(&self) -> Result<PrepareOptions> {
        let gap = positive_arg("gap", self.gap)?;
        Ok(PrepareOptions {
            load: LoadOptions {
                format: self.format,
                member: self.member.clone(),
            },
            drop_outliers: self.drop_outliers,
            split_at_gaps: self.split_at_gaps,
            limits: QualityLimits {
                gap_s: gap,
                ..QualityLimits::default()
            },
        })
    }
}

/// The running-cost weights of a replay or a critic fit.
#[derive(Args, Clone)]
pub struct WeightsArgs {
    /// Running-cost weights (default 1,10,1,0,0).
    #[arg(long, allow_hyphen_values = true, value_parser = list::<5>)]
    weights: Option<Nums>,
}

impl WeightsArgs {
    /// Checks the weights (default 1,10,1,0,0) and the discount factor `gamma` (`--gamma`).
    pub fn validate(&self, gamma: f64) -> Result<[f64; 5]> {
        weights_arg(self.weights.as_ref(), gamma)
    }
}

/// Validates `--weights` (default 1,10,1,0,0) and `--gamma`.
pub fn weights_arg(weights: Option<&Nums>, gamma: f64) -> Result<[f64; 5]> {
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

/// `v` when it is finite and > 0, else an error naming `--name`.
pub fn positive_arg(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        anyhow::bail!("invalid value for --{name}: must be a finite number > 0, got {v}")
    }
}

/// A backend by its name ([`BackendKind`]'s `FromStr`); help and errors list the names.
pub fn backend() -> impl TypedValueParser<Value = BackendKind> {
    PossibleValuesParser::new(BackendKind::all().into_iter().map(BackendKind::name))
        .try_map(|s| s.parse::<BackendKind>())
}

/// A comma-separated list of numbers.
#[derive(Clone, Debug)]
pub struct Nums(pub Vec<f64>);

/// Exactly `N` comma-separated numbers.
pub fn list<const N: usize>(s: &str) -> Result<Nums, String> {
    let v = mpcrl::input::numbers(s)?;
    if v.len() != N {
        return Err(format!(
            "expected {N} comma-separated numbers, got {}",
            v.len()
        ));
    }
    Ok(Nums(v))
}

/// A range `A:B:STEP` or a list `A,B,…`.
pub fn range_or_list(s: &str) -> Result<Vec<f64>, String> {
    let num = mpcrl::input::number;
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
        mpcrl::input::numbers(s)?
    };
    if v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return Err("values must be finite and > 0".into());
    }
    Ok(v)
}

/// A shard `I/N` (1-based), returned as (I − 1, N).
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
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

/// The experiment of `--config`, or the embedded one (`name`, `text`); with its origin.
pub fn experiment_config(
    config: Option<&Path>,
    name: &str,
    text: &str,
) -> Result<(ExperimentConfig, String, mpcrl::environment::FileDigest)> {
    Ok(match config {
        Some(p) => ExperimentConfig::source(Some(p))?,
        None => (
            ExperimentConfig::parse(name, text)?,
            name.to_string(),
            mpcrl::environment::digest_bytes(&format!("embedded:{name}"), text.as_bytes()),
        ),
    })
}

/// A finite number > 0 (clap value parser).
pub fn positive_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a finite number > 0, got {v}"))
    }
}

/// `--tol`: the harness's stationarity tolerance, in (0, 1e-2]
/// ([`mpcrl::solvers::stationarity::check_tol`]).
pub fn stationarity_tol(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    mpcrl::solvers::stationarity::check_tol(v)
}

/// `--jobs`: the number of cores when absent; at least 1 and at most max(16, 4 × cores), since
/// more parallel episodes than that only thrash (and each holds a solver workspace).
pub fn jobs_arg(jobs: Option<usize>) -> anyhow::Result<usize> {
    let n = cores();
    let limit = (4 * n).max(16);
    match jobs {
        None => Ok(n),
        Some(0) => anyhow::bail!("invalid value for --jobs: must be at least 1"),
        Some(j) if j > limit => anyhow::bail!(
            "invalid value for --jobs: {j} is far above the {n} core(s) here (limit {limit} = max(16, 4 × cores))"
        ),
        Some(j) => Ok(j),
    }
}

/// The number of cores (1 when unknown): the default of `--jobs`.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A spinner with elapsed time on stderr (drawn only on a terminal) for work that may take long.
pub fn spinner(msg: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg} {elapsed}")
            .expect("static template"),
    );
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    pb
}

/// Warns on standard error when the report folder of `path` (a folder, or a file in it) has no
/// manifest, so that its files cannot be checked to come from one run.
pub fn warn_unsealed(path: &std::path::Path) {
    let dir = if path.is_dir() {
        path
    } else {
        mpcrl::io::folder_of(path)
    };
    if mpcrl::report::manifest::is_unsealed(dir) {
        eprintln!("{}", mpcrl::report::manifest::unsealed_warning(dir));
    }
}
