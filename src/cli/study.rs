//! `mpcrl study`: the paper's claim across the settings the paper leaves open.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use mpcrl::config::study::{Design, StudyConfig};
use mpcrl::study::StudyOptions;

use super::parse_shard;

/// The reduced default study, compiled in.
const SENSITIVITY_TOML: &str = include_str!("../../experiments/sensitivity.toml");

#[derive(Args)]
pub struct StudyArgs {
    /// Study file (TOML); default: the embedded experiments/sensitivity.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run every combination of the axes instead of one axis at a time.
    #[arg(long)]
    full: bool,
    /// Seeded runs per start, replacing the study file's `runs` (1 ..= 1000).
    #[arg(long)]
    runs: Option<usize>,
    /// Output folder (default reports/study).
    #[arg(long, default_value = "reports/study")]
    out: PathBuf,
    /// Parallel episodes (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// No progress lines.
    #[arg(long)]
    quiet: bool,
    /// Run only shard I of N of every setting's episodes (1-based); rerun without --shard on a
    /// folder holding every shard's episodes to aggregate.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
}

/// Runs `mpcrl study`.
pub fn exec(a: &StudyArgs) -> Result<()> {
    let (origin, text) = match &a.config {
        Some(p) => (p.display().to_string(), mpcrl::input::read_text(p)?),
        None => (
            "experiments/sensitivity.toml (embedded)".to_string(),
            SENSITIVITY_TOML.to_string(),
        ),
    };
    let mut c = StudyConfig::parse(&origin, &text)?;
    if a.full {
        c.design = Design::Full;
        c.check_size(&origin)?;
    }
    if let Some(r) = a.runs {
        if r == 0 || r > 1000 {
            anyhow::bail!("--runs: must lie in 1 ..= 1000, got {r}");
        }
        c.runs = r;
    }
    let jobs = super::jobs_arg(a.jobs)?;
    let digest = mpcrl::environment::digest_bytes(&origin, text.as_bytes());
    let n = c.settings().len();
    let st = mpcrl::study::run_into(
        &c,
        &StudyOptions {
            out: a.out.clone(),
            jobs,
            progress: (!a.quiet).then_some((|m: &str| eprintln!("{m}")) as fn(&str)),
            notes: Some(|m: &str| eprintln!("{m}")),
            shard: a.shard,
            origin,
            digest,
        },
    )?;
    let Some((st, md)) = st else {
        eprintln!(
            "study shard done ({n} settings) in {}: rerun without --shard on a folder holding every shard's episodes",
            a.out.display()
        );
        return Ok(());
    };
    eprintln!(
        "{n} settings in {:.0} s -> {}",
        st.wall_s,
        a.out.join("study.json").display()
    );
    print!("{md}");
    Ok(())
}
