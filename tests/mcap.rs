//! MCAP bags (issue 13). The real `.db3` bags of `../shared/datasets/turtlebot3` are converted to
//! MCAP here, by this test's own code (rows read with rusqlite, written with the `mcap` crate's
//! writer), in three packings (a bare chunked zstd `.mcap`, a rosbag2 folder with lz4 chunks, a
//! zip of a folder with no chunks); every sample read from the MCAP must equal the sample read
//! from the `.db3`. Corrupt MCAP (truncated, a bad CRC, a wrong schema or message encoding) is
//! refused with an error naming the file, and the converter `mpcrl dataset convert` is checked
//! against the same reading.

mod common;
use common::mpcrl;

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use mpcrl::dataset::{load, LoadOptions, Trajectory};

/// One topic's stored rows: name, type, and (receive time, CDR bytes) in row order.
type Topic = (String, String, Vec<(i64, Vec<u8>)>);

/// Every topic and message of a `.db3`, read with rusqlite (not through the crate's reader).
fn db3_topics(db: &Path) -> Vec<Topic> {
    let conn =
        rusqlite::Connection::open_with_flags(db, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .unwrap();
    let mut st = conn.prepare("SELECT id, name, type FROM topics").unwrap();
    let topics: Vec<(i64, String, String)> = st
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    topics
        .into_iter()
        .map(|(id, name, ty)| {
            let mut st = conn
                .prepare("SELECT timestamp, data FROM messages WHERE topic_id = ?1 ORDER BY id")
                .unwrap();
            let rows = st
                .query_map([id], |r| Ok((r.get(0)?, r.get(1)?)))
                .unwrap()
                .collect::<Result<_, _>>()
                .unwrap();
            (name, ty, rows)
        })
        .collect()
}

/// How a converted bag is written.
#[derive(Clone, Copy, Debug)]
struct Packing {
    compression: Option<mcap::Compression>,
    chunked: bool,
    schema_encoding: &'static str,
    message_encoding: &'static str,
}

const ZSTD: Packing = Packing {
    compression: Some(mcap::Compression::Zstd),
    chunked: true,
    schema_encoding: "ros2msg",
    message_encoding: "cdr",
};
const LZ4: Packing = Packing {
    compression: Some(mcap::Compression::Lz4),
    ..ZSTD
};
const PLAIN_CHUNKS: Packing = Packing {
    compression: None,
    ..ZSTD
};
const NO_CHUNKS: Packing = Packing {
    compression: None,
    chunked: false,
    ..ZSTD
};

/// Writes `topics` as one MCAP file (every topic, its type as the schema name).
fn write_mcap(path: &Path, topics: &[Topic], how: Packing) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(how.compression)
        .use_chunks(how.chunked)
        .chunk_size(how.chunked.then_some(64 * 1024))
        .create(f)
        .unwrap();
    for (name, ty, rows) in topics {
        let schema = w
            .add_schema(ty, how.schema_encoding, ty.as_bytes())
            .unwrap();
        let ch = w
            .add_channel(schema, name, how.message_encoding, &BTreeMap::new())
            .unwrap();
        for (seq, (t, data)) in rows.iter().enumerate() {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: seq as u32,
                    log_time: *t as u64,
                    publish_time: *t as u64,
                },
                data,
            )
            .unwrap();
        }
    }
    w.finish().unwrap();
}

/// The bags of the shared recordings: each as (label, `.db3` files written to `tmp`).
fn real_bags(root: &Path, tmp: &Path) -> Vec<(String, Vec<PathBuf>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    let mut n = 0;
    while let Some(d) = stack.pop() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for e in entries {
            if e.is_dir() {
                stack.push(e);
            } else if e.extension().is_some_and(|x| x == "db3") {
                out.push((e.display().to_string(), vec![e.clone()]));
            } else if e.extension().is_some_and(|x| x == "zip") {
                // every bag folder in the zip, its .db3 entries extracted here
                let mut z = zip::ZipArchive::new(std::fs::File::open(&e).unwrap()).unwrap();
                let mut by_bag: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
                for i in 0..z.len() {
                    let mut f = z.by_index(i).unwrap();
                    let name = f.name().to_string();
                    if !name.ends_with(".db3") {
                        continue;
                    }
                    let bag = name.rsplit_once('/').map_or("", |(b, _)| b).to_string();
                    n += 1;
                    let target = tmp.join(format!("x{n}.db3"));
                    let mut bytes = Vec::new();
                    f.read_to_end(&mut bytes).unwrap();
                    std::fs::write(&target, bytes).unwrap();
                    by_bag.entry(bag).or_default().push(target);
                }
                for (bag, mut files) in by_bag {
                    files.sort();
                    let member = bag.rsplit('/').next().unwrap_or(&bag).to_string();
                    out.push((format!("{}#{member}", e.display()), files));
                }
            }
        }
    }
    out
}

