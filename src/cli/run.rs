//! `mpcrl run`: an experiment (default: the paper's protocol), its report and figures.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use mpcrl::experiment::job::{self, Job, JobOptions, Outcome};

use super::parse_shard;

#[derive(Args)]
pub struct RunArgs {
    /// Experiment file (TOML); default: the embedded experiments/paper.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder (default reports/<name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Parallel episodes (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// No progress bar, one summary line.
    #[arg(long)]
    quiet: bool,
    /// Run only shard I of N (1-based, e.g. 2/8); merge the shards with `mpcrl report merge`.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
}

/// Runs the experiment and writes its report, summary and figures (a shard: its episodes only).
pub fn exec(a: &RunArgs) -> Result<()> {
    run(&Run {
        config: a.config.as_deref(),
        out: a.out.clone(),
        jobs: a.jobs,
        quiet: a.quiet,
        shard: a.shard,
        merge: None,
    })
}

/// What [`run`] runs.
#[derive(Default)]
pub struct Run<'a> {
    /// The experiment file (None: the embedded paper protocol).
    pub config: Option<&'a Path>,
    /// Output folder (None: reports/<name>).
    pub out: Option<PathBuf>,
    /// Parallel episodes (None: the number of cores).
    pub jobs: Option<usize>,
    /// No progress bar, no summary printed.
    pub quiet: bool,
    /// Only shard `i` of `n` (0-based).
    pub shard: Option<(usize, usize)>,
    /// `report merge`: the shards merged first.
    pub merge: Option<Merge<'a>>,
}

/// How `report merge` runs: the shard folders (whose manifests must name the same experiment)
/// and whether episodes missing from them may be computed.
pub struct Merge<'a> {
    /// The shards' output folders.
    pub shards: &'a [PathBuf],
    /// Compute planned episodes no shard holds (else: an error naming each).
    pub compute_missing: bool,
}

/// `mpcrl run` with these options; `report merge` runs it on the merged episodes (`merge`):
/// the library's job ([`job::execute`]), rendered.
pub fn run(r: &Run<'_>) -> Result<()> {
    let job = match (&r.merge, r.shard) {
        (Some(m), _) => Job::Merge {
            shards: m.shards.to_vec(),
            compute_missing: m.compute_missing,
        },
        (None, Some((i, n))) => Job::Shard { i, n },
        (None, None) => Job::Run,
    };
    let t0 = Instant::now();
    let outcome = job::execute(&JobOptions {
        config: r.config.map(Path::to_path_buf),
        out: r.out.clone(),
        jobs: super::jobs_arg(r.jobs)?,
        progress: super::progress::bar(r.quiet),
        job,
    })?;
    match outcome {
        Outcome::Shard {
            i,
            n,
            episodes,
            counts: c,
            dir,
        } => eprintln!(
            "shard {}/{n}: {episodes} episodes ({} computed, {} reused) in {} -> merge with `mpcrl report merge`",
            i + 1,
            c.computed,
            c.reused,
            dir.display()
        ),
        Outcome::Report { written: w, out } => {
            let c = &w.report.episodes;
            eprintln!(
                "{} episodes ({} computed, {} reused), {} groups, {} figures -> {} in {:.1} s",
                c.total,
                c.computed,
                c.reused,
                w.report.groups.len(),
                w.figures.len(),
                out.join("report.json").display(),
                t0.elapsed().as_secs_f64()
            );
            // which settings are the paper's, and which are not
            for (kind, names) in
                mpcrl::config::sources::by_kind(&w.report.settings.experiment.sources)
            {
                if !names.is_empty() {
                    eprintln!("settings {}: {}", kind.phrase(), names.join(", "));
                }
            }
            if !r.quiet {
                print!("{}", w.summary);
            }
        }
    }
    Ok(())
}
