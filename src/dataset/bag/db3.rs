//! The sqlite3 storage of rosbag2 (`.db3`).

use std::path::Path;

use rusqlite::{Connection, OpenFlags};

use super::{file_err, pick_topic, Messages, Msg, ODOMETRY, TWIST};
use crate::input::InputError;

/// The `/odom` and `/cmd_vel` messages of one `.db3` file of the bag `p`.
pub(super) fn read(p: &str, db: &Path) -> Result<Messages, InputError> {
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
    let names: Vec<(&str, &str)> = topics
        .iter()
        .map(|(_, n, t)| (n.as_str(), t.as_str()))
        .collect();
    let pick = |ty: &str, pref: &str| pick_topic(&names, ty, pref).map(|i| topics[i].0);
    let fetch = |topic: Option<i64>| -> Result<Vec<Msg>, InputError> {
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
        if n as u64 > super::MAX_MESSAGES as u64
            || bytes as u64 + n as u64 * super::PER_MESSAGE > super::MAX_KEPT
        {
            return Err(file_err(
                p,
                format!(
                    "{n} messages of {bytes} bytes on one topic: more than {} messages or {} bytes, refused",
                    super::MAX_MESSAGES,
                    super::MAX_KEPT
                ),
            ));
        }
        let mut st = conn.prepare("SELECT id, timestamp, data FROM messages WHERE topic_id = ?1 ORDER BY timestamp, id").map_err(sq)?;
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
    };
    Ok(Messages {
        odom: fetch(pick(ODOMETRY, "/odom"))?,
        cmd: fetch(pick(TWIST, "/cmd_vel"))?,
    })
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
