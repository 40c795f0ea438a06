//! The command line: outputs, and bad input ending with a named field and a non-zero exit.

mod common;
use common::mpcrl;

use std::path::{Path, PathBuf};
use std::process::Output;

use serde_json::Value;

const GOOD: &str = r#"{
  "controller": "rql",
  "state": [-2.0, 2.0, -1.5707963267948966],
  "goal": [0.0, 0.0, 0.0],
  "horizon_steps": 2,
  "pred_step": 0.1,
  "weights": [1, 10, 1, 0, 0],
  "gamma": 1.0,
  "v_max": 0.22, "omega_max": 2.48,
  "critic": {"features": "quadratic",
             "theta": [2.0, 0.0, 0.0, 1.6, 0.0, 12.0, 2.4, -0.6, 0.0, 1.5, 0.0, 0.2, 0.5, 0.0, 0.05]}
}"#;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Asserts that `out` is a success and parses its standard output as JSON.
fn ok_json(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn fails_naming(args: &[&str], needle: &str) {
    let out = mpcrl(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: stderr does not name `{needle}`:\n{err}"
    );
}

#[test]
fn solve_prints_the_contract_keys() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "p.json", GOOD);
    for backend in ["sqp", "lbfgs", "nelder-mead"] {
        let out = mpcrl(&[
            "solve",
            "--problem",
            p.to_str().unwrap(),
            "--backend",
            backend,
            "--repeat",
            "3",
            "--json",
        ]);
        let v = ok_json(&out);
        for key in [
            "objective",
            "actions",
            "status",
            "iterations",
            "solve_time_s",
        ] {
            assert!(v.get(key).is_some(), "{backend}: no `{key}`");
        }
        assert_eq!(v["actions"].as_array().unwrap().len(), 2);
        // the harness's verdict over the 3 solves, and the problem file's digest
        let digest = v["problem_digest"]["sha256"].as_str().unwrap();
        assert_eq!(digest.len(), 64);
        assert_eq!(v["solves"]["solves"], 3, "{backend}");
        let verified = v["verified"].as_bool().unwrap();
        assert_eq!(
            v["solves"]["verified"].as_u64().unwrap(),
            if verified { 3 } else { 0 },
            "{backend}: {}",
            v["solves"]
        );
        if backend != "nelder-mead" {
            assert!(verified, "{backend}: {}", v["verification"]);
            assert_eq!(v["claimed_not_verified"], false);
            assert_eq!(v["solves"]["success_rate"], 1.0);
            let pg = v["verification"]["projected_gradient"].as_f64().unwrap();
            let j = v["objective"].as_f64().unwrap();
            assert!(pg <= v["stationarity_tol"].as_f64().unwrap() * (1.0 + j.abs()));
        }
        // a tolerance only an exactly stationary point meets (a vertex optimum, all actions on
        // their bounds, as the active-set steps of sqp find): verified exactly when the
        // harness's own measure is zero, whatever the backend claims
        let exact = v["verification"]["projected_gradient"].as_f64().unwrap() == 0.0;
        let strict = ok_json(&mpcrl(&[
            "solve",
            "--problem",
            p.to_str().unwrap(),
            "--backend",
            backend,
            "--tol",
            "1e-300",
            "--json",
        ]));
        assert_eq!(
            strict["solves"]["verified"],
            if exact { 1 } else { 0 },
            "{backend}: {}",
            strict["solves"]
        );
        // this problem is case 37 of the oracle: IPOPT's optimum is 96.20197539360566
        let rel = (v["objective"].as_f64().unwrap() - 96.20197539360566).abs() / 96.2;
        assert!(rel < 1e-3, "{backend}: objective {}", v["objective"]);
    }
}

