//! By-hand tests of the `.db3` reader: its time budget, its bounds (and the `.mcap` reader's),
//! its schema check and the log a killed recorder leaves.

use super::super::*;
use super::{db3, within};

#[test]
fn a_db3_read_stops_past_its_budget_of_a_minute_and_30_s_a_gib() {
    use std::time::Duration;
    assert_eq!(db3::read_budget(0), Duration::from_secs(60));
    assert_eq!(db3::read_budget((1 << 30) - 1), Duration::from_secs(60));
    assert_eq!(db3::read_budget(3 << 30), Duration::from_secs(150));
    // enough rows for SQLite to call the progress handler: read within a minute, stopped at once
    // with no time at all, the message naming the budget
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("a.db3");
    db3(&db, 2000, 0.0);
    assert_eq!(
        db3::read("bag", &db, &Bounds::DEFAULT).unwrap().odom.len(),
        2000
    );
    let e = db3::read(
        "bag",
        &db,
        &Bounds {
            budget_of: |_| Duration::ZERO,
            ..Bounds::DEFAULT
        },
    )
    .err()
    .expect("a read with no time left")
    .to_string();
    assert!(
        e.contains("a.db3: sqlite: reading took over 0 s and was stopped"),
        "{e}"
    );
}

#[test]
fn each_file_is_read_within_the_bounds_on_one_topic_or_all_it_keeps() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("a.db3");
    db3(&db, 30, 0.0);
    let m = dir.path().join("a.mcap");
    assert_eq!(
        convert_to_mcap(&db, None, &m, McapCompression::None, None).unwrap(),
        31
    );
    let all = db3::read("bag", &db, &Bounds::DEFAULT).unwrap();
    let charged =
        |v: &[Msg]| v.iter().map(|x| x.data.len() as u64).sum::<u64>() + 64 * v.len() as u64;
    let (odom, cmd) = (charged(&all.odom), charged(&all.cmd));
    assert_eq!((all.odom.len(), all.cmd.len()), (30, 1));
    // .db3: counted per topic before reading (30 odometry messages, then 1 command)
    assert!(db3::read("bag", &db, &within(30, odom)).is_ok());
    for (n, k) in [(29, odom), (30, odom - 1)] {
        let e = db3::read("bag", &db, &within(n, k))
            .err()
            .unwrap()
            .to_string();
        let want = format!(
            "30 messages of {} bytes on one topic: more than {n} messages or {k} bytes, refused",
            odom - 64 * 30
        );
        assert!(e.ends_with(&want), "{e}");
    }
    // .mcap: counted over both topics as read
    assert!(self::mcap::read("bag", &m, &within(31, odom + cmd)).is_ok());
    for (n, k) in [(30, odom + cmd), (31, odom + cmd - 1)] {
        let e = self::mcap::read("bag", &m, &within(n, k))
            .err()
            .unwrap()
            .to_string();
        let want = format!(
            "more than {n} odometry and command messages, or more than {k} bytes of them: refused"
        );
        assert!(e.ends_with(&want), "{e}");
    }
}

#[test]
fn only_plain_tables_of_the_rosbag2_schema_are_read() {
    let check = |sql: &str| {
        let c = rusqlite::Connection::open_in_memory().unwrap();
        c.execute_batch(sql).unwrap();
        db3::check_schema(&c)
    };
    let topics = "CREATE TABLE topics (id INTEGER PRIMARY KEY, name TEXT, type TEXT);";
    let messages =
        "CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB);";
    assert_eq!(check(&format!("{topics}{messages}")), Ok(()));
    // names in any case
    let upper = "CREATE TABLE TOPICS (ID INTEGER PRIMARY KEY, Name TEXT, TYPE TEXT);";
    assert_eq!(check(&format!("{upper}{messages}")), Ok(()));
    let refused = [
        (topics.to_string(), "no `messages` table: not a rosbag2 sqlite3 bag"),
        (messages.to_string(), "no `topics` table: not a rosbag2 sqlite3 bag"),
        (
            format!("{topics}CREATE TABLE m (id, topic_id, timestamp, data); CREATE VIEW messages AS SELECT * FROM m;"),
            "`messages` is a view, not a plain table of the rosbag2 schema",
        ),
        (
            format!("{topics}CREATE INDEX messages ON topics (name);"),
            "`messages` is a index, not a plain table of the rosbag2 schema",
        ),
        (
            format!("{topics}create virtual table messages using fts5(id, topic_id, timestamp, data);"),
            "`messages` is a virtual table, not a plain table of the rosbag2 schema",
        ),
        (
            format!("{topics}CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER);"),
            "`messages` has no column `data`: not the rosbag2 schema",
        ),
        (
            "CREATE TABLE topics (id INTEGER PRIMARY KEY, type TEXT);".to_string(),
            "`topics` has no column `name`: not the rosbag2 schema",
        ),
        (
            format!(
                "{topics}CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, \
                 timestamp INTEGER, raw BLOB, data BLOB GENERATED ALWAYS AS (raw) VIRTUAL);"
            ),
            "`messages.data` is a generated column, not a stored one of the rosbag2 schema",
        ),
    ];
    for (sql, want) in refused {
        assert_eq!(check(&sql), Err(want.to_string()), "{sql}");
    }
}

