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
    /// Backends, comma-separated (default every registered one).
    #[arg(long, value_delimiter = ',', value_parser = super::backend())]
    backends: Vec<mpcrl::solvers::BackendKind>,
    /// The fine-step oracle (from benches/peers/fine_cases.py): cold solves at N = 12 … 120 and
    /// closed loops at δ = h.
    #[arg(long)]
    fine: Option<PathBuf>,
    /// The peers' answers on the fine-step cases (from benches/peers/peers.py; comma-separated
    /// files are merged: its cold pass and its closed loops), verified by the harness and set
    /// against the backends (needs --fine). Under CI (the CI variable set) a missing peer fails
    /// the bench.
    #[arg(long, requires = "fine", value_delimiter = ',')]
    peers: Vec<PathBuf>,
    /// Only print the tolerance each peer of --peers is held at (`name=tol,…`: the loosest whose
    /// cold answers the harness verifies, for peers.py --warm-at) and exit.
    #[arg(long, requires = "peers")]
    held_tolerances: bool,
    /// Output folder (bench.json, bench.md, scaling.svg).
    #[arg(long, default_value = "reports/bench")]
    out: PathBuf,
}

/// The most repetitions `--repeat` may ask for (each keeps its solve time).
pub const MAX_REPEAT: usize = 100_000;

/// Runs the benchmark, writes its files and prints the Markdown.
pub fn exec(a: &BenchArgs) -> Result<()> {
    let max_n = mpcrl::problem::MAX_HORIZON_STEPS;
    if !(1..=MAX_REPEAT).contains(&a.repeat) {
        anyhow::bail!(
            "invalid value for --repeat: must lie in 1 ..= {MAX_REPEAT}, got {}",
            a.repeat
        );
    }
    if let Some(n) = a.ns.iter().find(|n| !(1..=max_n).contains(*n)) {
        anyhow::bail!("invalid value for --ns: every N must lie in 1 ..= {max_n}, got {n}");
    }
    let peers: Vec<&std::path::Path> = a.peers.iter().map(PathBuf::as_path).collect();
    if a.held_tolerances {
        let Some(fine) = a.fine.as_deref() else {
            anyhow::bail!("--held-tolerances needs --fine");
        };
        println!(
            "{}",
            mpcrl::bench::peers::held_tolerances(&peers, fine)?.join(",")
        );
        return Ok(());
    }
    let cases = a.cases.clone().or_else(mpcrl::bench::default_cases);
    let ipopt = a
        .ipopt
        .as_deref()
        .map(mpcrl::bench::read_ipopt)
        .transpose()?;
    let pb = spinner("benchmarking");
    let mut opts = mpcrl::bench::BenchOptions {
        cases: cases.as_deref(),
        repeat: a.repeat,
        scaling_ns: &a.ns,
        fine: a.fine.as_deref(),
        peers: &peers,
        require_peers: std::env::var_os("CI").is_some(),
        ..Default::default()
    };
    if !a.backends.is_empty() {
        opts.backends = a.backends.clone();
    }
    let md = mpcrl::bench::run_into(&opts, ipopt.as_ref(), &a.out, &|l| {
        pb.suspend(|| eprintln!("{l}"))
    });
    pb.finish_and_clear();
    let md = md?;
    print!("{md}");
    Ok(())
}
