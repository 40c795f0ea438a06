//! `mpcrl replay`: the actor problem solved at every logged state by one or more backends.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use mpcrl::actor::Controller;
use mpcrl::model::Profile;
use mpcrl::replay::Goal;
use mpcrl::solvers::BackendKind;

use super::{backend, positive_arg, spinner, ReadArgs, WeightsArgs};

#[derive(Args)]
pub struct ReplayArgs {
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
    #[arg(long, value_parser = backend(), value_delimiter = ',', required = true)]
    backend: Vec<BackendKind>,
    /// Number of actions N.
    #[arg(long)]
    horizon_steps: u32,
    /// Controller period: the recording is resampled to it [s].
    #[arg(long, default_value_t = 0.1)]
    dt: f64,
    /// Euler prediction step [s] (default: dt).
    #[arg(long)]
    pred_step: Option<f64>,
    #[command(flatten)]
    weights: WeightsArgs,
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
    /// The harness's relative stationarity tolerance of verification.
    #[arg(long, default_value_t = mpcrl::runner::DEFAULT_STATIONARITY_TOL, value_parser = super::positive_f64)]
    tol: f64,
    /// Print JSON (with every state).
    #[arg(long)]
    json: bool,
}

/// Replays the recording and prints the per-backend latency and objective-gap table (or JSON).
pub fn exec(a: &ReplayArgs) -> Result<()> {
    let dt = positive_arg("dt", a.dt)?;
    let pred_step = positive_arg("pred-step", a.pred_step.unwrap_or(dt))?;
    let max_n = mpcrl::problem::MAX_HORIZON_STEPS;
    if a.horizon_steps == 0 || a.horizon_steps as usize > max_n {
        anyhow::bail!(
            "invalid value for --horizon-steps: must lie in 1 ..= {max_n}, got {}",
            a.horizon_steps
        );
    }
    let weights = a.weights.validate(a.gamma)?;
    let critic = a
        .critic
        .as_deref()
        .map(mpcrl::replay::load_critic)
        .transpose()?;
    let mut backends = a.backend.clone();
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
        tol: a.tol,
        cold_every: 0,
        faults: None,
    };
    let pb = spinner("replaying");
    let res = mpcrl::replay::run(&a.dataset, &cfg);
    pb.finish_and_clear();
    let res = res?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&res)?);
        return Ok(());
    }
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
    Ok(())
}
