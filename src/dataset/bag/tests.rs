//! By-hand tests of the storage-independent part of the bag reader: the folder's files, the
//! zip's member names and choice, the topic rule, the kept-message size and the assembly.

use super::cdr_writer::{odometry, twist};
use super::*;

/// The default bounds with `messages` and `kept` bytes.
fn within(messages: usize, kept: u64) -> Bounds {
    Bounds {
        messages,
        kept,
        ..Bounds::DEFAULT
    }
}

fn msg(record: u64, recv: i64, data: Vec<u8>) -> Msg {
    Msg { record, recv, data }
}

fn odom(record: u64, recv: i64, stamp_s: f64, x: f64, yaw: f64, v: f64) -> Msg {
    let stamp = (
        stamp_s.floor() as i32,
        ((stamp_s.fract()) * 1e9).round() as u32,
    );
    msg(
        record,
        recv,
        odometry("odom", "base", stamp, [x, -x, 0.0], yaw, [v, 0.5 * v]),
    )
}

#[test]
fn member_names_are_folder_names_or_paths_where_two_share_one() {
    let bags: Vec<String> = ["a/run", "b/run", "c/solo", "", "d/e/deep"]
        .map(String::from)
        .into();
    assert_eq!(member_names(&bags), ["a/run", "b/run", "solo", "", "deep"]);
    assert_eq!(base_name("x/y/z"), "z");
    assert_eq!(base_name("z"), "z");
}

#[test]
fn a_member_is_chosen_by_path_or_by_a_name_that_picks_one_bag() {
    let bags: Vec<String> = ["a/run", "b/run", "c/solo"].map(String::from).into();
    let names = member_names(&bags);
    let pick = |m: Option<&str>, bags: &[String]| choose_bag("z.zip", bags, &names, m);
    assert_eq!(pick(Some("a/run"), &bags).unwrap(), "a/run");
    assert_eq!(pick(Some("solo"), &bags).unwrap(), "c/solo");
    let e = pick(Some("run"), &bags).unwrap_err().to_string();
    assert_eq!(
        e,
        "z.zip: `run` names 2 bags in the zip: give the folder path (bags: a/run, b/run, solo)"
    );
    let e = pick(Some("x"), &bags).unwrap_err().to_string();
    assert_eq!(e, "z.zip: no bag `x` in the zip (bags: a/run, b/run, solo)");
    let e = pick(None, &bags).unwrap_err().to_string();
    assert!(
        e.starts_with("z.zip: zip holds 3 bags (a/run, b/run, solo); choose one with --member"),
        "{e}"
    );
    assert_eq!(pick(None, &bags[2..]).unwrap(), "c/solo");
    let e = pick(None, &[]).unwrap_err().to_string();
    assert_eq!(e, "z.zip: zip holds no rosbag2 folder (no metadata.yaml)");
}

#[test]
fn the_topic_read_is_the_preferred_one_else_the_first_by_name() {
    let topics = [
        ("/b", ODOMETRY),
        ("/a", TWIST),
        ("/c", ODOMETRY),
        ("/odom", ODOMETRY),
        ("/a0", "std_msgs/msg/String"),
    ];
    assert_eq!(pick_topic(&topics, ODOMETRY, "/odom"), Some(3));
    assert_eq!(pick_topic(&topics, ODOMETRY, "/none"), Some(0));
    assert_eq!(pick_topic(&topics, TWIST, "/cmd_vel"), Some(1));
    assert_eq!(pick_topic(&topics, "sensor_msgs/msg/Imu", "/imu"), None);
}

#[test]
fn kept_messages_are_charged_their_bytes_and_a_fixed_overhead() {
    let m = Messages {
        odom: vec![msg(1, 0, vec![0; 10]), msg(2, 0, vec![0; 20])],
        cmd: vec![msg(3, 0, Vec::new())],
    };
    assert_eq!(m.size(), (3, 30 + 3 * PER_MESSAGE));
    assert_eq!(Messages::default().size(), (0, 0));
}

#[test]
fn a_bag_folder_holds_one_storage() {
    let dir = tempfile::tempdir().unwrap();
    let e = storage_files(dir.path()).unwrap_err().to_string();
    assert!(
        e.ends_with("no .db3 or .mcap file in the bag folder"),
        "{e}"
    );
    for f in ["b.db3", "a.db3", "notes.txt", "c.db3.bak"] {
        std::fs::write(dir.path().join(f), b"x").unwrap();
    }
    let files = storage_files(dir.path()).unwrap();
    assert_eq!(files, [dir.path().join("a.db3"), dir.path().join("b.db3")]);
    std::fs::write(dir.path().join("c.mcap"), b"x").unwrap();
    let e = storage_files(dir.path()).unwrap_err().to_string();
    assert!(e.contains("holds both .db3 and .mcap files"), "{e}");
    // a folder of MCAP files alone is one storage too
    let only = tempfile::tempdir().unwrap();
    std::fs::write(only.path().join("a.mcap"), b"x").unwrap();
    assert_eq!(
        storage_files(only.path()).unwrap(),
        [only.path().join("a.mcap")]
    );
}

