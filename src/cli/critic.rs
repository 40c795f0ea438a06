//! `mpcrl critic`: fitting the TD critic offline on logged transitions.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use mpcrl::cost::Features;
use mpcrl::fit::FitOptions;
use mpcrl::replay::Goal;

use super::{positive_arg, ReadArgs, WeightsArgs};

#[derive(Subcommand)]
pub enum CriticCommand {
    /// Fit the TD critic offline on logged transitions (state, logged command, next state).
    Fit(FitArgs),
}

#[derive(Args)]
pub struct FitArgs {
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
    #[command(flatten)]
    weights: WeightsArgs,
    /// Discount factor of the TD target (with 1 the fit on the Waffle runs does not settle).
    #[arg(long, default_value_t = 0.95)]
    gamma: f64,
    /// Controller period: recordings are resampled to it [s].
    #[arg(long, default_value_t = 0.1)]
    dt: f64,
    /// Ridge toward the previous sweep, relative to the mean feature energy.
    #[arg(long, default_value_t = 1e-6)]
    ridge: f64,
    /// Most value-iteration sweeps (at most 1000000).
    #[arg(long, default_value_t = 5000, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    max_sweeps: u32,
    /// Output file.
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs `critic fit`.
pub fn exec(cmd: &CriticCommand) -> Result<()> {
    match cmd {
        CriticCommand::Fit(a) => fit(a),
    }
}

fn fit(a: &FitArgs) -> Result<()> {
    let opts = FitOptions {
        dt: positive_arg("dt", a.dt)?,
        weights: a.weights.validate(a.gamma)?,
        ridge: positive_arg("ridge", a.ridge)?,
        prepare: a.read.options()?,
        goal: a.goal,
        features: a.features,
        gamma: a.gamma,
        max_sweeps: a.max_sweeps as usize,
    };
    let paths = mpcrl::fit::expand(&a.dataset)?;
    let inputs: Vec<&std::path::Path> = paths.iter().map(|p| p.as_path()).collect();
    mpcrl::io::refuse_over_input(&a.output, &inputs)?;
    let pb = super::progress::recordings(paths.len());
    let out = mpcrl::fit::fit(&paths, &opts, |_| pb.inc(1));
    pb.finish_and_clear();
    let out = out?;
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
