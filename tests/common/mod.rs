//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use serde_json::Value;

/// `sub` inside the shared material (`$MPCRL_SHARED`, else `../shared` beside the repository),
/// or `None` (with a message) when it is absent.
pub fn shared(sub: &str) -> Option<PathBuf> {
    let root = std::env::var_os("MPCRL_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join("shared")
        });
    let p = root.join(sub);
    if p.exists() {
        Some(p)
    } else {
        eprintln!(
            "skipping: {} not found (../shared is not present in this checkout)",
            p.display()
        );
        None
    }
}

/// Removes the fields that measure time (and the job count that changes them).
pub fn strip_timing(v: &mut Value) {
    match v {
        Value::Object(m) => {
            for k in [
                "latency_s",
                "solve_time_s",
                "created",
                "jobs",
                "timing_note",
                "deadline_misses",
                // the comparisons at equal accuracy: times to ε, their ratios and curves
                "sgm_s",
                "median_s",
                "profile",
                "curves",
            ] {
                m.remove(k);
            }
            m.values_mut().for_each(strip_timing);
        }
        Value::Array(a) => a.iter_mut().for_each(strip_timing),
        _ => {}
    }
}
