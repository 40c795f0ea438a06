//! ROS 2 bags (rosbag2) in either storage, sqlite3 ([`db3`]) or MCAP ([`mcap`], the default
//! since ROS 2 Iron): a folder with `metadata.yaml` and `.db3` or `.mcap` files, a single `.db3`
//! or `.mcap`, or such a folder zipped. `nav_msgs/msg/Odometry` and `geometry_msgs/msg/Twist`
//! messages are decoded from their CDR bytes by one decoder ([`cdr`]) for both storages, and
//! turned into a trajectory by one assembly ([`assemble`]).
//!
//! A zip is never extracted as a whole: only the chosen bag's storage files are written, into a
//! temporary folder, under names of our own (entry names cannot escape it), with limits on the
//! number of entries and on the uncompressed size (a zip bomb is refused).

use std::io::Read;
use std::path::{Path, PathBuf};

use super::readers::set_twist;
use super::{first_bytes, unwrap_angles, Trajectory};
use crate::input::InputError;

mod cdr;
#[cfg(test)]
mod cdr_writer;
mod db3;
mod mcap;
#[cfg(test)]
mod tests;
mod zipdir;

pub use self::mcap::{convert_to_mcap, write_bag, McapCompression};

/// Decodes a `nav_msgs/msg/Odometry` as a bag stores it (CDR with its encapsulation header): the
/// header stamp [ns], the pose [x, y, yaw] and the twist [v, ω].
pub fn decode_odometry_cdr(buf: &[u8]) -> Result<(i64, [f64; 3], [f64; 2]), String> {
    let o = cdr::decode_odometry(buf)?;
    Ok((o.stamp_ns, [o.x, o.y, o.yaw], [o.v, o.omega]))
}

/// Decodes a `geometry_msgs/msg/Twist` as a bag stores it: [v, ω].
pub fn decode_twist_cdr(buf: &[u8]) -> Result<[f64; 2], String> {
    cdr::decode_twist(buf)
}

/// The ROS 2 type of the odometry messages read.
const ODOMETRY: &str = "nav_msgs/msg/Odometry";
/// The ROS 2 type of the command messages read.
const TWIST: &str = "geometry_msgs/msg/Twist";
/// The ROS 2 type of stamped command messages (ROS 2 Jazzy's TurtleBot3), read as their twist.
const TWIST_STAMPED: &str = "geometry_msgs/msg/TwistStamped";
/// The first bytes of a zip file.
const ZIP_MAGIC: &[u8; 4] = b"PK\x03\x04";
/// The first bytes of an MCAP file.
pub(crate) const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Most entries a zip may hold.
const MAX_ZIP_ENTRIES: usize = 10_000;
/// Most bytes the chosen bag may uncompress to.
const MAX_UNCOMPRESSED: u64 = 4 << 30;
/// Largest ratio of uncompressed to compressed size accepted for a storage entry (the bags here
/// compress at most 30×).
const MAX_RATIO: u64 = 200;

fn file_err(path: &str, msg: impl Into<String>) -> InputError {
    InputError::File {
        path: path.to_string(),
        msg: msg.into(),
    }
}

/// Reads the bag at `path`; `member` picks one bag inside a zip holding several.
pub(super) fn read(path: &Path, member: Option<&str>) -> Result<Trajectory, InputError> {
    let p = path.display().to_string();
    let (msgs, name) = read_bag(path, member)?;
    let mut tr = assemble(&p, msgs)?;
    if let Some(name) = name {
        tr.source = format!("{p}#{name}");
    }
    Ok(tr)
}

/// The odometry and command messages of the bag at `path`, whatever its storage and packing,
/// and the chosen member's name for a zip.
fn read_bag(path: &Path, member: Option<&str>) -> Result<(Messages, Option<String>), InputError> {
    let p = path.display().to_string();
    if path.is_dir() {
        let files = storage_files(path)?;
        if !path.join("metadata.yaml").exists() {
            return Err(file_err(&p, "not a rosbag2 folder: no metadata.yaml"));
        }
        return Ok((read_files(&p, &files)?, None));
    }
    crate::input::check_recording(path)?;
    if first_bytes(path, &p)?.starts_with(ZIP_MAGIC) {
        let dir = tempfile::tempdir().map_err(|source| InputError::Io {
            path: "temporary folder".into(),
            cause: source,
        })?;
        let (name, files) = extract_bag(path, member, dir.path())?;
        return Ok((read_files(&p, &files)?, Some(name)));
    }
    Ok((read_files(&p, &[path.to_path_buf()])?, None))
}