#[test]
fn assembly_times_the_header_stamps_unwraps_and_holds_the_last_command_received() {
    // odometry received at 100, 200, 300, 400 (ns, bag clock); stamps from 5.0 s
    let odom = vec![
        odom(1, 100, 5.0, 1.0, 3.0, 0.1),
        odom(2, 200, 5.25, 2.0, -3.0, 0.2),
        odom(3, 300, 5.5, 3.0, -2.9, 0.0),
        odom(4, 400, 6.0, 4.0, 3.1, 0.3),
    ];
    // commands out of receive order: at 150, 300 (same as an odometry sample), 50 never first
    let cmd = vec![
        msg(7, 300, twist(0.3, -0.3)),
        msg(8, 150, twist(0.2, -0.2)),
        msg(9, 350, twist(0.9, 0.9)),
    ];
    let tr = assemble("bag", Messages { odom, cmd }).unwrap();
    assert_eq!(tr.source, "bag");
    assert_eq!(tr.t, [0.0, 0.25, 0.5, 1.0]);
    assert_eq!(tr.x, [1.0, 2.0, 3.0, 4.0]);
    assert_eq!(tr.y, [-1.0, -2.0, -3.0, -4.0]);
    let tau = 2.0 * std::f64::consts::PI;
    let yaw = [3.0, tau - 3.0, tau - 2.9, 3.1];
    for k in 0..4 {
        assert!((tr.yaw[k] - yaw[k]).abs() < 1e-12, "{k}: {:?}", tr.yaw);
    }
    assert_eq!(
        tr.twist,
        Some(vec![[0.1, 0.05], [0.2, 0.1], [0.0, 0.0], [0.3, 0.15]])
    );
    let cmd = tr.cmd.unwrap();
    assert!(cmd[0][0].is_nan() && cmd[0][1].is_nan());
    assert_eq!(cmd[1..], [[0.2, -0.2], [0.3, -0.3], [0.9, 0.9]]);
}

#[test]
fn assembly_without_commands_or_twist_and_its_refusals() {
    let tr = assemble(
        "bag",
        Messages {
            odom: vec![
                odom(1, 1, 1.0, 0.0, 0.0, 0.0),
                odom(2, 2, 2.0, 0.0, 0.0, 0.0),
            ],
            cmd: Vec::new(),
        },
    )
    .unwrap();
    assert_eq!(tr.cmd, None);
    assert_eq!(tr.twist, None);
    assert!(tr.twist_all_zero);
    let e = assemble("bag", Messages::default())
        .unwrap_err()
        .to_string();
    assert_eq!(e, "bag: no nav_msgs/msg/Odometry messages");
    let bad = Messages {
        odom: vec![odom(1, 1, 1.0, 0.0, 0.0, 0.1), msg(6, 2, vec![0, 1])],
        cmd: Vec::new(),
    };
    let e = assemble("bag", bad).unwrap_err().to_string();
    assert!(e.starts_with("bag: record 6: message of 2 bytes"), "{e}");
    let bad = Messages {
        odom: vec![odom(1, 1, 1.0, 0.0, 0.0, 0.1)],
        cmd: vec![msg(4, 0, twist(0.1, 0.1)), msg(5, 0, vec![0, 0, 0, 0])],
    };
    let e = assemble("bag", bad).unwrap_err().to_string();
    assert!(e.starts_with("bag: record 5: big-endian"), "{e}");
}

/// A `.db3` of the rosbag2 schema with `n` odometry messages (stamps from `t0` s, 0.1 s apart)
/// and one command.
fn db3(path: &Path, n: usize, t0: f64) {
    let conn = rusqlite::Connection::open(path).unwrap();
    conn.execute_batch(
        "CREATE TABLE topics (id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT, offered_qos_profiles TEXT);
         CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB);
         INSERT INTO topics VALUES (1, '/odom', 'nav_msgs/msg/Odometry', 'cdr', '');
         INSERT INTO topics VALUES (2, '/cmd_vel', 'geometry_msgs/msg/Twist', 'cdr', '');",
    )
    .unwrap();
    for k in 0..n {
        let t = t0 + 0.1 * k as f64;
        let data = odom(0, 0, t, k as f64, 0.0, 0.1).data;
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?1, ?2)",
            rusqlite::params![(t * 1e9) as i64, data],
        )
        .unwrap();
    }
    conn.execute(
        "INSERT INTO messages (topic_id, timestamp, data) VALUES (2, ?1, ?2)",
        rusqlite::params![(t0 * 1e9) as i64, twist(0.2, 0.1)],
    )
    .unwrap();
}

