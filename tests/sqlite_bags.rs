//! Readers with bounds, for sqlite3 bags (issue 28): `messages` and `topics` must be plain
//! tables of the rosbag2 schema (a view that never ends is refused at once), and a WAL-mode bag
//! whose recorder was killed before a checkpoint reads whole, from a private copy, with its
//! input folder untouched.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::bags::{odometry_cdr, write_bag};
use common::mpcrl;

/// The bag's db3 with its tables replaced by `sql` (run after dropping `drop`).
fn reshape(bag: &Path, sql: &str) {
    let conn = rusqlite::Connection::open(bag.join("bag_0.db3")).unwrap();
    conn.execute_batch(sql).unwrap();
}

/// `dataset inspect` on `bag` must be refused (exit 1, no panic) with `needles`, and end: it is
/// run as a child that is killed after `limit` (the refusal comes long before).
fn refused_in_time(bag: &Path, needles: &[&str]) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(["dataset", "inspect", bag.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let limit = Duration::from_secs(120);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!(
                "{}: dataset inspect still ran after {limit:?}",
                bag.display()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
}

#[test]
fn messages_that_are_not_a_plain_rosbag2_table_are_refused() {
    // a view over a recursive query that never ends
    let d = tempfile::tempdir().unwrap();
    let bag = write_bag(d.path(), 5);
    reshape(
        &bag,
        "DROP TABLE messages;
         CREATE VIEW messages AS WITH RECURSIVE r(id) AS (SELECT 1 UNION ALL SELECT id + 1 FROM r)
           SELECT id, 1 AS topic_id, id AS timestamp, x'00' AS data FROM r;",
    );
    refused_in_time(&bag, &["`messages` is a view", "bag_0.db3"]);
    // a generated column computed at every read
    let d = tempfile::tempdir().unwrap();
    let bag = write_bag(d.path(), 5);
    reshape(
        &bag,
        "DROP TABLE messages;
         CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER,
           data BLOB GENERATED ALWAYS AS (zeroblob(100000000)) VIRTUAL);",
    );
    refused_in_time(&bag, &["`messages.data` is a generated column"]);
    // a column missing, and no topics table at all
    let d = tempfile::tempdir().unwrap();
    let bag = write_bag(d.path(), 5);
    reshape(&bag, "ALTER TABLE messages DROP COLUMN timestamp;");
    refused_in_time(&bag, &["no column `timestamp`"]);
    let d = tempfile::tempdir().unwrap();
    let bag = write_bag(d.path(), 5);
    reshape(&bag, "DROP TABLE topics;");
    refused_in_time(&bag, &["no `topics` table"]);
}

/// Every file of `dir` with its bytes.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_wal_bag_a_killed_recorder_left_reads_whole_and_stays_untouched() {
    let d = tempfile::tempdir().unwrap();
    let bag = write_bag(d.path(), 10);
    let db = bag.join("bag_0.db3");
    // the recorder: WAL mode, no automatic checkpoint, 30 more samples written and never
    // checkpointed; its files are copied while it still holds them (what a kill leaves)
    let conn = rusqlite::Connection::open(&db).unwrap();
    let mode: String = conn
        .query_row("PRAGMA journal_mode=WAL", [], |r| r.get(0))
        .unwrap();
    assert_eq!(mode, "wal");
    conn.execute_batch("PRAGMA wal_autocheckpoint=0;").unwrap();
    for k in 10..40i64 {
        let t_ns = 100_000_000_000 + k * 50_000_000;
        let data = odometry_cdr(
            100 + (k / 20) as i32,
            ((k % 20) * 50_000_000) as u32,
            0.01 * k as f64,
            -0.5,
            3.0 + 0.05 * k as f64,
            0.2,
            1.0,
        );
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?1, ?2)",
            rusqlite::params![t_ns + 1000, data],
        )
        .unwrap();
    }
    let killed = d.path().join("killed");
    std::fs::create_dir(&killed).unwrap();
    for name in ["metadata.yaml", "bag_0.db3", "bag_0.db3-wal"] {
        std::fs::copy(bag.join(name), killed.join(name)).unwrap();
    }
    drop(conn);
    let wal = std::fs::metadata(killed.join("bag_0.db3-wal"))
        .unwrap()
        .len();
    assert!(wal > 32, "the WAL holds frames ({wal} bytes)");
    let before = snapshot(&killed);
    let o = mpcrl(&["dataset", "inspect", killed.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["samples"], 40, "the WAL's 30 samples were not read");
    assert_eq!(snapshot(&killed), before, "the input folder changed");
    // the same bag with its WAL checkpointed reads the same samples
    let o = mpcrl(&["dataset", "inspect", bag.to_str().unwrap(), "--json"]);
    let w: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(w["samples"], 40);
}
