//! `mpcrl drive`: one closed-loop episode on a live ROS 2 robot (or Gazebo, or the stand-in
//! `scripts/turtlebot3_standin.py`) over DDS, through the one runner of every episode
//! ([`crate::episode::run_on`]) with the robot as its [`Plant`].
//!
//! Safety, in this order: every command is checked finite and clamped to the profile before it
//! is published; a zero command is published on every way out (the end, SIGINT/SIGTERM, an
//! error, a panic: [`RosPlant`]'s `Drop`); odometry older than the stale limit stops the robot and
//! ends the run with an error naming the topic and the age; no odometry within the start timeout
//! is an error naming the domain and the topic; a command topic read only as another type is an
//! error naming both types (a Jazzy TurtleBot3 drops a plain `Twist` without a word).

use std::time::{Duration, Instant, SystemTime};

use serde::Serialize;

use crate::episode::{EpisodeConfig, EpisodeResult};
use crate::error::HarnessError;
use crate::model::{Limits, Pose};
use crate::plant::Plant;
use crate::results::LiveSummary;
use crate::runner::Status;
use crate::stats::quantile;

pub mod link;
pub mod msg;

pub use link::{CmdType, Link, LinkOptions, Network};

/// How `drive` watches the robot.
#[derive(Clone, Debug)]
pub struct DriveOptions {
    /// The DDS link.
    pub link: LinkOptions,
    /// Odometry older than this stops the robot [s].
    pub stale_s: f64,
    /// The first odometry must arrive within this [s].
    pub start_timeout_s: f64,
}

/// A message as it went by, for the bag: receive (or send) time [ns since the epoch] and its
/// value.
#[derive(Clone, Debug)]
pub struct Logged<T> {
    /// Nanoseconds since the Unix epoch.
    pub t_ns: i64,
    /// The message.
    pub msg: T,
}

/// Receives the messages that went by (odometry as received, commands as sent), for the bag.
pub type BagSink<'a> = &'a mut dyn FnMut(&[Logged<msg::Odometry>], &[Logged<[f64; 2]>]);

/// The robot behind a DDS link, as the runner's plant.
pub struct RosPlant {
    link: Link,
    limits: Limits,
    stale: Duration,
    /// The latest odometry: world pose, header stamp [s since epoch], when it arrived.
    latest: Option<(Pose, f64, Instant)>,
    next_tick: Option<Instant>,
    fault: Option<String>,
    /// Odometry received, for the bag.
    pub odom_log: Vec<Logged<msg::Odometry>>,
    /// Commands sent (v, ω), for the bag.
    pub cmd_log: Vec<Logged<[f64; 2]>>,
    e2e: Vec<f64>,
    max_age: f64,
    clamped: usize,
    stopped: bool,
}

