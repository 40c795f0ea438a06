//! Dataset readers on files made here: a bag written with its CDR bytes, bad files of every
//! kind (an error naming file and line or record, non-zero exit, no panic), zip limits.

mod common;
use common::mpcrl;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::bags::{write_bag, write_bag_stamped};
use mpcrl::dataset::{load, FindingKind, LoadOptions};

const HEADER: &str = "t,x,y,yaw,v,omega,cmd_v,cmd_omega\n";

fn csv_rows(n: usize) -> String {
    let mut s = String::from(HEADER);
    for k in 0..n {
        let t = k as f64 * 0.05;
        s.push_str(&format!(
            "{t:.6},{:.6},0.000000,0.100000,0.2,0.0,0.2,0.0\n",
            0.01 * k as f64
        ));
    }
    s
}

#[test]
fn bad_csv_files_name_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let w = |name: &str, text: &str| -> PathBuf {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let good = csv_rows(10);
    let lines: Vec<&str> = good.lines().collect();
    // truncated: the last row cut in the middle
    let cut = &good[..good.len() - 20];
    common::inspect_refuses(&w("truncated.csv", cut), &["truncated.csv", "line 11"]);
    common::inspect_refuses(&w("empty.csv", ""), &["empty.csv", "empty"]);
    common::inspect_refuses(
        &w("header_only.csv", HEADER),
        &["header_only.csv", "no data rows"],
    );
    common::inspect_refuses(
        &w(
            "wrong_header.csv",
            &good.replacen("t,x,y,yaw", "time,px,py,heading", 1),
        ),
        &["wrong_header.csv", "line 1"],
    );
    let missing = good.replace(
        "t,x,y,yaw,v,omega,cmd_v,cmd_omega",
        "t,x,y,yaw,v,omega,cmd_v",
    );
    let missing: String = missing
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                format!("{l}\n")
            } else {
                format!("{}\n", l.rsplit_once(',').unwrap().0)
            }
        })
        .collect();
    common::inspect_refuses(
        &w("missing_column.csv", &missing),
        &["missing_column.csv", "cmd_omega"],
    );
    let nan = good.replace(&lines[4][..8], "nan");
    common::inspect_refuses(&w("nan.csv", &nan), &["nan.csv", "line 5", "`t`"]);
    let text = good.replacen(",0.030000,", ",three,", 1);
    common::inspect_refuses(
        &w("text.csv", &text),
        &["text.csv", "line 5", "`x`", "three"],
    );
    let mut rev: Vec<&str> = lines[1..].to_vec();
    rev.reverse();
    let unsorted = format!("{HEADER}{}\n", rev.join("\n"));
    common::inspect_refuses(
        &w("unsorted.csv", &unsorted),
        &["unsorted.csv", "not sorted"],
    );
    // the other text formats
    common::inspect_refuses(
        &w(
            "ros1.csv",
            "%time,field.header.stamp,field.pose.pose.position.x\n1,2,3\n",
        ),
        &["ros1.csv", "line 1", "field.pose.pose.position.y"],
    );
    common::inspect_refuses(
        &w(
            "waffle.csv",
            "t,x,y,ref_x,ref_y,err,v,w\n0.0,0,0,0,0,0,0.1,x\n",
        ),
        &["waffle.csv", "line 2", "`w`"],
    );
    common::inspect_refuses(
        &w("unknown.csv", "a,b,c\n1,2,3\n"),
        &["unknown.csv", "unrecognised header"],
    );
    // a good file loads
    let (_, tr) = load(&w("good.csv", &good), &LoadOptions::default()).unwrap();
    assert_eq!(tr.len(), 10);
}

