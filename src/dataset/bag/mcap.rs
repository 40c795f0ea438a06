//! The MCAP storage of rosbag2 (`.mcap`, the default since ROS 2 Iron), read and written with the
//! `mcap` crate, maintained by the format's authors.
//!
//! Reading streams the file through the crate's reader (its own buffers scale with the largest
//! chunk, not the file) and checks what the format lets one check: every chunk's CRC before its
//! messages are used, the data and summary section CRCs, the magic at both ends and nothing after
//! it, and a bound on each record. The messages of odometry and command channels are kept until
//! the topics are chosen, bounded in bytes (payload plus bookkeeping) and in number, so a small
//! file that decompresses to a flood of (even empty) messages is refused, not held. Odometry and
//! command channels must carry CDR under a ROS 2 schema (`ros2msg` or `ros2idl`); anything else
//! is refused, naming the channel. Several channels of one topic and type are read as one.

use std::collections::BTreeMap;
use std::io::{BufReader, Cursor};
use std::path::Path;

use mcap::sans_io::LinearReaderOptions;

use super::{file_err, pick_topic, Messages, Msg, ODOMETRY, TWIST, TWIST_STAMPED};
use crate::input::InputError;

/// Largest record, or decompressed chunk, accepted: 256 MiB (rosbag2 writes 4 MiB chunks).
pub(super) const MAX_RECORD: usize = 256 << 20;
use super::{Bounds, PER_MESSAGE};

/// The message definition of `nav_msgs/msg/Odometry` in rosbag2's `ros2msg` form (the type and
/// its dependencies), as stored in a converted bag's schema record.
const ODOMETRY_DEFINITION: &str = "\
std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/PoseWithCovariance
geometry_msgs/Pose pose
float64[36] covariance
================================================================================
MSG: geometry_msgs/Pose
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
================================================================================
MSG: geometry_msgs/TwistWithCovariance
geometry_msgs/Twist twist
float64[36] covariance
================================================================================
MSG: geometry_msgs/Twist
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// The message definition of `geometry_msgs/msg/Twist` in `ros2msg` form.
const TWIST_DEFINITION: &str = "\
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// The message definition of `geometry_msgs/msg/TwistStamped` in `ros2msg` form.
const TWIST_STAMPED_DEFINITION: &str = "\
std_msgs/Header header
geometry_msgs/Twist twist
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Twist
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

/// The `/odom` and `/cmd_vel` messages of one `.mcap` file of the bag `p`, within the bounds `b`.
pub(super) fn read(p: &str, file: &Path, b: &Bounds) -> Result<Messages, InputError> {
    let name = file
        .file_name()
        .map_or(String::new(), |n| n.to_string_lossy().to_string());
    // a bare .mcap is the bag itself: name its file only inside a folder or zip
    let prefix = if Path::new(p) == file {
        "mcap".to_string()
    } else {
        format!("{name}: mcap")
    };
    let err = |msg: String| file_err(p, format!("{prefix}: {msg}"));
    crate::io::check_input(file, crate::io::MAX_RECORDING)
        .map_err(|e| file_err(p, format!("{}: {e}", file.display())))?;
    let f = std::fs::File::open(file).map_err(|source| InputError::Io {
        path: format!("{p}: {name}"),
        cause: source,
    })?;
    declared_chunk_sizes(file).map_err(err)?;
    let options = LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        .with_check_finishes_after_end_magic(true)
        .with_record_length_limit(MAX_RECORD);
    let reader = mcap::io::MessageReader::new_with_options(BufReader::new(f), options);
    let topics = collect_topics(reader, b, &err)?;
    chosen_streams(p, topics)
}

/// The messages of the odometry and command channels `reader` reads, by (topic, type) (several
/// channels of one topic are one stream), within the bounds `b`; `err` names the file in an
/// error.
fn collect_topics(
    reader: mcap::io::MessageReader<BufReader<std::fs::File>>,
    b: &Bounds,
    err: &dyn Fn(String) -> InputError,
) -> Result<BTreeMap<(String, String), Vec<Msg>>, InputError> {
    let mut topics: BTreeMap<(String, String), Vec<Msg>> = BTreeMap::new();
    let (mut kept, mut count) = (0u64, 0usize);
    for (k, m) in reader.enumerate() {
        let m = m.map_err(|e| err(describe(&e)))?;
        let record = k as u64 + 1;
        let ch = &m.channel;
        let Some(schema) = ch.schema.as_ref() else {
            continue;
        };
        if schema.name != ODOMETRY && schema.name != TWIST && schema.name != TWIST_STAMPED {
            continue;
        }
        if !matches!(schema.encoding.as_str(), "ros2msg" | "ros2idl") {
            return Err(err(format!(
                "channel `{}` ({}): schema encoding `{}`, expected ros2msg or ros2idl (a ROS 2 bag)",
                ch.topic, schema.name, schema.encoding
            )));
        }
        if ch.message_encoding != "cdr" {
            return Err(err(format!(
                "channel `{}` ({}): message encoding `{}`, expected cdr",
                ch.topic, schema.name, ch.message_encoding
            )));
        }
        let recv = i64::try_from(m.log_time).map_err(|_| {
            err(format!(
                "message {record}: log time {} ns is out of range",
                m.log_time
            ))
        })?;
        kept += m.data.len() as u64 + PER_MESSAGE;
        count += 1;
        if kept > b.kept || count > b.messages {
            return Err(err(format!(
                "more than {} odometry and command messages, or more than {} bytes of them: \
                 refused",
                b.messages, b.kept
            )));
        }
        topics
            .entry((ch.topic.clone(), schema.name.clone()))
            .or_default()
            .push(Msg {
                record,
                recv,
                data: m.data.into_owned(),
            });
    }
    Ok(topics)
}

