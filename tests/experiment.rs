//! `mpcrl run`: the report validates against reports/schema.json; a killed run resumes.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::mpcrl;
use common::strip_timing;

/// `mpcrl run --config CFG --out OUT --quiet` (plus `extra`), which must succeed; returns the
/// report it wrote.
fn run_report(cfg: &Path, out: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let o = mpcrl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

fn schema() -> jsonschema::Validator {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("reports/schema.json"))
            .unwrap();
    jsonschema::validator_for(&serde_json::from_str(&text).unwrap()).unwrap()
}

fn validate(report: &Value) {
    let v = schema();
    let errors: Vec<String> = v
        .iter_errors(report)
        .map(|e| format!("{} at {}", e, e.instance_path))
        .collect();
    assert!(
        errors.is_empty(),
        "report does not match reports/schema.json:\n{}",
        errors.join("\n")
    );
}

/// The rows of a CSV file as maps from column to cell.
fn csv_rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            h.iter()
                .cloned()
                .zip(rec.iter().map(str::to_string))
                .collect()
        })
        .collect()
}

/// The tidy tables (issue 13) read back and checked against `report.json` and the episode files:
/// groups.csv cell for cell, episodes.csv re-aggregated into the groups, the control effort and
/// the accumulated cost recomputed here from steps.csv's actions and stage costs.
fn check_tidy_tables(out: &Path, report: &Value) {
    let f = |s: &str| -> f64 { s.parse().unwrap_or(f64::NAN) };
    let groups = csv_rows(&out.join("groups.csv"));
    let rg = report["groups"].as_array().unwrap();
    assert_eq!(groups.len(), rg.len());
    // every column of groups.csv against its place in report.json (empty cell = null)
    let columns: &[(&str, &str)] = &[
        ("horizon_s", "/horizon_s"),
        ("horizon_steps", "/horizon_steps"),
        ("episodes", "/episodes"),
        ("cost_mean", "/accumulated_cost/mean"),
        ("cost_std", "/accumulated_cost/std"),
        ("cost_min", "/accumulated_cost/min"),
        ("cost_max", "/accumulated_cost/max"),
        ("effort_mean", "/control_effort/mean"),
        ("effort_std", "/control_effort/std"),
        ("stabilised", "/stabilised"),
        ("stabilisation_time_mean_s", "/stabilisation_time_s/mean"),
        ("final_distance_mean_m", "/final_distance/mean"),
        ("final_heading_error_mean_rad", "/final_heading_error/mean"),
        ("latency_p50_s", "/latency_s/p50"),
        ("latency_p95_s", "/latency_s/p95"),
        ("latency_p99_s", "/latency_s/p99"),
        ("latency_max_s", "/latency_s/max"),
        ("latency_sgm_s", "/latency_s/sgm"),
        ("deadline_s", "/deadline_s"),
        ("deadline_misses", "/deadline_misses"),
        ("solves", "/solves/solves"),
        ("verified", "/solves/verified"),
        ("success_rate", "/success_rate"),
        ("claimed_not_verified", "/solves/claimed_not_verified"),
        ("failures", "/solves/failures"),
        ("iterations_mean", "/iterations_mean"),
        ("iterations_max", "/iterations_max"),
        ("fallbacks", "/fallbacks"),
    ];
    // the key (controller, backend, critic) and these: no column unchecked
    assert_eq!(groups[0].len(), columns.len() + 3);
    for row in &groups {
        // matched by key, not by position
        let g = rg
            .iter()
            .find(|g| {
                row["controller"] == g["controller"].as_str().unwrap()
                    && row["backend"] == g["backend"].as_str().unwrap()
                    && row["critic"] == g["critic"].as_str().unwrap()
                    && f(&row["horizon_s"]) == g["horizon_s"].as_f64().unwrap()
            })
            .unwrap_or_else(|| panic!("no group for {row:?}"));
        for (col, ptr) in columns {
            let want = g.pointer(ptr).and_then(Value::as_f64);
            let got = (!row[*col].is_empty()).then(|| f(&row[*col]));
            assert_eq!(got, want, "groups.csv {col} of {row:?}");
        }
    }
    // episodes.csv, grouped as the report groups them (warm-ups left out)
    let episodes = csv_rows(&out.join("episodes.csv"));
    assert_eq!(
        episodes.len() as u64,
        report["episodes"]["total"].as_u64().unwrap()
    );
    for g in rg {
        let mine: Vec<_> = episodes
            .iter()
            .filter(|e| {
                e["controller"] == g["controller"].as_str().unwrap()
                    && e["backend"] == g["backend"].as_str().unwrap()
                    && e["critic"] == g["critic"].as_str().unwrap()
                    && f(&e["horizon_s"]) == g["horizon_s"].as_f64().unwrap()
            })
            .collect();
        assert_eq!(mine.len() as u64, g["episodes"].as_u64().unwrap(), "{g}");
        let mean = mine.iter().map(|e| f(&e["accumulated_cost"])).sum::<f64>() / mine.len() as f64;
        let want = g["accumulated_cost"]["mean"].as_f64().unwrap();
        assert!(
            (mean - want).abs() <= 1e-12 * want.abs().max(1.0),
            "{mean} vs {want}"
        );
        let stab = mine.iter().filter(|e| e["stabilised"] == "true").count();
        assert_eq!(stab as u64, g["stabilised"].as_u64().unwrap());
        let claimed: u64 = mine
            .iter()
            .map(|e| e["status_converged"].parse::<u64>().unwrap())
            .sum();
        assert_eq!(
            claimed,
            g["solves"]["claimed"]["converged"].as_u64().unwrap_or(0),
            "{g}"
        );
    }
    // per start, as the paper averages: recomputed from episodes.csv (first backend)
    let per = report["per_start"].as_array().unwrap();
    assert!(!per.is_empty());
    for p in per {
        for (i, ctl) in ["mpc", "rql", "sql"].iter().enumerate() {
            let critic = if *ctl == "mpc" {
                "none"
            } else {
                p["critic"].as_str().unwrap()
            };
            let mine: Vec<_> = episodes
                .iter()
                .filter(|e| {
                    e["controller"] == *ctl
                        && e["backend"] == p["backend"].as_str().unwrap()
                        && e["critic"] == critic
                        && e["start"].parse::<u64>().ok() == p["start"].as_u64()
                        && f(&e["horizon_s"]) == p["horizon_s"].as_f64().unwrap()
                })
                .collect();
            for (key, col) in [("cost", "accumulated_cost"), ("effort", "control_effort")] {
                let got = p[key][i].as_f64();
                if mine.is_empty() {
                    assert_eq!(got, None, "{p}");
                } else {
                    let want = mine.iter().map(|e| f(&e[col])).sum::<f64>() / mine.len() as f64;
                    let got = got.unwrap();
                    assert!(
                        (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                        "{key} {ctl}: {got} vs {want}"
                    );
                }
            }
        }
    }
    // steps.csv against the episode files and episodes.csv
    let steps = csv_rows(&out.join("steps.csv"));
    let mut by_episode: std::collections::BTreeMap<String, Vec<_>> = Default::default();
    for s in &steps {
        by_episode.entry(s["episode"].clone()).or_default().push(s);
    }
    assert_eq!(by_episode.len(), episodes.len());
    for e in &episodes {
        let rows = &by_episode[&e["episode"]];
        let file: Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("episodes").join(format!("{}.json", e["episode"])))
                .unwrap(),
        )
        .unwrap();
        let res = &file["result"];
        assert_eq!(rows.len() as u64, res["steps"].as_u64().unwrap());
        for (col, ptr) in [
            ("latency_p50_s", "/latency_s/p50"),
            ("latency_p95_s", "/latency_s/p95"),
            ("latency_p99_s", "/latency_s/p99"),
            ("latency_max_s", "/latency_s/max"),
            ("final_distance_m", "/final_distance"),
            ("final_heading_error_rad", "/final_heading_error"),
            ("solves", "/solves/solves"),
            ("verified", "/solves/verified"),
            ("claimed_not_verified", "/solves/claimed_not_verified"),
            ("failures", "/solves/failures"),
            ("fallbacks", "/fallbacks"),
        ] {
            let want = res.pointer(ptr).and_then(Value::as_f64);
            assert_eq!(Some(f(&e[col])), want, "{col}");
        }
        for st in [
            "converged",
            "iteration-limit",
            "evaluation-limit",
            "deadline",
            "failed",
            "error",
        ] {
            let want = res["solves"]["claimed"][st].as_u64().unwrap_or(0);
            assert_eq!(e[&format!("status_{st}")], want.to_string(), "status {st}");
        }

        // the critic's diagnostics: empty for MPC, else the episode file's, and the per-step
        // columns agree with them (sum, minimum and RMS recomputed here from steps.csv)
        let cell = |c: &str| (!e[c].is_empty()).then(|| f(&e[c]));
        for (col, ptr) in [
            ("critic_weight_change_total", "/critic/weight_change_total"),
            ("critic_heldout_td_rms", "/critic/heldout_td_rms"),
            ("critic_heldout_td_trend", "/critic/heldout_td_trend"),
            ("critic_q_return_rms", "/critic/q_return/rms"),
            ("critic_q_return_corr", "/critic/q_return/corr"),
            ("critic_action_eig_min", "/critic/action_eig_min"),
            ("critic_action_eig_final", "/critic/action_eig_final"),
        ] {
            let want = res.pointer(ptr).and_then(Value::as_f64);
            assert_eq!(cell(col), want, "{col} of {}", e["episode"]);
            if e["controller"] == "mpc" {
                assert_eq!(cell(col), None, "{col} of an MPC episode");
            }
        }
        if e["controller"] != "mpc" {
            let steps_of = |c: &str| -> Vec<f64> {
                rows.iter()
                    .filter(|r| !r[c].is_empty())
                    .map(|r| f(&r[c]))
                    .collect()
            };
            let changes = steps_of("critic_weight_change");
            let total = cell("critic_weight_change_total").unwrap();
            assert!(
                (changes.iter().sum::<f64>() - total).abs() <= 1e-9 * total.max(1.0),
                "{total}"
            );
            let eig = steps_of("critic_action_eig_min")
                .into_iter()
                .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))));
            assert_eq!(eig, cell("critic_action_eig_min"));
            let held = steps_of("critic_heldout_td");
            assert_eq!(held.len() + 1, rows.len());
            let rms = (held.iter().map(|v| v * v).sum::<f64>() / held.len() as f64).sqrt();
            let want = cell("critic_heldout_td_rms").unwrap();
            assert!(
                (rms - want).abs() <= 1e-9 * want.max(1.0),
                "{rms} vs {want}"
            );
        }

        assert_eq!(e["steps"], rows.len().to_string());
        let dt = f(&e["dt_s"]);
        // accumulated cost = Σ ρ·δ and effort = Σ (v² + ω²)·δ, recomputed from the steps
        let cost: f64 = rows.iter().map(|r| f(&r["stage_cost"])).sum::<f64>() * dt;
        let effort: f64 = rows
            .iter()
            .map(|r| f(&r["v_mps"]).powi(2) + f(&r["omega_radps"]).powi(2))
            .sum::<f64>()
            * dt;
        let acc = res["accumulated_cost"].as_f64().unwrap();
        assert!((cost - acc).abs() <= 1e-9 * acc.max(1.0), "{cost} vs {acc}");
        assert_eq!(f(&e["accumulated_cost"]), acc);
        let eff = f(&e["control_effort"]);
        assert!(
            eff > 0.0 && (effort - eff).abs() <= 1e-9 * eff,
            "{effort} vs {eff}"
        );
        // every step's record, cell for cell (an empty cell is a NaN or missing value)
        let recs = res["records"].as_array().unwrap();
        assert_eq!(recs.len(), rows.len());
        let opt = |c: &str| (!c.is_empty()).then(|| f(c));
        for (k, (row, rec)) in rows.iter().zip(recs).enumerate() {
            assert_eq!(row["step"], k.to_string());
            for (col, ptr) in [
                ("t_s", "/t"),
                ("x_m", "/state/0"),
                ("y_m", "/state/1"),
                ("theta_rad", "/state/2"),
                ("v_mps", "/action/0"),
                ("omega_radps", "/action/1"),
                ("stage_cost", "/stage_cost"),
                ("objective", "/objective"),
                ("solve_time_s", "/solve_time_s"),
                ("iterations", "/iterations"),
                ("td_rms", "/td_rms"),
                ("critic_weight_change", "/critic_weight_change"),
                ("critic_heldout_td", "/critic_heldout_td"),
                ("critic_action_eig_min", "/critic_action_eig_min"),
            ] {
                let want = rec.pointer(ptr).and_then(Value::as_f64);
                assert_eq!(opt(&row[col]), want, "{col} at step {k}");
            }
            assert_eq!(row["status"], rec["status"].as_str().unwrap());
            assert_eq!(row["verified"], rec["verified"].to_string());
            assert_eq!(row["fallback"], rec["fallback"].to_string());
        }
    }
}

