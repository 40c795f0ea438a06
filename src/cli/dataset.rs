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
    /// Export recordings (or a run's episodes) as a Minari offline-RL dataset with the spaces of
    /// mpcrl/TurtleBot3-v0, where Minari looks (MINARI_DATASETS_PATH): runs the Python package's
    /// exporter, `python -m mpcrl.minari` (pip install ./python "minari[hdf5]" pillow).
    Export(ExportArgs),
}

/// The formats `dataset export` writes.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ExportFormat {
    /// Farama's Minari (HDF5).
    Minari,
}

#[derive(Args)]
pub struct ExportArgs {
    /// The format.
    #[arg(long, value_enum)]
    to: ExportFormat,
    /// The dataset id, namespace/name-v0.
    #[arg(long)]
    id: String,
    /// A run's folder: export its episodes/*.json instead of recordings.
    #[arg(long)]
    run: Option<PathBuf>,
    /// The Python with mpcrl and minari installed (default: $MPCRL_PYTHON, else python3).
    #[arg(long)]
    python: Option<PathBuf>,
    /// Control period [s].
    #[arg(long, default_value = "0.1")]
    dt: String,
    /// Goal pose X,Y,THETA.
    #[arg(long, default_value = "0,0,0", allow_hyphen_values = true)]
    goal: String,
    /// Running-cost weights on x, y, θ, v, ω.
    #[arg(long, default_value = "1,10,1,0,0")]
    weights: String,
    /// Robot limit profile.
    #[arg(long, default_value = "paper")]
    profile: String,
    /// The environment's episode length [s] (its observation bound grows with it).
    #[arg(long, default_value = "20")]
    duration: String,
    /// Replace an existing dataset of this id.
    #[arg(long)]
    overwrite: bool,
    /// Recordings (none: the embedded dataset).
    paths: Vec<PathBuf>,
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
        DatasetCommand::Export(a) => export(a),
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

/// `dataset export --to minari`: the Python package's exporter, with this command's arguments.
fn export(a: &ExportArgs) -> Result<()> {
    let ExportFormat::Minari = a.to;
    let py = a
        .python
        .clone()
        .or_else(|| std::env::var_os("MPCRL_PYTHON").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("python3"));
    let mut cmd = std::process::Command::new(&py);
    cmd.args(["-m", "mpcrl.minari", "--id", &a.id])
        .args(["--dt", &a.dt, "--goal", &a.goal, "--weights", &a.weights])
        .args(["--profile", &a.profile, "--duration", &a.duration]);
    if let Some(r) = &a.run {
        cmd.arg("--run").arg(r);
    }
    if a.overwrite {
        cmd.arg("--overwrite");
    }
    cmd.arg("--").args(&a.paths);
    let status = cmd.status().with_context(|| {
        format!(
            "running {} (the Python with mpcrl and minari: --python or MPCRL_PYTHON)",
            py.display()
        )
    })?;
    if !status.success() {
        anyhow::bail!(
            "the Minari export failed ({}): {} -m mpcrl.minari needs the Python package and \
             minari (pip install ./python \"minari[hdf5]\" pillow)",
            status,
            py.display()
        );
    }
    Ok(())
}