#[test]
fn the_limits_hold_for_the_bag_over_all_its_files_and_mcap_reads_as_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.db3"), dir.path().join("b.db3"));
    db3(&a, 2, 1.0);
    db3(&b, 2, 2.0);
    let files = [a.clone(), b.clone()];
    let one = read_files("bag", &files[..1]).unwrap();
    let (n1, bytes1) = one.size();
    assert_eq!(n1, 3);
    let both = read_files("bag", &files).unwrap();
    assert_eq!(both.size(), (2 * n1, 2 * bytes1));
    assert_eq!(both.odom.len(), 4);
    // exactly at the limits: read; one message or one byte fewer allowed: refused, naming both files
    assert!(read_files_within("bag", &files, &within(2 * n1, 2 * bytes1)).is_ok());
    for (m, k) in [(2 * n1 - 1, 2 * bytes1), (2 * n1, 2 * bytes1 - 1)] {
        let e = match read_files_within("bag", &files, &within(m, k)) {
            Ok(_) => panic!("{m} messages, {k} bytes: read"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains(&format!("more than {m} odometry")), "{e}");
        assert!(
            e.contains(&format!("{k} bytes of them, over its 2 files")),
            "{e}"
        );
    }
    // an MCAP copy of the first file reads as MCAP, with the same messages
    let m = dir.path().join("a.mcap");
    convert_to_mcap(&a, None, &m, McapCompression::None, None).unwrap();
    assert!(is_mcap("bag", &m).unwrap());
    assert!(!is_mcap("bag", &a).unwrap());
    let from_mcap = read_files("bag", &[m]).unwrap();
    assert_eq!(from_mcap.size(), (n1, bytes1));
    let data = |x: &Messages| x.odom.iter().map(|m| m.data.clone()).collect::<Vec<_>>();
    assert_eq!(data(&from_mcap), data(&one));
}

/// A zip of `n` empty stored entries.
fn zip_of(path: &Path, n: usize) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    let o =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for i in 0..n {
        z.start_file(format!("e{i}"), o).unwrap();
    }
    z.finish().unwrap();
}

#[test]
fn a_zip_may_hold_as_many_entries_as_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let at = dir.path().join("at.zip");
    zip_of(&at, MAX_ZIP_ENTRIES);
    assert_eq!(open_zip(&at).unwrap().len(), MAX_ZIP_ENTRIES);
    let over = dir.path().join("over.zip");
    zip_of(&over, MAX_ZIP_ENTRIES + 1);
    let e = open_zip(&over).err().unwrap().to_string();
    assert!(e.ends_with("zip has 10001 entries (limit 10000)"), "{e}");
}

/// Writes a zip at `path` of `(name, bytes, deflated)` entries.
fn zip_with(path: &Path, entries: &[(&str, &[u8], bool)]) {
    use std::io::Write;
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, bytes, deflate) in entries {
        let method = if *deflate {
            zip::CompressionMethod::Deflated
        } else {
            zip::CompressionMethod::Stored
        };
        let o = zip::write::SimpleFileOptions::default().compression_method(method);
        z.start_file(*name, o).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

/// `n` bytes that do not compress (xorshift from `seed`).
fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 32) as u8
        })
        .collect()
}

#[test]
fn a_zipped_bag_writes_its_own_storage_files_only_under_names_of_our_own() {
    let dir = tempfile::tempdir().unwrap();
    let z = dir.path().join("two.zip");
    let (a, m, b) = (noise(3000, 1), noise(2000, 2), noise(1500, 3));
    zip_with(
        &z,
        &[
            ("runs/a/metadata.yaml", b"x", false),
            ("runs/a/a_0.db3", &a, true),
            ("runs/a/notes.txt", b"n", false),
            ("runs/a/sub/deep.db3", &b, false),
            ("runs/a/a_1.mcap", &m, false),
            ("runs/b/metadata.yaml", b"x", false),
            ("runs/b/b_0.db3", &b, true),
        ],
    );
    let cases = [
        ("a", "a", vec![("part0.db3", &a), ("part1.mcap", &m)]),
        ("runs/b", "b", vec![("part0.db3", &b)]),
    ];
    for (member, name, want) in cases {
        let out = tempfile::tempdir().unwrap();
        let (got, files) = extract_bag(&z, Some(member), out.path()).unwrap();
        assert_eq!(got, name, "member {member}");
        assert_eq!(files.len(), want.len(), "member {member}: {files:?}");
        for (f, (file_name, bytes)) in files.iter().zip(want) {
            assert_eq!(f, &out.path().join(file_name));
            assert_eq!(&std::fs::read(f).unwrap(), bytes, "{file_name}");
        }
    }
    // a bag whose only storage file sits in a sub-folder has none
    let empty = dir.path().join("empty.zip");
    zip_with(
        &empty,
        &[("c/metadata.yaml", b"x", false), ("c/sub/x.db3", &b, false)],
    );
    let out = tempfile::tempdir().unwrap();
    let e = extract_bag(&empty, None, out.path())
        .unwrap_err()
        .to_string();
    assert!(e.ends_with("bag `c` has no .db3 or .mcap file"), "{e}");
}