#[test]
fn a_bag_written_here_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let bag = write_bag(dir.path(), 20);
    let (_, tr) = load(&bag, &LoadOptions::default()).unwrap();
    assert_eq!(tr.len(), 20);
    assert!((tr.t[19] - 0.95).abs() < 1e-9);
    assert!((tr.x[7] - 0.07).abs() < 1e-12 && tr.y[7] == -0.5);
    // the heading passes +π continuously: 3.0 + 0.05 k
    for k in 0..20 {
        assert!(
            (tr.yaw[k] - (3.0 + 0.05 * k as f64)).abs() < 1e-9,
            "yaw[{k}] = {}",
            tr.yaw[k]
        );
    }
    assert_eq!(tr.twist.as_ref().unwrap()[3], [0.2, 1.0]);
    // the command received at or before each odometry sample
    assert!((tr.cmd.as_ref().unwrap()[5][0] - 0.5).abs() < 1e-12);
    // a zip of the folder reads the same
    let zpath = dir.path().join("bag.zip");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&zpath).unwrap());
    let o = zip::write::SimpleFileOptions::default();
    for name in ["metadata.yaml", "bag_0.db3"] {
        z.start_file(format!("bag/{name}"), o).unwrap();
        z.write_all(&std::fs::read(bag.join(name)).unwrap())
            .unwrap();
    }
    z.finish().unwrap();
    let (_, tz) = load(&zpath, &LoadOptions::default()).unwrap();
    assert_eq!(tz.x, tr.x);
    // a Burger bag with a zero twist: dropped and reported
    let out = mpcrl(&["dataset", "inspect", bag.to_str().unwrap(), "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["samples"], 20);
    assert_eq!(v["format"], "ros2-bag");
    assert_eq!(v["fields"]["cmd"], true);
    // ω = 1 rad/s everywhere: no turn-rate spike
    assert!(v["findings"]
        .as_array()
        .unwrap()
        .iter()
        .all(|f| f["kind"] != "turn-rate-spike"));
}

#[test]
fn corrupt_bags_and_zips_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bag = write_bag(dir.path(), 5);
    let db = bag.join("bag_0.db3");
    // a message whose CDR bytes are cut short: names the record
    let conn = rusqlite::Connection::open(&db).unwrap();
    conn.execute(
        "UPDATE messages SET data = substr(data, 1, 40) WHERE id = 3",
        [],
    )
    .unwrap();
    drop(conn);
    common::inspect_refuses(&bag, &["bag", "record 3", "truncated"]);
    // a corrupted sqlite file
    let mut bytes = std::fs::read(&db).unwrap();
    for b in bytes.iter_mut().skip(16).take(200) {
        *b = 0xAB;
    }
    std::fs::write(&db, &bytes).unwrap();
    common::inspect_refuses(&bag, &["bag", "sqlite"]);
    std::fs::write(&db, b"SQLite format 3\0garbage").unwrap();
    common::inspect_refuses(&bag, &["sqlite"]);
    // a zip bomb: 64 MiB of zeros in a "db3"
    let zpath = dir.path().join("bomb.zip");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&zpath).unwrap());
    let o = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    z.start_file("b/metadata.yaml", o).unwrap();
    z.write_all(b"x").unwrap();
    z.start_file("b/b_0.db3", o).unwrap();
    let zeros = vec![0u8; 1 << 20];
    for _ in 0..64 {
        z.write_all(&zeros).unwrap();
    }
    z.finish().unwrap();
    common::inspect_refuses(&zpath, &["bomb.zip", "refused"]);
    // path traversal in entry names cannot write outside the temporary folder
    let zpath = dir.path().join("evil.zip");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&zpath).unwrap());
    let o = zip::write::SimpleFileOptions::default();
    z.start_file("../../evil/metadata.yaml", o).unwrap();
    z.write_all(b"x").unwrap();
    z.start_file("../../evil/x.db3", o).unwrap();
    z.write_all(b"SQLite format 3\0garbage").unwrap();
    z.finish().unwrap();
    let out = mpcrl(&["dataset", "inspect", zpath.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(!dir.path().join("..").join("..").join("evil").exists());
    // a truncated zip
    let good = dir.path().join("good.zip");
    std::fs::copy(&zpath, &good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    std::fs::write(&good, &bytes[..bytes.len() / 2]).unwrap();
    common::inspect_refuses(&good, &["good.zip", "zip"]);
}

#[test]
fn findings_on_a_made_up_fault_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = String::from(HEADER);
    for k in 0..100 {
        let t = if k < 50 {
            k as f64 * 0.05
        } else {
            10.0 + k as f64 * 0.05
        }; // a 7.5 s gap
        let x = if k == 20 { 500.0 } else { 0.001 * k as f64 }; // an outlier
        s.push_str(&format!("{t:.6},{x:.6},0.0,0.0,0.0,0.0,,\n"));
    }
    let p = dir.path().join("faults.csv");
    std::fs::write(&p, s).unwrap();
    let out = mpcrl(&[
        "dataset",
        "inspect",
        p.to_str().unwrap(),
        "--json",
        "--drop-outliers",
        "--split-at-gaps",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["samples"], 100);
    assert_eq!(v["findings_by_kind"]["outlier"], 1);
    assert_eq!(v["findings_by_kind"]["gap"], 1);
    assert_eq!(v["findings_by_kind"]["zero-twist"], 100);
    assert_eq!(v["cleaning"]["outliers_dropped"], 1);
    assert_eq!(v["cleaning"]["segments"], 2);
    let descriptions: Vec<&str> = v["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["description"].as_str().unwrap())
        .collect();
    assert!(
        descriptions.iter().any(|d| d.starts_with("outlier"))
            && descriptions.iter().any(|d| d.starts_with("gap"))
    );
    let _ = FindingKind::Gap;
}

#[test]
fn resampling_interpolates_the_unwrapped_heading() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = String::from(HEADER);
    // heading passes π between samples: 3.1 → 3.2 (unwrapped), sampled at 0.15 s
    for k in 0..5 {
        s.push_str(&format!(
            "{:.6},{:.6},0,{:.6},,,,\n",
            0.15 * k as f64,
            0.03 * k as f64,
            3.1 + 0.1 * k as f64
        ));
    }
    let p = dir.path().join("r.csv");
    std::fs::write(&p, s).unwrap();
    let (_, tr) = load(&p, &LoadOptions::default()).unwrap();
    let (r, skipped) = tr.resample(0.1);
    assert_eq!(skipped, 0);
    assert_eq!(r.len(), 7); // 0, 0.1, …, 0.6
    assert!((r.yaw[1] - (3.1 + 0.1 * (0.1 / 0.15))).abs() < 1e-12);
    assert!((r.x[3] - 0.06).abs() < 1e-12);
}

#[test]
fn the_embedded_dataset_loads_and_is_what_its_command_makes() {
    let (_, tr) = load(Path::new("default"), &LoadOptions::default()).unwrap();
    assert_eq!(tr.len(), 300);
    assert!(tr.cmd.is_some() && tr.twist.is_some());
    let manifest: serde_json::Value =
        serde_json::from_str(mpcrl::dataset::EMBEDDED_MANIFEST).unwrap();
    assert_eq!(manifest["simulated"], true);
    assert_eq!(manifest["samples"], 300);
    // regenerate with the default settings of `dataset simulate`: byte-identical
    let dir = tempfile::tempdir().unwrap();
    let out = mpcrl(&["dataset", "simulate", "-o", dir.path().to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let made = std::fs::read_to_string(dir.path().join("states.csv")).unwrap();
    assert_eq!(made, mpcrl::dataset::EMBEDDED_CSV);
}

/// Found by fuzzing (dataset_text): two samples 6.2e6 s apart would resample to 62 million.
#[test]
fn a_sparse_recording_over_a_long_span_is_refused_not_resampled() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sparse.csv");
    std::fs::write(&p, format!("{HEADER}0.,-1.995780,-1.996422,-0.019159,0.0,0.0,0.22,-0.\n6184990.9,-1.894468,-1.875399,1.396887,0.21,-0.24,0.2,-0.08\n")).unwrap();
    let out = mpcrl(&["dataset", "inspect", p.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("sparse.csv") && err.contains("split at gaps"),
        "{err}"
    );
    // split at the gap, each segment is short and the file reads
    let out = mpcrl(&["dataset", "inspect", p.to_str().unwrap(), "--split-at-gaps"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every file below `root`, relative, sorted.
fn tree(root: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p.clone());
            }
            out.push(p.strip_prefix(root).unwrap().display().to_string());
        }
    }
    out.sort();
    out
}

#[test]
fn a_valid_bag_under_traversing_names_reads_and_writes_nothing_outside() {
    let root = tempfile::tempdir().unwrap();
    let src = root.path().join("src");
    let bag = write_bag(&src, 8);
    // entry names that climb out of any folder they are extracted to
    let zpath = root.path().join("evil.zip");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&zpath).unwrap());
    let o = zip::write::SimpleFileOptions::default();
    for name in ["metadata.yaml", "bag_0.db3"] {
        z.start_file(format!("../../evil/{name}"), o).unwrap();
        z.write_all(&std::fs::read(bag.join(name)).unwrap())
            .unwrap();
    }
    z.finish().unwrap();
    // fresh working and temporary folders two levels down: `../../evil` from either is root/evil
    let (work, tmp) = (root.path().join("w/a"), root.path().join("t/a"));
    std::fs::create_dir_all(&work).unwrap();
    std::fs::create_dir_all(&tmp).unwrap();
    let before = tree(root.path());
    let out = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(["dataset", "inspect", zpath.to_str().unwrap(), "--json"])
        .current_dir(&work)
        .env("TMPDIR", &tmp)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["samples"], 8, "the valid bag was read");
    assert!(!root.path().join("evil").exists());
    assert_eq!(tree(root.path()), before, "files appeared or vanished");
}

