//! Running one setting's experiment (a design setting, a baseline, a search candidate or a
//! variant) inside the study's folder, its episodes gathered for episodes.csv; the horizon pairs
//! of the claims and the text of episodes.csv.

use std::collections::BTreeMap;

use super::run::{cell_of, StudyOptions};
use crate::claims::Cell;
use crate::config::ExperimentConfig;
use crate::error::HarnessError;
use crate::experiment::RunOptions;
use crate::results::study::{Setting, SettingResult};
use crate::results::RunData;

/// Runs the experiment `exp` into `OUT/<id>/` and adds its episodes in groups to `csv_rows`
/// (under `id`) and its counts to `counts`; None for a shard.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_experiment(
    opts: &StudyOptions,
    id: &str,
    exp: &ExperimentConfig,
    base_digest: &crate::environment::FileDigest,
    counts: &mut crate::results::RunCounts,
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
    counts: &mut crate::results::RunCounts,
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

/// The text of episodes.csv from its rows (the setting id in front of the episode columns).
pub(super) fn episodes_csv(csv_rows: Vec<Vec<String>>) -> Result<String, HarnessError> {
    let mut header = vec!["setting".to_string()];
    header.extend(crate::report::tidy::episode_columns());
    crate::report::tidy::csv_text(&header, csv_rows.into_iter())
        .map_err(|e| HarnessError::io("episodes.csv", e))
}

/// The horizon pairs: tested settings equal but for the horizon, the shortest against the
/// longest (indices into `cells`).
pub(super) fn horizon_pairs(
    cells: &[(usize, Cell)],
    results: &[SettingResult],
) -> Vec<(usize, usize)> {
    let mut by_rest: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, (r, _)) in cells.iter().enumerate() {
        let s = &results[*r].setting;
        by_rest
            .entry(Setting { horizon: 0.0, ..*s }.id())
            .or_default()
            .push(i);
    }
    let h = |i: usize| cells[i].1.horizon_s;
    by_rest
        .values()
        .filter_map(|v| {
            let short = *v.iter().min_by(|a, b| h(**a).total_cmp(&h(**b)))?;
            let long = *v.iter().max_by(|a, b| h(**a).total_cmp(&h(**b)))?;
            (h(short) < h(long)).then_some((short, long))
        })
        .collect()
}
