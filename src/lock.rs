//! Advisory locks on output folders, so that two runs on one `--out` cannot mix their files.
//!
//! A run, a merge, a tune or a bench holds `OUT/.mpcrl.lock` exclusively while it writes there.
//! The shards of one sharded run write into one folder together: each holds that lock shared
//! and its own `OUT/.mpcrl-shard-I-of-N.lock` exclusively, so shards run side by side, the same
//! shard twice does not, and no whole run or merge starts on the folder while a shard writes.
//!
//! The locks are the operating system's (`flock` on Linux, through the `fs4` crate),
//! so the kernel releases them when their process ends, however it ends. The file also holds
//! its holder's pid, host and command: a second process is refused naming them, and a file
//! that still names a holder while nobody holds the lock was left by a process that was killed
//! (a stale lock), which is reported and taken over. The lock file itself is not removed
//! (removing it would let two processes lock two different files of one name), but for a
//! command that created the folder and wrote nothing in it: the folder goes with its lock.

use fs4::fs_std::FileExt;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The whole folder's lock file.
pub const LOCK_FILE: &str = ".mpcrl.lock";

/// A held lock; released when dropped.
#[derive(Debug)]
pub struct FolderLock {
    // the files whose locks are held (the folder's, then a shard's)
    held: Vec<(File, PathBuf)>,
    /// A stale lock left by a killed process that was taken over: its holder's line.
    pub stale: Option<String>,
    // the folder, when this lock created it (removed again if nothing but locks is in it)
    created: Option<PathBuf>,
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        // the holder's line is cleared, so that a line found later means a killed holder
        for (f, _) in self.held.iter_mut().rev() {
            let _ = f.set_len(0);
        }
        // a command that failed before writing leaves no folder behind
        if let Some(dir) = &self.created {
            let only_locks = std::fs::read_dir(dir).is_ok_and(|rd| {
                rd.take(100)
                    .all(|e| e.is_ok_and(|e| self.held.iter().any(|(_, p)| *p == e.path())))
            });
            if only_locks {
                for (_, p) in &self.held {
                    let _ = std::fs::remove_file(p);
                }
                let _ = std::fs::remove_dir(dir);
            }
        }
        for (f, _) in self.held.iter_mut().rev() {
            let _ = FileExt::unlock(f);
        }
    }
}

/// This process: `pid P on HOST: COMMAND`.
fn holder_line(command: &str) -> String {
    format!(
        "pid {} on {}: mpcrl {command}",
        std::process::id(),
        crate::io::host_tag()
    )
}

/// Opens (creating) the lock file `path` for reading and writing, refusing anything but a
/// regular file of one link: a symbolic link (never followed: `O_NOFOLLOW`), a FIFO (never
/// waited on: `O_NONBLOCK`), a directory, a device or socket, or a hard link to another file
/// (its holder line would be written over that file and its text shown as a stale holder).
fn open(path: &Path) -> std::io::Result<File> {
    refuse_special(path)?;
    let mut o = OpenOptions::new();
    o.read(true).write(true).create(true).truncate(false);
    no_follow(&mut o);
    let f = o.open(path).map_err(|e| match e.raw_os_error() {
        Some(libc::ELOOP) => refusal(path, "a symbolic link"),
        _ => e,
    })?;
    regular(path, &f)?;
    Ok(f)
}

/// Opens an existing lock file `path` for reading, with the checks of [`open`].
fn open_read(path: &Path) -> std::io::Result<File> {
    refuse_special(path)?;
    let mut o = OpenOptions::new();
    o.read(true);
    no_follow(&mut o);
    let f = o.open(path)?;
    regular(path, &f)?;
    Ok(f)
}

#[cfg(unix)]
fn no_follow(o: &mut OpenOptions) {
    use std::os::unix::fs::OpenOptionsExt;
    o.custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK);
}

#[cfg(not(unix))]
fn no_follow(_: &mut OpenOptions) {}

