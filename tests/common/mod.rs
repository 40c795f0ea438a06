//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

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
