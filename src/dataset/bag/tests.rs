//! By-hand tests of the storage-independent part of the bag reader: the folder's files, the
//! zip's member names and choice, the topic rule, the kept-message size and the assembly.

use super::cdr_writer::{odometry, twist};
use super::*;

/// The default bounds with `messages` and `kept` bytes.
pub(super) fn within(messages: usize, kept: u64) -> Bounds {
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
pub(super) fn db3(path: &Path, n: usize, t0: f64) {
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

mod mcap_reader;
mod sqlite;
mod zip;
