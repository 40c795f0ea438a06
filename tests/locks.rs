//! `report page` rewrites a folder's page and manifest, so it takes the folder's lock like every
//! other writer: refused, naming the holder, while another process holds it.

mod common;
use common::mpcrl;

#[test]
fn report_page_is_refused_while_another_process_holds_the_folder() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("tune");
    std::fs::create_dir(&dir).unwrap();
    let src =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("reports/reference/tune/tune.json");
    std::fs::copy(&src, dir.join("tune.json")).unwrap();
    let held = mpcrl::lock::lock_folder(&dir, "a test holding the folder", None).unwrap();
    let o = mpcrl(&["report", "page", dir.to_str().unwrap()]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    let pid = format!("pid {}", std::process::id());
    assert!(e.contains("in use") && e.contains(&pid), "{e}");
    assert!(
        !dir.join("report.html").exists(),
        "the page was written under the lock"
    );
    drop(held);
    let o = mpcrl(&["report", "page", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("report.html").is_file() && dir.join("manifest.json").is_file());
}

/// A lock file that is a symbolic link to a user's file, a hard link to it, a FIFO or a directory
/// is refused by name and kind before anything is written: the user's file keeps its text, the
/// FIFO is not waited on, and `mpcrl run` exits 1 naming the lock (before it, a symlinked lock
/// truncated the user's file and printed its text as "a stale lock").
#[cfg(unix)]
#[test]
fn a_lock_that_is_a_link_a_fifo_or_a_directory_is_refused_and_nothing_is_written() {
    let d = tempfile::tempdir().unwrap();
    let user = d.path().join("notes.txt");
    std::fs::write(&user, "my own notes\n").unwrap();
    for kind in ["symbolic link", "hard links", "FIFO", "directory"] {
        let dir = d.path().join(kind.replace(' ', "-"));
        std::fs::create_dir(&dir).unwrap();
        let lock = dir.join(".mpcrl.lock");
        match kind {
            "symbolic link" => std::os::unix::fs::symlink(&user, &lock).unwrap(),
            "hard links" => std::fs::hard_link(&user, &lock).unwrap(),
            "FIFO" => {
                let c = std::ffi::CString::new(lock.to_str().unwrap()).unwrap();
                assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
            }
            _ => std::fs::create_dir(&lock).unwrap(),
        }
        let e = mpcrl::lock::lock_folder(&dir, "a test", None)
            .err()
            .unwrap_or_else(|| panic!("{kind}: the lock was taken"))
            .to_string();
        assert!(e.contains(".mpcrl.lock") && e.contains(kind), "{kind}: {e}");
        assert_eq!(
            std::fs::read_to_string(&user).unwrap(),
            "my own notes\n",
            "{kind}"
        );
    }
    let o = mpcrl(&[
        "run",
        "--quiet",
        "--out",
        d.path().join("symbolic-link").to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains(".mpcrl.lock") && e.contains("symbolic link"),
        "{e}"
    );
    assert!(!e.contains("my own notes"), "{e}");
    assert_eq!(std::fs::read_to_string(&user).unwrap(), "my own notes\n");
    assert!(!d.path().join("symbolic-link/episodes").exists());
}
