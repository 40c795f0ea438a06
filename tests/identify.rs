//! `mpcrl dataset identify`: known delay, lags, gains and noise recovered from recordings the
//! calibrated plant makes; a recording that never steps its commands says the lags and the delay
//! are not identified; gaps cut segments and are counted; the embedded dataset's known lag is
//! recovered; bad flags are refused; on the real Waffle runs the identified actuator explains
//! the motion better than the default plant, and the kept reference is what the command writes.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use mpcrl::plant::{Actuator, ModelPlant, Plant};
use serde_json::Value;

fn identify(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .arg("dataset")
        .arg("identify")
        .args(args)
        .output()
        .unwrap()
}

/// Runs the command on `paths` into `out`; returns identify.json.
fn run_ok(paths: &[&Path], out: &Path, extra: &[&str]) -> Value {
    let mut args: Vec<&str> = paths.iter().map(|p| p.to_str().unwrap()).collect();
    args.extend(["--out", out.to_str().unwrap()]);
    args.extend_from_slice(extra);
    let o = identify(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("identify.json")).unwrap()).unwrap()
}

/// The first row of `kind` (robot, controller, recording).
fn row<'a>(v: &'a Value, kind: &str) -> &'a Value {
    v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["group_kind"] == kind)
        .unwrap_or_else(|| panic!("no {kind} row"))
}

fn est(r: &Value, name: &str) -> (f64, bool, String) {
    let e = &r[name];
    (
        e["value"].as_f64().unwrap_or(f64::NAN),
        e["identified"].as_bool().unwrap(),
        e["note"].as_str().unwrap().to_string(),
    )
}

/// The actuator and noise the generated recordings are made with.
const TRUE: Actuator = Actuator {
    delay_s: 0.12,
    lag_s: [0.15, 0.08],
    gain: [0.9, 1.1],
};
const NOISE: [f64; 2] = [0.002, 0.005];

/// A recording of the calibrated plant at 20 Hz for `secs`: piecewise-constant commands held
/// 1 to 2 s (a seeded sequence, from rest), the observed (noisy) pose, yaw written or left empty,
/// no twist. With `warm`, the plant runs `warm` seconds under the first command before the
/// recording starts; `gap` leaves out the rows in that time range.
fn recording(
    path: &Path,
    seed: u64,
    secs: f64,
    yaw: bool,
    steady: Option<[f64; 2]>,
    gap: Option<(f64, f64)>,
) {
    let dt = 0.05;
    let mut plant = ModelPlant::with_actuator([0.0, 0.0, 0.3], NOISE, TRUE, seed);
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    if let Some(u) = steady {
        for _ in 0..100 {
            plant.apply(u, dt);
        }
    }
    let mut text = String::from("t,x,y,yaw,v,omega,cmd_v,cmd_omega\n");
    let (mut u, mut until) = (steady.unwrap_or([0.0, 0.0]), 0.0);
    let n = (secs / dt).round() as usize;
    for k in 0..=n {
        let t = k as f64 * dt;
        if steady.is_none() && t >= until {
            u = [0.02 + 0.2 * rnd(), 3.0 * rnd() - 1.5];
            until = t + 1.0 + rnd();
        }
        let p = plant.observe();
        if !gap.is_some_and(|(a, b)| t > a && t < b) {
            let yaw = if yaw {
                format!("{:.6}", p[2])
            } else {
                String::new()
            };
            text.push_str(&format!(
                "{t:.6},{:.6},{:.6},{yaw},,,{:.6},{:.6}\n",
                p[0], p[1], u[0], u[1]
            ));
        }
        plant.apply(u, dt);
    }
    std::fs::write(path, text).unwrap();
}

fn recordings(dir: &Path, count: u64, yaw: bool) -> PathBuf {
    let d = dir.join(if yaw { "yaw" } else { "no-yaw" });
    std::fs::create_dir_all(&d).unwrap();
    for i in 0..count {
        recording(&d.join(format!("r{i}.csv")), 10 + i, 30.0, yaw, None, None);
    }
    d
}

