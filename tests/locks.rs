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