/// A lock path that exists as anything but a regular file is refused by its kind.
fn refuse_special(path: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if !m.file_type().is_file() => Err(refusal(path, kind_of(&m.file_type()))),
        _ => Ok(()),
    }
}

/// The opened lock file must be a regular file with no other hard link.
fn regular(path: &Path, f: &File) -> std::io::Result<()> {
    let m = f.metadata()?;
    if !m.file_type().is_file() {
        return Err(refusal(path, kind_of(&m.file_type())));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if m.nlink() > 1 {
            return Err(refusal(path, "a file with other hard links"));
        }
    }
    Ok(())
}

fn kind_of(t: &std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_socket() {
            return "a socket";
        }
        if t.is_block_device() || t.is_char_device() {
            return "a device";
        }
    }
    if t.is_symlink() {
        "a symbolic link"
    } else if t.is_dir() {
        "a directory"
    } else {
        "not a regular file"
    }
}

/// The refusal of lock file `_path` (named by the caller, [`at`]) for being `kind`.
fn refusal(_path: &Path, kind: &str) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!(
            "the lock file is {kind}; a lock must be a regular file of its own (it is written \
             and read), so it is left untouched: remove it or choose another --out"
        ),
    )
}

/// The holder's line stored in a lock file (at most 300 characters, escaped for a terminal).
fn read_line(f: &mut File) -> String {
    let mut s = String::new();
    let _ = f.rewind();
    let _ = f.take(4096).read_to_string(&mut s);
    let s: String = s.trim().chars().take(300).collect();
    crate::escape::terminal(&s)
}

fn write_line(f: &mut File, line: &str) -> std::io::Result<()> {
    f.set_len(0)?;
    f.rewind()?;
    f.write_all(line.as_bytes())?;
    f.write_all(b"\n")?;
    f.flush()
}

fn busy(path: &Path, dir: &Path, holder: String) -> std::io::Error {
    let holder = if holder.is_empty() {
        "shards of a sharded run".to_string()
    } else {
        holder
    };
    std::io::Error::new(
        std::io::ErrorKind::WouldBlock,
        format!(
            "{} is in use by {holder} (lock {}): two runs on one folder would mix their files; \
             wait for it to end or choose another --out",
            dir.display(),
            path.display()
        ),
    )
}

/// The holders named in the shard lock files of `dir` (for the message when the folder's lock
/// is held shared).
fn shard_holders(dir: &Path) -> String {
    let mut names = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten().take(10_000) {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.starts_with(".mpcrl-shard-") && n.ends_with(".lock") {
                if let Ok(mut f) = open_read(&e.path()) {
                    let l = read_line(&mut f);
                    if !l.is_empty() {
                        names.push(l);
                    }
                }
            }
        }
    }
    names.sort();
    names.truncate(8);
    names.join("; ")
}

/// Locks the folder `dir` (created) for `command`: exclusively, or, for shard `(i, n)`
/// (0-based), shared with the other shards and exclusively for that shard. A folder in use is
/// an error of kind `WouldBlock` naming the holder.
pub fn lock_folder(
    dir: &Path,
    command: &str,
    shard: Option<(usize, usize)>,
) -> std::io::Result<FolderLock> {
    let created = (!dir.exists()).then(|| dir.to_path_buf());
    std::fs::create_dir_all(dir).map_err(|e| at(dir, e))?;
    let line = holder_line(command);
    let main = dir.join(LOCK_FILE);
    let mut f = open(&main).map_err(|e| at(&main, e))?;
    let mut stale = None;
    let got = if shard.is_some() {
        FileExt::try_lock_shared(&f)
    } else {
        f.try_lock_exclusive()
    };
    match got.map_err(|e| at(&main, e))? {
        true => {}
        false => {
            let holder = read_line(&mut f);
            let holder = if holder.is_empty() {
                shard_holders(dir)
            } else {
                holder
            };
            return Err(busy(&main, dir, holder));
        }
    }
    let mut held = Vec::new();
    match shard {
        None => {
            let old = read_line(&mut f);
            if !old.is_empty() {
                stale = Some(old);
            }
            write_line(&mut f, &line).map_err(|e| at(&main, e))?;
            held.push((f, main));
        }
        Some((i, n)) => {
            held.push((f, main));
            let path = dir.join(format!(".mpcrl-shard-{}-of-{n}.lock", i + 1));
            let mut s = open(&path).map_err(|e| at(&path, e))?;
            if !s.try_lock_exclusive().map_err(|e| at(&path, e))? {
                let holder = read_line(&mut s);
                return Err(busy(&path, dir, holder));
            }
            let old = read_line(&mut s);
            if !old.is_empty() {
                stale = Some(old);
            }
            write_line(&mut s, &line).map_err(|e| at(&path, e))?;
            held.push((s, path));
        }
    }
    Ok(FolderLock {
        held,
        stale,
        created,
    })
}