/// The bags (folders holding a `metadata.yaml`) inside the zip at `path`, by folder name; empty
/// for anything that is not a zip.
pub fn zip_members(path: &Path) -> Result<Vec<String>, InputError> {
    let p = path.display().to_string();
    if path.is_dir() {
        return Ok(Vec::new());
    }
    crate::input::check_recording(path)?;
    if !first_bytes(path, &p)?.starts_with(ZIP_MAGIC) {
        return Ok(Vec::new());
    }
    let mut zip = open_zip(path)?;
    Ok(member_names(&bags_in(&p, &mut zip)?))
}

/// Most bytes the kept messages of a bag may take, over all its files (payload plus
/// [`PER_MESSAGE`] each).
const MAX_KEPT: u64 = 4 << 30;
/// Bookkeeping charged per kept message [bytes].
pub(super) const PER_MESSAGE: u64 = 64;
/// Most odometry and command messages a bag may hold, over all its files (a day at 1 kHz is
/// 86.4 million).
const MAX_MESSAGES: usize = 100_000_000;

impl Messages {
    /// Messages held and the bytes charged for them (payload plus [`PER_MESSAGE`] each).
    fn size(&self) -> (usize, u64) {
        let bytes = self
            .odom
            .iter()
            .chain(&self.cmd)
            .map(|m| m.data.len() as u64 + PER_MESSAGE)
            .sum();
        (self.odom.len() + self.cmd.len(), bytes)
    }
}

/// Storage of one file, by its first bytes.
fn is_mcap(p: &str, file: &Path) -> Result<bool, InputError> {
    Ok(first_bytes(file, &format!("{p}: {}", file.display()))?.starts_with(MCAP_MAGIC))
}

/// The bounds a bag is read within, by each of its files and by all of them.
#[derive(Clone, Copy)]
pub(super) struct Bounds {
    /// Most odometry and command messages kept.
    pub(super) messages: usize,
    /// Most bytes charged for them (payload plus [`PER_MESSAGE`] each).
    pub(super) kept: u64,
    /// The time a `.db3`'s statements may take, by the file's size.
    pub(super) budget_of: fn(u64) -> std::time::Duration,
}

impl Bounds {
    /// The bounds every bag is read within.
    pub(super) const DEFAULT: Bounds = Bounds {
        messages: MAX_MESSAGES,
        kept: MAX_KEPT,
        budget_of: db3::read_budget,
    };
}

/// Reads the storage files of one bag (all `.db3`, or all `.mcap`).
fn read_files(p: &str, files: &[PathBuf]) -> Result<Messages, InputError> {
    read_files_within(p, files, &Bounds::DEFAULT)
}

/// [`read_files`] within the bounds `b`.
fn read_files_within(p: &str, files: &[PathBuf], b: &Bounds) -> Result<Messages, InputError> {
    let (max_messages, max_kept) = (b.messages, b.kept);
    let mut all = Messages::default();
    let (mut count, mut kept) = (0usize, 0u64);
    for f in files {
        let m = if is_mcap(p, f)? {
            self::mcap::read(p, f, b)?
        } else {
            db3::read(p, f, b)?
        };
        // the limits hold for the bag, not only for each of its files
        let (n, bytes) = m.size();
        count += n;
        kept += bytes;
        all.odom.extend(m.odom);
        all.cmd.extend(m.cmd);
        if count > max_messages || kept > max_kept {
            return Err(file_err(
                p,
                format!(
                    "more than {max_messages} odometry and command messages, or more than \
                     {max_kept} bytes of them, over its {} files: refused",
                    files.len()
                ),
            ));
        }
    }
    Ok(all)
}

