//! Report sets that commit whole (issue 28): a folder whose write stopped half-way, on a disk
//! that filled for real, or whose files were changed afterwards, is refused by every reader;
//! two runs on one `--out` cannot mix; episode files that were edited are refused by resume
//! and by merge.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{mpcrl, TINY};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn tiny(dir: &Path) -> PathBuf {
    let p = dir.join("tiny.toml");
    std::fs::write(&p, TINY).unwrap();
    p
}

fn run(cfg: &Path, out: &Path) -> Output {
    mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--jobs",
        "1",
    ])
}

/// `report summarize`, `report open` and `report compare --fail-on-regression` on `dir`: each
/// must refuse it (exit 1, no panic) with a message holding `needle`.
fn readers_refuse(dir: &Path, needle: &str) {
    let d = dir.to_str().unwrap();
    for args in [
        vec!["report", "summarize", d],
        vec!["report", "open", d],
        vec!["report", "compare", d, d, "--fail-on-regression"],
    ] {
        let o = mpcrl(&args);
        let e = stderr(&o);
        assert_eq!(
            o.status.code(),
            Some(1),
            "{args:?} accepted a broken set: {e}"
        );
        assert!(
            !e.contains("panicked") && e.contains(needle),
            "{args:?}: {e}"
        );
    }
}

