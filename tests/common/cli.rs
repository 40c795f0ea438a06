//! Helpers of the command-line tests.

use std::path::{Path, PathBuf};
use std::process::Output;

use serde_json::Value;

use super::mpcrl;

/// Asserts that `out` is a success and parses its standard output as JSON.
pub fn ok_json(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

pub fn fails_naming(args: &[&str], needle: &str) {
    let out = mpcrl(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: stderr does not name `{needle}`:\n{err}"
    );
}

/// Writes `text` to `dir/name`; its path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
