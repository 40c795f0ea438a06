//! `mpcrl bench`: the latency targets measured in one run.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use super::spinner;

#[derive(Args)]
pub struct BenchArgs {
    /// Oracle cases (default ../shared/oracle/cases.json when present).
    #[arg(long)]
    cases: Option<PathBuf>,
    /// IPOPT's measured medians per case (JSON {"case index": seconds}, from benches/peers).
    #[arg(long)]
    ipopt: Option<PathBuf>,
    /// Cold solves per case and backend.
    #[arg(long, default_value_t = 20)]
    repeat: usize,
    /// Horizons of the growth sweep, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "2,4,8,12,16,24,32,48")]
    ns: Vec<usize>,
    /// Output folder (bench.json, bench.md, scaling.svg).
    #[arg(long, default_value = "reports/bench")]
    out: PathBuf,
}

/// Runs the benchmark, writes its files and prints the Markdown.
pub fn exec(a: &BenchArgs) -> Result<()> {
    if a.repeat == 0 || a.ns.iter().any(|n| *n == 0 || *n > 10_000) {
        anyhow::bail!("invalid value for --repeat or --ns: must be at least 1 (N at most 10000)");
    }
    let cases = a.cases.clone().or_else(mpcrl::bench::default_cases);
    let ipopt = a
        .ipopt
        .as_deref()
        .map(mpcrl::bench::read_ipopt)
        .transpose()?;
    let pb = spinner("benchmarking");
    let b = mpcrl::bench::run(cases.as_deref(), a.repeat, &a.ns);
    pb.finish_and_clear();
    let md = mpcrl::output::write_bench(&b?, ipopt.as_ref(), &a.out)?;
    print!("{md}");
    Ok(())
}
