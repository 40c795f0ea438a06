//! The outputs of an identification: identify.json, identify.csv (one row per group),
//! identify.md (the robot and controller rows, also printed), identify.svg, and one
//! experiment-file fragment per robot (`plant-<robot>.toml`).

use std::fmt::Write;
use std::path::{Path, PathBuf};

use crate::predict::csv_cell;
use crate::results::identify::{Estimate, Identification, Row};
use crate::results::GroupKind;

/// The default model plant's pose noise (`experiments/paper.toml`), kept in a fragment where the
/// data do not identify it [m, rad].
pub const DEFAULT_NOISE: [f64; 2] = [0.005, 0.01];

/// The estimates of a row, with their names in the CSV.
fn estimates(r: &Row) -> [(&'static str, &Estimate); 7] {
    [
        ("delay_s", &r.delay_s),
        ("lag_v_s", &r.lag_v_s),
        ("lag_omega_s", &r.lag_omega_s),
        ("gain_v", &r.gain_v),
        ("gain_omega", &r.gain_omega),
        ("noise_position_m", &r.noise_position_m),
        ("noise_heading_rad", &r.noise_heading_rad),
    ]
}

fn num(v: f64) -> String {
    if v.is_finite() {
        v.to_string()
    } else {
        String::new()
    }
}

/// identify.csv: a header and one row per group.
pub fn to_csv(id: &Identification) -> String {
    let mut head: Vec<String> = [
        "group_kind",
        "group",
        "robot",
        "controller",
        "recordings",
        "clusters",
        "observations_v",
        "observations_omega",
        "heading",
    ]
    .map(String::from)
    .to_vec();
    if let Some(r) = id.rows.first() {
        for (n, _) in estimates(r) {
            for s in ["", "_lo", "_hi", "_identified"] {
                head.push(format!("{n}{s}"));
            }
        }
    }
    head.extend(
        [
            "delay_omega_alone_s",
            "rms_v_mps",
            "rms_omega_radps",
            "rms_v_default_mps",
            "rms_omega_default_radps",
        ]
        .map(String::from),
    );
    let mut out = head.join(",");
    out.push('\n');
    for r in &id.rows {
        let mut v = vec![
            r.group_kind.name().to_string(),
            csv_cell(&r.group),
            csv_cell(&r.robot),
            csv_cell(r.controller.as_deref().unwrap_or("")),
            r.recordings.to_string(),
            r.clusters.to_string(),
            r.observations[0].to_string(),
            r.observations[1].to_string(),
            r.heading.clone(),
        ];
        for (_, e) in estimates(r) {
            v.extend([num(e.value), num(e.lo), num(e.hi), e.identified.to_string()]);
        }
        v.extend([
            num(r.delay_omega_alone_s),
            num(r.rms[0]),
            num(r.rms[1]),
            num(r.rms_default[0]),
            num(r.rms_default[1]),
        ]);
        out.push_str(&v.join(","));
        out.push('\n');
    }
    out
}

/// An estimate in a table cell: the value and interval at `digits` decimals after scaling by
/// `scale`, a dagger when not identified.
fn cell(e: &Estimate, scale: f64, digits: usize) -> String {
    if !e.value.is_finite() {
        return if e.identified { "–" } else { "– †" }.into();
    }
    let mut s = format!("{:.digits$}", e.value * scale);
    if e.lo.is_finite() && e.hi.is_finite() {
        let _ = write!(s, " [{:.digits$}, {:.digits$}]", e.lo * scale, e.hi * scale);
    }
    if !e.identified {
        s.push_str(" †");
    }
    s
}

fn fixed(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".into()
    }
}

/// identify.md (also printed): the robot and controller rows, then why any value is not
/// identified.
pub fn summary(id: &Identification) -> String {
    let mut out = String::from(
        "| group | recordings | clusters | delay [s] | lag v [s] | lag omega [s] | gain v | \
         gain omega | noise position [mm] | noise heading [rad] | RMS v fit / default [m/s] | \
         RMS omega fit / default [rad/s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let shown = || {
        id.rows
            .iter()
            .filter(|r| r.group_kind != GroupKind::Recording)
    };
    for r in shown() {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} / {} | {} / {} |",
            r.group,
            r.recordings,
            r.clusters,
            cell(&r.delay_s, 1.0, 3),
            cell(&r.lag_v_s, 1.0, 3),
            cell(&r.lag_omega_s, 1.0, 3),
            cell(&r.gain_v, 1.0, 3),
            cell(&r.gain_omega, 1.0, 3),
            cell(&r.noise_position_m, 1e3, 2),
            cell(&r.noise_heading_rad, 1.0, 4),
            fixed(r.rms[0], 4),
            fixed(r.rms_default[0], 4),
            fixed(r.rms[1], 3),
            fixed(r.rms_default[1], 3),
        );
    }
    out.push_str(
        "\nIntervals: 95 % percentile bootstrap over the group's recordings (over blocks of \
         time for a group of one). † not identified:\n\n",
    );
    let mut any = false;
    for r in shown() {
        for (n, e) in estimates(r) {
            if !e.identified {
                any = true;
                let _ = writeln!(out, "- {}, {n}: {}", r.group, e.note);
            }
        }
    }
    if !any {
        out.push_str("- none\n");
    }
    let _ = writeln!(
        out,
        "\n{} recording(s) fitted, {} not used (no commands).",
        id.recordings.len(),
        id.not_used.len()
    );
    out
}