/// The readers accept `dir`.
fn readers_accept(dir: &Path) {
    let d = dir.to_str().unwrap();
    for args in [
        vec!["report", "summarize", d],
        vec!["report", "open", d],
        vec!["report", "compare", d, d, "--fail-on-regression"],
    ] {
        let o = mpcrl(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn a_changed_file_or_an_unfinished_manifest_is_refused_by_every_reader() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let o = run(&tiny(d.path()), &out);
    assert!(o.status.success(), "{}", stderr(&o));
    readers_accept(&out);
    // a page from another run
    let html = out.join("report.html");
    let page = std::fs::read_to_string(&html).unwrap();
    std::fs::write(&html, page.replace("tiny", "other")).unwrap();
    readers_refuse(&out, "report.html");
    std::fs::write(&html, &page).unwrap();
    readers_accept(&out);
    // the page gone
    std::fs::remove_file(&html).unwrap();
    readers_refuse(&out, "report.html");
    std::fs::write(&html, &page).unwrap();
    // a write that stopped after the manifest was opened
    let m = out.join("manifest.json");
    let text = std::fs::read_to_string(&m).unwrap();
    std::fs::write(
        &m,
        text.replace("\"complete\": true", "\"complete\": false"),
    )
    .unwrap();
    readers_refuse(&out, "incomplete");
}

/// A tmpfs of `size` mounted on a fresh folder (kept by the second field), unmounted when
/// dropped.
struct Tmpfs(PathBuf, #[allow(dead_code)] tempfile::TempDir);

impl Tmpfs {
    fn mount(size: &str) -> Option<Tmpfs> {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join("fs");
        std::fs::create_dir(&dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .output()
            .is_ok_and(|o| o.status.success());
        ok.then_some(Tmpfs(dir, d))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).output();
    }
}

/// Fills the file system of `dir` with one file, then gives back `free` bytes of it.
fn fill_leaving(dir: &Path, free: u64) -> PathBuf {
    use std::io::Write;
    let path = dir.join("filler");
    let mut f = std::fs::File::create(&path).unwrap();
    let block = vec![0xa5u8; 1 << 16];
    let mut len = 0u64;
    // bounded: the tmpfs is a few MiB
    for _ in 0..100_000 {
        match f.write(&block) {
            Ok(0) | Err(_) => break,
            Ok(n) => len += n as u64,
        }
    }
    let _ = f.flush();
    f.set_len(len.saturating_sub(free)).unwrap();
    path
}

#[test]
fn a_report_written_onto_a_full_disk_is_refused_until_written_whole() {
    let Some(fs) = Tmpfs::mount("16m") else {
        assert!(
            !common::ci(),
            "CI runs as root and must mount a tmpfs for the disk-full test"
        );
        eprintln!("skipped: cannot mount a tmpfs here (not root)");
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let cfg = tiny(d.path());
    let out = fs.0.join("out");
    let o = run(&cfg, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    readers_accept(&out);
    // rerun on the same folder (the episodes are reused, only the report set is rewritten) with
    // less and less room: every run that fails leaves a folder the readers refuse
    // (a run that fails before its first report file leaves the earlier set whole and sealed)
    let (mut refused, mut whole) = (0, true);
    for free in [
        4u64 << 10,
        8 << 10,
        16 << 10,
        64 << 10,
        128 << 10,
        256 << 10,
    ] {
        let before = std::fs::read(out.join("manifest.json")).unwrap();
        let filler = fill_leaving(&fs.0, free);
        let o = run(&cfg, &out);
        std::fs::remove_file(&filler).unwrap();
        if o.status.success() {
            readers_accept(&out);
            whole = true;
            continue;
        }
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert!(!e.contains("panicked"), "{e}");
        assert!(e.contains("No space left"), "{free} bytes free: {e}");
        let after = std::fs::read(out.join("manifest.json")).unwrap();
        if after == before && whole {
            readers_accept(&out); // nothing of the whole set was touched
        } else {
            readers_refuse(&out, "incomplete");
            refused += 1;
            whole = false;
        }
    }
    assert!(
        refused > 0,
        "no run ran out of space inside its report set: the test did not test it"
    );
    // with room again the set is written whole and read
    let o = run(&cfg, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    readers_accept(&out);
    drop(fs);
}

#[test]
fn a_second_run_on_one_out_is_refused_naming_the_holder_and_a_killed_holders_lock_is_stale() {
    let d = tempfile::tempdir().unwrap();
    // long enough that the first run still holds the folder when the second starts
    let long = TINY
        .replace("duration = 2.0", "duration = 3000.0")
        .replace("horizons_s = [0.2]", "horizons_s = [1.2]")
        .replace("runs = 1", "runs = 8");
    let cfg = d.path().join("long.toml");
    std::fs::write(&cfg, long).unwrap();
    let out = d.path().join("out");
    let mut first = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(["run", "--config", cfg.to_str().unwrap(), "--out"])
        .arg(&out)
        .args(["--quiet", "--jobs", "1"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // the event: the lock file names the first run (bounded wait)
    let lock = out.join(".mpcrl.lock");
    let pid = format!("pid {}", first.id());
    let t0 = std::time::Instant::now();
    while !std::fs::read_to_string(&lock).is_ok_and(|t| t.contains(&pid)) {
        assert!(
            first.try_wait().unwrap().is_none(),
            "the first run ended early"
        );
        assert!(
            t0.elapsed().as_secs() < 60,
            "the first run never locked its folder"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let second = run(&tiny(d.path()), &out);
    let e = stderr(&second);
    assert_eq!(
        second.status.code(),
        Some(1),
        "a second run on a held --out ran: {e}"
    );
    assert!(e.contains(&pid) && e.contains("in use"), "{e}");
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first run ended before the check"
    );
    // killed: the kernel drops the lock, the file still names the holder
    first.kill().unwrap();
    first.wait().unwrap();
    let third = run(&cfg.with_file_name("tiny.toml"), &out);
    let e = stderr(&third);
    assert!(third.status.success(), "{e}");
    assert!(e.contains("stale lock") && e.contains(&pid), "{e}");
    // a clean end clears the holder's line: no stale lock the next time
    let fourth = run(&cfg.with_file_name("tiny.toml"), &out);
    assert!(fourth.status.success() && !stderr(&fourth).contains("stale"));
}

/// The one episode file of a TINY run in `out`.
fn episode_file(out: &Path) -> PathBuf {
    let dir = out.join("episodes");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    files.pop().unwrap()
}

/// An edit: what it is, the words of its refusal, and the edit.
type Forgery = (
    &'static str,
    &'static str,
    fn(&mut mpcrl::results::EpisodeFile),
);

/// The edits of an episode file that resume and merge must refuse: each applied to the parsed
/// file, which is then sealed again with a correct digest (a forger who recomputes it), but for
/// the first two (an edit that leaves the old digest, and no digest).
fn forgeries() -> Vec<Forgery> {
    vec![
        ("edited, old digest", "does not match", |f| {
            f.result.accumulated_cost *= 0.5
        }),
        ("no digest", "no sha256", |f| f.sha256 = None),
        ("verified above solves", "verified", |f| {
            f.result.solves.verified = f.result.solves.solves * 100
        }),
        ("negative cost", "accumulated_cost", |f| {
            f.result.accumulated_cost = -1.0
        }),
        ("cost not the records' sum", "sum of the records", |f| {
            f.result.accumulated_cost += 1.0
        }),
        (
            "action outside the profile",
            "outside the `paper` profile",
            |f| f.result.records[3].action = [5.0, -40.0],
        ),
    ]
}

fn forge(path: &Path, i: usize) -> Vec<u8> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut f: mpcrl::results::EpisodeFile = serde_json::from_str(&text).unwrap();
    assert!(f.check().is_ok(), "{:?}", f.check());
    let (_, _, edit) = forgeries()[i];
    let digest = f.sha256.clone();
    edit(&mut f);
    if i >= 2 {
        let exp = f.experiment_sha256.clone();
        f.seal(exp.as_deref());
    } else if i == 0 {
        f.sha256 = digest;
    }
    let bytes = serde_json::to_vec(&f).unwrap();
    std::fs::write(path, &bytes).unwrap();
    bytes
}

#[test]
fn an_edited_or_impossible_episode_file_is_refused_by_resume_and_by_merge() {
    let d = tempfile::tempdir().unwrap();
    let cfg = tiny(d.path());
    let clean = d.path().join("clean");
    assert!(run(&cfg, &clean).status.success());
    let original = std::fs::read(episode_file(&clean)).unwrap();
    for (i, (what, needle, _)) in forgeries().iter().enumerate() {
        // resume
        let out = d.path().join(format!("resume-{i}"));
        std::fs::create_dir_all(out.join("episodes")).unwrap();
        let path = out
            .join("episodes")
            .join(episode_file(&clean).file_name().unwrap());
        std::fs::write(&path, &original).unwrap();
        let bytes = forge(&path, i);
        let o = run(&cfg, &out);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{what}: resume took it: {e}");
        assert!(
            e.contains(needle) && e.contains(path.to_str().unwrap()),
            "{what}: {e}"
        );
        assert_eq!(
            std::fs::read(&path).unwrap(),
            bytes,
            "{what}: the file was overwritten"
        );
        // merge of the forged shard
        let merged = d.path().join(format!("merged-{i}"));
        let o = mpcrl(&[
            "report",
            "merge",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
            out.to_str().unwrap(),
        ]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{what}: merge took it: {e}");
        assert!(e.contains(needle), "{what}: {e}");
        assert!(!merged.join("report.json").exists(), "{what}");
    }
    // the untouched file resumes and merges
    let o = mpcrl(&[
        "report",
        "merge",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        d.path().join("merged").to_str().unwrap(),
        clean.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(run(&cfg, &clean).status.success());
}

#[test]
fn a_run_whose_report_would_overwrite_its_config_or_its_replay_dataset_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    // the experiment file where the run writes its summary
    let cfg = out.join("summary.md");
    std::fs::write(&cfg, TINY).unwrap();
    let o = run(&cfg, &out);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("refused") && e.contains("summary.md"), "{e}");
    assert_eq!(std::fs::read_to_string(&cfg).unwrap(), TINY);
    // the replay dataset where the run writes its steps table
    let data = out.join("steps.csv");
    let csv = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/sim-default/states.csv"),
    )
    .unwrap();
    std::fs::write(&data, &csv).unwrap();
    let with_replay = format!(
        "{TINY}\n[replay]\ndataset = \"{}\"\ncontrollers = [\"mpc\"]\nhorizons_s = [0.2]\n",
        data.display()
    );
    let cfg = d.path().join("replay.toml");
    std::fs::write(&cfg, with_replay).unwrap();
    let o = run(&cfg, &out);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("refused") && e.contains("steps.csv"), "{e}");
    assert_eq!(std::fs::read_to_string(&data).unwrap(), csv);
    // elsewhere the same run is fine
    let o = run(&cfg, &d.path().join("elsewhere"));
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn compare_holds_costs_stabilisation_and_verified_shares_to_a_tolerance() {
    let d = tempfile::tempdir().unwrap();
    let cfg = tiny(d.path());
    let other = d.path().join("seed.toml");
    std::fs::write(&other, TINY.replace("seed = 0", "seed = 1")).unwrap();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    assert!(run(&cfg, &a).status.success());
    assert!(run(&other, &b).status.success());
    let ra: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("report.json")).unwrap()).unwrap();
    let rb: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("report.json")).unwrap()).unwrap();
    let cost = |r: &serde_json::Value| r["groups"][0]["accumulated_cost"]["mean"].as_f64().unwrap();
    let rel = (cost(&rb) - cost(&ra)).abs() / cost(&ra);
    assert!(rel > 1e-6, "the seeds gave the same cost");
    let compare = |tol: Option<String>| {
        let mut args = vec![
            "report".to_string(),
            "compare".into(),
            a.display().to_string(),
            b.display().to_string(),
            "--fail-on-regression".into(),
        ];
        if let Some(t) = tol {
            args.extend(["--cost-tolerance".into(), t]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        mpcrl(&args)
    };
    // no tolerance: another seed is no regression (no new failure, no group missing)
    assert!(compare(None).status.success());
    // below the cost difference: a regression, named
    let o = compare(Some(format!("{:e}", rel / 2.0)));
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("outside the tolerance: cost"));
    // above it (and above any share difference of one group of one episode): within
    assert!(compare(Some("1".into())).status.success());
    // the same run within the tightest tolerance
    let o = mpcrl(&[
        "report",
        "compare",
        a.to_str().unwrap(),
        a.to_str().unwrap(),
        "--fail-on-regression",
        "--cost-tolerance",
        "0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // a tolerance that is no fraction is refused
    let o = compare(Some("2".into()));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn an_unsealed_folder_is_held_to_the_schema_by_every_reader() {
    let d = tempfile::tempdir().unwrap();
    let cfg = tiny(d.path());
    let a = d.path().join("a");
    assert!(run(&cfg, &a).status.success());
    // by hand, without a manifest: one broken value at a time
    let text = std::fs::read_to_string(a.join("report.json")).unwrap();
    let good: serde_json::Value = serde_json::from_str(&text).unwrap();
    type Break = fn(&mut serde_json::Value);
    let cases: [(&str, Break); 4] = [
        ("/groups/0/success_rate", |r| {
            r["groups"][0]["success_rate"] = 7.5.into()
        }),
        ("/groups/0/latency_s/p50", |r| {
            r["groups"][0]["latency_s"]["p50"] = (-1.0).into()
        }),
        ("groups[1]", |r| {
            let g = r["groups"][0].clone();
            r["groups"].as_array_mut().unwrap().push(g)
        }),
        ("schema_version", |r| *r = serde_json::json!([1, 2])),
    ];
    for (k, (needle, break_it)) in cases.into_iter().enumerate() {
        let b = d.path().join(format!("unsealed{k}"));
        std::fs::create_dir(&b).unwrap();
        for f in ["episodes.csv", "groups.csv"] {
            std::fs::copy(a.join(f), b.join(f)).unwrap();
        }
        let mut r = good.clone();
        break_it(&mut r);
        std::fs::write(b.join("report.json"), r.to_string()).unwrap();
        // the readers of report.json (`report open` shows the page only)
        let d = b.to_str().unwrap();
        for args in [
            vec!["report", "summarize", d],
            vec!["report", "compare", d, d, "--fail-on-regression"],
        ] {
            let o = mpcrl(&args);
            let e = stderr(&o);
            assert_eq!(o.status.code(), Some(1), "{args:?} accepted: {e}");
            assert!(
                !e.contains("panicked") && e.contains(needle),
                "{args:?}: {e}"
            );
        }
    }
    // the unbroken copy passes, with the warning
    let b = d.path().join("unsealed");
    std::fs::create_dir(&b).unwrap();
    for f in ["report.json", "report.html", "episodes.csv", "groups.csv"] {
        std::fs::copy(a.join(f), b.join(f)).unwrap();
    }
    readers_accept(&b);
}
