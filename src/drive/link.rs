//! The DDS side of `mpcrl drive`: one RustDDS participant, a reader of `nav_msgs/Odometry` and a
//! writer of `geometry_msgs/Twist` or `TwistStamped`, on ROS 2's topic names (`/odom` is the DDS
//! topic `rt/odom`) and QoS (odometry read best-effort, as ROS's sensor-data profile; commands
//! written reliable, keep last 10, as the TurtleBot3 node reads them).

use std::net::IpAddr;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use rustdds::no_key::{DataReader, DataWriter};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{DomainParticipant, DomainParticipantBuilder, QosPolicyBuilder, TopicKind};

use super::msg::{
    Header, Odometry, Time, Twist, TwistStamped, ODOMETRY_TYPE, TWIST_STAMPED_TYPE, TWIST_TYPE,
};

/// Which message the commands go out as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CmdType {
    /// `geometry_msgs/msg/Twist` (TurtleBot3 on Humble).
    Twist,
    /// `geometry_msgs/msg/TwistStamped` (TurtleBot3 on Jazzy, which drops a plain Twist).
    TwistStamped,
}

impl CmdType {
    /// The DDS type name.
    pub fn dds_type(self) -> &'static str {
        match self {
            CmdType::Twist => TWIST_TYPE,
            CmdType::TwistStamped => TWIST_STAMPED_TYPE,
        }
    }
}

/// The ROS 2 name of a DDS type name: `geometry_msgs::msg::dds_::Twist_` → `geometry_msgs/msg/Twist`.
pub fn ros_type_name(dds: &str) -> String {
    dds.replace("::dds_::", "::")
        .trim_end_matches('_')
        .replace("::", "/")
}

/// The DDS topic of a ROS 2 topic: `/cmd_vel` → `rt/cmd_vel`. Refuses names ROS 2 would refuse
/// (empty, with characters other than letters, digits, `_` and `/`, or `//`).
pub fn dds_topic(ros: &str) -> Result<String, String> {
    let name = ros.trim_start_matches('/');
    let ok = !name.is_empty()
        && !name.contains("//")
        && !name.ends_with('/')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/')
        && !name.starts_with(|c: char| c.is_ascii_digit());
    if ok {
        Ok(format!("rt/{name}"))
    } else {
        Err(format!(
            "`{ros}` is not a ROS 2 topic name (letters, digits, `_` and `/`, not starting with a digit)"
        ))
    }
}

/// Where the participant may talk.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Network {
    /// The defaults of a robot's LAN (every interface, multicast discovery).
    Default,
    /// Only these addresses' interfaces, with RustDDS's same-host discovery: with 127.0.0.1,
    /// loopback unicast and no multicast at all (the loopback interface carries none).
    Only(Vec<IpAddr>),
}

impl std::fmt::Display for Network {
    /// `default`, or the addresses joined by `,`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Network::Default => f.write_str("default"),
            Network::Only(a) => {
                let list: Vec<String> = a.iter().map(IpAddr::to_string).collect();
                f.write_str(&list.join(","))
            }
        }
    }
}

impl Network {
    /// `--network ADDR` when given, else ROS 2's own switches: `ROS_LOCALHOST_ONLY=1` (Humble)
    /// or `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (Jazzy) mean 127.0.0.1; `OFF` is refused
    /// (no discovery, nothing to drive).
    pub fn from_env(flag: Option<IpAddr>) -> Result<Self, String> {
        if let Some(a) = flag {
            return Ok(Network::Only(vec![a]));
        }
        let localhost = std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| v.trim() == "1");
        let range = std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .map(|v| v.trim().to_ascii_uppercase())
            .unwrap_or_default();
        if range == "OFF" {
            return Err(
                "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: no discovery, so no robot to drive (use LOCALHOST, SUBNET or --network ADDR)".into(),
            );
        }
        if localhost || range == "LOCALHOST" {
            return Ok(Network::Only(vec![IpAddr::from([127, 0, 0, 1])]));
        }
        Ok(Network::Default)
    }
}

