//! By-hand tests of the `.mcap` reader: the chunk sizes declared before decompressing, and the
//! records and files its errors name.

use super::super::mcap::{declared_chunk_sizes, describe, read, MAX_RECORD};
use super::super::*;

/// A record: opcode, body length, body.
fn record(op: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![op];
    r.extend((body.len() as u64).to_le_bytes());
    r.extend(body);
    r
}

/// A chunk record declaring `size` bytes uncompressed, holding nothing (40 bytes of body).
fn chunk(size: u64) -> Vec<u8> {
    let mut body = vec![0u8; 16];
    body.extend(size.to_le_bytes());
    body.extend([0u8; 4 + 4 + 8]);
    record(0x06, &body)
}

#[test]
fn a_chunk_declaring_more_than_the_limit_is_refused_before_decompressing() {
    let dir = tempfile::tempdir().unwrap();
    let check = |magic: &[u8], parts: &[Vec<u8>]| {
        let f = dir.path().join("a.mcap");
        std::fs::write(&f, [magic.to_vec(), parts.concat()].concat()).unwrap();
        declared_chunk_sizes(&f)
    };
    let magic = MCAP_MAGIC.as_slice();
    let (at, over) = (MAX_RECORD as u64, MAX_RECORD as u64 + 1);
    let header = record(0x01, b"ros2");
    let refused = |byte: usize| {
        Err(format!(
            "the chunk at byte {byte} declares 256 MiB uncompressed (limit 256 MiB): refused \
             before decompressing"
        ))
    };
    assert_eq!(check(magic, &[header.clone(), chunk(at)]), Ok(()));
    assert_eq!(check(magic, &[header.clone(), chunk(over)]), refused(21));
    // every record is visited, the chunks read back to their start
    assert_eq!(
        check(magic, &[chunk(at), chunk(at), chunk(over)]),
        refused(8 + 2 * 49)
    );
    // a chunk body of the times and the size alone is read; a shorter one is not a chunk
    let mut short = vec![0u8; 16];
    short.extend(over.to_le_bytes());
    assert_eq!(check(magic, &[record(0x06, &short)]), refused(8));
    let shorter = record(0x06, &short[..23]);
    assert_eq!(check(magic, &[shorter, chunk(over)]), refused(8 + 9 + 23));
    // nothing after the data end is a chunk, and a file that is not MCAP is not walked
    assert_eq!(check(magic, &[record(0x0F, &[0; 4]), chunk(over)]), Ok(()));
    assert_eq!(check(b"MCAP----", &[header.clone(), chunk(over)]), Ok(()));
    // a record running past the end of the file ends the walk
    let mut cut = record(0x01, &[0; 4]);
    cut[1..9].copy_from_slice(&1000u64.to_le_bytes());
    assert_eq!(check(magic, &[cut.clone(), chunk(over)]), Ok(()));
    // so does one whose length runs past the largest offset, or ends just below it
    for body in [u64::MAX - 12, u64::MAX - 20] {
        cut[1..9].copy_from_slice(&body.to_le_bytes());
        assert_eq!(check(magic, &[cut.clone(), chunk(over)]), Ok(()));
    }
}

#[test]
fn reader_errors_name_the_file_in_a_bag_and_the_message_by_its_record() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("a.mcap");
    let mut w = ::mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(std::fs::File::create(&f).unwrap()))
        .unwrap();
    let schema = w.add_schema(ODOMETRY, "ros2msg", b"").unwrap();
    let channel = w
        .add_channel(schema, "/odom", "cdr", &Default::default())
        .unwrap();
    for (seq, time) in [(0, 5), (1, u64::MAX)] {
        let h = ::mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq,
            log_time: time,
            publish_time: time,
        };
        w.write_to_known_channel(&h, b"x").unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let what = "mcap: message 2: log time 18446744073709551615 ns is out of range";
    let p = f.display().to_string();
    let e = read(&p, &f, &Bounds::DEFAULT).err().unwrap().to_string();
    assert_eq!(e, format!("{p}: {what}"));
    let e = read("bag", &f, &Bounds::DEFAULT).err().unwrap().to_string();
    assert_eq!(e, format!("bag: a.mcap: {what}"));
}

#[test]
fn reader_errors_are_told_in_words_a_user_can_act_on() {
    use ::mcap::McapError as E;
    let crc =
        |what: &str| format!("corrupt {what}: CRC 0x0000abcd does not match the stored 0x00000012");
    let (saved, calculated) = (0x12, 0xabcd);
    let cases = [
        (
            E::BadMagic,
            "not an MCAP file, or its end is missing (bad magic)".to_string(),
        ),
        (
            E::UnexpectedEof,
            "truncated file (it ends inside a record)".to_string(),
        ),
        (
            E::UnexpectedEoc,
            "truncated file (it ends inside a record)".to_string(),
        ),
        (E::BadChunkCrc { saved, calculated }, crc("chunk")),
        (E::BadDataCrc { saved, calculated }, crc("data section")),
        (
            E::BadSummaryCrc { saved, calculated },
            crc("summary section"),
        ),
        (E::BadFooter, E::BadFooter.to_string()),
    ];
    for (e, want) in cases {
        assert_eq!(describe(&e), want);
    }
}
