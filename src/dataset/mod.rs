//! Logged robot trajectories: readers, quality findings, resampling.
//!
//! Every reader produces one [`Trajectory`]: time, pose, and optionally the measured twist and
//! the commanded velocities. Formats are detected by content ([`detect`]); `--format` forces one.
//!
//! | format | what | detected by |
//! |---|---|---|
//! | `csv` | the normalised CSV `t,x,y,yaw,v,omega,cmd_v,cmd_omega` (empty cells allowed) | its header |
//! | `ros2-bag` | a rosbag2 folder (`metadata.yaml` + sqlite `.db3` or `.mcap` files), a bare `.db3` or `.mcap`, or such a folder zipped | a folder, SQLite or MCAP magic, or a zip |
//! | `ros1-csv` | a `rostopic echo -p /odom` export (`%time,field.header.stamp,…`) | a header starting `%time` |
//! | `waffle-log` | controller logs `t,x,y,ref_x,ref_y,err,v,w,…`; yaw is not logged and is derived from the path | a header starting `t,x,y,ref_x` |

mod bag;
mod inspect;
mod quality;
mod readers;
#[cfg(test)]
mod tests;

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

pub use bag::{
    convert_to_mcap, decode_odometry_cdr, decode_twist_cdr, write_bag, zip_members, McapCompression,
};
pub use inspect::{inspect, Fields, Inspection};
pub use quality::{clean, findings, Cleaning, Finding, FindingKind, QualityLimits};
pub use readers::derive_heading;

use crate::input::InputError;

/// Trajectory file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Format {
    /// Normalised CSV.
    Csv,
    /// ROS 2 bag, sqlite3 or MCAP storage (folder, `.db3`, `.mcap`, or zip).
    Ros2Bag,
    /// ROS 1 `rostopic echo -p` CSV export of `/odom`.
    Ros1Csv,
    /// TurtleBot3 Waffle controller log.
    WaffleLog,
}

impl Format {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Ros2Bag => "ros2-bag",
            Format::Ros1Csv => "ros1-csv",
            Format::WaffleLog => "waffle-log",
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [
            Format::Csv,
            Format::Ros2Bag,
            Format::Ros1Csv,
            Format::WaffleLog,
        ]
        .into_iter()
        .find(|f| f.name() == s)
        .ok_or_else(|| {
            format!("unknown format `{s}` (expected csv, ros2-bag, ros1-csv, waffle-log)")
        })
    }
}

/// One logged trajectory, samples in file order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Where it came from (path, and bag member where relevant).
    pub source: String,
    /// Time [s] since the first sample.
    pub t: Vec<f64>,
    /// Position x [m].
    pub x: Vec<f64>,
    /// Position y [m].
    pub y: Vec<f64>,
    /// Heading [rad], unwrapped (continuous).
    pub yaw: Vec<f64>,
    /// Measured linear and angular velocity, when the recording has a (non-zero) twist.
    pub twist: Option<Vec<[f64; 2]>>,
    /// Commanded linear and angular velocity per sample (NaN where the log has none), when present.
    pub cmd: Option<Vec<[f64; 2]>>,
    /// Whether the heading was derived from the path (the log has no yaw).
    pub heading_derived: bool,
    /// Whether a twist was present but all zero (the driver did not fill it) and was dropped.
    pub twist_all_zero: bool,
}

impl Trajectory {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Pose `k`.
    pub fn pose(&self, k: usize) -> [f64; 3] {
        [self.x[k], self.y[k], self.yaw[k]]
    }

