//! What a result depends on besides its settings: the machine and build ([`Environment`]) and
//! the input files, each with its sha256 ([`Provenance`]).

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::input::InputError;

/// The machine and build.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Environment {
    /// mpcrl version.
    pub mpcrl_version: String,
    /// Git commit of the working tree, if known (`-dirty` with uncommitted changes).
    pub git_commit: String,
    /// Versions of the solver crates (from Cargo.lock).
    pub solver_crates: BTreeMap<String, String>,
    /// CPU model.
    pub cpu_model: String,
    /// Logical cores.
    pub cores: usize,
    /// Operating system.
    pub os: String,
    /// Parallel episodes of this run.
    pub jobs: usize,
    /// Creation time (RFC 3339, UTC).
    pub created: String,
    /// Versions of the external peers a bench ran (CasADi, Python, …; empty otherwise).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub peers: BTreeMap<String, String>,
}

const CARGO_LOCK: &str = include_str!("../Cargo.lock");

fn crate_versions() -> BTreeMap<String, String> {
    let wanted = [
        "clarabel",
        "argmin",
        "argmin-math",
        "nalgebra",
        "optimization_engine",
    ];
    let mut out = BTreeMap::new();
    let mut name: Option<&str> = None;
    for line in CARGO_LOCK.lines() {
        if let Some(n) = line.strip_prefix("name = ") {
            name = Some(n.trim_matches('"'));
        } else if let (Some(v), Some(n)) = (line.strip_prefix("version = "), name) {
            if wanted.contains(&n) {
                out.entry(n.to_string())
                    .or_insert_with(|| v.trim_matches('"').to_string());
            }
            name = None;
        }
    }
    out
}

/// The environment of this process.
pub fn environment(jobs: usize) -> Environment {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .ok()
            .filter(|o| o.status.success())
    };
    let git_commit = git(&["rev-parse", "HEAD"])
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .map(|c| {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|o| !o.stdout.is_empty());
            if dirty {
                format!("{c}-dirty")
            } else {
                c
            }
        })
        .unwrap_or_else(|| "unknown".into());
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    Environment {
        mpcrl_version: env!("CARGO_PKG_VERSION").into(),
        git_commit,
        solver_crates: crate_versions(),
        cpu_model,
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        os: std::env::consts::OS.into(),
        jobs,
        created: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        peers: BTreeMap::new(),
    }
}

/// One input with its digest.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct FileDigest {
    /// The path as given (or `embedded:<name>` for compiled-in data).
    pub path: String,
    /// Lower-case hex sha256 of the bytes read (for a folder: of the sorted list of its files'
    /// names and digests).
    pub sha256: String,
    /// Bytes read.
    pub bytes: u64,
}

/// The inputs a result was computed from.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The experiment file.
    pub experiment: Option<FileDigest>,
    /// Every dataset file read.
    pub datasets: Vec<FileDigest>,
    /// Every problem file read.
    pub problems: Vec<FileDigest>,
}

/// Hex sha256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Lower-case hex of a digest.
fn hex(digest: &[u8]) -> String {
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// The digest of compiled-in bytes.
pub fn digest_bytes(name: &str, bytes: &[u8]) -> FileDigest {
    FileDigest {
        path: name.to_string(),
        sha256: sha256_hex(bytes),
        bytes: bytes.len() as u64,
    }
}

/// The digest of a file, or of a folder's regular files (names and digests, sorted).
pub fn digest_path(path: &Path) -> Result<FileDigest, InputError> {
    let p = path.display().to_string();
    let io = |source| InputError::Io {
        path: p.clone(),
        cause: source,
    };
    if path.is_dir() {
        let mut entries: Vec<(String, String, u64)> = Vec::new();
        for e in std::fs::read_dir(path).map_err(io)? {
            let e = e.map_err(io)?;
            if e.file_type().map_err(io)?.is_file() {
                let (hash, bytes) = hash_file(&e.path()).map_err(io)?;
                entries.push((e.file_name().to_string_lossy().into_owned(), hash, bytes));
            }
        }
        entries.sort();
        let list: String = entries
            .iter()
            .map(|(n, h, _)| format!("{n}\0{h}\n"))
            .collect();
        Ok(FileDigest {
            path: p.clone(),
            sha256: sha256_hex(list.as_bytes()),
            bytes: entries.iter().map(|e| e.2).sum(),
        })
    } else {
        let (sha256, bytes) = hash_file(path).map_err(io)?;
        Ok(FileDigest {
            path: p,
            sha256,
            bytes,
        })
    }
}

/// The sha256 and length of a regular file within [`crate::io::MAX_RECORDING`], read in pieces
/// (a FIFO, a device or an oversized file is refused before it is opened).
fn hash_file(path: &Path) -> std::io::Result<(String, u64)> {
    use std::io::Read;
    crate::io::check_input(path, crate::io::MAX_RECORDING)?;
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((hex(&h.finalize()), n))
}

#[cfg(test)]
mod tests {
    #[test]
    fn sha256_of_abc_is_the_fips_180_example() {
        assert_eq!(
            super::sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
