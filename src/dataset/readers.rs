//! Text formats: the normalised CSV, ROS 1 `rostopic echo -p` exports, Waffle controller logs.

use std::collections::HashMap;
use std::path::Path;

use super::{quaternion_yaw, unwrap_angles, Trajectory};
use crate::input::InputError;

/// Fraction of backward time steps above which a file counts as not in time order (an error);
/// below it, backward steps are quality findings (real logs have a few).
const MAX_BACKWARD_FRACTION: f64 = 0.05;

#[cfg(test)]
mod tests;

struct Table {
    path: String,
    columns: HashMap<String, usize>,
    rows: Vec<(u64, csv::StringRecord)>,
}

fn read_table(path: &Path, required: &[&str]) -> Result<Table, InputError> {
    let p = path.display().to_string();
    if let Some(text) = super::embedded(path) {
        return read_table_from(p, text.as_bytes(), required);
    }
    crate::input::check_recording(path)?;
    let file = std::fs::File::open(path).map_err(|source| InputError::Io {
        path: p.clone(),
        cause: source,
    })?;
    read_table_from(p, file, required)
}

fn read_table_from<R: std::io::Read>(
    p: String,
    reader: R,
    required: &[&str],
) -> Result<Table, InputError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .from_reader(reader);
    let headers = rdr
        .headers()
        .map_err(|e| InputError::Line {
            path: p.clone(),
            line: 1,
            msg: format!("unreadable header: {e}"),
        })?
        .clone();
    if headers.is_empty() || (headers.len() == 1 && headers[0].is_empty()) {
        return Err(InputError::File {
            path: p,
            msg: "empty file (no header)".into(),
        });
    }
    let columns: HashMap<String, usize> = headers
        .iter()
        .enumerate()
        .map(|(i, h)| (h.trim().trim_start_matches('\u{feff}').to_string(), i))
        .collect();
    for r in required {
        if !columns.contains_key(*r) {
            return Err(InputError::Line {
                path: p,
                line: 1,
                msg: format!("header has no column `{r}`"),
            });
        }
    }
    let mut rows = Vec::new();
    for rec in rdr.records() {
        match rec {
            Ok(r) => {
                let line = r.position().map_or(0, |pos| pos.line());
                rows.push((line, r));
            }
            Err(e) => {
                let line = e.position().map_or(0, |pos| pos.line());
                let msg = match e.kind() {
                    csv::ErrorKind::UnequalLengths {
                        expected_len, len, ..
                    } => {
                        format!(
                            "{len} fields, expected {expected_len} (truncated or malformed row)"
                        )
                    }
                    _ => e.to_string(),
                };
                return Err(InputError::Line { path: p, line, msg });
            }
        }
    }
    if rows.is_empty() {
        return Err(InputError::File {
            path: p,
            msg: "no data rows".into(),
        });
    }
    Ok(Table {
        path: p,
        columns,
        rows,
    })
}

impl Table {
    fn num(&self, line: u64, rec: &csv::StringRecord, col: &str) -> Result<f64, InputError> {
        self.opt(line, rec, col)?.ok_or_else(|| InputError::Line {
            path: self.path.clone(),
            line,
            msg: format!("column `{col}` is empty"),
        })
    }

    fn opt(
        &self,
        line: u64,
        rec: &csv::StringRecord,
        col: &str,
    ) -> Result<Option<f64>, InputError> {
        let Some(&i) = self.columns.get(col) else {
            return Ok(None);
        };
        let cell = rec.get(i).unwrap_or("").trim();
        if cell.is_empty() {
            return Ok(None);
        }
        let v: f64 = cell.parse().map_err(|_| InputError::Line {
            path: self.path.clone(),
            line,
            msg: format!("column `{col}`: `{cell}` is not a number"),
        })?;
        if !crate::input::in_range(v) {
            return Err(InputError::Line {
                path: self.path.clone(),
                line,
                msg: format!("column `{col}`: {}", crate::input::out_of_range(v)),
            });
        }
        Ok(Some(v))
    }