const SMALL: &str = r#"
name = "small"
controllers = ["mpc", "sql"]
backends = ["sqp", "nelder-mead"]
horizons_s = [0.2, 1.2]
pred_step = 0.1
dt = 0.1
duration = 3.0
goal = [0.0, 0.0, 0.0]
starts = [[-2.0, -2.0, 0.0], [2.0, 2.0, 3.14]]
runs = 2
seed = 0
noise_std = [0.005, 0.01]
actuator_lag = 0.05
weights = [1.0, 10.0, 1.0, 0.0, 0.0]
gamma = 1.0
profile = "paper"
critic_buffer = 10
critic_features = "quadratic"
critic_ridge = 100.0
pretrained_backends = ["sqp"]
probe_every = 10
[backend.nelder-mead]
max_evals = 300
[replay]
dataset = "default"
goal = [0.0, 0.0, 0.0]
controllers = ["sql"]
horizons_s = [0.2]
"#;

#[test]
fn a_run_writes_a_report_that_matches_the_schema() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("small.toml");
    std::fs::write(&cfg, SMALL).unwrap();
    let out = dir.path().join("out");
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--jobs",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    validate(&report);
    check_tidy_tables(&out, &report);
    // 2 controllers × 2 backends × 2 horizons × 2 starts × 2 runs + SQL pre-trained on sqp (2 × 2 × 2) + 4 warm-ups
    assert_eq!(report["episodes"]["total"], 32 + 8 + 4);
    // Nelder–Mead at N = 12 with a 300-evaluation cap: the capped solves are reported as such
    let nm = report["groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["backend"] == "nelder-mead" && g["horizon_steps"] == 12)
        .unwrap();
    assert!(
        nm["solves"]["claimed"]["evaluation-limit"]
            .as_u64()
            .unwrap()
            > 0,
        "{}",
        nm["solves"]
    );
    // every Nelder–Mead point is usable, so its failures are exactly its unverified solves
    let s = &nm["solves"];
    let n = |k: &str| s[k].as_u64().unwrap();
    assert!(n("verified") < n("solves"), "{s}");
    assert_eq!(n("failures") + n("verified"), n("solves"), "{s}");
    // comparisons at equal accuracy: probes per N and the replay, with a profile per backend
    let acc = report["accuracy"].as_array().unwrap();
    assert!(acc.len() >= 3, "{acc:?}");
    for a in acc {
        for row in a["epsilons"].as_array().unwrap() {
            let sqp = &row["backends"]["sqp"];
            assert!(sqp["solved"].as_u64().unwrap() > 0, "{a}");
        }
    }
    for f in [
        "distance.svg",
        "orientation.svg",
        "accumulated_cost.svg",
        "trajectories.svg",
        "latency_histogram.svg",
        "profile_probes_n2.svg",
        "profile_probes_n12.svg",
        "convergence_probes_n12.svg",
    ] {
        let svg = std::fs::read_to_string(out.join("figures").join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "{f}");
    }
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("| 1.2 s (N=12) | sql | pretrained | sqp |"),
        "{md}"
    );
    // the page: every figure inline, found by `report open`
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert_eq!(page.matches("<figure id=\"fig-").count(), 11);
    assert!(page.contains("<figure id=\"fig-convergence-probes-n12\"><svg"));
    let o = mpcrl(&["report", "open", out.to_str().unwrap()]);
    assert!(o.status.success());
    let printed = String::from_utf8_lossy(&o.stdout).trim().to_string();
    assert!(
        Path::new(&printed).is_absolute() && printed.ends_with("report.html"),
        "{printed}"
    );
    assert_eq!(std::fs::read_to_string(&printed).unwrap(), page);
    let o = mpcrl(&["report", "open", dir.path().to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("no report page"));
    // summarize and compare read it back
    let s = mpcrl(&["report", "summarize", out.to_str().unwrap()]);
    assert!(s.status.success() && String::from_utf8_lossy(&s.stdout).contains("## Report small"));
    let c = mpcrl(&[
        "report",
        "compare",
        out.to_str().unwrap(),
        out.to_str().unwrap(),
        "--fail-on-regression",
    ]);
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    assert!(String::from_utf8_lossy(&c.stdout)
        .contains("| 1.00 | 1.00 | 1.00 | +0.0000 | +0.000 | none |"));
    // a copy with one group removed and another's failures raised: both are regressions, and
    // sqp-rti's planned single iteration is not counted as a failure
    let mut worse = report.clone();
    let groups = worse["groups"].as_array_mut().unwrap();
    let removed = groups.remove(0);
    let raised = &mut groups[0];
    let f = raised["solves"]["failures"].as_u64().unwrap();
    raised["solves"]["failures"] = (f + 3).into();
    let label = |g: &Value| {
        format!(
            "| {} ms | {} | {} | {} |",
            g["horizon_ms"],
            g["controller"].as_str().unwrap(),
            g["critic"].as_str().unwrap(),
            g["backend"].as_str().unwrap()
        )
    };
    let (removed, raised) = (label(&removed), label(raised));
    let bdir = dir.path().join("worse");
    std::fs::create_dir_all(&bdir).unwrap();
    std::fs::write(bdir.join("report.json"), worse.to_string()).unwrap();
    let c = mpcrl(&[
        "report",
        "compare",
        out.to_str().unwrap(),
        bdir.to_str().unwrap(),
        "--fail-on-regression",
    ]);
    let text = String::from_utf8_lossy(&c.stdout);
    assert!(!c.status.success(), "{text}");
    assert!(String::from_utf8_lossy(&c.stderr).contains("2 group(s) regressed"));
    let line = |needle: &str| {
        text.lines()
            .find(|l| l.starts_with(needle))
            .unwrap_or("")
            .to_string()
    };
    assert!(
        line(&removed[..removed.len() - 1]).contains("missing in B"),
        "{text}"
    );
    assert!(
        line(&raised[..raised.len() - 1]).contains("+3 REGRESSION"),
        "{text}"
    );
    // a bad experiment file names the field
    std::fs::write(&cfg, SMALL.replace("runs = 2", "runs = 0")).unwrap();
    let o = mpcrl(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("`runs`"));
}

