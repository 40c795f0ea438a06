//! The command line: solve and episode outputs, and bad input ending with a named field and a
//! non-zero exit.

mod common;
use common::cli::*;
use common::mpcrl;

use std::path::Path;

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