    fn int(&self, line: u64, rec: &csv::StringRecord, col: &str) -> Result<i128, InputError> {
        let i = self.columns[col];
        let cell = rec.get(i).unwrap_or("").trim();
        cell.parse().map_err(|_| InputError::Line {
            path: self.path.clone(),
            line,
            msg: format!("column `{col}`: `{cell}` is not an integer time stamp"),
        })
    }
}

/// Refuses a trajectory whose time goes backwards at more than [`MAX_BACKWARD_FRACTION`] of its
/// steps (every format: called by `load`).
pub(crate) fn check_order(path: &str, t: &[f64]) -> Result<(), InputError> {
    let back = t.windows(2).filter(|w| w[1] < w[0]).count();
    if t.len() > 2 && back as f64 > MAX_BACKWARD_FRACTION * (t.len() - 1) as f64 {
        return Err(InputError::File {
            path: path.to_string(),
            msg: format!(
                "time is not sorted: it goes backwards at {back} of {} steps",
                t.len() - 1
            ),
        });
    }
    Ok(())
}

fn pair(a: Option<f64>, b: Option<f64>) -> Option<[f64; 2]> {
    match (a, b) {
        (None, None) => None,
        (a, b) => Some([a.unwrap_or(f64::NAN), b.unwrap_or(f64::NAN)]),
    }
}

/// The normalised CSV `t,x,y,yaw,v,omega,cmd_v,cmd_omega`.
pub(super) fn read_normalised(path: &Path) -> Result<Trajectory, InputError> {
    let tab = read_table(
        path,
        &["t", "x", "y", "yaw", "v", "omega", "cmd_v", "cmd_omega"],
    )?;
    let mut tr = Trajectory {
        source: tab.path.clone(),
        ..Trajectory::default()
    };
    let (mut yaw, mut tw, mut cmd) = (Vec::new(), Vec::new(), Vec::new());
    for (line, rec) in &tab.rows {
        tr.t.push(tab.num(*line, rec, "t")?);
        tr.x.push(tab.num(*line, rec, "x")?);
        tr.y.push(tab.num(*line, rec, "y")?);
        yaw.push((*line, tab.opt(*line, rec, "yaw")?));
        tw.push(pair(
            tab.opt(*line, rec, "v")?,
            tab.opt(*line, rec, "omega")?,
        ));
        cmd.push(pair(
            tab.opt(*line, rec, "cmd_v")?,
            tab.opt(*line, rec, "cmd_omega")?,
        ));
    }
    if yaw.iter().all(|(_, y)| y.is_none()) {
        tr.yaw = derive_heading(&tr.x, &tr.y);
        tr.heading_derived = true;
    } else if let Some((line, _)) = yaw.iter().find(|(_, y)| y.is_none()) {
        return Err(InputError::Line {
            path: tab.path,
            line: *line,
            msg: "column `yaw` is empty".into(),
        });
    } else {
        tr.yaw = yaw.into_iter().map(|(_, y)| y.expect("checked")).collect();
    }
    if tw.iter().any(Option::is_some) {
        set_twist(
            &mut tr,
            tw.into_iter().map(|v| v.unwrap_or([f64::NAN; 2])).collect(),
        );
    }
    if cmd.iter().any(Option::is_some) {
        tr.cmd = Some(
            cmd.into_iter()
                .map(|v| v.unwrap_or([f64::NAN; 2]))
                .collect(),
        );
    }
    Ok(tr)
}

