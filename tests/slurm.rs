//! The README's sweep on a real Slurm: `mpcrl slurm --submit` (a job array of shards and the
//! merge after every task succeeds) on the single-node cluster of `scripts/slurm-local.sh`.
//!
//! Needs `sbatch` and `SLURM_CONF` (`eval "$(scripts/slurm-local.sh start)"`); without them the
//! test skips with a message, except under CI (`CI` set) or `MPCRL_REQUIRE_SLURM=1`, where it fails.

mod common;
use common::mpcrl;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;

/// The experiment of the README's "to try it" (21 episodes of 1 s).
const SMALL: &str = include_str!("../experiments/slurm-smoke.toml");

fn slurm_available() -> bool {
    let have = std::env::var_os("SLURM_CONF").is_some()
        && Command::new("sbatch").arg("--version").output().is_ok();
    if !have {
        let required = common::ci() || std::env::var("MPCRL_REQUIRE_SLURM").is_ok_and(|v| v == "1");
        let msg = "Slurm is not available: `sbatch` on PATH and SLURM_CONF are needed \
                   (eval \"$(scripts/slurm-local.sh start)\")";
        assert!(!required, "{msg}");
        eprintln!("skipping: {msg}");
    }
    have
}

/// `JobState` of a job (or of every task of an array: the distinct states, sorted).
fn states(id: &str) -> Vec<String> {
    let o = Command::new("scontrol")
        .args(["show", "job", id])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    let mut v: Vec<String> = text
        .split_whitespace()
        .filter_map(|w| w.strip_prefix("JobState="))
        .map(str::to_string)
        .collect();
    v.sort();
    v.dedup();
    v
}

fn reason(id: &str) -> String {
    let o = Command::new("scontrol")
        .args(["show", "job", id])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .find_map(|w| w.strip_prefix("Reason=").map(str::to_string))
        .unwrap_or_default()
}

/// Waits (bounded) until `done` holds for the states of `id`.
fn wait(id: &str, what: &str, limit: Duration, done: impl Fn(&[String]) -> bool) -> Vec<String> {
    let t0 = Instant::now();
    loop {
        let s = states(id);
        if done(&s) {
            return s;
        }
        assert!(
            t0.elapsed() < limit,
            "{what}: job {id} still {s:?} after {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
}

fn terminal(s: &[String]) -> bool {
    !s.is_empty()
        && s.iter().all(|x| {
            !matches!(
                x.as_str(),
                "PENDING" | "RUNNING" | "CONFIGURING" | "COMPLETING"
            )
        })
}

fn submit(cfg: &Path, out: &Path, shard_dir: &Path, tasks: Option<&str>) -> (String, String) {
    let mut args = vec![
        "slurm",
        "--submit",
        "--shards",
        "2",
        "--cpus-per-task",
        "1",
        "--time",
        "10",
        "--partition",
        "local",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--shard-dir",
        shard_dir.to_str().unwrap(),
    ];
    if let Some(t) = tasks {
        args.extend(["--tasks", t]);
    }
    let o = mpcrl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let get = |k: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(k))
            .unwrap_or_else(|| panic!("no `{k}` in {text}"))
            .to_string()
    };
    (get("array_job="), get("merge_job="))
}