/// The trajectory without its source (which names the file read).
fn samples(mut tr: Trajectory) -> Trajectory {
    tr.source.clear();
    tr
}

#[test]
fn real_bags_converted_to_mcap_read_sample_for_sample_as_their_db3() {
    let Some(root) = common::shared("datasets/turtlebot3/raw") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let bags = real_bags(&root, tmp.path());
    // the curators' index: every bag recording (raw file a zip or a .db3) and its sample count
    let index = root.join("../csv/index.csv");
    let mut rdr = csv::Reader::from_path(&index).unwrap();
    let h = rdr.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    let (raw, n) = (col("raw"), col("samples"));
    let listed: Vec<u64> = rdr
        .records()
        .map(|r| r.unwrap())
        .filter(|r| r[raw].contains(".zip") || r[raw].contains(".db3"))
        .map(|r| r[n].parse().unwrap())
        .collect();
    assert_eq!(bags.len(), listed.len(), "bags found vs the index");
    let mut compared = 0usize;
    for (k, (label, dbs)) in bags.iter().enumerate() {
        // the reference: the .db3 files as one rosbag2 folder, read by the sqlite3 reader
        let folder = tmp.path().join(format!("db3-{k}"));
        std::fs::create_dir(&folder).unwrap();
        std::fs::write(
            folder.join("metadata.yaml"),
            "storage_identifier: sqlite3\n",
        )
        .unwrap();
        for (i, db) in dbs.iter().enumerate() {
            std::fs::copy(db, folder.join(format!("bag_{i}.db3"))).unwrap();
        }
        let (_, reference) = load(&folder, &LoadOptions::default()).unwrap();
        let topics: Vec<Vec<Topic>> = dbs.iter().map(|d| db3_topics(d)).collect();

        // (a) a bare .mcap, zstd chunks (one storage file only: bags here have one each)
        if topics.len() == 1 {
            let bare = tmp.path().join(format!("bare-{k}.mcap"));
            write_mcap(&bare, &topics[0], ZSTD);
            let (_, tr) = load(&bare, &LoadOptions::default()).unwrap();
            assert_eq!(samples(tr), samples(reference.clone()), "{label} (zstd)");
        }
        // (b) a rosbag2 folder in the MCAP storage, lz4 chunks, one .mcap per .db3
        let mf = tmp.path().join(format!("mcap-{k}"));
        std::fs::create_dir(&mf).unwrap();
        std::fs::write(mf.join("metadata.yaml"), "storage_identifier: mcap\n").unwrap();
        for (i, t) in topics.iter().enumerate() {
            write_mcap(&mf.join(format!("bag_{i}.mcap")), t, LZ4);
        }
        let (_, tr) = load(&mf, &LoadOptions::default()).unwrap();
        assert_eq!(
            samples(tr),
            samples(reference.clone()),
            "{label} (lz4 folder)"
        );
        // (c) that folder without chunks, zipped
        for (i, t) in topics.iter().enumerate() {
            write_mcap(&mf.join(format!("bag_{i}.mcap")), t, NO_CHUNKS);
        }
        let zpath = tmp.path().join(format!("mcap-{k}.zip"));
        let mut z = zip::ZipWriter::new(std::fs::File::create(&zpath).unwrap());
        let o = zip::write::SimpleFileOptions::default();
        let mut names: Vec<String> = std::fs::read_dir(&mf)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        names.sort();
        for name in names {
            z.start_file(format!("run/{name}"), o).unwrap();
            z.write_all(&std::fs::read(mf.join(&name)).unwrap())
                .unwrap();
        }
        z.finish().unwrap();
        let (_, tr) = load(&zpath, &LoadOptions::default()).unwrap();
        assert!(tr.source.ends_with("#run"), "{}", tr.source);
        assert_eq!(samples(tr), samples(reference.clone()), "{label} (zip)");
        compared += reference.len();
    }
    assert_eq!(
        compared as u64,
        listed.iter().sum::<u64>(),
        "samples compared vs the index"
    );
}