/// The odometry and command streams chosen among `topics` (of the bag `p`), each in the order
/// the sqlite storage reads in, a stamped command reduced to its twist.
fn chosen_streams(
    p: &str,
    mut topics: BTreeMap<(String, String), Vec<Msg>>,
) -> Result<Messages, InputError> {
    let keys: Vec<(String, String)> = topics.keys().cloned().collect();
    let names: Vec<(&str, &str)> = keys.iter().map(|(t, s)| (t.as_str(), s.as_str())).collect();
    let odom = pick_topic(&names, ODOMETRY, "/odom").map(|i| keys[i].clone());
    let cmd = pick_topic(&names, TWIST, "/cmd_vel")
        .or_else(|| pick_topic(&names, TWIST_STAMPED, "/cmd_vel"))
        .map(|i| keys[i].clone());
    let stamped = cmd.as_ref().is_some_and(|k| k.1 == TWIST_STAMPED);
    let mut take = |key: Option<(String, String)>| {
        let mut v = key.and_then(|k| topics.remove(&k)).unwrap_or_default();
        // the order the sqlite storage reads in: receive time, then record
        v.sort_by_key(|m| (m.recv, m.record));
        v
    };
    let mut cmd = take(cmd);
    if stamped {
        for m in &mut cmd {
            m.data = super::cdr::twist_of_stamped(&m.data).map_err(|msg| InputError::Record {
                path: p.to_string(),
                record: m.record,
                msg,
            })?;
        }
    }
    Ok(Messages {
        odom: take(odom),
        cmd,
    })
}

/// The MCAP chunk record's opcode.
const OP_CHUNK: u8 = 0x06;
/// The data end record's opcode (no chunk after it).
const OP_DATA_END: u8 = 0x0F;

/// Walks the file's top-level records (opcode, length; a seek over each body) and refuses a
/// chunk whose declared uncompressed size exceeds [`MAX_RECORD`], before anything is
/// decompressed: the reader would otherwise inflate it up to the limit and fail late. A file
/// that is not well-formed MCAP ends the walk quietly; the reader then names what is wrong.
/// At most one record per 9 bytes of the file is visited.
pub(super) fn declared_chunk_sizes(file: &Path) -> Result<(), String> {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(file) else {
        return Ok(());
    };
    let len = f.metadata().map_or(0, |m| m.len());
    let mut magic = [0u8; 8];
    if f.read_exact(&mut magic).is_err() || magic[..] != mcap::MAGIC[..] {
        return Ok(());
    }
    let mut at = 8u64;
    while at.saturating_add(9) <= len {
        let mut head = [0u8; 9];
        if f.read_exact(&mut head).is_err() {
            return Ok(());
        }
        let op = head[0];
        let body = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        if op == OP_DATA_END {
            return Ok(());
        }
        if op == OP_CHUNK && body >= 24 {
            let mut times_and_size = [0u8; 24];
            if f.read_exact(&mut times_and_size).is_err() {
                return Ok(());
            }
            let size = u64::from_le_bytes(times_and_size[16..24].try_into().expect("8 bytes"));
            if size > MAX_RECORD as u64 {
                return Err(format!(
                    "the chunk at byte {at} declares {} MiB uncompressed (limit {} MiB): refused before decompressing",
                    size >> 20,
                    MAX_RECORD >> 20
                ));
            }
        }
        // on to the next record (one past the end ends the walk)
        let Some(next) = at.checked_add(9).and_then(|a| a.checked_add(body)) else {
            return Ok(());
        };
        at = next;
        if f.seek(SeekFrom::Start(at)).is_err() {
            return Ok(());
        }
    }
    Ok(())
}

