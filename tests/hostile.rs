//! Hostile input, by class: each test drives the binary with members of one class and requires a
//! clear error (exit 1, the field or limit named, no panic) before any work, or a bounded,
//! well-defined result.

use std::time::{Duration, Instant};

mod common;
use common::hostile::*;
use common::{mpcrl, TINY};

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
    let (path, mut v) = run_quiet(&cfg, &out);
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
    let (path, mut v) = run_quiet(&cfg, &out);
    v["environment"]["git_commit"] = serde_json::json!("aéééééééééé");
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    // (an edited report.json no longer matches its set's manifest: read as a hand-made folder)
    std::fs::remove_file(out.join("manifest.json")).unwrap();
    let s = mpcrl(&["report", "summarize", o]);
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    assert!(String::from_utf8_lossy(&s.stdout).contains("aéééééééé"));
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