    /// Duration [s].
    pub fn duration(&self) -> f64 {
        match (self.t.first(), self.t.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    /// Keeps the samples whose index satisfies `keep`.
    pub fn retain_indices(&mut self, keep: &[bool]) {
        fn filter<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut i = 0;
            v.retain(|_| {
                i += 1;
                keep[i - 1]
            });
        }
        filter(&mut self.t, keep);
        filter(&mut self.x, keep);
        filter(&mut self.y, keep);
        filter(&mut self.yaw, keep);
        if let Some(tw) = self.twist.as_mut() {
            filter(tw, keep);
        }
        if let Some(c) = self.cmd.as_mut() {
            filter(c, keep);
        }
    }

    /// The samples `range` as a new trajectory.
    pub fn slice(&self, range: std::ops::Range<usize>) -> Trajectory {
        Trajectory {
            source: self.source.clone(),
            t: self.t[range.clone()].to_vec(),
            x: self.x[range.clone()].to_vec(),
            y: self.y[range.clone()].to_vec(),
            yaw: self.yaw[range.clone()].to_vec(),
            twist: self.twist.as_ref().map(|v| v[range.clone()].to_vec()),
            cmd: self.cmd.as_ref().map(|v| v[range.clone()].to_vec()),
            heading_derived: self.heading_derived,
            twist_all_zero: self.twist_all_zero,
        }
    }

    /// Resamples to period `dt` from the first to the last sample: pose by linear interpolation
    /// (heading on the unwrapped angle), twist and command by the last sample at or before each
    /// time (zero-order hold). Samples whose time does not increase are skipped; returns the
    /// resampled trajectory and how many were skipped.
    pub fn resample(&self, dt: f64) -> (Trajectory, usize) {
        let mut idx: Vec<usize> = Vec::with_capacity(self.len());
        for k in 0..self.len() {
            if idx.last().is_none_or(|&j| self.t[k] > self.t[j]) {
                idx.push(k);
            }
        }
        let skipped = self.len() - idx.len();
        let mut out = Trajectory {
            source: self.source.clone(),
            twist: self.twist.as_ref().map(|_| Vec::new()),
            cmd: self.cmd.as_ref().map(|_| Vec::new()),
            heading_derived: self.heading_derived,
            twist_all_zero: self.twist_all_zero,
            ..Trajectory::default()
        };
        if idx.is_empty() {
            return (out, skipped);
        }
        let t0 = self.t[idx[0]];
        let t_end = self.t[*idx.last().expect("non-empty")];
        let n = ((t_end - t0) / dt + 1e-9).floor() as usize + 1;
        let mut j = 0; // position in idx with t[idx[j]] ≤ t
        for i in 0..n {
            let t = t0 + i as f64 * dt;
            while j + 1 < idx.len() && self.t[idx[j + 1]] <= t {
                j += 1;
            }
            let (a, b) = (idx[j], idx[(j + 1).min(idx.len() - 1)]);
            let w = if b == a {
                0.0
            } else {
                ((t - self.t[a]) / (self.t[b] - self.t[a])).clamp(0.0, 1.0)
            };
            let lerp = |v: &[f64]| v[a] + w * (v[b] - v[a]);
            out.t.push(t - t0);
            out.x.push(lerp(&self.x));
            out.y.push(lerp(&self.y));
            out.yaw.push(lerp(&self.yaw));
            if let (Some(o), Some(s)) = (out.twist.as_mut(), self.twist.as_ref()) {
                o.push(s[a]);
            }
            if let (Some(o), Some(s)) = (out.cmd.as_mut(), self.cmd.as_ref()) {
                o.push(s[a]);
            }
        }
        (out, skipped)
    }
}

/// How to read a trajectory.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Force a format instead of detecting it.
    pub format: Option<Format>,
    /// For a zip holding several bags: which one (its folder name).
    pub member: Option<String>,
}

/// Name of the dataset embedded in the binary (`--dataset default`).
pub const EMBEDDED_NAME: &str = "default";
/// The embedded dataset: `datasets/sim-default/states.csv`, simulated by `mpcrl dataset simulate`.
pub const EMBEDDED_CSV: &str = include_str!("../../datasets/sim-default/states.csv");
/// Its manifest.
pub const EMBEDDED_MANIFEST: &str = include_str!("../../datasets/sim-default/manifest.json");

/// The embedded text for `path`, when `path` names the embedded dataset and no such file exists.
pub(crate) fn embedded(path: &Path) -> Option<&'static str> {
    (path == Path::new(EMBEDDED_NAME) && !path.exists()).then_some(EMBEDDED_CSV)
}

