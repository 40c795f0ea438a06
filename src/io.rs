//! Safe output writing, below every module that writes: a reader never sees a half-written file,
//! and nothing but a regular file is ever replaced.
//!
//! An output path is classified first ([`output_target`]): a missing path or a regular file is
//! written through a temporary file in the same folder and a rename; a FIFO or a character
//! device (a pipe, `/dev/null`, a terminal) is written straight into, since renaming over it
//! would replace the special file itself (as root, `/dev/null`); anything else (a folder, a
//! socket, a block device) is refused with an error naming the path. A symbolic link is
//! followed and its target classified.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Largest text input (experiment, episode and problem files, critics, oracle cases): 64 MiB.
pub const MAX_TEXT_INPUT: u64 = 64 << 20;
/// Largest recording file (a CSV, a `.db3`, a zip of a bag): 8 GiB.
pub const MAX_RECORDING: u64 = 8 << 30;

/// Checks that `path` (a symbolic link is followed) is a regular file of at most `max` bytes,
/// before anything opens it: a FIFO would block the open forever and a character device such as
/// `/dev/zero` would be read until memory runs out. The error names what the path is, or its
/// size and the limit.
pub fn check_input(path: &Path, max: u64) -> std::io::Result<()> {
    let meta = std::fs::metadata(path)?;
    let ft = meta.file_type();
    if ft.is_file() {
        if meta.len() > max {
            return Err(std::io::Error::other(format!(
                "is {} bytes, more than the limit of {max} bytes for this input",
                meta.len()
            )));
        }
        return Ok(());
    }
    let what = if ft.is_dir() {
        "a folder"
    } else {
        #[cfg(unix)]
        {
            use std::os::unix::fs::FileTypeExt;
            if ft.is_fifo() {
                "a FIFO"
            } else if ft.is_char_device() {
                "a character device"
            } else if ft.is_block_device() {
                "a block device"
            } else if ft.is_socket() {
                "a socket"
            } else {
                "not a regular file"
            }
        }
        #[cfg(not(unix))]
        {
            "not a regular file"
        }
    };
    Err(std::io::Error::other(format!(
        "is {what}; an input must be a regular file"
    )))
}

/// [`check_input`], then the whole file as text.
pub fn read_text_input(path: &Path, max: u64) -> std::io::Result<String> {
    check_input(path, max)?;
    std::fs::read_to_string(path)
}

/// How an output path may be written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum OutputTarget {
    /// Missing or a regular file: write a temporary file beside it and rename it over the path
    /// (the path given, or the resolved target of a symbolic link).
    Replace(PathBuf),
    /// A FIFO or a character device: open it and write into it.
    Stream(PathBuf),
}

/// Classifies `path` as an output (see the module documentation).
pub fn output_target(path: &Path) -> std::io::Result<OutputTarget> {
    let refuse = |what: &str| {
        std::io::Error::other(format!(
            "{}: is {what}; an output must be a regular file, a FIFO or a character device",
            path.display()
        ))
    };
    let link = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok(OutputTarget::Replace(path.to_path_buf()))
        }
        Err(e) => return Err(e),
    };
    let (resolved, meta) = if link.file_type().is_symlink() {
        match std::fs::canonicalize(path) {
            Ok(t) => {
                let m = std::fs::metadata(&t)?;
                (t, m)
            }
            // a dangling link: its target does not exist yet; replacing the link is the write
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Ok(OutputTarget::Replace(path.to_path_buf()))
            }
            Err(e) => return Err(e),
        }
    } else {
        (path.to_path_buf(), link)
    };
    let ft = meta.file_type();
    if ft.is_file() {
        return Ok(OutputTarget::Replace(resolved));
    }
    if ft.is_dir() {
        return Err(refuse("a folder"));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() || ft.is_char_device() {
            return Ok(OutputTarget::Stream(resolved));
        }
        if ft.is_socket() {
            return Err(refuse("a socket"));
        }
        if ft.is_block_device() {
            return Err(refuse("a block device"));
        }
    }
    Err(refuse("not a regular file"))
}