impl RosPlant {
    /// Opens the link and waits for the first odometry (within the start timeout) and for a
    /// reader of the commands of our type. The errors name the domain, the topic and the types.
    pub fn connect(opts: &DriveOptions, limits: Limits) -> Result<Self, HarnessError> {
        let plant_err = |msg: String| HarnessError::Plant { msg };
        let link = Link::open(&opts.link).map_err(plant_err)?;
        let mut p = RosPlant {
            link,
            limits,
            stale: Duration::from_secs_f64(opts.stale_s),
            latest: None,
            next_tick: None,
            fault: None,
            odom_log: Vec::new(),
            cmd_log: Vec::new(),
            e2e: Vec::new(),
            max_age: 0.0,
            clamped: 0,
            stopped: false,
        };
        let t0 = Instant::now();
        let limit = Duration::from_secs_f64(opts.start_timeout_s);
        let o = &opts.link;
        while p.latest.is_none() {
            HarnessError::check_interrupt()?;
            if t0.elapsed() > limit {
                return Err(plant_err(format!(
                    "no odometry on {} (DDS topic {}, nav_msgs/msg/Odometry) in domain {} within {} s; is the robot up, and are ROS_DOMAIN_ID and ROS_LOCALHOST_ONLY / ROS_AUTOMATIC_DISCOVERY_RANGE the same on both sides?",
                    o.odom_topic,
                    link::dds_topic(&o.odom_topic).unwrap_or_default(),
                    o.domain,
                    opts.start_timeout_s
                )));
            }
            p.poll();
            std::thread::sleep(Duration::from_millis(5));
        }
        // a reader of the commands: ours matched, or one of another type (the mismatch a Jazzy
        // robot would otherwise hide)
        while p.link.matched_readers() == 0 {
            HarnessError::check_interrupt()?;
            let others: Vec<String> = p
                .link
                .command_readers()
                .into_iter()
                .filter(|t| t != o.cmd_type.dds_type())
                .collect();
            if let Some(t) = others.first() {
                return Err(plant_err(format!(
                    "type mismatch on {}: the robot reads {} ({t}), this run sends {}; run with --cmd-type {}",
                    o.cmd_topic,
                    link::ros_type_name(t),
                    link::ros_type_name(o.cmd_type.dds_type()),
                    if t == msg::TWIST_STAMPED_TYPE { "twist-stamped" } else { "twist" }
                )));
            }
            if t0.elapsed() > limit {
                return Err(plant_err(format!(
                    "no reader of {} ({}) in domain {} within {} s: the commands would go nowhere",
                    o.cmd_topic,
                    link::ros_type_name(o.cmd_type.dds_type()),
                    o.domain,
                    opts.start_timeout_s
                )));
            }
            p.poll();
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(p)
    }

    /// Takes the odometry waiting; a message without a finite pose is logged and not used.
    fn poll(&mut self) {
        for r in self.link.take_odometry() {
            let t_ns = link::unix_nanos(r.at);
            if let Some(pose) = r.msg.planar() {
                self.latest = Some((pose, r.msg.header.stamp.secs(), Instant::now()));
            }
            self.odom_log.push(Logged { t_ns, msg: r.msg });
        }
    }

    /// Publishes `u` after checking it: non-finite → zero, then clamped to the profile.
    fn publish(&mut self, u: [f64; 2]) -> Result<(), String> {
        let safe = if u.iter().all(|v| v.is_finite()) {
            self.limits.saturate(u)
        } else {
            [0.0, 0.0]
        };
        if safe != u {
            self.clamped += 1;
        }
        let at = SystemTime::now();
        self.link.send(safe, at)?;
        self.stopped = false;
        self.cmd_log.push(Logged {
            t_ns: link::unix_nanos(at),
            msg: safe,
        });
        Ok(())
    }

    /// Publishes zero and waits (at most 200 ms) for the readers to acknowledge it: the run's
    /// last word to the robot.
    pub fn stop(&mut self) {
        for _ in 0..3 {
            let _ = self.publish([0.0, 0.0]);
        }
        self.link.flush(Duration::from_millis(200));
        self.stopped = true;
    }

    /// The live summary of the run, with `misses` deadline misses out of the result.
    pub fn summary(&self, cfg: &EpisodeConfig, misses: usize) -> LiveSummary {
        let o = self.link.options();
        let mut e = self.e2e.clone();
        e.sort_by(f64::total_cmp);
        let q = |p: f64| quantile(&e, p / 100.0);
        LiveSummary {
            domain: o.domain,
            network: o.network.to_string(),
            odom_topic: o.odom_topic.clone(),
            cmd_topic: o.cmd_topic.clone(),
            cmd_type: link::ros_type_name(o.cmd_type.dds_type()),
            odometry_received: self.odom_log.len(),
            commands_sent: self.cmd_log.len(),
            commands_clamped: self.clamped,
            deadline_misses: misses,
            deadline_s: cfg.deadline_s,
            odom_to_command_s: e.last().map(|&max| [q(50.0), q(95.0), q(99.0), max]),
            max_odometry_age_s: self.max_age,
        }
    }
}

impl Plant for RosPlant {
    fn pose(&self) -> Pose {
        self.latest.map_or([0.0; 3], |l| l.0)
    }

    fn observe(&mut self) -> Pose {
        self.poll();
        if let Some((_, _, at)) = self.latest {
            self.max_age = self.max_age.max(at.elapsed().as_secs_f64());
        }
        self.pose()
    }

    fn apply(&mut self, u: [f64; 2], dt: f64) {
        if let Err(e) = self.publish(u) {
            self.fault = Some(e);
            return;
        }
        if let Some((_, stamp, _)) = self.latest {
            self.e2e.push(link::unix_secs(SystemTime::now()) - stamp);
        }
        let period = Duration::from_secs_f64(dt);
        let tick = match self.next_tick {
            Some(t) => t + period,
            None => Instant::now() + period,
        };
        // a late step does not try to catch up: the next period starts now
        let tick = tick.max(Instant::now());
        self.next_tick = Some(tick);
        // wait out the period, reading odometry, watching its age and the stop signal
        loop {
            self.poll();
            let age = self.latest.map_or(Duration::MAX, |l| l.2.elapsed());
            if age > self.stale {
                self.stop();
                self.fault = Some(format!(
                    "odometry on {} is {:.3} s old (limit {} s, --stale): the robot was stopped",
                    self.link.options().odom_topic,
                    age.as_secs_f64(),
                    self.stale.as_secs_f64()
                ));
                return;
            }
            let now = Instant::now();
            if now >= tick || crate::interrupt::requested() {
                return;
            }
            std::thread::sleep((tick - now).min(Duration::from_millis(2)));
        }
    }

