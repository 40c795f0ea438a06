//! Helpers of the hostile-input tests.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::mpcrl;

/// Writes `text` to `dir/name`; its path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `args`, which must fail at once (within `limit`) with exit code 1, no panic, and a message
/// holding every needle; returns stderr.
pub fn refused(args: &[&str], needles: &[&str], limit: Duration) -> String {
    let t0 = Instant::now();
    let o = mpcrl(args);
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
    }
    assert!(took < limit, "{args:?} took {took:?}");
    err
}

/// How soon a refusal must come.
pub const AT_ONCE: Duration = Duration::from_secs(20);

/// `mpcrl run --config CFG --out OUT --quiet`, which must succeed; the report's path and JSON.
pub fn run_quiet(cfg: &Path, out: &Path) -> (PathBuf, serde_json::Value) {
    let r = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let path = out.join("report.json");
    let v = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    (path, v)
}
