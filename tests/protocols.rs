//! Experiments beyond the main job: tune, rcognita's bounded critic, refused plans, learning
//! chains and baselines.

mod common;
use common::mpcrl;
use common::run::*;

use std::path::Path;
use std::time::{Duration, Instant};

use serde_json::Value;

#[test]
fn tune_sweeps_horizons_and_recommends_within_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("t.toml");
    std::fs::write(
        &cfg,
        small()
            .replace("duration = 3.0", "duration = 2.0")
            .replace(
                "backends = [\"sqp\", \"nelder-mead\"]",
                "backends = [\"sqp\", \"panoc\"]",
            )
            .replace(
                "pretrained_backends = [\"sqp\"]",
                "pretrained_backends = []",
            ),
    )
    .unwrap();
    let out = dir.path().join("tune");
    let tune = |budget: &str| -> Value {
        let o = mpcrl(&[
            "tune",
            "--config",
            cfg.to_str().unwrap(),
            "--horizons",
            "0.2:0.6:0.2",
            "--latency-budget",
            budget,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_str(&std::fs::read_to_string(out.join("tune.json")).unwrap()).unwrap()
    };
    // a budget every point meets: the recommendation is the cheapest point of all
    let all = tune("1000");
    let p95 = |t: &Value| -> Vec<f64> {
        t["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["latency_p95_s"].as_f64().unwrap())
            .collect()
    };
    let cheapest = all["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["cost_mean"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(all["recommended"]["cost_mean"].as_f64().unwrap(), cheapest);
    // then a budget between the measured latencies (the same sweep again reuses every episode,
    // so its latencies are these): the event is the measurement, not the machine's speed
    let mut sorted = p95(&all);
    sorted.sort_by(f64::total_cmp);
    let budget_s = sorted[sorted.len() / 2];
    let t = tune(&format!("{budget_s:e}"));
    assert_eq!(p95(&t), p95(&all), "the second sweep measured anew");
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(page.contains("<figure id=\"fig-tune\"><svg") && page.contains("Pareto"));
    let pts = t["points"].as_array().unwrap();
    assert_eq!(pts.len(), 3 * 2 * 2); // horizons × controllers × backends
    let pareto: Vec<&Value> = pts.iter().filter(|p| p["pareto"] == true).collect();
    assert!(!pareto.is_empty());
    // no point dominates a Pareto point
    for p in &pareto {
        let (l, c) = (
            p["latency_p95_s"].as_f64().unwrap(),
            p["cost_mean"].as_f64().unwrap(),
        );
        assert!(!pts.iter().any(|q| {
            let (ql, qc) = (
                q["latency_p95_s"].as_f64().unwrap(),
                q["cost_mean"].as_f64().unwrap(),
            );
            ql <= l && qc <= c && (ql < l || qc < c)
        }));
    }
    let r = &t["recommended"];
    assert!(r["latency_p95_s"].as_f64().unwrap() <= budget_s);
    let best = pts
        .iter()
        .filter(|p| p["latency_p95_s"].as_f64().unwrap() <= budget_s)
        .map(|p| p["cost_mean"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(r["cost_mean"].as_f64().unwrap(), best);
    assert!(std::fs::read_to_string(out.join("tune.svg"))
        .unwrap()
        .starts_with("<svg"));
}

/// Issue 11: rcognita's critic options in an episode of its preset (shortened): weights bounded
/// to [0, 1000] after every update, updated every 5th step only, starting from ones.
#[test]
fn rcognitas_bounded_critic_stays_in_its_box_and_updates_every_fifth_step() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("experiments/rcognita.toml"))
        .unwrap()
        .replace("duration = 100.0", "duration = 2.0")
        .replace("runs = 5 ", "runs = 1 ")
        .replace(
            "controllers = [\"mpc\", \"rql\", \"sql\"]",
            "controllers = [\"rql\", \"sql\"]",
        );
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("rc.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = dir.path().join("out");
    let report = run_report(&cfg, &out, &[]);
    validate(&report);
    let mut seen = 0;
    for e in std::fs::read_dir(out.join("episodes")).unwrap() {
        let v: Value =
            serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap();
        let r = &v["result"];
        assert_eq!(
            r["config"]["critic_bounds"],
            serde_json::json!([0.0, 1000.0])
        );
        assert_eq!(r["config"]["profile"], "rcognita");
        let c = &r["critic"];
        let theta: Vec<f64> = c["theta"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(theta.len(), 5, "quad-nomix: 5 weights");
        assert!(
            theta.iter().all(|w| (0.0..=1000.0).contains(w)),
            "{theta:?}"
        );
        assert!(
            theta.iter().any(|w| *w != 1.0),
            "the weights never left their start (ones)"
        );
        // 200 steps of 0.01 s; an update at every k > 0 with k % 5 == 0: 39
        let steps = r["steps"].as_u64().unwrap();
        assert_eq!(steps, 200);
        let n = c["updates"].as_u64().unwrap() + c["rejected"].as_u64().unwrap();
        assert_eq!(n, (steps - 1) / 5);
        for (k, rec) in r["records"].as_array().unwrap().iter().enumerate() {
            if !rec["td_rms"].is_null() {
                assert!(k > 0 && k % 5 == 0, "a critic update at step {k}");
            }
        }
        // |ω| ≤ 2.0, the profile's limit
        assert!(r["records"]
            .as_array()
            .unwrap()
            .iter()
            .all(|rec| rec["action"][1].as_f64().unwrap().abs() <= 2.0 + 1e-12));
        seen += 1;
    }
    assert_eq!(seen, 4); // rql, sql × two horizons × one start × one run
                         // the summary says where each setting comes from
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(md.contains("### Where the settings come from"), "{md}");
    assert!(
        md.contains("- stated by the paper (2): `controllers`, `runs`"),
        "{md}"
    );
    assert!(
        md.contains("| `critic_bounds` | taken from rcognita | controllers.py"),
        "{md}"
    );
}

/// Issue 12, classes 3 and 10: a value listed twice, a plan of a billion episodes and `--jobs`
/// far above the cores are refused before any work, naming the field and the limit.
#[test]
fn duplicates_plan_bombs_and_absurd_jobs_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    let out = dir.path().join("out");
    let starts = |v: &str| small().replace("starts = [[-2.0, -2.0, 0.0], [2.0, 2.0, 3.14]]", v);
    let cases: [(String, &str); 9] = [
        (
            small().replace(
                "backends = [\"sqp\", \"nelder-mead\"]",
                "backends = [\"sqp\", \"sqp\"]",
            ),
            "`backends`: lists sqp twice",
        ),
        // starts are poses: ±0 equal, headings modulo 2π; a bad one is named by its index
        (
            starts("starts = [[-1.0, -1.0, 0.0], [-1.0, -1.0, -0.0]]"),
            "`starts[1]`: [-1.0, -1.0, -0.0] is the same pose as starts[0]",
        ),
        (
            starts("starts = [[0.0, 1.0, 3.141592653589793], [-0.0, 1.0, -3.141592653589793]]"),
            "the same pose as starts[0]",
        ),
        (
            starts("starts = [[0.0, 1.0, 0.0], [1e300, 1.0, 0.0]]"),
            "`starts[1][0]`",
        ),
        (
            small().replace(
                "controllers = [\"mpc\", \"sql\"]",
                "controllers = [\"mpc\", \"mpc\"]",
            ),
            "`controllers`",
        ),
        (
            small().replace("horizons_s = [0.2, 1.2]", "horizons_s = [0.2, 0.2]"),
            "lists 0.2 s twice",
        ),
        (
            small().replace(
                "starts = [[-2.0, -2.0, 0.0], [2.0, 2.0, 3.14]]",
                "starts = [[-2.0, -2.0, 0.0], [-2.0, -2.0, 0.0]]",
            ),
            "`starts[1]`",
        ),
        (
            small().replace("runs = 2", "runs = 1000000000"),
            "above the limit of 1000000",
        ),
        (
            small().replace("runs = 2", "runs = 200000"),
            "above the limit of 1000000",
        ),
    ];
    for (text, needle) in cases {
        std::fs::write(&cfg, text).unwrap();
        let t0 = Instant::now();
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
            !o.status.success() && err.contains(needle),
            "{needle}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        // refused at once, nothing planned or run
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "took {:?}",
            t0.elapsed()
        );
        assert!(!out.join("episodes").exists());
    }
    std::fs::write(&cfg, small()).unwrap();
    for j in ["0", "100000"] {
        let o = mpcrl(&[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
            "--jobs",
            j,
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("--jobs"), "{err}");
    }
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--jobs",
        "100000",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("limit"));
    assert!(!out.join("episodes").exists());
}

/// `learning_episodes`: each RQL/SQL episode of a chain starts from the weights the previous one
/// ended with (read from the episode files), the report's learning curve is the mean over the
/// episode files of each index, its groups hold the first episodes only, and the report matches
/// the schema; a chain cannot be sharded, and K = 1 is refused by name.
#[test]
fn learning_chains_carry_the_critic_from_episode_to_episode() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/learning.toml"),
    )
    .unwrap()
    .replace("learning_episodes = 20", "learning_episodes = 3")
    .replace("duration = 20.0", "duration = 2.0")
    .replace("runs = 2", "runs = 1")
    .replace("horizons_s = [0.2, 1.2]", "horizons_s = [0.2, 0.6]");
    let cfg = dir.path().join("learning.toml");
    std::fs::write(&cfg, &text).unwrap();
    let out = dir.path().join("out");
    let report = run_report(&cfg, &out, &[]);
    validate(&report);
    let mut files: Vec<Value> = std::fs::read_dir(out.join("episodes"))
        .unwrap()
        .map(|e| {
            serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap()
        })
        .collect();
    // 3 controllers × 2 horizons × 12 starts × 1 run × 3 episodes
    assert_eq!(files.len(), 3 * 2 * 12 * 3);
    files.sort_by_key(|f| f["id"].as_str().unwrap().to_string());
    let find = |ctl: &str, h: f64, start: u64, k: u64| {
        files
            .iter()
            .find(|f| {
                f["result"]["config"]["controller"] == ctl
                    && f["horizon_s"].as_f64() == Some(h)
                    && f["start"] == start
                    && f["episode"].as_u64().unwrap_or(0) == k
            })
            .unwrap()
    };
    for ctl in ["rql", "sql"] {
        for start in [0, 7] {
            for k in 1..3 {
                let prev = find(ctl, 0.6, start, k - 1);
                let this = find(ctl, 0.6, start, k);
                assert_eq!(
                    this["result"]["config"]["critic_initial"]["theta"],
                    prev["result"]["critic"]["theta"],
                    "{ctl} start {start} episode {k}"
                );
                // another noise draw, the same for MPC at that index
                assert_ne!(
                    this["result"]["config"]["seed"],
                    prev["result"]["config"]["seed"]
                );
                assert_eq!(
                    this["result"]["config"]["seed"],
                    find("mpc", 0.6, start, k)["result"]["config"]["seed"]
                );
            }
        }
    }
    // the curve: each point the mean of its episode files
    let l = &report["learning"];
    assert_eq!(l["episodes"], 3);
    for p in l["points"].as_array().unwrap() {
        let costs: Vec<f64> = files
            .iter()
            .filter(|f| {
                f["result"]["config"]["controller"] == p["controller"]
                    && f["horizon_s"] == p["horizon_s"]
                    && f["episode"].as_u64().unwrap_or(0) == p["episode"].as_u64().unwrap()
            })
            .map(|f| f["result"]["accumulated_cost"].as_f64().unwrap())
            .collect();
        assert_eq!(costs.len(), 12);
        let m = costs.iter().sum::<f64>() / 12.0;
        assert!(
            (p["cost"]["estimate"].as_f64().unwrap() - m).abs() < 1e-9 * m,
            "{p}"
        );
        assert_eq!(p["cost"]["clusters"], 12);
    }
    assert!(l["first"]["rows"].as_array().unwrap().len() > 3);
    assert!(l["last"]["rows"].as_array().unwrap().len() > 3);
    // groups: the first episodes only (12 each)
    for g in report["groups"].as_array().unwrap() {
        assert_eq!(g["episodes"], 12, "{g}");
    }
    assert!(out.join("figures/learning.svg").exists());
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(md.contains("### Learning across episodes") && md.contains("\n| 3 |"));
    // a chain cannot be split over shards, and a chain of one is refused
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        dir.path().join("sh").to_str().unwrap(),
        "--quiet",
        "--shard",
        "1/2",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("`learning_episodes`"),
        "{err}"
    );
    std::fs::write(
        &cfg,
        text.replace("learning_episodes = 3", "learning_episodes = 1"),
    )
    .unwrap();
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        dir.path().join("k1").to_str().unwrap(),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("`learning_episodes`") && err.contains("2 ..= 1000"),
        "{err}"
    );
}