#[test]
fn a_truncated_real_bag_zip_and_a_zip_over_the_entry_limit_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    if let Some(real) = common::shared(
        "datasets/turtlebot3/raw/Danivfr__IR2121/Teleoperation/scripts/rosbag2_2025_09_24-16_18_01 vuelta tocha.zip",
    ) {
        let bytes = std::fs::read(&real).unwrap();
        let cut = dir.path().join("cut.zip");
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        common::inspect_refuses(&cut, &["cut.zip", "zip"]);
    }
    // 10 001 entries: one over the limit of 10 000
    let many = dir.path().join("many.zip");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&many).unwrap());
    let o = zip::write::SimpleFileOptions::default();
    z.start_file("b/metadata.yaml", o).unwrap();
    for i in 0..10_000 {
        z.start_file(format!("b/f{i}"), o).unwrap();
    }
    z.finish().unwrap();
    common::inspect_refuses(&many, &["many.zip", "10001 entries (limit 10000)"]);
    // a stored entry whose declared size is one byte short of its data
    let bag = write_bag(dir.path(), 5);
    let short = dir.path().join("short.zip");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&short).unwrap());
    let o =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for name in ["metadata.yaml", "bag_0.db3"] {
        z.start_file(format!("b/{name}"), o).unwrap();
        z.write_all(&std::fs::read(bag.join(name)).unwrap())
            .unwrap();
    }
    z.finish().unwrap();
    let mut bytes = std::fs::read(&short).unwrap();
    let db3 = std::fs::metadata(bag.join("bag_0.db3")).unwrap().len() as u32;
    // the uncompressed-size fields of the db3 entry: local header (+22), central directory (+24)
    let mut patched = 0;
    for (sig, off) in [
        ([0x50, 0x4b, 0x03, 0x04], 22),
        ([0x50, 0x4b, 0x01, 0x02], 24),
    ] {
        let mut i = 0;
        while i + off + 4 <= bytes.len() {
            if bytes[i..i + 4] == sig
                && u32::from_le_bytes(bytes[i + off..i + off + 4].try_into().unwrap()) == db3
            {
                bytes[i + off..i + off + 4].copy_from_slice(&(db3 - 1).to_le_bytes());
                patched += 1;
            }
            i += 1;
        }
    }
    assert_eq!(patched, 2);
    std::fs::write(&short, &bytes).unwrap();
    common::inspect_refuses(&short, &["short.zip", "bag_0.db3"]);
}

