//! `mpcrl run`: the report, its tidy tables and its provenance against reports/schema.json and
//! the episode files; the settings' sources.

mod common;
use common::run::*;
use common::{mpcrl, strip_timing};

use std::path::Path;
use std::process::Command;

use serde_json::Value;

#[test]
fn a_run_writes_a_report_that_matches_the_schema() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("small.toml");
    std::fs::write(&cfg, small()).unwrap();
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
    std::fs::write(&cfg, small().replace("runs = 2", "runs = 0")).unwrap();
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
fn the_same_config_and_seed_give_the_same_report_but_for_timing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("d.toml");
    std::fs::write(&cfg, small().replace("duration = 3.0", "duration = 2.0")).unwrap();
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

#[test]
fn sqp_rtis_single_iteration_is_no_failure_in_report_compare() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("rti.toml");
    let text = small()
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
        small()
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
        let c = mpcrl::config::ExperimentConfig::parse(f, &text).unwrap();
        for k in keys_set(&text) {
            let s = c
                .sources
                .get(&k)
                .unwrap_or_else(|| panic!("{f}: `{k}` has no source"));
            assert!(s.note.len() > 10, "{f}: `{k}`: {s}");
        }
    }
    let paper = mpcrl::config::ExperimentConfig::parse(
        "paper",
        &std::fs::read_to_string(root.join("experiments/paper.toml")).unwrap(),
    )
    .unwrap();
    use mpcrl::config::sources::SourceKind;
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
        std::fs::write(&cfg, format!("{}{extra}", small())).unwrap();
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
