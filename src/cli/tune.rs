//! `mpcrl tune`: the protocol for each horizon, cost against latency, and a recommendation.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use mpcrl::tune::{TuneOptions, TUNE_TOML};

use super::{experiment_config, parse_shard, positive_arg, range_or_list, spinner};

#[derive(Args)]
pub struct TuneArgs {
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

/// Runs the sweep, writes its files and prints the Markdown (a shard: its episodes only).
pub fn exec(a: &TuneArgs) -> Result<()> {
    let (cfg, origin, digest) = experiment_config(
        a.config.as_deref(),
        "experiments/tune.toml (embedded)",
        TUNE_TOML,
    )?;
    let opts = TuneOptions {
        horizons: a.horizons.clone(),
        pred_steps: a.pred_steps.clone().unwrap_or_else(|| vec![cfg.pred_step]),
        latency_budget: positive_arg("latency-budget", a.latency_budget.unwrap_or(cfg.dt))?,
        out: a.out.clone(),
        jobs: super::jobs_arg(a.jobs)?,
        experiment_digest: Some(digest),
        shard: a.shard,
        progress: Some(|m: &str| eprintln!("{m}")),
    };
    let t0 = Instant::now();
    let pb = spinner("tuning");
    let res = mpcrl::tune::run_into(&cfg, &origin, &opts);
    pb.finish_and_clear();
    let Some((t, md)) = res? else {
        eprintln!("shard done: run `mpcrl tune` without --shard on the folder the shards wrote to (it reuses every episode)");
        return Ok(());
    };
    print!("{md}");
    eprintln!(
        "tuned {} points in {:.1} s -> {}",
        t.points.len(),
        t0.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(())
}
