//! `mpcrl run` killed, resumed and sharded: whole files, reuse, stale temporaries, shards in one
//! folder and their merge equal to the unsharded run.

mod common;
use common::run::*;
use common::{mpcrl, strip_timing};

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

#[test]
fn a_killed_run_leaves_whole_files_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("k.toml");
    // every 5th solve sleeps 10 ms (the fault injector): an episode of 100 steps takes at least
    // 0.2 s on any machine, so the kills below land mid-run however fast the solvers are
    let text = small()
        .replace("duration = 3.0", "duration = 10.0")
        .replace(
            "backends = [\"sqp\", \"nelder-mead\"]",
            "backends = [\"sqp\", \"lbfgs\"]",
        )
        .replace(
            "[backend.nelder-mead]",
            "[faults]\nslow_every = 5\nslow_s = 0.01\n[backend.nelder-mead]",
        );
    std::fs::write(&cfg, &text).unwrap();
    let out = dir.path().join("out");
    let episodes = out.join("episodes");
    let args = [
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--jobs",
        "2",
    ];
    let count = |p: &Path| {
        std::fs::read_dir(p).map_or(0, |d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().ends_with(".json"))
                .count()
        })
    };
    let mut kills = 0;
    for target in [3, 9, 15, 22, 30] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        while count(&episodes) < target && t0.elapsed() < Duration::from_secs(60) {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            kills += 1;
        }
        child.wait().unwrap();
        // every episode file present is whole
        for e in std::fs::read_dir(&episodes).unwrap().flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.ends_with(".json") {
                let v: Value = serde_json::from_str(&std::fs::read_to_string(e.path()).unwrap())
                    .unwrap_or_else(|err| panic!("{name}: {err}"));
                assert!(v["result"]["records"].is_array());
            }
        }
        assert!(
            !out.join("report.json").exists() || kills == 0,
            "no report before the run finished"
        );
    }
    assert!(
        kills >= 3,
        "the run finished too fast to be killed ({kills} kills)"
    );
    let before = count(&episodes);
    let o = mpcrl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    validate(&report);
    let total = report["episodes"]["total"].as_u64().unwrap() as usize;
    assert_eq!(
        report["episodes"]["reused"].as_u64().unwrap() as usize,
        before,
        "finished episodes were redone"
    );
    assert_eq!(
        report["episodes"]["computed"].as_u64().unwrap() as usize,
        total - before
    );
    assert!(std::fs::read_dir(&episodes)
        .unwrap()
        .flatten()
        .all(|e| !e.file_name().to_string_lossy().starts_with(".mpcrl-tmp-")));
    // the resumed report equals an uninterrupted run's, timing fields aside
    let fresh = dir.path().join("fresh");
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        fresh.to_str().unwrap(),
        "--quiet",
        "--jobs",
        "2",
    ]);
    assert!(o.status.success());
    let other: Value =
        serde_json::from_str(&std::fs::read_to_string(fresh.join("report.json")).unwrap()).unwrap();
    let strip = |r: &Value| {
        let mut v = r.clone();
        strip_timing(&mut v);
        v.as_object_mut().unwrap().remove("episodes"); // computed/reused differ by design
        serde_json::to_string_pretty(&v).unwrap()
    };
    assert_eq!(
        strip(&report),
        strip(&other),
        "the resumed report differs from an uninterrupted run's"
    );
}

