//! Hostile input, by class (issue 12): each test drives the binary with members of one class and
//! requires a clear error (exit 1, the field or limit named, no panic) before any work, or a
//! bounded, well-defined result.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn mpcrl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(args)
        .output()
        .expect("run mpcrl")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `args`, which must fail at once (within `limit`) with exit code 1, no panic, and a message
/// holding every needle; returns stderr.
fn refused(args: &[&str], needles: &[&str], limit: Duration) -> String {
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

const AT_ONCE: Duration = Duration::from_secs(20);

/// A small experiment (one controller, one backend, one start, one run, 2 s).
const TINY: &str = r#"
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

const PROBLEM: &str = r#"{
  "controller": "mpc",
  "state": [-2.0, 2.0, -1.5707963267948966],
  "goal": [0.0, 0.0, 0.0],
  "horizon_steps": 2,
  "pred_step": 0.1,
  "weights": [1, 10, 1, 0, 0],
  "gamma": 1.0,
  "v_max": 0.22, "omega_max": 2.48
}"#;

/// Class 3: resource bombs that pass a field's own check are refused before any work, with the
/// limit named: a tune sweep with no whole horizon (or too many points), `solve` and `replay`
/// with N in the thousands, `bench` with absurd repeats or N, episodes whose kept records would
/// not fit, and a run that would keep more steps than its limit.
#[test]
fn resource_bombs_are_refused_with_the_limit_named() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    let tiny = write(dir.path(), "tiny.toml", TINY);
    let t = tiny.to_str().unwrap();
    // tune: no horizon is a whole number of 0.3 s steps; nothing may run
    refused(
        &[
            "tune",
            "--config",
            t,
            "--out",
            o,
            "--horizons",
            "0.2,0.4",
            "--pred-steps",
            "0.3",
        ],
        &["no horizon is a whole number of prediction steps", "0.2 s at 0.3 s"],
        AT_ONCE,
    );
    assert!(!out.exists(), "tune wrote {out:?} though nothing could run");
    refused(
        &[
            "tune",
            "--config",
            t,
            "--out",
            o,
            "--horizons",
            "0.1:100:0.1",
            "--pred-steps",
            "0.1:2:0.1",
        ],
        &["points, above the limit of 10000"],
        AT_ONCE,
    );
    // a pred_step in the sweep that the experiment itself refuses (not a multiple of dt)
    refused(
        &[
            "tune",
            "--config",
            t,
            "--out",
            o,
            "--horizons",
            "0.3",
            "--pred-steps",
            "0.15",
        ],
        &["pred_step", "whole multiple of the control period"],
        AT_ONCE,
    );
    assert!(!out.exists());
    // solve: N in the thousands
    let big = PROBLEM.replace("\"horizon_steps\": 2", "\"horizon_steps\": 2000");
    let p = write(dir.path(), "big.json", &big);
    refused(
        &[
            "solve",
            "--problem",
            p.to_str().unwrap(),
            "--backend",
            "sqp",
        ],
        &["horizon_steps", "1 to 500"],
        AT_ONCE,
    );
    let p = write(dir.path(), "small.json", PROBLEM);
    let o2 = mpcrl(&[
        "solve",
        "--problem",
        p.to_str().unwrap(),
        "--backend",
        "sqp",
        "--repeat",
        "4000000000",
    ]);
    assert_eq!(o2.status.code(), Some(2), "{o2:?}");
    // episode: N in the thousands, and 10^7 steps kept in memory
    refused(
        &[
            "episode",
            "--controller",
            "mpc",
            "--backend",
            "sqp",
            "--horizon-steps",
            "5000",
            "--duration",
            "1",
        ],
        &["horizon_steps", "1 to 500"],
        AT_ONCE,
    );
    refused(
        &[
            "episode",
            "--controller",
            "mpc",
            "--backend",
            "sqp",
            "--horizon-steps",
            "2",
            "--duration",
            "1000000",
            "--dt",
            "0.1",
        ],
        &["duration", "10000000 steps", "at most 1000000 steps in memory", "--records"],
        AT_ONCE,
    );
    // replay and bench
    refused(
        &[
            "replay",
            "--dataset",
            "default",
            "--controller",
            "mpc",
            "--backend",
            "sqp",
            "--horizon-steps",
            "10000",
        ],
        &["--horizon-steps", "1 ..= 500"],
        AT_ONCE,
    );
    refused(
        &["bench", "--out", o, "--ns", "2,100000"],
        &["--ns", "1 ..= 500"],
        AT_ONCE,
    );
    refused(
        &["bench", "--out", o, "--repeat", "1000000000000"],
        &["--repeat", "1 ..= 100000"],
        AT_ONCE,
    );
    // run: each episode within its limit, but the run would keep 2·10^7 steps
    let many = TINY
        .replace("duration = 2.0", "duration = 20000.0")
        .replace("runs = 1", "runs = 50");
    let m = write(dir.path(), "many.toml", &many);
    refused(
        &["run", "--config", m.to_str().unwrap(), "--out", o, "--quiet"],
        &["duration", "steps in memory, above the limit of 10000000"],
        AT_ONCE,
    );
    let long = TINY.replace("duration = 2.0", "duration = 1000000.0");
    let l = write(dir.path(), "long.toml", &long);
    refused(
        &["run", "--config", l.to_str().unwrap(), "--out", o, "--quiet"],
        &["duration", "at most 1000000 steps in memory"],
        AT_ONCE,
    );
    assert!(!out.join("episodes").exists());
}