#[test]
fn commands_read_from_mcap_as_from_db3() {
    // the shared bags hold no /cmd_vel: a bag made here does, and its MCAP form must agree
    let tmp = tempfile::tempdir().unwrap();
    let bag = common::bags::write_bag(tmp.path(), 30);
    let (_, reference) = load(&bag, &LoadOptions::default()).unwrap();
    assert!(reference.cmd.is_some());
    let topics = db3_topics(&bag.join("bag_0.db3"));
    for how in [ZSTD, LZ4, PLAIN_CHUNKS, NO_CHUNKS] {
        let f = tmp.path().join("made.mcap");
        write_mcap(&f, &topics, how);
        let (_, tr) = load(&f, &LoadOptions::default()).unwrap();
        assert_eq!(samples(tr), samples(reference.clone()), "{how:?}");
    }
    // /odom split over two channels (as a recorder restarted mid-run writes it): read as one
    let f = tmp.path().join("split.mcap");
    let mut w = mcap::WriteOptions::new()
        .create(std::io::BufWriter::new(std::fs::File::create(&f).unwrap()))
        .unwrap();
    for (name, ty, rows) in &topics {
        let schema = w.add_schema(ty, "ros2msg", ty.as_bytes()).unwrap();
        let chans: Vec<u16> = (0..2)
            .map(|k| {
                let meta = BTreeMap::from([("part".to_string(), k.to_string())]);
                w.add_channel(schema, name, "cdr", &meta).unwrap()
            })
            .collect();
        assert_ne!(chans[0], chans[1]);
        for (seq, (t, data)) in rows.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: chans[seq % 2],
                sequence: seq as u32,
                log_time: *t as u64,
                publish_time: *t as u64,
            };
            w.write_to_known_channel(&header, data).unwrap();
        }
    }
    w.finish().unwrap();
    drop(w);
    let (_, tr) = load(&f, &LoadOptions::default()).unwrap();
    assert_eq!(samples(tr), samples(reference.clone()), "two channels");
}

/// The position of the first occurrence of `needle` in `hay`.
fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

#[test]
fn corrupt_mcap_is_refused_clearly() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = common::bags::write_bag(tmp.path(), 200);
    let topics = db3_topics(&bag.join("bag_0.db3"));
    let odom = &topics.iter().find(|t| t.0 == "/odom").unwrap().2;
    let write = |name: &str, how: Packing| {
        let f = tmp.path().join(name);
        write_mcap(&f, &topics, how);
        f
    };
    // truncated: the file cut inside its data
    let good = write("good.mcap", ZSTD);
    let bytes = std::fs::read(&good).unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).unwrap();
    common::inspect_refuses(&cut, &["cut.mcap", "truncated"]);
    // only the end magic missing
    let no_end = tmp.path().join("noend.mcap");
    std::fs::write(&no_end, &bytes[..bytes.len() - 4]).unwrap();
    common::inspect_refuses(&no_end, &["noend.mcap", "mcap: truncated"]);

    // a bad CRC: one bit of one odometry message's x flipped inside an uncompressed chunk
    let plain = std::fs::read(write("plain.mcap", PLAIN_CHUNKS)).unwrap();
    let at = find(&plain, &odom[77].1).unwrap() + 60;
    let mut bad = plain.clone();
    bad[at] ^= 0x01;
    let f = tmp.path().join("badcrc.mcap");
    std::fs::write(&f, &bad).unwrap();
    common::inspect_refuses(&f, &["badcrc.mcap", "corrupt chunk", "CRC"]);
    // the same flip with no chunks: the data section's CRC catches it
    let flat = std::fs::read(write("flat.mcap", NO_CHUNKS)).unwrap();
    let at = find(&flat, &odom[77].1).unwrap() + 60;
    let mut bad = flat.clone();
    bad[at] ^= 0x01;
    let f = tmp.path().join("baddata.mcap");
    std::fs::write(&f, &bad).unwrap();
    common::inspect_refuses(&f, &["baddata.mcap", "corrupt data section", "CRC"]);
    // a flipped byte inside a zstd chunk: refused, whichever check sees it first
    let mut bad = bytes.clone();
    let mid = bytes.len() / 3;
    bad[mid] ^= 0xff;
    let f = tmp.path().join("badzstd.mcap");
    std::fs::write(&f, &bad).unwrap();
    let out = mpcrl(&["dataset", "inspect", f.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && !err.contains("panicked"), "{err}");
    assert!(
        err.contains("badzstd.mcap: mcap:")
            && [
                "CRC",
                "zstd",
                "truncated",
                "decompress",
                "Unknown frame",
                "corrupt"
            ]
            .iter()
            .any(|r| err.contains(r)),
        "no reason given: {err}"
    );

    // wrong schema encoding, wrong message encoding: refused naming the channel
    let f = write(
        "jsonschema.mcap",
        Packing {
            schema_encoding: "jsonschema",
            ..ZSTD
        },
    );
    common::inspect_refuses(
        &f,
        &["jsonschema.mcap", "`/odom`", "schema encoding `jsonschema`"],
    );
    let f = write(
        "json.mcap",
        Packing {
            message_encoding: "json",
            ..ZSTD
        },
    );
    common::inspect_refuses(&f, &["json.mcap", "`/odom`", "message encoding `json`"]);
    // the unchanged file reads
    assert_eq!(load(&good, &LoadOptions::default()).unwrap().1.len(), 200);
}