#[test]
fn the_reference_report_matches_the_schema() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("reports/reference/report.json");
    let report: Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    validate(&report);
    assert_eq!(report["name"], "paper");
}

#[test]
fn a_killed_run_leaves_whole_files_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("k.toml");
    // every 5th solve sleeps 10 ms (the fault injector): an episode of 100 steps takes at least
    // 0.2 s on any machine, so the kills below land mid-run however fast the solvers are
    let text = SMALL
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

#[test]
fn the_same_config_and_seed_give_the_same_report_but_for_timing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("d.toml");
    std::fs::write(&cfg, SMALL.replace("duration = 3.0", "duration = 2.0")).unwrap();
    let mut texts = Vec::new();
    for (name, jobs) in [("a", "1"), ("b", "2")] {
        let out = dir.path().join(name);
        let o = mpcrl(&[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
            "--jobs",
            jobs,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mut v: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        strip_timing(&mut v);
        texts.push(serde_json::to_string_pretty(&v).unwrap());
        // and every episode file
        let mut eps: Vec<_> = std::fs::read_dir(out.join("episodes"))
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        eps.sort();
        for e in eps {
            let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&e).unwrap()).unwrap();
            strip_timing(&mut v);
            // the file's digest covers its timing too
            v.as_object_mut().unwrap().remove("sha256");
            texts.push(format!(
                "{}\n{}",
                e.file_name().unwrap().to_string_lossy(),
                serde_json::to_string(&v).unwrap()
            ));
        }
    }
    let half = texts.len() / 2;
    assert_eq!(texts.len() % 2, 0);
    for i in 0..half {
        assert!(
            texts[i] == texts[half + i],
            "differs beyond timing: {}",
            &texts[i][..texts[i].len().min(80)]
        );
    }
}

