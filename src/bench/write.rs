//! The bench's set: bench.json, bench.md, its figures and page, sealed; and `mpcrl bench` as
//! one call (the lock, the run, the set).

use std::collections::BTreeMap;
use std::io;
use std::path::Path;

use super::{markdown, run, BenchOptions};
use crate::error::HarnessError;
use crate::io::write_atomic;
use crate::output::{at, pretty};
use crate::report::{self, manifest};
use crate::results::bench::Bench;

/// How `mpcrl bench` measures, for its page.
const BENCH_TIMING_NOTE: &str = "Every time is measured one solve (or one batch of kernel \
     calls) at a time on one thread, with std::time::Instant around the call; the figures are \
     medians over the repetitions. IPOPT's medians, when shown, were measured in the same run by \
     benches/peers/run.sh on the same cases. A ratio of speeds counts only where both solvers' \
     solves are verified by the harness at the same tolerance. The machine is shared: compare \
     ratios from one run, not absolute times across runs.";

/// Writes `out/bench.json`, `out/bench.md`, `out/report.html` and, with a growth sweep,
/// `out/scaling.svg`; returns
/// the Markdown (with IPOPT's medians per case beside mpcrl's when given).
pub fn write(b: &Bench, ipopt: Option<&BTreeMap<usize, f64>>, out: &Path) -> io::Result<String> {
    let md = markdown(b, ipopt);
    let json = pretty(b)?;
    manifest::begin(out, "bench").map_err(|e| at(out, e))?;
    write_atomic(&out.join("bench.json"), json.as_bytes())?;
    write_atomic(&out.join("bench.md"), md.as_bytes())?;
    if !b.scaling.is_empty() {
        crate::figures::scaling::scaling_figure(b, &out.join("scaling.svg"))
            .map_err(|e| io::Error::other(e.to_string()))?;
    }
    let mut figures =
        crate::figures::accuracy::write(out, &b.accuracy).map_err(io::Error::other)?;
    if !b.scaling.is_empty() {
        figures.insert(0, out.join("scaling.svg"));
    }
    if let Some(p) = b.fine.as_ref().and_then(|f| f.peers.as_ref()) {
        figures.extend(crate::figures::peers::write(out, p).map_err(io::Error::other)?);
    }
    let mut files = vec![out.join("bench.json"), out.join("bench.md")];
    files.extend(figures.iter().cloned());
    if ipopt.is_some() && out.join("ipopt.json").is_file() {
        files.push(out.join("ipopt.json"));
    }
    let page = report::html::write(
        out,
        &report::html::Page {
            title: "mpcrl bench: latency targets at verified accuracy".into(),
            markdown: &md,
            figures,
            environment: &b.environment,
            provenance: &b.provenance,
            timing_note: BENCH_TIMING_NOTE,
        },
    )
    .map_err(|e| at(out, e))?;
    files.push(page);
    manifest::seal(out, "bench", &files).map_err(|e| at(out, e))?;
    Ok(md)
}

/// `mpcrl bench` as one call: locks `out`, runs the bench ([`run`]) and writes its set
/// ([`write`]); a stale lock taken over is said through `note`. Returns the Markdown.
pub fn run_into(
    opts: &BenchOptions,
    ipopt: Option<&BTreeMap<usize, f64>>,
    out: &Path,
    note: &dyn Fn(&str),
) -> Result<String, HarnessError> {
    let _lock = crate::lock::take(out, "bench", None, note)?;
    let b = run(opts)?;
    write(&b, ipopt, out).map_err(HarnessError::written)
}
