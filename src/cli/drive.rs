//! `mpcrl drive`: one closed-loop episode on a live ROS 2 robot over DDS.

use std::net::IpAddr;
use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use mpcrl::drive::{self, CmdType, DriveOptions, LinkOptions, Network};
use mpcrl::episode::RawEpisode;

use super::episode::EpisodeArgs;

#[derive(Args, Clone)]
pub struct DriveArgs {
    /// The episode's settings (an experiment's episode file or the flags of `mpcrl episode`;
    /// the start is wherever the robot is).
    #[command(flatten)]
    episode: EpisodeArgs,
    /// The command's message: TurtleBot3 on Jazzy takes twist-stamped and drops a plain twist.
    #[arg(long, value_enum, default_value = "twist")]
    cmd_type: CmdType,
    /// ROS 2 odometry topic.
    #[arg(long, default_value = "/odom")]
    odom_topic: String,
    /// ROS 2 command topic.
    #[arg(long, default_value = "/cmd_vel")]
    cmd_topic: String,
    /// DDS domain (default: ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    domain: Option<u16>,
    /// Talk only on this address's interface (127.0.0.1: loopback unicast, no multicast); default
    /// from ROS_LOCALHOST_ONLY / ROS_AUTOMATIC_DISCOVERY_RANGE, else every interface.
    #[arg(long)]
    network: Option<IpAddr>,
    /// Odometry older than this stops the robot and ends the run with an error [s].
    #[arg(long, default_value_t = 0.5)]
    stale: f64,
    /// The first odometry (and a reader of the commands) must appear within this [s].
    #[arg(long, default_value_t = 5.0)]
    start_timeout: f64,
}

/// Drives the robot for one episode, writes drive.json and the bag, prints the summary.
pub fn exec(args: &DriveArgs) -> Result<()> {
    let e = &args.episode;
    if e.records_path().is_some() {
        bail!("--records: a drive keeps its step records in drive.json (and the messages in bag.mcap)");
    }
    for (name, v, hi) in [
        ("--stale", args.stale, 60.0),
        ("--start-timeout", args.start_timeout, 600.0),
    ] {
        if !(v.is_finite() && v > 0.0 && v <= hi) {
            bail!("{name}: expected a number of seconds in (0, {hi}], got {v}");
        }
    }
    let (base, origin) = match e.config_path() {
        Some(path) => (RawEpisode::load(path)?, path.display().to_string()),
        None => (RawEpisode::default(), "command line".to_string()),
    };
    let mut cfg = base.overlay(e.raw()).validate(&origin)?;
    // a live robot: a solve that overruns gives way to the shifted plan, within the period
    cfg.deadline_s = Some(cfg.deadline_s.unwrap_or(0.8 * cfg.dt));
    cfg.deadline_fallback = true;
    let network = Network::from_env(args.network).map_err(anyhow::Error::msg)?;
    let domain = drive::link::domain_from_env(args.domain).map_err(anyhow::Error::msg)?;
    let opts = DriveOptions {
        link: LinkOptions {
            domain,
            network,
            odom_topic: args.odom_topic.clone(),
            cmd_topic: args.cmd_topic.clone(),
            cmd_type: args.cmd_type,
        },
        stale_s: args.stale,
        start_timeout_s: args.start_timeout,
    };
    let out = e
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("reports/drive"));
    let input = match e.config_path() {
        Some(p) => Some(mpcrl::environment::digest_path(p)?),
        None => None,
    };
    let config = e.config_path().map(PathBuf::as_path);
    let done = drive::drive_into(&cfg, &opts, &out, config, input)?;
    let res = &done.result;
    let json = serde_json::to_string_pretty(res)?;
    if e.json_output() {
        println!("{json}");
    } else {
        super::episode::print_summary(&res.episode);
        let d = &res.drive;
        println!(
            "link              domain {}, network {}, {} ({}) -> {}",
            d.domain, d.network, d.cmd_topic, d.cmd_type, d.odom_topic
        );
        println!(
            "live              odometry {} received, commands {} sent ({} clamped), deadline misses {} (deadline {:.3} s)",
            d.odometry_received, d.commands_sent, d.commands_clamped, d.deadline_misses, d.deadline_s.unwrap_or(f64::NAN)
        );
        if let Some(l) = d.odom_to_command_s {
            println!(
                "odom->command     p50 {:.3e}  p95 {:.3e}  p99 {:.3e}  max {:.3e} s; oldest odometry used {:.3} s",
                l[0], l[1], l[2], l[3], d.max_odometry_age_s
            );
        }
        println!(
            "written           {} (the report set), {} and {} ({} messages)",
            out.display(),
            done.log.display(),
            done.bag.display(),
            done.messages
        );
    }
    Ok(())
}
