//! Helpers of the tests of `mpcrl run`: a run's report, its schema check, the tidy tables'
//! check against the episode files, and a small experiment.

use std::path::Path;

use serde_json::Value;

use super::mpcrl;

/// `mpcrl run --config CFG --out OUT --quiet` (plus `extra`), which must succeed; returns the
/// report it wrote.
pub fn run_report(cfg: &Path, out: &Path, extra: &[&str]) -> Value {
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

pub fn schema() -> jsonschema::Validator {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("reports/schema.json"))
            .unwrap();
    jsonschema::validator_for(&serde_json::from_str(&text).unwrap()).unwrap()
}

pub fn validate(report: &Value) {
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
pub fn csv_rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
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
pub fn check_tidy_tables(out: &Path, report: &Value) {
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

/// A small experiment: MPC and SQL × sqp and Nelder–Mead × 0.2 and 1.2 s × two starts × two
/// runs, 3 s, a pre-trained critic on sqp, probes and a replay.
pub fn small() -> String {
    super::experiment(
        &[
            ("name", "\"small\""),
            ("controllers", "[\"mpc\", \"sql\"]"),
            ("backends", "[\"sqp\", \"nelder-mead\"]"),
            ("horizons_s", "[0.2, 1.2]"),
            ("duration", "3.0"),
            ("starts", "[[-2.0, -2.0, 0.0], [2.0, 2.0, 3.14]]"),
            ("runs", "2"),
            ("pretrained_backends", "[\"sqp\"]"),
            ("probe_every", "10"),
        ],
        "[backend.nelder-mead]\nmax_evals = 300\n[replay]\ndataset = \"default\"\ngoal = [0.0, 0.0, 0.0]\ncontrollers = [\"sql\"]\nhorizons_s = [0.2]\n",
    )
}
