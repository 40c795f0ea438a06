//! `mpcrl dataset`: inspect a recording, record a simulated one, convert a bag, or measure the
//! model's prediction error against the logs (`predict`, in [`super::predict`]), or identify the
//! actuator (`identify`, in [`super::identify`]).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use mpcrl::actor::Controller;
use mpcrl::dataset::McapCompression;
use mpcrl::episode::RawEpisode;
use mpcrl::solvers::BackendKind;

use super::episode::EpisodeArgs;
use super::{positive_arg, ReadArgs};

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Format, samples, duration, rate, fields and quality findings of a recording.
    Inspect(InspectArgs),
    /// Record a simulated dataset (model plant with noise and lag) with a manifest.
    Simulate(Box<SimulateArgs>),
    /// Write a ROS 2 bag's /odom and /cmd_vel messages (CDR bytes unchanged) to an MCAP file.
    Convert(ConvertArgs),
    /// The model's open-loop prediction error against the logged poses, per horizon, robot
    /// and recording (predict.json, predict.csv, predict.md, predict.svg).
    Predict(super::predict::PredictArgs),
    /// Fit the delay, the lags and gains of v and omega and the pose noise to the recordings
    /// with commands, with bootstrap intervals per robot and controller, and write an
    /// experiment-file fragment per robot (identify.json, .csv, .md, .svg, plant-<robot>.toml).
    Identify(super::identify::IdentifyArgs),
}

#[derive(Args)]
pub struct ConvertArgs {
    /// The bag: a rosbag2 folder, a .db3 or .mcap, or a zip of a bag folder.
    input: PathBuf,
    /// The MCAP file to write.
    #[arg(long)]
    to: PathBuf,
    /// For a zip holding several bags: the bag's folder name.
    #[arg(long)]
    member: Option<String>,
    /// Chunk compression.
    #[arg(long, value_enum, default_value_t = McapCompression::Zstd)]
    compression: McapCompression,
    /// Chunk size [bytes]; 0 writes no chunks (messages straight in the data section).
    #[arg(long, default_value_t = 4 << 20)]
    chunk_size: u64,
}

#[derive(Args)]
pub struct InspectArgs {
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
pub struct SimulateArgs {
    /// Output folder (gets states.csv and manifest.json).
    #[arg(short, long)]
    output: PathBuf,
    /// Episode settings; defaults: mpc, sqp, N 12, h 0.2 s, 30 s, noise 0.005 m / 0.01 rad, lag 0.1 s, seed 1.
    #[command(flatten)]
    episode: EpisodeArgs,
}

/// Runs `dataset inspect` or `dataset simulate`.
pub fn exec(cmd: &DatasetCommand) -> Result<()> {
    match cmd {
        DatasetCommand::Inspect(a) => inspect(a),
        DatasetCommand::Simulate(a) => simulate(a),
        DatasetCommand::Convert(a) => convert(a),
        DatasetCommand::Predict(a) => super::predict::exec(a),
        DatasetCommand::Identify(a) => super::identify::exec(a),
    }
}

fn convert(a: &ConvertArgs) -> Result<()> {
    let chunk = (a.chunk_size > 0).then_some(a.chunk_size);
    mpcrl::io::refuse_over_input(&a.to, &[&a.input])?;
    let n = mpcrl::dataset::convert_to_mcap(
        &a.input,
        a.member.as_deref(),
        &a.to,
        a.compression,
        chunk,
    )?;
    eprintln!("wrote {n} messages to {}", a.to.display());
    Ok(())
}

fn inspect(a: &InspectArgs) -> Result<()> {
    let dt = positive_arg("dt", a.dt)?;
    let opts = a.read.options()?;
    // `--member all`: every bag of a zip in turn
    if opts.load.member.as_deref() == Some("all") {
        let members = mpcrl::dataset::zip_members(&a.path)?;
        if members.is_empty() {
            anyhow::bail!(
                "{}: --member all needs a zip holding rosbag2 folders",
                a.path.display()
            );
        }
        let mut all = Vec::with_capacity(members.len());
        for m in &members {
            let mut o = opts.clone();
            o.load.member = Some(m.clone());
            all.push(mpcrl::dataset::inspect(&a.path, &o, dt)?);
        }
        if a.json {
            println!("{}", serde_json::to_string_pretty(&all)?);
        } else {
            for (k, out) in all.iter().enumerate() {
                if k > 0 {
                    println!();
                }
                print_inspection(out, dt);
            }
        }
        return Ok(());
    }
    let out = mpcrl::dataset::inspect(&a.path, &opts, dt)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    print_inspection(&out, dt);
    Ok(())
}

fn print_inspection(out: &mpcrl::dataset::Inspection, dt: f64) {
    use mpcrl::escape::{number, terminal};
    println!("{} ({})", terminal(&out.source), out.format);
    // bounded widths: a recording's absurd stamps give absurd rates, not 300-digit lines
    println!(
        "samples      {} over {} s, {} Hz median / {} Hz mean",
        out.samples,
        number(out.duration_s),
        number(out.rate_hz_median),
        number(out.rate_hz_mean)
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
        // "first at" only when the finding has positions (a whole-recording one has none)
        let mut parts = Vec::new();
        if !f.first_times.is_empty() {
            let times: Vec<String> = f.first_times.iter().map(|t| number(*t)).collect();
            parts.push(format!("first at t = {} s", times.join(", ")));
        }
        if let Some(w) = f.worst {
            parts.push(format!("worst {}", number(w)));
        }
        let first = if parts.is_empty() {
            String::new()
        } else {
            format!(" ({})", parts.join(", "))
        };
        println!(
            "finding      {:>6} × {}{first}",
            f.count,
            terminal(&f.description)
        );
    }
    let c = &out.cleaning;
    println!(
        "cleaning     {} outliers dropped, {} non-increasing samples skipped, {} segment(s)",
        c.outliers_dropped, c.non_increasing_dropped, c.segments
    );
    println!(
        "resampled    {} samples at dt {} s",
        out.resampled_samples,
        number(dt)
    );
}

fn simulate(a: &SimulateArgs) -> Result<()> {
    let defaults = RawEpisode {
        controller: Some(Controller::Mpc),
        backend: Some(BackendKind::SQP),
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
    let tr = mpcrl::episode::simulate(&cfg)?;
    let command = format!(
        "mpcrl {}",
        std::env::args().skip(1).collect::<Vec<_>>().join(" ")
    );
    let m = mpcrl::episode::write_dataset(&a.output, &tr, &cfg, &command)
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