/// A number rounded to 4 significant digits, written shortest.
fn sig4(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{}", if v.is_finite() { 0.0 } else { v });
    }
    let digits = 3 - v.abs().log10().floor() as i32;
    let m = 10f64.powi(digits);
    let r = (v * m).round() / m;
    format!("{r}")
}

/// The experiment-file fragment of a row: `noise_std` and a `[plant]` table, each value
/// commented where the data do not identify it (an unidentified noise keeps the default model
/// plant's).
pub fn fragment(r: &Row, command: &str) -> String {
    let mut out = format!(
        "# The plant identified by `{command}`\n# for {} ({} recording(s), {} cluster(s) in the \
         bootstrap). Paste it in place of an\n# experiment's `noise_std` and `actuator_lag`.\n",
        r.group, r.recordings, r.clusters
    );
    let noise = [&r.noise_position_m, &r.noise_heading_rad];
    let mut kept = Vec::new();
    let vals: Vec<String> = noise
        .iter()
        .zip(DEFAULT_NOISE)
        .zip(["position", "heading"])
        .map(|((e, d), what)| {
            if e.identified && e.value.is_finite() {
                sig4(e.value)
            } else {
                kept.push(format!("{what}: the default {d} kept ({})", e.note));
                format!("{d}")
            }
        })
        .collect();
    let _ = writeln!(out, "noise_std = [{}]", vals.join(", "));
    for k in kept {
        let _ = writeln!(out, "# noise {k}");
    }
    out.push_str("\n[plant]\n");
    let line = |out: &mut String, key: &str, es: &[&Estimate]| {
        let v: Vec<String> = es.iter().map(|e| sig4(e.value)).collect();
        let text = if es.len() == 1 {
            v[0].clone()
        } else {
            format!("[{}]", v.join(", "))
        };
        let _ = writeln!(out, "{key} = {text}");
        for e in es.iter().filter(|e| !e.identified) {
            let _ = writeln!(out, "# {key}: {}", e.note);
        }
    };
    line(&mut out, "delay_s", &[&r.delay_s]);
    line(&mut out, "lag_s", &[&r.lag_v_s, &r.lag_omega_s]);
    line(&mut out, "gain", &[&r.gain_v, &r.gain_omega]);
    let _ = writeln!(
        out,
        "source = {}",
        toml_string(&format!("{command}: {}", r.group))
    );
    out
}

/// A TOML basic string.
fn toml_string(s: &str) -> String {
    let mut o = String::from('"');
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            c if c.is_control() => {
                let _ = write!(o, "\\u{:04X}", c as u32);
            }
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

/// A file-name part of a robot's name: lower case letters and digits, runs of others a `-`.
pub fn slug(s: &str) -> String {
    let mut o = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() {
            o.push(c.to_ascii_lowercase());
        } else if !o.ends_with('-') {
            o.push('-');
        }
    }
    o.trim_matches('-').to_string()
}

/// Writes identify.json, identify.csv, identify.md, identify.svg and a `plant-<robot>.toml` per
/// robot with gains into `dir` through the atomic writer; returns the paths written.
pub fn write(dir: &Path, id: &Identification, command: &str) -> Result<Vec<PathBuf>, String> {
    let mut out = crate::io::Outputs::into_dir(dir);
    let json = serde_json::to_string_pretty(id).map_err(|e| e.to_string())?;
    out.put("identify.json", json.as_bytes())?;
    out.put("identify.csv", to_csv(id).as_bytes())?;
    out.put("identify.md", summary(id).as_bytes())?;
    let svg = crate::figures::identify::draw(id).map_err(|e| format!("identify.svg: {e}"))?;
    out.put("identify.svg", svg.as_bytes())?;
    for r in id.rows.iter().filter(|r| {
        r.group_kind == GroupKind::Robot
            && r.gain_v.value.is_finite()
            && r.gain_omega.value.is_finite()
    }) {
        out.put(
            &format!("plant-{}.toml", slug(&r.robot)),
            fragment(r, command).as_bytes(),
        )?;
    }
    Ok(out.paths)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_and_rounding() {
        assert_eq!(slug("TurtleBot3 Waffle, real"), "turtlebot3-waffle-real");
        assert_eq!(
            slug("simulated (embedded default dataset)"),
            "simulated-embedded-default-dataset"
        );
        assert_eq!(sig4(0.123456), "0.1235");
        assert_eq!(sig4(0.00123456), "0.001235");
        assert_eq!(sig4(1.0), "1");
        assert_eq!(toml_string("a\"b\\c"), "\"a\\\"b\\\\c\"");
    }
}