fn storage_files(dir: &Path) -> Result<Vec<PathBuf>, InputError> {
    let p = dir.display().to_string();
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| InputError::Io {
            path: p.clone(),
            cause: source,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|f| f.extension().is_some_and(|x| x == "db3" || x == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(file_err(&p, "no .db3 or .mcap file in the bag folder"));
    }
    let kinds = |ext: &str| {
        files
            .iter()
            .filter(|f| f.extension().is_some_and(|x| x == ext))
            .count()
    };
    if kinds("db3") > 0 && kinds("mcap") > 0 {
        return Err(file_err(
            &p,
            "the bag folder holds both .db3 and .mcap files: one bag has one storage",
        ));
    }
    Ok(files)
}

fn base_name(f: &str) -> &str {
    f.rsplit('/').next().unwrap_or(f)
}

fn open_zip(zip_path: &Path) -> Result<zip::ZipArchive<std::fs::File>, InputError> {
    let p = zip_path.display().to_string();
    let file = std::fs::File::open(zip_path).map_err(|source| InputError::Io {
        path: p.clone(),
        cause: source,
    })?;
    let zip = zip::ZipArchive::new(file).map_err(|e| file_err(&p, format!("corrupt zip: {e}")))?;
    if zip.len() > MAX_ZIP_ENTRIES {
        return Err(file_err(
            &p,
            format!("zip has {} entries (limit {MAX_ZIP_ENTRIES})", zip.len()),
        ));
    }
    // two entries of one name: which one is meant is ambiguous, and the archive's index keeps
    // one of them silently (its length counts distinct names)
    if let Some(name) = zipdir::duplicate_entry(zip_path, zip.len()) {
        return Err(file_err(
            &p,
            format!(
                "zip has two entries named {name:?}: refused (which one is meant is ambiguous)"
            ),
        ));
    }
    Ok(zip)
}

/// The bags in a zip: folders holding a metadata.yaml.
fn bags_in(p: &str, zip: &mut zip::ZipArchive<std::fs::File>) -> Result<Vec<String>, InputError> {
    let mut bags: Vec<String> = Vec::new();
    for i in 0..zip.len() {
        let e = zip
            .by_index_raw(i)
            .map_err(|e| file_err(p, format!("corrupt zip entry {i}: {e}")))?;
        let name = e.name().to_string();
        if name == "metadata.yaml" {
            bags.push(String::new());
        } else if let Some(folder) = name.strip_suffix("/metadata.yaml") {
            bags.push(folder.to_string());
        }
    }
    Ok(bags)
}

/// The names a user picks the bags of a zip by: each folder's own name, or its whole path in the
/// zip where two folders share a name (`a/run`, `b/run`).
fn member_names(bags: &[String]) -> Vec<String> {
    bags.iter()
        .map(|b| {
            let base = base_name(b);
            if bags.iter().filter(|o| base_name(o) == base).count() > 1 {
                b.clone()
            } else {
                base.to_string()
            }
        })
        .collect()
}

/// Writes the storage files of one bag in the zip to `dir`; returns the bag's name and the files.
fn extract_bag(
    zip_path: &Path,
    member: Option<&str>,
    dir: &Path,
) -> Result<(String, Vec<PathBuf>), InputError> {
    let p = zip_path.display().to_string();
    crate::input::check_recording(zip_path)?;
    let mut zip = open_zip(zip_path)?;
    let bags = bags_in(&p, &mut zip)?;
    let names = member_names(&bags);
    let chosen = choose_bag(&p, &bags, &names, member)?;
    let out = write_storage_files(&p, &mut zip, &chosen, dir, MAX_UNCOMPRESSED)?;
    let base = |f: &str| base_name(f).to_string();
    if out.is_empty() {
        return Err(file_err(
            &p,
            format!("bag `{}` has no .db3 or .mcap file", base(&chosen)),
        ));
    }
    let pos = bags.iter().position(|b| *b == chosen).unwrap_or(0);
    Ok((
        names.get(pos).cloned().unwrap_or_else(|| base(&chosen)),
        out,
    ))
}

/// The folder in the zip of the bag `member` picks among `bags` (named `names` to the user):
/// the whole folder path, else a name that picks exactly one bag; without `member`, the only bag.
fn choose_bag(
    p: &str,
    bags: &[String],
    names: &[String],
    member: Option<&str>,
) -> Result<String, InputError> {
    let list = names.join(", ");
    match member {
        Some(m) => {
            if let Some(i) = bags.iter().position(|b| b == m) {
                return Ok(bags[i].clone());
            }
            let hits: Vec<&String> = bags.iter().filter(|b| base_name(b) == m).collect();
            match hits.as_slice() {
                [one] => Ok((*one).clone()),
                [] => Err(file_err(
                    p,
                    format!("no bag `{m}` in the zip (bags: {list})"),
                )),
                _ => Err(file_err(
                    p,
                    format!(
                        "`{m}` names {} bags in the zip: give the folder path (bags: {list})",
                        hits.len()
                    ),
                )),
            }
        }
        None if bags.len() == 1 => Ok(bags[0].clone()),
        None if bags.is_empty() => Err(file_err(
            p,
            "zip holds no rosbag2 folder (no metadata.yaml)",
        )),
        None => Err(file_err(
            p,
            format!(
                "zip holds {} bags ({list}); choose one with --member NAME, or --member all",
                bags.len(),
            ),
        )),
    }
}

/// Writes the `.db3` and `.mcap` files directly in the zip's folder `chosen` to `dir`, under
/// names of our own, within the ratio limit and `max_total` bytes in all; returns the files
/// written.
fn write_storage_files(
    p: &str,
    zip: &mut zip::ZipArchive<std::fs::File>,
    chosen: &str,
    dir: &Path,
    max_total: u64,
) -> Result<Vec<PathBuf>, InputError> {
    let prefix = if chosen.is_empty() {
        String::new()
    } else {
        format!("{chosen}/")
    };
    let mut total = 0u64;
    let mut out = Vec::new();
    for i in 0..zip.len() {
        let mut e = zip
            .by_index(i)
            .map_err(|e| file_err(p, format!("corrupt zip entry {i}: {e}")))?;
        let name = e.name().to_string();
        let Some(rest) = name.strip_prefix(&prefix) else {
            continue;
        };
        let ext = if rest.ends_with(".db3") {
            "db3"
        } else if rest.ends_with(".mcap") {
            "mcap"
        } else {
            continue;
        };
        if rest.contains('/') || e.is_dir() {
            continue;
        }
        let size = e.size();
        if e.compressed_size() > 0 && size / e.compressed_size().max(1) > MAX_RATIO {
            return Err(file_err(
                p,
                format!(
                    "entry `{name}` expands {}× (limit {MAX_RATIO}×): refused",
                    size / e.compressed_size()
                ),
            ));
        }
        total += size;
        if total > max_total {
            return Err(file_err(
                p,
                format!("bag uncompresses to more than {max_total} bytes: refused"),
            ));
        }
        // our own file name: nothing in the entry name can leave `dir`
        let target = dir.join(format!("part{}.{ext}", out.len()));
        let mut f = std::fs::File::create(&target).map_err(|source| InputError::Io {
            path: target.display().to_string(),
            cause: source,
        })?;
        let copied = std::io::copy(&mut (&mut e).take(size + 1), &mut f)
            .map_err(|err| file_err(p, format!("entry `{name}`: {err}")))?;
        if copied != size {
            return Err(file_err(
                p,
                format!("entry `{name}`: size {copied} differs from the declared {size}"),
            ));
        }
        out.push(target);
    }
    Ok(out)
}

/// One stored message: its record number (the `.db3` row id, or the MCAP message's position in
/// its file), the time the recorder received it [ns], and its CDR bytes.
struct Msg {
    record: u64,
    recv: i64,
    data: Vec<u8>,
}

/// The messages of the chosen odometry and command topics, each ordered by receive time.
#[derive(Default)]
struct Messages {
    odom: Vec<Msg>,
    cmd: Vec<Msg>,
}

/// The topic of type `ty` to read among `(name, type)`: the one named `pref`, else the first by
/// name. The same rule for both storages.
fn pick_topic(topics: &[(&str, &str)], ty: &str, pref: &str) -> Option<usize> {
    (0..topics.len())
        .filter(|&i| topics[i].1 == ty)
        .min_by_key(|&i| (topics[i].0 != pref, topics[i].0))
}

/// The trajectory of a bag's messages, whatever their storage: time from the odometry header
/// stamps, commands by the last one received at or before each odometry sample.
fn assemble(p: &str, msgs: Messages) -> Result<Trajectory, InputError> {
    let Messages { odom, cmd } = msgs;
    if odom.is_empty() {
        return Err(file_err(p, "no nav_msgs/msg/Odometry messages"));
    }
    let mut tr = Trajectory {
        source: p.to_string(),
        ..Trajectory::default()
    };
    let mut tw = Vec::with_capacity(odom.len());
    let mut stamps = Vec::with_capacity(odom.len());
    let mut recv = Vec::with_capacity(odom.len());
    for m in &odom {
        let o = cdr::decode_odometry(&m.data).map_err(|msg| InputError::Record {
            path: p.to_string(),
            record: m.record,
            msg,
        })?;
        stamps.push(o.stamp_ns);
        recv.push(m.recv);
        tr.x.push(o.x);
        tr.y.push(o.y);
        tr.yaw.push(o.yaw);
        tw.push([o.v, o.omega]);
    }
    let t0 = stamps[0];
    tr.t = stamps.iter().map(|s| (s - t0) as f64 * 1e-9).collect();
    unwrap_angles(&mut tr.yaw);
    set_twist(&mut tr, tw);
    if !cmd.is_empty() {
        let mut decoded = Vec::with_capacity(cmd.len());
        for m in &cmd {
            let c = cdr::decode_twist(&m.data).map_err(|msg| InputError::Record {
                path: p.to_string(),
                record: m.record,
                msg,
            })?;
            decoded.push((m.recv, c));
        }
        decoded.sort_by_key(|(r, _)| *r);
        // last command received at or before each odometry sample (bag receive clock)
        let mut j = 0;
        let mut out = Vec::with_capacity(recv.len());
        for &r in &recv {
            while j < decoded.len() && decoded[j].0 <= r {
                j += 1;
            }
            out.push(if j == 0 {
                [f64::NAN; 2]
            } else {
                decoded[j - 1].1
            });
        }
        tr.cmd = Some(out);
    }
    Ok(tr)
}