#[test]
fn time_going_backwards_at_more_than_5_percent_of_steps_refuses_the_file() {
    // 101 samples = 100 steps; swapping two neighbouring rows makes exactly one backward step
    let with_swaps = |swaps: &[usize]| {
        let text = csv_rows(101);
        let mut lines: Vec<&str> = text.lines().collect();
        for &k in swaps {
            lines.swap(1 + k, 2 + k); // +1: the header
        }
        lines.join("\n") + "\n"
    };
    let dir = tempfile::tempdir().unwrap();
    let five = dir.path().join("five.csv");
    std::fs::write(&five, with_swaps(&[10, 25, 40, 55, 70])).unwrap();
    // 5 of 100 is not more than 5 %: read, with the backward steps as findings
    let (_, tr) = load(&five, &LoadOptions::default()).unwrap();
    assert_eq!(tr.len(), 101);
    let six = dir.path().join("six.csv");
    std::fs::write(&six, with_swaps(&[10, 25, 40, 55, 70, 85])).unwrap();
    common::inspect_refuses(&six, &["six.csv", "goes backwards at 6 of 100 steps"]);
}

/// A bag whose entries declare more than 4 GiB in total is refused before anything is
/// extracted beyond the limit, naming it: a valid bag plus a second stored `.db3` entry whose
/// size fields (local header and central directory) are patched to 0xFFFFFFF0 bytes (4 GiB − 16)
/// while it holds 64 (no 4 GiB file is written). Stored entries expand 1×, so only the size
/// limit can refuse it.
#[test]
fn a_bag_declaring_more_than_4_gib_is_refused_naming_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let bag = write_bag(dir.path(), 5);
    let big = dir.path().join("big.zip");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&big).unwrap());
    let o =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for name in ["metadata.yaml", "bag_0.db3"] {
        z.start_file(format!("b/{name}"), o).unwrap();
        z.write_all(&std::fs::read(bag.join(name)).unwrap())
            .unwrap();
    }
    z.start_file("b/bag_1.db3", o).unwrap();
    z.write_all(&[0u8; 64]).unwrap();
    z.finish().unwrap();
    let mut bytes = std::fs::read(&big).unwrap();
    let name = b"b/bag_1.db3";
    // (signature, offset of the compressed size, offset of the file name) per header kind
    let mut patched = 0;
    for (sig, sizes, name_at) in [
        ([0x50, 0x4b, 0x03, 0x04], 18, 30),
        ([0x50, 0x4b, 0x01, 0x02], 20, 46),
    ] {
        let mut i = 0;
        while i + name_at + name.len() <= bytes.len() {
            if bytes[i..i + 4] == sig && &bytes[i + name_at..i + name_at + name.len()] == name {
                for off in [sizes, sizes + 4] {
                    bytes[i + off..i + off + 4].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
                }
                patched += 1;
            }
            i += 1;
        }
    }
    assert_eq!(patched, 2, "both headers of the second entry");
    std::fs::write(&big, &bytes).unwrap();
    common::inspect_refuses(&big, &["big.zip", "more than 4294967296 bytes"]);
}