/// Two shards running at the same time into one `--out` folder (issue 12, class 5): each
/// cleans up only what a finished mpcrl process left, so neither deletes the other's in-flight
/// files; both succeed, and the folder merges into the report of an unsharded run.
#[test]
fn two_concurrent_shards_share_one_folder() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("s.toml");
    // every 3rd solve sleeps 5 ms: the two processes overlap for the whole run
    let text = SMALL.replace("duration = 3.0", "duration = 2.0").replace(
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
    std::fs::write(&cfg, SMALL.replace("duration = 3.0", "duration = 2.0")).unwrap();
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
fn tune_sweeps_horizons_and_recommends_within_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("t.toml");
    std::fs::write(
        &cfg,
        SMALL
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

#[test]
fn a_resume_removes_stale_temporaries_redoes_truncated_files_and_reuses_nothing_after_a_change() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("r.toml");
    let text = SMALL.replace("duration = 3.0", "duration = 1.0");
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

#[test]
fn sqp_rtis_single_iteration_is_no_failure_in_report_compare() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("rti.toml");
    let text = SMALL
        .replace(
            "backends = [\"sqp\", \"nelder-mead\"]",
            "backends = [\"sqp-rti\"]",
        )
        .replace("horizons_s = [0.2, 1.2]", "horizons_s = [1.2]")
        .replace(
            "controllers = [\"mpc\", \"sql\"]",
            "controllers = [\"mpc\"]",
        )
        .replace(
            "pretrained_backends = [\"sqp\"]",
            "pretrained_backends = []",
        )
        .replace("duration = 3.0", "duration = 1.0");
    let text = text[..text.find("[backend.nelder-mead]").unwrap()].to_string();
    std::fs::write(&cfg, &text).unwrap();
    let out = dir.path().join("out");
    let r = run_report(&cfg, &out, &[]);
    let g = &r["groups"][0];
    assert_eq!(g["backend"], "sqp-rti");
    // every step but each episode's first (RTI's initialisation, converged) ends at the
    // iteration limit of 1, as planned: no failure, though not stationary. 1 s at dt 0.1 s:
    // 10 steps per episode
    let s = &g["solves"];
    let episodes = s["solves"].as_u64().unwrap() / 10;
    assert!(episodes > 0, "{s}");
    assert_eq!(s["claimed"]["converged"], episodes, "{s}");
    assert_eq!(
        s["claimed"]["iteration-limit"].as_u64().unwrap(),
        s["solves"].as_u64().unwrap() - episodes,
        "{s}"
    );
    assert_eq!(s["failures"], 0, "{s}");
    assert!(
        s["verified"].as_u64().unwrap() < s["solves"].as_u64().unwrap(),
        "{s}"
    );
    let c = mpcrl(&[
        "report",
        "compare",
        out.to_str().unwrap(),
        out.to_str().unwrap(),
        "--fail-on-regression",
    ]);
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    assert!(String::from_utf8_lossy(&c.stdout)
        .contains("| sqp-rti | 1.00 | 1.00 | 1.00 | +0.0000 | +0.000 | none |"));
}

#[test]
fn the_report_names_its_inputs_by_sha256() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("p.toml");
    std::fs::write(
        &cfg,
        SMALL
            .replace("duration = 3.0", "duration = 0.5")
            .replace("runs = 2", "runs = 1"),
    )
    .unwrap();
    let out = dir.path().join("out");
    let r = run_report(&cfg, &out, &[]);
    // an independent digest: coreutils' sha256sum
    let sha = |p: &Path| -> String {
        let o = Command::new("sha256sum").arg(p).output().unwrap();
        String::from_utf8_lossy(&o.stdout)
            .split_whitespace()
            .next()
            .unwrap()
            .to_string()
    };
    let e = &r["provenance"]["experiment"];
    assert_eq!(e["sha256"].as_str().unwrap(), sha(&cfg));
    assert_eq!(e["bytes"], std::fs::metadata(&cfg).unwrap().len());
    // the replay section read the embedded dataset: its bytes are datasets/sim-default/states.csv
    let d = &r["provenance"]["datasets"][0];
    let csv = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/sim-default/states.csv");
    assert_eq!(d["sha256"].as_str().unwrap(), sha(&csv));
    assert_eq!(d["path"], "embedded:datasets/sim-default/states.csv");
}