/// A `rostopic echo -p /odom` export: header stamps (ns), pose, quaternion, twist.
pub(super) fn read_ros1(path: &Path) -> Result<Trajectory, InputError> {
    const X: &str = "field.pose.pose.position.x";
    const Y: &str = "field.pose.pose.position.y";
    const Q: [&str; 4] = [
        "field.pose.pose.orientation.x",
        "field.pose.pose.orientation.y",
        "field.pose.pose.orientation.z",
        "field.pose.pose.orientation.w",
    ];
    const V: &str = "field.twist.twist.linear.x";
    const W: &str = "field.twist.twist.angular.z";
    let tab = read_table(
        path,
        &[
            "%time",
            "field.header.stamp",
            X,
            Y,
            Q[0],
            Q[1],
            Q[2],
            Q[3],
            V,
            W,
        ],
    )?;
    let mut tr = Trajectory {
        source: tab.path.clone(),
        ..Trajectory::default()
    };
    let mut tw = Vec::new();
    let mut t0 = None;
    for (line, rec) in &tab.rows {
        let stamp = tab.int(*line, rec, "field.header.stamp")?;
        let t0 = *t0.get_or_insert(stamp);
        let since = stamp.checked_sub(t0).ok_or_else(|| InputError::Line {
            path: tab.path.clone(),
            line: *line,
            msg: "column `field.header.stamp`: too far from the first stamp".into(),
        })?;
        tr.t.push(since as f64 * 1e-9);
        tr.x.push(tab.num(*line, rec, X)?);
        tr.y.push(tab.num(*line, rec, Y)?);
        let q = [
            tab.num(*line, rec, Q[0])?,
            tab.num(*line, rec, Q[1])?,
            tab.num(*line, rec, Q[2])?,
            tab.num(*line, rec, Q[3])?,
        ];
        tr.yaw.push(quaternion_yaw(q[0], q[1], q[2], q[3]));
        tw.push([tab.num(*line, rec, V)?, tab.num(*line, rec, W)?]);
    }
    unwrap_angles(&mut tr.yaw);
    set_twist(&mut tr, tw);
    Ok(tr)
}

/// Keeps a measured twist unless it is all zero (the driver did not fill it).
pub(super) fn set_twist(tr: &mut Trajectory, tw: Vec<[f64; 2]>) {
    if tw.iter().all(|[v, w]| v.abs() < 1e-4 && w.abs() < 1e-4) {
        tr.twist_all_zero = true;
    } else {
        tr.twist = Some(tw);
    }
}

/// A Waffle controller log `t,x,y,ref_x,ref_y,err,v,w,…`: pose without yaw, the command (v, w).
pub(super) fn read_waffle(path: &Path) -> Result<Trajectory, InputError> {
    let tab = read_table(path, &["t", "x", "y", "v", "w"])?;
    let mut tr = Trajectory {
        source: tab.path.clone(),
        ..Trajectory::default()
    };
    let mut cmd = Vec::new();
    let mut t0 = None;
    for (line, rec) in &tab.rows {
        let t = tab.num(*line, rec, "t")?;
        let t0 = *t0.get_or_insert(t);
        tr.t.push(t - t0);
        tr.x.push(tab.num(*line, rec, "x")?);
        tr.y.push(tab.num(*line, rec, "y")?);
        cmd.push([tab.num(*line, rec, "v")?, tab.num(*line, rec, "w")?]);
    }
    tr.yaw = derive_heading(&tr.x, &tr.y);
    tr.heading_derived = true;
    tr.cmd = Some(cmd);
    Ok(tr)
}

/// Heading from the path: the direction to the first later sample at least 1 cm away, held where
/// the robot stands still, unwrapped. A robot that never moves gets heading 0.
pub fn derive_heading(x: &[f64], y: &[f64]) -> Vec<f64> {
    const MIN_STEP: f64 = 0.01;
    let n = x.len();
    let mut yaw = vec![f64::NAN; n];
    let mut j = 0;
    for k in 0..n {
        j = j.max(k + 1);
        while j < n && (x[j] - x[k]).hypot(y[j] - y[k]) < MIN_STEP {
            j += 1;
        }
        if j < n {
            yaw[k] = (y[j] - y[k]).atan2(x[j] - x[k]);
        }
    }
    // hold the last direction at the end; before the first motion, use the first direction
    let first = yaw.iter().copied().find(|v| v.is_finite()).unwrap_or(0.0);
    let mut last = first;
    for v in yaw.iter_mut() {
        if v.is_finite() {
            last = *v;
        } else {
            *v = last;
        }
    }
    unwrap_angles(&mut yaw);
    yaw
}
