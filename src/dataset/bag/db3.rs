//! The sqlite3 storage of rosbag2 (`.db3`).

use std::path::{Path, PathBuf};

use rusqlite::{Connection, OpenFlags};

use super::{file_err, pick_topic, Bounds, Messages, Msg, ODOMETRY, TWIST};
use crate::input::InputError;

/// The `/odom` and `/cmd_vel` messages of one `.db3` file of the bag `p`, within the bounds `b`
/// (its statements stopped past their time budget).
pub(super) fn read(p: &str, db: &Path, b: &Bounds) -> Result<Messages, InputError> {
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
    let size = std::fs::metadata(db).map_or(0, |m| m.len());
    let (_private, conn) = open(p, db, &sq)?;
    // every statement ends within its budget (a view or a trigger cannot make it run forever)
    let budget = (b.budget_of)(size);
    let t0 = std::time::Instant::now();
    conn.progress_handler(10_000, Some(move || t0.elapsed() > budget))
        .map_err(sq)?;
    let sq = |e: rusqlite::Error| {
        if t0.elapsed() > budget {
            file_err(
                p,
                format!(
                    "{}: sqlite: reading took over {} s and was stopped (a {} byte file reads \
                     well within that)",
                    db.display(),
                    budget.as_secs(),
                    size
                ),
            )
        } else {
            sq(e)
        }
    };
    check_schema(&conn).map_err(|m| file_err(p, format!("{}: {m}", db.display())))?;
    let mut stmt = conn
        .prepare("SELECT id, name, type FROM topics")
        .map_err(sq)?;
    let topics: Vec<(i64, String, String)> = stmt
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .map_err(sq)?
        .collect::<Result<_, _>>()
        .map_err(sq)?;
    let names: Vec<(&str, &str)> = topics
        .iter()
        .map(|(_, n, t)| (n.as_str(), t.as_str()))
        .collect();
    let pick = |ty: &str, pref: &str| pick_topic(&names, ty, pref).map(|i| topics[i].0);
    Ok(Messages {
        odom: fetch(&conn, pick(ODOMETRY, "/odom"), (p, b), &sq)?,
        cmd: fetch(&conn, pick(TWIST, "/cmd_vel"), (p, b), &sq)?,
    })
}

