//! Hostile input, by class (issue 12): each test drives the binary with members of one class and
//! requires a clear error (exit 1, the field or limit named, no panic) before any work, or a
//! bounded, well-defined result.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::strip_timing;
use common::{mpcrl, TINY};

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

/// `mpcrl run --config CFG --out OUT --quiet`, which must succeed; the report's path and JSON.
fn run_report(cfg: &Path, out: &Path) -> (PathBuf, serde_json::Value) {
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
        &[
            "no horizon is a whole number of prediction steps",
            "0.2 s at 0.3 s",
        ],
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
        &[
            "duration",
            "10000000 steps",
            "at most 1000000 steps in memory",
            "--records",
        ],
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
    // run: each episode within its limit, but the run would keep 60 × 2·10^5 = 1.2·10^7 steps
    let many = TINY
        .replace("duration = 2.0", "duration = 20000.0")
        .replace("runs = 1", "runs = 60");
    let m = write(dir.path(), "many.toml", &many);
    refused(
        &[
            "run",
            "--config",
            m.to_str().unwrap(),
            "--out",
            o,
            "--quiet",
        ],
        &["duration", "steps in memory, above the limit of 10000000"],
        AT_ONCE,
    );
    let long = TINY.replace("duration = 2.0", "duration = 1000000.0");
    let l = write(dir.path(), "long.toml", &long);
    refused(
        &[
            "run",
            "--config",
            l.to_str().unwrap(),
            "--out",
            o,
            "--quiet",
        ],
        &["duration", "at most 1000000 steps in memory"],
        AT_ONCE,
    );
    assert!(!out.join("episodes").exists());
}