#[test]
fn solve_accepts_a_horizon_in_seconds_and_an_initial_guess() {
    let dir = tempfile::tempdir().unwrap();
    let text = GOOD.replace("\"horizon_steps\": 2,", "\"horizon\": 0.2,");
    let p = write(dir.path(), "p.json", &text);
    let init = write(dir.path(), "init.json", "[[0.1, 0.0], [0.1, 0.0]]");
    let out = mpcrl(&[
        "solve",
        "--problem",
        p.to_str().unwrap(),
        "--backend",
        "sqp",
        "--init",
        init.to_str().unwrap(),
        "--json",
    ]);
    let v = ok_json(&out);
    assert_eq!(v["horizon_steps"], 2);
    let bad_init = write(dir.path(), "bad_init.json", "[[0.1, 0.0]]");
    fails_naming(
        &[
            "solve",
            "--problem",
            p.to_str().unwrap(),
            "--backend",
            "sqp",
            "--init",
            bad_init.to_str().unwrap(),
        ],
        "actions",
    );
    // wrong forms say which forms are accepted, and where (not "data did not match any variant
    // of untagged enum RawInit")
    for (name, text, needle) in [
        (
            "number.json",
            "3",
            "expected [[v, omega], …] or {\"actions\": [[v, omega], …]}, got a number",
        ),
        (
            "noactions.json",
            "{\"acts\": []}",
            "the object has no `actions`",
        ),
        (
            "strings.json",
            "[[0.1, 0.0], [\"a\", 0.0]]",
            "`actions[1]`: expected [v, omega] (two numbers), got a list",
        ),
        (
            "scalar.json",
            "{\"actions\": [[0.1, 0.0], 7]}",
            "`actions[1]`: expected [v, omega] (two numbers), got a number",
        ),
    ] {
        let f = write(dir.path(), name, text);
        let args = [
            "solve",
            "--problem",
            p.to_str().unwrap(),
            "--backend",
            "sqp",
            "--init",
            f.to_str().unwrap(),
        ];
        let o = mpcrl(&args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && e.contains(needle) && !e.contains("untagged"),
            "{name}: {e}"
        );
    }
}

#[test]
fn bad_problem_files_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "missing_state",
            GOOD.replace("\"state\": [-2.0, 2.0, -1.5707963267948966],", ""),
            "state",
        ),
        (
            "missing_controller",
            GOOD.replace("\"controller\": \"rql\",", ""),
            "controller",
        ),
        (
            "short_theta",
            GOOD.replace("0.5, 0.0, 0.05]", "0.5, 0.0]"),
            "critic.theta",
        ),
        ("nan", GOOD.replace("[-2.0, 2.0,", "[NaN, 2.0,"), "state[0]"),
        (
            "infinity",
            GOOD.replace("\"gamma\": 1.0", "\"gamma\": Infinity"),
            "gamma",
        ),
        (
            "huge",
            GOOD.replace("\"pred_step\": 0.1", "\"pred_step\": 1e999"),
            "pred_step",
        ),
        (
            "zero_horizon",
            GOOD.replace("\"horizon_steps\": 2", "\"horizon_steps\": 0"),
            "horizon_steps",
        ),
        (
            "negative_horizon",
            GOOD.replace("\"horizon_steps\": 2,", "\"horizon\": -0.5,"),
            "horizon",
        ),
        (
            "fractional_horizon",
            GOOD.replace("\"horizon_steps\": 2", "\"horizon_steps\": 2.5"),
            "horizon_steps",
        ),
        (
            "unknown_controller",
            GOOD.replace("\"rql\"", "\"lqr\""),
            "controller",
        ),
        (
            "zero_v_max",
            GOOD.replace("\"v_max\": 0.22", "\"v_max\": 0"),
            "v_max",
        ),
        (
            "negative_omega_max",
            GOOD.replace("\"omega_max\": 2.48", "\"omega_max\": -2.48"),
            "omega_max",
        ),
        (
            "unknown_features",
            GOOD.replace("\"quadratic\"", "\"cubic\""),
            "critic.features",
        ),
        (
            "state_length",
            GOOD.replace("[-2.0, 2.0, -1.5707963267948966]", "[-2.0, 2.0]"),
            "state",
        ),
        (
            "text_in_number",
            GOOD.replace("\"pred_step\": 0.1", "\"pred_step\": \"fast\""),
            "pred_step",
        ),
        ("truncated", GOOD[..GOOD.len() / 2].to_string(), "p.json"),
        ("empty", String::new(), "p.json"),
    ];
    for (name, text, needle) in cases {
        let p = write(dir.path(), "p.json", &text);
        eprintln!("case {name}");
        fails_naming(
            &[
                "solve",
                "--problem",
                p.to_str().unwrap(),
                "--backend",
                "sqp",
            ],
            needle,
        );
    }
    fails_naming(
        &[
            "solve",
            "--problem",
            "/nonexistent/p.json",
            "--backend",
            "sqp",
        ],
        "/nonexistent/p.json",
    );
}

