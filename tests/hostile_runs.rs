//! Hostile input to runs and merges: mismatched and conflicting shards, interrupts, outputs over
//! inputs.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::hostile::*;
use common::strip_timing;
use common::{mpcrl, TINY};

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
    run_quiet(&cfg, &a);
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