/// The sha256 digest of the dataset at `path` (the embedded bytes for the embedded dataset).
pub fn digest(path: &Path) -> Result<crate::environment::FileDigest, InputError> {
    match embedded(path) {
        Some(text) => Ok(crate::environment::digest_bytes(
            "embedded:datasets/sim-default/states.csv",
            text.as_bytes(),
        )),
        None => crate::environment::digest_path(path),
    }
}

/// Detects the format of `path` by its content.
pub fn detect(path: &Path) -> Result<Format, InputError> {
    let p = path.display().to_string();
    if embedded(path).is_some() {
        return Ok(Format::Csv);
    }
    if path.is_dir() {
        return Ok(Format::Ros2Bag);
    }
    // first_bytes checks the file type and size first: a FIFO would block, /dev/zero fill memory
    let head = first_bytes(path, &p)?;
    if head.is_empty() {
        return Err(InputError::File {
            path: p,
            msg: "empty file".into(),
        });
    }
    if head.starts_with(b"PK\x03\x04")
        || head.starts_with(b"SQLite format 3")
        || head.starts_with(bag::MCAP_MAGIC)
    {
        return Ok(Format::Ros2Bag);
    }
    // the header line only (at most 64 KiB), not the whole recording
    let mut line = Vec::new();
    {
        use std::io::{BufRead, Read};
        let f = std::fs::File::open(path).map_err(|source| InputError::Io {
            path: p.clone(),
            cause: source,
        })?;
        std::io::BufReader::new(f.take(64 << 10))
            .read_until(b'\n', &mut line)
            .map_err(|source| InputError::Io {
                path: p.clone(),
                cause: source,
            })?;
    }
    let text = String::from_utf8_lossy(&line);
    let first = text
        .lines()
        .next()
        .unwrap_or("")
        .trim_start_matches('\u{feff}')
        .trim();
    if first.starts_with("%time") {
        Ok(Format::Ros1Csv)
    } else if first.starts_with("t,x,y,ref_x") {
        Ok(Format::WaffleLog)
    } else if first.starts_with("t,x,y,yaw") {
        Ok(Format::Csv)
    } else {
        Err(InputError::Line {
            path: p,
            line: 1,
            msg: format!(
                "unrecognised header `{}` (expected t,x,y,yaw,…; %time,…; or t,x,y,ref_x,…)",
                first.chars().take(60).collect::<String>()
            ),
        })
    }
}

/// The first 16 bytes of the file at `path` (fewer when it is shorter), which tell its format;
/// `label` names it in errors. Read to the end of those bytes, not one `read` (which may stop
/// short).
pub(crate) fn first_bytes(path: &Path, label: &str) -> Result<Vec<u8>, InputError> {
    use std::io::Read;
    let mut head = Vec::with_capacity(16);
    // a FIFO would block the open, a device is no recording: both refused first
    crate::io::check_input(path, crate::io::MAX_RECORDING)
        .and_then(|()| std::fs::File::open(path))
        .and_then(|f| f.take(16).read_to_end(&mut head))
        .map_err(|source| InputError::Io {
            path: label.to_string(),
            cause: source,
        })?;
    Ok(head)
}

/// Reads one trajectory.
pub fn load(path: &Path, opts: &LoadOptions) -> Result<(Format, Trajectory), InputError> {
    let format = match opts.format {
        Some(f) => f,
        None => detect(path)?,
    };
    let traj = match format {
        Format::Csv => readers::read_normalised(path)?,
        Format::Ros1Csv => readers::read_ros1(path)?,
        Format::WaffleLog => readers::read_waffle(path)?,
        Format::Ros2Bag => bag::read(path, opts.member.as_deref())?,
    };
    if traj.is_empty() {
        return Err(InputError::File {
            path: path.display().to_string(),
            msg: "no samples".into(),
        });
    }
    // one time-order rule for every format, bags included
    readers::check_order(&path.display().to_string(), &traj.t)?;
    Ok((format, traj))
}

