//! `mpcrl study`: a small study run end to end. Its intervals and verdicts are
//! recomputed here from the episode files (paired by start and seed), the forest plot and page
//! are written, and two shards in one folder aggregate to the unsharded study.

use std::collections::BTreeMap;
use std::path::Path;

mod common;
use common::mpcrl;

use serde_json::Value;

const STUDY: &str = r#"
base = "BASE"
primary = "PRIMARY"
backend = "sqp"
runs = 2
design = "full"
bootstrap = 2000
bootstrap_seed = 3
starts = [[-2.0, -2.0, 0.0], [2.0, 2.0, 3.141592653589793], [1.0, -1.5, 0.5]]
[thresholds]
alpha = 0.05
min_verified = 0.5
[axes]
critic_features = ["quadratic"]
critic_solve = [{ ridge = 100.0 }]
critic_buffer = [10]
action_weight = [0.0]
duration = [3.0]
pred_step = [0.1, 0.2]
horizon = [0.6, 0.2]
"#;

fn study_files(dir: &Path) -> std::path::PathBuf {
    let base = dir.join("base.toml");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/paper.toml"),
    )
    .unwrap()
    .replace(
        "starts = [[-2.0, -2.0, 0.0], [2.0, -2.0, 1.5707963267948966], [-2.0, 2.0, -1.5707963267948966], [2.0, 2.0, 3.141592653589793]]",
        "starts = [[-2.0, -2.0, 0.0], [2.0, 2.0, 3.141592653589793]]",
    );
    std::fs::write(&base, text).unwrap();
    let primary = dir.join("claims.toml");
    std::fs::write(&primary, PRIMARY).unwrap();
    let f = dir.join("study.toml");
    let text = STUDY
        .replace("BASE", base.to_str().unwrap())
        .replace("PRIMARY", primary.to_str().unwrap());
    std::fs::write(&f, text).unwrap();
    f
}