/// Locks `dir` for `command` as [`lock_folder`] does, for a job of the library: a folder in use
/// is a refusal ([`crate::error::HarnessError::Refused`]), and a stale lock of a killed process
/// that was taken over is said through `note`.
pub fn take(
    dir: &Path,
    command: &str,
    shard: Option<(usize, usize)>,
    note: &dyn Fn(&str),
) -> Result<FolderLock, crate::error::HarnessError> {
    let l = lock_folder(dir, command, shard)
        .map_err(|e| crate::error::HarnessError::Refused { msg: e.to_string() })?;
    if let Some(old) = &l.stale {
        note(&format!(
            "note: {}: a stale lock ({old}) left by a process that did not end cleanly was taken over",
            crate::escape::terminal(&dir.display().to_string())
        ));
    }
    Ok(l)
}

/// Locks `dir` for the job `command` ([`take`]): a shard `(i, n)` is held as
/// `command --shard i+1/n`, shared with the other shards; a stale lock taken over is said
/// through `progress` (nowhere when None).
pub fn take_job(
    dir: &Path,
    command: &str,
    shard: Option<(usize, usize)>,
    progress: Option<fn(&str)>,
) -> Result<FolderLock, crate::error::HarnessError> {
    let what = match shard {
        Some((i, n)) => format!("{command} --shard {}/{n}", i + 1),
        None => command.to_string(),
    };
    take(dir, &what, shard, &|l| {
        if let Some(p) = progress {
            p(l)
        }
    })
}

fn at(path: &Path, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_by_name_and_shards_share_the_folder() {
        let d = tempfile::tempdir().unwrap();
        let a = lock_folder(d.path(), "run", None).unwrap();
        assert!(a.stale.is_none());
        let e = lock_folder(d.path(), "run", None).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::WouldBlock);
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("pid {}", std::process::id())),
            "{msg}"
        );
        assert!(lock_folder(d.path(), "run", Some((0, 2))).is_err());
        drop(a);
        let s1 = lock_folder(d.path(), "run --shard 1/2", Some((0, 2))).unwrap();
        let s2 = lock_folder(d.path(), "run --shard 2/2", Some((1, 2))).unwrap();
        // the same shard twice, or a whole run beside the shards, is refused
        let e = lock_folder(d.path(), "run --shard 1/2", Some((0, 2))).unwrap_err();
        assert!(e.to_string().contains("shard 1/2"), "{e}");
        let e = lock_folder(d.path(), "run", None).unwrap_err();
        assert!(e.to_string().contains("run --shard"), "{e}");
        drop((s1, s2));
        assert!(lock_folder(d.path(), "run", None).unwrap().stale.is_none());
    }

    #[test]
    fn a_line_left_by_a_killed_holder_is_a_stale_lock_taken_over() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join(LOCK_FILE), "pid 999999 on h: mpcrl run\n").unwrap();
        let l = lock_folder(d.path(), "run", None).unwrap();
        assert_eq!(l.stale.as_deref(), Some("pid 999999 on h: mpcrl run"));
    }
}