fn report(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

fn without_timing(mut v: Value) -> String {
    common::strip_timing(&mut v);
    v.as_object_mut().unwrap().remove("episodes"); // computed/reused of the invocation
    serde_json::to_string_pretty(&v).unwrap()
}

#[test]
fn the_readme_sweep_runs_on_slurm_and_a_failed_shard_holds_the_merge() {
    if !slurm_available() {
        return;
    }
    let limit = Duration::from_secs(180);
    // the jobs run as the test's user on this machine: a folder they can reach
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("slurm.toml");
    std::fs::write(&cfg, SMALL).unwrap();

    // the unsharded reference
    let whole = dir.path().join("whole");
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        whole.to_str().unwrap(),
        "--quiet",
        "--jobs",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // 1. the sweep: two shards as a job array, the merge after both succeed
    let t0 = Instant::now();
    let (shard_dir, merged) = (dir.path().join("shards"), dir.path().join("merged"));
    let (array, merge) = submit(&cfg, &merged, &shard_dir, None);
    let s = wait(&merge, "merge", limit, terminal);
    assert_eq!(
        s,
        ["COMPLETED"],
        "merge {merge}: {s:?}, reason {}",
        reason(&merge)
    );
    assert_eq!(states(&array), ["COMPLETED"]);
    eprintln!(
        "slurm sweep (2 shards + merge): {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    let m = report(&merged);
    assert_eq!(m["episodes"]["computed"], 0, "the merge computed episodes");
    assert_eq!(m["episodes"]["reused"], m["episodes"]["total"]);
    assert_eq!(without_timing(m), without_timing(report(&whole)));

    // 2. a failed shard holds the merge back (afterok); its rerun completes the sweep
    let (shard_dir, merged) = (dir.path().join("shards2"), dir.path().join("merged2"));
    std::fs::create_dir_all(&shard_dir).unwrap();
    // shard 2 cannot write its episodes: its output folder is a regular file
    std::fs::write(shard_dir.join("2"), "not a folder").unwrap();
    let (array, merge) = submit(&cfg, &merged, &shard_dir, None);
    let s = wait(&array, "array", limit, terminal);
    assert!(s.contains(&"FAILED".to_string()), "array {array}: {s:?}");
    // the merge never starts: Slurm marks its dependency as never satisfied
    let t1 = Instant::now();
    while reason(&merge) != "DependencyNeverSatisfied" && t1.elapsed() < limit {
        std::thread::sleep(Duration::from_millis(250));
    }
    assert_eq!(states(&merge), ["PENDING"]);
    assert_eq!(reason(&merge), "DependencyNeverSatisfied");
    assert!(!merged.join("report.json").exists());
    let _ = Command::new("scancel").arg(&merge).status();
    // fix the cause, rerun only shard 2 with a merge of its own
    std::fs::remove_file(shard_dir.join("2")).unwrap();
    let (rerun, merge2) = submit(&cfg, &merged, &shard_dir, Some("2"));
    let s = wait(&merge2, "merge after the rerun", limit, terminal);
    assert_eq!(
        s,
        ["COMPLETED"],
        "merge {merge2}: {s:?}, reason {}",
        reason(&merge2)
    );
    assert_eq!(states(&rerun), ["COMPLETED"]);
    let m = report(&merged);
    assert_eq!(m["episodes"]["computed"], 0);
    assert_eq!(without_timing(m), without_timing(report(&whole)));
}

#[test]
fn readmes_slurm_scripts_are_what_mpcrl_slurm_prints() {
    // README quotes the output of this command; it must stay the program's output
    let args = [
        "slurm",
        "--shards",
        "16",
        "--partition",
        "short",
        "--time",
        "01:00:00",
        "--binary",
        "mpcrl",
        "--shard-dir",
        "/scratch/shards",
        "--out",
        "/scratch/reports/paper",
    ];
    let o = mpcrl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let printed = String::from_utf8_lossy(&o.stdout).to_string();
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/scaling.md"))
            .unwrap();
    assert!(
        readme.contains(&format!("`mpcrl {}`", args.join(" "))),
        "docs/scaling.md does not name the command"
    );
    let start = readme
        .find("```sh\n# array job: sbatch array.sbatch")
        .expect("docs/scaling.md's block");
    let body = &readme[start + "```sh\n".len()..];
    let block = &body[..body.find("```").unwrap()];
    assert_eq!(
        block, printed,
        "docs/scaling.md's Slurm scripts differ from `mpcrl slurm`"
    );
    assert!(
        printed.contains("#SBATCH --array=1-16\n#SBATCH --output=/scratch/shards/slurm-%A_%a.out")
    );
    // bad cluster options are refused by name before anything is written or submitted
    let o = mpcrl(&["slurm", "--shards", "2", "--time", "1;rm -rf /"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("`time`"));
}