#[test]
fn a_zipped_bag_is_refused_above_the_expansion_ratio_or_its_size_limit() {
    let dir = tempfile::tempdir().unwrap();
    let write = |z: &Path, limit: u64| {
        let out = tempfile::tempdir().unwrap();
        let mut zip = open_zip(z).unwrap();
        write_storage_files("z", &mut zip, "r", out.path(), limit).map(|f| f.len())
    };
    // exactly the size limit over two files: written; a byte less allowed: refused
    let z = dir.path().join("two.zip");
    let (a, m) = (noise(3000, 4), noise(2000, 5));
    zip_with(&z, &[("r/a.db3", &a, true), ("r/b.db3", &m, false)]);
    assert_eq!(write(&z, 5000).unwrap(), 2);
    let e = write(&z, 4999).unwrap_err().to_string();
    assert_eq!(e, "z: bag uncompresses to more than 4999 bytes: refused");
    // zeros deflate about 1000×: refused
    let z = dir.path().join("zeros.zip");
    zip_with(&z, &[("r/a.db3", &vec![0u8; 1 << 20], true)]);
    let e = write(&z, u64::MAX).unwrap_err().to_string();
    assert!(
        e.contains("entry `r/a.db3` expands") && e.ends_with("(limit 200×): refused"),
        "{e}"
    );
    // noise padded with zeros to expand exactly 200× (in whole times): written
    let z = dir.path().join("at.zip");
    let head = noise(400, 6);
    let mut zeros = 0usize;
    let mut at_limit = false;
    for _ in 0..20 {
        let mut bytes = head.clone();
        bytes.resize(head.len() + zeros, 0);
        zip_with(&z, &[("r/a.db3", &bytes, true)]);
        let c = open_zip(&z)
            .unwrap()
            .by_index_raw(0)
            .unwrap()
            .compressed_size();
        let size = bytes.len() as u64;
        if size / c == MAX_RATIO {
            at_limit = true;
            break;
        }
        // aim at the middle of the whole-200× band for the current compressed size
        zeros = (MAX_RATIO * c + c / 2) as usize - head.len();
    }
    assert!(at_limit, "no padding expands exactly {MAX_RATIO}×");
    assert_eq!(write(&z, u64::MAX).unwrap(), 1);
}

#[test]
fn an_entry_holding_more_bytes_than_it_declares_is_refused() {
    // a stored entry of 1000 bytes whose headers declare 999
    let dir = tempfile::tempdir().unwrap();
    let z = dir.path().join("long.zip");
    zip_with(&z, &[("r/a.db3", &noise(1000, 7), false)]);
    let mut bytes = std::fs::read(&z).unwrap();
    let name = b"r/a.db3";
    let mut patched = 0;
    // local header: name length at 26, name at 30, uncompressed size at 22;
    // central directory header: name length at 28, name at 46, uncompressed size at 24
    for (sig, len_at, name_at, size_at) in
        [(b"PK\x03\x04", 26, 30, 22), (b"PK\x01\x02", 28, 46, 24)]
    {
        for i in 0..bytes.len().saturating_sub(name_at + name.len()) {
            let hit = &bytes[i..i + 4] == sig
                && u16::from_le_bytes([bytes[i + len_at], bytes[i + len_at + 1]]) as usize
                    == name.len()
                && &bytes[i + name_at..i + name_at + name.len()] == name;
            if hit {
                assert_eq!(bytes[i + size_at..i + size_at + 4], 1000u32.to_le_bytes());
                bytes[i + size_at..i + size_at + 4].copy_from_slice(&999u32.to_le_bytes());
                patched += 1;
            }
        }
    }
    assert_eq!(patched, 2);
    std::fs::write(&z, &bytes).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut zip = open_zip(&z).unwrap();
    assert_eq!(zip.by_index_raw(0).unwrap().size(), 999);
    let e = write_storage_files("z", &mut zip, "r", out.path(), u64::MAX)
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "z: entry `r/a.db3`: size 1000 differs from the declared 999"
    );
}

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
    convert_to_mcap(&db, None, &m, McapCompression::None, None).unwrap();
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