/// Opens a [`OutputTarget::Stream`] path for writing (no truncation, no creation).
pub fn open_stream(path: &Path) -> std::io::Result<std::fs::File> {
    std::fs::OpenOptions::new().write(true).open(path)
}

/// The folder a temporary file for `path` goes to.
pub fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// This machine's tag in temporary names: `h` and the host name's letters and digits (at most
/// 32), so that shards on several machines writing to one shared folder tell their
/// temporaries apart.
pub fn host_tag() -> String {
    static TAG: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TAG.get_or_init(|| {
        let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .ok()
            .or_else(|| std::env::var("HOSTNAME").ok())
            .unwrap_or_default();
        let clean: String = name
            .chars()
            .filter(char::is_ascii_alphanumeric)
            .take(32)
            .collect();
        format!("h{clean}")
    })
    .clone()
}

/// The prefix of this process's temporary files: `.mpcrl-tmp-<host tag>-<pid>-`. Only files with
/// a prefix of this form, of this machine, whose process is gone are ever removed
/// ([`remove_stale_temporaries`]).
pub fn temp_prefix() -> String {
    format!(".mpcrl-tmp-{}-{}-", host_tag(), std::process::id())
}

/// A temporary file in `dir` named with [`temp_prefix`].
pub fn temp_in(dir: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    tempfile::Builder::new()
        .prefix(&temp_prefix())
        .tempfile_in(dir)
}

/// Whether process `pid` is running (Linux: `/proc/<pid>` exists; elsewhere assumed running, so
/// nothing is removed).
fn alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        true
    }
}

/// Removes, from `dir`, the temporary files that a process of mpcrl provably left: named
/// `.mpcrl-tmp-<host tag>-<pid>-…` with this machine's tag and a `pid` that is no longer running
/// (or, as earlier versions named them, `.mpcrl-tmp-<pid>-…`). A user's own files, other
/// programs' `.tmp…` files, the in-flight files of another mpcrl process writing to the same
/// folder and those of another machine sharing it are left alone. Returns how many were removed.
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let host = host_tag();
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let Some(rest) = name.strip_prefix(".mpcrl-tmp-") else {
            continue;
        };
        let mut parts = rest.split('-');
        let first = parts.next().unwrap_or("");
        let pid = if first.starts_with('h') {
            // another machine's temporary: its pid says nothing here
            if first != host {
                continue;
            }
            parts.next()
        } else {
            Some(first)
        };
        let Some(pid) = pid.and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        let regular = e.file_type().is_ok_and(|t| t.is_file());
        if regular
            && pid != std::process::id()
            && !alive(pid)
            && std::fs::remove_file(e.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// A set of output files written into one folder through [`write_atomic`], each error naming
/// its file; `paths` are those written so far.
pub struct Outputs {
    dir: PathBuf,
    /// The files written, in order.
    pub paths: Vec<PathBuf>,
}

impl Outputs {
    /// Files to go into `dir`.
    pub fn into_dir(dir: &Path) -> Self {
        Outputs {
            dir: dir.to_path_buf(),
            paths: Vec::new(),
        }
    }

    /// Writes `bytes` as `dir/name`.
    pub fn put(&mut self, name: &str, bytes: &[u8]) -> Result<(), String> {
        let path = self.dir.join(name);
        write_atomic(&path, bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        self.paths.push(path);
        Ok(())
    }
}

/// Writes `bytes` to `path`: through a temporary file in the same folder and a rename, so that
/// a reader never sees a half-written file, or straight into a FIFO or character device; any
/// other kind of path is refused ([`output_target`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let target = match output_target(path)? {
        OutputTarget::Stream(p) => {
            let mut f = open_stream(&p)?;
            f.write_all(bytes)?;
            return f.flush();
        }
        OutputTarget::Replace(p) => p,
    };
    let dir = folder_of(&target);
    std::fs::create_dir_all(dir)?;
    let mut tmp = temp_in(dir)?;
    tmp.write_all(bytes)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.as_file().sync_all()?;
    tmp.persist(&target).map_err(|e| e.error)?;
    Ok(())
}

/// The most files of an input folder compared with an output by [`refuse_over_input`].
pub const MAX_COMPARED_FILES: usize = 10_000;

