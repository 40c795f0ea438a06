//! Running one setting's experiment (a design setting or a baseline) inside the study's folder,
//! its episodes gathered for episodes.csv.

use super::run::{cell_of, StudyOptions};
use crate::claims::Cell;
use crate::error::HarnessError;
use crate::experiment::{ExperimentConfig, RunData, RunOptions};

/// Runs the experiment `exp` into `OUT/<id>/` and adds its episodes in groups to `csv_rows`
/// (under `id`) and its counts to `counts`; None for a shard.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_experiment(
    opts: &StudyOptions,
    id: &str,
    exp: &ExperimentConfig,
    base_digest: &crate::environment::FileDigest,
    counts: &mut crate::experiment::RunCounts,
    csv_rows: &mut Vec<Vec<String>>,
    origin: &str,
) -> Result<Option<RunData>, HarnessError> {
    let data = crate::experiment::run(
        exp,
        &RunOptions {
            out: opts.out.join(id),
            jobs: opts.jobs,
            progress: crate::progress::silent(),
            origin: origin.to_string(),
            shard: opts.shard,
            experiment_digest: Some(base_digest.clone()),
            reuse_only: false,
        },
    )?;
    counts.total += data.counts.total;
    counts.computed += data.counts.computed;
    counts.reused += data.counts.reused;
    if opts.shard.is_some() {
        return Ok(None);
    }
    for e in data.episodes.iter().filter(|e| e.in_groups()) {
        let mut row = vec![id.to_string()];
        row.extend(crate::report::tidy::episode_row(e));
        csv_rows.push(row);
    }
    Ok(Some(data))
}

/// Runs one tested setting (its id and horizon, its experiment `exp`) and adds its episodes to `csv_rows` and its
/// counts to `counts`: its cell, episodes in groups and verified share (None for a shard).
#[allow(clippy::too_many_arguments)]
pub(super) fn run_setting(
    opts: &StudyOptions,
    (id, horizon): (&str, f64),
    exp: &ExperimentConfig,
    base_digest: &crate::environment::FileDigest,
    counts: &mut crate::experiment::RunCounts,
    csv_rows: &mut Vec<Vec<String>>,
    origin: &str,
) -> Result<Option<(Cell, usize, f64)>, HarnessError> {
    let Some(data) = run_experiment(opts, id, exp, base_digest, counts, csv_rows, origin)? else {
        return Ok(None);
    };
    let mut solves = crate::runner::SolveCounts::default();
    for e in data.episodes.iter().filter(|e| e.in_groups()) {
        solves.merge(&e.result.solves);
    }
    let cell = cell_of(id, &data, horizon);
    let episodes = data.episodes.iter().filter(|e| e.in_groups()).count();
    Ok(Some((cell, episodes, solves.success_rate)))
}