/// Two controllers, two horizons, two starts, two runs of 2 s.
fn tiny_base() -> String {
    common::experiment(
        &[
            ("name", "\"base\""),
            ("controllers", "[\"mpc\", \"rql\"]"),
            ("horizons_s", "[0.2, 1.2]"),
            ("starts", "[[-2.0, -2.0, 0.0], [2.0, 2.0, 3.14]]"),
            ("runs", "2"),
            ("probe_every", "1000"),
        ],
        "",
    )
}

/// An experiment on a calibrated plant with a baseline: the baseline runs into `out/baseline`,
/// the report sets the verdicts side by side (schema-valid) and names what differs; a report
/// folder serves as a baseline too; a baseline that names one of its own is refused.
#[test]
fn a_baseline_sets_the_verdicts_side_by_side() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("base.toml");
    std::fs::write(&base, tiny_base()).unwrap();
    let cal_text = tiny_base()
        .replace(
            "name = \"base\"",
            "name = \"cal\"\nbaseline = \"base.toml\"",
        )
        .replace("actuator_lag = 0.05\n", "")
        + "[plant]\ndelay_s = 0.1\nlag_s = [0.08, 0.03]\ngain = [0.97, 0.88]\n";
    let cal = dir.path().join("cal.toml");
    std::fs::write(&cal, &cal_text).unwrap();
    let out = dir.path().join("out");
    let run = |cfg: &Path, out: &Path| {
        mpcrl(&[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ])
    };
    let o = run(&cal, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("baseline/report.json").is_file());
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    validate(&report);
    let b = &report["baseline"];
    assert_eq!(b["baseline"], "base");
    assert_eq!(b["differs"], serde_json::json!(["actuator_lag", "plant"]));
    let rows = b["rows"].as_array().unwrap();
    assert!(
        b["compared"].as_u64().unwrap() > 0 && !rows.is_empty(),
        "{b}"
    );
    let changed = rows.iter().filter(|r| r["changed"] == true).count() as u64;
    assert_eq!(b["changed"].as_u64().unwrap(), changed);
    // the baseline side is the baseline report's own claims
    let base_report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("baseline/report.json")).unwrap())
            .unwrap();
    let first = &base_report["claims"]["rows"][0];
    let pair = rows
        .iter()
        .find(|r| {
            r["hypothesis"] == first["hypothesis"]
                && r["cell"] == first["cell"]
                && r["horizons_s"] == first["horizons_s"]
        })
        .unwrap();
    assert_eq!(pair["baseline"]["interval"], first["interval"]);
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("### The claims' verdicts against the baseline"),
        "{md}"
    );
    // a report folder as the baseline: read, not run
    let cal2 = dir.path().join("cal2.toml");
    std::fs::write(
        &cal2,
        cal_text.replace("baseline = \"base.toml\"", "baseline = \"out/baseline\""),
    )
    .unwrap();
    let out2 = dir.path().join("out2");
    let o = run(&cal2, &out2);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!out2.join("baseline").exists());
    let r2: Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("report.json")).unwrap()).unwrap();
    assert_eq!(r2["baseline"]["rows"], report["baseline"]["rows"]);
    // a baseline naming a baseline of its own
    let nested = dir.path().join("nested.toml");
    std::fs::write(
        &nested,
        tiny_base().replace(
            "name = \"base\"",
            "name = \"nested\"\nbaseline = \"cal.toml\"",
        ),
    )
    .unwrap();
    let o = run(&nested, &dir.path().join("out3"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("names a baseline of its own"), "{err}");
}

/// A misspelt `baseline` (an experiment file or a report folder) is refused
/// before any episode runs, naming the field and the path; nothing is written into the folder's
/// episodes (it was found only after every episode had run, in words that named no field).
#[test]
fn a_misspelt_baseline_is_refused_before_any_episode() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("with-baseline.toml");
    for (spec, needle) in [
        ("papr.toml", "papr.toml"),
        (
            "no-such-folder",
            "expected an experiment file (.toml) or a report folder",
        ),
    ] {
        let out = dir.path().join(format!("out-{spec}"));
        std::fs::write(&cfg, format!("baseline = \"{spec}\"\n{}", small())).unwrap();
        let o = mpcrl(&[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert!(e.contains("`baseline`") && e.contains(needle), "{e}");
        assert!(!out.join("episodes").exists(), "{spec}: episodes were run");
    }
}
