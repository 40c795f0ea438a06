//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod bags;
pub mod cli;
pub mod hostile;
pub mod run;

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

/// A small experiment (one controller, one backend, one start, one run, 2 s).
pub const TINY: &str = r#"
name = "tiny"
controllers = ["mpc"]
backends = ["sqp"]
horizons_s = [0.2]
pred_step = 0.1
dt = 0.1
duration = 2.0
goal = [0.0, 0.0, 0.0]
starts = [[-1.0, -1.0, 0.0]]
runs = 1
seed = 0
noise_std = [0.005, 0.01]
actuator_lag = 0.05
weights = [1.0, 10.0, 1.0, 0.0, 0.0]
gamma = 1.0
profile = "paper"
critic_buffer = 10
critic_features = "quadratic"
critic_ridge = 100.0
pretrained_backends = []
probe_every = 0
"#;

/// An experiment file's text: [`TINY`] with the keys of `set` given these TOML values
/// (replaced, or added after TINY's keys), then `tables` (`[backend.x]`, `[replay]`, … or "").
/// Every test experiment comes from it.
pub fn experiment(set: &[(&str, &str)], tables: &str) -> String {
    let mut lines: Vec<String> = TINY.trim().lines().map(str::to_string).collect();
    for (k, v) in set {
        let line = format!("{k} = {v}");
        let at = lines
            .iter()
            .position(|l| l.split('=').next().map(str::trim) == Some(*k));
        match at {
            Some(i) => lines[i] = line,
            None => lines.push(line),
        }
    }
    format!("{}\n{tables}", lines.join("\n"))
}

/// Runs the `mpcrl` binary built for these tests with `args`; its output (any exit status).
pub fn mpcrl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(args)
        .output()
        .expect("run mpcrl")
}

/// Whether missing shared material must fail the run: under CI (`CI` set, as CI sets it) or
/// with `MPCRL_REQUIRE_SHARED=1`.
pub fn shared_required() -> bool {
    ci() || std::env::var("MPCRL_REQUIRE_SHARED").is_ok_and(|v| v == "1")
}

/// Whether this runs under CI (`CI` set to anything but empty, `0` or `false`).
pub fn ci() -> bool {
    std::env::var_os("CI").is_some_and(|v| !v.is_empty() && v != "false" && v != "0")
}

/// `sub` inside the shared material (`$MPCRL_SHARED`, else `../shared` beside the repository),
/// or `None` (with a message) when it is absent — a failure naming what is missing when
/// [`shared_required`].
pub fn shared(sub: &str) -> Option<PathBuf> {
    let root = std::env::var_os("MPCRL_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join("shared")
        });
    shared_in(&root, sub, shared_required())
}

/// [`shared`] below `root`; panics naming the missing path when `required`.
pub fn shared_in(root: &std::path::Path, sub: &str, required: bool) -> Option<PathBuf> {
    let p = root.join(sub);
    if p.exists() {
        return Some(p);
    }
    assert!(
        !required,
        "shared material missing: {} (CI or MPCRL_REQUIRE_SHARED=1 requires ../shared; \
         set MPCRL_SHARED to its folder)",
        p.display()
    );
    eprintln!(
        "skipping: {} not found (../shared is not present in this checkout)",
        p.display()
    );
    None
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

/// `mpcrl dataset inspect PATH` fails, exits non-zero without a panic, and says each of
/// `needles`.
pub fn inspect_refuses(path: &std::path::Path, needles: &[&str]) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(["dataset", "inspect", path.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{} was accepted", path.display());
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{}: `{n}` not in: {err}", path.display());
    }
}