/// Refuses to write `output` when it is, by identity (device and inode, links followed), one of
/// the `inputs` the command read (an input folder included), or a file directly inside an input
/// folder: writing would
/// destroy what was read (`dataset convert A --to A`, `critic fit -o` over its recording). A
/// missing output cannot be an input. The error names both paths.
pub fn refuse_over_input(output: &Path, inputs: &[&Path]) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let Ok(out) = std::fs::metadata(output) else {
            return Ok(());
        };
        let id = |m: &std::fs::Metadata| (m.dev(), m.ino());
        let target = id(&out);
        for input in inputs {
            let Ok(m) = std::fs::metadata(input) else {
                continue;
            };
            let hit = if m.is_dir() {
                // the folder itself (an output folder that is an input folder), or a file in it
                id(&m) == target
                    || std::fs::read_dir(input).ok().is_some_and(|rd| {
                        rd.take(MAX_COMPARED_FILES)
                            .filter_map(Result::ok)
                            .any(|e| std::fs::metadata(e.path()).is_ok_and(|m| id(&m) == target))
                    })
            } else {
                id(&m) == target
            };
            if hit {
                return Err(std::io::Error::other(format!(
                    "{} is the input {} (or a file of it): refused, writing it would destroy what was read",
                    output.display(),
                    input.display()
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_and_regular_paths_are_replaced_folders_refused() {
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("a.json");
        assert_eq!(output_target(&f).unwrap(), OutputTarget::Replace(f.clone()));
        write_atomic(&f, b"1").unwrap();
        write_atomic(&f, b"2").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"2");
        let e = write_atomic(d.path(), b"x").unwrap_err().to_string();
        assert!(e.contains("is a folder"), "{e}");
        assert!(d.path().is_dir());
    }

    #[test]
    fn inputs_must_be_regular_files_within_their_limit() {
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("a.toml");
        std::fs::write(&f, b"0123456789").unwrap();
        assert!(check_input(&f, 10).is_ok());
        let e = check_input(&f, 9).unwrap_err().to_string();
        assert!(e.contains("10 bytes") && e.contains("limit of 9"), "{e}");
        let e = check_input(d.path(), 10).unwrap_err().to_string();
        assert!(e.contains("a folder"), "{e}");
        #[cfg(unix)]
        {
            let e = check_input(Path::new("/dev/zero"), MAX_RECORDING)
                .unwrap_err()
                .to_string();
            assert!(e.contains("a character device"), "{e}");
        }
    }

    /// Only this program's temporaries of a finished process go: a user's `.tmp` file, a live
    /// process's (this one's, and PID 1's) and a file of another name stay.
    #[cfg(target_os = "linux")]
    #[test]
    fn only_temporaries_of_finished_mpcrl_processes_are_removed() {
        let d = tempfile::tempdir().unwrap();
        // a PID that is not running: past the kernel's pid_max of 2^22
        let dead = d.path().join(".mpcrl-tmp-4999999-abc");
        let mine = d.path().join(format!("{}abc", temp_prefix()));
        let init = d.path().join(".mpcrl-tmp-1-abc");
        let users = d.path().join(".tmpmine");
        let other = d.path().join(".mpcrl-tmp-x-abc");
        for f in [&dead, &mine, &init, &users, &other] {
            std::fs::write(f, b"x").unwrap();
        }
        assert_eq!(remove_stale_temporaries(d.path()), 1);
        assert!(!dead.exists());
        for f in [&mine, &init, &users, &other] {
            assert!(f.exists(), "{}", f.display());
        }
    }

    #[cfg(unix)]
    #[test]
    fn a_link_is_followed_and_a_character_device_streamed_into() {
        let d = tempfile::tempdir().unwrap();
        let real = d.path().join("real.json");
        std::fs::write(&real, b"old").unwrap();
        let link = d.path().join("link.json");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        // classified only (no write): a character device is streamed into, never renamed over
        assert_eq!(
            output_target(Path::new("/dev/zero")).unwrap(),
            OutputTarget::Stream(PathBuf::from("/dev/zero"))
        );
    }
}
