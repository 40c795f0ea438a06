//! The zip's central directory read by hand, for what the zip crate's index hides: two entries
//! of one name (its index keeps one of them).

use std::path::Path;

/// A name held by two entries of the zip's central directory, when its end record declares more
/// entries than the archive's `distinct` names. Reads the end record (in the last 64 KiB) and
/// walks the directory's headers, bounded by the declared count; a zip64 directory or a
/// malformed one is left to the zip reader (None).
pub(super) fn duplicate_entry(zip_path: &Path, distinct: usize) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(zip_path).ok()?;
    let len = f.metadata().ok()?.len();
    let tail = len.min(65_557);
    f.seek(SeekFrom::Start(len - tail)).ok()?;
    let mut buf = Vec::with_capacity(tail as usize);
    f.by_ref().take(tail).read_to_end(&mut buf).ok()?;
    let eocd = buf.windows(4).rposition(|w| w == b"PK\x05\x06")?;
    let e = buf.get(eocd..eocd + 22)?;
    let u16_at = |b: &[u8], i: usize| u16::from_le_bytes([b[i], b[i + 1]]) as usize;
    let u32_at = |b: &[u8], i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let declared = u16_at(e, 10);
    let (size, offset) = (u32_at(e, 12), u32_at(e, 16));
    if declared == 0xFFFF || offset == u32::MAX || declared <= distinct {
        return None;
    }
    f.seek(SeekFrom::Start(u64::from(offset))).ok()?;
    let mut cd = Vec::new();
    f.take(u64::from(size)).read_to_end(&mut cd).ok()?;
    let mut seen = std::collections::HashSet::new();
    let mut at = 0;
    for _ in 0..declared {
        let h = cd.get(at..at + 46)?;
        if &h[..4] != b"PK\x01\x02" {
            return None;
        }
        let (n, x, c) = (u16_at(h, 28), u16_at(h, 30), u16_at(h, 32));
        let name = String::from_utf8_lossy(cd.get(at + 46..at + 46 + n)?).into_owned();
        if !seen.insert(name.clone()) {
            return Some(name);
        }
        at += 46 + n + x + c;
    }
    None
}