/// Unwraps a sequence of angles in place (continuous, first value kept).
pub fn unwrap_angles(a: &mut [f64]) {
    use std::f64::consts::PI;
    for k in 1..a.len() {
        let mut d = a[k] - a[k - 1];
        if !(-PI..=PI).contains(&d) {
            d = (d + PI).rem_euclid(2.0 * PI) - PI;
        }
        a[k] = a[k - 1] + d;
    }
}

/// Yaw of a unit quaternion.
pub fn quaternion_yaw(x: f64, y: f64, z: f64, w: f64) -> f64 {
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// How to turn a recording into controller-period samples.
#[derive(Clone, Debug, Default)]
pub struct PrepareOptions {
    /// Reading.
    pub load: LoadOptions,
    /// Remove outlier samples first.
    pub drop_outliers: bool,
    /// Split into segments at gaps.
    pub split_at_gaps: bool,
    /// Thresholds.
    pub limits: QualityLimits,
}

/// A recording read, optionally cleaned, and resampled to the controller period.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// Detected or forced format.
    pub format: Format,
    /// The recording as read.
    pub raw: Trajectory,
    /// Quality findings of the recording as read.
    pub findings: Vec<Finding>,
    /// What cleaning did.
    pub cleaning: Cleaning,
    /// Resampled segments (one unless split at gaps).
    pub segments: Vec<Trajectory>,
}

/// Reads, checks, optionally cleans, and resamples `path` to period `dt`.
pub fn prepare(path: &Path, opts: &PrepareOptions, dt: f64) -> Result<Prepared, InputError> {
    let (format, raw) = load(path, &opts.load)?;
    let found = findings(&raw, &opts.limits);
    let (segs, mut cleaning) = clean(&raw, &opts.limits, opts.drop_outliers, opts.split_at_gaps);
    let mut segments = Vec::with_capacity(segs.len());
    // resampling a sparse recording over a long span would make an enormous one: refuse
    let planned: f64 = segs.iter().map(|s| s.duration() / dt + 1.0).sum();
    let limit = (100 * raw.len()).max(100_000) as f64;
    if !planned.is_finite() || planned > limit {
        return Err(InputError::File {
            path: path.display().to_string(),
            msg: format!(
                "resampling {} samples over {:.1} s at dt {} s would make {} samples (limit {limit:.0}): \
                 check the time column, or split at gaps (--split-at-gaps)",
                raw.len(),
                raw.duration(),
                crate::escape::number(dt),
                crate::escape::number(planned)
            ),
        });
    }
    for s in segs {
        let (r, skipped) = s.resample(dt);
        cleaning.non_increasing_dropped += skipped;
        if !r.is_empty() {
            segments.push(r);
        }
    }
    Ok(Prepared {
        format,
        raw,
        findings: found,
        cleaning,
        segments,
    })
}

/// The actions of a trajectory for transitions: the logged command where present, else the
/// measured twist, else velocities differentiated from the pose (projected on the heading).
/// Returns the actions and where they came from.
pub fn actions_of(tr: &Trajectory) -> (Vec<[f64; 2]>, &'static str) {
    if let Some(c) = &tr.cmd {
        return (c.clone(), "logged command");
    }
    if let Some(t) = &tr.twist {
        return (t.clone(), "measured twist");
    }
    let n = tr.len();
    let mut out = vec![[0.0; 2]; n];
    for k in 0..n.saturating_sub(1) {
        let dt = tr.t[k + 1] - tr.t[k];
        if dt > 0.0 {
            let (dx, dy) = (tr.x[k + 1] - tr.x[k], tr.y[k + 1] - tr.y[k]);
            let (s, c) = tr.yaw[k].sin_cos();
            out[k] = [(c * dx + s * dy) / dt, (tr.yaw[k + 1] - tr.yaw[k]) / dt];
        }
    }
    if n >= 2 {
        out[n - 1] = out[n - 2];
    }
    (out, "differentiated from the pose")
}