/// Class 2: huge but finite numbers. Every number of an input is bounded (10¹² in magnitude), so
/// costs cannot overflow: weights, starts, lags near the largest f64 are refused naming the field;
/// a recording holding one is refused naming its line. Non-finite numbers that do reach an output
/// (an empty latency summary, an unusable objective) are written as `null`, read back as NaN, and
/// figures drawn from them finish.
#[test]
fn huge_finite_inputs_are_refused_and_non_finite_outputs_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    let episode = |extra: &[&str]| {
        let mut a = vec![
            "episode",
            "--controller",
            "sql",
            "--backend",
            "sqp",
            "--horizon-steps",
            "2",
            "--duration",
            "1",
        ];
        a.extend_from_slice(extra);
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    for (extra, needles) in [
        (
            vec!["--weights", "1e300,10,1,0,0"],
            vec!["weights[0]", "above the limit of 1e12"],
        ),
        (
            vec!["--start", "1.7e308,0,0"],
            vec!["start[0]", "above the limit of 1e12"],
        ),
        (
            vec!["--actuator-lag", "1e308"],
            vec!["actuator_lag", "[0, 1e12]"],
        ),
        (vec!["--dt", "1e300"], vec!["dt", "at most 1e12"]),
    ] {
        let a = episode(&extra);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        let err = refused(&a, &needles, AT_ONCE);
        // the number is named in scientific form, not in 300 digits
        assert!(err.len() < 400, "{err}");
    }
    // an experiment file and dataset simulate share the bounds
    let huge = TINY.replace("actuator_lag = 0.05", "actuator_lag = 1.0e300");
    let h = write(dir.path(), "huge.toml", &huge);
    refused(
        &[
            "run",
            "--config",
            h.to_str().unwrap(),
            "--out",
            o,
            "--quiet",
        ],
        &["huge.toml", "actuator_lag"],
        AT_ONCE,
    );
    refused(
        &[
            "dataset",
            "simulate",
            "-o",
            dir.path().join("sim").to_str().unwrap(),
            "--controller",
            "mpc",
            "--backend",
            "sqp",
            "--horizon-steps",
            "2",
            "--start",
            "-1e200,0,0",
        ],
        &["start[0]", "above the limit of 1e12"],
        AT_ONCE,
    );
    assert!(!dir.path().join("sim").exists());
    // a recording with a position near the largest f64
    let csv = write(
        dir.path(),
        "huge.csv",
        "t,x,y,yaw,v,omega,cmd_v,cmd_omega\n0.0,0,0,0,0,0,0,0\n0.1,1e300,0,0,0,0,0,0\n0.2,0,0,0,0,0,0,0\n",
    );
    refused(
        &["dataset", "inspect", csv.to_str().unwrap()],
        &["huge.csv", "line 3", "above the limit of 1e12"],
        AT_ONCE,
    );
    // a real run's report with non-finite summaries written into it reads back and redraws
    let cfg = write(dir.path(), "tiny.toml", TINY);
    let (path, mut v) = run_report(&cfg, &out);
    let mut nulled = 0;
    null_latencies(&mut v, &mut nulled);
    assert!(nulled > 0, "no latency summary in the report");
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    // (an edited report.json no longer matches its set's manifest: read as a hand-made folder)
    std::fs::remove_file(out.join("manifest.json")).unwrap();
    let s = mpcrl(&["report", "summarize", o]);
    let err = String::from_utf8_lossy(&s.stderr);
    assert!(s.status.success(), "{err}");
    assert!(String::from_utf8_lossy(&s.stdout).contains("NaN"));
    // a tune result whose latencies and costs sit at the top of f64 redraws in bounded time
    let tune = dir.path().join("tune");
    let t = tune.to_str().unwrap();
    let r = mpcrl(&[
        "tune",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        t,
        "--horizons",
        "0.2",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let path = tune.join("tune.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for p in v["points"].as_array_mut().unwrap() {
        p["latency_p95_s"] = serde_json::json!(1.7e308);
        p["cost_mean"] = serde_json::json!(1.7e308);
    }
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    // the edited tune.json is refused as its set's, and read as a hand-made folder's
    let r = mpcrl(&["report", "page", t]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("tune.json"));
    std::fs::remove_file(tune.join("manifest.json")).unwrap();
    let t0 = Instant::now();
    let r = mpcrl(&["report", "page", t]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(t0.elapsed() < Duration::from_secs(60), "{:?}", t0.elapsed());
}

/// Sets p50/p95/p99/max/sgm of every latency summary in `v` to null.
fn null_latencies(v: &mut serde_json::Value, n: &mut usize) {
    match v {
        serde_json::Value::Object(m) => {
            if ["p50", "p95", "p99", "max", "sgm", "n"]
                .iter()
                .all(|k| m.contains_key(*k))
            {
                for k in ["p50", "p95", "p99", "max", "sgm"] {
                    m.insert(k.into(), serde_json::Value::Null);
                }
                *n += 1;
            }
            m.values_mut().for_each(|x| null_latencies(x, n));
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(|x| null_latencies(x, n)),
        _ => {}
    }
}

/// Class 7: `report merge` computes no episode unless asked (`--compute-missing`): shards of
/// another experiment (by their manifests, or by their episodes' settings when the manifests are
/// gone) are refused, and every missing, truncated or corrupt episode file is named.
#[test]
fn merge_refuses_mismatched_configs_and_names_every_unreadable_episode_file() {
    let dir = tempfile::tempdir().unwrap();
    let exp = TINY
        .replace(
            "controllers = [\"mpc\"]",
            "controllers = [\"mpc\", \"sql\"]",
        )
        .replace("runs = 1", "runs = 2");
    let cfg = write(dir.path(), "exp.toml", &exp);
    let other = write(
        dir.path(),
        "other.toml",
        &exp.replace("duration = 2.0", "duration = 1.5"),
    );
    let c = cfg.to_str().unwrap();
    let mut shards = Vec::new();
    for i in 1..=2 {
        let d = dir.path().join(format!("s{i}"));
        let o = mpcrl(&[
            "run",
            "--config",
            c,
            "--out",
            d.to_str().unwrap(),
            "--quiet",
            "--shard",
            &format!("{i}/2"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(d.join(format!("shards/{i}-of-2.json")).is_file());
        shards.push(d);
    }
    let merged = dir.path().join("merged");
    let m = merged.to_str().unwrap();
    let (s1, s2) = (shards[0].to_str().unwrap(), shards[1].to_str().unwrap());
    let episodes = |d: &Path| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(d.join("episodes"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        v.sort();
        v
    };
    // no --config: the embedded paper protocol is not what the shards ran
    refused(
        &["report", "merge", "--out", m, s1, s2],
        &[
            "another experiment",
            "paper.toml",
            "1-of-2.json",
            "2-of-2.json",
            "--config",
        ],
        AT_ONCE,
    );
    refused(
        &[
            "report",
            "merge",
            "--config",
            other.to_str().unwrap(),
            "--out",
            m,
            s1,
            s2,
        ],
        &["another experiment", "other.toml"],
        AT_ONCE,
    );
    assert!(!merged.join("episodes").exists() || episodes(&merged).is_empty());
    // one shard only: the other's episodes are missing, each named, none computed
    let only = dir.path().join("only");
    let err = refused(
        &[
            "report",
            "merge",
            "--config",
            c,
            "--out",
            only.to_str().unwrap(),
            s1,
        ],
        &["cannot be reused", "missing", "--compute-missing"],
        AT_ONCE,
    );
    for f in episodes(&shards[1]) {
        let name = f.file_name().unwrap().to_str().unwrap().to_string();
        assert!(err.contains(&name), "{name} not named: {err}");
    }
    assert!(!only.join("report.json").exists());
    // opted in, the same merge computes them
    let o = mpcrl(&[
        "report",
        "merge",
        "--config",
        c,
        "--compute-missing",
        "--out",
        only.to_str().unwrap(),
        s1,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(only.join("report.json")).unwrap()).unwrap();
    assert!(r["episodes"]["computed"].as_u64().unwrap() > 0);
    // a truncated file in one shard, a corrupt one in the other: both named
    let (a, b) = (
        episodes(&shards[0])[0].clone(),
        episodes(&shards[1])[0].clone(),
    );
    let text = std::fs::read(&a).unwrap();
    std::fs::write(&a, &text[..text.len() / 2]).unwrap();
    let mut bytes = std::fs::read(&b).unwrap();
    bytes[0] = b'#';
    std::fs::write(&b, &bytes).unwrap();
    let err = refused(
        &["report", "merge", "--config", c, "--out", m, s1, s2],
        &["2 episode file(s) cannot be read", "not an episode file"],
        AT_ONCE,
    );
    for f in [&a, &b] {
        assert!(err.contains(f.to_str().unwrap()), "{f:?} not named: {err}");
    }
    assert!(!merged.join("report.json").exists());
    // shards without manifests (an older version): each episode file's own digest of its
    // experiment is compared
    for s in &shards {
        std::fs::remove_dir_all(s.join("shards")).unwrap();
    }
    std::fs::write(&a, &text).unwrap();
    let o = mpcrl(&[
        "run", "--config", c, "--out", s2, "--quiet", "--shard", "2/2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(shards[1].join("shards")).unwrap();
    let fresh = dir.path().join("fresh");
    refused(
        &[
            "report",
            "merge",
            "--config",
            other.to_str().unwrap(),
            "--out",
            fresh.to_str().unwrap(),
            s1,
            s2,
        ],
        &["cannot be read", "run for another experiment file"],
        AT_ONCE,
    );
    // and the right config merges, computing nothing, also with a shard that got no episode
    // (more shards than episodes)
    let s5 = dir.path().join("s5");
    let o = mpcrl(&[
        "run",
        "--config",
        c,
        "--out",
        s5.to_str().unwrap(),
        "--quiet",
        "--shard",
        "5/5",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = mpcrl(&[
        "report",
        "merge",
        "--config",
        c,
        "--out",
        m,
        s1,
        s2,
        s5.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(r["episodes"]["computed"], 0);
}

/// Class 4: conversions reachable from input that used to panic or allocate without bound: a
/// deadline beyond `Duration` (flag or TOML), a shard count in the trillions, an L-BFGS memory of
/// 10¹⁸, a study whose full design has 10¹⁴ settings (in the file or by `--full`), two horizons
/// one millisecond key apart, sweeps without end, and files read back with a multi-byte commit
/// string or a bench case missing a backend.
#[test]
fn input_conversions_are_checked_not_panicking() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    let ep = [
        "episode",
        "--controller",
        "mpc",
        "--backend",
        "sqp",
        "--horizon-steps",
        "2",
        "--duration",
        "1",
    ];
    for d in ["1e300", "1.8e19", "-1", "NaN"] {
        let mut a = ep.to_vec();
        a.extend(["--deadline", d]);
        let o = mpcrl(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(matches!(o.status.code(), Some(1 | 2)), "{d}: {err}");
        assert!(err.contains("deadline"), "{d}: {err}");
        assert!(!err.contains("panicked"), "{d}: {err}");
    }
    let toml = write(
        dir.path(),
        "ep.toml",
        "controller = \"mpc\"\nbackend = \"sqp\"\nhorizon_steps = 2\nduration = 1.0\ndeadline = 1e300\n",
    );
    refused(
        &["episode", "--config", toml.to_str().unwrap()],
        &["ep.toml", "deadline"],
        AT_ONCE,
    );
    refused(
        &["slurm", "--shards", "10000000000000"],
        &["shards", "1 ..= 10000"],
        AT_ONCE,
    );
    for (section, key) in [("lbfgs", "memory"), ("panoc", "lbfgs_memory")] {
        let text = format!(
            "{}\n[backend.{section}]\n{key} = 1000000000000000000\n",
            TINY.replace("backends = [\"sqp\"]", "backends = [\"lbfgs\", \"panoc\"]")
        );
        let c = write(dir.path(), "mem.toml", &text);
        refused(
            &[
                "run",
                "--config",
                c.to_str().unwrap(),
                "--out",
                o,
                "--quiet",
            ],
            &["mem.toml", key, "1 ..= 1000"],
            AT_ONCE,
        );
    }
    let h = write(
        dir.path(),
        "ms.toml",
        &TINY.replace("horizons_s = [0.2]", "horizons_s = [0.2, 0.2004]"),
    );
    refused(
        &[
            "run",
            "--config",
            h.to_str().unwrap(),
            "--out",
            o,
            "--quiet",
        ],
        &["horizons_s", "same 200 ms"],
        AT_ONCE,
    );
    assert!(!out.join("episodes").exists());
    // the replay runs last: its horizon (not a whole number of steps) is refused first
    let rp = write(
        dir.path(),
        "replay.toml",
        &format!(
            "{TINY}[replay]\ndataset = \"default\"\ncontrollers = [\"mpc\"]\nhorizons_s = [0.25]\n"
        ),
    );
    refused(
        &[
            "run",
            "--config",
            rp.to_str().unwrap(),
            "--out",
            o,
            "--quiet",
        ],
        &["replay.toml", "replay.horizons_s"],
        AT_ONCE,
    );
    assert!(!out.join("episodes").exists());
    // a study design of 30^7 settings, refused without listing them, also when --full asks
    let axis = |v: &str| {
        (0..30)
            .map(|i| v.replace('#', &format!("{}", i + 1)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let study = |design: &str| {
        format!(
            "base = \"paper\"\nbackend = \"sqp\"\nruns = 1\ndesign = \"{design}\"\nbootstrap = 100\nbootstrap_seed = 1\n[axes]\ncritic_features = [\"quadratic\"]\ncritic_solve = [{}]\ncritic_buffer = [{}]\naction_weight = [{}]\nduration = [{}]\npred_step = [{}]\nhorizon = [{}]\n",
            axis("{ ridge = #.0 }"),
            axis("1#"),
            axis("0.#"),
            axis("2#.0"),
            axis("0.#"),
            axis("1#.0")
        )
    };
    let full = write(dir.path(), "full.toml", &study("full"));
    refused(
        &["study", "--config", full.to_str().unwrap(), "--out", o],
        &["full.toml", "axes", "above the limit of 10000"],
        AT_ONCE,
    );
    let one = write(dir.path(), "one.toml", &study("one-at-a-time"));
    refused(
        &[
            "study",
            "--config",
            one.to_str().unwrap(),
            "--out",
            o,
            "--full",
        ],
        &["one.toml", "above the limit of 10000"],
        AT_ONCE,
    );
    // without --full the same file is a one-at-a-time design whose settings are each checked
    // before any runs (here a horizon that is no whole number of its prediction steps)
    refused(
        &["study", "--config", one.to_str().unwrap(), "--out", o],
        &["one.toml (setting", "is not a whole"],
        AT_ONCE,
    );
    assert!(!out.exists() || std::fs::read_dir(&out).unwrap().next().is_none());
    let o2 = mpcrl(&[
        "critic",
        "fit",
        "--dataset",
        "default",
        "--output",
        dir.path().join("c.json").to_str().unwrap(),
        "--max-sweeps",
        "18446744073709551615",
    ]);
    assert_eq!(o2.status.code(), Some(2), "{o2:?}");
    // a report whose commit string is multi-byte where it is cut
    let cfg = write(dir.path(), "tiny.toml", TINY);
    let (path, mut v) = run_report(&cfg, &out);
    v["environment"]["git_commit"] = serde_json::json!("aéééééééééé");
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    // (an edited report.json no longer matches its set's manifest: read as a hand-made folder)
    std::fs::remove_file(out.join("manifest.json")).unwrap();
    let s = mpcrl(&["report", "summarize", o]);
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    assert!(String::from_utf8_lossy(&s.stdout).contains("aéééééééé"));
}

/// Class 11: SIGINT and SIGTERM during `run` and `tune` stop the work at the next step, leave
/// only whole files (no temporaries, no report), exit with 128 + the signal, and the same command
/// then resumes from the files to the report of an uninterrupted run.
#[cfg(unix)]
#[test]
fn interrupts_leave_whole_files_and_resume() {
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    // every 5th solve sleeps 10 ms: an episode of 100 steps takes at least 0.2 s anywhere
    let text = TINY
        .replace(
            "controllers = [\"mpc\"]",
            "controllers = [\"mpc\", \"sql\"]",
        )
        .replace("duration = 2.0", "duration = 10.0")
        .replace("runs = 1", "runs = 12")
        .replace(
            "probe_every = 0",
            "probe_every = 0\n[faults]\nslow_every = 5\nslow_s = 0.01",
        );
    let cfg = write(dir.path(), "slow.toml", &text);
    let c = cfg.to_str().unwrap();
    let json_files = |p: &Path| -> Vec<PathBuf> {
        std::fs::read_dir(p).map_or(Vec::new(), |d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "json"))
                .collect()
        })
    };
    let no_temporaries = |p: &Path| {
        for d in [p.to_path_buf(), p.join("episodes")] {
            for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
                let n = e.file_name().to_string_lossy().to_string();
                assert!(!n.starts_with(".mpcrl-tmp-"), "temporary left: {d:?}/{n}");
            }
        }
    };
    // starts `args`, waits for `files` episode files under `episodes`, sends `sig`, and returns
    // the exit code and stderr
    let interrupt = |args: &[&str], episodes: &Path, files: usize, sig: &str| {
        let child = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // the event: `files` episode files written (bounded in time; a slower machine only waits)
        let t0 = Instant::now();
        while json_files(episodes).len() < files {
            assert!(
                t0.elapsed() < Duration::from_secs(600),
                "{files} episode files never appeared"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        let k = Command::new("kill")
            .args([sig, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(k.success());
        let t1 = Instant::now();
        let o = child.wait_with_output().unwrap();
        // the stop lands at the next step: well within a second, allow for a loaded machine
        assert!(t1.elapsed() < Duration::from_secs(20), "{:?}", t1.elapsed());
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let out = dir.path().join("run");
    let o = out.to_str().unwrap();
    let args = ["run", "--config", c, "--out", o, "--quiet", "--jobs", "2"];
    for (files, sig, code, name) in [(3, "-INT", 130, "SIGINT"), (9, "-TERM", 143, "SIGTERM")] {
        let (got, err) = interrupt(&args, &out.join("episodes"), files, sig);
        assert_eq!(got, Some(code), "{err}");
        assert!(err.contains(&format!("stopped by {name}")), "{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.join("report.json").exists(), "a report after {name}");
        no_temporaries(&out);
        for f in json_files(&out.join("episodes")) {
            let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&f).unwrap())
                .unwrap_or_else(|e| panic!("{f:?} is not whole: {e}"));
            assert!(v["result"]["records"].is_array());
        }
    }
    // at least the 9 awaited, and not all 24: the run was stopped (exit 143, no report)
    let before = json_files(&out.join("episodes")).len();
    assert!(
        (9..24).contains(&before),
        "{before} episodes before resuming"
    );
    let r = mpcrl(&args);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let load = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p.join("report.json")).unwrap()).unwrap()
    };
    let resumed = load(&out);
    assert_eq!(
        resumed["episodes"]["reused"].as_u64().unwrap() as usize,
        before
    );
    // the resumed report equals an uninterrupted run's but for timing
    let fresh = dir.path().join("fresh");
    let r = mpcrl(&[
        "run",
        "--config",
        c,
        "--out",
        fresh.to_str().unwrap(),
        "--quiet",
        "--jobs",
        "2",
    ]);
    assert!(r.status.success());
    let strip = |mut v: serde_json::Value| {
        strip_timing(&mut v);
        v.as_object_mut().unwrap().remove("episodes");
        serde_json::to_string_pretty(&v).unwrap()
    };
    assert_eq!(strip(resumed), strip(load(&fresh)));
    // tune: SIGTERM in the first horizon, then the sweep resumes
    let tune = dir.path().join("tune");
    let t = tune.to_str().unwrap();
    let targs = [
        "tune",
        "--config",
        c,
        "--out",
        t,
        "--horizons",
        "0.2,0.3",
        "--jobs",
        "2",
    ];
    let first = tune.join("p100ms-h200ms").join("episodes");
    let (got, err) = interrupt(&targs, &first, 4, "-TERM");
    assert_eq!(got, Some(143), "{err}");
    assert!(!tune.join("tune.json").exists());
    no_temporaries(&tune.join("p100ms-h200ms"));
    let r = mpcrl(&targs);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let tj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tune.join("tune.json")).unwrap()).unwrap();
    assert_eq!(tj["points"].as_array().unwrap().len(), 4);
}

/// Class 10 (the rest): error messages give an I/O cause once, write a 300-digit number in
/// scientific form and cut a 200 KB line.
#[test]
fn error_messages_are_short_and_say_their_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.json");
    let err = refused(
        &[
            "solve",
            "--problem",
            missing.to_str().unwrap(),
            "--backend",
            "sqp",
        ],
        &["missing.json"],
        AT_ONCE,
    );
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
    // an output folder that cannot be made: the cause once
    let file = write(dir.path(), "file", "x");
    let out = file.join("sub");
    let err = refused(
        &[
            "run",
            "--config",
            write(dir.path(), "tiny.toml", TINY).to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ],
        &["sub"],
        AT_ONCE,
    );
    assert_eq!(err.matches("Not a directory").count(), 1, "{err}");
    // a 300-digit number and a 200 KB line
    let huge = PROBLEM.replace("\"gamma\": 1.0", &format!("\"gamma\": {}", "9".repeat(300)));
    let p = write(dir.path(), "huge.json", &huge);
    let err = refused(
        &[
            "solve",
            "--problem",
            p.to_str().unwrap(),
            "--backend",
            "sqp",
        ],
        &["gamma", "got 1.000000e300"],
        AT_ONCE,
    );
    assert!(err.len() < 400, "{err}");
    let long = format!("name = \"tiny\" {}\n", "x".repeat(200_000));
    let t = write(dir.path(), "long.toml", &long);
    let err = refused(
        &["run", "--config", t.to_str().unwrap(), "--quiet"],
        &["long.toml", "more characters"],
        AT_ONCE,
    );
    assert!(err.len() < 5_000, "{} bytes", err.len());
}

/// Round three, class 4: an output that is one of the command's inputs (by identity, links
/// followed, or a file of an input folder) is refused before anything is written, and the
/// input stays byte for byte as it was: `dataset convert A --to A` (and onto a file of the bag
/// folder it reads), `critic fit -o` over its recording, `episode --records` over its config.
#[test]
fn an_output_over_an_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let bag = common::bags::write_bag(dir.path(), 40);
    let db = bag.join("bag_0.db3");
    let before = std::fs::read(&db).unwrap();
    let (b, d) = (bag.to_str().unwrap(), db.to_str().unwrap());
    refused(
        &["dataset", "convert", d, "--to", d],
        &["bag_0.db3 is the input", "refused"],
        AT_ONCE,
    );
    refused(
        &["dataset", "convert", b, "--to", d],
        &["bag_0.db3 is the input", "refused"],
        AT_ONCE,
    );
    // through a link to the bag's file
    #[cfg(unix)]
    {
        let link = dir.path().join("link.mcap");
        std::os::unix::fs::symlink(&db, &link).unwrap();
        refused(
            &["dataset", "convert", b, "--to", link.to_str().unwrap()],
            &["link.mcap is the input", "refused"],
            AT_ONCE,
        );
    }
    refused(
        &["critic", "fit", "--dataset", b, "--output", d],
        &["bag_0.db3 is the input", "refused"],
        AT_ONCE,
    );
    assert_eq!(std::fs::read(&db).unwrap(), before, "the bag was changed");
    let cfg = write(
        dir.path(),
        "ep.toml",
        "controller = \"mpc\"\nbackend = \"sqp\"\nhorizon_steps = 2\nduration = 0.5\n",
    );
    let text = std::fs::read(&cfg).unwrap();
    let c = cfg.to_str().unwrap();
    refused(
        &["episode", "--config", c, "--records", c],
        &["ep.toml is the input", "refused"],
        AT_ONCE,
    );
    assert_eq!(std::fs::read(&cfg).unwrap(), text, "the config was changed");
    // a fresh output beside the inputs is written
    let ok = mpcrl(&[
        "episode",
        "--config",
        c,
        "--records",
        dir.path().join("records.jsonl").to_str().unwrap(),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
}

/// Round three, class 3: two shards holding one episode (one file name) with different
/// contents are refused, naming both files, and nothing is copied; identical duplicates are
/// copied once, and the count printed is that of distinct episodes.
#[test]
fn merge_refuses_conflicting_duplicates_and_counts_distinct_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write(dir.path(), "tiny.toml", TINY);
    let a = dir.path().join("a");
    run_report(&cfg, &a);
    let files: Vec<PathBuf> = std::fs::read_dir(a.join("episodes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    assert!(!files.is_empty());
    let copy = |to: &str| {
        let d = dir.path().join(to);
        std::fs::create_dir_all(d.join("episodes")).unwrap();
        for f in &files {
            std::fs::copy(f, d.join("episodes").join(f.file_name().unwrap())).unwrap();
        }
        d
    };
    let (same, other) = (copy("same"), copy("other"));
    // the same bytes twice: one copy each
    let out = dir.path().join("m1");
    let n = mpcrl::output::merge_shards(&[a.clone(), same], &out, None).unwrap();
    assert_eq!(n, files.len());
    assert_eq!(
        std::fs::read_dir(out.join("episodes")).unwrap().count(),
        files.len()
    );
    // one episode of other results in the other shard (a well-formed episode file, its digest
    // and invariants true)
    let edited = other.join("episodes").join(files[0].file_name().unwrap());
    let mut f: mpcrl::results::EpisodeFile =
        serde_json::from_str(&std::fs::read_to_string(&edited).unwrap()).unwrap();
    f.result.final_distance *= 0.5;
    let exp = f.experiment_sha256.clone();
    f.seal(exp.as_deref());
    assert!(f.check().is_ok());
    std::fs::write(&edited, serde_json::to_string(&f).unwrap()).unwrap();
    let out = dir.path().join("m2");
    let err = mpcrl::output::merge_shards(&[a.clone(), other], &out, None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&files[0].display().to_string())
            && err.contains(&edited.display().to_string())
            && err.contains("different contents"),
        "{err}"
    );
    assert!(
        !out.join("episodes").exists(),
        "nothing is copied on a conflict"
    );
}

#[test]
fn json_nested_past_the_limit_is_an_error_not_a_stack_overflow() {
    // 10⁵ nested lists once aborted every JSON reader (the JSON5 fallback recursed until the
    // stack overflowed): a report, a problem, an episode's settings
    let d = tempfile::tempdir().unwrap();
    let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    let rep = d.path().join("rep");
    std::fs::create_dir(&rep).unwrap();
    write(&rep, "report.json", &deep);
    refused(
        &["report", "summarize", rep.to_str().unwrap()],
        &["report.json", "recursion limit"],
        AT_ONCE,
    );
    // a problem nested deeply, and one with a NaN inside, which the JSON5 reader would be asked
    // to read
    let nan = format!("{{\"x\": {}NaN{}}}", "[".repeat(50_000), "]".repeat(50_000));
    for (name, text) in [("problem.json", &deep), ("nan.json", &nan)] {
        let p = write(d.path(), name, text);
        let args = [
            "solve",
            "--problem",
            p.to_str().unwrap(),
            "--backend",
            "sqp",
        ];
        refused(&args, &[name], AT_ONCE);
    }
    // a shallow NaN is still read as JSON5 so that validation names the field
    let p = write(
        d.path(),
        "shallow.json",
        r#"{"controller": "mpc", "horizon_steps": 2, "state": [NaN, 0, 0]}"#,
    );
    let args = [
        "solve",
        "--problem",
        p.to_str().unwrap(),
        "--backend",
        "sqp",
    ];
    refused(&args, &["state"], AT_ONCE);
}