/// The DDS domain: `--domain`, else `ROS_DOMAIN_ID`, else 0; at most 232 (ROS 2's limit with
/// the default port mapping).
pub fn domain_from_env(flag: Option<u16>) -> Result<u16, String> {
    let d = match flag {
        Some(d) => d,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) if !v.trim().is_empty() => v
                .trim()
                .parse::<u16>()
                .map_err(|_| format!("ROS_DOMAIN_ID `{v}` is not a domain id (0 to 232)"))?,
            _ => 0,
        },
    };
    if d > 232 {
        return Err(format!("domain {d}: ROS 2 domain ids go from 0 to 232"));
    }
    Ok(d)
}

/// How the link is made.
#[derive(Clone, Debug)]
pub struct LinkOptions {
    /// DDS domain.
    pub domain: u16,
    /// Where to talk.
    pub network: Network,
    /// ROS 2 odometry topic (`/odom`).
    pub odom_topic: String,
    /// ROS 2 command topic (`/cmd_vel`).
    pub cmd_topic: String,
    /// The command's message type.
    pub cmd_type: CmdType,
}

enum CmdWriter {
    Plain(DataWriter<Twist>),
    Stamped(DataWriter<TwistStamped>),
}

/// An odometry message as received.
pub struct Received {
    /// The message.
    pub msg: Odometry,
    /// When it was taken from the reader (system clock).
    pub at: SystemTime,
}

/// The participant, the odometry reader and the command writer.
pub struct Link {
    participant: DomainParticipant,
    odom: DataReader<Odometry>,
    cmd: CmdWriter,
    opts: LinkOptions,
    cmd_dds: String,
}

/// Nanoseconds since the Unix epoch of a system time (0 before it).
pub fn unix_nanos(t: SystemTime) -> i64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

/// The stamped command of `u` sent at `t_ns` [ns since the epoch], as `send` publishes it.
pub fn stamped(u: [f64; 2], t_ns: i64) -> TwistStamped {
    TwistStamped {
        header: Header {
            stamp: Time::from_nanos(t_ns),
            frame_id: "base_footprint".into(),
        },
        twist: Twist::of(u),
    }
}

