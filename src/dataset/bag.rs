//! ROS 2 bags (rosbag2, sqlite3 storage): a folder with `metadata.yaml` and `.db3` files, a
//! single `.db3`, or such a folder zipped. `nav_msgs/msg/Odometry` and `geometry_msgs/msg/Twist`
//! messages are decoded from their CDR bytes.
//!
//! A zip is never extracted as a whole: only the chosen bag's `.db3` files are written, into a
//! temporary folder, under names of our own (entry names cannot escape it), with limits on the
//! number of entries and on the uncompressed size (a zip bomb is refused).

use std::io::Read;
use std::path::{Path, PathBuf};

use rusqlite::{Connection, OpenFlags};

use super::readers::set_twist;
use super::{quaternion_yaw, unwrap_angles, Trajectory};
use crate::problem::InputError;

/// Most entries a zip may hold.
const MAX_ZIP_ENTRIES: usize = 10_000;
/// Most bytes the chosen bag may uncompress to.
const MAX_UNCOMPRESSED: u64 = 4 << 30;
/// Largest ratio of uncompressed to compressed size accepted for a `.db3` entry (the bags here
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
    if path.is_dir() {
        let dbs = db3_files(path)?;
        if !path.join("metadata.yaml").exists() {
            return Err(file_err(&p, "not a rosbag2 folder: no metadata.yaml"));
        }
        return read_db3s(&p, &dbs);
    }
    crate::problem::check_recording(path)?;
    let mut magic = [0u8; 4];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .map_err(|source| InputError::Io {
            path: p.clone(),
            source,
        })?;
    if &magic == b"PK\x03\x04" {
        let dir = tempfile::tempdir().map_err(|source| InputError::Io {
            path: "temporary folder".into(),
            source,
        })?;
        let (name, dbs) = extract_bag(path, member, dir.path())?;
        let mut tr = read_db3s(&p, &dbs)?;
        tr.source = format!("{p}#{name}");
        return Ok(tr);
    }
    read_db3s(&p, &[path.to_path_buf()])
}

fn db3_files(dir: &Path) -> Result<Vec<PathBuf>, InputError> {
    let p = dir.display().to_string();
    let mut dbs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| InputError::Io {
            path: p.clone(),
            source,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|f| f.extension().is_some_and(|x| x == "db3"))
        .collect();
    dbs.sort();
    if dbs.is_empty() {
        return Err(file_err(&p, "no .db3 file in the bag folder"));
    }
    Ok(dbs)
}