/// Stated tolerances: delay 0.02 s, lags 0.03 s, gains 0.03, noise 25 %.
#[test]
fn known_delay_lags_gains_and_noise_are_recovered() {
    let dir = tempfile::tempdir().unwrap();
    let src = recordings(dir.path(), 8, true);
    let v = run_ok(&[&src], &dir.path().join("out"), &["--resamples", "200"]);
    let r = row(&v, "robot");
    assert_eq!(r["recordings"], 8);
    assert_eq!(r["clusters"], 8);
    for (name, truth, tol) in [
        ("delay_s", TRUE.delay_s, 0.02),
        ("lag_v_s", TRUE.lag_s[0], 0.03),
        ("lag_omega_s", TRUE.lag_s[1], 0.03),
        ("gain_v", TRUE.gain[0], 0.03),
        ("gain_omega", TRUE.gain[1], 0.03),
        ("noise_position_m", NOISE[0], 0.25 * NOISE[0]),
        ("noise_heading_rad", NOISE[1], 0.25 * NOISE[1]),
    ] {
        let (value, identified, note) = est(r, name);
        assert!(identified, "{name}: {note}");
        assert!(
            (value - truth).abs() <= tol,
            "{name}: {value} vs {truth} ± {tol}"
        );
        let (lo, hi) = (
            r[name]["lo"].as_f64().unwrap(),
            r[name]["hi"].as_f64().unwrap(),
        );
        assert!(lo <= value && value <= hi, "{name}: {lo} {value} {hi}");
    }
    // the identified actuator explains the motion better than the default plant's
    for c in 0..2 {
        assert!(r["rms"][c].as_f64().unwrap() < r["rms_default"][c].as_f64().unwrap());
    }
    // the fragment is an experiment's [plant] table with these values
    let frag = std::fs::read_to_string(dir.path().join("out/plant-unknown.toml")).unwrap();
    let t: toml::Table = toml::from_str(&frag).unwrap();
    let plant = t["plant"].as_table().unwrap();
    let delay = plant["delay_s"].as_float().unwrap();
    assert!(
        (delay - r["delay_s"]["value"].as_f64().unwrap()).abs() < 1e-3,
        "{frag}"
    );
    assert_eq!(t["noise_std"].as_array().unwrap().len(), 2);
}

#[test]
fn without_yaw_the_chords_give_omega_and_the_heading_noise_is_not_identified() {
    let dir = tempfile::tempdir().unwrap();
    let src = recordings(dir.path(), 6, false);
    let v = run_ok(&[&src], &dir.path().join("out"), &["--resamples", "100"]);
    let r = row(&v, "robot");
    assert_eq!(r["heading"], "derived");
    for (name, truth, tol) in [
        ("delay_s", TRUE.delay_s, 0.03),
        ("lag_v_s", TRUE.lag_s[0], 0.04),
        ("gain_v", TRUE.gain[0], 0.03),
        ("gain_omega", TRUE.gain[1], 0.05),
    ] {
        let (value, identified, note) = est(r, name);
        assert!(identified, "{name}: {note}");
        assert!(
            (value - truth).abs() <= tol,
            "{name}: {value} vs {truth} ± {tol}"
        );
    }
    let (_, identified, note) = est(r, "noise_heading_rad");
    assert!(!identified && note.contains("no yaw"), "{note}");
}

#[test]
fn commands_that_never_step_identify_no_lag_and_no_delay() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("steady");
    std::fs::create_dir_all(&d).unwrap();
    for i in 0..3 {
        recording(
            &d.join(format!("s{i}.csv")),
            i,
            20.0,
            true,
            Some([0.15, 0.4]),
            None,
        );
    }
    let v = run_ok(&[&d], &dir.path().join("out"), &["--resamples", "50"]);
    let r = row(&v, "robot");
    assert_eq!(
        v["recordings"][0]["starts"],
        serde_json::json!([0, 1]),
        "moving at the start"
    );
    for name in ["delay_s", "lag_v_s", "lag_omega_s"] {
        let (_, identified, note) = est(r, name);
        assert!(!identified, "{name} identified from steady commands");
        assert!(note.contains("never step"), "{name}: {note}");
    }
    // the gains still are: the steady rates over the commands
    for (name, truth) in [("gain_v", TRUE.gain[0]), ("gain_omega", TRUE.gain[1])] {
        let (value, identified, note) = est(r, name);
        assert!(identified, "{name}: {note}");
        assert!((value - truth).abs() < 0.02, "{name}: {value}");
    }
    let md = std::fs::read_to_string(dir.path().join("out/identify.md")).unwrap();
    assert!(
        md.contains("not identified: the commands of v never step"),
        "{md}"
    );
}

#[test]
fn a_gap_cuts_the_recording_and_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("gap.csv");
    recording(&f, 3, 20.0, true, None, Some((8.0, 9.2)));
    let v = run_ok(&[&f], &dir.path().join("out"), &["--resamples", "20"]);
    let rec = &v["recordings"][0];
    assert_eq!(rec["left"]["gap"], 1);
    assert_eq!(rec["segments"], 2);
    // the segment after the gap starts moving, under the command logged before it
    assert_eq!(rec["starts"], serde_json::json!([1, 1]));
    // a single recording: the intervals come from blocks of time
    let r = row(&v, "robot");
    assert!(r["clusters"].as_u64().unwrap() >= 8, "{}", r["clusters"]);
}

