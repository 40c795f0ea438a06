//! `mpcrl episode`: one closed-loop episode on the model plant.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use mpcrl::actor::Controller;
use mpcrl::cost::Features;
use mpcrl::episode::{self, CriticInit, RawEpisode};
use mpcrl::model::Profile;
use mpcrl::solvers::BackendKind;

use super::{backend, list, spinner, Nums};

#[derive(Args, Clone)]
pub struct EpisodeArgs {
    /// TOML file with the same settings (command-line flags override it).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Controller.
    #[arg(long, value_enum)]
    controller: Option<Controller>,
    /// Backend.
    #[arg(long, value_parser = backend())]
    backend: Option<BackendKind>,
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
    /// Fit the critic's weights inside LO,HI instead of the ridge (rcognita: 0,1000).
    #[arg(long, allow_hyphen_values = true, value_parser = list::<2>)]
    critic_bounds: Option<Nums>,
    /// Initial critic weights (default running-cost).
    #[arg(long, value_enum)]
    critic_init: Option<CriticInit>,
    /// Which action a critic sample pairs with its state (default applied; rcognita's
    /// previous-action).
    #[arg(long, value_enum)]
    critic_pairing: Option<mpcrl::critic::CriticPairing>,
    /// Critic file from `mpcrl critic fit` (initial weights; overrides --critic-init).
    #[arg(long)]
    critic: Option<PathBuf>,
    /// Wall-time limit of each actor solve [s]: the best iterate so far is used, status `deadline`.
    #[arg(long, allow_hyphen_values = true)]
    deadline: Option<f64>,
    /// Stream the per-step records to FILE (JSON Lines) instead of keeping them in memory.
    #[arg(long)]
    records: Option<PathBuf>,
    /// The harness's stationarity tolerance of verification, in (0, 1e-2] (default 1e-6).
    #[arg(long)]
    tol: Option<f64>,
    /// Print JSON (with the per-step records).
    #[arg(long)]
    json: bool,
    /// Also write the episode's report set into this folder, as a one-episode `mpcrl run`
    /// writes it (report.json, summary.md, the tidy tables, figures, report.html,
    /// episodes/<id>.json): `mpcrl report summarize | compare` read it [drive: default
    /// reports/drive].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl EpisodeArgs {
    /// `--config`.
    pub fn config_path(&self) -> Option<&PathBuf> {
        self.config.as_ref()
    }

    /// `--records`.
    pub fn records_path(&self) -> Option<&PathBuf> {
        self.records.as_ref()
    }

    /// `--json`.
    pub fn json_output(&self) -> bool {
        self.json
    }

    /// The settings given on the command line.
    pub fn raw(&self) -> RawEpisode {
        RawEpisode {
            stationarity_tol: self.tol,
            critic_frozen: None,
            critic_init_scale: None,
            critic_pairing: self.critic_pairing,
            controller: self.controller,
            backend: self.backend,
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
            plant: None,
            critic_buffer: self.critic_buffer,
            critic_features: self.critic_features,
            critic_period: self.critic_period,
            critic_ridge: self.critic_ridge,
            critic_bounds: self.critic_bounds.clone().map(|b| b.0),
            critic_init: self.critic_init,
            critic: self.critic.as_ref().map(|p| p.display().to_string()),
            deadline: self.deadline,
            critic_max_weight: None,
            faults: None,
        }
    }
}

/// Runs the episode (streaming its records with `--records`) and prints its summary or JSON.
pub fn exec(args: &EpisodeArgs) -> Result<()> {
    let (base, origin) = match &args.config {
        Some(path) => (RawEpisode::load(path)?, path.display().to_string()),
        None => (RawEpisode::default(), "command line".to_string()),
    };
    let cfg = base.overlay(args.raw()).validate(&origin)?;
    if let (Some(records), Some(config)) = (&args.records, &args.config) {
        mpcrl::io::refuse_over_input(records, &[config])?;
    }
    if let Some(out) = &args.out {
        if args.records.is_some() {
            anyhow::bail!("--records and --out: the report set keeps the step records (steps.csv)");
        }
        let c = mpcrl::experiment::single::experiment_of(&cfg, "episode");
        mpcrl::experiment::job::refuse_outputs_over_inputs(out, args.config.as_deref(), &c)?;
    }
    let pb = spinner("episode");
    let res = match &args.records {
        None => episode::run(&cfg),
        Some(path) => mpcrl::output::stream_episode(&cfg, path),
    };
    pb.finish_and_clear();
    let res = res?;
    if let Some(out) = &args.out {
        let input = match &args.config {
            Some(p) => Some(mpcrl::environment::digest_path(p)?),
            None => None,
        };
        mpcrl::experiment::single::write_set(
            out,
            "episode",
            "episode",
            res.clone(),
            None,
            input,
            &[],
        )?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&res)?);
    } else {
        print_summary(&res);
    }
    Ok(())
}

/// The summary `mpcrl episode` prints (also `mpcrl drive`'s first lines).
pub fn print_summary(res: &episode::EpisodeResult) {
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
        "latency_s         p50 {:.3e}  p95 {:.3e}  p99 {:.3e}  max {:.3e}",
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