/// Writes the `.db3` files of one bag in the zip to `dir`; returns the bag's name and the files.
fn extract_bag(
    zip_path: &Path,
    member: Option<&str>,
    dir: &Path,
) -> Result<(String, Vec<PathBuf>), InputError> {
    let p = zip_path.display().to_string();
    crate::problem::check_recording(zip_path)?;
    let file = std::fs::File::open(zip_path).map_err(|source| InputError::Io {
        path: p.clone(),
        source,
    })?;
    let mut zip =
        zip::ZipArchive::new(file).map_err(|e| file_err(&p, format!("corrupt zip: {e}")))?;
    if zip.len() > MAX_ZIP_ENTRIES {
        return Err(file_err(
            &p,
            format!("zip has {} entries (limit {MAX_ZIP_ENTRIES})", zip.len()),
        ));
    }
    // bags = folders holding a metadata.yaml
    let mut bags: Vec<String> = Vec::new();
    for i in 0..zip.len() {
        let e = zip
            .by_index_raw(i)
            .map_err(|e| file_err(&p, format!("corrupt zip entry {i}: {e}")))?;
        let name = e.name().to_string();
        if let Some(folder) = name.strip_suffix("metadata.yaml") {
            bags.push(folder.trim_end_matches('/').to_string());
        }
    }
    let base = |f: &str| f.rsplit('/').next().unwrap_or(f).to_string();
    let chosen = match member {
        Some(m) => bags
            .iter()
            .find(|b| b.as_str() == m || base(b) == m)
            .cloned()
            .ok_or_else(|| {
                file_err(
                    &p,
                    format!(
                        "no bag `{m}` in the zip (bags: {})",
                        bags.iter().map(|b| base(b)).collect::<Vec<_>>().join(", ")
                    ),
                )
            })?,
        None if bags.len() == 1 => bags[0].clone(),
        None if bags.is_empty() => {
            return Err(file_err(
                &p,
                "zip holds no rosbag2 folder (no metadata.yaml)",
            ))
        }
        None => {
            return Err(file_err(
                &p,
                format!(
                    "zip holds {} bags ({}); choose one with --member",
                    bags.len(),
                    bags.iter().map(|b| base(b)).collect::<Vec<_>>().join(", ")
                ),
            ))
        }
    };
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
            .map_err(|e| file_err(&p, format!("corrupt zip entry {i}: {e}")))?;
        let name = e.name().to_string();
        let Some(rest) = name.strip_prefix(&prefix) else {
            continue;
        };
        if rest.contains('/') || !rest.ends_with(".db3") || e.is_dir() {
            continue;
        }
        let size = e.size();
        if e.compressed_size() > 0 && size / e.compressed_size().max(1) > MAX_RATIO {
            return Err(file_err(
                &p,
                format!(
                    "entry `{name}` expands {}× (limit {MAX_RATIO}×): refused",
                    size / e.compressed_size()
                ),
            ));
        }
        total += size;
        if total > MAX_UNCOMPRESSED {
            return Err(file_err(
                &p,
                format!("bag uncompresses to more than {MAX_UNCOMPRESSED} bytes: refused"),
            ));
        }
        // our own file name: nothing in the entry name can leave `dir`
        let target = dir.join(format!("part{}.db3", out.len()));
        let mut f = std::fs::File::create(&target).map_err(|source| InputError::Io {
            path: target.display().to_string(),
            source,
        })?;
        let copied = std::io::copy(&mut (&mut e).take(size + 1), &mut f)
            .map_err(|err| file_err(&p, format!("entry `{name}`: {err}")))?;
        if copied != size {
            return Err(file_err(
                &p,
                format!("entry `{name}`: size {copied} differs from the declared {size}"),
            ));
        }
        out.push(target);
    }
    if out.is_empty() {
        return Err(file_err(
            &p,
            format!("bag `{}` has no .db3 file", base(&chosen)),
        ));
    }
    Ok((base(&chosen), out))
}

struct Msg {
    id: i64,
    recv: i64,
    data: Vec<u8>,
}