/// The embedded dataset was made with a 0.1 s lag, no delay, unit gains and noise 0.005 m,
/// 0.01 rad (its manifest): its logged twist gives the actuator to the grid's step, its poses
/// the noise within 25 %.
#[test]
fn the_embedded_dataset_gives_its_known_plant() {
    let dir = tempfile::tempdir().unwrap();
    let v = run_ok(
        &[Path::new("default")],
        &dir.path().join("out"),
        &["--resamples", "200"],
    );
    let manifest: Value = serde_json::from_str(mpcrl::dataset::EMBEDDED_MANIFEST).unwrap();
    let lag = manifest["episode"]["actuator_lag"].as_f64().unwrap();
    let noise = &manifest["episode"]["noise_std"];
    let r = row(&v, "robot");
    assert_eq!(r["observed"], "twist");
    for (name, truth, tol) in [
        ("delay_s", 0.0, 1e-9),
        ("lag_v_s", lag, 0.005),
        ("lag_omega_s", lag, 0.005),
        ("gain_v", 1.0, 0.005),
        ("gain_omega", 1.0, 0.005),
        (
            "noise_position_m",
            noise[0].as_f64().unwrap(),
            0.25 * noise[0].as_f64().unwrap(),
        ),
        (
            "noise_heading_rad",
            noise[1].as_f64().unwrap(),
            0.25 * noise[1].as_f64().unwrap(),
        ),
    ] {
        let (value, identified, note) = est(r, name);
        assert!(identified, "{name}: {note}");
        assert!(
            (value - truth).abs() <= tol,
            "{name}: {value} vs {truth} ± {tol}"
        );
    }
    // observed through the poses instead, the closed loop's noise biases the fit: stated, and
    // still a lag and gains of the right size
    let p = run_ok(
        &[Path::new("default")],
        &dir.path().join("poses"),
        &["--poses", "--resamples", "50"],
    );
    let r = row(&p, "robot");
    assert_eq!(r["observed"], "poses");
    let g = r["gain_v"]["value"].as_f64().unwrap();
    assert!((g - 1.0).abs() < 0.1, "{g}");
}

#[test]
fn bad_flags_and_paths_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["default", "--out", o, "--step", "0"], "--step"),
        (
            vec!["default", "--out", o, "--max-delay", "nan"],
            "--max-delay",
        ),
        (vec!["default", "--out", o, "--span", "-1"], "--span"),
        (vec!["default", "--out", o, "--step", "0.001"], "cells"),
        (vec!["/nonexistent/x.csv", "--out", o], "/nonexistent/x.csv"),
    ] {
        let r = identify(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
        assert!(
            !out.join("identify.json").exists(),
            "{args:?} wrote outputs"
        );
    }
}

/// On the real Waffle runs the identified actuator leaves smaller residuals than the default
/// plant, in v for the robot and every controller; the Burger bags (no commands) are listed as
/// not used; and the kept reference is what the command writes.
#[test]
fn the_real_waffle_runs_and_the_kept_reference() {
    let Some(root) = common::shared("datasets/turtlebot3") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let v = run_ok(&[&root], &out, &[]);
    assert_eq!(v["recordings"].as_array().unwrap().len(), 360);
    assert_eq!(v["not_used"].as_array().unwrap().len(), 11);
    let groups: Vec<&Value> = v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["group_kind"] != "recording")
        .collect();
    assert_eq!(groups.len(), 5, "the robot and its four controllers");
    for r in &groups {
        assert!(
            r["rms"][0].as_f64().unwrap() < r["rms_default"][0].as_f64().unwrap(),
            "{}",
            r["group"]
        );
        let (d, identified, note) = est(r, "delay_s");
        assert!(identified, "{}: {note}", r["group"]);
        assert!(
            d > 0.0,
            "{}: the logs show a delay before the robot moves",
            r["group"]
        );
    }
    let kept = Path::new(env!("CARGO_MANIFEST_DIR")).join("reports/reference/identify");
    for name in [
        "identify.csv",
        "identify.md",
        "plant-turtlebot3-waffle-real.toml",
    ] {
        let made = std::fs::read_to_string(out.join(name))
            .unwrap()
            .replace(root.to_str().unwrap(), "../shared/datasets/turtlebot3")
            .replace(out.to_str().unwrap(), "reports/reference/identify");
        let kept = std::fs::read_to_string(kept.join(name)).unwrap();
        assert!(
            made == kept,
            "reports/reference/identify/{name} is out of date"
        );
    }
}