/// A reader error in words a user can act on.
pub(super) fn describe(e: &mcap::McapError) -> String {
    use mcap::McapError as E;
    match e {
        E::BadMagic => "not an MCAP file, or its end is missing (bad magic)".into(),
        E::UnexpectedEof | E::UnexpectedEoc => "truncated file (it ends inside a record)".into(),
        E::BadChunkCrc { saved, calculated } => format!(
            "corrupt chunk: CRC {calculated:#010x} does not match the stored {saved:#010x}"
        ),
        E::BadDataCrc { saved, calculated } => format!(
            "corrupt data section: CRC {calculated:#010x} does not match the stored {saved:#010x}"
        ),
        E::BadSummaryCrc { saved, calculated } => format!(
            "corrupt summary section: CRC {calculated:#010x} does not match the stored {saved:#010x}"
        ),
        other => other.to_string(),
    }
}

/// Chunk compression of a converted bag.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum McapCompression {
    /// Zstandard (rosbag2's choice when compressing MCAP).
    Zstd,
    /// LZ4 frames.
    Lz4,
    /// Chunks stored uncompressed.
    None,
}

/// Writes the odometry and command topics of the bag at `input` (any storage; `member` picks a
/// bag in a zip) to the MCAP file `output`, CDR bytes unchanged, with ROS 2 schemas, in chunks
/// of `chunk_size` bytes (`None`: no chunks, messages in the data section). Returns the number of
/// messages written. The output is written whole through a temporary file and a rename.
pub fn convert_to_mcap(
    input: &Path,
    member: Option<&str>,
    output: &Path,
    compression: McapCompression,
    chunk_size: Option<u64>,
) -> Result<usize, InputError> {
    let (msgs, _) = super::read_bag(input, member)?;
    write_messages(
        &input.display().to_string(),
        &msgs,
        output,
        compression,
        chunk_size,
        (TWIST, TWIST_DEFINITION),
    )
}

/// Writes a ROS 2 MCAP bag of `odom` (`/odom`, `nav_msgs/msg/Odometry`) and `cmd` (`/cmd_vel`,
/// `geometry_msgs/msg/Twist`, or `TwistStamped` when `cmd_stamped`): each message its log time
/// [ns since the epoch] and its CDR bytes (with the encapsulation header), zstd-compressed in
/// chunks, written to a temporary file and renamed over `output`. Returns the messages written.
pub fn write_bag(
    output: &Path,
    odom: &[(i64, Vec<u8>)],
    cmd: &[(i64, Vec<u8>)],
    cmd_stamped: bool,
) -> Result<usize, InputError> {
    let msgs = |l: &[(i64, Vec<u8>)]| -> Vec<Msg> {
        l.iter()
            .enumerate()
            .map(|(k, (t, d))| Msg {
                record: k as u64 + 1,
                recv: *t,
                data: d.clone(),
            })
            .collect()
    };
    let m = Messages {
        odom: msgs(odom),
        cmd: msgs(cmd),
    };
    let cmd_schema = if cmd_stamped {
        (TWIST_STAMPED, TWIST_STAMPED_DEFINITION)
    } else {
        (TWIST, TWIST_DEFINITION)
    };
    write_messages(
        "drive",
        &m,
        output,
        McapCompression::Zstd,
        Some(1 << 20),
        cmd_schema,
    )
}

/// The MCAP writer of [`convert_to_mcap`] and [`write_bag`]; `p` names the source in errors.
fn write_messages(
    p: &str,
    msgs: &Messages,
    output: &Path,
    compression: McapCompression,
    chunk_size: Option<u64>,
    (cmd_type, cmd_definition): (&str, &str),
) -> Result<usize, InputError> {
    let mut out = Cursor::new(Vec::new());
    let o = output.display().to_string();
    let werr = |e: mcap::McapError| file_err(&o, format!("writing MCAP: {e}"));
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .library("mpcrl")
        .compression(match compression {
            McapCompression::Zstd => Some(mcap::Compression::Zstd),
            McapCompression::Lz4 => Some(mcap::Compression::Lz4),
            McapCompression::None => None,
        })
        .use_chunks(chunk_size.is_some())
        .chunk_size(chunk_size)
        .create(&mut out)
        .map_err(werr)?;
    let mut written = 0;
    for (topic, ty, def, list) in [
        ("/odom", ODOMETRY, ODOMETRY_DEFINITION, &msgs.odom),
        ("/cmd_vel", cmd_type, cmd_definition, &msgs.cmd),
    ] {
        if list.is_empty() {
            continue;
        }
        let schema = w.add_schema(ty, "ros2msg", def.as_bytes()).map_err(werr)?;
        let channel = w
            .add_channel(schema, topic, "cdr", &BTreeMap::new())
            .map_err(werr)?;
        for (seq, m) in list.iter().enumerate() {
            let time = u64::try_from(m.recv)
                .map_err(|_| file_err(p, format!("record {}: negative time", m.record)))?;
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: seq as u32,
                    log_time: time,
                    publish_time: time,
                },
                &m.data,
            )
            .map_err(werr)?;
            written += 1;
        }
    }
    w.finish().map_err(werr)?;
    drop(w);
    crate::io::write_atomic(output, out.get_ref()).map_err(|source| InputError::Io {
        path: o.clone(),
        cause: source,
    })?;
    Ok(written)
}