/// The keys an experiment file sets at its top level (tables included), but `sources`.
fn keys_set(text: &str) -> Vec<String> {
    let t: toml::Table = toml::from_str(text).unwrap();
    t.keys().filter(|k| *k != "sources").cloned().collect()
}

/// Issue 11: every setting of the two protocol files is marked `paper`, `rcognita` or `chosen`,
/// with what supports it; a source naming no setting, of no kind or without support is refused.
#[test]
fn every_setting_of_the_protocols_has_a_source_and_bad_sources_are_refused() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for f in [
        "experiments/paper.toml",
        "experiments/rcognita.toml",
        "experiments/learning.toml",
    ] {
        let text = std::fs::read_to_string(root.join(f)).unwrap();
        let c = mpcrl::experiment::ExperimentConfig::parse(f, &text).unwrap();
        for k in keys_set(&text) {
            let s = c
                .sources
                .get(&k)
                .unwrap_or_else(|| panic!("{f}: `{k}` has no source"));
            assert!(s.note.len() > 10, "{f}: `{k}`: {s}");
        }
    }
    let paper = mpcrl::experiment::ExperimentConfig::parse(
        "paper",
        &std::fs::read_to_string(root.join("experiments/paper.toml")).unwrap(),
    )
    .unwrap();
    use mpcrl::experiment::sources::SourceKind;
    let kind = |k: &str| paper.sources[k].kind;
    // what the paper fixes, and what it leaves open (issue 11's lists)
    for k in ["controllers", "profile", "runs", "critic_features"] {
        assert_eq!(kind(k), SourceKind::Paper, "{k}");
    }
    for k in [
        "dt",
        "pred_step",
        "critic_buffer",
        "critic_ridge",
        "duration",
        "starts",
    ] {
        assert_eq!(kind(k), SourceKind::Chosen, "{k}");
    }
    assert_eq!(kind("weights"), SourceKind::Rcognita);
    // a source for no setting, or of no kind, is refused naming it
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    for (extra, needle) in [
        ("[sources]\nhorizon = \"paper: 1.2 s\"\n", "sources.horizon"),
        (
            "[sources]\ndt = \"guessed: 0.1\"\n",
            "`guessed` is no source",
        ),
        ("[sources]\ndt = \"paper:\"\n", "say what supports it"),
    ] {
        std::fs::write(&cfg, format!("{SMALL}{extra}")).unwrap();
        let o = mpcrl(&[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            dir.path().join("o").to_str().unwrap(),
            "--quiet",
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(needle),
            "{extra}: {err}"
        );
    }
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
    let starts = |v: &str| SMALL.replace("starts = [[-2.0, -2.0, 0.0], [2.0, 2.0, 3.14]]", v);
    let cases: [(String, &str); 9] = [
        (
            SMALL.replace(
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
            SMALL.replace(
                "controllers = [\"mpc\", \"sql\"]",
                "controllers = [\"mpc\", \"mpc\"]",
            ),
            "`controllers`",
        ),
        (
            SMALL.replace("horizons_s = [0.2, 1.2]", "horizons_s = [0.2, 0.2]"),
            "lists 0.2 s twice",
        ),
        (
            SMALL.replace(
                "starts = [[-2.0, -2.0, 0.0], [2.0, 2.0, 3.14]]",
                "starts = [[-2.0, -2.0, 0.0], [-2.0, -2.0, 0.0]]",
            ),
            "`starts[1]`",
        ),
        (
            SMALL.replace("runs = 2", "runs = 1000000000"),
            "above the limit of 1000000",
        ),
        (
            SMALL.replace("runs = 2", "runs = 200000"),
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
    std::fs::write(&cfg, SMALL).unwrap();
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

const TINY_BASE: &str = r#"
name = "base"
controllers = ["mpc", "rql"]
backends = ["sqp"]
horizons_s = [0.2, 1.2]
pred_step = 0.1
dt = 0.1
duration = 2.0
goal = [0.0, 0.0, 0.0]
starts = [[-2.0, -2.0, 0.0], [2.0, 2.0, 3.14]]
runs = 2
seed = 0
noise_std = [0.005, 0.01]
actuator_lag = 0.05
weights = [1.0, 10.0, 1.0, 0.0, 0.0]
gamma = 1.0
profile = "paper"
critic_buffer = 10
critic_features = "quadratic"
critic_ridge = 100.0
pretrained_backends = []
probe_every = 1000
"#;

/// An experiment on a calibrated plant with a baseline: the baseline runs into `out/baseline`,
/// the report sets the verdicts side by side (schema-valid) and names what differs; a report
/// folder serves as a baseline too; a baseline that names one of its own is refused.
#[test]
fn a_baseline_sets_the_verdicts_side_by_side() {
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("base.toml");
    std::fs::write(&base, TINY_BASE).unwrap();
    let cal_text = TINY_BASE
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
        TINY_BASE.replace(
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

/// reports/schema.json's list of backends is the solver crate's, in its order: a backend added
/// to the registry and not to the schema fails here.
#[test]
fn the_schema_lists_every_backend_of_the_solver_crate() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("reports/schema.json");
    let schema: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let listed: Vec<&str> = schema["$defs"]["backend"]["enum"]
        .as_array()
        .expect("$defs.backend.enum")
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let registry: Vec<&str> = mpcrl::solvers::BackendKind::all()
        .iter()
        .map(|k| k.name())
        .collect();
    assert_eq!(listed, registry);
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
        std::fs::write(&cfg, format!("baseline = \"{spec}\"\n{SMALL}")).unwrap();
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
