//! `mpcrl dataset identify`: the delay, lags, gains and pose noise of the recordings with
//! commands.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use mpcrl::identify::IdentifyOptions;

#[derive(Args)]
pub struct IdentifyArgs {
    /// Recordings: files, bag folders, zips, or folders of them (a dataset tree with
    /// csv/index.csv stands for the recordings its index lists); those without commands are
    /// listed and left out.
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    /// Output folder (identify.json, identify.csv, identify.md, identify.svg, plant-<robot>.toml).
    #[arg(long, default_value = "reports/identify")]
    out: PathBuf,
    /// The largest delay of the grid [s].
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.5)]
    max_delay: f64,
    /// The largest lag of the grid [s].
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.5)]
    max_lag: f64,
    /// The grid's step in delay and lag [s].
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.01)]
    step: f64,
    /// Bootstrap resamples of each group's intervals.
    #[arg(long, default_value_t = 1000)]
    resamples: usize,
    /// Block of time [s]: the bootstrap's cluster in a group of one recording.
    #[arg(long, allow_hyphen_values = true, default_value_t = 2.0)]
    block: f64,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A time step longer than this is a gap: no fit bridges one [s].
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.5)]
    gap: f64,
    #[command(flatten)]
    read: super::RecordingsArgs,
    /// The shortest window the poses are read over [s] (each from a sample to the first
    /// sample at least this much later).
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.2)]
    span: f64,
    /// Fit the rates derived from the poses even where a twist is logged.
    #[arg(long)]
    poses: bool,
}

/// Runs `dataset identify`.
pub fn exec(a: &IdentifyArgs) -> Result<()> {
    let started = Instant::now();
    let opts = IdentifyOptions {
        format: a.read.format,
        drop_outliers: a.read.drop_outliers,
        gap_s: a.gap,
        max_delay_s: a.max_delay,
        max_lag_s: a.max_lag,
        step_s: a.step,
        resamples: a.resamples,
        block_s: a.block,
        seed: a.seed,
        poses_only: a.poses,
        span_s: a.span,
    };
    opts.check().map_err(anyhow::Error::msg)?;
    let inputs = mpcrl::predict::expand(&a.paths, a.read.member.as_deref())?;
    let pb = super::progress::recordings(inputs.recordings.len());
    let out = mpcrl::identify::run(&inputs, &opts, |_| pb.inc(1));
    pb.finish_and_clear();
    let out = out?;
    if out.rows.is_empty() {
        anyhow::bail!(
            "{}: no recording could be fitted ({} read): each needs enough samples with commands \
             that are not all zero; nothing written",
            a.paths
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            out.recordings.len()
        );
    }
    let command = format!(
        "mpcrl {}",
        std::env::args().skip(1).collect::<Vec<_>>().join(" ")
    );
    let written = mpcrl::identify::write(&a.out, &out, &command).map_err(anyhow::Error::msg)?;
    super::progress::finished(
        &mpcrl::identify::summary(&out),
        &inputs.not_recordings,
        format_args!(
            "{} recording(s) fitted, {} row(s)",
            out.recordings.len(),
            out.rows.len()
        ),
        started,
        &written,
    );
    Ok(())
}
