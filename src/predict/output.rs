//! The outputs of a prediction: predict.json, predict.csv (one row per group × predictor ×
//! horizon), predict.md (the robot rows, also printed), predict.svg, and windows.csv when asked. Columns and fields are
//! documented in `reports/README.md`.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use super::eval::csv_cell;
use crate::results::predict::{Prediction, Row, Stats};
use crate::results::GroupKind;

/// The columns of predict.csv.
pub const CSV_COLUMNS: [&str; 26] = [
    "group_kind",
    "group",
    "robot",
    "recordings",
    "predictor",
    "horizon",
    "horizon_s",
    "windows",
    "interpolated",
    "skipped_gap",
    "skipped_missing_command",
    "skipped_end_of_recording",
    "skipped_time_reversal",
    "heading",
    "position_median_m",
    "position_p95_m",
    "position_max_m",
    "heading_median_rad",
    "heading_p95_rad",
    "heading_max_rad",
    "v_error_median_mps",
    "v_error_p95_mps",
    "v_error_max_mps",
    "omega_error_median_radps",
    "omega_error_p95_radps",
    "omega_error_max_radps",
];

/// A number's cell: Rust's shortest round-trip form, empty when not finite.
fn num(v: f64) -> String {
    if v.is_finite() {
        v.to_string()
    } else {
        String::new()
    }
}

fn stats(s: Option<&Stats>) -> [String; 3] {
    let s = s.copied().unwrap_or(Stats::NONE);
    [num(s.median), num(s.p95), num(s.max)]
}

fn csv_row(r: &Row) -> Vec<String> {
    let kind = r.group_kind.name();
    let mut v = vec![
        kind.to_string(),
        csv_cell(&r.group),
        csv_cell(&r.robot),
        r.recordings.to_string(),
        r.predictor.name().to_string(),
        r.horizon.clone(),
        num(r.horizon_s),
        r.windows.to_string(),
        r.interpolated.to_string(),
        r.skipped.gap.to_string(),
        r.skipped.missing_command.to_string(),
        r.skipped.end_of_recording.to_string(),
        r.skipped.time_reversal.to_string(),
        csv_cell(&r.heading),
    ];
    v.extend(stats(Some(&r.position_m)));
    v.extend(stats(Some(&r.heading_rad)));
    v.extend(stats(r.v_mps.as_ref()));
    v.extend(stats(r.omega_radps.as_ref()));
    v
}

/// predict.csv: a header and one row per group × predictor × horizon.
pub fn to_csv(p: &Prediction) -> String {
    let mut out = CSV_COLUMNS.join(",");
    out.push('\n');
    for r in &p.rows {
        out.push_str(&csv_row(r).join(","));
        out.push('\n');
    }
    out
}

/// Writes predict.json, predict.csv, predict.md, predict.svg (and windows.csv when it was asked for) into
/// `dir` through the atomic writer; returns the paths written.
pub fn write(dir: &Path, p: &Prediction) -> Result<Vec<PathBuf>, String> {
    let mut out = crate::io::Outputs::into_dir(dir);
    let json = serde_json::to_string_pretty(p).map_err(|e| e.to_string())?;
    out.put("predict.json", json.as_bytes())?;
    out.put("predict.csv", to_csv(p).as_bytes())?;
    out.put("predict.md", summary(p).as_bytes())?;
    let svg = crate::figures::predict::draw(p).map_err(|e| format!("predict.svg: {e}"))?;
    out.put("predict.svg", svg.as_bytes())?;
    if let Some(w) = &p.windows_csv {
        out.put("windows.csv", w.as_bytes())?;
    }
    Ok(out.paths)
}

fn mm(v: f64) -> String {
    if v.is_finite() {
        format!("{:.2}", v * 1e3)
    } else {
        "–".into()
    }
}

fn fixed(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".into()
    }
}

fn skipped(r: &Row) -> String {
    let s = &r.skipped;
    format!(
        "{} / {} / {} / {}",
        s.gap, s.missing_command, s.end_of_recording, s.time_reversal
    )
}

/// predict.md (also printed): the robot rows as two Markdown tables, the predictions (position
/// in mm, heading in rad) and the twist checks (v in m/s, omega in rad/s).
pub fn summary(p: &Prediction) -> String {
    let robots = || p.rows.iter().filter(|r| r.group_kind == GroupKind::Robot);
    let mut out = String::from(
        "| robot | predictor | horizon | windows | interpolated | skipped gap / cmd / end / \
         reversal | position median [mm] | p95 | max | heading median [rad] | p95 | heading |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in robots().filter(|r| !r.predictor.is_twist_check()) {
        let (q, h) = (&r.position_m, &r.heading_rad);
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.group,
            r.predictor.name(),
            r.horizon,
            r.windows,
            r.interpolated,
            skipped(r),
            mm(q.median),
            mm(q.p95),
            mm(q.max),
            fixed(h.median, 4),
            fixed(h.p95, 4),
            r.heading
        );
    }
    out.push_str(
        "\n| robot | check | interval [s] | windows | skipped gap / cmd / end / reversal | \
         v error median [m/s] | p95 | max | omega error median [rad/s] | p95 | max |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in robots().filter(|r| r.predictor.is_twist_check()) {
        let (v, w) = (
            r.v_mps.unwrap_or(Stats::NONE),
            r.omega_radps.unwrap_or(Stats::NONE),
        );
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.group,
            r.predictor.name(),
            fixed(r.horizon_s, 3),
            r.windows,
            skipped(r),
            fixed(v.median, 4),
            fixed(v.p95, 4),
            fixed(v.max, 3),
            fixed(w.median, 4),
            fixed(w.p95, 4),
            fixed(w.max, 2)
        );
    }
    out
}