/// Seconds since the Unix epoch of a system time (0 before it).
pub fn unix_secs(t: SystemTime) -> f64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl Link {
    /// Makes the participant, the reader and the writer. The error says what failed.
    pub fn open(opts: &LinkOptions) -> Result<Link, String> {
        let odom_dds = dds_topic(&opts.odom_topic).map_err(|e| format!("--odom-topic: {e}"))?;
        let cmd_dds = dds_topic(&opts.cmd_topic).map_err(|e| format!("--cmd-topic: {e}"))?;
        let mut b = DomainParticipantBuilder::new(opts.domain);
        if let Network::Only(addrs) = &opts.network {
            b = b
                .with_only_networks(addrs.iter().copied())
                .same_host_loopback(true);
        }
        let participant = b
            .build()
            .map_err(|e| format!("DDS participant on domain {}: {e:?}", opts.domain))?;
        let sensor = QosPolicyBuilder::new()
            .reliability(Reliability::BestEffort)
            .history(History::KeepLast { depth: 5 })
            .durability(Durability::Volatile)
            .build();
        let reliable = QosPolicyBuilder::new()
            .reliability(Reliability::Reliable {
                max_blocking_time: rustdds::Duration::from_millis(20),
            })
            .history(History::KeepLast { depth: 10 })
            .durability(Durability::Volatile)
            .build();
        let err = |what: &str, e: &dyn std::fmt::Debug| format!("DDS {what}: {e:?}");
        let odom_topic = participant
            .create_topic(
                odom_dds.clone(),
                ODOMETRY_TYPE.into(),
                &sensor,
                TopicKind::NoKey,
            )
            .map_err(|e| err(&format!("topic {}", opts.odom_topic), &e))?;
        let cmd_topic = participant
            .create_topic(
                cmd_dds.clone(),
                opts.cmd_type.dds_type().into(),
                &reliable,
                TopicKind::NoKey,
            )
            .map_err(|e| err(&format!("topic {}", opts.cmd_topic), &e))?;
        let sub = participant
            .create_subscriber(&sensor)
            .map_err(|e| err("subscriber", &e))?;
        let odom = sub
            .create_datareader_no_key_cdr::<Odometry>(&odom_topic, Some(sensor.clone()))
            .map_err(|e| err("odometry reader", &e))?;
        let publisher = participant
            .create_publisher(&reliable)
            .map_err(|e| err("publisher", &e))?;
        let cmd = match opts.cmd_type {
            CmdType::Twist => CmdWriter::Plain(
                publisher
                    .create_datawriter_no_key_cdr::<Twist>(&cmd_topic, Some(reliable.clone()))
                    .map_err(|e| err("command writer", &e))?,
            ),
            CmdType::TwistStamped => CmdWriter::Stamped(
                publisher
                    .create_datawriter_no_key_cdr::<TwistStamped>(
                        &cmd_topic,
                        Some(reliable.clone()),
                    )
                    .map_err(|e| err("command writer", &e))?,
            ),
        };
        Ok(Link {
            participant,
            odom,
            cmd,
            opts: opts.clone(),
            cmd_dds,
        })
    }

    /// The options the link was made with.
    pub fn options(&self) -> &LinkOptions {
        &self.opts
    }

    /// Every odometry message waiting, oldest first (at most 1000 a call).
    pub fn take_odometry(&mut self) -> Vec<Received> {
        let mut out = Vec::new();
        while out.len() < 1000 {
            match self.odom.take_next_sample() {
                Ok(Some(s)) => out.push(Received {
                    msg: s.into_value(),
                    at: SystemTime::now(),
                }),
                Ok(None) => break,
                Err(e) => {
                    // an undecodable sample is dropped (and counted by the caller as nothing)
                    eprintln!("warning: odometry sample not read: {e:?}");
                    break;
                }
            }
        }
        out
    }

    /// Publishes the command `u` stamped `stamp` (TwistStamped only). The error names the topic.
    pub fn send(&self, u: [f64; 2], stamp: SystemTime) -> Result<(), String> {
        let r = match &self.cmd {
            CmdWriter::Plain(w) => w.write(Twist::of(u), None).map_err(|e| format!("{e:?}")),
            CmdWriter::Stamped(w) => w
                .write(stamped(u, unix_nanos(stamp)), None)
                .map_err(|e| format!("{e:?}")),
        };
        r.map_err(|e| format!("publishing on {}: {e}", self.opts.cmd_topic))
    }

    /// Waits up to `max` for the readers of the commands to acknowledge what was sent.
    pub fn flush(&self, max: Duration) {
        let _ = match &self.cmd {
            CmdWriter::Plain(w) => w.wait_for_acknowledgments(max),
            CmdWriter::Stamped(w) => w.wait_for_acknowledgments(max),
        };
    }

    /// The DDS type names of the readers discovered on the command topic (any participant).
    pub fn command_readers(&self) -> Vec<String> {
        self.participant
            .discovered_readers()
            .into_iter()
            .filter(|r| r.subscription_topic_data.topic_name == self.cmd_dds)
            .map(|r| r.subscription_topic_data.type_name().clone())
            .collect()
    }

    /// How many readers of our command type were discovered on the command topic (our writer
    /// is reliable, so every such reader matches it).
    pub fn matched_readers(&self) -> usize {
        let ours = self.opts.cmd_type.dds_type();
        self.command_readers().iter().filter(|t| *t == ours).count()
    }
}
