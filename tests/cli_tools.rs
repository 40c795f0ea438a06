//! The command line's other tools: replay, deadlines, critic fit, bench, streamed records.

mod common;
use common::cli::*;
use common::mpcrl;

use std::path::{Path, PathBuf};
use std::process::Output;

use serde_json::Value;

#[test]
fn replay_runs_every_backend_on_the_same_states_and_judges_them() {
    let out = mpcrl(&[
        "replay",
        "--dataset",
        "default",
        "--controller",
        "mpc",
        "--backend",
        "sqp,lbfgs,panoc",
        "--horizon-steps",
        "4",
        "--max-steps",
        "40",
        "--goal",
        "0,0,0",
        "--json",
    ]);
    let v = ok_json(&out);
    assert_eq!(v["dataset"]["states"], 40);
    assert_eq!(v["dataset"]["digest"]["sha256"].as_str().unwrap().len(), 64);
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 40);
    for s in steps {
        let b = s["backends"].as_object().unwrap();
        assert_eq!(b.len(), 3);
        // the harness's objectives agree at every state: one problem, three solvers
        let objs: Vec<f64> = b
            .values()
            .map(|x| x["objective"].as_f64().unwrap())
            .collect();
        let lo = objs.iter().copied().fold(f64::INFINITY, f64::min);
        for (k, x) in b {
            assert!(x["gap"].as_f64().unwrap() <= 1e-6, "{k}: {x}");
            assert!(x["objective"].as_f64().unwrap() - lo <= 1e-6 * lo.abs().max(1.0));
        }
    }
    for k in ["sqp", "lbfgs", "panoc"] {
        let s = &v["summary"][k]["solves"];
        assert_eq!(s["solves"], 40, "{k}");
        assert_eq!(s["verified"], 40, "{k}: {s}");
    }
}

/// The deadline, 1 µs, is shorter than any L-BFGS iteration at N = 12 (one gradient alone takes
/// longer), so it is reached whatever the machine's speed: the event is the deadline status,
/// not a time.
#[test]
fn a_deadline_from_the_flag_or_the_experiment_bounds_every_solve() {
    let out = mpcrl(&[
        "episode",
        "--controller",
        "sql",
        "--backend",
        "lbfgs",
        "--horizon-steps",
        "12",
        "--pred-step",
        "0.2",
        "--duration",
        "1",
        "--deadline",
        "0.000001",
        "--json",
    ]);
    let v = ok_json(&out);
    assert!(
        v["solves"]["claimed"]["deadline"].as_u64().unwrap() > 0,
        "{}",
        v["solves"]
    );
    assert_eq!(v["fallbacks"], 0);
    let dir = tempfile::tempdir().unwrap();
    let cfg = write(
        dir.path(),
        "d.toml",
        &common::experiment(
            &[
                ("name", "\"deadline\""),
                ("controllers", "[\"sql\"]"),
                ("backends", "[\"lbfgs\"]"),
                ("horizons_s", "[2.4]"),
                ("pred_step", "0.2"),
                ("duration", "1.0"),
                ("starts", "[[-2.0, -2.0, 0.0]]"),
                ("noise_std", "[0.0, 0.0]"),
                ("actuator_lag", "0.0"),
                ("deadline", "0.000001"),
            ],
            "",
        ),
    );
    let out_dir = dir.path().join("out");
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap())
            .unwrap();
    let g = &r["groups"][0];
    assert!(
        g["solves"]["claimed"]["deadline"].as_u64().unwrap() > 0,
        "{}",
        g["solves"]
    );
    assert_eq!(r["settings"]["experiment"]["deadline"], 0.000001);
    // a deadline too large for a duration is refused by name, not a panic
    fails_naming(
        &[
            "episode",
            "--controller",
            "mpc",
            "--backend",
            "sqp",
            "--horizon-steps",
            "2",
            "--deadline",
            "1e300",
        ],
        "deadline",
    );
}