/// The messages of `topic` (none when absent) in the order of their timestamps, then ids,
/// after checking that their number and size are within the bounds `b` of the bag `p`; `sq`
/// names the file in an SQLite error.
fn fetch(
    conn: &Connection,
    topic: Option<i64>,
    (p, b): (&str, &Bounds),
    sq: &dyn Fn(rusqlite::Error) -> InputError,
) -> Result<Vec<Msg>, InputError> {
    let Some(id) = topic else {
        return Ok(Vec::new());
    };
    // counted first: the rows are kept, so their number and size are bounded before reading
    let (n, bytes): (i64, i64) = conn
        .query_row(
            "SELECT COUNT(*), COALESCE(SUM(LENGTH(data)), 0) FROM messages WHERE topic_id = ?1",
            [id],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .map_err(sq)?;
    if n as u64 > b.messages as u64 || bytes as u64 + n as u64 * super::PER_MESSAGE > b.kept {
        return Err(file_err(
            p,
            format!(
                "{n} messages of {bytes} bytes on one topic: more than {} messages or {} bytes, refused",
                b.messages, b.kept
            ),
        ));
    }
    let mut st = conn
        .prepare(
            "SELECT id, timestamp, data FROM messages WHERE topic_id = ?1 ORDER BY timestamp, id",
        )
        .map_err(sq)?;
    let rows = st
        .query_map([id], |r| {
            Ok(Msg {
                record: r.get::<_, i64>(0)? as u64,
                recv: r.get(1)?,
                data: r.get(2)?,
            })
        })
        .map_err(sq)?
        .collect::<Result<Vec<_>, _>>()
        .map_err(sq)?;
    Ok(rows)
}

/// Opens `db`: read-only and immutable in place, or, when a log a killed recorder left beside it
/// holds messages the file does not ([`pending_log`]), read-write on a private copy where SQLite
/// applies the log (never ignored, never applied to the input). The copy's folder is returned
/// with the connection, to live as long as it.
fn open(
    p: &str,
    db: &Path,
    sq: &dyn Fn(rusqlite::Error) -> InputError,
) -> Result<(Option<tempfile::TempDir>, Connection), InputError> {
    // a log a killed recorder left beside the database holds messages the file does not: it
    // is applied on a private copy, never ignored and never applied to the input
    Ok(match pending_log(p, db)? {
        None => {
            // read-only and immutable: SQLite then takes no locks and writes no -shm/-wal files
            // beside the database, so a bag on read-only media reads, and no reader changes its
            // input folder
            let conn = Connection::open_with_flags(
                immutable_uri(db),
                OpenFlags::SQLITE_OPEN_READ_ONLY
                    | OpenFlags::SQLITE_OPEN_NO_MUTEX
                    | OpenFlags::SQLITE_OPEN_URI,
            )
            .map_err(sq)?;
            (None, conn)
        }
        Some(log) => {
            let (dir, copy) = private_copy(p, db, &log)?;
            let conn = Connection::open_with_flags(
                &copy,
                OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
            )
            .map_err(sq)?;
            (Some(dir), conn)
        }
    })
}

/// The most time the statements of one `.db3` may take: a minute, and 30 s more per GiB.
pub(super) fn read_budget(size: u64) -> std::time::Duration {
    std::time::Duration::from_secs(60 + 30 * (size >> 30))
}

/// The columns of the rosbag2 schema the reader uses, per table.
const SCHEMA: [(&str, &[&str]); 2] = [
    ("topics", &["id", "name", "type"]),
    ("messages", &["id", "topic_id", "timestamp", "data"]),
];

/// Refuses a database whose `topics` or `messages` is not a plain table of the rosbag2 schema
/// (a view, a virtual table, a generated or missing column): only plain tables are read in
/// time bounded by the file's size.
pub(super) fn check_schema(conn: &Connection) -> Result<(), String> {
    use rusqlite::OptionalExtension;
    for (table, columns) in SCHEMA {
        let row: Option<(String, Option<String>)> = conn
            .query_row(
                "SELECT type, sql FROM sqlite_master WHERE name = ?1 COLLATE NOCASE",
                [table],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .map_err(|e| format!("sqlite: {e}"))?;
        let sql = match row {
            None => return Err(format!("no `{table}` table: not a rosbag2 sqlite3 bag")),
            Some((kind, _)) if kind != "table" => {
                return Err(format!(
                    "`{table}` is a {}, not a plain table of the rosbag2 schema",
                    crate::escape::terminal(&kind)
                ))
            }
            Some((_, sql)) => sql.unwrap_or_default(),
        };
        if sql
            .trim_start()
            .to_ascii_uppercase()
            .starts_with("CREATE VIRTUAL")
        {
            return Err(format!(
                "`{table}` is a virtual table, not a plain table of the rosbag2 schema"
            ));
        }
        // (name, hidden): hidden is 2 or 3 for a generated column
        let mut st = conn
            .prepare(&format!("PRAGMA table_xinfo({table})"))
            .map_err(|e| format!("sqlite: {e}"))?;
        let cols: Vec<(String, i64)> = st
            .query_map([], |r| Ok((r.get(1)?, r.get(6)?)))
            .map_err(|e| format!("sqlite: {e}"))?
            .collect::<Result<_, _>>()
            .map_err(|e| format!("sqlite: {e}"))?;
        for c in columns {
            match cols.iter().find(|(n, _)| n.eq_ignore_ascii_case(c)) {
                None => {
                    return Err(format!(
                        "`{table}` has no column `{c}`: not the rosbag2 schema"
                    ))
                }
                Some((_, hidden)) if *hidden != 0 => {
                    return Err(format!(
                    "`{table}.{c}` is a generated column, not a stored one of the rosbag2 schema"
                ))
                }
                Some(_) => {}
            }
        }
    }
    Ok(())
}

/// The log beside `db` that holds what its file does not yet: a `-wal` with frames (a WAL-mode
/// bag whose recorder was killed before a checkpoint) or a hot `-journal`. Anything but a
/// regular file there is refused.
pub(super) fn pending_log(p: &str, db: &Path) -> Result<Option<PathBuf>, InputError> {
    for suffix in ["-wal", "-journal"] {
        let mut name = db.as_os_str().to_os_string();
        name.push(suffix);
        let log = PathBuf::from(name);
        let Ok(m) = std::fs::metadata(&log) else {
            continue;
        };
        if !m.is_file() {
            return Err(file_err(
                p,
                format!("{}: not a regular file", log.display()),
            ));
        }
        // a -wal of its 32-byte header alone holds no frame
        if m.len() > if suffix == "-wal" { 32 } else { 0 } {
            return Ok(Some(log));
        }
    }
    Ok(None)
}

/// Copies `db` and its `log` into a private folder (removed when the handle is dropped), where
/// SQLite applies the log on opening; the copy's path.
fn private_copy(
    p: &str,
    db: &Path,
    log: &Path,
) -> Result<(tempfile::TempDir, PathBuf), InputError> {
    let err = |what: &Path, e: std::io::Error| file_err(p, format!("{}: {e}", what.display()));
    crate::io::check_input(log, crate::io::MAX_RECORDING).map_err(|e| err(log, e))?;
    let dir = tempfile::tempdir().map_err(|e| err(Path::new("a private copy"), e))?;
    let copy = dir.path().join("bag.db3");
    std::fs::copy(db, &copy).map_err(|e| err(db, e))?;
    let suffix = if log.to_string_lossy().ends_with("-wal") {
        "-wal"
    } else {
        "-journal"
    };
    std::fs::copy(log, dir.path().join(format!("bag.db3{suffix}"))).map_err(|e| err(log, e))?;
    Ok((dir, copy))
}

/// The `file:` URI of `db` opened read-only and immutable, its path percent-encoded (every byte
/// but unreserved characters and `/`).
pub(super) fn immutable_uri(db: &Path) -> String {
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
