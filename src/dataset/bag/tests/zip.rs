//! By-hand tests of the zip reader: entry limits, the chosen bag's storage files, expansion and
//! size limits, entries that lie about their size.

use super::super::*;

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
fn two_entries_of_one_name_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let z = dir.path().join("dup.zip");
    // a first entry of 100 kB: the end record is found in the last 64 KiB only
    let big = vec![0u8; 100_000];
    let empty: &[u8] = &[];
    let entries = [
        ("big", &big[..], false),
        ("e0", empty, false),
        ("e1", empty, false),
        ("e2", empty, false),
    ];
    zip_with(&z, &entries);
    assert_eq!(zipdir::duplicate_entry(&z, 4), None);
    // the third entry renamed to the first's name in its local and central headers
    let mut bytes = std::fs::read(&z).unwrap();
    let at: Vec<usize> = (0..bytes.len() - 1)
        .filter(|&i| &bytes[i..i + 2] == b"e2")
        .collect();
    assert_eq!(at.len(), 2);
    for i in at {
        bytes[i + 1] = b'0';
    }
    std::fs::write(&z, &bytes).unwrap();
    assert_eq!(zipdir::duplicate_entry(&z, 3).as_deref(), Some("e0"));
    // as many distinct names as declared entries: nothing to look for
    assert_eq!(zipdir::duplicate_entry(&z, 4), None);
    let e = open_zip(&z).err().unwrap().to_string();
    assert!(
        e.ends_with("zip has two entries named \"e0\": refused (which one is meant is ambiguous)"),
        "{e}"
    );
}

/// A central directory header naming `name`, with `extra` and `comment` bytes after the name,
/// for an entry of 20 MiB (every byte of the size field before the name's length non-zero).
fn central(name: &[u8], extra: usize, comment: usize) -> Vec<u8> {
    let mut h = vec![0u8; 46];
    h[..4].copy_from_slice(b"PK\x01\x02");
    h[24..28].copy_from_slice(&(20u32 << 20 | 0x0101).to_le_bytes());
    for (at, len) in [(28, name.len()), (30, extra), (32, comment)] {
        h[at..at + 2].copy_from_slice(&(len as u16).to_le_bytes());
    }
    h.extend(name);
    h.extend(vec![0xEE; extra]);
    h.extend(vec![0xCC; comment]);
    h
}

#[test]
fn a_duplicate_name_is_found_past_extra_fields_comments_and_long_names() {
    // a directory written by hand: 300 bytes of entries' data, then five headers (one with a
    // 300-byte name, some with extra fields and comments), the last repeating the first's name
    let long = vec![b'n'; 300];
    let headers = [
        central(b"a", 4, 0),
        central(b"b", 0, 5),
        central(&long, 3, 2),
        central(b"c", 0, 0),
        central(b"a", 0, 0),
    ]
    .concat();
    let mut bytes = vec![0u8; 300];
    let offset = bytes.len() as u32;
    bytes.extend(&headers);
    let mut end = vec![0u8; 22];
    end[..4].copy_from_slice(b"PK\x05\x06");
    end[8..10].copy_from_slice(&5u16.to_le_bytes());
    end[10..12].copy_from_slice(&5u16.to_le_bytes());
    end[12..16].copy_from_slice(&(headers.len() as u32).to_le_bytes());
    end[16..20].copy_from_slice(&offset.to_le_bytes());
    bytes.extend(end);
    let dir = tempfile::tempdir().unwrap();
    let z = dir.path().join("hand.zip");
    std::fs::write(&z, &bytes).unwrap();
    assert_eq!(zipdir::duplicate_entry(&z, 4).as_deref(), Some("a"));
    assert_eq!(zipdir::duplicate_entry(&z, 5), None);
}