    fn fault(&mut self) -> Option<String> {
        self.fault.take()
    }
}

impl Drop for RosPlant {
    fn drop(&mut self) {
        // every way out, a panic's unwinding included, ends with the robot told to stop (once:
        // not again when the last thing sent already was the stop)
        if !self.stopped {
            self.stop();
        }
    }
}

/// The result of a drive: the episode as the runner reports it and the live summary.
#[derive(Clone, Debug, Serialize)]
pub struct DriveResult {
    /// The episode (the same fields as `mpcrl episode --json`).
    pub episode: EpisodeResult,
    /// The link and the live timings.
    pub drive: LiveSummary,
}

/// Runs the episode `cfg` on the robot behind `opts`; `bag` receives the messages (also when the
/// run fails: what went by is kept). The robot is told to stop on every way out.
pub fn drive(
    cfg: &EpisodeConfig,
    opts: &DriveOptions,
    bag: BagSink<'_>,
) -> Result<DriveResult, HarnessError> {
    let mut plant = RosPlant::connect(opts, cfg.profile.limits())?;
    let res = crate::episode::run_on(cfg, &mut plant);
    plant.stop();
    bag(&plant.odom_log, &plant.cmd_log);
    let episode = res?;
    let misses = episode
        .records
        .iter()
        .filter(|r| {
            r.solve.status == Status::Deadline
                || r.solve.solve_time_s > cfg.deadline_s.unwrap_or(f64::INFINITY)
        })
        .count();
    let drive = plant.summary(cfg, misses);
    Ok(DriveResult { episode, drive })
}

/// What [`drive_into`] wrote.
#[derive(Debug)]
pub struct Driven {
    /// The drive's result (also in `drive.json`).
    pub result: DriveResult,
    /// `drive.json`.
    pub log: std::path::PathBuf,
    /// `bag.mcap`.
    pub bag: std::path::PathBuf,
    /// Messages in the bag.
    pub messages: usize,
}

/// Drives the episode `cfg` on the robot behind `opts` into the folder `out`: the report set of
/// a one-episode run ([`crate::experiment::single::write_set`]) with `drive.json` and the bag
/// `bag.mcap` (also written when the run fails: what went by is kept) in its manifest. `config`
/// is the settings file read (its digest `input`), which the outputs must not overwrite.
pub fn drive_into(
    cfg: &EpisodeConfig,
    opts: &DriveOptions,
    out: &std::path::Path,
    config: Option<&std::path::Path>,
    input: Option<crate::environment::FileDigest>,
) -> Result<Driven, HarnessError> {
    let c = crate::experiment::single::experiment_of(cfg, "drive");
    crate::experiment::job::refuse_outputs_over_inputs(out, config, &c)?;
    std::fs::create_dir_all(out).map_err(|e| HarnessError::io(out.display(), e))?;
    // readers refuse the folder from here until the report set is sealed
    crate::report::manifest::begin(out, "drive").map_err(|e| HarnessError::io(out.display(), e))?;
    let bag_path = out.join("bag.mcap");
    let mut bag_result = Ok(0);
    let stamped = opts.link.cmd_type == CmdType::TwistStamped;
    let mut write_bag = |odom: &[Logged<msg::Odometry>], cmd: &[Logged<[f64; 2]>]| {
        let odom: Vec<(i64, Vec<u8>)> = odom
            .iter()
            .filter_map(|l| msg::cdr_message(&l.msg).ok().map(|b| (l.t_ns, b)))
            .collect();
        // the commands as sent: stamped with their send time when they went out stamped
        let cmd: Vec<(i64, Vec<u8>)> = cmd
            .iter()
            .filter_map(|l| {
                let bytes = if stamped {
                    msg::cdr_message(&link::stamped(l.msg, l.t_ns))
                } else {
                    msg::cdr_message(&msg::Twist::of(l.msg))
                };
                bytes.ok().map(|b| (l.t_ns, b))
            })
            .collect();
        bag_result = crate::dataset::write_bag(&bag_path, &odom, &cmd, stamped);
    };
    let res = drive(cfg, opts, &mut write_bag);
    let messages = bag_result?;
    let result = res?;
    let log = out.join("drive.json");
    let json = serde_json::to_string_pretty(&result).map_err(|e| HarnessError::Internal {
        what: log.display().to_string(),
        msg: e.to_string(),
    })?;
    crate::io::write_atomic(&log, json.as_bytes())
        .map_err(|e| HarnessError::io(log.display(), e))?;
    crate::experiment::single::write_set(
        out,
        "drive",
        "drive",
        result.episode.clone(),
        Some(result.drive.clone()),
        input,
        &[log.clone(), bag_path.clone()],
    )?;
    Ok(Driven {
        result,
        log,
        bag: bag_path,
        messages,
    })
}
