//! Bags written here: CDR bytes and a rosbag2 folder in the sqlite3 storage.

use std::path::{Path, PathBuf};

/// CDR bytes of a nav_msgs/msg/Odometry (little endian).
pub fn odometry_cdr(sec: i32, nsec: u32, x: f64, y: f64, yaw: f64, v: f64, w: f64) -> Vec<u8> {
    let mut b = vec![0u8, 1, 0, 0];
    let align = |b: &mut Vec<u8>, a: usize| {
        while !(b.len() - 4).is_multiple_of(a) {
            b.push(0);
        }
    };
    b.extend(sec.to_le_bytes());
    b.extend(nsec.to_le_bytes());
    for s in ["odom", "base_footprint"] {
        align(&mut b, 4);
        b.extend((s.len() as u32 + 1).to_le_bytes());
        b.extend(s.as_bytes());
        b.push(0);
    }
    let f = |b: &mut Vec<u8>, v: f64| {
        align(b, 8);
        b.extend(v.to_le_bytes());
    };
    for v in [x, y, 0.0, 0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()] {
        f(&mut b, v);
    }
    for _ in 0..36 {
        f(&mut b, 0.0);
    }
    for v in [v, 0.0, 0.0, 0.0, 0.0, w] {
        f(&mut b, v);
    }
    for _ in 0..36 {
        f(&mut b, 0.0);
    }
    b
}

/// CDR bytes of a geometry_msgs/msg/Twist (little endian).
pub fn twist_cdr(v: f64, w: f64) -> Vec<u8> {
    let mut b = vec![0u8, 1, 0, 0];
    for x in [v, 0.0, 0.0, 0.0, 0.0, w] {
        b.extend(x.to_le_bytes());
    }
    b
}

/// A rosbag2 folder (sqlite3 storage) of `n` odometry samples and commands, at 50 ms.
pub fn write_bag(dir: &Path, n: usize) -> PathBuf {
    write_bag_stamped(dir, n, |k| k as i64)
}

/// A bag of `n` odometry samples whose header stamps are `stamp(k)` × 50 ms after 100 s (the
/// messages are stored in order k, as recorded).
pub fn write_bag_stamped(dir: &Path, n: usize, stamp: impl Fn(usize) -> i64) -> PathBuf {
    let bag = dir.join("bag");
    std::fs::create_dir_all(&bag).unwrap();
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  version: 4\n",
    )
    .unwrap();
    let conn = rusqlite::Connection::open(bag.join("bag_0.db3")).unwrap();
    conn.execute_batch(
        "CREATE TABLE topics (id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT, offered_qos_profiles TEXT);
         CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB);
         INSERT INTO topics VALUES (1, '/odom', 'nav_msgs/msg/Odometry', 'cdr', '');
         INSERT INTO topics VALUES (2, '/cmd_vel', 'geometry_msgs/msg/Twist', 'cdr', '');",
    )
    .unwrap();
    for k in 0..n {
        let t_ns = 1_000_000_000i64 * 100 + k as i64 * 50_000_000;
        let stamp_ns = 1_000_000_000i64 * 100 + stamp(k) * 50_000_000;
        let yaw = 3.0 + 0.05 * k as f64; // crosses +π: read back unwrapped
        let data = odometry_cdr(
            (stamp_ns / 1_000_000_000) as i32,
            (stamp_ns % 1_000_000_000) as u32,
            0.01 * k as f64,
            -0.5,
            yaw,
            0.2,
            1.0,
        );
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?1, ?2)",
            rusqlite::params![t_ns + 1000, data],
        )
        .unwrap();
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (2, ?1, ?2)",
            rusqlite::params![t_ns, twist_cdr(0.1 * k as f64, -0.3)],
        )
        .unwrap();
    }
    bag
}
