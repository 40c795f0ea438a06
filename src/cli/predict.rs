//! `mpcrl dataset predict`: the model's open-loop prediction error against logged recordings.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use mpcrl::dataset::QualityLimits;
use mpcrl::predict::PredictOptions;

use super::positive_arg;

#[derive(Args)]
pub struct PredictArgs {
    /// Recordings: files, bag folders, zips, or folders of them (a dataset tree with
    /// csv/index.csv stands for the recordings its index lists).
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    /// Horizons [s], comma-separated, each a whole number of prediction steps (at most 50).
    #[arg(
        long,
        allow_hyphen_values = true,
        default_value = "0.2,0.4,0.6,0.8,1.0,1.2"
    )]
    horizons: String,
    /// The Euler prediction step h of the actor's model [s].
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.1)]
    pred_step: f64,
    /// Output folder (predict.json, predict.csv, predict.md, predict.svg).
    #[arg(long, default_value = "reports/predict")]
    out: PathBuf,
    #[command(flatten)]
    read: super::RecordingsArgs,
    /// A time step longer than this is a gap: no window crosses one [s].
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.5)]
    gap: f64,
    /// Also write every window's errors (windows.csv).
    #[arg(long)]
    windows: bool,
}

/// `--horizons` as numbers, the error naming the flag.
fn horizons(s: &str) -> Result<Vec<f64>> {
    s.split(',')
        .map(|p| {
            mpcrl::input::number(p.trim())
                .map_err(|e| anyhow::anyhow!("invalid value for --horizons: {e}"))
        })
        .collect()
}

/// Runs `dataset predict`.
pub fn exec(a: &PredictArgs) -> Result<()> {
    let started = Instant::now();
    let hs = horizons(&a.horizons)?;
    let hs = mpcrl::predict::check_horizons(&hs, a.pred_step).map_err(anyhow::Error::msg)?;
    let opts = PredictOptions {
        horizons_s: hs,
        pred_step_s: a.pred_step,
        format: a.read.format,
        drop_outliers: a.read.drop_outliers,
        limits: QualityLimits {
            gap_s: positive_arg("gap", a.gap)?,
            ..QualityLimits::default()
        },
        windows: a.windows,
    };
    let inputs = mpcrl::predict::expand(&a.paths, a.read.member.as_deref())?;
    let pb = super::progress::recordings(inputs.recordings.len());
    let out = mpcrl::predict::run(&inputs, &opts, |_| pb.inc(1));
    pb.finish_and_clear();
    let out = out?;
    let written = mpcrl::predict::write(&a.out, &out).map_err(anyhow::Error::msg)?;
    super::progress::finished(
        &mpcrl::predict::summary(&out),
        &out.not_recordings,
        format_args!(
            "{} recording(s), {} row(s)",
            out.recordings.len(),
            out.rows.len()
        ),
        started,
        &written,
    );
    Ok(())
}