#[test]
fn bad_flags_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "p.json", GOOD);
    let ps = p.to_str().unwrap();
    fails_naming(
        &["solve", "--problem", ps, "--backend", "ipopt"],
        "--backend",
    );
    fails_naming(
        &[
            "solve",
            "--problem",
            ps,
            "--backend",
            "sqp",
            "--repeat",
            "0",
        ],
        "--repeat",
    );
    let ep = [
        "episode",
        "--backend",
        "sqp",
        "--horizon-steps",
        "2",
        "--duration",
        "1",
    ];
    fails_naming(
        &[&ep[..], &["--controller", "pid"]].concat(),
        "--controller",
    );
    fails_naming(
        &[&ep[..], &["--controller", "mpc", "--start", "-2,-2"]].concat(),
        "--start",
    );
    fails_naming(
        &[&ep[..], &["--controller", "mpc", "--dt", "-0.1"]].concat(),
        "dt",
    );
    fails_naming(
        &[&ep[..], &["--controller", "mpc", "--duration", "0"]].concat(),
        "duration",
    );
    fails_naming(
        &[
            "episode",
            "--controller",
            "mpc",
            "--backend",
            "sqp",
            "--horizon-steps",
            "0",
        ],
        "horizon_steps",
    );
    fails_naming(
        &["episode", "--controller", "mpc", "--backend", "sqp"],
        "horizon_steps",
    );
    fails_naming(
        &["episode", "--controller", "mpc", "--horizon-steps", "2"],
        "backend",
    );
}

#[test]
fn episode_takes_negative_values_and_prints_the_contract_keys() {
    let out = mpcrl(&[
        "episode",
        "--controller",
        "sql",
        "--backend",
        "lbfgs",
        "--horizon-steps",
        "3",
        "--dt",
        "0.1",
        "--pred-step",
        "0.1",
        "--weights",
        "1,10,1,0,0",
        "--start",
        "-2,-2,0",
        "--goal",
        "0.5,-0.5,-1.0",
        "--duration",
        "2",
        "--profile",
        "burger",
        "--seed",
        "3",
        "--critic-buffer",
        "5",
        "--critic-features",
        "quadratic",
        "--json",
    ]);
    let v = ok_json(&out);
    for key in [
        "accumulated_cost",
        "final_state",
        "final_distance",
        "steps",
        "latency_s",
        "records",
    ] {
        assert!(v.get(key).is_some(), "no `{key}`");
    }
    for key in ["p50", "p95", "p99", "max", "sgm"] {
        assert!(v["latency_s"][key].as_f64().unwrap() > 0.0);
    }
    assert_eq!(v["steps"], 20);
    assert_eq!(v["config"]["start"][0], -2.0);
    let rec = &v["records"][0];
    for key in [
        "t",
        "state",
        "action",
        "stage_cost",
        "objective",
        "solve_time_s",
        "status",
        "iterations",
    ] {
        assert!(rec.get(key).is_some(), "record has no `{key}`");
    }
    // start (−2, −2, 0) seen from goal (0.5, −0.5, −1): ρ of the first record is computable by hand
    let (c, s) = ((-1.0f64).cos(), (-1.0f64).sin());
    let (dx, dy) = (-2.5, -1.5);
    let (x, y) = (c * dx + s * dy, -s * dx + c * dy);
    let rho = x * x + 10.0 * y * y + 1.0;
    assert!((rec["stage_cost"].as_f64().unwrap() - rho).abs() < 1e-9);
}

#[test]
fn episode_reads_a_toml_config_and_flags_override_it() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write(
        dir.path(),
        "e.toml",
        "controller = \"mpc\"\nbackend = \"sqp\"\nhorizon_steps = 4\nstart = [-1.0, 0.5, 0.0]\nduration = 1.0\n",
    );
    let c = cfg.to_str().unwrap();
    let out = mpcrl(&["episode", "--config", c, "--json"]);
    let v = ok_json(&out);
    assert_eq!(v["config"]["horizon_steps"], 4);
    assert_eq!(v["steps"], 10);
    let out = mpcrl(&["episode", "--config", c, "--horizon-steps", "3", "--json"]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["config"]["horizon_steps"], 3);
    let bad = write(dir.path(), "bad.toml", "controller = \"mpc\"\nbackend = \"sqp\"\nhorizon_steps = 4\nweights = [1, 10, nan, 0, 0]\n");
    fails_naming(
        &["episode", "--config", bad.to_str().unwrap()],
        "weights[2]",
    );
    let typo = write(dir.path(), "typo.toml", "controler = \"mpc\"\n");
    fails_naming(
        &["episode", "--config", typo.to_str().unwrap()],
        "controler",
    );
}