/// experiments/calibrated.toml holds the kept fragment's plant and noise (the README's figures
/// and the calibrated run come from the same identification), and names the paper protocol as
/// its baseline.
#[test]
fn the_calibrated_experiment_holds_the_identified_plant() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |p: &str| -> toml::Table {
        toml::from_str(&std::fs::read_to_string(root.join(p)).unwrap()).unwrap()
    };
    let frag = read("reports/reference/identify/plant-turtlebot3-waffle-real.toml");
    let exp = read("experiments/calibrated.toml");
    assert_eq!(exp["noise_std"], frag["noise_std"]);
    let (a, b) = (
        exp["plant"].as_table().unwrap(),
        frag["plant"].as_table().unwrap(),
    );
    for k in ["delay_s", "lag_s", "gain"] {
        assert_eq!(a[k], b[k], "plant.{k}");
    }
    assert_eq!(exp["baseline"].as_str(), Some("paper.toml"));
    assert!(!exp.contains_key("actuator_lag"));
    // it parses and checks as an experiment; every other setting is the paper protocol's
    let cfg =
        mpcrl::config::ExperimentConfig::load(&root.join("experiments/calibrated.toml")).unwrap();
    let paper =
        mpcrl::config::ExperimentConfig::load(&root.join("experiments/paper.toml")).unwrap();
    let (mut x, mut y) = (
        serde_json::to_value(&cfg).unwrap(),
        serde_json::to_value(&paper).unwrap(),
    );
    for v in [&mut x, &mut y] {
        let m = v.as_object_mut().unwrap();
        for k in [
            "name",
            "sources",
            "noise_std",
            "actuator_lag",
            "plant",
            "baseline",
        ] {
            m.remove(k);
        }
    }
    assert_eq!(x, y);
}

#[test]
fn an_experiment_takes_either_actuator_lag_or_a_plant() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("experiments/calibrated.toml")).unwrap();
    let both = text.replace("[plant]", "actuator_lag = 0.05\n\n[plant]");
    let e = mpcrl::config::ExperimentConfig::parse("both.toml", &both).unwrap_err();
    assert!(e.to_string().contains("actuator_lag"), "{e}");
    let start = text.find("[plant]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap();
    let neither = format!("{}{}", &text[..start], &text[end..]);
    let e = mpcrl::config::ExperimentConfig::parse("neither.toml", &neither).unwrap_err();
    assert!(e.to_string().contains("actuator_lag"), "{e}");
    let bad = text.replace("delay_s = 0.1", "delay_s = -0.1");
    let e = mpcrl::config::ExperimentConfig::parse("bad.toml", &bad).unwrap_err();
    assert!(e.to_string().contains("plant.delay_s"), "{e}");
}

/// The kept calibrated run (reports/reference/calibrated) compares with the paper protocol on
/// the default plant; its baseline side is, test for test, the main job's kept claims
/// (reports/reference/report.json), so its baseline folder need not be kept.
#[test]
fn the_kept_calibrated_run_compares_with_the_kept_main_job() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |p: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(root.join(p)).unwrap()).unwrap()
    };
    let cal = read("reports/reference/calibrated/report.json");
    let main = read("reports/reference/report.json");
    let b = &cal["baseline"];
    assert_eq!(b["baseline"], "paper");
    assert_eq!(
        b["differs"],
        serde_json::json!(["actuator_lag", "noise_std", "plant"])
    );
    let rows = b["rows"].as_array().unwrap();
    let main_rows = main["claims"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), main_rows.len());
    for m in main_rows {
        let r = rows
            .iter()
            .find(|r| {
                r["hypothesis"] == m["hypothesis"]
                    && r["cell"] == m["cell"]
                    && r["horizons_s"] == m["horizons_s"]
            })
            .unwrap_or_else(|| panic!("{} {} missing", m["hypothesis"], m["cell"]));
        assert_eq!(r["baseline"]["interval"], m["interval"], "{}", m["cell"]);
        assert_eq!(r["baseline"]["corrected"], m["corrected"]);
        // and the calibrated side is the calibrated run's own claims
        let own = cal["claims"]["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| {
                c["hypothesis"] == m["hypothesis"]
                    && c["cell"] == m["cell"]
                    && c["horizons_s"] == m["horizons_s"]
            })
            .unwrap();
        assert_eq!(r["this"]["corrected"], own["corrected"]);
        assert_eq!(
            r["changed"],
            serde_json::json!(own["corrected"] != m["corrected"])
        );
    }
    assert_eq!(
        cal["settings"]["experiment"]["plant"]["delay_s"],
        read_toml_delay(root)
    );
}

fn read_toml_delay(root: &Path) -> Value {
    let t: toml::Table =
        toml::from_str(&std::fs::read_to_string(root.join("experiments/calibrated.toml")).unwrap())
            .unwrap();
    serde_json::json!(t["plant"]["delay_s"].as_float().unwrap())
}
