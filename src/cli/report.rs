//! `mpcrl report`: summarize a report, merge sharded runs, compare two reports.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum ReportCommand {
    /// Markdown tables of a report (DIR/report.json).
    Summarize {
        /// Report folder or file.
        dir: PathBuf,
    },
    /// Merge the episode files of sharded runs (`mpcrl run --shard I/N`) and write the full report.
    Merge {
        /// Experiment file the shards ran (default: the embedded paper.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output folder of the merged report.
        #[arg(long)]
        out: PathBuf,
        /// Parallel work for probes and replays.
        #[arg(long)]
        jobs: Option<usize>,
        /// The shards' output folders.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
    /// Latency ratios, cost differences and new failures of report B against report A.
    Compare {
        /// Baseline report.
        a: PathBuf,
        /// New report.
        b: PathBuf,
        /// Exit with status 1 when B has new failures or misses groups of A.
        #[arg(long)]
        fail_on_regression: bool,
    },
}

/// Runs `report summarize`, `report merge` or `report compare`.
pub fn exec(cmd: &ReportCommand) -> Result<()> {
    match cmd {
        ReportCommand::Summarize { dir } => {
            let r = mpcrl::report::load(dir)?;
            print!("{}", mpcrl::report::summarize(&r));
            Ok(())
        }
        ReportCommand::Merge {
            config,
            out,
            jobs,
            shards,
        } => {
            let copied = mpcrl::output::merge_shards(shards, out)?;
            eprintln!(
                "merged {copied} episode files from {} shard(s)",
                shards.len()
            );
            super::run::run(config.as_deref(), Some(out.clone()), *jobs, true, None)
        }
        ReportCommand::Compare {
            a,
            b,
            fail_on_regression,
        } => {
            let (ra, rb) = (mpcrl::report::load(a)?, mpcrl::report::load(b)?);
            let (text, regressions) = mpcrl::report::compare(&ra, &rb);
            print!("{text}");
            if *fail_on_regression && regressions > 0 {
                anyhow::bail!("{regressions} group(s) regressed (new failures or missing)");
            }
            Ok(())
        }
    }
}