/// Two shards running at the same time into one `--out` folder (issue 12, class 5): each
/// cleans up only what a finished mpcrl process left, so neither deletes the other's in-flight
/// files; both succeed, and the folder merges into the report of an unsharded run.
#[test]
fn two_concurrent_shards_share_one_folder() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("s.toml");
    // every 3rd solve sleeps 5 ms: the two processes overlap for the whole run
    let text = small().replace("duration = 3.0", "duration = 2.0").replace(
        "[backend.nelder-mead]",
        "[faults]\nslow_every = 3\nslow_s = 0.005\n[backend.nelder-mead]",
    );
    std::fs::write(&cfg, &text).unwrap();
    let c = cfg.to_str().unwrap();
    let shared = dir.path().join("shared");
    let children: Vec<_> = (1..=2)
        .map(|i| {
            Command::new(env!("CARGO_BIN_EXE_mpcrl"))
                .args([
                    "run",
                    "--config",
                    c,
                    "--out",
                    shared.to_str().unwrap(),
                    "--quiet",
                    "--jobs",
                    "1",
                    "--shard",
                    &format!("{i}/2"),
                ])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for ch in children {
        let o = ch.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let whole = dir.path().join("whole");
    assert!(mpcrl(&[
        "run",
        "--config",
        c,
        "--out",
        whole.to_str().unwrap(),
        "--quiet"
    ])
    .status
    .success());
    let merged = dir.path().join("merged");
    let o = mpcrl(&[
        "report",
        "merge",
        "--config",
        c,
        "--out",
        merged.to_str().unwrap(),
        shared.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let load = |p: &Path| -> Value {
        let mut v: Value =
            serde_json::from_str(&std::fs::read_to_string(p.join("report.json")).unwrap()).unwrap();
        strip_timing(&mut v);
        v.as_object_mut().unwrap().remove("episodes");
        v
    };
    assert_eq!(
        serde_json::to_string_pretty(&load(&whole)).unwrap(),
        serde_json::to_string_pretty(&load(&merged)).unwrap()
    );
}

#[test]
fn merged_shards_equal_the_unsharded_report_but_for_timing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("s.toml");
    std::fs::write(&cfg, small().replace("duration = 3.0", "duration = 2.0")).unwrap();
    let c = cfg.to_str().unwrap();
    let whole = dir.path().join("whole");
    assert!(mpcrl(&[
        "run",
        "--config",
        c,
        "--out",
        whole.to_str().unwrap(),
        "--quiet"
    ])
    .status
    .success());
    let mut shards = Vec::new();
    for i in 1..=3 {
        let d = dir.path().join(format!("shard{i}"));
        let o = mpcrl(&[
            "run",
            "--config",
            c,
            "--out",
            d.to_str().unwrap(),
            "--quiet",
            "--shard",
            &format!("{i}/3"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(!d.join("report.json").exists(), "a shard writes no report");
        shards.push(d.to_str().unwrap().to_string());
    }
    let merged = dir.path().join("merged");
    let mut args = vec![
        "report",
        "merge",
        "--config",
        c,
        "--out",
        merged.to_str().unwrap(),
    ];
    args.extend(shards.iter().map(String::as_str));
    let o = mpcrl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let load = |p: &Path| -> Value {
        let mut v: Value =
            serde_json::from_str(&std::fs::read_to_string(p.join("report.json")).unwrap()).unwrap();
        strip_timing(&mut v);
        v.as_object_mut().unwrap().remove("episodes"); // computed/reused: bookkeeping of the invocation
        v
    };
    let (a, b) = (load(&whole), load(&merged));
    assert_eq!(
        serde_json::to_string_pretty(&a).unwrap(),
        serde_json::to_string_pretty(&b).unwrap()
    );
    let m: Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(
        m["episodes"]["computed"], 0,
        "the merge recomputed episodes"
    );
    // a bad shard spec is refused
    let o = mpcrl(&[
        "run",
        "--config",
        c,
        "--out",
        merged.to_str().unwrap(),
        "--shard",
        "4/3",
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--shard"));
}

#[test]
fn a_resume_removes_stale_temporaries_redoes_truncated_files_and_reuses_nothing_after_a_change() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("r.toml");
    let text = small().replace("duration = 3.0", "duration = 1.0");
    std::fs::write(&cfg, &text).unwrap();
    let out = dir.path().join("out");
    let run = || run_report(&cfg, &out, &["--jobs", "1"])["episodes"].clone();
    let first = run();
    let total = first["total"].as_u64().unwrap();
    assert_eq!(first["computed"], total);
    // a killed run's leftovers: a temporary of write_atomic (named with the PID of a process
    // that is gone: past the kernel's pid_max) and a truncated episode file; beside them a
    // user's own `.tmp` file, which must stay
    let episodes = out.join("episodes");
    let stale = episodes.join(".mpcrl-tmp-4999999-KILLED");
    std::fs::write(&stale, "{\"id\": \"half").unwrap();
    // this machine's tagged temporary of a gone process goes too; another machine's stays (its
    // pid says nothing here: the folder may be shared by shards on several nodes)
    let tagged = episodes.join(format!(
        ".mpcrl-tmp-{}-4999999-KILLED",
        mpcrl::io::host_tag()
    ));
    std::fs::write(&tagged, "half").unwrap();
    let elsewhere = episodes.join(".mpcrl-tmp-hsomeothernode-4999999-WRITING");
    std::fs::write(&elsewhere, "in flight").unwrap();
    let users = episodes.join(".tmp-notes-of-a-user");
    std::fs::write(&users, "mine").unwrap();
    let mut files: Vec<_> = std::fs::read_dir(&episodes)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    let victim = &files[0];
    let bytes = std::fs::read(victim).unwrap();
    std::fs::write(victim, &bytes[..bytes.len() / 2]).unwrap();
    let second = run();
    assert!(!stale.exists(), "the stale temporary was left behind");
    assert!(
        !tagged.exists(),
        "this machine's stale temporary was left behind"
    );
    assert!(
        elsewhere.exists(),
        "another machine's temporary was removed"
    );
    assert_eq!(
        std::fs::read_to_string(&users).unwrap(),
        "mine",
        "a user's file was touched"
    );
    std::fs::remove_file(&users).unwrap();
    assert_eq!(
        second["computed"], 1,
        "only the truncated episode is redone: {second}"
    );
    assert_eq!(second["reused"], total - 1);
    let redone: Value = serde_json::from_str(&std::fs::read_to_string(victim).unwrap()).unwrap();
    assert!(redone["result"]["records"].is_array());
    // a changed setting: nothing may be reused
    std::fs::write(&cfg, text.replace("duration = 1.0", "duration = 1.5")).unwrap();
    let third = run();
    assert_eq!(
        third["reused"], 0,
        "episodes of another duration were reused: {third}"
    );
    assert_eq!(third["computed"], total);
}