/// The time-order rule holds for bags as for text files (issue 12, class 8): header stamps that
/// run backwards at more than 5 % of the steps refuse the bag, naming the count; a few backward
/// steps (here 1 of 39) load, as quality findings.
#[test]
fn a_bag_whose_stamps_run_backwards_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let back = write_bag_stamped(&dir.path().join("back"), 40, |k| 40 - k as i64);
    common::inspect_refuses(
        &back,
        &["time is not sorted", "backwards at 39 of 39 steps"],
    );
    let few = write_bag_stamped(&dir.path().join("few"), 40, |k| match k {
        20 => 18,
        k => k as i64,
    });
    let (_, tr) = load(&few, &LoadOptions::default()).unwrap();
    assert_eq!(tr.len(), 40);
}

/// Special files as input (issue 12, class 9): a FIFO given as a recording, an experiment, an
/// episode file or a problem file, and /dev/zero as a recording, are refused at once, naming
/// what they are; nothing blocks (each command is killed, failing the test, after 30 s).
#[cfg(unix)]
#[test]
fn special_files_as_input_are_refused_without_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("input.fifo");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let f = fifo.to_str().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (&["dataset", "inspect", f], "a FIFO"),
        (&["dataset", "inspect", "/dev/zero"], "a character device"),
        (&["run", "--config", f, "--out", "unused"], "a FIFO"),
        (&["episode", "--config", f], "a FIFO"),
        (&["solve", "--problem", f, "--backend", "sqp"], "a FIFO"),
    ];
    for (args, needle) in cases {
        let mut child = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
            .args(args)
            .current_dir(dir.path())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = std::time::Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if t0.elapsed() > std::time::Duration::from_secs(30) {
                child.kill().unwrap();
                panic!("{args:?} blocked");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        let mut err = String::new();
        use std::io::Read;
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        assert!(!status.success(), "{args:?} was accepted");
        assert!(
            err.contains(needle) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
    }
    assert!(!dir.path().join("unused").exists());
}

/// Two bags of one name in different folders are told apart by their path, `--member all` reads
/// each once, and a file merely ending in `metadata.yaml` is no bag.
#[test]
fn bags_of_one_name_in_two_folders_are_picked_by_path() {
    let dir = tempfile::tempdir().unwrap();
    let a = write_bag(&dir.path().join("a"), 20);
    let b = write_bag(&dir.path().join("b"), 30);
    let zpath = dir.path().join("two.zip");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&zpath).unwrap());
    let o = zip::write::SimpleFileOptions::default();
    for (folder, bag) in [("a/run", &a), ("b/run", &b)] {
        for name in ["metadata.yaml", "bag_0.db3"] {
            z.start_file(format!("{folder}/{name}"), o).unwrap();
            z.write_all(&std::fs::read(bag.join(name)).unwrap())
                .unwrap();
        }
    }
    z.start_file("notes/old_metadata.yaml", o).unwrap();
    z.write_all(b"not a bag\n").unwrap();
    z.finish().unwrap();
    let zs = zpath.to_str().unwrap();
    let out = mpcrl(&["dataset", "inspect", zs, "--member", "all", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let got: Vec<(String, u64)> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            let s = i["source"].as_str().unwrap();
            (
                s.rsplit_once('#').unwrap().1.to_string(),
                i["samples"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(got, [("a/run".to_string(), 20), ("b/run".to_string(), 30)]);
    let out = mpcrl(&["dataset", "inspect", zs, "--member", "run"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("names 2 bags") && err.contains("a/run, b/run"),
        "{err}"
    );
    let (_, tr) = load(
        &zpath,
        &LoadOptions {
            member: Some("b/run".into()),
            ..LoadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(tr.len(), 30);
}

/// A zip holding two entries of one name (the central directory and local headers renamed in
/// place: the zip crate's writer refuses duplicates) is refused, naming the entry, not read with
/// one of the two picked silently.
#[test]
fn a_zip_with_duplicate_entry_names_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bag = common::bags::write_bag(dir.path(), 20);
    let zpath = dir.path().join("dup.zip");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&zpath).unwrap());
    let o = zip::write::SimpleFileOptions::default();
    let db = std::fs::read(bag.join("bag_0.db3")).unwrap();
    z.start_file("bag/metadata.yaml", o).unwrap();
    z.write_all(&std::fs::read(bag.join("metadata.yaml")).unwrap())
        .unwrap();
    z.start_file("bag/bag_0.db3", o).unwrap();
    z.write_all(&db).unwrap();
    z.start_file("bag/bag_9.db3", o).unwrap();
    z.write_all(&db).unwrap();
    z.finish().unwrap();
    // the reader reads the intact zip
    assert!(load(&zpath, &LoadOptions::default()).is_ok());
    let mut bytes = std::fs::read(&zpath).unwrap();
    let (from, to) = (b"bag/bag_9.db3", b"bag/bag_0.db3");
    let mut renamed = 0;
    for i in 0..bytes.len() - from.len() {
        if &bytes[i..i + from.len()] == from {
            bytes[i..i + from.len()].copy_from_slice(to);
            renamed += 1;
        }
    }
    assert_eq!(renamed, 2, "a local header and a central-directory entry");
    std::fs::write(&zpath, &bytes).unwrap();
    let out = mpcrl(&["dataset", "inspect", zpath.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && !err.contains("panicked"), "{err}");
    assert!(
        err.contains("dup.zip") && err.contains("two entries named \"bag/bag_0.db3\""),
        "{err}"
    );
}