fn read_db3s(p: &str, dbs: &[PathBuf]) -> Result<Trajectory, InputError> {
    let mut odom = Vec::new();
    let mut cmd = Vec::new();
    for db in dbs {
        let (o, c) = read_db3(p, db)?;
        odom.extend(o);
        cmd.extend(c);
    }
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
        let o = decode_odometry(&m.data).map_err(|msg| InputError::Record {
            path: p.to_string(),
            record: m.id as u64,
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
            let c = decode_twist(&m.data).map_err(|msg| InputError::Record {
                path: p.to_string(),
                record: m.id as u64,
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

fn read_db3(p: &str, db: &Path) -> Result<(Vec<Msg>, Vec<Msg>), InputError> {
    let sq = |e: rusqlite::Error| {
        file_err(
            p,
            format!(
                "{}: sqlite: {e}",
                db.file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().to_string())
            ),
        )
    };
    crate::io::check_input(db, crate::io::MAX_RECORDING)
        .map_err(|e| file_err(p, format!("{}: {e}", db.display())))?;
    // read-only and immutable: SQLite then takes no locks and writes no -shm/-wal files beside
    // the database (a WAL-mode bag would otherwise get them, even opened read-only), so a bag
    // on read-only media reads, and no reader changes its input folder
    let conn = Connection::open_with_flags(
        immutable_uri(db),
        OpenFlags::SQLITE_OPEN_READ_ONLY
            | OpenFlags::SQLITE_OPEN_NO_MUTEX
            | OpenFlags::SQLITE_OPEN_URI,
    )
    .map_err(sq)?;
    let mut stmt = conn
        .prepare("SELECT id, name, type FROM topics")
        .map_err(sq)?;
    let topics: Vec<(i64, String, String)> = stmt
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .map_err(sq)?
        .collect::<Result<_, _>>()
        .map_err(sq)?;
    let pick = |ty: &str, pref: &str| {
        topics
            .iter()
            .filter(|(_, _, t)| t == ty)
            .min_by_key(|(_, n, _)| (n != pref, n.clone()))
            .map(|(id, _, _)| *id)
    };
    let fetch = |topic: Option<i64>| -> Result<Vec<Msg>, InputError> {
        let Some(id) = topic else {
            return Ok(Vec::new());
        };
        let mut st = conn.prepare("SELECT id, timestamp, data FROM messages WHERE topic_id = ?1 ORDER BY timestamp, id").map_err(sq)?;
        let rows = st
            .query_map([id], |r| {
                Ok(Msg {
                    id: r.get(0)?,
                    recv: r.get(1)?,
                    data: r.get(2)?,
                })
            })
            .map_err(sq)?
            .collect::<Result<Vec<_>, _>>()
            .map_err(sq)?;
        Ok(rows)
    };
    let odom = fetch(pick("nav_msgs/msg/Odometry", "/odom"))?;
    let cmd = fetch(pick("geometry_msgs/msg/Twist", "/cmd_vel"))?;
    Ok((odom, cmd))
}

/// A little-endian CDR reader; alignment is relative to the end of the 4-byte encapsulation header.
struct Cdr<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Cdr<'a> {
    fn new(buf: &'a [u8]) -> Result<Self, String> {
        if buf.len() < 4 {
            return Err(format!(
                "message of {} bytes is too short for CDR",
                buf.len()
            ));
        }
        match buf[1] {
            0x01 | 0x03 => Ok(Cdr { buf, pos: 4 }),
            0x00 | 0x02 => Err("big-endian CDR is not supported".into()),
            k => Err(format!("unknown CDR encapsulation {k:#x}")),
        }
    }
    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8], String> {
        let rel = self.pos - 4;
        self.pos += (align - rel % align) % align;
        let end = self.pos.checked_add(n).ok_or("overflow")?;
        if end > self.buf.len() {
            return Err(format!(
                "truncated message: needs {end} bytes, has {}",
                self.buf.len()
            ));
        }
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4, 4)?.try_into().expect("4 bytes"),
        ))
    }
    fn i32(&mut self) -> Result<i32, String> {
        Ok(i32::from_le_bytes(
            self.take(4, 4)?.try_into().expect("4 bytes"),
        ))
    }
    fn f64(&mut self) -> Result<f64, String> {
        let v = f64::from_le_bytes(self.take(8, 8)?.try_into().expect("8 bytes"));
        if v.is_finite() {
            Ok(v)
        } else {
            Err("non-finite number in message".into())
        }
    }
    fn string(&mut self) -> Result<(), String> {
        let n = self.u32()? as usize;
        self.take(n, 1)?;
        Ok(())
    }
    fn skip_f64s(&mut self, n: usize) -> Result<(), String> {
        self.take(8 * n, 8)?;
        Ok(())
    }
}

struct Odometry {
    stamp_ns: i64,
    x: f64,
    y: f64,
    yaw: f64,
    v: f64,
    omega: f64,
}

fn decode_odometry(buf: &[u8]) -> Result<Odometry, String> {
    let mut c = Cdr::new(buf)?;
    let sec = c.i32()?;
    let nsec = c.u32()?;
    c.string()?; // header.frame_id
    c.string()?; // child_frame_id
    let x = c.f64()?;
    let y = c.f64()?;
    let _z = c.f64()?;
    let q = [c.f64()?, c.f64()?, c.f64()?, c.f64()?];
    c.skip_f64s(36)?; // pose covariance
    let v = c.f64()?;
    c.skip_f64s(2)?;
    c.skip_f64s(2)?; // angular x, y
    let omega = c.f64()?;
    Ok(Odometry {
        stamp_ns: sec as i64 * 1_000_000_000 + nsec as i64,
        x,
        y,
        yaw: quaternion_yaw(q[0], q[1], q[2], q[3]),
        v,
        omega,
    })
}

fn decode_twist(buf: &[u8]) -> Result<[f64; 2], String> {
    let mut c = Cdr::new(buf)?;
    let v = c.f64()?;
    c.skip_f64s(4)?;
    let w = c.f64()?;
    Ok([v, w])
}

/// The `file:` URI of `db` opened read-only and immutable, its path percent-encoded (every byte
/// but unreserved characters and `/`).
fn immutable_uri(db: &Path) -> String {
    let abs = std::path::absolute(db).unwrap_or_else(|_| db.to_path_buf());
    let mut uri = String::from("file:");
    for &b in abs.as_os_str().as_encoded_bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            uri.push(b as char);
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri.push_str("?mode=ro&immutable=1");
    uri
}
