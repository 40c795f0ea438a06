//! What `mpcrl dataset inspect` reports about a recording: format, samples, duration, rate,
//! fields, quality findings, cleaning, and the resampled sample count.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use super::{prepare, Cleaning, Finding, Format, PrepareOptions};
use crate::input::InputError;
use crate::stats::median;

/// The inspection of one recording (the JSON form of `mpcrl dataset inspect --json`).
#[derive(Clone, Debug, Serialize)]
pub struct Inspection {
    /// The path as given.
    pub path: String,
    /// The recording's source (file, bag member).
    pub source: String,
    /// Detected or forced format.
    pub format: Format,
    /// Samples as read.
    pub samples: usize,
    /// Duration of the recording [s].
    pub duration_s: f64,
    /// Median sample rate [Hz].
    pub rate_hz_median: f64,
    /// Mean sample rate [Hz].
    pub rate_hz_mean: f64,
    /// Which fields the recording holds.
    pub fields: Fields,
    /// Quality findings of the recording as read.
    pub findings: Vec<Finding>,
    /// Number of findings' samples by kind.
    pub findings_by_kind: BTreeMap<String, usize>,
    /// What cleaning did.
    pub cleaning: Cleaning,
    /// Controller period of the resampling [s].
    pub resampled_dt_s: f64,
    /// Samples after resampling, over all segments.
    pub resampled_samples: usize,
}

/// Which fields a recording holds.
#[derive(Clone, Debug, Serialize)]
pub struct Fields {
    /// The pose (always).
    pub pose: bool,
    /// Whether the yaw is logged or derived from the path.
    pub yaw: &'static str,
    /// Whether a usable measured twist is present.
    pub twist: bool,
    /// Whether a twist was logged but is zero throughout (and dropped).
    pub twist_all_zero: bool,
    /// Whether commanded velocities are present.
    pub cmd: bool,
}

/// Reads, checks, optionally cleans and resamples `path` to period `dt` (see [`prepare`]) and
/// describes the result.
pub fn inspect(path: &Path, opts: &PrepareOptions, dt: f64) -> Result<Inspection, InputError> {
    let prep = prepare(path, opts, dt)?;
    let tr = &prep.raw;
    let steps: Vec<f64> =
        tr.t.windows(2)
            .map(|w| w[1] - w[0])
            .filter(|d| *d > 0.0)
            .collect();
    Ok(Inspection {
        path: path.display().to_string(),
        source: tr.source.clone(),
        format: prep.format,
        samples: tr.len(),
        duration_s: tr.duration(),
        rate_hz_median: 1.0 / median(&steps),
        rate_hz_mean: (tr.len().saturating_sub(1)) as f64 / tr.duration(),
        fields: Fields {
            pose: true,
            yaw: if tr.heading_derived {
                "derived from the path (not logged)"
            } else {
                "logged"
            },
            twist: tr.twist.is_some(),
            twist_all_zero: tr.twist_all_zero,
            cmd: tr.cmd.is_some(),
        },
        findings_by_kind: prep
            .findings
            .iter()
            .map(|f| {
                (
                    serde_json::to_value(f.kind)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_string))
                        .unwrap_or_default(),
                    f.count,
                )
            })
            .collect(),
        findings: prep.findings.clone(),
        cleaning: prep.cleaning.clone(),
        resampled_dt_s: dt,
        resampled_samples: prep.segments.iter().map(|s| s.len()).sum(),
    })
}