/// `mpcrl dataset simulate` for `secs` seconds into `dir/sim` (it must succeed).
fn simulated(dir: &Path, secs: &str) -> PathBuf {
    let sim = dir.join("sim");
    let o = mpcrl(&[
        "dataset",
        "simulate",
        "-o",
        sim.to_str().unwrap(),
        "--duration",
        secs,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    sim
}

/// `mpcrl critic fit` of the recording `csv` toward the origin into `critic`.
fn critic_fit(csv: &Path, critic: &Path) -> Output {
    let (c, o) = (csv.to_str().unwrap(), critic.to_str().unwrap());
    mpcrl(&["critic", "fit", "--dataset", c, "--goal", "0,0,0", "-o", o])
}

#[test]
fn critic_fit_writes_a_critic_that_episodes_read() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulated(dir.path(), "10");
    let critic = dir.path().join("critic.json");
    let o = critic_fit(&sim.join("states.csv"), &critic);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c: Value = serde_json::from_str(&std::fs::read_to_string(&critic).unwrap()).unwrap();
    assert_eq!(c["features"], "quadratic");
    assert_eq!(c["theta"].as_array().unwrap().len(), 15);
    // 10 s at dt 0.1 s: 100 samples, each a transition (the recording's last one is terminal)
    assert_eq!(c["transitions"], 100);
    let v = ok_json(&mpcrl(&[
        "episode",
        "--controller",
        "rql",
        "--backend",
        "sqp",
        "--horizon-steps",
        "4",
        "--duration",
        "1",
        "--critic",
        critic.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v["config"]["critic_file"], critic.to_str().unwrap());
    // an experiment starts every RQL/SQL episode from the file (`critic_file`), and a prediction
    // step that is no whole number of control periods is refused
    let exp = |pred: f64, feat: &str| {
        common::experiment(
            &[
                ("name", "\"fromfile\""),
                ("controllers", "[\"rql\"]"),
                ("pred_step", &pred.to_string()),
                ("duration", "1.0"),
                ("starts", "[[-2.0, -2.0, 0.0]]"),
                ("noise_std", "[0.0, 0.0]"),
                ("actuator_lag", "0.0"),
                ("critic_features", &format!("\"{feat}\"")),
                ("critic_file", &format!("{:?}", critic.to_str().unwrap())),
                ("probe_every", "1000"),
            ],
            "",
        )
    };
    let cfg = dir.path().join("fromfile.toml");
    std::fs::write(&cfg, exp(0.1, "quadratic")).unwrap();
    let out = dir.path().join("fromfile");
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ep = std::fs::read_dir(out.join("episodes"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let e: Value = serde_json::from_str(&std::fs::read_to_string(ep).unwrap()).unwrap();
    assert_eq!(
        e["result"]["config"]["critic_file"],
        critic.to_str().unwrap()
    );
    assert_eq!(e["result"]["critic"]["theta"].as_array().unwrap().len(), 15);
    // features that disagree with the file's are refused, not silently overridden
    std::fs::write(&cfg, exp(0.1, "quad-nomix")).unwrap();
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("disagrees with the critic file"),
        "{err}"
    );
    std::fs::write(&cfg, exp(0.15, "quadratic")).unwrap();
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("`pred_step`") && err.contains("whole multiple"),
        "{err}"
    );
}

#[test]
fn bench_writes_verdicts_profiles_and_curves() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let mut args = vec![
        "bench".to_string(),
        "--repeat".into(),
        "1".into(),
        "--ns".into(),
        "2,4".into(),
        "--out".into(),
        out.display().to_string(),
    ];
    let cases = common::shared("oracle/cases.json");
    if let Some(c) = &cases {
        args.extend(["--cases".into(), c.display().to_string()]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = mpcrl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    // the page: the targets table and every figure written, inline
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    let svgs = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert!(svgs >= 3);
    assert_eq!(page.matches("<figure id=\"fig-").count(), svgs);
    assert!(
        page.contains("<td>cost+gradient, mpc, N = 12</td>"),
        "targets table missing"
    );
    // the growth figure's log N axis labels every N measured, the small ones included
    let svg = std::fs::read_to_string(out.join("scaling.svg")).unwrap();
    for n in ["2", "4"] {
        assert!(
            svg.contains(&format!(">\n{n}\n</text>")),
            "no tick label {n}"
        );
    }
    // `report page` redraws the figures and the page from bench.json alone, identically
    std::fs::remove_file(out.join("scaling.svg")).unwrap();
    std::fs::remove_file(out.join("report.html")).unwrap();
    let o = mpcrl(&["report", "page", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(out.join("scaling.svg")).unwrap(),
        svg
    );
    let again = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert_eq!(again.matches("<figure id=\"fig-").count(), svgs);
    let o = mpcrl(&["report", "page", dir.path().to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("neither bench.json nor tune.json"),
        "{err}"
    );
    // warm per-step rows carry the harness's verdict
    let rows: Vec<&Value> = b["targets"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| !t["backend"].is_null())
        .collect();
    assert_eq!(rows.len(), 5);
    for t in &rows {
        assert_eq!(t["solves"]["solves"], 300, "{t}");
    }
    let sqp = rows.iter().find(|t| t["backend"] == "sqp").unwrap();
    assert!(
        sqp["solves"]["success_rate"].as_f64().unwrap() > 0.9,
        "{sqp}"
    );
    let ids: Vec<&str> = b["accuracy"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["id"].as_str().unwrap())
        .collect();
    assert!(ids.contains(&"replay_mpc_n12"), "{ids:?}");
    if cases.is_some() {
        assert!(
            ids.contains(&"oracle_n12") && ids.contains(&"oracle_n2"),
            "{ids:?}"
        );
        // the oracle cases are solved by the converging backends fast enough for the passes
        // (a replay median within SLOW_STEP_S, 5 ms: a loaded machine may leave one out)
        for k in ["sqp", "lbfgs", "panoc"] {
            let row = rows.iter().find(|t| t["backend"] == k).unwrap();
            if row["value"].as_f64().unwrap() <= mpcrl::bench::SLOW_STEP_S {
                assert_eq!(b["case_solves"][k]["verified"], 50, "{k}");
            } else {
                assert!(b["case_solves"][k].is_null(), "{k}: {row}");
            }
        }
        assert_eq!(
            b["case_solves"]["sqp"]["verified"], 50,
            "sqp, about 0.1 ms a step, is always within"
        );
        assert_eq!(
            b["provenance"]["problems"][0]["sha256"]
                .as_str()
                .unwrap()
                .len(),
            64
        );
    }
    for id in ids {
        for f in [format!("profile_{id}.svg"), format!("convergence_{id}.svg")] {
            let svg = std::fs::read_to_string(out.join(&f)).unwrap();
            assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "{f}");
        }
    }
}

#[test]
fn records_stream_every_step_as_json_lines_equal_to_the_kept_records() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("steps.jsonl");
    let common_args = [
        "episode",
        "--controller",
        "rql",
        "--backend",
        "sqp",
        "--horizon-steps",
        "4",
        "--duration",
        "3",
        "--json",
    ];
    let kept = ok_json(&mpcrl(&common_args));
    let mut args = common_args.to_vec();
    args.extend(["--records", rec.to_str().unwrap()]);
    let streamed = ok_json(&mpcrl(&args));
    assert_eq!(
        streamed["records"].as_array().unwrap().len(),
        0,
        "records are streamed"
    );
    let lines: Vec<Value> = std::fs::read_to_string(&rec)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let want = kept["records"].as_array().unwrap();
    assert_eq!(lines.len(), 30);
    assert_eq!(lines.len(), want.len());
    for (a, b) in lines.iter().zip(want) {
        for k in [
            "t",
            "state",
            "action",
            "stage_cost",
            "objective",
            "status",
            "verified",
        ] {
            assert_eq!(a[k], b[k], "{k}");
        }
    }
    assert_eq!(streamed["accumulated_cost"], kept["accumulated_cost"]);
}

/// Output paths that are not regular files (issue 12, class 1): a FIFO is written into, never
/// renamed over, and stays a FIFO; a folder is refused with an error naming it, and stays. (A
/// character device is classified by `src/io.rs`'s unit test; writing to /dev/null here would
/// replace it, as root, if the rule broke.)
#[cfg(unix)]
#[test]
fn records_into_a_fifo_are_streamed_and_a_folder_is_refused() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("steps.fifo");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    let (tx, rx) = std::sync::mpsc::channel();
    let reader_path = fifo.clone();
    std::thread::spawn(move || {
        // blocks until the writer opens the FIFO
        let text = std::fs::read_to_string(&reader_path).unwrap_or_default();
        let _ = tx.send(text);
    });
    let args = [
        "episode",
        "--controller",
        "mpc",
        "--backend",
        "sqp",
        "--horizon-steps",
        "4",
        "--duration",
        "2",
        "--records",
        fifo.to_str().unwrap(),
    ];
    let out = mpcrl(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = rx
        .recv_timeout(std::time::Duration::from_secs(60))
        .expect("the reader got the records");
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 20, "2 s at dt 0.1 s");
    assert!(std::fs::symlink_metadata(&fifo)
        .unwrap()
        .file_type()
        .is_fifo());
    // a folder as the output: refused, named, untouched
    let folder = dir.path().join("a-folder");
    std::fs::create_dir(&folder).unwrap();
    let mut args = args.to_vec();
    let last = args.len() - 1;
    args[last] = folder.to_str().unwrap();
    let out = mpcrl(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("a-folder") && err.contains("is a folder"),
        "{err}"
    );
    assert!(folder.is_dir());
}

/// `critic fit` on a recording too short for the critic's weights is refused,
/// saying how many transitions it found and needs, and writes no critic (it reported "1
/// transitions … converged"); `dataset identify` on recordings of two samples exits 1 saying
/// nothing could be fitted, and writes nothing (it exited 0 with "0 row(s)").
#[test]
fn fits_with_too_little_data_are_refused_saying_so() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulated(dir.path(), "1");
    let critic = dir.path().join("critic.json");
    let csv = sim.join("states.csv");
    let o = critic_fit(&csv, &critic);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{e}");
    assert!(
        e.contains("10 transition(s)") && e.contains("needs at least 15"),
        "{e}"
    );
    assert!(!critic.exists());
    // two samples with commands: nothing to identify
    let two = write(
        dir.path(),
        "two.csv",
        "t,x,y,yaw,v,omega,cmd_v,cmd_omega\n0.0,0.0,0.0,0.0,0.0,0.0,0.1,0.0\n0.1,0.01,0.0,0.0,0.1,0.0,0.1,0.0\n",
    );
    let out = dir.path().join("identify");
    let o = mpcrl(&[
        "dataset",
        "identify",
        two.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{e}");
    assert!(
        e.contains("no recording could be fitted") && e.contains("two.csv"),
        "{e}"
    );
    assert!(!out.join("identify.json").exists());
}