#[test]
fn solve_matches_the_oracle_on_a_shared_case() {
    let Some(path) = common::shared("oracle/cases.json") else {
        return;
    };
    let all: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let case = &all["cases"][0];
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "case0.json", &case["problem"].to_string());
    let out = mpcrl(&[
        "solve",
        "--problem",
        p.to_str().unwrap(),
        "--backend",
        "sqp",
        "--json",
    ]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let best = case["best_objective"].as_f64().unwrap();
    assert!((v["objective"].as_f64().unwrap() - best).abs() / best < 1e-6);
    assert_eq!(v["status"], "converged");
}

#[test]
fn missing_shared_material_skips_locally_and_fails_when_required() {
    let empty = tempfile::tempdir().unwrap();
    assert!(common::shared_in(empty.path(), "oracle/cases.json", false).is_none());
    let r = std::panic::catch_unwind(|| common::shared_in(empty.path(), "oracle/cases.json", true));
    let msg = r.unwrap_err();
    let msg = msg.downcast_ref::<String>().cloned().unwrap_or_default();
    assert!(
        msg.contains("oracle/cases.json") && msg.contains("shared material missing"),
        "{msg}"
    );
}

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
        r#"
name = "deadline"
controllers = ["sql"]
backends = ["lbfgs"]
horizons_s = [2.4]
pred_step = 0.2
dt = 0.1
duration = 1.0
goal = [0.0, 0.0, 0.0]
starts = [[-2.0, -2.0, 0.0]]
runs = 1
seed = 0
noise_std = [0.0, 0.0]
actuator_lag = 0.0
weights = [1.0, 10.0, 1.0, 0.0, 0.0]
gamma = 1.0
profile = "paper"
critic_buffer = 10
critic_features = "quadratic"
critic_ridge = 100.0
deadline = 0.000001
"#,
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
        format!(
            "name = \"fromfile\"\ncontrollers = [\"rql\"]\nbackends = [\"sqp\"]\nhorizons_s = [0.2]\npred_step = {pred}\ndt = 0.1\nduration = 1.0\ngoal = [0.0, 0.0, 0.0]\nstarts = [[-2.0, -2.0, 0.0]]\nruns = 1\nseed = 0\nnoise_std = [0.0, 0.0]\nactuator_lag = 0.0\nweights = [1.0, 10.0, 1.0, 0.0, 0.0]\ngamma = 1.0\nprofile = \"paper\"\ncritic_buffer = 10\ncritic_features = \"{feat}\"\ncritic_ridge = 100.0\ncritic_file = {:?}\npretrained_backends = []\nprobe_every = 1000\n",
            critic.to_str().unwrap()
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
            if row["measured_s"].as_f64().unwrap() <= mpcrl::bench::SLOW_STEP_S {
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

/// A misspelt key in a problem file is an error naming the key and the file, not ignored
/// (issue 12, class 10).
#[test]
fn a_misspelt_key_in_a_problem_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("typo.json");
    let good = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/problems/mpc_n12.json"),
    )
    .unwrap();
    assert!(good.contains("\"horizon_steps\""));
    std::fs::write(&p, good.replace("\"horizon_steps\"", "\"horizon_step\"")).unwrap();
    let out = mpcrl(&[
        "solve",
        "--problem",
        p.to_str().unwrap(),
        "--backend",
        "sqp",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("typo.json") && err.contains("horizon_step"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

/// `mpcrl episode --json` carries the control effort and the stabilisation time (issue 23, item
/// 8b), equal to a recomputation here from the JSON's own step records: Σ(v² + ω²)·δ, and the
/// last time the state entered the ball of 0.05 m and 0.1 rad around the goal, when it is in it at
/// the end (null otherwise). A streamed episode (`--records`, no records kept) carries the same.
#[test]
fn episode_json_carries_the_effort_and_the_stabilisation_time_of_its_records() {
    let dir = tempfile::tempdir().unwrap();
    let inside = |s: &Value| {
        let (x, y, th) = (
            s[0].as_f64().unwrap(),
            s[1].as_f64().unwrap(),
            s[2].as_f64().unwrap(),
        );
        x.hypot(y) <= 0.05 && th.abs() <= 0.1
    };
    // 30 s of MPC with a 2.4 s look-ahead stabilises; 3 s of it does not
    for (duration, stabilises) in [("30", true), ("3", false)] {
        let args = [
            "episode",
            "--controller",
            "mpc",
            "--backend",
            "sqp",
            "--horizon-steps",
            "12",
            "--pred-step",
            "0.2",
            "--start",
            "-2,-2,0",
            "--duration",
            duration,
            "--json",
        ];
        let v = ok_json(&mpcrl(&args));
        let dt = v["config"]["dt"].as_f64().unwrap();
        let recs = v["records"].as_array().unwrap();
        assert_eq!(recs.len() as u64, v["steps"].as_u64().unwrap());
        let effort: f64 = recs
            .iter()
            .map(|r| {
                let (a, b) = (
                    r["action"][0].as_f64().unwrap(),
                    r["action"][1].as_f64().unwrap(),
                );
                a * a + b * b
            })
            .sum::<f64>()
            * dt;
        let got = v["control_effort"].as_f64().expect("control_effort");
        assert!(
            effort > 0.0 && (got - effort).abs() <= 1e-12 * effort,
            "{got} vs {effort}"
        );
        // the time of the last entry into the ball, if the episode ends in it
        let (mut entry, mut was_in) = (None, false);
        for r in recs {
            let now_in = inside(&r["state"]);
            if now_in && !was_in {
                entry = r["t"].as_f64();
            }
            was_in = now_in;
        }
        let ends_in = inside(&v["final_state"]);
        if ends_in && !was_in {
            entry = Some(recs.len() as f64 * dt);
        }
        let want = if ends_in { entry } else { None };
        assert_eq!(want.is_some(), stabilises, "duration {duration}");
        let key = v.get("stabilisation_time_s").expect("stabilisation_time_s");
        assert_eq!(key.as_f64(), want, "duration {duration}");
        // streamed: no records kept, the same measures
        let rec = dir.path().join(format!("steps-{duration}.jsonl"));
        let mut streamed_args = args.to_vec();
        streamed_args.extend(["--records", rec.to_str().unwrap()]);
        let s = ok_json(&mpcrl(&streamed_args));
        assert_eq!(s["records"].as_array().unwrap().len(), 0);
        assert_eq!(s["control_effort"], v["control_effort"]);
        assert_eq!(s["stabilisation_time_s"], v["stabilisation_time_s"]);
    }
}

/// The critic's diagnostics in `mpcrl episode --json` (RQL): per-step weight changes, held-out TD
/// residuals and eigenvalues, and the episode's summary of them, which agrees with the steps:
/// the total weight change is their sum, the held-out RMS their RMS, the smallest eigenvalue
/// their minimum; Q̂ against the return over the first ⌈n/2⌉ steps. MPC has none.
#[test]
fn episode_json_carries_the_critic_diagnostics() {
    let base = [
        "episode",
        "--backend",
        "sqp",
        "--horizon-steps",
        "4",
        "--duration",
        "3",
        "--json",
    ];
    let mut args = base.to_vec();
    args.extend(["--controller", "rql"]);
    let v = ok_json(&mpcrl(&args));
    let recs = v["records"].as_array().unwrap();
    let c = &v["critic"];
    let col = |k: &str| -> Vec<f64> { recs.iter().filter_map(|r| r[k].as_f64()).collect() };
    let changes = col("critic_weight_change");
    let heldout = col("critic_heldout_td");
    let eigs = col("critic_action_eig_min");
    // an update from step 2 on (the buffer holds two samples), a held-out residual from step 1
    assert_eq!(changes.len() as u64, c["updates"].as_u64().unwrap());
    assert_eq!(changes.len(), recs.len() - 2);
    assert_eq!(eigs.len(), changes.len());
    assert_eq!(heldout.len(), recs.len() - 1);
    assert!(recs[0].get("critic_heldout_td").is_none());
    let total: f64 = changes.iter().sum();
    let got = c["weight_change_total"].as_f64().unwrap();
    assert!(
        total > 0.0 && (got - total).abs() <= 1e-12 * total,
        "{got} vs {total}"
    );
    let rms = (heldout.iter().map(|e| e * e).sum::<f64>() / heldout.len() as f64).sqrt();
    let got = c["heldout_td_rms"].as_f64().unwrap();
    assert!((got - rms).abs() <= 1e-12 * rms, "{got} vs {rms}");
    let min = eigs.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(c["action_eig_min"].as_f64(), Some(min));
    assert_eq!(c["action_eig_final"].as_f64(), eigs.last().copied());
    let q = &c["q_return"];
    assert_eq!(q["steps"].as_u64(), Some(15));
    for k in ["rms", "q_mean", "return_mean", "corr"] {
        assert!(
            q[k].as_f64().is_some_and(f64::is_finite),
            "q_return.{k}: {q}"
        );
    }
    let mut args = base.to_vec();
    args.extend(["--controller", "mpc"]);
    let m = ok_json(&mpcrl(&args));
    assert!(m["critic"].is_null());
    assert!(m["records"][1].get("critic_heldout_td").is_none());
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