#[test]
fn a_log_beside_the_file_is_pending_when_it_holds_frames_or_a_journal() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("a.db3");
    std::fs::write(&db, b"").unwrap();
    let pending = || db3::pending_log("bag", &db).map_err(|e| e.to_string());
    assert_eq!(pending(), Ok(None));
    let (wal, journal) = (
        dir.path().join("a.db3-wal"),
        dir.path().join("a.db3-journal"),
    );
    // a -wal of its header alone, an empty -journal: nothing pending
    std::fs::write(&wal, [0u8; 32]).unwrap();
    std::fs::write(&journal, b"").unwrap();
    assert_eq!(pending(), Ok(None));
    std::fs::write(&journal, b"j").unwrap();
    assert_eq!(pending(), Ok(Some(journal.clone())));
    std::fs::write(&wal, [0u8; 33]).unwrap();
    assert_eq!(pending(), Ok(Some(wal.clone())));
    std::fs::remove_file(&wal).unwrap();
    std::fs::create_dir(&wal).unwrap();
    let e = pending().unwrap_err();
    assert!(e.ends_with("a.db3-wal: not a regular file"), "{e}");
}

#[test]
fn a_bag_whose_recorder_was_killed_reads_whole_from_a_private_copy() {
    // a WAL-mode bag whose messages are all in the -wal: copied while the recorder's
    // connection is open, as a killed recorder leaves it
    let rec = tempfile::tempdir().unwrap();
    let live = rec.path().join("a.db3");
    let conn = rusqlite::Connection::open(&live).unwrap();
    conn.execute_batch(
        "PRAGMA journal_mode=WAL; PRAGMA wal_autocheckpoint=0;
         CREATE TABLE topics (id INTEGER PRIMARY KEY, name TEXT, type TEXT);
         CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB);
         INSERT INTO topics VALUES (1, '/odom', 'nav_msgs/msg/Odometry');",
    )
    .unwrap();
    for k in 0..25 {
        let t = 0.1 * k as f64;
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?1, ?2)",
            rusqlite::params![(t * 1e9) as i64, super::odom(0, 0, t, 0.0, 0.0, 0.1).data],
        )
        .unwrap();
    }
    let bag = tempfile::tempdir().unwrap();
    let db = bag.path().join("a.db3");
    std::fs::copy(&live, &db).unwrap();
    std::fs::copy(rec.path().join("a.db3-wal"), bag.path().join("a.db3-wal")).unwrap();
    drop(conn);
    let listing = |d: &Path| {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| {
                let p = e.unwrap().path();
                let name = p.file_name().unwrap().to_string_lossy().to_string();
                (name, std::fs::read(&p).unwrap())
            })
            .collect();
        v.sort();
        v
    };
    let before = listing(bag.path());
    let m = db3::read("bag", &db, &Bounds::DEFAULT).unwrap();
    assert_eq!(m.odom.len(), 25);
    assert_eq!(listing(bag.path()), before, "the input folder changed");
}

#[test]
fn the_uri_of_a_bag_escapes_all_but_unreserved_characters_and_slashes() {
    let uri = db3::immutable_uri(Path::new("/a b/c%d_e-f.g~h/ü?#.db3"));
    assert_eq!(
        uri,
        "file:/a%20b/c%25d_e-f.g~h/%C3%BC%3F%23.db3?mode=ro&immutable=1"
    );
}