#[test]
fn the_converter_writes_what_the_db3_holds() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = common::bags::write_bag(tmp.path(), 40);
    let (_, reference) = load(&bag, &LoadOptions::default()).unwrap();
    let topics = db3_topics(&bag.join("bag_0.db3"));
    for (compression, chunk) in [("zstd", "4096"), ("lz4", "4096"), ("none", "0")] {
        let f = tmp.path().join(format!("conv-{compression}.mcap"));
        let out = mpcrl(&[
            "dataset",
            "convert",
            bag.to_str().unwrap(),
            "--to",
            f.to_str().unwrap(),
            "--compression",
            compression,
            "--chunk-size",
            chunk,
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // read back with the crate's own reader: the CDR bytes and times of the .db3, per topic
        let bytes = std::fs::read(&f).unwrap();
        let mut got: BTreeMap<String, Vec<(i64, Vec<u8>)>> = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(m.channel.message_encoding, "cdr");
            let s = m.channel.schema.as_ref().unwrap();
            assert_eq!(s.encoding, "ros2msg");
            assert!(!s.data.is_empty());
            got.entry(m.channel.topic.clone())
                .or_default()
                .push((m.log_time as i64, m.data.into_owned()));
        }
        for (name, _, rows) in &topics {
            assert_eq!(got.get(name), Some(rows), "{name} ({compression})");
        }
        let (_, tr) = load(&f, &LoadOptions::default()).unwrap();
        assert_eq!(samples(tr), samples(reference.clone()), "{compression}");
    }
}

/// A chunk whose header declares an absurd uncompressed size (a forged `uncompressed_size`
/// field; its compressed bytes are a small valid chunk) is refused by the declared size, naming
/// the limit, before anything is decompressed; the same file with the true size reads.
#[test]
fn a_chunk_declaring_more_than_the_limit_is_refused_before_decompressing() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = common::bags::write_bag(tmp.path(), 200);
    let topics = db3_topics(&bag.join("bag_0.db3"));
    let good = tmp.path().join("good.mcap");
    write_mcap(&good, &topics, ZSTD);
    let bytes = std::fs::read(&good).unwrap();
    // walk the top-level records to the first chunk (opcode 0x06)
    let mut at = 8;
    while bytes[at] != 0x06 {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        at += 9 + len;
    }
    let size_at = at + 9 + 16;
    let declared = u64::from_le_bytes(bytes[size_at..size_at + 8].try_into().unwrap());
    assert!(declared > 0 && declared < 256 << 20, "{declared}");
    let mut forged = bytes.clone();
    forged[size_at..size_at + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    let f = tmp.path().join("huge.mcap");
    std::fs::write(&f, &forged).unwrap();
    common::inspect_refuses(
        &f,
        &[
            "huge.mcap",
            &format!("the chunk at byte {at} declares 1048576 MiB uncompressed"),
            "limit 256 MiB",
            "before decompressing",
        ],
    );
    // just over the limit is refused too
    forged[size_at..size_at + 8].copy_from_slice(&((256u64 << 20) + 1).to_le_bytes());
    std::fs::write(&f, &forged).unwrap();
    common::inspect_refuses(&f, &["huge.mcap", "declares 256 MiB uncompressed"]);
    let out = mpcrl(&["dataset", "inspect", good.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
