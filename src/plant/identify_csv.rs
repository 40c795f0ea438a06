//! Reading an identify.csv (written by `mpcrl dataset identify`) for [`super::draws`]: its robot
//! and recording rows, per parameter the estimate, its standard error and whether identified.

use super::draws::PARAMETERS;
use crate::input::InputError;

/// One recording's row: per parameter its estimate, standard error and whether identified.
pub(super) struct Row {
    pub(super) recording: String,
    pub(super) values: [(f64, f64, bool); 5],
}

/// An identify.csv's robot and recording rows.
pub(super) struct Table {
    /// The robots, in the order first seen.
    pub(super) robots: Vec<String>,
    /// Per robot with all five identified, its pooled estimates.
    pub(super) pooled: Vec<(String, [f64; 5])>,
    /// The recordings' rows with their robot.
    pub(super) rows: Vec<(String, Row)>,
}

/// The columns of an identify.csv that are read: the group kind, the group, the robot and,
/// per parameter ([`PARAMETERS`]), its estimate, interval ends and whether identified.
struct Columns {
    kind: usize,
    group: usize,
    robot: usize,
    params: Vec<[usize; 4]>,
}

/// Reads an identify.csv's text (`origin` names it): errors name the line and column.
pub(super) fn read_table(origin: &str, text: &str) -> Result<Table, InputError> {
    let mut r = csv::ReaderBuilder::new().from_reader(text.as_bytes());
    let header = r
        .headers()
        .map_err(|e| InputError::File {
            path: origin.into(),
            msg: format!("not an identify.csv: {e}"),
        })?
        .clone();
    let cols = columns(origin, &header)?;
    let mut robots: Vec<String> = Vec::new();
    let mut pooled: Vec<(String, [f64; 5])> = Vec::new();
    let mut rows: Vec<(String, Row)> = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let line = i as u64 + 2;
        let rec = rec.map_err(|e| InputError::Line {
            path: origin.into(),
            line,
            msg: e.to_string(),
        })?;
        let get = |c: usize| rec.get(c).unwrap_or("");
        let k = get(cols.kind);
        if k != "robot" && k != "recording" {
            continue;
        }
        let rb = get(cols.robot).to_string();
        if !robots.contains(&rb) {
            robots.push(rb.clone());
        }
        let values = record_values((origin, line), &header, &rec, &cols.params)?;
        if k == "robot" {
            if values.iter().all(|v| v.2) {
                pooled.push((rb, values.map(|v| v.0)));
            }
        } else {
            rows.push((
                rb,
                Row {
                    recording: get(cols.group).to_string(),
                    values,
                },
            ));
        }
    }
    Ok(Table {
        robots,
        pooled,
        rows,
    })
}

/// The positions of the columns read in the `header` of the identify.csv `origin`; an error
/// names a missing one.
fn columns(origin: &str, header: &csv::StringRecord) -> Result<Columns, InputError> {
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| InputError::File {
                path: origin.into(),
                msg: format!("not an identify.csv: no column `{name}`"),
            })
    };
    let (kind, group, robot) = (col("group_kind")?, col("group")?, col("robot")?);
    let mut params = Vec::new();
    for p in PARAMETERS {
        params.push([
            col(p)?,
            col(&format!("{p}_lo"))?,
            col(&format!("{p}_hi"))?,
            col(&format!("{p}_identified"))?,
        ]);
    }
    Ok(Columns {
        kind,
        group,
        robot,
        params,
    })
}

/// Per parameter of the record `rec` (at `line` of `origin`): its estimate, standard error
/// (NaN for a point estimate) and whether identified; errors name the line and column.
fn record_values(
    (origin, line): (&str, u64),
    header: &csv::StringRecord,
    rec: &csv::StringRecord,
    cols: &[[usize; 4]],
) -> Result<[(f64, f64, bool); 5], InputError> {
    let bad = |msg: String| InputError::Line {
        path: origin.into(),
        line,
        msg,
    };
    let get = |c: usize| rec.get(c).unwrap_or("");
    let num = |c: usize| -> Result<f64, InputError> {
        let s = get(c);
        s.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(format!("column `{}`: not a number: {s:?}", &header[c])))
    };
    let mut values = [(f64::NAN, f64::NAN, false); 5];
    for (v, c) in values.iter_mut().zip(cols) {
        let identified = match get(c[3]) {
            "true" => true,
            "false" => false,
            s => {
                return Err(bad(format!(
                    "column `{}`: must be true or false, got {s:?}",
                    &header[c[3]]
                )))
            }
        };
        if identified {
            let x = num(c[0])?;
            // a point estimate has no interval: its error is unknown (NaN), not shrunk
            let se = if get(c[1]).is_empty() && get(c[2]).is_empty() {
                f64::NAN
            } else {
                let (lo, hi) = (num(c[1])?, num(c[2])?);
                if !(lo <= x && x <= hi) {
                    return Err(bad(format!(
                        "column `{}`: the estimate {x} lies outside its interval [{lo}, {hi}]",
                        &header[c[0]]
                    )));
                }
                (hi - lo) / 3.92
            };
            *v = (x, se, true);
        }
    }
    Ok(values)
}