/// Runs `mpcrl study` on `cfg` into `out` (it must succeed) and reads its study.json.
fn run_study(cfg: &Path, out: &Path) -> Value {
    let o = mpcrl(&[
        "study",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap()
}

/// The small study's primary analysis: its base setting at its two horizons.
const PRIMARY: &str = r#"
alpha = 0.05
bootstrap = 2000
family = "the primary tests"
[setting]
critic_features = "quadratic"
critic_solve = { ridge = 100.0 }
critic_buffer = 10
action_weight = 0.0
duration = 3.0
pred_step = 0.1
horizons = [0.2, 0.6]
[sources]
all = "the test's"
[[test]]
claim = "RQL beats MPC"
hypothesis = "rql-below-mpc"
horizon = 0.2
[[test]]
claim = "SQL beats MPC"
hypothesis = "sql-below-mpc"
horizon = 0.2
[[test]]
claim = "SQL least effort"
hypothesis = "sql-least-effort"
horizon = 0.6
[[test]]
claim = "MPC better long"
hypothesis = "mpc-better-long"
[[test]]
claim = "RQL advantage larger short"
hypothesis = "rql-advantage-larger-short"
"#;

/// `mpcrl study` writes the primary table of its claims file apart from the exploratory one,
/// each primary row the exploratory test of the same hypothesis and setting (estimate and
/// interval alike at the same resamples) but corrected across the primary family; and its
/// verdicts are the same for five bootstrap seeds (the episodes reused, only the claims redone).
#[test]
fn the_primary_table_is_written_apart_and_its_verdicts_do_not_move_with_the_seed() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = study_files(dir.path());
    let out = dir.path().join("out");
    let mut seen: Vec<Vec<(String, String, String)>> = Vec::new();
    for seed in 1..=5 {
        let text = std::fs::read_to_string(&cfg)
            .unwrap()
            .replace("bootstrap_seed = 3", &format!("bootstrap_seed = {seed}"));
        std::fs::write(&cfg, text).unwrap();
        let st = run_study(&cfg, &out);
        let p = &st["primary"];
        assert_eq!(
            p["settings"],
            serde_json::json!([
                "f15-ridge100-m10-a0-t3-h0.1-H0.2",
                "f15-ridge100-m10-a0-t3-h0.1-H0.6"
            ])
        );
        let rows = p["rows"].as_array().unwrap();
        assert_eq!(rows.len(), 5);
        assert_eq!(rows[0]["claim"], "RQL beats MPC");
        assert_eq!(rows[0]["row"]["hypothesis"], "rql-below-mpc");
        assert_eq!(rows[3]["row"]["horizons_s"], serde_json::json!([0.2, 0.6]));
        // the same test in the exploratory table: the same estimate
        let ex = st["exploratory"]["rows"].as_array().unwrap();
        let twin = ex
            .iter()
            .find(|r| {
                r["hypothesis"] == "rql-below-mpc"
                    && r["cell"] == "f15-ridge100-m10-a0-t3-h0.1-H0.2"
            })
            .unwrap();
        assert_eq!(
            twin["interval"]["estimate"],
            rows[0]["row"]["interval"]["estimate"]
        );
        // Holm across the primary family, from its rows' p-values
        let ps: Vec<f64> = rows
            .iter()
            .filter(|r| r["row"]["verdict"] != "not-testable")
            .map(|r| r["row"]["interval"]["p"].as_f64().unwrap())
            .collect();
        let tested: Vec<&Value> = rows
            .iter()
            .filter(|r| r["row"]["verdict"] != "not-testable")
            .collect();
        for (r, rej) in tested.iter().zip(holm(&ps, 0.05)) {
            let want = if rej {
                r["row"]["verdict"].clone()
            } else {
                "undecided".into()
            };
            assert_eq!(r["row"]["corrected"], want, "{r}");
        }
        let md = std::fs::read_to_string(out.join("study.md")).unwrap();
        let (primary, exploratory) = md.split_once("### Exploratory").unwrap();
        assert!(
            primary.contains("### Primary analysis (pre-registered"),
            "{md}"
        );
        assert!(
            primary.contains("| RQL beats MPC | `rql-below-mpc` |"),
            "{primary}"
        );
        assert!(exploratory.contains("| `rql-below-mpc` |"));
        if seed > 1 {
            assert_eq!(st["counts"]["computed"], 0, "the episodes are reused");
        }
        seen.push(
            rows.iter()
                .map(|r| {
                    (
                        r["row"]["hypothesis"].to_string(),
                        r["row"]["verdict"].to_string(),
                        r["row"]["corrected"].to_string(),
                    )
                })
                .collect(),
        );
    }
    assert!(seen.iter().all(|s| *s == seen[0]), "{seen:?}");
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// The test's own Holm step-down: sort, compare the i-th smallest with α/(m − i), stop at the
/// first that fails.
fn holm(p: &[f64], alpha: f64) -> Vec<bool> {
    let mut idx: Vec<usize> = (0..p.len()).collect();
    idx.sort_by(|a, b| p[*a].partial_cmp(&p[*b]).unwrap());
    let mut out = vec![false; p.len()];
    for (i, k) in idx.iter().enumerate() {
        if p[*k] > alpha / (p.len() - i) as f64 {
            break;
        }
        out[*k] = true;
    }
    out
}

type Costs = BTreeMap<String, BTreeMap<(u64, u64), f64>>;

fn costs_of(dir: &Path) -> Costs {
    let mut cost: Costs = BTreeMap::new();
    for e in std::fs::read_dir(dir.join("episodes")).unwrap() {
        let v: Value =
            serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap();
        let c = &v["result"]["config"];
        cost.entry(c["controller"].as_str().unwrap().to_string())
            .or_default()
            .insert(
                (v["start"].as_u64().unwrap(), c["seed"].as_u64().unwrap()),
                v["result"]["accumulated_cost"].as_f64().unwrap(),
            );
    }
    cost
}

/// The exact distribution of the two-level bootstrap's mean over `clusters` (each a list of
/// unit values): every ordered draw of as many clusters as there are, with replacement, and of
/// each drawn cluster's units, with replacement, equally likely. (value, probability) pairs.
fn exact_bootstrap(clusters: &[Vec<f64>]) -> Vec<(f64, f64)> {
    // per cluster: the distribution of the sum of its resampled units
    let sums: Vec<Vec<(f64, f64)>> = clusters
        .iter()
        .map(|c| {
            let mut out = vec![(0.0, 1.0)];
            for _ in 0..c.len() {
                out = out
                    .iter()
                    .flat_map(|(s, w)| c.iter().map(move |v| (s + v, w / c.len() as f64)))
                    .collect();
            }
            out
        })
        .collect();
    let units: usize = clusters.iter().map(Vec::len).sum();
    let k = clusters.len();
    let mut dist = vec![(0.0, 1.0, 0usize)];
    for _ in 0..k {
        dist = dist
            .iter()
            .flat_map(|(s, w, n)| {
                sums.iter().enumerate().flat_map(move |(ci, cs)| {
                    cs.iter()
                        .map(move |(v, wv)| (s + v, w * wv / k as f64, n + clusters[ci].len()))
                })
            })
            .collect();
    }
    assert!(
        dist.iter().all(|(_, _, n)| *n == units),
        "equal-sized clusters only"
    );
    dist.into_iter()
        .map(|(s, w, n)| (s / n as f64, w))
        .collect()
}

#[test]
fn a_small_study_tests_every_claim_and_agrees_with_its_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = study_files(dir.path());
    let out = dir.path().join("out");
    let st = run_study(&cfg, &out);
    let settings = st["settings"].as_array().unwrap();
    assert_eq!(settings.len(), 4);
    // h = 0.2 s at a 0.2 s horizon is N = 1: listed as degenerate with its reason, never run
    let deg: Vec<&Value> = settings
        .iter()
        .filter(|s| s["status"]["kind"] == "degenerate")
        .collect();
    assert_eq!(deg.len(), 1);
    assert_eq!(deg[0]["horizon_steps"], 1);
    assert!(deg[0]["status"]["reason"]
        .as_str()
        .unwrap()
        .contains("N = 1"));
    assert!(!out.join(deg[0]["id"].as_str().unwrap()).exists());
    let rows = st["exploratory"]["rows"].as_array().unwrap();
    assert!(rows.iter().all(|r| !r["cell"]
        .as_str()
        .unwrap()
        .contains(deg[0]["id"].as_str().unwrap())));
    let tested: Vec<&Value> = settings
        .iter()
        .filter(|s| s["status"]["kind"] == "tested")
        .collect();
    assert_eq!(tested.len(), 3);
    let mut by_id: BTreeMap<String, Costs> = BTreeMap::new();
    for s in &tested {
        let id = s["id"].as_str().unwrap().to_string();
        let cost = costs_of(&out.join(&id));
        for (i, ctl) in ["mpc", "rql", "sql"].iter().enumerate() {
            let v: Vec<f64> = cost[*ctl].values().copied().collect();
            assert_eq!(v.len(), 6, "3 starts × 2 runs");
            let est = s["cost"][i]["estimate"].as_f64().unwrap();
            assert!((est - mean(&v)).abs() < 1e-9 * mean(&v));
        }
        // RQL − MPC over (start, seed) pairs, overall and per start
        let d: BTreeMap<(u64, u64), f64> = cost["rql"]
            .iter()
            .map(|(k, x)| (*k, x - cost["mpc"][k]))
            .collect();
        let row = rows
            .iter()
            .find(|r| r["hypothesis"] == "rql-below-mpc" && r["cell"] == id.as_str())
            .unwrap();
        let i = &row["interval"];
        let dv: Vec<f64> = d.values().copied().collect();
        let (lo, hi) = (i["lo"].as_f64().unwrap(), i["hi"].as_f64().unwrap());
        assert!(
            (i["estimate"].as_f64().unwrap() - mean(&dv)).abs() < 1e-9 * mean(&dv).abs().max(1.0)
        );
        // resampled means of the differences lie within their range
        let (dmin, dmax) = dv
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
        assert!(dmin <= lo && lo <= hi && hi <= dmax, "{row}");
        // against the exact two-level bootstrap distribution, enumerated here: starts drawn
        // with replacement, then each drawn start's seeds with replacement; the 2000 resamples'
        // quantiles and p-value must agree with it within their sampling error
        let clusters: Vec<Vec<f64>> = (0..3u64)
            .map(|st| {
                d.iter()
                    .filter(|(k, _)| k.0 == st)
                    .map(|(_, v)| *v)
                    .collect()
            })
            .collect();
        let exact = exact_bootstrap(&clusters);
        let cdf_below = |x: f64| {
            exact
                .iter()
                .filter(|(v, _)| *v < x - 1e-12)
                .map(|(_, w)| w)
                .sum::<f64>()
        };
        let cdf_at = |x: f64| {
            exact
                .iter()
                .filter(|(v, _)| *v <= x + 1e-12)
                .map(|(_, w)| w)
                .sum::<f64>()
        };
        // 4 standard errors of a quantile's level at B = 2000: 4·√(0.025·0.975/2000) ≈ 0.014
        for (x, q) in [(lo, 0.025), (hi, 0.975)] {
            assert!(
                cdf_below(x) <= q + 0.014 && cdf_at(x) >= q - 0.014,
                "{row}: the bootstrap's {q} quantile {x} is at the exact levels {} … {}",
                cdf_below(x),
                cdf_at(x)
            );
        }
        let p_exact = (2.0 * cdf_at(0.0).min(1.0 - cdf_below(0.0))).min(1.0);
        let p = i["p"].as_f64().unwrap();
        assert!((p - p_exact).abs() <= 0.03, "{row}: p {p}, exact {p_exact}");
        assert_eq!(
            (i["clusters"].as_u64(), i["units"].as_u64()),
            (Some(3), Some(6))
        );
        let want = if hi < 0.0 {
            "holds"
        } else if lo > 0.0 {
            "fails"
        } else {
            "undecided"
        };
        assert_eq!(row["verdict"], want);
        for p in row["per_start"].as_array().unwrap() {
            let start = p[0].as_u64().unwrap();
            let own: Vec<f64> = d
                .iter()
                .filter(|(k, _)| k.0 == start)
                .map(|(_, v)| *v)
                .collect();
            assert!((p[1].as_f64().unwrap() - mean(&own)).abs() < 1e-9 * mean(&own).abs().max(1.0));
            assert_eq!(p[2], 2);
        }
        by_id.insert(id, cost);
    }
    // the horizon pair (h = 0.1 s: 0.2 s against 0.6 s): MPC's cost difference, long − short
    let pair = rows
        .iter()
        .find(|r| r["hypothesis"] == "mpc-better-long")
        .unwrap();
    assert_eq!(pair["horizons_s"], serde_json::json!([0.2, 0.6]));
    let (short, long) = pair["cell"].as_str().unwrap().split_once(" vs ").unwrap();
    let ms: Vec<f64> = by_id[short]["mpc"].values().copied().collect();
    let ml: Vec<f64> = by_id[long]["mpc"].values().copied().collect();
    let e = pair["interval"]["estimate"].as_f64().unwrap();
    assert!((e - (mean(&ml) - mean(&ms))).abs() < 1e-9 * e.abs().max(1.0));
    assert_eq!(
        rows.iter()
            .filter(|r| r["hypothesis"] == "mpc-better-long")
            .count(),
        1
    );
    // the final-error claim only at the long horizon (0.6 s): two settings
    assert_eq!(
        rows.iter()
            .filter(|r| r["hypothesis"] == "sql-smallest-final-error")
            .count(),
        2
    );
    // Holm within each family, recomputed here from the rows' p-values (the not testable rows,
    // with no p-value, in no family)
    for f in st["exploratory"]["families"].as_array().unwrap() {
        let fam: Vec<&Value> = rows
            .iter()
            .filter(|r| r["hypothesis"] == f["hypothesis"] && r["verdict"] != "not-testable")
            .collect();
        assert_eq!(f["tests"].as_u64().unwrap() as usize, fam.len());
        let p: Vec<f64> = fam
            .iter()
            .map(|r| r["interval"]["p"].as_f64().unwrap())
            .collect();
        for (r, rej) in fam.iter().zip(holm(&p, 0.05)) {
            let want = if rej {
                r["verdict"].clone()
            } else {
                "undecided".into()
            };
            assert_eq!(r["corrected"], want, "{r}");
        }
    }
    // episodes.csv: every tested episode, the setting in front; the means recomputed from it
    let mut rdr = csv::Reader::from_path(out.join("episodes.csv")).unwrap();
    let head = rdr.headers().unwrap().clone();
    assert_eq!(&head[0], "setting");
    let col = |n: &str| head.iter().position(|h| h == n).unwrap();
    let (cc, cs) = (col("controller"), col("accumulated_cost"));
    let mut sums: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    for r in rdr.records() {
        let r = r.unwrap();
        sums.entry((r[0].to_string(), r[cc].to_string()))
            .or_default()
            .push(r[cs].parse().unwrap());
    }
    assert_eq!(sums.values().map(Vec::len).sum::<usize>(), 3 * 18);
    for s in &tested {
        let est = s["cost"][1]["estimate"].as_f64().unwrap();
        let v = &sums[&(s["id"].as_str().unwrap().to_string(), "rql".to_string())];
        assert!((mean(v) - est).abs() < 1e-9 * est);
    }
    // table, forest plot, page
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(
        md.contains("degenerate, not run") && md.contains("| `rql-below-mpc` |"),
        "{md}"
    );
    assert!(md.contains("**Per start**"));
    let svg = std::fs::read_to_string(out.join("forest.svg")).unwrap();
    assert!(svg.contains("cost(RQL) − cost(MPC)") && svg.contains("cost(SQL) − cost(RQL)"));
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(page.contains("<figure id=\"fig-forest\"><svg"));

    // two shards in one folder, then the aggregation reuses every episode: the same study
    let sh = dir.path().join("sharded");
    for s in ["1/2", "2/2"] {
        let o = mpcrl(&[
            "study",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            sh.to_str().unwrap(),
            "--quiet",
            "--shard",
            s,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(!sh.join("study.json").exists());
    }
    let o = mpcrl(&[
        "study",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        sh.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success());
    let st2: Value =
        serde_json::from_str(&std::fs::read_to_string(sh.join("study.json")).unwrap()).unwrap();
    assert_eq!(st2["settings"], st["settings"]);
    assert_eq!(st2["exploratory"], st["exploratory"]);
    assert_eq!(st2["primary"], st["primary"]);
    // a base whose every 10th solve fails: 90 % verified, below a 99 % threshold: every setting
    // is listed as unreliable and no claim is tested
    let base = dir.path().join("base.toml");
    let text = std::fs::read_to_string(&base).unwrap().replace(
        "[backend.nelder-mead]",
        "[faults]\nfail_every = 10\n[backend.nelder-mead]",
    );
    std::fs::write(&base, text).unwrap();
    std::fs::write(
        &cfg,
        STUDY
            .replace("BASE", base.to_str().unwrap())
            .replace("PRIMARY", dir.path().join("claims.toml").to_str().unwrap())
            .replace("min_verified = 0.5", "min_verified = 0.99"),
    )
    .unwrap();
    let un = dir.path().join("unreliable");
    let o = mpcrl(&[
        "study",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        un.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let st3: Value =
        serde_json::from_str(&std::fs::read_to_string(un.join("study.json")).unwrap()).unwrap();
    let kinds: Vec<&str> = st3["settings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["status"]["kind"].as_str().unwrap())
        .collect();
    assert_eq!(
        kinds.iter().filter(|k| **k == "unreliable").count(),
        3,
        "{kinds:?}"
    );
    for s in st3["settings"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["status"]["kind"] == "unreliable")
    {
        let v = s["status"]["verified"].as_f64().unwrap();
        assert!(v < 0.99 && (v - s["verified_share"].as_f64().unwrap()).abs() < 1e-15);
    }
    assert!(st3["exploratory"]["rows"].as_array().unwrap().is_empty());
    // the primary analysis cannot be made, and says why
    assert!(
        st3["primary"]["not_made"]
            .as_str()
            .unwrap()
            .contains("unreliable"),
        "{}",
        st3["primary"]
    );
    assert!(st3["primary"]["rows"].as_array().unwrap().is_empty());
    let md = std::fs::read_to_string(un.join("study.md")).unwrap();
    assert!(md.contains("unreliable: "), "{md}");
    // bad study files name their field
    for (from, to, field) in [
        ("runs = 2", "runs = 0", "`runs`"),
        ("alpha = 0.05", "alpha = 0.7", "`thresholds.alpha`"),
        (
            "min_verified = 0.5",
            "min_verified = 1.5",
            "`thresholds.min_verified`",
        ),
    ] {
        std::fs::write(&cfg, STUDY.replace("BASE", "paper").replace(from, to)).unwrap();
        let o = mpcrl(&[
            "study",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(field), "{err}");
    }
}

/// An `[[extra]]` setting (the short horizon at a finer prediction step and control period)
/// runs beside the design under its own id, and the study says per horizon, h and δ how many
/// of each controller's episodes stabilised, counts recomputed here from episodes.csv.
#[test]
fn an_extra_setting_runs_and_stabilisation_is_reported_per_horizon() {
    let d = tempfile::tempdir().unwrap();
    let f = study_files(d.path());
    let text = std::fs::read_to_string(&f)
        .unwrap()
        .replace("runs = 2", "runs = 1")
        .replace("design = \"full\"", "design = \"one-at-a-time\"")
        + "[[extra]]\nhorizon = 0.2\npred_step = 0.05\ndt = 0.05\n";
    std::fs::write(&f, text).unwrap();
    let out = d.path().join("out");
    let st = run_study(&f, &out);
    let settings = st["settings"].as_array().unwrap();
    let extra = settings
        .iter()
        .find(|s| s["id"] == "f15-ridge100-m10-a0-t3-h0.05-H0.2-d0.05")
        .expect("the extra setting ran under its own id");
    assert_eq!(extra["horizon_steps"], 4);
    assert_eq!(extra["setting"]["dt"], 0.05);
    // its episodes ran at δ = 0.05 s: 60 steps over 3 s
    let csv = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let of_extra: Vec<&Vec<&str>> = rows
        .iter()
        .filter(|r| r[0] == extra["id"].as_str().unwrap())
        .collect();
    assert_eq!(of_extra.len(), 3 * 3, "three controllers from three starts");
    assert!(of_extra
        .iter()
        .all(|r| r[col("dt_s")] == "0.05" && r[col("steps")] == "60"));
    // each setting's counts are those of its episodes
    for s in settings.iter().filter(|s| s["episodes"].as_u64() > Some(0)) {
        for (k, ctl) in ["mpc", "rql", "sql"].iter().enumerate() {
            let mine: Vec<_> = rows
                .iter()
                .filter(|r| r[0] == s["id"].as_str().unwrap() && r[col("controller")] == *ctl)
                .collect();
            let won = mine
                .iter()
                .filter(|r| r[col("stabilised")] == "true")
                .count();
            assert_eq!(
                s["stabilised"][k],
                serde_json::json!([won, mine.len()]),
                "{} {ctl}",
                s["id"]
            );
        }
    }
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("### Does anything stabilise?"), "{md}");
    let row = md
        .lines()
        .find(|l| l.starts_with("| 0.200 | 0.050 | 0.050 | 4 | 1 |"))
        .expect("a row for the 0.2 s horizon at h = δ = 0.05 s");
    let w = &extra["stabilised"];
    let any = (0..3).any(|k| w[k][0].as_u64() > Some(0));
    assert!(
        row.ends_with(if any { "| yes |" } else { "| no |" }),
        "{row}"
    );
}

/// The primary run's baselines: MPC with a terminal cost κ·ρ (RQL frozen at Q̂ = κ·ρ) and RQL
/// and SQL frozen at a warm-up's final weights run at both primary settings, their critics
/// never change, RQL frozen at Q̂ = ρ is MPC exactly, and the table's means and paired
/// differences are those of episodes.csv.
#[test]
fn the_baselines_separate_learning_from_structure() {
    let d = tempfile::tempdir().unwrap();
    let f = study_files(d.path());
    let claims = d.path().join("claims.toml");
    let text = std::fs::read_to_string(&claims).unwrap().replacen(
        "[setting]",
        "[baselines]\nterminal_kappa = [3.0]\nfrozen = true\n\n[setting]",
        1,
    );
    std::fs::write(&claims, text).unwrap();
    let text = std::fs::read_to_string(&f)
        .unwrap()
        .replace("runs = 2", "runs = 1")
        .replace("design = \"full\"", "design = \"one-at-a-time\"");
    std::fs::write(&f, text).unwrap();
    let out = d.path().join("out");
    let st = run_study(&f, &out);
    let rows = st["primary"]["baselines"].as_array().unwrap();
    // per horizon: MPC, RQL, SQL, κ = 3, RQL frozen, SQL frozen
    assert_eq!(rows.len(), 2 * 6, "{rows:#?}");
    let csv = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let rows_csv: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let costs = |setting: &str, ctl: &str, critic: &str| -> BTreeMap<(String, String), f64> {
        rows_csv
            .iter()
            .filter(|r| {
                r[0] == setting && r[col("controller")] == ctl && r[col("critic")] == critic
            })
            .map(|r| {
                (
                    (r[col("start")].to_string(), r[col("seed")].to_string()),
                    r[col("accumulated_cost")].parse().unwrap(),
                )
            })
            .collect()
    };
    for (h, id) in [
        (0.2, "f15-ridge100-m10-a0-t3-h0.1-H0.2"),
        (0.6, "f15-ridge100-m10-a0-t3-h0.1-H0.6"),
    ] {
        let mpc = costs(id, "mpc", "none");
        assert_eq!(mpc.len(), 3);
        // RQL frozen at Q̂ = ρ (the frozen run's online episodes): MPC, bit for bit
        let same = costs(&format!("{id}-frozen"), "rql", "online");
        assert_eq!(same, mpc, "{id}");
        // no baseline critic ever changed
        for r in rows_csv
            .iter()
            .filter(|r| r[0].starts_with(&format!("{id}-")))
        {
            assert_eq!(r[col("critic_weight_change_total")], "0", "{r:?}");
        }
        let term = costs(&format!("{id}-terminal-k3"), "rql", "online");
        let row = rows
            .iter()
            .find(|r| r["horizon_s"] == h && r["kind"]["terminal"]["kappa"] == 3.0)
            .expect("the κ = 3 row");
        let mean = term.values().sum::<f64>() / term.len() as f64;
        let est = row["cost"]["estimate"].as_f64().unwrap();
        assert!((est - mean).abs() <= 1e-9 * mean.abs(), "{est} vs {mean}");
        let diff = term.iter().map(|(k, c)| c - mpc[k]).sum::<f64>() / term.len() as f64;
        let est = row["vs_mpc"]["estimate"].as_f64().unwrap();
        assert!(
            (est - diff).abs() <= 1e-9 * (1.0 + diff.abs()),
            "{est} vs {diff}"
        );
        let frozen = costs(&format!("{id}-frozen"), "sql", "pretrained");
        let online = costs(id, "sql", "online");
        let row = rows
            .iter()
            .find(|r| r["horizon_s"] == h && r["kind"] == "frozen" && r["controller"] == "sql")
            .expect("the frozen SQL row");
        let diff = frozen.iter().map(|(k, c)| c - online[k]).sum::<f64>() / frozen.len() as f64;
        let est = row["vs_learner"]["estimate"].as_f64().unwrap();
        assert!(
            (est - diff).abs() <= 1e-9 * (1.0 + diff.abs()),
            "{est} vs {diff}"
        );
    }
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("#### Learning against structure"), "{md}");
}

/// The critic search chooses on episodes of its own — other starts, other
/// seeds — by the rule recomputed here from episodes.csv, before the primary tests; and the
/// primary tests are made again under the chosen critic and in robot-like runs, whose
/// robots are drawn per (start, run), the same for MPC, RQL and SQL.
#[test]
fn the_critic_search_chooses_on_its_own_episodes_and_the_variants_are_made() {
    let d = tempfile::tempdir().unwrap();
    let f = study_files(d.path());
    let claims = d.path().join("claims.toml");
    let text = std::fs::read_to_string(&claims).unwrap().replacen(
        "[setting]",
        r#"[critic_search]
starts = [[1.5, 0.5, 0.3], [-1.0, 1.2, 2.0]]
seed = 1000000000
runs = 1
candidates = [
    { critic_features = "quadratic", critic_solve = { ridge = 100.0 }, critic_buffer = 10 },
    { critic_features = "quad-nomix", critic_solve = "bounded", critic_buffer = 10 },
]

[robot_runs]
identification = "embedded"

[setting]"#,
        1,
    );
    std::fs::write(&claims, text).unwrap();
    let text = std::fs::read_to_string(&f)
        .unwrap()
        .replace("design = \"full\"", "design = \"one-at-a-time\"");
    std::fs::write(&f, text).unwrap();
    let out = d.path().join("out");
    let st = run_study(&f, &out);
    let p = &st["primary"];
    let sel = &p["critic_selection"];
    let scored = sel["scored"].as_array().unwrap();
    assert_eq!(scored.len(), 2);

    let csv = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let study_seeds: std::collections::BTreeSet<&str> = rows
        .iter()
        .filter(|r| !r[0].starts_with("search-"))
        .map(|r| r[col("seed")])
        .collect();
    // the score by hand: the mean correlation over RQL's and SQL's episodes, empty counts 0
    let mut best = (f64::NEG_INFINITY, 0);
    for (i, s) in scored.iter().enumerate() {
        let ids: Vec<&str> = s["settings"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| ids.contains(&r[0])).collect();
        assert_eq!(
            mine.len(),
            2 * 2 * 2,
            "2 horizons × RQL, SQL × 2 starts × 1 run"
        );
        for r in &mine {
            assert!(["rql", "sql"].contains(&r[col("controller")]));
            assert!(!study_seeds.contains(r[col("seed")]), "a study seed: {r:?}");
        }
        let v: Vec<f64> = mine
            .iter()
            .map(|r| r[col("critic_q_return_corr")].parse().unwrap_or(0.0))
            .collect();
        let score = v.iter().sum::<f64>() / v.len() as f64;
        let got = s["score"].as_f64().unwrap();
        assert!((got - score).abs() < 1e-12, "{got} vs {score}");
        if score > best.0 {
            best = (score, i);
        }
    }
    assert_eq!(sel["best"].as_u64().unwrap() as usize, best.1);

    let variants = p["variants"].as_array().unwrap();
    let names: Vec<&str> = variants
        .iter()
        .map(|v| v["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["best-critic", "robot-runs"]);
    let chosen = &scored[best.1]["candidate"];
    let f = if chosen["critic_features"] == "quadratic" {
        "f15-ridge100-m10"
    } else {
        "f5-bounded-m10"
    };
    assert_eq!(
        variants[0]["settings"][0].as_str().unwrap(),
        format!("{f}-a0-t3-h0.1-H0.2")
    );
    for v in variants {
        assert_eq!(v["rows"].as_array().unwrap().len(), 5, "{v:#}");
        assert!(v.get("not_made").is_none(), "{v:#}");
    }

    // robot-like runs: one robot per (start, run), the same for every controller, and robots
    // that differ between runs; the primary rows' estimate recomputed from their episodes
    let id = "f15-ridge100-m10-a0-t3-h0.1-H0.2-robot";
    let mut robots: BTreeMap<(u64, u64), Vec<Value>> = BTreeMap::new();
    for e in std::fs::read_dir(out.join(id).join("episodes")).unwrap() {
        let v: Value =
            serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap();
        let key = (v["start"].as_u64().unwrap(), v["run"].as_u64().unwrap());
        assert!(v["result"]["config"]["plant"].is_object(), "{v:#}");
        robots
            .entry(key)
            .or_default()
            .push(v["result"]["config"]["plant"].clone());
    }
    assert_eq!(robots.len(), 3 * 2, "3 starts × 2 runs");
    for r in robots.values() {
        assert_eq!(r.len(), 3, "MPC, RQL, SQL");
        assert!(r.iter().all(|x| *x == r[0]), "{r:?}");
    }
    let distinct: std::collections::BTreeSet<String> =
        robots.values().map(|r| r[0].to_string()).collect();
    assert!(distinct.len() > 1, "every run the same robot: {distinct:?}");
    let cost = |ctl: &str| -> BTreeMap<(String, String), f64> {
        rows.iter()
            .filter(|r| r[0] == id && r[col("controller")] == ctl)
            .map(|r| {
                (
                    (r[col("start")].to_string(), r[col("seed")].to_string()),
                    r[col("accumulated_cost")].parse().unwrap(),
                )
            })
            .collect()
    };
    let (rql, mpc) = (cost("rql"), cost("mpc"));
    // the mean over starts of each start's mean paired difference
    let mut by_start: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for ((s, seed), c) in &rql {
        by_start
            .entry(s)
            .or_default()
            .push(c - mpc[&(s.clone(), seed.clone())]);
    }
    let want = mean(&by_start.values().map(|v| mean(v)).collect::<Vec<_>>());
    let row = &variants[1]["rows"][0]["row"];
    assert_eq!(row["hypothesis"], "rql-below-mpc");
    let got = row["interval"]["estimate"].as_f64().unwrap();
    assert!(
        (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
        "{got} vs {want}"
    );
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("#### The critic search"), "{md}");
    assert!(md.contains("runs like repeated robot runs"), "{md}");
}
